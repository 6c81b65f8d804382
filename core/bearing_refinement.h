#ifndef PANOLOC_CORE_BEARING_REFINEMENT_H_
#define PANOLOC_CORE_BEARING_REFINEMENT_H_

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/alignment.h"

namespace panoloc::core {

// How the fractional offset is read from the best offset and its two circular neighbours.
enum class PeakFit {
  // A parabola through the three values; exact for a quadratic peak.
  kParabola,
  // Two lines of equal and opposite slope (a "V"), the steeper side through the lower
  // neighbour; exact for a peak of the form a - s |x - x0|. The summed log-correlation falls off
  // about linearly with the misalignment (each observed sector overlaps the learned one less),
  // and on the synthetic panoramas of core/testing this fit has about half the error of the
  // parabola (RMS 0.25 against 0.45 degrees over 180 views, integer alignment: 1.3).
  kEquiangular,
};

// Options of the sub-sector bearing and its per-frame uncertainty.
//
// The alignment cost curve L(d) (AlignmentResult::offset_log_likelihood, nats, d in sectors) is
// treated as a log-likelihood at a temperature T: p(d) ~ exp(L(d) / T). The summed
// log-correlations of neighbouring sectors and of consecutive frames are far from independent,
// so T > 1 flattens the curve to a calibrated width.
//
// Per-frame bearing standard deviation (degrees):
//   kappa   = 2 L(b) - L(b-1) - L(b+1)              curvature at the best offset b, nats/sector^2
//   sigma_L = 4.5 * sqrt(T / kappa)                   Laplace approximation of exp(L / T)
//   sigma_0 = sqrt(sigma_L^2 + min_sigma_deg^2)       floored smoothly
//   infl    = 1                                       if SNR >= snr_reference (or SNR unknown)
//             (snr_reference - 1) / (SNR - 1)         if 1 < SNR < snr_reference
//             infinite                                if SNR <= 1
//   sigma   = min(max_sigma_deg, sigma_0 * infl)
// With the defaults (T = 10) a view on the spot of a synthetic panorama (kappa ~ 800..2000)
// gets 0.5..0.8 degrees, close to the observed RMS error of the refined bearing; an unrelated
// scene (SNR ~ 1.02) gets tens of degrees.
struct BearingRefinementOptions {
  PeakFit fit = PeakFit::kEquiangular;
  double temperature = 10.0;    // nats of summed log-correlation per unit of log-likelihood, > 0
  double min_sigma_deg = 0.25;  // > 0
  double max_sigma_deg = 90.0;  // >= min_sigma_deg
  double snr_reference = 1.5;   // > 1; frames at or above it are not inflated
  // Modes (BearingModes): at most this many, and none whose weight is below min_mode_weight.
  int max_modes = 8;              // >= 1
  double min_mode_weight = 1e-3;  // in [0, 1)
  std::string Validate() const;
};

// The bearing of one frame relative to a spot, with sub-sector resolution.
struct RefinedBearing {
  bool valid = false;                // false for an empty or non-finite curve
  int best_offset_sectors = 0;       // the integer argmax of the curve, [0, 80)
  double fraction = 0.0;             // sub-sector correction, [-0.5, 0.5] sectors
  double offset_sectors = 0.0;       // best + fraction wrapped into [0, 80)
  double rotation_deg = 0.0;         // 4.5 * offset_sectors, in (-180, 180]: odometry -> spot frame
  double peak_log_likelihood = 0.0;  // the fitted curve's value at the refined peak, nats
  double curvature = 0.0;            // kappa above, nats per sector^2 (> 0 at a strict maximum)
  double laplace_sigma_deg = 0.0;    // sigma_L above (max_sigma_deg when kappa <= 0)
  double snr_inflation = 1.0;        // infl above (capped so that sigma <= max_sigma_deg)
  double sigma_deg = 0.0;            // the per-frame bearing standard deviation
};

// One peak of the curve as a Gaussian over the rotation (odometry -> spot frame): the mixture
// of a curve's modes, with weights summing to 1, approximates the normalised exp(L / T).
struct BearingMode {
  double rotation_rad = 0.0;  // (-pi, pi]
  double sigma_rad = 0.0;     // the mode's sigma (as RefinedBearing::sigma_deg, in radians)
  double weight = 0.0;        // (0, 1]
};

// Refines the best offset of `offset_log_likelihood` (kNumSectors values, index = offset).
// `snr` is the frame's SNR (equation 5); std::nullopt: not inflated.
RefinedBearing RefineBearing(std::span<const double> offset_log_likelihood,
                             std::optional<double> snr, const BearingRefinementOptions& options);
// The same on an alignment (its curve and SNR); invalid when the alignment is.
RefinedBearing RefineBearing(const AlignmentResult& alignment,
                             const BearingRefinementOptions& options);

// Every local maximum of the curve, refined as above and weighted by its Laplace evidence
// exp((L* - L*_max) / T) * sigma_L (L* the refined peak value), normalised; modes lighter than
// min_mode_weight are dropped and at most max_modes kept, heaviest first. A symmetric room
// gives two modes of about equal weight. `out` is cleared first (its capacity is reused); it is
// left empty for an invalid or flat curve.
void BearingModes(std::span<const double> offset_log_likelihood, std::optional<double> snr,
                  const BearingRefinementOptions& options, std::vector<BearingMode>* out);

// Whether BearingModes finds a mode in the curve (a valid curve with a local maximum), without
// computing them.
bool HasBearingModes(std::span<const double> offset_log_likelihood);

// Wraps radians into (-pi, pi].
double WrapRad(double rad);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_BEARING_REFINEMENT_H_
