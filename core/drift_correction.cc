#include "core/drift_correction.h"

#include <cmath>
#include <numbers>
#include <sstream>

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

FrameFeatures FeaturesAt(const ScanFrame& f, const ScanGeometry& g, double heading_rad) {
  const ViewGeometry view =
      ViewGeometry::FromJoints(g.intrinsics, f.joints, heading_rad, g.readout_time_s);
  return ExtractSectorFeatures(f.classes, view, g.features);
}

}  // namespace

std::string DriftCorrectionOptions::Validate() const {
  std::ostringstream err;
  if (!(anchor_turn_deg > 0 && std::isfinite(anchor_turn_deg))) {
    err << "drift.anchor_turn_deg must be > 0, got " << anchor_turn_deg;
  } else if (!(closure_turn_deg > 0 && std::isfinite(closure_turn_deg))) {
    err << "drift.closure_turn_deg must be > 0, got " << closure_turn_deg;
  } else if (!(min_total_turn_deg > 0 && std::isfinite(min_total_turn_deg))) {
    err << "drift.min_total_turn_deg must be > 0, got " << min_total_turn_deg;
  } else if (min_seen < 1) {
    err << "drift.min_seen must be >= 1, got " << min_seen;
  } else if (min_overlap_sectors < 1) {
    err << "drift.min_overlap_sectors must be >= 1, got " << min_overlap_sectors;
  } else if (!(gate_deg > 0)) {
    err << "drift.gate_deg must be > 0, got " << gate_deg;
  } else if (max_iterations < 1) {
    err << "drift.max_iterations must be >= 1, got " << max_iterations;
  } else if (!(convergence_deg >= 0)) {
    err << "drift.convergence_deg must be >= 0, got " << convergence_deg;
  } else if (std::string e = alignment.Validate(); !e.empty()) {
    err << "drift." << e;
  } else if (std::string e = bearing.Validate(); !e.empty()) {
    err << "drift." << e;
  }
  return err.str();
}

double DriftCorrectionResult::ErrorAt(double turned_rad) const {
  return total_turn_rad > 0 ? prior_error_rad + slope_rad * turned_rad / total_turn_rad
                            : prior_error_rad;
}

DriftCorrectionResult CorrectScanDrift(std::span<const ScanFrame> frames,
                                       const ScanGeometry& geometry, double prior_error_rad,
                                       double prior_sigma_rad, const DriftCorrectionOptions& o) {
  DriftCorrectionResult out;
  out.prior_error_rad = prior_error_rad;
  out.error_rad = prior_error_rad;
  out.error_sigma_rad = prior_sigma_rad;
  if (frames.empty()) return out;
  const double total = frames.back().turned_rad;
  out.total_turn_rad = total;
  const double e0 = prior_error_rad;

  // 1. Anchor model from the first frames (at the error carried over from earlier scans).
  PanoramaModel anchor;
  for (const ScanFrame& f : frames) {
    if (f.turned_rad <= o.anchor_turn_deg * kDeg)
      anchor.Add(FeaturesAt(f, geometry, f.odom_heading_rad - e0));
  }
  const MatchModel anchor_match(anchor, o.alignment);

  // 2. Loop closure: e(u) - e0 = -(refined rotation) at the late frames; fit m in e = e0 + m u.
  double m = 0.0, suu = 0.0;
  for (int iteration = 0; iteration < o.max_iterations; ++iteration) {
    double suw = 0.0;
    suu = 0.0;
    int used = 0;
    for (const ScanFrame& f : frames) {
      if (total < o.min_total_turn_deg * kDeg || f.turned_rad < total - o.closure_turn_deg * kDeg) {
        continue;
      }
      const double u = f.turned_rad / total;
      const FrameFeatures feats = FeaturesAt(f, geometry, f.odom_heading_rad - e0 - m * u);
      FrameFeatures overlap;
      for (const auto& obs : feats.sectors) {
        if (anchor.times_seen(obs.sector) >= o.min_seen) overlap.sectors.push_back(obs);
      }
      if (static_cast<int>(overlap.sectors.size()) < o.min_overlap_sectors) continue;
      const AlignmentResult a = Align(overlap, anchor_match, o.alignment, false);
      const RefinedBearing rb = RefineBearing(a, o.bearing);
      if (!rb.valid || std::abs(rb.rotation_deg) > o.gate_deg) continue;
      const double sigma = rb.sigma_deg * kDeg;
      const double w = 1.0 / (sigma * sigma);
      suw += w * u * (-rb.rotation_deg * kDeg);
      suu += w * u * u;
      ++used;
    }
    out.corrections = used;
    if (!(suu > 0)) break;
    const double dm = suw / suu;
    m += dm;
    if (std::abs(dm) < o.convergence_deg * kDeg) break;
  }
  out.slope_rad = m;
  out.fitted = suu > 0;

  // 3. The corrected model.
  for (const ScanFrame& f : frames) {
    out.model.Add(FeaturesAt(f, geometry, f.odom_heading_rad - out.ErrorAt(f.turned_rad)));
  }
  out.error_rad = e0 + m;
  // A Brownian bridge is pinned at both ends; what is left is the error of m itself.
  if (out.fitted) out.error_sigma_rad = std::hypot(prior_sigma_rad, 1.0 / std::sqrt(suu));
  return out;
}

}  // namespace panoloc::core
