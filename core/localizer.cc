#include "core/localizer.h"

#include <cmath>
#include <numbers>

namespace panoloc::core {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

std::string LocalizerOptions::Validate() const {
  if (std::string e = alignment.Validate(); !e.empty()) return e;
  if (std::string e = uncertainty.Validate(); !e.empty()) return e;
  if (keep_scaled_correlation) {
    if (std::string e = features.Validate(); !e.empty()) return e;
  }
  return multi_spot.Validate();
}

std::optional<double> CircularMean(const std::vector<double>& angles,
                                   const std::vector<double>& weights) {
  double s = 0, c = 0, total = 0;
  for (size_t i = 0; i < angles.size(); ++i) {
    s += weights[i] * std::sin(angles[i]);
    c += weights[i] * std::cos(angles[i]);
    total += weights[i];
  }
  if (total <= 0 || (s == 0 && c == 0)) return std::nullopt;
  return std::atan2(s, c);
}

Localizer::Localizer(const LocalizerOptions& options, std::vector<LocalizerSpot> spots)
    : options_(options),
      spots_(std::move(spots)),
      multi_spot_(options.multi_spot,
                  [&] {
                    std::vector<LearnedSpot> s;
                    for (const auto& spot : spots_)
                      s.push_back({spot.position, spot.self_confidence});
                    return s;
                  }()),
      offsets_rad_(spots_.size()) {}

LocalizationResult Localizer::Update(const FrameFeatures& features, double odom_heading_rad) {
  LocalizationResult result;
  if (spots_.empty()) return result;
  std::vector<size_t> which;
  if (options_.match_all_spots) {
    for (size_t i = 0; i < spots_.size(); ++i) which.push_back(i);
  } else {
    which.push_back(next_spot_);
    next_spot_ = (next_spot_ + 1) % spots_.size();
  }
  const bool scaled = options_.keep_sector_correlation && options_.keep_scaled_correlation;
  if (scaled) rescaled_ = RescaledSignatures(features, kParallaxScales, options_.features);
  for (size_t i : which) {
    SpotMatch m;
    m.spot = static_cast<int>(i);
    AlignmentResult a =
        Align(features, *spots_[i].model, options_.alignment, options_.keep_sector_correlation);
    if (a.valid) {
      m.valid = true;
      m.offset_deg = a.rotation_deg;
      m.heading_deg = WrapDeg(a.rotation_deg + odom_heading_rad / kDeg);
      m.snr = a.snr;
      m.confidence = ConfidenceFromSnr(a.snr);
      m.offset_log_likelihood = a.offset_log_likelihood;
      m.uncertainty = MeasureBearingUncertainty(a, options_.uncertainty);
      if (options_.keep_sector_correlation) {
        m.sector_correlation = std::move(a.matrix);
        m.observed_sectors = std::move(a.observed_sectors);
      }
      if (scaled) {
        m.scaled_correlation =
            ScaledCorrelations(rescaled_, kParallaxScales.size(), *spots_[i].model);
      }
      multi_spot_.Update(static_cast<int>(i), m.confidence);
      offsets_rad_[i] = a.rotation_deg * kDeg;
    }
    m.smoothed_confidence = multi_spot_.confidences()[i];
    result.matches.push_back(std::move(m));
  }
  result.position = multi_spot_.Position();
  std::vector<double> headings, weights;
  for (size_t i = 0; i < spots_.size(); ++i) {
    if (!offsets_rad_[i]) continue;
    headings.push_back(*offsets_rad_[i] + odom_heading_rad);
    weights.push_back(multi_spot_.confidences()[i]);
    result.confidence = std::max(result.confidence, multi_spot_.confidences()[i]);
  }
  result.heading_rad = CircularMean(headings, weights);
  return result;
}

void SpotLearner::Add(const FrameFeatures& features, double odom_heading_rad) {
  model_.Add(features);
  if (last_heading_) {
    turned_ += std::abs(std::remainder(odom_heading_rad - *last_heading_, 2 * std::numbers::pi));
  }
  last_heading_ = odom_heading_rad;
  ++frames_;
}

}  // namespace panoloc::core
