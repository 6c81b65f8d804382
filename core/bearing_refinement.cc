#include "core/bearing_refinement.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

namespace panoloc::core {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// The sub-sector peak of three consecutive curve values around a local maximum `m`
// (left neighbour `a`, right neighbour `c`).
struct PeakFitResult {
  double fraction;    // [-0.5, 0.5] sectors
  double peak_value;  // the fitted curve at the peak
  double curvature;   // 2m - a - c
};

PeakFitResult FitPeak(double a, double m, double c, PeakFit fit) {
  PeakFitResult r{0.0, m, 2.0 * m - a - c};
  if (!(r.curvature > 0.0)) return r;  // flat: no refinement
  if (fit == PeakFit::kParabola) {
    r.fraction = 0.5 * (c - a) / r.curvature;
    r.peak_value = m + (c - a) * (c - a) / (8.0 * r.curvature);
  } else {
    // Slope s from the lower neighbour: m - a when the peak leans right (c >= a), else m - c.
    const double s = c >= a ? m - a : m - c;
    if (s > 0.0) r.fraction = 0.5 * (c - a) / s;
    r.peak_value = m + 0.5 * std::abs(c - a);
  }
  r.fraction = std::clamp(r.fraction, -0.5, 0.5);
  return r;
}

double LaplaceSigmaDeg(double curvature, const BearingRefinementOptions& o) {
  if (!(curvature > 0.0)) return o.max_sigma_deg;
  return std::min(o.max_sigma_deg, kSectorWidthDeg * std::sqrt(o.temperature / curvature));
}

// The SNR inflation factor, capped so that sigma_0 * inflation <= max_sigma_deg.
double SnrInflation(std::optional<double> snr, double sigma0_deg,
                    const BearingRefinementOptions& o) {
  const double cap = std::max(1.0, o.max_sigma_deg / sigma0_deg);
  if (!snr.has_value() || *snr >= o.snr_reference) return 1.0;
  if (!(*snr > 1.0)) return cap;
  return std::min(cap, (o.snr_reference - 1.0) / (*snr - 1.0));
}

bool CurveIsUsable(std::span<const double> curve) {
  if (curve.size() != static_cast<size_t>(kNumSectors)) return false;
  return std::all_of(curve.begin(), curve.end(), [](double v) { return std::isfinite(v); });
}

}  // namespace

std::string BearingRefinementOptions::Validate() const {
  std::ostringstream err;
  if (!(temperature > 0.0 && std::isfinite(temperature))) {
    err << "bearing.temperature must be > 0, got " << temperature;
  } else if (!(min_sigma_deg > 0.0)) {
    err << "bearing.min_sigma_deg must be > 0, got " << min_sigma_deg;
  } else if (!(max_sigma_deg >= min_sigma_deg && std::isfinite(max_sigma_deg))) {
    err << "bearing.max_sigma_deg must be >= bearing.min_sigma_deg (" << min_sigma_deg << "), got "
        << max_sigma_deg;
  } else if (!(snr_reference > 1.0)) {
    err << "bearing.snr_reference must be > 1, got " << snr_reference;
  } else if (max_modes < 1) {
    err << "bearing.max_modes must be >= 1, got " << max_modes;
  } else if (!(min_mode_weight >= 0.0 && min_mode_weight < 1.0)) {
    err << "bearing.min_mode_weight must be in [0, 1), got " << min_mode_weight;
  }
  return err.str();
}

double WrapRad(double rad) {
  // fmod returns its argument unchanged within one turn: no call needed there.
  double r = std::abs(rad) < 2.0 * std::numbers::pi ? rad : std::fmod(rad, 2.0 * std::numbers::pi);
  if (r <= -std::numbers::pi) r += 2.0 * std::numbers::pi;
  if (r > std::numbers::pi) r -= 2.0 * std::numbers::pi;
  return r;
}

RefinedBearing RefineBearing(std::span<const double> curve, std::optional<double> snr,
                             const BearingRefinementOptions& options) {
  RefinedBearing r;
  if (!CurveIsUsable(curve)) return r;
  const int n = kNumSectors;
  const int b = static_cast<int>(std::max_element(curve.begin(), curve.end()) - curve.begin());
  const PeakFitResult p =
      FitPeak(curve[(b + n - 1) % n], curve[b], curve[(b + 1) % n], options.fit);
  r.valid = true;
  r.best_offset_sectors = b;
  r.fraction = p.fraction;
  r.offset_sectors = std::fmod(b + p.fraction + n, static_cast<double>(n));
  r.rotation_deg = WrapDeg(r.offset_sectors * kSectorWidthDeg);
  r.peak_log_likelihood = p.peak_value;
  r.curvature = p.curvature;
  r.laplace_sigma_deg = LaplaceSigmaDeg(p.curvature, options);
  const double sigma0 = std::hypot(r.laplace_sigma_deg, options.min_sigma_deg);
  r.snr_inflation = SnrInflation(snr, sigma0, options);
  r.sigma_deg = std::min(options.max_sigma_deg, sigma0 * r.snr_inflation);
  return r;
}

RefinedBearing RefineBearing(const AlignmentResult& alignment,
                             const BearingRefinementOptions& options) {
  if (!alignment.valid) return RefinedBearing{};
  return RefineBearing(alignment.offset_log_likelihood, alignment.snr, options);
}

bool HasBearingModes(std::span<const double> curve) {
  if (!CurveIsUsable(curve)) return false;
  const int n = kNumSectors;
  for (int d = 0; d < n; ++d) {
    const double a = curve[d == 0 ? n - 1 : d - 1], m = curve[d], c = curve[d == n - 1 ? 0 : d + 1];
    if (m >= a && m > c) return true;  // BearingModes' local maximum
  }
  return false;
}

void BearingModes(std::span<const double> curve, std::optional<double> snr,
                  const BearingRefinementOptions& options, std::vector<BearingMode>* out) {
  out->clear();
  if (!CurveIsUsable(curve)) return;
  const int n = kNumSectors;
  // Pass 1: local maxima (a plateau counts once, at its last sample; a flat curve has none),
  // with their log evidence temporarily in `weight` and sigma_L (degrees) in `sigma_rad`.
  double best_log_evidence = -std::numeric_limits<double>::infinity();
  for (int d = 0; d < n; ++d) {
    const double a = curve[d == 0 ? n - 1 : d - 1], m = curve[d], c = curve[d == n - 1 ? 0 : d + 1];
    if (!(m >= a && m > c)) continue;
    const PeakFitResult p = FitPeak(a, m, c, options.fit);
    const double sigma_l = LaplaceSigmaDeg(p.curvature, options);
    BearingMode mode;
    mode.rotation_rad = WrapRad((d + p.fraction) * kSectorWidthDeg * kDegToRad);
    mode.sigma_rad = sigma_l;  // degrees for now; finished in pass 2
    mode.weight = p.peak_value / options.temperature + std::log(sigma_l);
    best_log_evidence = std::max(best_log_evidence, mode.weight);
    out->push_back(mode);
  }
  if (out->empty()) return;
  // Pass 2: normalise, drop light modes, keep the heaviest, finish the sigmas.
  double total = 0.0;
  for (BearingMode& m : *out) {
    m.weight = std::exp(m.weight - best_log_evidence);
    total += m.weight;
  }
  for (BearingMode& m : *out) m.weight /= total;
  std::sort(out->begin(), out->end(),
            [](const BearingMode& x, const BearingMode& y) { return x.weight > y.weight; });
  size_t keep = 1;
  while (keep < out->size() && keep < static_cast<size_t>(options.max_modes) &&
         (*out)[keep].weight >= options.min_mode_weight) {
    ++keep;
  }
  out->resize(keep);
  total = 0.0;
  for (const BearingMode& m : *out) total += m.weight;
  for (BearingMode& m : *out) {
    m.weight /= total;
    const double sigma0 = std::hypot(m.sigma_rad, options.min_sigma_deg);
    const double sigma_deg =
        std::min(options.max_sigma_deg, sigma0 * SnrInflation(snr, sigma0, options));
    m.sigma_rad = sigma_deg * kDegToRad;
  }
}

}  // namespace panoloc::core
