#ifndef PANOLOC_CORE_BEARING_UNCERTAINTY_H_
#define PANOLOC_CORE_BEARING_UNCERTAINTY_H_

// What one frame's alignment says about its own bearing (beyond the paper): a standard
// deviation that counts the other peaks of the alignment cost curve, and a flag when another
// peak is nearly as likely (two peaks, or a likely 180-degree flip in a room that looks alike
// both ways), so that a caller does not take a confident wrong bearing.
//
// The curve's modes (BearingModes: every local maximum, weighted by its Laplace evidence at the
// refinement's temperature) are a mixture over the rotation. With b the heaviest mode:
//   alternative_weight = sum of the weights of the modes at least `separation_deg` from b
//   sigma_deg = sqrt(sum_i w_i (sigma_i^2 + d_i^2) + floor^2), d_i = mode i's distance from b
// (the mixture's spread about b; a single sharp peak gives its own sigma). `ambiguous` when
// alternative_weight >= ambiguous_weight; `likely_flip` when, in addition, the heaviest
// alternative lies within flip_window_deg of 180 degrees from b.

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/bearing_refinement.h"

namespace panoloc::core {

struct BearingUncertaintyOptions {
  BearingRefinementOptions bearing;
  double separation_deg = 45.0;    // modes this far from the best are alternatives, (0, 180]
  double ambiguous_weight = 0.05;  // (0, 1)
  double flip_window_deg = 30.0;   // [0, 90]
  // Added in quadrature: what the curve cannot see (sector quantisation and the view's
  // parallax), degrees, >= 0.
  double sigma_floor_deg = 0.5;
  std::string Validate() const;
};

struct BearingUncertainty {
  bool valid = false;
  double rotation_deg = 0.0;              // the heaviest mode (odometry -> spot frame), (-180, 180]
  double sigma_deg = 0.0;                 // the mixture's spread about it, with the floor
  double mode_sigma_deg = 0.0;            // the heaviest mode's own sigma
  double alternative_weight = 0.0;        // [0, 1]
  double alternative_rotation_deg = 0.0;  // the heaviest alternative (when weight > 0)
  bool ambiguous = false;
  bool likely_flip = false;
  int modes = 0;
};

// Throws std::invalid_argument for invalid options. An invalid alignment gives valid = false.
BearingUncertainty MeasureBearingUncertainty(const AlignmentResult& alignment,
                                             const BearingUncertaintyOptions& options);
// The same from an alignment cost curve (kNumSectors values) and its SNR.
BearingUncertainty MeasureBearingUncertainty(std::span<const double> offset_log_likelihood,
                                             std::optional<double> snr,
                                             const BearingUncertaintyOptions& options);
// The same from modes already computed (BearingModes' output, perhaps widened, perhaps the
// mixture of several spots' modes with their weights scaled): the heaviest mode is b above, the
// weights need not sum to 1. No modes (or no positive weight): valid = false.
BearingUncertainty SummarizeBearingModes(std::span<const BearingMode> modes,
                                         const BearingUncertaintyOptions& options);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_BEARING_UNCERTAINTY_H_
