#ifndef PANOLOC_TOOLS_EVAL_PANOSET_H_
#define PANOLOC_TOOLS_EVAL_PANOSET_H_

// panoset: the heading methods on a set of real (or rendered) 360-degree photos. The fake robot
// stands at a learn point (a capture point of the set), calibrates and learns there, and is then
// put at every capture point facing every `yaw_step_deg`; its camera sees the photo of the
// nearest capture point from that point. Optionally the light changes after learning.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "sim/renderer.h"
#include "sim/world.h"
#include "tools/eval/experiments.h"

namespace panoloc::eval {

// Reads and checks a panorama manifest "image,x_m,y_m,yaw_deg" (a UTF-8 byte order mark and
// RFC 4180 quoted fields are accepted; '#' lines and blank lines are skipped) and loads every
// image. Refuses, naming the file and line: a bad header or row, a number that is not finite or
// out of range (positions within 10 km, yaws within +-720 degrees), a missing, unreadable or
// truncated image, an image smaller than 64 x 32, and an image that is not 2:1 (the full sphere)
// unless `vertical_fov_deg` is given and matches its square pixels. Throws sim::WorldError.
std::shared_ptr<const sim::World> LoadPanoramaManifest(const std::string& path,
                                                       double vertical_fov_deg);

// A perspective photo of a query manifest, ready for HeadingSession::QueryPhoto.
struct QueryPhoto {
  int line = 0;      // of the query manifest
  std::string name;  // the image's file name
  std::string path;
  int source_width = 0, source_height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;  // as given, pixels of the source image
  double yaw_deg = 0, pitch_deg = 0, x_m = 0, y_m = 0;
  // The photo resampled to the robot camera's pixels (ResamplePinhole) and its camera.
  sim::RgbImage image;
  core::CameraIntrinsics intrinsics;
};

// Resamples a pinhole photo (focal lengths fx, fy and principal point cx, cy in its pixels,
// pixel centres at +0.5) to square pixels of focal length `focal_px` with the principal point at
// the centre, the image the robot's pipeline reads. The result spans the largest field of view
// the photo covers on both sides of its principal point, at most +-max_half_fov_deg either way.
// A photo with more pixels per radian than `focal_px` is first box-averaged over blocks of
// floor(fx / focal_px) x floor(fy / focal_px) pixels (against aliasing), then every pixel is
// read bilinearly. `intrinsics` gets the result's camera.
sim::RgbImage ResamplePinhole(const sim::RgbImage& photo, double fx, double fy, double cx,
                              double cy, double focal_px, double max_half_fov_deg,
                              core::CameraIntrinsics* intrinsics);

// The largest half field of view a query photo keeps (a wider lens is not a pinhole camera).
inline constexpr double kMaxQueryHalfFovDeg = 75.0;

// Reads and checks a query manifest "image,fx,fy,cx,cy,yaw_deg,pitch_deg,x_m,y_m"
// (ParseQueryManifest; image paths relative to the manifest) and loads and resamples every photo
// to `focal_px` (the robot camera's focal length). Refuses, naming the file and line, every bad
// row and every missing, unreadable or truncated image, an image smaller than 16 x 16, cx or cy
// outside the image, and a photo that leaves less than 32 x 32 pixels after resampling. Throws
// sim::WorldError with all the messages.
std::vector<QueryPhoto> LoadQueryManifest(const std::string& path, double focal_px);

// Parses a light change "gain=G,gamma=Y,cast=R:G:B" (every key optional; cast multiplies the
// red, green and blue channels), "warm" / "cool" (a cast of +-10 %: 1.1:1:0.9 / 0.9:1:1.1), or
// the name of one of `world`'s lighting changes (when given). Throws std::invalid_argument
// naming the bad part.
sim::LightChange ParseLightChange(const std::string& spec, const sim::World* world = nullptr);
// A list of light changes separated by ';', or "sweep": gain x0.7, x0.8, x1.2, x1.3, gamma 0.8
// and 1.25, a warm and a cool cast of 10 %, and the two extreme combinations of all three.
std::vector<std::pair<std::string, sim::LightChange>> ParseLightList(
    const std::string& spec, const sim::World* world = nullptr);

// Runs panoset (docs/eval.md): JSON with samples (each naming its image, capture point,
// position, learn point, distance and light) and summaries per method, per learn point, per
// capture point, per distance band and per light change.
nlohmann::json RunPanoset(const ExperimentConfig& config, const ProgressFn& progress);

}  // namespace panoloc::eval

#endif  // PANOLOC_TOOLS_EVAL_PANOSET_H_
