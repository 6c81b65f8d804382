#ifndef PANOLOC_SIM_RENDERER_H_
#define PANOLOC_SIM_RENDERER_H_

// Renders what a pinhole camera sees in a World: exact occlusion between walls, furniture sides
// and tops, floor and ceiling; perspective-correct texture coordinates from the hit point, with
// mip levels chosen by the pixel's footprint; then the camera model (exposure, clipping, YCbCr,
// sensor noise, rolling-shutter skew).
//
// Method (2.5D): every surface is vertical or horizontal, so a ray's hits with vertical faces
// depend only on its azimuth. Per frame the visible azimuth range is cut into fine bins (a
// quarter of a pixel); each bin holds its faces sorted by horizontal distance. A pixel walks its
// bin's list to the first face whose height range contains the ray's height there, and compares
// with the furniture caps, floor and ceiling.

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/image.h"
#include "sim/image_io.h"
#include "sim/kinematics.h"
#include "sim/world.h"

namespace panoloc::sim {

// A change of the light and of the camera's response against the world as modelled: each RGB
// channel c (0..255, after exposure) becomes 255 * (gain * channel_gain[c] * c / 255)^gamma,
// then clipped. The default changes nothing. Lamps dimmed: gain < 1; a warmer light: red gain
// above 1 and blue below.
struct LightChange {
  double gain = 1.0;                               // > 0
  double gamma = 1.0;                              // > 0
  std::array<double, 3> channel_gain = {1, 1, 1};  // R, G, B white balance, > 0
  bool IsIdentity() const {
    return gain == 1.0 && gamma == 1.0 && channel_gain == std::array<double, 3>{1, 1, 1};
  }
  // Empty when valid, else a message naming the field.
  std::string Validate() const;
};

// The camera model applied after the scene's colours.
struct RenderSettings {
  double exposure = 1.0;    // multiplier on the scene's colours (gain x shutter), > 0
  double noise_std = 0.0;   // Gaussian sensor noise on Y, Cb and Cr, 8-bit units
  uint64_t noise_seed = 0;  // the same seed gives the same noise
  // Rolling shutter: extra yaw (radians, CCW) of each image row relative to the centre row,
  // per row (head_pan_rate * readout_time / height, as core::ViewGeometry takes it).
  double shutter_yaw_per_row = 0.0;
  LightChange light;  // applied to the scene's colours before clipping
};

class Renderer {
 public:
  // Precondition: intrinsics.Validate() is empty.
  Renderer(std::shared_ptr<const World> world, const core::CameraIntrinsics& intrinsics);
  ~Renderer();

  // Renders one frame into `out` (resized to the intrinsics). Deterministic for the same inputs.
  // Not thread-safe: it reuses scratch buffers; use one Renderer per thread.
  void Render(const CameraPose& pose, const RenderSettings& settings, core::YCbCrImage* out);
  // The same frame as 8-bit RGB after exposure and clipping, without sensor noise.
  void RenderRgb(const CameraPose& pose, const RenderSettings& settings, RgbImage* out);

  const core::CameraIntrinsics& intrinsics() const { return intrinsics_; }
  const World& world() const { return *world_; }

 private:
  struct Scratch;
  // Fills scratch_->rgb with linear (unclipped) RGB including exposure.
  void Shade(const CameraPose& pose, const RenderSettings& settings);
  void ShadeRoom(const CameraPose& pose, const RenderSettings& settings);
  void ShadePanorama(const CameraPose& pose, const RenderSettings& settings);
  // Applies a light change to scratch_->rgb.
  void ApplyLight(const LightChange& light);

  std::shared_ptr<const World> world_;
  core::CameraIntrinsics intrinsics_;
  double focal_;
  std::vector<RgbImage> panoramas_;  // captures, prefiltered to about the camera's resolution
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace panoloc::sim

#endif  // PANOLOC_SIM_RENDERER_H_
