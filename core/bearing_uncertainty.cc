#include "core/bearing_uncertainty.h"

#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

std::string BearingUncertaintyOptions::Validate() const {
  std::ostringstream err;
  if (const std::string b = bearing.Validate(); !b.empty()) {
    err << b;
  } else if (!(separation_deg > 0 && separation_deg <= 180)) {
    err << "bearing_uncertainty.separation_deg must be in (0, 180], got " << separation_deg;
  } else if (!(ambiguous_weight > 0 && ambiguous_weight < 1)) {
    err << "bearing_uncertainty.ambiguous_weight must be in (0, 1), got " << ambiguous_weight;
  } else if (!(flip_window_deg >= 0 && flip_window_deg <= 90)) {
    err << "bearing_uncertainty.flip_window_deg must be in [0, 90], got " << flip_window_deg;
  } else if (!(sigma_floor_deg >= 0 && std::isfinite(sigma_floor_deg))) {
    err << "bearing_uncertainty.sigma_floor_deg must be >= 0, got " << sigma_floor_deg;
  }
  return err.str();
}

BearingUncertainty MeasureBearingUncertainty(const AlignmentResult& alignment,
                                             const BearingUncertaintyOptions& options) {
  if (!alignment.valid) {
    if (const std::string e = options.Validate(); !e.empty()) {
      throw std::invalid_argument("MeasureBearingUncertainty: " + e);
    }
    return {};
  }
  return MeasureBearingUncertainty(alignment.offset_log_likelihood, alignment.snr, options);
}

BearingUncertainty MeasureBearingUncertainty(std::span<const double> offset_log_likelihood,
                                             std::optional<double> snr,
                                             const BearingUncertaintyOptions& options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("MeasureBearingUncertainty: " + e);
  }
  BearingUncertainty u;
  if (offset_log_likelihood.size() != static_cast<size_t>(kNumSectors)) return u;
  std::vector<BearingMode> modes;
  BearingModes(offset_log_likelihood, snr, options.bearing, &modes);
  return SummarizeBearingModes(modes, options);
}

BearingUncertainty SummarizeBearingModes(std::span<const BearingMode> modes,
                                         const BearingUncertaintyOptions& options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("SummarizeBearingModes: " + e);
  }
  BearingUncertainty u;
  const BearingMode* heaviest = nullptr;
  for (const BearingMode& m : modes) {
    if (m.weight > 0 && std::isfinite(m.weight) && (!heaviest || m.weight > heaviest->weight)) {
      heaviest = &m;
    }
  }
  if (!heaviest) return u;
  const BearingMode& best = *heaviest;
  u.valid = true;
  u.modes = static_cast<int>(modes.size());
  u.rotation_deg = WrapDeg(best.rotation_rad / kDeg);
  u.mode_sigma_deg = best.sigma_rad / kDeg;
  double total = 0.0, second2 = 0.0, heaviest_alternative = 0.0;
  for (const BearingMode& m : modes) {
    if (!(m.weight > 0 && std::isfinite(m.weight))) continue;
    const double d = std::abs(WrapRad(m.rotation_rad - best.rotation_rad)) / kDeg;
    const double s = m.sigma_rad / kDeg;
    total += m.weight;
    second2 += m.weight * (s * s + d * d);
    if (&m != &best && d >= options.separation_deg) {
      u.alternative_weight += m.weight;
      if (m.weight > heaviest_alternative) {
        heaviest_alternative = m.weight;
        u.alternative_rotation_deg = WrapDeg(m.rotation_rad / kDeg);
      }
    }
  }
  second2 /= total;
  u.alternative_weight /= total;
  u.sigma_deg = std::sqrt(second2 + options.sigma_floor_deg * options.sigma_floor_deg);
  u.ambiguous = u.alternative_weight >= options.ambiguous_weight;
  u.likely_flip = u.ambiguous && heaviest_alternative > 0 &&
                  std::abs(std::abs(WrapDeg(u.alternative_rotation_deg - u.rotation_deg)) -
                           180.0) <= options.flip_window_deg;
  return u;
}

}  // namespace panoloc::core
