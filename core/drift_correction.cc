#include "core/drift_correction.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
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

// Where a turn falls among the knots: the interval k (knots k and k + 1) and the weight of
// knot k + 1 in the linear interpolation.
struct KnotPosition {
  int k = 0;
  double a = 0.0;
};

KnotPosition Locate(const std::vector<double>& knots, double turned_rad) {
  const int last = static_cast<int>(knots.size()) - 2;
  int k =
      static_cast<int>(std::upper_bound(knots.begin(), knots.end(), turned_rad) - knots.begin()) -
      1;
  k = std::clamp(k, 0, last);
  const double span = knots[k + 1] - knots[k];
  return {k, std::clamp((turned_rad - knots[k]) / span, 0.0, 1.0)};
}

// The smoother (DriftCorrectionOptions::smooth): fills the result's knots, starting from its
// line e0 + m u. Returns false (knots left empty) when no frame could be compared.
bool SmoothScanError(std::span<const ScanFrame> frames, const ScanGeometry& geometry,
                     const DriftCorrectionOptions& o, DriftCorrectionResult* out) {
  const double total = out->total_turn_rad;
  const int intervals =
      std::max(1, static_cast<int>(std::ceil(total / (o.knot_spacing_deg * kDeg))));
  const int n = intervals + 1;
  std::vector<double> knots(n), x(n);
  for (int k = 0; k < n; ++k) {
    knots[k] = total * k / intervals;
    x[k] = out->ErrorAt(knots[k]);
  }
  std::vector<KnotPosition> where(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) where[i] = Locate(knots, frames[i].turned_rad);
  const auto estimate = [&](size_t i) {
    return (1 - where[i].a) * x[where[i].k] + where[i].a * x[where[i].k + 1];
  };
  const double floor_var = std::pow(o.min_sigma_deg * kDeg, 2);
  const double q = o.turn_noise * o.turn_noise;
  Eigen::MatrixXd h;
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(n);
  int used = 0, averaged = 0;
  for (int iteration = 0; iteration < o.smooth_iterations; ++iteration) {
    // Features at the current estimate; each interval's model and its frames' mean weights.
    std::vector<FrameFeatures> feats(frames.size());
    std::vector<PanoramaModel> models(intervals);
    std::vector<Eigen::VectorXd> mean_w(intervals, Eigen::VectorXd::Zero(n));
    std::vector<int> members(intervals, 0);
    for (size_t i = 0; i < frames.size(); ++i) {
      feats[i] = FeaturesAt(frames[i], geometry, frames[i].odom_heading_rad - estimate(i));
      const KnotPosition& p = where[i];
      models[p.k].Add(feats[i]);
      mean_w[p.k][p.k] += 1 - p.a;
      mean_w[p.k][p.k + 1] += p.a;
      ++members[p.k];
    }
    std::vector<std::unique_ptr<MatchModel>> match(intervals);
    std::vector<double> mid(intervals), mean_x(intervals, 0.0);
    for (int k = 0; k < intervals; ++k) {
      mid[k] = 0.5 * (knots[k] + knots[k + 1]);
      if (members[k] == 0) continue;
      mean_w[k] /= members[k];
      for (int j = 0; j < n; ++j) mean_x[k] += mean_w[k][j] * x[j];
      match[k] = std::make_unique<MatchModel>(models[k], o.alignment);
    }
    // Normal equations: the first knot pinned at e0, the random walk's increments, and the
    // frame-to-interval differences x_f - x_A = -rotation + (estimate_f - estimate_A).
    h = Eigen::MatrixXd::Zero(n, n);
    Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
    h(0, 0) += 1e12;
    b[0] += 1e12 * out->prior_error_rad;
    for (int k = 0; k + 1 < n; ++k) {
      const double w = 1.0 / (q * (knots[k + 1] - knots[k]));
      h(k, k) += w;
      h(k + 1, k + 1) += w;
      h(k, k + 1) -= w;
      h(k + 1, k) -= w;
    }
    used = 0;
    struct Pair {
      double w = 0.0, z = 0.0;  // sums of the weights and of weight x difference
      Eigen::VectorXd row;      // sum of weight x row
    };
    std::map<std::pair<int, int>, Pair> pairs;  // (the frame's interval, the model's interval)
    for (size_t i = 0; i < frames.size(); ++i) {
      const double t = frames[i].turned_rad;
      for (int k = 0; k < intervals; ++k) {
        if (!match[k] || k == where[i].k) continue;
        if (std::abs(std::remainder(t - mid[k], 2 * std::numbers::pi)) > o.smooth_window_deg * kDeg)
          continue;
        FrameFeatures overlap;
        for (const auto& obs : feats[i].sectors) {
          if (models[k].times_seen(obs.sector) >= o.min_seen) overlap.sectors.push_back(obs);
        }
        if (static_cast<int>(overlap.sectors.size()) < o.min_overlap_sectors) continue;
        const AlignmentResult a = Align(overlap, *match[k], o.alignment, false);
        const RefinedBearing rb = RefineBearing(a, o.bearing);
        if (!rb.valid || std::abs(rb.rotation_deg) > o.gate_deg) continue;
        const double w = 1.0 / std::max(std::pow(rb.sigma_deg * kDeg, 2), floor_var);
        Eigen::VectorXd row = -mean_w[k];
        row[where[i].k] += 1 - where[i].a;
        row[where[i].k + 1] += where[i].a;
        const double z = -rb.rotation_deg * kDeg + estimate(i) - mean_x[k];
        Pair& pair = pairs[{where[i].k, k}];
        if (pair.row.size() == 0) pair.row = Eigen::VectorXd::Zero(n);
        pair.w += w;
        pair.row += w * row;
        pair.z += w * z;
        ++used;
      }
    }
    if (used == 0) return false;
    // One difference per interval pair: the frames' weighted mean, whose error cannot fall below
    // the pair's parallax, which grows with the body heading between the two intervals.
    for (const auto& [key, pair] : pairs) {
      const double apart =
          std::abs(std::remainder(mid[key.first] - mid[key.second], 2 * std::numbers::pi));
      const double var = 1.0 / pair.w + std::pow(o.parallax_per_rad * apart, 2);
      const Eigen::VectorXd row = pair.row / pair.w;
      h.noalias() += row * row.transpose() / var;
      b.noalias() += (pair.z / pair.w) * row / var;
    }
    const Eigen::VectorXd next = h.ldlt().solve(b);
    double change = 0.0;
    for (int k = 0; k < n; ++k) {
      change = std::max(change, std::abs(next[k] - x[k]));
      x[k] = next[k];
    }
    // Re-extracting at a shifted heading moves scan-lines between sectors, so the solves jitter
    // by a few tenths of a degree about the fixed point instead of converging: the result is
    // the mean of the solves after the first (whose differences were taken at the line).
    if (iteration > 0 || o.smooth_iterations == 1) {
      sum += next;
      ++averaged;
    }
    if (change < o.convergence_deg * kDeg) break;
  }
  if (averaged > 0) {
    for (int k = 0; k < n; ++k) x[k] = sum[k] / averaged;
  }
  out->knot_turned_rad = knots;
  out->knot_error_rad = x;
  out->smoothed_differences = used;
  const Eigen::MatrixXd cov = h.ldlt().solve(Eigen::MatrixXd::Identity(n, n));
  out->slope_rad = x[n - 1] - out->prior_error_rad;
  out->smoothed_sigma_rad = std::sqrt(std::max(cov(n - 1, n - 1), 0.0));
  return true;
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
  } else if (!(knot_spacing_deg > 0 && std::isfinite(knot_spacing_deg))) {
    err << "drift.knot_spacing_deg must be > 0, got " << knot_spacing_deg;
  } else if (!(smooth_window_deg > 0 && std::isfinite(smooth_window_deg))) {
    err << "drift.smooth_window_deg must be > 0, got " << smooth_window_deg;
  } else if (!(turn_noise > 0 && std::isfinite(turn_noise))) {
    err << "drift.turn_noise must be > 0, got " << turn_noise;
  } else if (!(min_sigma_deg > 0 && std::isfinite(min_sigma_deg))) {
    err << "drift.min_sigma_deg must be > 0, got " << min_sigma_deg;
  } else if (!(parallax_per_rad >= 0 && std::isfinite(parallax_per_rad))) {
    err << "drift.parallax_per_rad must be >= 0, got " << parallax_per_rad;
  } else if (smooth_iterations < 1) {
    err << "drift.smooth_iterations must be >= 1, got " << smooth_iterations;
  } else if (std::string e = alignment.Validate(); !e.empty()) {
    err << "drift." << e;
  } else if (std::string e = bearing.Validate(); !e.empty()) {
    err << "drift." << e;
  }
  return err.str();
}

double DriftCorrectionResult::ErrorAt(double turned_rad) const {
  if (knot_turned_rad.size() >= 2) {
    const KnotPosition p = Locate(knot_turned_rad, turned_rad);
    return (1 - p.a) * knot_error_rad[p.k] + p.a * knot_error_rad[p.k + 1];
  }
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
  double sigma_m = out.fitted ? 1.0 / std::sqrt(fitted_suu) : 0.0;
  if (out.fitted && o.smooth && SmoothScanError(frames, geometry, o, &out)) {
    sigma_m = out.smoothed_sigma_rad;
  }

  // 3. The corrected model.
  for (const ScanFrame& f : frames) {
    out.model.Add(FeaturesAt(f, geometry, f.odom_heading_rad - out.ErrorAt(f.turned_rad)));
  }
  out.error_rad = out.ErrorAt(total);
  // A Brownian bridge is pinned at both ends; what is left is the error of the fit itself.
  if (out.fitted) out.error_sigma_rad = std::hypot(prior_sigma_rad, sigma_m);
  return out;
}

}  // namespace panoloc::core
