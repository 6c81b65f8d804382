#include "core/appearance_model.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace panoloc::core {
namespace {

// sqrt(pi / 2): turns a mean absolute deviation into a Gaussian sigma.
constexpr double kMadToSigma = 1.2533141373155003;

// Minimum (want_max = false) or maximum of the quadratic over [lo, d], d >= lo.
double Extremum(const Eigen::Vector3d& q, double lo, double d, bool want_max) {
  double a = EvaluateQuadratic(q, lo), b = EvaluateQuadratic(q, d);
  double best = want_max ? std::max(a, b) : std::min(a, b);
  // An interior vertex is a minimum when c2 > 0 and a maximum when c2 < 0.
  if ((want_max && q[2] < 0.0) || (!want_max && q[2] > 0.0)) {
    const double v = -q[1] / (2.0 * q[2]);
    if (v > lo && v < d) {
      const double fv = EvaluateQuadratic(q, v);
      best = want_max ? std::max(best, fv) : std::min(best, fv);
    }
  }
  return best;
}

Eigen::Vector3d LeastSquaresQuadratic(const Eigen::MatrixX3d& design, const Eigen::VectorXd& y) {
  return design.colPivHouseholderQr().solve(y);
}

bool FiniteVector(const Eigen::Vector3d& v) { return v.allFinite(); }

}  // namespace

double EvaluateQuadratic(const Eigen::Vector3d& q, double d) {
  return q[0] + d * (q[1] + d * q[2]);
}

std::string AppearanceModelOptions::Validate() const {
  std::ostringstream err;
  if (min_samples < 3) {
    err << "appearance.min_samples must be >= 3, got " << min_samples;
  } else if (!(min_distance_span_m > 0.0)) {
    err << "appearance.min_distance_span_m must be > 0, got " << min_distance_span_m;
  } else if (!(extrapolation_margin_m >= 0.0 && std::isfinite(extrapolation_margin_m))) {
    err << "appearance.extrapolation_margin_m must be >= 0, got " << extrapolation_margin_m;
  } else if (!(min_confidence_spread > 0.0)) {
    err << "appearance.min_confidence_spread must be > 0, got " << min_confidence_spread;
  } else if (!(min_bearing_sigma_deg > 0.0)) {
    err << "appearance.min_bearing_sigma_deg must be > 0, got " << min_bearing_sigma_deg;
  } else if (!(max_bearing_sigma_deg >= min_bearing_sigma_deg &&
               std::isfinite(max_bearing_sigma_deg))) {
    err << "appearance.max_bearing_sigma_deg must be >= appearance.min_bearing_sigma_deg ("
        << min_bearing_sigma_deg << "), got " << max_bearing_sigma_deg;
  } else if (!(confidence_outlier_weight >= 0.0 && confidence_outlier_weight < 1.0)) {
    err << "appearance.confidence_outlier_weight must be in [0, 1), got "
        << confidence_outlier_weight;
  } else if (!(confidence_range > 0.0 && std::isfinite(confidence_range))) {
    err << "appearance.confidence_range must be > 0, got " << confidence_range;
  } else if (!(default_params.min_distance_m >= 0.0 &&
               default_params.max_distance_m > default_params.min_distance_m &&
               std::isfinite(default_params.max_distance_m))) {
    err << "appearance.default_params: need 0 <= min_distance_m < max_distance_m, got ["
        << default_params.min_distance_m << ", " << default_params.max_distance_m << "]";
  } else if (!FiniteVector(default_params.confidence) ||
             !FiniteVector(default_params.confidence_spread) ||
             !FiniteVector(default_params.bearing_sigma_deg)) {
    err << "appearance.default_params: coefficients must be finite";
  }
  return err.str();
}

AppearanceModel::AppearanceModel() : AppearanceModel(AppearanceModelOptions{}.default_params) {}

AppearanceModel::AppearanceModel(const AppearanceParams& params,
                                 const AppearanceModelOptions& options)
    : params_(params), options_(options) {
  if (const std::string e = options_.Validate(); !e.empty()) {
    throw std::invalid_argument("AppearanceModel: " + e);
  }
  if (!(params_.min_distance_m >= 0.0 && params_.max_distance_m >= params_.min_distance_m &&
        std::isfinite(params_.max_distance_m)) ||
      !FiniteVector(params_.confidence) || !FiniteVector(params_.confidence_spread) ||
      !FiniteVector(params_.bearing_sigma_deg)) {
    throw std::invalid_argument(
        "AppearanceModel: params need finite coefficients and 0 <= min_distance_m <= "
        "max_distance_m");
  }
  eval_min_ = std::max(0.0, params_.min_distance_m - options_.extrapolation_margin_m);
  eval_max_ = params_.max_distance_m + options_.extrapolation_margin_m;
  if (eval_max_ <= eval_min_) eval_max_ = eval_min_ + 1e-6;
}

AppearanceModel AppearanceModel::Fit(std::span<const AppearanceSample> samples,
                                     const AppearanceModelOptions& options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("AppearanceModel::Fit: " + e);
  }
  double lo = 0.0, hi = 0.0;
  for (size_t i = 0; i < samples.size(); ++i) {
    const AppearanceSample& s = samples[i];
    if (!(s.distance_m >= 0.0 && std::isfinite(s.distance_m) && std::isfinite(s.confidence) &&
          std::isfinite(s.bearing_error_deg))) {
      throw std::invalid_argument("AppearanceModel::Fit: sample " + std::to_string(i) +
                                  " has a negative or non-finite value");
    }
    lo = i == 0 ? s.distance_m : std::min(lo, s.distance_m);
    hi = i == 0 ? s.distance_m : std::max(hi, s.distance_m);
  }
  if (static_cast<int>(samples.size()) < options.min_samples ||
      hi - lo < options.min_distance_span_m) {
    return AppearanceModel(options.default_params, options);
  }
  const int n = static_cast<int>(samples.size());
  Eigen::MatrixX3d design(n, 3);
  Eigen::VectorXd conf(n), bearing(n);
  for (int i = 0; i < n; ++i) {
    const double d = samples[i].distance_m;
    design.row(i) << 1.0, d, d * d;
    conf[i] = samples[i].confidence;
    bearing[i] = kMadToSigma * std::abs(samples[i].bearing_error_deg);
  }
  AppearanceParams p;
  p.confidence = LeastSquaresQuadratic(design, conf);
  const Eigen::VectorXd residual = (conf - design * p.confidence).cwiseAbs() * kMadToSigma;
  p.confidence_spread = LeastSquaresQuadratic(design, residual);
  p.bearing_sigma_deg = LeastSquaresQuadratic(design, bearing);
  p.min_distance_m = lo;
  p.max_distance_m = hi;
  p.num_samples = n;
  return AppearanceModel(p, options);
}

double AppearanceModel::Clamp(double d) const { return std::clamp(d, eval_min_, eval_max_); }

double AppearanceModel::ExpectedConfidence(double distance_m) const {
  const double c = Extremum(params_.confidence, eval_min_, Clamp(distance_m), false);
  return std::clamp(c, 0.0, options_.confidence_range);
}

double AppearanceModel::ConfidenceSpread(double distance_m) const {
  return std::max(options_.min_confidence_spread,
                  EvaluateQuadratic(params_.confidence_spread, Clamp(distance_m)));
}

double AppearanceModel::BearingSigmaDeg(double distance_m) const {
  const double s = Extremum(params_.bearing_sigma_deg, eval_min_, Clamp(distance_m), true);
  return std::clamp(s, options_.min_bearing_sigma_deg, options_.max_bearing_sigma_deg);
}

double AppearanceModel::Likelihood(double observed_confidence, double distance_m) const {
  const double mean = ExpectedConfidence(distance_m);
  const double spread = ConfidenceSpread(distance_m);
  const double z = (observed_confidence - mean) / spread;
  const double gauss = std::exp(-0.5 * z * z) / (spread * std::sqrt(2.0 * std::numbers::pi));
  const double w = options_.confidence_outlier_weight;
  return (1.0 - w) * gauss + w / options_.confidence_range;
}

double AppearanceModel::LogLikelihood(double observed_confidence, double distance_m) const {
  const double w = options_.confidence_outlier_weight;
  if (w > 0.0) return std::log(Likelihood(observed_confidence, distance_m));
  // No outlier floor: stay finite far in the tails.
  const double spread = ConfidenceSpread(distance_m);
  const double z = (observed_confidence - ExpectedConfidence(distance_m)) / spread;
  return -0.5 * z * z - std::log(spread * std::sqrt(2.0 * std::numbers::pi));
}

}  // namespace panoloc::core
