#ifndef PANOLOC_CORE_CALIBRATION_PROCEDURE_H_
#define PANOLOC_CORE_CALIBRATION_PROCEDURE_H_

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/color_calibration.h"
#include "core/image.h"

namespace panoloc::core {

// Options of the calibration phase (paper section 2): auto-shutter over the camera settings,
// then pixels collected while the head sweeps, then EM and the lookup table.
struct CalibrationOptions {
  int num_settings = 9;    // ERS-7: 3 gains x 3 shutter speeds, index = gain * 3 + shutter
  int settle_frames = 2;   // frames dropped after a setting change
  int sweep_frames = 120;  // frames collected while the head sweeps
  double sweep_pan_limit_deg = 80.0;
  int pixel_stride = 97;  // every n-th pixel of a frame is a sample
  AutoShutterOptions auto_shutter;
  ColorClusteringOptions clustering;
  std::string Validate() const;
};

struct CalibrationCommand {
  int camera_setting = 4;  // the setting the robot should use now
  double head_pan_target_rad = 0.0;
  bool done = false;
  double progress = 0.0;  // [0, 1]
};

struct CalibrationResult {
  int camera_setting = 4;
  std::vector<ExposureScore> exposure_scores;  // one per setting
  GaussianMixture mixture;
  ColorTable table;
  int samples = 0;
};

// A pure state machine: the caller applies each command to the robot, then passes the next frame.
// Frames taken while a setting is still settling are ignored.
class CalibrationProcedure {
 public:
  explicit CalibrationProcedure(const CalibrationOptions& options);
  CalibrationCommand Start();
  // `head_pan_rad`: the measured head pan at capture.
  CalibrationCommand OnFrame(const YCbCrImage& frame, double head_pan_rad);
  // Available once a command said done. Throws std::logic_error before.
  const CalibrationResult& result() const;
  // True while the next frames score the camera settings (the auto-shutter), before the pixels
  // for the colour classes are collected.
  bool ChoosingExposure() const { return !result_; }

 private:
  CalibrationCommand Command() const;
  CalibrationOptions options_;
  int setting_ = 0;
  int settle_ = 0;
  std::vector<YCbCrImage> exposure_frames_;
  std::vector<Eigen::Vector3d> samples_;
  int sweep_count_ = 0;
  int sweep_direction_ = 1;
  bool done_ = false;
  std::optional<CalibrationResult> result_;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_CALIBRATION_PROCEDURE_H_
