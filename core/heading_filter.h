#ifndef PANOLOC_CORE_HEADING_FILTER_H_
#define PANOLOC_CORE_HEADING_FILTER_H_

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/bearing_refinement.h"

namespace panoloc::core {

// Options of the histogram filter over the robot's heading in one spot's frame.
//
// Predict: the belief is shifted by the odometry's heading change delta and blurred with a
// zero-mean noise of standard deviation noise_per_rad * |delta| + noise_per_step_deg (radians /
// degrees as named). The shift is a linear interpolation between the two nearest bins, whose own
// variance f (1 - f) (f the fractional shift, in bins^2) counts toward the noise; the rest is a
// symmetric kernel (3 taps while its variance is at most 0.5 bins^2, a sampled Gaussian above).
//
// Update: the curve's modes (BearingModes, a Gaussian mixture over the odometry -> spot rotation)
// are moved to headings (odometry heading + rotation) and integrated over each bin, normalised
// to a likelihood l_b that sums to 1, and mixed with a uniform: p_b = (1 - w) l_b + w / bins, so
// that no frame can drive any heading's belief to zero (w = outlier_weight).
struct HeadingFilterOptions {
  int num_bins = 360;               // bin b is centred on heading b * 360 / num_bins degrees
  double noise_per_rad = 0.1;       // odometry heading noise per radian turned, >= 0
  double noise_per_step_deg = 0.2;  // added to every Predict, >= 0
  double outlier_weight = 0.05;     // w above, in [0, 1)
  // Mode width (with its floor and SNR inflation) and the default temperature.
  BearingRefinementOptions bearing;
  // Heading (local mean) of Estimate(): the mean within this many degrees of the highest bin.
  double mode_window_deg = 45.0;  // in (0, 180]
  std::string Validate() const;
};

struct HeadingEstimate {
  // Circular mean within mode_window_deg of the highest bin: the estimate to steer by, also
  // when the belief has several modes. Radians, (-pi, pi], in the spot's frame.
  double heading_rad = 0.0;
  double mode_sigma_rad = 0.0;  // circular standard deviation within that window
  double mode_mass = 0.0;       // probability within that window, (0, 1]
  // Circular mean and standard deviation sqrt(-2 ln R) of the whole belief; the standard
  // deviation is large when the belief is uniform or split between distant modes.
  double mean_rad = 0.0;
  double sigma_rad = 0.0;
  double max_posterior = 0.0;  // probability of the highest bin
};

// A histogram filter over the heading of the robot in one spot's frame: predicted with the
// odometry's heading changes, updated with whole alignment cost curves, so that a single bad
// frame or the two equal peaks of a symmetric room do not throw the estimate. Starts uniform.
class HeadingFilter {
 public:
  explicit HeadingFilter(const HeadingFilterOptions& options = {});

  // Back to a uniform belief.
  void Reset();
  // A wrapped Gaussian belief around `heading_rad` (spot frame) with `sigma_rad` > 0.
  void ResetTo(double heading_rad, double sigma_rad);

  // The odometry heading changed by `delta_heading_rad` (CCW positive) since the last call.
  void Predict(double delta_heading_rad);

  // One frame's alignment cost curve (kNumSectors values, index = offset) taken at odometry
  // heading `odom_heading_rad`. `temperature` (> 0) overrides options.bearing.temperature, e.g.
  // raised away from the spot; `outlier_weight` overrides options.outlier_weight; `snr` (the
  // frame's equation (5)) inflates the modes' widths as in BearingRefinementOptions. A curve
  // that is invalid or flat leaves the belief unchanged; returns whether it was used.
  bool Update(std::span<const double> offset_log_likelihood, double odom_heading_rad,
              double temperature, std::optional<double> outlier_weight = std::nullopt,
              std::optional<double> snr = std::nullopt);
  // The same with modes already computed (and perhaps widened, e.g. by an appearance model's
  // bearing sigma at the robot's distance from the spot). Empty modes: unchanged, false.
  // `frame_weight` in [0, 1] tempers the frame: the belief is multiplied by p_b^frame_weight
  // (1: Bayes' rule; 0.25: a frame whose every bin ratio counts a quarter in log terms, e.g. an
  // ambiguous one, so that it cannot move the belief confidently; 0: unchanged, false).
  bool UpdateWithModes(std::span<const BearingMode> modes, double odom_heading_rad,
                       std::optional<double> outlier_weight = std::nullopt,
                       double frame_weight = 1.0);

  // How much better than a uniform belief the current belief predicts this frame:
  // num_bins * sum_b belief_b l_b, with l the frame's likelihood as Update computes it (before the
  // outlier mixture), normalised to sum to 1. 1 for a uniform belief; well above 1 when the
  // frame agrees with the belief; well below 1 when the belief sits where the frame says the
  // robot is not, e.g. after a kidnapping the odometry did not see. Does not change the belief.
  // Returns 1 for an invalid or flat curve.
  double PredictiveRatio(std::span<const double> offset_log_likelihood, double odom_heading_rad,
                         double temperature, std::optional<double> snr = std::nullopt);

  HeadingEstimate Estimate() const;

  // The belief, one probability per bin, summing to 1.
  const std::vector<double>& belief() const { return belief_; }
  double bin_width_rad() const { return bin_width_; }
  const HeadingFilterOptions& options() const { return options_; }

 private:
  void Normalize();
  // The modes' likelihood per bin into scratch_, unnormalised; returns its sum.
  double ModesLikelihood(std::span<const BearingMode> modes, double odom_heading_rad);

  HeadingFilterOptions options_;
  double bin_width_;
  std::vector<double> belief_;
  std::vector<double> scratch_;
  std::vector<double> kernel_;
  std::vector<BearingMode> modes_;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_HEADING_FILTER_H_
