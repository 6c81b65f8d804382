#include "core/drift_correction.h"

#include <cmath>
#include <memory>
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
  } else if (!(body_window_deg > 0 && std::isfinite(body_window_deg))) {
    err << "drift.body_window_deg must be > 0, got " << body_window_deg;
  } else if (min_seen < 1) {
    err << "drift.min_seen must be >= 1, got " << min_seen;
  } else if (min_overlap_sectors < 1) {
    err << "drift.min_overlap_sectors must be >= 1, got " << min_overlap_sectors;
  } else if (min_corrections < 1) {
    err << "drift.min_corrections must be >= 1, got " << min_corrections;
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

  // 1. Anchor frames: the first frames, at the error carried over from earlier scans.
  struct Anchor {
    FrameFeatures features;
    double turned_rad;
  };
  std::vector<Anchor> anchors;
  for (const ScanFrame& f : frames) {
    if (f.turned_rad <= o.anchor_turn_deg * kDeg)
      anchors.push_back({FeaturesAt(f, geometry, f.odom_heading_rad - e0), f.turned_rad});
  }

  // 2. Loop closure. Each late frame is compared with a model of the anchor frames taken at
  // about its body heading; e(u) - e0 = -(refined rotation) there; fit m in e = e0 + m u.
  struct Closure {
    const ScanFrame* frame;
    PanoramaModel anchor;
    std::unique_ptr<MatchModel> match;
    double anchor_u;  // the anchor frames' mean turned / total
  };
  std::vector<Closure> closures;
  if (total >= o.min_total_turn_deg * kDeg) {
    for (const ScanFrame& f : frames) {
      if (f.turned_rad < total - o.closure_turn_deg * kDeg) continue;
      Closure c{&f, {}, nullptr, 0.0};
      int added = 0;
      for (const Anchor& a : anchors) {
        const double d = std::remainder(f.turned_rad - a.turned_rad, 2 * std::numbers::pi);
        if (std::abs(d) <= o.body_window_deg * kDeg) {
          c.anchor.Add(a.features);
          c.anchor_u += a.turned_rad / total;
          ++added;
        }
      }
      if (added == 0) continue;
      c.anchor_u /= added;
      c.match = std::make_unique<MatchModel>(c.anchor, o.alignment);
      closures.push_back(std::move(c));
    }
  }
  // The anchor frames carry the drift of their own part of the turn (at e0 they are off by
  // m * anchor_u), so a late frame extracted at e0 + m u measures
  //   -rotation = m_true (u - anchor_u) - m u,
  // and m_true is the weighted least-squares fit of (-rotation + m u) on (u - anchor_u).
  double m = 0.0, fitted_suu = 0.0;  // fitted_suu: of the last accepted iteration
  for (int iteration = 0; iteration < o.max_iterations; ++iteration) {
    double suw = 0.0, suu = 0.0;
    int used = 0;
    for (const Closure& c : closures) {
      const ScanFrame& f = *c.frame;
      const double u = f.turned_rad / total;
      const FrameFeatures feats = FeaturesAt(f, geometry, f.odom_heading_rad - e0 - m * u);
      FrameFeatures overlap;
      for (const auto& obs : feats.sectors) {
        if (c.anchor.times_seen(obs.sector) >= o.min_seen) overlap.sectors.push_back(obs);
      }
      if (static_cast<int>(overlap.sectors.size()) < o.min_overlap_sectors) continue;
      const AlignmentResult a = Align(overlap, *c.match, o.alignment, false);
      const RefinedBearing rb = RefineBearing(a, o.bearing);
      if (!rb.valid || std::abs(rb.rotation_deg) > o.gate_deg) continue;
      const double sigma = rb.sigma_deg * kDeg;
      const double w = 1.0 / (sigma * sigma);
      const double x = u - c.anchor_u;
      suw += w * x * (-rb.rotation_deg * kDeg + m * u);
      suu += w * x * x;
      ++used;
    }
    // Too few frames closed the loop: refused at the first iteration; later, the last
    // accepted fit stands.
    if (iteration == 0 || used >= o.min_corrections) out.corrections = used;
    if (used < o.min_corrections || !(suu > 0)) break;
    fitted_suu = suu;
    const double dm = suw / suu - m;
    m += dm;
    if (std::abs(dm) < o.convergence_deg * kDeg) break;
  }
  out.slope_rad = m;
  out.fitted = fitted_suu > 0;

  // 3. The corrected model.
  for (const ScanFrame& f : frames) {
    out.model.Add(FeaturesAt(f, geometry, f.odom_heading_rad - out.ErrorAt(f.turned_rad)));
  }
  out.error_rad = e0 + m;
  // A Brownian bridge is pinned at both ends; what is left is the error of m itself.
  if (out.fitted) out.error_sigma_rad = std::hypot(prior_sigma_rad, 1.0 / std::sqrt(fitted_suu));
  return out;
}

}  // namespace panoloc::core
