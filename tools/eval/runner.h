#ifndef PANOLOC_TOOLS_EVAL_RUNNER_H_
#define PANOLOC_TOOLS_EVAL_RUNNER_H_

// Drives the fake robot through the paper's procedures with core's code: calibration, learning
// a spot by turning head and body (ScanPlanner), holding still, and walking to a target
// (GotoController). panoloc-eval's experiments are built from these steps.

#include <functional>
#include <memory>
#include <optional>

#include "core/calibration_procedure.h"
#include "core/drift_correction.h"
#include "core/goto_controller.h"
#include "core/illumination.h"
#include "core/localizer.h"
#include "core/panorama_model.h"
#include "core/scan_planner.h"
#include "core/sector_features.h"
#include "sim/fake_robot.h"
#include "sim/world.h"

namespace panoloc::eval {

struct RunnerOptions {
  sim::FakeRobotOptions robot;
  core::SectorFeatureOptions features;
  core::CalibrationOptions calibration;
  core::ScanOptions scan;
  core::GotoOptions go_to;
  // Illumination normalisation of every frame before the colour table (core/illumination.h),
  // after the auto-shutter: calibration, learning and localization see normalised frames.
  core::IlluminationOptions illumination;
};

struct LearnedSpot {
  core::PanoramaModel model;  // sectors in the odometry frame
  // The same scan's frames at drift-corrected headings (core::CorrectScanDrift): sectors in the
  // odometry frame at the start of the correction (the spot frame), odometry drift removed.
  core::PanoramaModel corrected_model;
  double odometry_error_rad = 0.0;  // estimated odometry heading error at the end (odom - true)
  double odometry_error_sigma_rad = 0.0;
  int corrections = 0;  // loop-closure frames used
  int frames = 0;
  double seconds = 0.0;  // simulated
  bool complete = false;
  sim::Pose2 true_pose;  // where the robot stood (world frame)
};

class Runner {
 public:
  Runner(std::shared_ptr<const sim::World> world, const RunnerOptions& options, sim::Pose2 start);

  sim::FakeRobot& robot() { return *robot_; }
  const RunnerOptions& options() const { return options_; }
  const sim::SimFrame& last() const { return last_; }
  sim::SimFrame& Step();

  // The paper's calibration phase; sets the colour table and the camera setting.
  core::CalibrationResult Calibrate();
  bool calibrated() const { return !table_.empty(); }
  const core::ColorTable& table() const { return table_; }

  // Sector features of a frame in the odometry frame. Precondition: calibrated.
  core::FrameFeatures Features(const sim::SimFrame& frame) const;
  // The same with another reference heading than the frame's odometry heading.
  core::FrameFeatures Features(const sim::SimFrame& frame, double reference_heading_rad) const;

  // Learns a spot where the robot stands: head sweeps while the body turns (ScanPlanner).
  // With drift correction enabled (the default) it also learns corrected_model with
  // core::CorrectScanDrift; the estimated odometry error carries over from one LearnSpot to the
  // next (it does not reset), so several spots' corrected models share one frame: the odometry
  // frame at the first scan.
  LearnedSpot LearnSpot();
  // std::nullopt disables the correction (corrected_model = model).
  void set_drift_correction(const std::optional<core::DriftCorrectionOptions>& o) {
    drift_options_ = o;
  }
  double odometry_error_rad() const { return drift_e_; }

  // One step of the side-to-side head sweep (to +-scan.head_pan_limit_deg at scan.head_tilt_deg):
  // turns `*direction` (+1 or -1) around at the limit reached by the last frame and sets the
  // head target. Call it once a frame.
  void SweepHead(int* direction);

  // Stops walking, points the head and steps `frames` frames; returns the last frame.
  const sim::SimFrame& Hold(double pan_rad, double tilt_rad, int frames);

  // World heading (truth) of the odometry frame's x axis.
  double OdometryFrameHeading() const;

  // Walks toward a target with a position/heading estimate recomputed every frame by
  // `estimate` (which returns the displacement to the target and the heading, in the map frame,
  // or nothing while it has no estimate). The head sweeps side to side. Returns the final status.
  // `go_to` replaces options().go_to when given. While `estimate` returns nothing the body
  // turns in place at `idle_turn_rate_rad_s` (0: it stands).
  using EstimateFn =
      std::function<std::optional<std::pair<Eigen::Vector2d, double>>(const sim::SimFrame&)>;
  core::GotoStatus WalkTo(const EstimateFn& estimate, double max_seconds,
                          const core::GotoOptions* go_to = nullptr,
                          double idle_turn_rate_rad_s = 0.0);

 private:
  std::shared_ptr<const sim::World> world_;
  RunnerOptions options_;
  std::unique_ptr<sim::FakeRobot> robot_;
  core::IlluminationNormalizer illumination_;
  sim::SimFrame last_;
  core::ColorTable table_;
  std::optional<core::DriftCorrectionOptions> drift_options_ = core::DriftCorrectionOptions{};
  double drift_e_ = 0.0;      // estimated odometry heading error
  double drift_sigma_ = 0.0;  // its standard deviation
};

// The camera setting index (gain * 3 + shutter) as the fake robot's setting.
sim::CameraSetting SettingFromIndex(int index);

}  // namespace panoloc::eval

#endif  // PANOLOC_TOOLS_EVAL_RUNNER_H_
