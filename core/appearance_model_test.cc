#include "core/appearance_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "core/internal/seeded_random.h"

namespace panoloc::core {
namespace {

// Samples from known polynomials: c(d) = 0.6 - 0.05 d - 0.1 d^2 with Gaussian noise of 0.03,
// bearing errors |N(0, 1 + 0.5 d + 3 d^2)| degrees, d uniform in [0, 2] m.
std::vector<AppearanceSample> KnownSamples(int n, uint32_t seed) {
  internal::SeededRandom rng(seed);
  std::vector<AppearanceSample> s(n);
  for (auto& x : s) {
    x.distance_m = rng.Uniform(0.0, 2.0);
    const double d = x.distance_m;
    x.confidence = 0.6 - 0.05 * d - 0.1 * d * d + 0.03 * rng.Normal();
    x.bearing_error_deg = std::abs((1.0 + 0.5 * d + 3.0 * d * d) * rng.Normal());
  }
  return s;
}

TEST(AppearanceModelTest, RecoversTheCoefficientsOfKnownPolynomials) {
  const auto samples = KnownSamples(2000, 11);
  const AppearanceModel m = AppearanceModel::Fit(samples);
  ASSERT_FALSE(m.is_default());
  const AppearanceParams& p = m.params();
  EXPECT_EQ(p.num_samples, 2000);
  EXPECT_NEAR(p.confidence[0], 0.6, 0.01);
  EXPECT_NEAR(p.confidence[1], -0.05, 0.02);
  EXPECT_NEAR(p.confidence[2], -0.1, 0.01);
  EXPECT_NEAR(p.min_distance_m, 0.0, 0.01);
  EXPECT_NEAR(p.max_distance_m, 2.0, 0.01);
  for (double d : {0.2, 0.7, 1.2, 1.8}) {
    SCOPED_TRACE(d);
    EXPECT_NEAR(m.ExpectedConfidence(d), 0.6 - 0.05 * d - 0.1 * d * d, 0.01);
    EXPECT_NEAR(m.ConfidenceSpread(d), 0.03, 0.005);
    const double sigma = 1.0 + 0.5 * d + 3.0 * d * d;
    EXPECT_NEAR(m.BearingSigmaDeg(d), sigma, 0.1 * sigma + 0.1);
  }
}

TEST(AppearanceModelTest, LikelihoodIsHighestNearTheTrueDistance) {
  const AppearanceModel m = AppearanceModel::Fit(KnownSamples(500, 12));
  for (double truth : {0.8, 1.2, 1.7}) {
    SCOPED_TRACE(truth);
    const double c = 0.6 - 0.05 * truth - 0.1 * truth * truth;
    double best_d = -1, best = -1;
    for (double d = 0.0; d <= 2.5; d += 0.01) {
      const double l = m.Likelihood(c, d);
      EXPECT_NEAR(std::log(l), m.LogLikelihood(c, d), 1e-9);
      if (l > best) {
        best = l;
        best_d = d;
      }
    }
    EXPECT_NEAR(best_d, truth, 0.1);
  }
}

TEST(AppearanceModelTest, ExtrapolationIsClampedAndMonotone) {
  // A curve that would turn back up (confidence) and down (sigma) beyond the samples.
  AppearanceParams p;
  p.confidence = Eigen::Vector3d(0.6, -0.6, 0.2);         // minimum at d = 1.5
  p.bearing_sigma_deg = Eigen::Vector3d(1.0, 8.0, -2.0);  // maximum at d = 2
  p.confidence_spread = Eigen::Vector3d(0.05, 0.0, 0.0);
  p.min_distance_m = 0.5;
  p.max_distance_m = 2.5;
  p.num_samples = 50;
  AppearanceModelOptions o;
  o.extrapolation_margin_m = 0.25;
  const AppearanceModel m(p, o);
  EXPECT_DOUBLE_EQ(m.eval_min_distance_m(), 0.25);
  EXPECT_DOUBLE_EQ(m.eval_max_distance_m(), 2.75);
  double last_c = 1e9, last_s = -1e9;
  for (double d = 0.0; d <= 5.0; d += 0.05) {
    const double c = m.ExpectedConfidence(d), s = m.BearingSigmaDeg(d);
    EXPECT_LE(c, last_c + 1e-12) << d;
    EXPECT_GE(s, last_s - 1e-12) << d;
    last_c = c;
    last_s = s;
  }
  EXPECT_NEAR(m.ExpectedConfidence(2.5), 0.6 - 0.9 + 0.45, 1e-9);  // held at the minimum
  EXPECT_NEAR(m.BearingSigmaDeg(2.5), 1.0 + 16.0 - 8.0, 1e-9);     // held at the maximum
  EXPECT_DOUBLE_EQ(m.ExpectedConfidence(10.0), m.ExpectedConfidence(2.75));
  EXPECT_DOUBLE_EQ(m.ExpectedConfidence(0.0), m.ExpectedConfidence(0.25));
}

TEST(AppearanceModelTest, TooFewSamplesGiveTheDocumentedDefault) {
  const auto few = KnownSamples(3, 13);
  const AppearanceModel m = AppearanceModel::Fit(few);
  EXPECT_TRUE(m.is_default());
  const AppearanceModel d;
  EXPECT_TRUE(d.is_default());
  EXPECT_NEAR(d.ExpectedConfidence(0.0), 0.5, 1e-12);
  EXPECT_NEAR(d.ExpectedConfidence(2.0), 0.1, 1e-12);
  EXPECT_NEAR(d.BearingSigmaDeg(1.0), 7.0, 1e-12);
  EXPECT_NEAR(d.ConfidenceSpread(1.0), 0.15, 1e-12);
  // All samples at one distance: no slope to fit.
  std::vector<AppearanceSample> same(20, AppearanceSample{1.0, 0.3, 2.0});
  EXPECT_TRUE(AppearanceModel::Fit(same).is_default());
}

TEST(AppearanceModelTest, TheOutlierMixtureKeepsTheLikelihoodPositive) {
  const AppearanceModel m = AppearanceModel::Fit(KnownSamples(300, 14));
  EXPECT_GT(m.Likelihood(0.0, 0.0), 0.0);
  EXPECT_NEAR(m.Likelihood(-5.0, 0.0), 0.05, 1e-6);  // w / range
  AppearanceModelOptions o;
  o.confidence_outlier_weight = 0.0;
  const AppearanceModel strict(m.params(), o);
  EXPECT_TRUE(std::isfinite(strict.LogLikelihood(-5.0, 0.0)));
  EXPECT_LT(strict.LogLikelihood(-5.0, 0.0), -1000.0);
}

TEST(AppearanceModelTest, BadInputIsRejected) {
  AppearanceModelOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.min_samples = 2;
  EXPECT_NE(o.Validate().find("appearance.min_samples"), std::string::npos);
  o = {};
  o.max_bearing_sigma_deg = 0.1;
  EXPECT_NE(o.Validate().find("appearance.max_bearing_sigma_deg"), std::string::npos);
  o = {};
  o.confidence_outlier_weight = 1.0;
  EXPECT_NE(o.Validate().find("appearance.confidence_outlier_weight"), std::string::npos);
  EXPECT_THROW(AppearanceModel::Fit({}, o), std::invalid_argument);
  auto samples = KnownSamples(10, 15);
  samples[4].distance_m = -1.0;
  EXPECT_THROW(AppearanceModel::Fit(samples), std::invalid_argument);
}

}  // namespace
}  // namespace panoloc::core
