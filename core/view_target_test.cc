#include "core/view_target.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

JointState Head(double pan_deg, double rate) {
  JointState j;
  j.head_pan = pan_deg * kDeg;
  j.head_pan_rate = rate;
  return j;
}

TEST(ViewTargetTest, EmptyHasNoTarget) {
  const ViewTarget t;
  EXPECT_FALSE(t.Mean().has_value());
  EXPECT_FALSE(t.At({0, 0, 0}, Head(0, 1)).has_value());
  EXPECT_EQ(t.NumUsableBins(), 0);
}

TEST(ViewTargetTest, BinIsTheViewDirectionAndTheSweepDirection) {
  // Heading + pan is what counts: body 90 degrees with the head at -90 looks where body 0 does.
  EXPECT_EQ(ViewTarget::Index(90 * kDeg, Head(-90, 1)), ViewTarget::Index(0, Head(0, 1)));
  EXPECT_NE(ViewTarget::Index(0, Head(0, 1)), ViewTarget::Index(0, Head(0, -1)));
  EXPECT_NE(ViewTarget::Index(0, Head(0, 1)), ViewTarget::Index(0, Head(40, 1)));
  // Wrapped: 179 and -181 degrees are one direction.
  EXPECT_EQ(ViewTarget::Index(179 * kDeg, Head(0, 1)), ViewTarget::Index(-181 * kDeg, Head(0, 1)));
  for (double h = -400; h <= 400; h += 7.5) {
    const int k = ViewTarget::Index(h * kDeg, Head(0, -1));
    EXPECT_GE(k, 0);
    EXPECT_LT(k, ViewTarget::kNumBins);
  }
}

// The estimate at the target swings with the view: looking east it reads 0.2 m east, looking
// west 0.2 m west. The target per view direction gives back what that view read; the mean gives
// the centre.
TEST(ViewTargetTest, GivesBackTheEstimateOfTheSameViewAndTheMeanElsewhere) {
  ViewTarget t;
  for (int i = 0; i < 10; ++i) {
    t.Add({0.2, 0.0, 0.0}, Head(0, 1));                // looking east
    t.Add({-0.2, 0.0, std::numbers::pi}, Head(0, 1));  // looking west
  }
  ASSERT_TRUE(t.Mean().has_value());
  EXPECT_NEAR(t.Mean()->x(), 0.0, 1e-12);
  EXPECT_NEAR(t.At({5.0, 5.0, 0.0}, Head(0, 1))->x(), 0.2, 1e-12);  // the position is not used
  EXPECT_NEAR(t.At({0.0, 0.0, std::numbers::pi}, Head(0, 1))->x(), -0.2, 1e-12);
  // Looking north, or east with the head sweeping the other way: no samples, the mean.
  EXPECT_NEAR(t.At({0.0, 0.0, std::numbers::pi / 2}, Head(0, 1))->x(), 0.0, 1e-12);
  EXPECT_NEAR(t.At({0.0, 0.0, 0.0}, Head(0, -1))->x(), 0.0, 1e-12);
  EXPECT_EQ(t.NumUsableBins(), 2);
}

TEST(ViewTargetTest, ABinWithTooFewSamplesUsesTheMean) {
  ViewTarget t;
  for (int i = 0; i < ViewTarget::kMinSamples; ++i) t.Add({1.0, 0.0, 0.0}, Head(0, 1));
  for (int i = 0; i < ViewTarget::kMinSamples - 1; ++i) t.Add({-1.0, 0.0, 2.0}, Head(0, 1));
  const double mean = (ViewTarget::kMinSamples - (ViewTarget::kMinSamples - 1.0)) /
                      (2.0 * ViewTarget::kMinSamples - 1.0);
  EXPECT_NEAR(t.At({0, 0, 0}, Head(0, 1))->x(), 1.0, 1e-12);
  EXPECT_NEAR(t.At({0, 0, 2.0}, Head(0, 1))->x(), mean, 1e-12);
}

TEST(ViewTargetTest, NonFiniteEstimatesAreIgnored) {
  ViewTarget t;
  t.Add({std::nan(""), 0.0, 0.0}, Head(0, 1));
  t.Add({0.0, 0.0, std::numeric_limits<double>::infinity()}, Head(0, 1));
  EXPECT_FALSE(t.Mean().has_value());
}

TEST(ViewTargetTest, StoredBinsRoundTripAndBadOnesAreRefused) {
  ViewTarget a;
  for (int i = 0; i < 7; ++i) a.Add({0.1 * i, -0.05 * i, 0.3 * i}, Head(10.0 * i, i % 2 ? 1 : -1));
  ViewTarget b;
  ASSERT_TRUE(b.SetBins(a.bins()));
  EXPECT_EQ(a, b);
  auto bad = a.bins();
  bad[3].count = -1;
  EXPECT_FALSE(b.SetBins(bad));
  bad = a.bins();
  bad[5].sum.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(b.SetBins(bad));
  EXPECT_EQ(a, b);  // unchanged by the refused ones
}

}  // namespace
}  // namespace panoloc::core
