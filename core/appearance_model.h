#ifndef PANOLOC_CORE_APPEARANCE_MODEL_H_
#define PANOLOC_CORE_APPEARANCE_MODEL_H_

#include <Eigen/Core>
#include <span>
#include <string>

namespace panoloc::core {

// One observation of a spot from a known place: how far from the spot the robot stood, how
// well the frame matched and how wrong its bearing was.
struct AppearanceSample {
  double distance_m = 0.0;         // from the spot, >= 0
  double confidence = 0.0;         // the frame's confidence (ConfidenceFromSnr), or any match
                                   // quality used consistently (then see confidence_range)
  double bearing_error_deg = 0.0;  // |estimated - true heading|, >= 0 (a sign is ignored)
};

// The three second-order polynomials of a spot, coefficients (c0, c1, c2) of c0 + c1 d + c2 d^2
// with d in metres, valid on [min_distance_m, max_distance_m] (the distances they were fitted
// on). This is what a spot stores.
struct AppearanceParams {
  Eigen::Vector3d confidence = Eigen::Vector3d(0.5, 0.0, -0.1);         // expected confidence
  Eigen::Vector3d confidence_spread = Eigen::Vector3d(0.15, 0.0, 0.0);  // its standard deviation
  Eigen::Vector3d bearing_sigma_deg = Eigen::Vector3d(1.0, 0.0, 6.0);   // bearing error sigma
  double min_distance_m = 0.0;
  double max_distance_m = 2.0;
  int num_samples = 0;  // 0: not fitted (the default model)
};

// Options of fitting and evaluating an appearance model.
//
// The default model (AppearanceParams' initialisers, used for a spot without samples) is a weak
// guess, not a measurement: confidence 0.5 on the spot falling to 0.1 at 2 m with a spread of
// 0.15, and a bearing sigma of 1 degree on the spot growing as 1 + 6 d^2 degrees (7 at 1 m, 25 at
// 2 m; the paper saw errors up to 12 degrees near the walls of a child's room 0.75 m away). It
// is wide enough not to mislead a filter, and should be replaced by fitted samples.
struct AppearanceModelOptions {
  int min_samples = 6;               // fewer: the default model; >= 3
  double min_distance_span_m = 0.1;  // samples spanning less: the default model; > 0
  // Polynomials are evaluated on [max(0, min - margin), max + margin] and held constant beyond.
  double extrapolation_margin_m = 0.25;  // >= 0
  double min_confidence_spread = 0.02;   // > 0
  double min_bearing_sigma_deg = 0.5;    // > 0
  double max_bearing_sigma_deg = 60.0;   // >= min_bearing_sigma_deg
  // Likelihood mixes the Gaussian with a uniform over [0, confidence_range] with this weight,
  // so that one odd frame cannot rule a distance out.
  double confidence_outlier_weight = 0.05;  // [0, 1)
  double confidence_range = 1.0;            // > 0; the span of the confidence measure
  AppearanceParams default_params;
  std::string Validate() const;
};

// How a spot's appearance degrades with distance ("distance from appearance"): the expected
// frame confidence c(d) (non-increasing), its spread s(d) and the bearing sigma(d)
// (non-decreasing), each a least-squares second-order polynomial of the distance d from the spot
// (the paper found the error grows roughly quadratically with distance).
//
// Fit: c(d) by least squares on the confidences; s(d) on sqrt(pi/2) |residual| and sigma(d) on
// sqrt(pi/2) |bearing error| (for a zero-mean Gaussian E|x| = sigma sqrt(2/pi)).
// Evaluation: d is clamped to the evaluation range; c is made non-increasing by taking the
// minimum of the polynomial over [range start, d], sigma non-decreasing by the maximum; s and
// sigma are floored (and sigma capped), c is clamped to [0, confidence_range].
class AppearanceModel {
 public:
  // The default model with default options.
  AppearanceModel();
  explicit AppearanceModel(const AppearanceParams& params,
                           const AppearanceModelOptions& options = {});

  // Fits the three polynomials. With fewer than options.min_samples samples, or samples spanning
  // less than options.min_distance_span_m, returns options.default_params' model. Throws
  // std::invalid_argument for invalid options or a negative or non-finite sample.
  static AppearanceModel Fit(std::span<const AppearanceSample> samples,
                             const AppearanceModelOptions& options = {});

  const AppearanceParams& params() const { return params_; }
  const AppearanceModelOptions& options() const { return options_; }
  bool is_default() const { return params_.num_samples == 0; }

  // The range distances are clamped to, metres.
  double eval_min_distance_m() const { return eval_min_; }
  double eval_max_distance_m() const { return eval_max_; }

  double ExpectedConfidence(double distance_m) const;
  double ConfidenceSpread(double distance_m) const;
  double BearingSigmaDeg(double distance_m) const;
  // Density of observing `observed_confidence` at `distance_m`: (1 - w) N(c; c(d), s(d)) +
  // w / confidence_range. Always > 0 when w > 0.
  double Likelihood(double observed_confidence, double distance_m) const;
  double LogLikelihood(double observed_confidence, double distance_m) const;

 private:
  double Clamp(double d) const;

  AppearanceParams params_;
  AppearanceModelOptions options_;
  double eval_min_ = 0.0;
  double eval_max_ = 0.0;
};

// c0 + c1 d + c2 d^2.
double EvaluateQuadratic(const Eigen::Vector3d& coefficients, double d);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_APPEARANCE_MODEL_H_
