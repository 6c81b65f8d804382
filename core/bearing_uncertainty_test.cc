#include "core/bearing_uncertainty.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "core/localizer.h"
#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

// A curve with peaks of the given heights (nats above a floor) and widths at sector offsets.
std::vector<double> Curve(const std::vector<std::pair<int, double>>& peaks, double slope = 40.0) {
  std::vector<double> c(kNumSectors, -1000.0);
  for (int d = 0; d < kNumSectors; ++d) {
    for (const auto& [at, height] : peaks) {
      int sep = std::abs(d - at);
      sep = std::min(sep, kNumSectors - sep);
      c[d] = std::max(c[d], -1000.0 + height - slope * sep);
    }
  }
  return c;
}

TEST(BearingUncertaintyTest, OneSharpPeakIsNotAmbiguous) {
  const BearingUncertainty u =
      MeasureBearingUncertainty(Curve({{10, 400.0}}), 3.0, BearingUncertaintyOptions{});
  ASSERT_TRUE(u.valid);
  EXPECT_NEAR(u.rotation_deg, 45.0, 0.5);
  EXPECT_FALSE(u.ambiguous);
  EXPECT_FALSE(u.likely_flip);
  EXPECT_LT(u.alternative_weight, 0.01);
  EXPECT_LT(u.sigma_deg, 2.0);
  EXPECT_GE(u.sigma_deg, 0.5);  // the floor
}

TEST(BearingUncertaintyTest, TwoEqualPeaksHalfATurnApartAreALikelyFlip) {
  const BearingUncertainty u = MeasureBearingUncertainty(Curve({{10, 400.0}, {50, 400.0}}), 1.2,
                                                         BearingUncertaintyOptions{});
  ASSERT_TRUE(u.valid);
  EXPECT_TRUE(u.ambiguous);
  EXPECT_TRUE(u.likely_flip);
  EXPECT_NEAR(u.alternative_weight, 0.5, 0.05);
  // The spread about either peak of two half a turn apart: about 180 / sqrt(2) degrees.
  EXPECT_GT(u.sigma_deg, 100.0);
}

// Modes already computed (e.g. two spots' mixtures, weights scaled) summarise as the curve's do:
// the same answer as MeasureBearingUncertainty on the curve, and a mixture of one spot's sharp
// peak with another spot's peak half a turn away is a likely flip.
TEST(BearingUncertaintyTest, ModesOfSeveralSpotsSummariseAsOneCurve) {
  const BearingUncertaintyOptions o;
  const std::vector<double> curve = Curve({{10, 400.0}, {30, 380.0}});
  std::vector<BearingMode> modes;
  BearingModes(curve, 1.5, o.bearing, &modes);
  const BearingUncertainty a = MeasureBearingUncertainty(curve, 1.5, o);
  const BearingUncertainty b = SummarizeBearingModes(modes, o);
  EXPECT_EQ(a.valid, b.valid);
  EXPECT_DOUBLE_EQ(a.sigma_deg, b.sigma_deg);
  EXPECT_DOUBLE_EQ(a.alternative_weight, b.alternative_weight);
  EXPECT_EQ(a.ambiguous, b.ambiguous);

  std::vector<BearingMode> two = {{0.0, 0.02, 0.7}, {std::numbers::pi, 0.02, 0.3}};
  const BearingUncertainty u = SummarizeBearingModes(two, o);
  ASSERT_TRUE(u.valid);
  EXPECT_NEAR(u.rotation_deg, 0.0, 1e-9);
  EXPECT_TRUE(u.ambiguous);
  EXPECT_TRUE(u.likely_flip);
  EXPECT_NEAR(u.alternative_weight, 0.3, 1e-9);
  EXPECT_NEAR(std::abs(u.alternative_rotation_deg), 180.0, 1e-9);
  EXPECT_GT(u.sigma_deg, 90.0);  // sqrt(0.3) * 180
  EXPECT_FALSE(SummarizeBearingModes({}, o).valid);
}

TEST(BearingUncertaintyTest, ASecondPeakAQuarterTurnAwayIsAmbiguousButNoFlip) {
  const BearingUncertainty u = MeasureBearingUncertainty(Curve({{10, 400.0}, {30, 395.0}}), 1.3,
                                                         BearingUncertaintyOptions{});
  ASSERT_TRUE(u.valid);
  EXPECT_TRUE(u.ambiguous);
  EXPECT_FALSE(u.likely_flip);
  EXPECT_NEAR(u.rotation_deg, 45.0, 0.5);
  EXPECT_NEAR(u.alternative_rotation_deg, 135.0, 0.5);
}

TEST(BearingUncertaintyTest, RejectsBadOptionsAndAWrongCurve) {
  BearingUncertaintyOptions o;
  o.ambiguous_weight = 1.0;
  EXPECT_NE(o.Validate().find("ambiguous_weight"), std::string::npos);
  EXPECT_THROW(MeasureBearingUncertainty(Curve({{0, 10}}), 2.0, o), std::invalid_argument);
  EXPECT_FALSE(MeasureBearingUncertainty(std::vector<double>(7, 0.0), 2.0, {}).valid);
  EXPECT_FALSE(MeasureBearingUncertainty(AlignmentResult{}, {}).valid);
}

TEST(BearingUncertaintyTest, TheLocalizerReportsItWithEveryMatch) {
  const testing::SyntheticPanorama scene(5);
  auto model = std::make_shared<MatchModel>(testing::LearnSmall(scene), AlignmentOptions{});
  Localizer loc(LocalizerOptions{}, {{"a", Eigen::Vector2d::Zero(), 1.0, model, nullptr}});
  const LocalizationResult r = loc.Update(testing::ViewSmall(scene, 30.0, 0.0), 0.0);
  ASSERT_EQ(r.matches.size(), 1u);
  ASSERT_TRUE(r.matches[0].uncertainty.valid);
  EXPECT_NEAR(r.matches[0].uncertainty.rotation_deg, 30.0, 2.0);
  EXPECT_FALSE(r.matches[0].uncertainty.ambiguous);
}

}  // namespace
}  // namespace panoloc::core
