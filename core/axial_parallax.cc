#include "core/axial_parallax.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "core/bearing_refinement.h"
#include "core/sector_features.h"

namespace panoloc::core {
namespace {
constexpr double kDegToRad = std::numbers::pi / 180.0;
}  // namespace

std::string AxialParallaxOptions::Validate() const {
  std::ostringstream err;
  if (window_frames < 3) {
    err << "axial_parallax.window_frames must be >= 3, got " << window_frames;
  } else if (min_frames < 3 || min_frames > window_frames) {
    err << "axial_parallax.min_frames must be in [3, window_frames = " << window_frames << "], got "
        << min_frames;
  } else if (!(slope_prior_deg > 0.0 && std::isfinite(slope_prior_deg))) {
    err << "axial_parallax.slope_prior_deg must be > 0, got " << slope_prior_deg;
  } else if (!(min_sigma_deg > 0.0 && std::isfinite(min_sigma_deg))) {
    err << "axial_parallax.min_sigma_deg must be > 0, got " << min_sigma_deg;
  } else if (!(robust_scale_deg >= 0.0 && std::isfinite(robust_scale_deg))) {
    err << "axial_parallax.robust_scale_deg must be >= 0, got " << robust_scale_deg;
  } else if (!(huber_k > 0.0 && std::isfinite(huber_k))) {
    err << "axial_parallax.huber_k must be > 0, got " << huber_k;
  } else if (reweight_rounds < 1) {
    err << "axial_parallax.reweight_rounds must be >= 1, got " << reweight_rounds;
  }
  return err.str();
}

double ViewAzimuth(std::span<const int> sectors) {
  double c = 0.0, s = 0.0;
  for (const int k : sectors) {
    const double az = (k + 0.5) * kSectorWidthDeg * kDegToRad;
    c += std::cos(az);
    s += std::sin(az);
  }
  return sectors.empty() ? 0.0 : WrapRad(std::atan2(s, c));
}

AxialParallaxFit::AxialParallaxFit(const AxialParallaxOptions& options) : options_(options) {
  if (std::string e = options_.Validate(); !e.empty()) throw std::invalid_argument(e);
  frames_.reserve(options_.window_frames);
}

void AxialParallaxFit::Add(double frame_heading_rad, double odom_heading_rad,
                           double view_azimuth_rad, double sigma_rad) {
  if (!std::isfinite(frame_heading_rad) || !std::isfinite(odom_heading_rad) ||
      !std::isfinite(view_azimuth_rad) || !std::isfinite(sigma_rad)) {
    return;
  }
  if (static_cast<int>(frames_.size()) == options_.window_frames) frames_.erase(frames_.begin());
  frames_.push_back({WrapRad(frame_heading_rad - odom_heading_rad), std::sin(view_azimuth_rad),
                     std::max(sigma_rad, options_.min_sigma_deg * kDegToRad)});
}

AxialParallaxEstimate AxialParallaxFit::Fit(double odom_heading_rad) const {
  AxialParallaxEstimate e;
  e.frames = size();
  if (e.frames < options_.min_frames) return e;
  // Each frame's heading referred to now: its offset (spot frame minus odometry) plus the
  // current odometry heading; all are fitted relative to their weighted circular mean, so that
  // the residuals never wrap.
  double c = 0.0, s = 0.0;
  for (const Frame& f : frames_) {
    const double w = 1.0 / (f.sigma_rad * f.sigma_rad);
    c += w * std::cos(f.offset_rad);
    s += w * std::sin(f.offset_rad);
  }
  const double ref = std::atan2(s, c);
  std::vector<double> y(frames_.size()), robust(frames_.size(), 1.0);
  for (size_t i = 0; i < frames_.size(); ++i) y[i] = WrapRad(frames_[i].offset_rad - ref);
  const double prior = options_.slope_prior_deg * kDegToRad;
  const double scale_floor = options_.robust_scale_deg * kDegToRad;
  double h = 0.0, b = 0.0, var_h = 0.0;
  for (int round = 0; round < options_.reweight_rounds; ++round) {
    // Normal equations of [1, sin psi] (H, b) with the prior 1 / prior^2 on b.
    double s00 = 0.0, s01 = 0.0, s11 = 1.0 / (prior * prior), r0 = 0.0, r1 = 0.0;
    for (size_t i = 0; i < frames_.size(); ++i) {
      const Frame& f = frames_[i];
      const double w = robust[i] / (f.sigma_rad * f.sigma_rad);
      s00 += w;
      s01 += w * f.sin_psi;
      s11 += w * f.sin_psi * f.sin_psi;
      r0 += w * y[i];
      r1 += w * f.sin_psi * y[i];
    }
    const double det = s00 * s11 - s01 * s01;
    if (!(det > 0.0)) return e;
    h = (r0 * s11 - s01 * r1) / det;
    b = (s00 * r1 - s01 * r0) / det;
    var_h = s11 / det;
    for (size_t i = 0; i < frames_.size(); ++i) {
      const Frame& f = frames_[i];
      const double z = std::abs(y[i] - h - b * f.sin_psi) / std::max(f.sigma_rad, scale_floor);
      robust[i] = z <= options_.huber_k ? 1.0 : options_.huber_k / z;
    }
  }
  e.valid = true;
  e.heading_rad = WrapRad(ref + h + odom_heading_rad);
  e.slope_rad = b;
  e.sigma_rad = std::sqrt(var_h);
  return e;
}

}  // namespace panoloc::core
