#ifndef PANOLOC_CORE_ILLUMINATION_H_
#define PANOLOC_CORE_ILLUMINATION_H_

// Illumination normalisation: a step in front of the colour table (ColorTable::Segment) that
// takes out a change of exposure, gain, gamma and white balance between calibration, learning
// and localization (beyond the paper, whose table is applied unchanged).
//
// Model of a change of light and camera response: each RGB channel c of a pixel becomes
//   c' = 255 * (k_c * c / 255)^g
// (k_c: exposure times the channel's white-balance gain; g: a gamma change). In log units that
// is affine, log c' = g log c + const_c, so a statistic that commutes with monotone maps (a
// percentile) moves with it exactly: the median of each channel m_c and the interquartile range
// of log G (the green channel), s, give
//   out_c = target_median * (c / m_c)^(target_spread / s),
// which is the same for the frame before and after the change (up to clipping and
// quantisation). The mapping is applied through one 256-entry table per channel, after
// converting the frame to RGB, and the result converted back to YCbCr.
//
// Modes:
//   kOff      the frame as captured (the paper).
//   kFrame    the statistics of each frame alone: exact for every frame, but a frame that sees
//             mostly one colour is pulled toward grey ("grey world"), and the same surface gets
//             other colours in frames that see other things.
//   kRunning  the statistics averaged (in log units) over the last frames, about
//             `running_frames` of them (an exponential average): a head sweep sees most of the
//             room, so a surface keeps its colours from frame to frame while the light's change
//             is followed within a sweep.

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "core/image.h"

namespace panoloc::core {

struct IlluminationOptions {
  enum class Mode { kOff, kFrame, kRunning };
  Mode mode = Mode::kOff;
  int running_frames = 30;  // kRunning: the exponential average's time constant, frames
  // Pixels with a channel at or below `dark_limit` or at or above `bright_limit` (8-bit) are
  // left out of the statistics: they are clipped, and clipping does not follow the model.
  int dark_limit = 2;
  int bright_limit = 253;
  // The statistics every frame is mapped to: each channel's median, and the interquartile range
  // of log green (natural log units).
  double target_median = 110.0;
  double target_log_spread = 0.8;
  // The mapping's exponent is limited to [1 / max_exponent, max_exponent]: a frame of one flat
  // colour has no spread to measure.
  double max_exponent = 3.0;
  std::string Validate() const;
};

// "off", "frame" or "running"; empty for another name.
std::optional<IlluminationOptions::Mode> ParseIlluminationMode(const std::string& name);
std::string IlluminationModeName(IlluminationOptions::Mode mode);

// The statistics of one frame (or their running average), log units.
struct IlluminationStats {
  std::array<double, 3> log_median{};  // log of each RGB channel's median
  double log_spread = 0.0;             // interquartile range of log green
  int pixels = 0;                      // pixels counted (0: none usable, the frame is kept)
};

// Measures a frame's statistics. Throws std::invalid_argument for an inconsistent image.
IlluminationStats MeasureIllumination(const YCbCrImage& image, const IlluminationOptions& options);

// Applies the mapping of `stats` to `image` (in place). A frame without usable pixels is kept.
void ApplyIllumination(const IlluminationStats& stats, const IlluminationOptions& options,
                       YCbCrImage* image);

// The normalisation step with its state (the running average). One per camera stream.
class IlluminationNormalizer {
 public:
  // Throws std::invalid_argument for invalid options.
  explicit IlluminationNormalizer(const IlluminationOptions& options = {});
  // Normalises `image` in place (nothing with kOff) and updates the running statistics.
  void Normalize(YCbCrImage* image);
  // Forgets the running statistics (for example after the camera setting changed).
  void Reset() { running_.reset(); }
  const IlluminationOptions& options() const { return options_; }
  // The statistics the last frame was mapped with; empty before the first frame.
  const std::optional<IlluminationStats>& stats() const { return running_; }

 private:
  IlluminationOptions options_;
  std::optional<IlluminationStats> running_;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_ILLUMINATION_H_
