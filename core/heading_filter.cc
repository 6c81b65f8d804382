#include "core/heading_filter.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kDegToRad = std::numbers::pi / 180.0;

// Standard normal CDF.
double Phi(double z) { return 0.5 * std::erfc(-z * std::numbers::sqrt2 / 2.0); }

}  // namespace

std::string HeadingFilterOptions::Validate() const {
  std::ostringstream err;
  if (num_bins < 8) {
    err << "heading_filter.num_bins must be >= 8, got " << num_bins;
  } else if (!(noise_per_rad >= 0.0 && std::isfinite(noise_per_rad))) {
    err << "heading_filter.noise_per_rad must be >= 0, got " << noise_per_rad;
  } else if (!(noise_per_step_deg >= 0.0 && std::isfinite(noise_per_step_deg))) {
    err << "heading_filter.noise_per_step_deg must be >= 0, got " << noise_per_step_deg;
  } else if (!(outlier_weight >= 0.0 && outlier_weight < 1.0)) {
    err << "heading_filter.outlier_weight must be in [0, 1), got " << outlier_weight;
  } else if (!(mode_window_deg > 0.0 && mode_window_deg <= 180.0)) {
    err << "heading_filter.mode_window_deg must be in (0, 180], got " << mode_window_deg;
  } else if (std::string e = bearing.Validate(); !e.empty()) {
    err << "heading_filter." << e;
  }
  return err.str();
}

HeadingFilter::HeadingFilter(const HeadingFilterOptions& options) : options_(options) {
  if (const std::string e = options_.Validate(); !e.empty()) {
    throw std::invalid_argument("HeadingFilter: " + e);
  }
  bin_width_ = kTwoPi / options_.num_bins;
  belief_.resize(options_.num_bins);
  scratch_.resize(options_.num_bins);
  Reset();
}

void HeadingFilter::Reset() { std::fill(belief_.begin(), belief_.end(), 1.0 / belief_.size()); }

void HeadingFilter::ResetTo(double heading_rad, double sigma_rad) {
  if (!(sigma_rad > 0.0)) throw std::invalid_argument("HeadingFilter::ResetTo: sigma_rad <= 0");
  const double s = std::max(sigma_rad, 0.25 * bin_width_);
  for (int b = 0; b < options_.num_bins; ++b) {
    const double delta = WrapRad(b * bin_width_ - heading_rad);
    belief_[b] = Phi((delta + 0.5 * bin_width_) / s) - Phi((delta - 0.5 * bin_width_) / s);
  }
  Normalize();
}

void HeadingFilter::Normalize() {
  double total = 0.0;
  for (double p : belief_) total += p;
  if (!(total > 0.0) || !std::isfinite(total)) {
    Reset();  // cannot happen with outlier_weight > 0; recover rather than propagate NaNs
    return;
  }
  const double inv = 1.0 / total;
  for (double& p : belief_) p *= inv;
}

void HeadingFilter::Predict(double delta_heading_rad) {
  const int n = options_.num_bins;
  const double shift = delta_heading_rad / bin_width_;  // bins
  const double sigma = (options_.noise_per_rad * std::abs(delta_heading_rad) +
                        options_.noise_per_step_deg * kDegToRad) /
                       bin_width_;  // bins
  // 1. Shift by linear interpolation: new[b] = (1 - f) old[b - k] + f old[b - k - 1].
  const double fl = std::floor(shift);
  const double f = shift - fl;
  const int k = static_cast<int>(((static_cast<long long>(fl) % n) + n) % n);
  for (int b = 0; b < n; ++b) {
    const int i0 = b < k ? b - k + n : b - k;  // (b - k) mod n
    const int i1 = i0 == 0 ? n - 1 : i0 - 1;
    scratch_[b] = (1.0 - f) * belief_[i0] + f * belief_[i1];
  }
  // 2. Blur with the rest of the variance.
  const double rest = sigma * sigma - f * (1.0 - f);
  if (rest <= 1e-12) {
    belief_.swap(scratch_);
    Normalize();
    return;
  }
  int half;
  if (rest <= 0.5) {
    half = 1;
    kernel_.assign({0.5 * rest, 1.0 - rest, 0.5 * rest});
  } else {
    const double s = std::sqrt(rest);
    half = std::min(static_cast<int>(std::ceil(4.0 * s)), n / 2);
    kernel_.resize(2 * half + 1);
    double total = 0.0;
    for (int j = -half; j <= half; ++j) {
      kernel_[j + half] = std::exp(-0.5 * j * j / rest);
      total += kernel_[j + half];
    }
    for (double& w : kernel_) w /= total;
  }
  // Bins whose kernel does not wrap read scratch_ directly (the same products and sums).
  const double* kernel = kernel_.data();
  const double* in = scratch_.data();
  for (int b = 0; b < n; ++b) {
    double sum = 0.0;
    if (b >= half && b + half < n) {
      for (int j = -half; j <= half; ++j) sum += kernel[j + half] * in[b - j];
    } else {
      for (int j = -half; j <= half; ++j) sum += kernel[j + half] * in[((b - j) % n + n) % n];
    }
    belief_[b] = sum;
  }
  Normalize();
}

bool HeadingFilter::Update(std::span<const double> offset_log_likelihood, double odom_heading_rad,
                           double temperature, std::optional<double> outlier_weight,
                           std::optional<double> snr) {
  BearingRefinementOptions bearing = options_.bearing;
  if (!(temperature > 0.0 && std::isfinite(temperature))) {
    throw std::invalid_argument("HeadingFilter::Update: temperature must be > 0");
  }
  bearing.temperature = temperature;
  BearingModes(offset_log_likelihood, snr, bearing, &modes_);
  return UpdateWithModes(modes_, odom_heading_rad, outlier_weight);
}

double HeadingFilter::ModesLikelihood(std::span<const BearingMode> modes, double odom_heading_rad) {
  const int n = options_.num_bins;
  const double half_bin = 0.5 * bin_width_;
  std::fill(scratch_.begin(), scratch_.end(), 0.0);
  for (const BearingMode& m : modes) {
    const double mean = odom_heading_rad + m.rotation_rad;
    const double s = std::max(m.sigma_rad, 1e-6);
    // Bins beyond 8 sigma get nothing; with a wide mode that is the whole circle. A bin's
    // lower edge is its predecessor's upper one (unless the wrap lies between them), so each
    // edge's Phi is computed once.
    const double reach = 8.0 * s + half_bin;
    double prev_delta = 0.0, prev_upper = 0.0;
    bool have_prev = false;
    auto visit = [&](int b) {
      const double delta = WrapRad(b * bin_width_ - mean);
      if (std::abs(delta) > reach) {
        have_prev = false;
        return;
      }
      const double upper = Phi((delta + half_bin) / s);
      const double lower = have_prev && std::abs(delta - prev_delta - bin_width_) < 1e-9
                               ? prev_upper
                               : Phi((delta - half_bin) / s);
      scratch_[b] += m.weight * (upper - lower);
      prev_delta = delta;
      prev_upper = upper;
      have_prev = true;
    };
    // (Within a million radians the bins' positions are known to far better than a bin.)
    if (!(std::abs(mean) < 1e6 && reach + 3.0 * bin_width_ < 0.5 * kTwoPi)) {
      for (int b = 0; b < n; ++b) visit(b);
      continue;
    }
    // Only the bins within reach and one more on each side (outside it, so that the first
    // visited bin starts a run as it does in the scan of every bin): the same sums.
    const double first = std::floor((mean - reach) / bin_width_) - 1.0;
    const int count = static_cast<int>(std::ceil((mean + reach) / bin_width_) + 1.0 - first) + 1;
    int b = static_cast<int>(std::fmod(first, static_cast<double>(n)));
    if (b < 0) b += n;
    for (int i = 0; i < count; ++i) {
      if (b == n) b = 0;
      if (b == 0) have_prev = false;  // the scan of every bin starts here
      visit(b++);
    }
  }
  double total = 0.0;
  for (double l : scratch_) total += l;
  return total;
}

bool HeadingFilter::UpdateWithModes(std::span<const BearingMode> modes, double odom_heading_rad,
                                    std::optional<double> outlier_weight, double frame_weight) {
  if (modes.empty()) return false;
  const double w = outlier_weight.value_or(options_.outlier_weight);
  if (!(w >= 0.0 && w < 1.0)) {
    throw std::invalid_argument("HeadingFilter::UpdateWithModes: outlier_weight must be in [0, 1)");
  }
  if (!(frame_weight >= 0.0 && frame_weight <= 1.0)) {
    throw std::invalid_argument("HeadingFilter::UpdateWithModes: frame_weight must be in [0, 1]");
  }
  if (frame_weight == 0.0) return false;
  const int n = options_.num_bins;
  const double total = ModesLikelihood(modes, odom_heading_rad);
  if (!(total > 0.0)) return false;
  const double scale = (1.0 - w) / total;
  const double floor = w / n;
  if (frame_weight == 1.0) {
    for (int b = 0; b < n; ++b) belief_[b] *= scale * scratch_[b] + floor;
  } else {
    for (int b = 0; b < n; ++b) belief_[b] *= std::pow(scale * scratch_[b] + floor, frame_weight);
  }
  Normalize();
  return true;
}

double HeadingFilter::PredictiveRatio(std::span<const double> offset_log_likelihood,
                                      double odom_heading_rad, double temperature,
                                      std::optional<double> snr) {
  if (!(temperature > 0.0 && std::isfinite(temperature))) {
    throw std::invalid_argument("HeadingFilter::PredictiveRatio: temperature must be > 0");
  }
  BearingRefinementOptions bearing = options_.bearing;
  bearing.temperature = temperature;
  BearingModes(offset_log_likelihood, snr, bearing, &modes_);
  if (modes_.empty()) return 1.0;
  const double total = ModesLikelihood(modes_, odom_heading_rad);
  if (!(total > 0.0)) return 1.0;
  double p = 0.0;
  for (int b = 0; b < options_.num_bins; ++b) p += belief_[b] * scratch_[b];
  return options_.num_bins * p / total;
}

HeadingEstimate HeadingFilter::Estimate() const {
  const int n = options_.num_bins;
  HeadingEstimate e;
  double c = 0.0, s = 0.0;
  int best = 0;
  for (int b = 0; b < n; ++b) {
    c += belief_[b] * std::cos(b * bin_width_);
    s += belief_[b] * std::sin(b * bin_width_);
    if (belief_[b] > belief_[best]) best = b;
  }
  e.max_posterior = belief_[best];
  e.mean_rad = WrapRad(std::atan2(s, c));
  const double r = std::hypot(c, s);
  e.sigma_rad =
      r > 1e-12 ? std::sqrt(-2.0 * std::log(std::min(r, 1.0))) : std::sqrt(-2.0 * std::log(1e-12));
  // The window around the highest bin.
  const int half = std::min(
      n / 2,
      static_cast<int>(std::floor(options_.mode_window_deg * kDegToRad / bin_width_ + 1e-9)));
  double mc = 0.0, ms = 0.0, mass = 0.0;
  for (int j = -half; j <= half; ++j) {
    if (2 * half + 1 > n && j == half) break;  // a full-circle window: count each bin once
    const double p = belief_[((best + j) % n + n) % n];
    mc += p * std::cos(j * bin_width_);
    ms += p * std::sin(j * bin_width_);
    mass += p;
  }
  e.mode_mass = mass;
  e.heading_rad = WrapRad(best * bin_width_ + std::atan2(ms, mc));
  const double mr = mass > 0.0 ? std::hypot(mc, ms) / mass : 0.0;
  e.mode_sigma_rad = mr > 1e-12 ? std::sqrt(-2.0 * std::log(std::min(mr, 1.0)))
                                : std::sqrt(-2.0 * std::log(1e-12));
  return e;
}

}  // namespace panoloc::core
