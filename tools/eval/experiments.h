#ifndef PANOLOC_TOOLS_EVAL_EXPERIMENTS_H_
#define PANOLOC_TOOLS_EVAL_EXPERIMENTS_H_

// The paper's section 3 experiments on the fake robot. Each returns a JSON document (schema in
// docs/eval.md): {experiment, world, seed, methods, config, samples[], summary{method: {...}}}.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/mcl.h"
#include "daemon/engine_core.h"
#include "sim/image_io.h"
#include "sim/renderer.h"
#include "tools/eval/runner.h"

namespace panoloc::eval {

struct ExperimentConfig {
  std::string world;  // built-in name or a world file; empty: the default
  uint32_t seed = 1;
  std::vector<std::string> methods = {"paper"};
  bool quick = false;  // fewer samples, for tests and smoke runs
  // Heading experiments: at each position the head pans to +-look_around_deg before the
  // front-facing frames (every method sees every frame); 0: front-facing frames only.
  double look_around_deg = 90.0;
  // Heading experiments, best: the heading is fitted over this many last frames with the
  // parallax of a step along the body's axis removed (core::AxialParallaxFit);
  // 0: the heading filter's estimate alone.
  int axial_window_frames = 40;
  // translation
  double length_m = 0.0;  // 0: the experiment's default for the world
  double offset_m = 0.0;  // distance of the line from the spot
  double step_m = 0.1;
  // grid
  double grid_step_m = 0.3;
  // return
  int trials = 50;
  double spot_distance_m = 1.0;
  double kidnap_radius_m = 1.5;
  // return: every method is a daemon preset (daemon/presets.h) run through the daemon's engine
  // (EngineOptionsFor): engine_by_method's options for it when given (panoloc-eval puts there
  // the defaults, the method's preset, then --config FILE and the flags that set single
  // fields); else `engine` for "best" and the preset on the defaults for the others.
  // engine_config names the file.
  daemon::EngineOptions engine;
  std::map<std::string, daemon::EngineOptions> engine_by_method;
  std::string engine_config;
  // panoset (tools/eval/panoset.h)
  std::string manifest;  // empty: a synthetic set rendered from `world`
  // A query manifest of perspective photos (LoadQueryManifest in tools/eval/panoset.h), each
  // queried at every learn point as well; needs `manifest`. Empty: none.
  std::string queries;
  std::string out_dir = ".";        // where a synthetic panorama set is written
  std::vector<int> learn_at = {0};  // capture indices (manifest rows after the header, from 0)
  double yaw_step_deg = 5.0;        // query headings at every capture point
  // Light changes applied after learning, each one a pass over the queries (ParseLightList in
  // tools/eval/panoset.h: "gain=G,gamma=Y,cast=R:G:B;...", "sweep", or a lighting_change name
  // of the world); empty: the learning light only.
  std::string light_spec;
  double vertical_fov_deg = 0.0;  // a panorama that is not 2:1 needs it; 0: not given
  // The synthetic set's capture points, offsets in metres from the room's centre (x, y).
  std::vector<std::pair<double, double>> capture_offsets = {
      {0, 0}, {0.5, 0}, {0, 0.5}, {-1.0, 0}, {0, -1.0}};
  RunnerOptions runner;
};

// Progress lines go to this callback (e.g. stderr); may be empty.
using ProgressFn = std::function<void(const std::string&)>;

nlohmann::json RunRotation(const ExperimentConfig& config, const ProgressFn& progress);
nlohmann::json RunTranslation(const ExperimentConfig& config, const ProgressFn& progress);
nlohmann::json RunGrid(const ExperimentConfig& config, const ProgressFn& progress);
nlohmann::json RunReturn(const ExperimentConfig& config, const ProgressFn& progress);
nlohmann::json RunPanoset(const ExperimentConfig& config, const ProgressFn& progress);

// The methods the experiments know; an unknown name is an error naming the known ones.
const std::vector<std::string>& KnownMethods();
// Throws std::invalid_argument for an unknown method.
void CheckMethods(const std::vector<std::string>& methods);

// The daemon's engine options return runs `method` with (ExperimentConfig::engine_by_method).
// Throws std::invalid_argument for a method that is not a daemon preset.
daemon::EngineOptions EngineOptionsFor(const ExperimentConfig& config, const std::string& method);

// The heading methods learned at one place of a world, queried at others (panoset drives it;
// tools/eval/panoset.h). Calibrates and learns on construction, in the world's light.
class HeadingSession {
 public:
  HeadingSession(std::shared_ptr<const sim::World> world, const ExperimentConfig& config,
                 sim::Pose2 learn_at, const ProgressFn& progress);
  ~HeadingSession();
  // Puts the robot at `pose` (a kidnapping), looks around and holds still as the heading
  // experiments do; returns one sample per method (the heading experiments' sample keys:
  // method, valid, true_deg, estimated_deg, error_deg, snr, confidence, sigma_deg, ...).
  std::vector<nlohmann::json> Query(sim::Pose2 pose);
  // One photo of another camera as a query, through the robot's pipeline: the RGB photo
  // converted to YCbCr as the robot's camera delivers it, normalised as the session's frames
  // are (RunnerOptions::illumination, one frame's statistics), segmented by the learned colour
  // table and turned into sector features with the photo's own camera (`intrinsics`: square
  // pixels, principal point at the centre; pitch up positive, no roll), its optical axis the
  // reference heading. Each method gets this one frame alone: paper the rotation of core::Align
  // against the learned model; best the sub-sector peak of the same curve against the
  // drift-corrected model (core::RefineBearing, its sigma_deg; a single frame has no history to
  // filter or to fit parallax over); warp min-warping on this frame's sectors. Returns one
  // sample per method as Query does, the truth being `heading_rad`, the world heading of the
  // optical axis, plus the number of sectors the photo gave ("sectors").
  std::vector<nlohmann::json> QueryPhoto(const sim::RgbImage& photo,
                                         const core::CameraIntrinsics& intrinsics, double pitch_rad,
                                         double heading_rad);
  // The fake robot, for example to change its light after learning.
  sim::FakeRobot& robot();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Writes an equirectangular 360-degree RGB image seen from (x, y) at camera height `z` in a room
// world: width x width/2 pixels, centre column at world heading `yaw_rad`, columns to the right
// clockwise. Returns false with a message on failure.
bool RenderEquirectangular(std::shared_ptr<const sim::World> world, double x, double y, double z,
                           double yaw_rad, int width, const std::string& png_path,
                           std::string* error);

}  // namespace panoloc::eval

#endif  // PANOLOC_TOOLS_EVAL_EXPERIMENTS_H_
