#include "core/multi_spot.h"

#include <gtest/gtest.h>

namespace panoloc::core {
namespace {

std::vector<LearnedSpot> ThreeSpots() {
  return {{Eigen::Vector2d(0, 0), 1.0}, {Eigen::Vector2d(2, 0), 0.5}, {Eigen::Vector2d(0, 4), 1.0}};
}

TEST(MultiSpotTest, EquationSixOnThreeSpots) {
  MultiSpotEstimator e(MultiSpotOptions{}, ThreeSpots());
  e.Update(0, 0.2);
  e.Update(1, 0.6);
  e.Update(2, 0.2);
  // (0.2 * (0,0) + 0.6 * (2,0) + 0.2 * (0,4)) / 1.0 = (1.2, 0.8)
  const auto p = e.Position();
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->x(), 1.2, 1e-12);
  EXPECT_NEAR(p->y(), 0.8, 1e-12);
}

TEST(MultiSpotTest, NormalisationBySelfConfidenceRemovesTheDrift) {
  MultiSpotOptions o;
  o.normalization = ConfidenceNormalization::kBySelf;
  MultiSpotEstimator e(o, ThreeSpots());
  // Spot 1 gives half the confidence of the others: after normalisation 0.3 counts as 0.6.
  const auto p = e.PositionFrom({0.2, 0.3, 0.2});
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->x(), 1.2, 1e-12);
  EXPECT_NEAR(p->y(), 0.8, 1e-12);
}

TEST(MultiSpotTest, SlidingAverage) {
  MultiSpotOptions o;
  o.smoothing = 0.25;
  MultiSpotEstimator e(o, ThreeSpots());
  e.Update(0, 0.8);  // first update sets it
  EXPECT_DOUBLE_EQ(e.confidences()[0], 0.8);
  e.Update(0, 0.0);
  EXPECT_DOUBLE_EQ(e.confidences()[0], 0.6);
  e.Update(0, 0.0);
  EXPECT_DOUBLE_EQ(e.confidences()[0], 0.45);
  EXPECT_THROW(e.Update(3, 0.1), std::out_of_range);
}

TEST(MultiSpotTest, ImprintedTargetDisplacementIsZeroWhenBalanced) {
  MultiSpotEstimator e(MultiSpotOptions{}, ThreeSpots());
  const std::vector<double> target = {0.5, 0.5, 0.5};
  for (int i = 0; i < 3; ++i) e.Update(i, 0.5);
  EXPECT_NEAR(e.DisplacementToTarget(target)->norm(), 0.0, 1e-12);
  // Closer to spot 1: the displacement points away from it, toward the target.
  e.Reset();
  e.Update(0, 0.3);
  e.Update(1, 0.9);
  e.Update(2, 0.3);
  const auto d = e.DisplacementToTarget(target);
  ASSERT_TRUE(d.has_value());
  EXPECT_LT(d->x(), 0.0);
}

TEST(MultiSpotTest, NoConfidenceNoPosition) {
  MultiSpotEstimator e(MultiSpotOptions{}, ThreeSpots());
  EXPECT_FALSE(e.Position().has_value());
  EXPECT_THROW(e.PositionFrom({1.0}), std::invalid_argument);
  MultiSpotOptions bad;
  bad.smoothing = 0;
  EXPECT_NE(bad.Validate().find("smoothing"), std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
