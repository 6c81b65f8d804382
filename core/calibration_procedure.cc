#include "core/calibration_procedure.h"

#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

std::string CalibrationOptions::Validate() const {
  std::ostringstream err;
  if (num_settings < 1) {
    err << "calibration.num_settings must be >= 1, got " << num_settings;
  } else if (settle_frames < 0) {
    err << "calibration.settle_frames must be >= 0, got " << settle_frames;
  } else if (sweep_frames < 1) {
    err << "calibration.sweep_frames must be >= 1, got " << sweep_frames;
  } else if (pixel_stride < 1) {
    err << "calibration.pixel_stride must be >= 1, got " << pixel_stride;
  } else if (std::string e = auto_shutter.Validate(); !e.empty()) {
    return e;
  } else if (std::string e2 = clustering.Validate(); !e2.empty()) {
    return e2;
  }
  return err.str();
}

CalibrationProcedure::CalibrationProcedure(const CalibrationOptions& options) : options_(options) {}

CalibrationCommand CalibrationProcedure::Start() {
  setting_ = 0;
  settle_ = options_.settle_frames;
  exposure_frames_.clear();
  samples_.clear();
  sweep_count_ = 0;
  done_ = false;
  result_.reset();
  return Command();
}

CalibrationCommand CalibrationProcedure::Command() const {
  CalibrationCommand c;
  const int total = options_.num_settings + options_.sweep_frames;
  if (done_) {
    c.camera_setting = result_->camera_setting;
    c.done = true;
    c.progress = 1.0;
    return c;
  }
  if (!result_) {
    c.camera_setting = setting_;
    c.progress = static_cast<double>(exposure_frames_.size()) / total;
  } else {
    c.camera_setting = result_->camera_setting;
    c.head_pan_target_rad = sweep_direction_ * options_.sweep_pan_limit_deg * kDeg;
    c.progress = static_cast<double>(options_.num_settings + sweep_count_) / total;
  }
  return c;
}

CalibrationCommand CalibrationProcedure::OnFrame(const YCbCrImage& frame, double head_pan_rad) {
  if (done_) return Command();
  if (!frame.IsConsistent()) throw std::invalid_argument("calibration frame is malformed");
  if (settle_ > 0) {
    --settle_;
    return Command();
  }
  if (!result_) {
    exposure_frames_.push_back(frame);
    if (static_cast<int>(exposure_frames_.size()) < options_.num_settings) {
      ++setting_;
      settle_ = options_.settle_frames;
    } else {
      result_.emplace();
      result_->camera_setting =
          ChooseExposure(exposure_frames_, options_.auto_shutter, &result_->exposure_scores);
      exposure_frames_.clear();
      settle_ = options_.settle_frames;
    }
    return Command();
  }
  AppendPixelSamples(frame, options_.pixel_stride, &samples_);
  ++sweep_count_;
  const double limit = options_.sweep_pan_limit_deg * kDeg;
  if (sweep_direction_ > 0 && head_pan_rad >= limit - 2 * kDeg) sweep_direction_ = -1;
  if (sweep_direction_ < 0 && head_pan_rad <= -limit + 2 * kDeg) sweep_direction_ = 1;
  if (sweep_count_ >= options_.sweep_frames) {
    result_->mixture = FitGaussianMixture(samples_, options_.clustering);
    result_->table = ColorTable(result_->mixture);
    result_->samples = static_cast<int>(samples_.size());
    samples_.clear();
    samples_.shrink_to_fit();
    done_ = true;
  }
  return Command();
}

const CalibrationResult& CalibrationProcedure::result() const {
  if (!done_) throw std::logic_error("calibration has not finished");
  return *result_;
}

}  // namespace panoloc::core
