#include "core/heading_filter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "core/internal/seeded_random.h"
#include "core/sector_features.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

double SectorDistance(double a, double b) {
  double d = std::fmod(std::abs(a - b), static_cast<double>(kNumSectors));
  return std::min(d, kNumSectors - d);
}

// An alignment cost curve like the synthetic panoramas give: a "V" of `slope` nats per sector
// peaked at each rotation of `peaks_deg` (odometry -> spot frame), plus per-offset noise.
std::vector<double> Curve(std::vector<double> peaks_deg, internal::SeededRandom* rng = nullptr,
                          double slope = 400.0, double noise = 10.0) {
  std::vector<double> c(kNumSectors);
  for (int d = 0; d < kNumSectors; ++d) {
    double best = -1e300;
    for (double p : peaks_deg) {
      best = std::max(best, -slope * SectorDistance(d, p / kSectorWidthDeg));
    }
    c[d] = best - 600.0 + (rng ? noise * rng->Normal() : 0.0);
  }
  return c;
}

// Probability within `half_deg` of `heading_deg`.
double MassNear(const HeadingFilter& f, double heading_deg, double half_deg) {
  double m = 0.0;
  for (size_t b = 0; b < f.belief().size(); ++b) {
    if (std::abs(WrapDeg(b * f.bin_width_rad() / kDeg - heading_deg)) <= half_deg) {
      m += f.belief()[b];
    }
  }
  return m;
}

constexpr double kTemperature = 10.0;

TEST(HeadingFilterTest, ConvergesToTheTrueHeadingFromUniformWithAFewNoisyFrames) {
  internal::SeededRandom rng(3);
  HeadingFilter f;
  EXPECT_GT(f.Estimate().sigma_rad, 2.0);  // uniform
  // The robot turns 10 degrees between frames; odometry is exact; it truly faces 123 degrees
  // more than its odometry says.
  double odom = 0.0;
  for (int k = 0; k < 5; ++k) {
    if (k > 0) {
      f.Predict(10.0 * kDeg);
      odom += 10.0;
    }
    const double measured_rotation = 123.0 + 1.0 * rng.Normal();
    ASSERT_TRUE(f.Update(Curve({measured_rotation}, &rng), odom * kDeg, kTemperature));
  }
  const HeadingEstimate e = f.Estimate();
  EXPECT_NEAR(WrapDeg(e.heading_rad / kDeg - (123.0 + odom)), 0.0, 1.5);
  EXPECT_NEAR(WrapDeg(e.mean_rad / kDeg - (123.0 + odom)), 0.0, 1.5);
  EXPECT_GT(e.mode_mass, 0.9);
  EXPECT_LT(e.mode_sigma_rad, 3.0 * kDeg);
  EXPECT_GT(e.max_posterior, 0.2);
}

TEST(HeadingFilterTest, ASingleBadFrameDoesNotThrowAConvergedEstimate) {
  for (double wrong_by : {100.0, 25.0, -170.0}) {
    SCOPED_TRACE(wrong_by);
    internal::SeededRandom rng(4);
    HeadingFilter f;
    for (int k = 0; k < 8; ++k) {
      f.Predict(0.0);
      f.Update(Curve({-40.0 + 0.7 * rng.Normal()}, &rng), 0.0, kTemperature);
    }
    const double before = f.Estimate().heading_rad / kDeg;
    EXPECT_NEAR(WrapDeg(before + 40.0), 0.0, 1.0);
    // A sharp, confident frame at the wrong place.
    f.Predict(0.0);
    f.Update(Curve({-40.0 + wrong_by}, nullptr, 1000.0), 0.0, kTemperature);
    const HeadingEstimate e = f.Estimate();
    EXPECT_NEAR(WrapDeg(e.heading_rad / kDeg - before), 0.0, 2.0);
    EXPECT_GT(e.mode_mass, 0.9);
    // The next good frames keep it there.
    f.Predict(0.0);
    f.Update(Curve({-40.0}, &rng), 0.0, kTemperature);
    EXPECT_NEAR(WrapDeg(f.Estimate().heading_rad / kDeg + 40.0), 0.0, 1.0);
  }
}

TEST(HeadingFilterTest, PredictiveRatioFlagsAFrameTheBeliefCannotExplain) {
  internal::SeededRandom rng(5);
  HeadingFilter f;
  // Uniform belief: exactly as good as uniform.
  EXPECT_NEAR(f.PredictiveRatio(Curve({30.0}, &rng), 0.0, kTemperature), 1.0, 1e-9);
  for (int k = 0; k < 6; ++k) f.Update(Curve({30.0 + 0.5 * rng.Normal()}, &rng), 0.0, kTemperature);
  const std::vector<double> before = f.belief();
  // An agreeing frame is predicted far better than uniform, a frame 20 degrees off far worse.
  EXPECT_GT(f.PredictiveRatio(Curve({30.0}, &rng), 0.0, kTemperature), 20.0);
  EXPECT_LT(f.PredictiveRatio(Curve({50.0}, &rng), 0.0, kTemperature), 0.01);
  // The odometry heading counts: the same curve at odometry -20 degrees agrees again.
  EXPECT_GT(f.PredictiveRatio(Curve({50.0}, &rng), -20.0 * kDeg, kTemperature), 20.0);
  EXPECT_EQ(f.belief(), before);  // the belief is not touched
  EXPECT_NEAR(f.PredictiveRatio(std::vector<double>(kNumSectors, 0.0), 0.0, kTemperature), 1.0,
              1e-12);  // flat: no verdict
}

TEST(HeadingFilterTest, WithoutTheUniformMixtureABadFrameWouldWin) {
  // The same as above with outlier_weight 0: shows what the mixture is for.
  internal::SeededRandom rng(4);
  HeadingFilter f;
  for (int k = 0; k < 8; ++k) f.Update(Curve({-40.0}, &rng), 0.0, kTemperature, 0.0);
  f.Update(Curve({60.0}, nullptr, 1000.0), 0.0, kTemperature, 0.0);
  EXPECT_GT(std::abs(WrapDeg(f.Estimate().heading_rad / kDeg + 40.0)), 20.0);
}

TEST(HeadingFilterTest, ASymmetricRoomKeepsBothHypothesesUntilOdometryAndAFrameResolveIt) {
  internal::SeededRandom rng(5);
  HeadingFilter f;
  // The room looks the same from opposite directions: every frame has two equal peaks 180
  // degrees apart. The robot turns 15 degrees between frames. (Peaks that differ by noise of
  // about the temperature would be told apart by chance: T sets how much a difference counts.)
  double odom = 0.0;
  for (int k = 0; k < 6; ++k) {
    if (k > 0) {
      f.Predict(15.0 * kDeg);
      odom += 15.0;
    }
    f.Update(Curve({30.0, 210.0}), odom * kDeg, kTemperature);
  }
  const double truth = 30.0 + odom, mirror = 210.0 + odom;
  EXPECT_NEAR(MassNear(f, truth, 10.0), 0.5, 0.15);
  EXPECT_NEAR(MassNear(f, mirror, 10.0), 0.5, 0.15);
  EXPECT_GT(f.Estimate().sigma_rad, 1.0);  // the whole belief is wide
  // The robot turns on, and a frame that sees something only the true direction has.
  f.Predict(40.0 * kDeg);
  odom += 40.0;
  f.Update(Curve({30.0}, &rng), odom * kDeg, kTemperature);
  EXPECT_GT(MassNear(f, truth + 40.0, 10.0), 0.95);
  EXPECT_NEAR(WrapDeg(f.Estimate().heading_rad / kDeg - (truth + 40.0)), 0.0, 1.5);
}

// A tempered frame (frame_weight < 1, the engine's weight for an ambiguous one) moves a belief
// less than the same frame at full weight: its log-likelihood counts at that fraction.
TEST(HeadingFilterTest, ATemperedFrameMovesTheBeliefLess) {
  auto after = [](double weight) {
    HeadingFilter f;
    f.ResetTo(40.0 * kDeg, 10.0 * kDeg);
    BearingRefinementOptions b;
    b.temperature = kTemperature;
    std::vector<BearingMode> modes;
    // A frame that puts the heading 20 degrees from the belief.
    BearingModes(Curve({60.0}), std::nullopt, b, &modes);
    EXPECT_EQ(f.UpdateWithModes(modes, 0.0, std::nullopt, weight), weight > 0);
    return f;
  };
  const double full = MassNear(after(1.0), 60.0, 5.0);
  const double quarter = MassNear(after(0.25), 60.0, 5.0);
  const double none = MassNear(after(0.0), 60.0, 5.0);
  EXPECT_GT(full, 0.9);
  EXPECT_LT(quarter, full);
  EXPECT_GT(quarter, none);
  EXPECT_NEAR(after(0.0).Estimate().heading_rad / kDeg, 40.0, 0.5);  // unchanged
  HeadingFilter f;
  std::vector<BearingMode> one = {{0.0, 0.1, 1.0}};
  EXPECT_THROW(f.UpdateWithModes(one, 0.0, std::nullopt, 1.5), std::invalid_argument);
  EXPECT_THROW(f.UpdateWithModes(one, 0.0, std::nullopt, -0.1), std::invalid_argument);
}

TEST(HeadingFilterTest, PredictShiftsTheBelief) {
  HeadingFilterOptions o;
  HeadingFilter f(o);
  f.ResetTo(30.0 * kDeg, 2.0 * kDeg);
  HeadingEstimate e = f.Estimate();
  EXPECT_NEAR(e.heading_rad / kDeg, 30.0, 0.05);
  EXPECT_NEAR(e.mode_sigma_rad / kDeg, 2.0, 0.1);
  f.Predict(45.0 * kDeg);
  e = f.Estimate();
  EXPECT_NEAR(e.heading_rad / kDeg, 75.0, 0.05);
  // Noise 0.1 * 45 + 0.2 = 4.7 degrees on top of 2.
  EXPECT_NEAR(e.mode_sigma_rad / kDeg, std::hypot(2.0, 4.7), 0.15);
  // Many small fractional steps add up exactly (no rounding to whole bins).
  f.ResetTo(-100.0 * kDeg, 2.0 * kDeg);
  for (int k = 0; k < 20; ++k) f.Predict(-0.3 * kDeg);
  EXPECT_NEAR(f.Estimate().heading_rad / kDeg, -106.0, 0.05);
  // Standing still blurs by the per-step noise alone.
  f.ResetTo(0.0, 1.0 * kDeg);
  for (int k = 0; k < 100; ++k) f.Predict(0.0);
  EXPECT_NEAR(f.Estimate().mode_sigma_rad / kDeg, std::hypot(1.0, 0.2 * 10.0), 0.15);
  // A uniform belief stays uniform.
  f.Reset();
  f.Predict(17.3 * kDeg);
  for (double p : f.belief()) EXPECT_NEAR(p, 1.0 / 360, 1e-12);
}

TEST(HeadingFilterTest, InvalidOrFlatCurvesLeaveTheBeliefAlone) {
  HeadingFilter f;
  f.ResetTo(1.0, 0.1);
  const std::vector<double> before = f.belief();
  EXPECT_FALSE(f.Update(std::vector<double>(kNumSectors, -3.0), 0.0, kTemperature));
  EXPECT_FALSE(f.Update(std::vector<double>(5, 0.0), 0.0, kTemperature));
  EXPECT_FALSE(f.UpdateWithModes({}, 0.0));
  EXPECT_EQ(f.belief(), before);
}

TEST(HeadingFilterTest, AHigherTemperatureGivesAWiderPosterior) {
  double last = 0.0;
  for (double t : {2.0, 20.0, 200.0, 2000.0}) {
    HeadingFilter f;
    f.Update(Curve({77.0}), 0.0, t);
    const double s = f.Estimate().mode_sigma_rad;
    EXPECT_GT(s, last) << t;
    last = s;
  }
}

// The modes' likelihood summed over every bin, as the filter defines it (the reference that
// its scan of only the bins within reach must reproduce).
std::vector<double> EveryBinLikelihood(const std::vector<BearingMode>& modes, double odom, int n) {
  const double width = 2.0 * std::numbers::pi / n, half = 0.5 * width;
  auto phi = [](double z) { return 0.5 * std::erfc(-z * std::numbers::sqrt2 / 2.0); };
  std::vector<double> l(n, 0.0);
  for (const BearingMode& m : modes) {
    const double mean = odom + m.rotation_rad, s = std::max(m.sigma_rad, 1e-6);
    double prev_delta = 0.0, prev_upper = 0.0;
    bool have_prev = false;
    for (int b = 0; b < n; ++b) {
      const double delta = WrapRad(b * width - mean);
      if (std::abs(delta) > 8.0 * s + half) {
        have_prev = false;
        continue;
      }
      const double upper = phi((delta + half) / s);
      const double lower = have_prev && std::abs(delta - prev_delta - width) < 1e-9
                               ? prev_upper
                               : phi((delta - half) / s);
      l[b] += m.weight * (upper - lower);
      prev_delta = delta;
      prev_upper = upper;
      have_prev = true;
    }
  }
  return l;
}

// An update with narrow and wide modes anywhere on the circle (at the bins' wrap, beyond +-pi,
// many turns of odometry away) gives the belief the sum over every bin gives, to the bit.
TEST(HeadingFilterTest, ModesUpdateMatchesTheSumOverEveryBin) {
  internal::SeededRandom rng(3);
  const HeadingFilterOptions o;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<BearingMode> modes(1 + trial % 3);
    for (BearingMode& m : modes) {
      m.rotation_rad = trial < 8 ? 0.25 * trial * std::numbers::pi : rng.Uniform(-4.0, 4.0);
      m.sigma_rad = (trial % 5 == 4 ? 0.5 : 0.01) * rng.Uniform(0.1, 2.0);
      m.weight = rng.Uniform(0.1, 1.0);
    }
    const double odom = trial % 7 == 0 ? rng.Uniform(-300.0, 300.0) : rng.Uniform(-3.2, 3.2);
    HeadingFilter filter(o);
    ASSERT_TRUE(filter.UpdateWithModes(modes, odom));
    const std::vector<double> l = EveryBinLikelihood(modes, odom, o.num_bins);
    double total = 0.0;
    for (double v : l) total += v;
    std::vector<double> expected(o.num_bins);
    double sum = 0.0;
    for (int b = 0; b < o.num_bins; ++b) {
      expected[b] = (1.0 / o.num_bins) *
                    ((1.0 - o.outlier_weight) / total * l[b] + o.outlier_weight / o.num_bins);
      sum += expected[b];
    }
    for (int b = 0; b < o.num_bins; ++b) {
      ASSERT_EQ(filter.belief()[b], expected[b] * (1.0 / sum)) << "trial " << trial << " bin " << b;
    }
  }
}

TEST(HeadingFilterTest, OptionsNameTheBadField) {
  HeadingFilterOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.num_bins = 3;
  EXPECT_NE(o.Validate().find("heading_filter.num_bins"), std::string::npos);
  o = {};
  o.outlier_weight = 1.0;
  EXPECT_NE(o.Validate().find("heading_filter.outlier_weight"), std::string::npos);
  o = {};
  o.bearing.temperature = -1;
  EXPECT_NE(o.Validate().find("heading_filter.bearing.temperature"), std::string::npos);
  EXPECT_THROW(HeadingFilter{o}, std::invalid_argument);
}

}  // namespace
}  // namespace panoloc::core
