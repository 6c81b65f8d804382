#include "core/parallax_bearing.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "core/bearing_refinement.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr long kNever = std::numeric_limits<long>::min() / 2;

int Wrap(int s) {
  s %= kNumSectors;
  return s < 0 ? s + kNumSectors : s;
}

// The equiangular (V) fit of a peak through three values: the peak's offset from the middle one,
// in [-0.5, 0.5].
double EquiangularFraction(double ym, double y0, double yp) {
  double f = 0.0;
  if (yp >= ym) {
    if (y0 > ym) f = (yp - ym) / (2.0 * (y0 - ym));
  } else if (y0 > yp) {
    f = (yp - ym) / (2.0 * (y0 - yp));
  }
  return std::clamp(f, -0.5, 0.5);
}

}  // namespace

std::string ParallaxBearingOptions::Validate() const {
  std::ostringstream err;
  if (const std::string u = uncertainty.Validate(); !u.empty()) {
    err << u;
  } else if (directions < 1 || directions > 3600) {
    err << "parallax_bearing.directions must be in [1, 3600], got " << directions;
  } else if (!(max_depth_ratio >= 0 && max_depth_ratio < 1)) {
    err << "parallax_bearing.max_depth_ratio must be in [0, 1), got " << max_depth_ratio;
  } else if (!(shift_penalty_nats >= 0 && std::isfinite(shift_penalty_nats))) {
    err << "parallax_bearing.shift_penalty_nats must be >= 0, got " << shift_penalty_nats;
  } else if (!(disagreement_weight >= 0 && std::isfinite(disagreement_weight))) {
    err << "parallax_bearing.disagreement_weight must be >= 0, got " << disagreement_weight;
  } else if (!(shift_sigma_weight >= 0 && std::isfinite(shift_sigma_weight))) {
    err << "parallax_bearing.shift_sigma_weight must be >= 0, got " << shift_sigma_weight;
  } else if (window_frames < 1) {
    err << "parallax_bearing.window_frames must be >= 1, got " << window_frames;
  } else if (const std::string f = features.Validate(); !scales.empty() && !f.empty()) {
    err << f;
  } else {
    for (const double s : scales) {
      if (!(s > 0.1 && s < 10)) {
        err << "parallax_bearing.scales must be in (0.1, 10), got " << s;
        break;
      }
    }
  }
  return err.str();
}

std::array<WarpArc, kNumSectors> WarpArcs(double alpha_rad, double max_depth_ratio) {
  std::array<WarpArc, kNumSectors> arcs{};
  if (!(max_depth_ratio > 0)) return arcs;
  // Step of unit length toward a = (cos alpha, sin alpha); the scene point seen at azimuth
  // theta lies on the ray a + t u, u = (cos theta, sin theta), t > 0, at depth |a + t u| from the
  // spot. nu = 1 / depth <= max_depth_ratio: depth >= R. The ray's points with depth >= R are
  // t >= t0, the larger root of |a + t u|^2 = R^2; their azimuths seen from the spot run from
  // theta (t -> infinity) toward alpha, and end at the azimuth of a + t0 u.
  const double r = 1.0 / max_depth_ratio;
  const double ax = std::cos(alpha_rad), ay = std::sin(alpha_rad);
  for (int j = 0; j < kNumSectors; ++j) {
    const double theta = (j + 0.5) * kSectorWidthDeg * kDeg;
    const double ux = std::cos(theta), uy = std::sin(theta);
    const double ua = ux * ax + uy * ay;
    const double t0 = -ua + std::sqrt(std::max(0.0, ua * ua - 1.0 + r * r));
    const double end = std::atan2(ay + t0 * uy, ax + t0 * ux);
    const double shift = WrapRad(end - theta) / kDeg;
    arcs[j].step = shift >= 0 ? 1 : -1;
    arcs[j].length = static_cast<int>(std::floor(std::abs(shift) / kSectorWidthDeg + 0.5));
  }
  return arcs;
}

ParallaxBearing EstimateParallaxBearing(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, kNumSectors, Eigen::RowMajor>>&
        log_corr,
    std::span<const int> observed_sectors, const ParallaxBearingOptions& options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("EstimateParallaxBearing: " + e);
  }
  if (static_cast<size_t>(log_corr.rows()) != observed_sectors.size()) {
    throw std::invalid_argument("EstimateParallaxBearing: " + std::to_string(log_corr.rows()) +
                                " rows for " + std::to_string(observed_sectors.size()) +
                                " observed sectors");
  }
  for (const int o : observed_sectors) {
    if (o < 0 || o >= kNumSectors) {
      throw std::invalid_argument("EstimateParallaxBearing: observed sector " + std::to_string(o) +
                                  " outside [0, 80)");
    }
  }
  ParallaxBearing out;
  const int m = static_cast<int>(observed_sectors.size());
  if (m == 0) return out;
  const double lambda = options.shift_penalty_nats;
  const double temperature = options.uncertainty.bearing.temperature;
  const int nd = options.directions;

  std::vector<double> rigid(kNumSectors, 0.0);
  for (int i = 0; i < m; ++i) {
    for (int psi = 0; psi < kNumSectors; ++psi) {
      rigid[psi] += log_corr(i, Wrap(observed_sectors[i] + psi));
    }
  }
  // score[a][psi]
  std::vector<double> score(static_cast<size_t>(nd) * kNumSectors, 0.0);
  for (int a = 0; a < nd; ++a) {
    const auto arcs = WarpArcs(2 * std::numbers::pi * a / nd, options.max_depth_ratio);
    for (int psi = 0; psi < kNumSectors; ++psi) {
      double sum = 0.0;
      for (int i = 0; i < m; ++i) {
        const int j = Wrap(observed_sectors[i] + psi);
        const WarpArc& arc = arcs[j];
        double best = log_corr(i, j);
        for (int k = 1; k <= arc.length; ++k) {
          best = std::max(best, log_corr(i, Wrap(j + arc.step * k)) - lambda * k);
        }
        sum += best;
      }
      score[static_cast<size_t>(a) * kNumSectors + psi] = sum;
    }
  }
  out.rotation_log_likelihood.assign(kNumSectors, -std::numeric_limits<double>::infinity());
  out.marginal_log_likelihood.assign(kNumSectors, 0.0);
  int best_a = 0, best_psi = 0;
  double best_score = -std::numeric_limits<double>::infinity();
  for (int psi = 0; psi < kNumSectors; ++psi) {
    double top = -std::numeric_limits<double>::infinity();
    for (int a = 0; a < nd; ++a) {
      const double s = score[static_cast<size_t>(a) * kNumSectors + psi];
      top = std::max(top, s);
      if (s > best_score) best_score = s, best_a = a, best_psi = psi;
    }
    out.rotation_log_likelihood[psi] = top;
    double sum = 0.0;
    for (int a = 0; a < nd; ++a) {
      sum += std::exp((score[static_cast<size_t>(a) * kNumSectors + psi] - top) / temperature);
    }
    out.marginal_log_likelihood[psi] = top + temperature * std::log(sum / nd);
  }
  if (!std::isfinite(best_score)) return out;

  // Each observed sector's learned match at the best (alpha, psi), held fixed while the whole
  // correspondence shifts by -1, 0, +1 sectors: the sub-sector fraction.
  const auto arcs = WarpArcs(2 * std::numbers::pi * best_a / nd, options.max_depth_ratio);
  double fm = 0.0, f0 = 0.0, fp = 0.0, shift_sum = 0.0;
  for (int i = 0; i < m; ++i) {
    const int j = Wrap(observed_sectors[i] + best_psi);
    const WarpArc& arc = arcs[j];
    int c = j, kbest = 0;
    double best = log_corr(i, j);
    for (int k = 1; k <= arc.length; ++k) {
      const double v = log_corr(i, Wrap(j + arc.step * k)) - lambda * k;
      if (v > best) best = v, c = Wrap(j + arc.step * k), kbest = k;
    }
    shift_sum += kbest;
    fm += log_corr(i, Wrap(c - 1));
    f0 += log_corr(i, c);
    fp += log_corr(i, Wrap(c + 1));
  }
  const double fraction = EquiangularFraction(fm, f0, fp);

  out.valid = true;
  out.observed_sectors = m;
  out.best_offset_sectors = best_psi;
  out.rotation_deg = WrapDeg((best_psi + fraction) * kSectorWidthDeg);
  out.movement_direction_deg = WrapDeg(360.0 * best_a / nd);
  out.mean_shift_sectors = shift_sum / m;
  const RefinedBearing rb = RefineBearing(rigid, std::nullopt, options.uncertainty.bearing);
  out.rigid_rotation_deg = rb.valid ? rb.rotation_deg : 0.0;
  out.warp_gain_nats = best_score - *std::max_element(rigid.begin(), rigid.end());
  out.uncertainty =
      MeasureBearingUncertainty(out.marginal_log_likelihood, std::nullopt, options.uncertainty);
  // The rigid alignment half a turn (or at least separation_deg) away: one of the two is wrong,
  // and the frame does not say which as far as the curve knows.
  const double dispute = std::abs(WrapDeg(out.rotation_deg - out.rigid_rotation_deg));
  if (rb.valid && out.uncertainty.valid && dispute >= options.uncertainty.separation_deg) {
    BearingUncertainty& u = out.uncertainty;
    if (u.alternative_weight < options.uncertainty.ambiguous_weight) {
      u.alternative_weight = options.uncertainty.ambiguous_weight;
      u.alternative_rotation_deg = out.rigid_rotation_deg;
    }
    u.ambiguous = true;
    u.likely_flip = std::abs(std::abs(WrapDeg(u.alternative_rotation_deg - u.rotation_deg)) -
                             180.0) <= options.uncertainty.flip_window_deg;
  }
  out.parallax_sigma_deg = std::hypot(
      options.disagreement_weight * std::abs(WrapDeg(out.rotation_deg - out.rigid_rotation_deg)),
      options.shift_sigma_weight * out.mean_shift_sectors * kSectorWidthDeg);
  out.sigma_deg =
      std::hypot(out.uncertainty.valid ? out.uncertainty.sigma_deg : 0.0, out.parallax_sigma_deg);
  return out;
}

ParallaxBearingTracker::ParallaxBearingTracker(const ParallaxBearingOptions& options)
    : options_(options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("ParallaxBearingTracker: " + e);
  }
  Reset();
}

void ParallaxBearingTracker::Reset() {
  pool_.setZero();
  seen_at_.fill(kNever);
  frame_ = 0;
}

ParallaxBearing ParallaxBearingTracker::Update(const FrameFeatures& features,
                                               const MatchModel& model) {
  if (!model.empty()) {
    for (const SectorObservation& s : features.sectors) {
      if (s.sector < 0 || s.sector >= kNumSectors) continue;
      float* row = pool_.row(s.sector).data();
      model.LogCorrelationAll(s.bins, row);
      for (const double scale : options_.scales) {
        std::array<float, kNumSectors> other;
        model.LogCorrelationAll(RescaledSignature(s, scale, options_.features), other.data());
        for (int k = 0; k < kNumSectors; ++k) row[k] = std::max(row[k], other[k]);
      }
      seen_at_[s.sector] = frame_;
    }
  }
  std::vector<int> sectors;
  for (int s = 0; s < kNumSectors; ++s) {
    if (seen_at_[s] > frame_ - options_.window_frames) sectors.push_back(s);
  }
  ++frame_;
  Eigen::Matrix<float, Eigen::Dynamic, kNumSectors, Eigen::RowMajor> rows(
      static_cast<Eigen::Index>(sectors.size()), kNumSectors);
  for (size_t i = 0; i < sectors.size(); ++i) {
    rows.row(static_cast<Eigen::Index>(i)) = pool_.row(sectors[i]);
  }
  return EstimateParallaxBearing(rows, sectors, options_);
}

}  // namespace panoloc::core
