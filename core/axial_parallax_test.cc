#include "core/axial_parallax.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "core/bearing_refinement.h"
#include "core/internal/seeded_random.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A head sweep as panoloc-eval's look-around: view azimuths from -118 to +118 degrees and back.
std::vector<double> SweepAzimuths(int n) {
  std::vector<double> psi;
  for (int i = 0; i < n; ++i) {
    const double phase = 2.0 * std::numbers::pi * i / n;
    psi.push_back(118.0 * kDeg * std::sin(phase));
  }
  return psi;
}

// Frames of a robot whose heading is `heading` at odometry heading 0 and which turns by
// `turn_per_frame` (seen by the odometry), each frame's bearing off by b sin(psi) and noise.
// Returns the last frame's odometry heading.
double AddFrames(AxialParallaxFit* fit, int n, double heading, double b, double noise_deg,
                 double turn_per_frame, uint32_t seed) {
  internal::SeededRandom rng(seed);
  const std::vector<double> psi = SweepAzimuths(n);
  double odom = 0.3;  // the odometry frame is turned against the spot's
  double last = odom;
  for (int i = 0; i < n; ++i) {
    const double truth = heading + (odom - 0.3);
    const double h = truth + b * std::sin(psi[i]) + noise_deg * kDeg * rng.Normal();
    fit->Add(h, odom, psi[i], noise_deg * kDeg);
    last = odom;
    odom += turn_per_frame;
  }
  return last;
}

TEST(AxialParallaxTest, FitsTheHeadingAndTheParallaxOfAStepAlongTheAxis) {
  AxialParallaxFit fit;
  const double heading = 37.0 * kDeg, b = 12.0 * kDeg;
  const double odom = AddFrames(&fit, 40, heading, b, 1.0, 0.004, 3);
  const AxialParallaxEstimate e = fit.Fit(odom);
  ASSERT_TRUE(e.valid);
  EXPECT_EQ(e.frames, 40);
  // The heading now: where it started plus what the odometry turned.
  const double now = heading + (odom - 0.3);
  EXPECT_NEAR(WrapRad(e.heading_rad - now), 0.0, 0.6 * kDeg);
  EXPECT_NEAR(e.slope_rad, b, 1.5 * kDeg);
  EXPECT_GT(e.sigma_rad, 0.05 * kDeg);
  EXPECT_LT(e.sigma_rad, 0.6 * kDeg);
  // Seen from one direction only, b cannot be told from H: the prior keeps b at 0 and H carries
  // the parallax.
  AxialParallaxFit left;
  for (int i = 0; i < 20; ++i) left.Add(heading + b * std::sin(60 * kDeg), 0.0, 60 * kDeg, kDeg);
  const AxialParallaxEstimate l = left.Fit(0.0);
  ASSERT_TRUE(l.valid);
  EXPECT_GT(std::abs(WrapRad(l.heading_rad - heading)), 5.0 * kDeg);
}

TEST(AxialParallaxTest, AFrameOnAnotherPeakCountsForLittle) {
  AxialParallaxFit fit, plain({.reweight_rounds = 1});
  const double heading = -100.0 * kDeg;
  for (AxialParallaxFit* f : {&fit, &plain}) {
    AddFrames(f, 34, heading, 0.0, 1.0, 0.0, 5);
    // Six frames matched 40 degrees off (another peak of their alignment curves).
    for (int i = 0; i < 6; ++i) f->Add(heading + 40.0 * kDeg, 0.3, 0.1 * i, 1.0 * kDeg);
  }
  const AxialParallaxEstimate e = fit.Fit(0.3), p = plain.Fit(0.3);
  ASSERT_TRUE(e.valid && p.valid);
  EXPECT_GT(std::abs(WrapRad(p.heading_rad - heading)), 5.0 * kDeg);
  EXPECT_LT(std::abs(WrapRad(e.heading_rad - heading)), 1.5 * kDeg);  // plain: 6 of 40 * 40
}

TEST(AxialParallaxTest, HeadingsAcrossTheWrapAndTheWindow) {
  AxialParallaxFit fit({.window_frames = 20, .min_frames = 5});
  EXPECT_FALSE(fit.Fit(0.0).valid);
  for (int i = 0; i < 4; ++i) fit.Add(179.0 * kDeg, 0.0, 0.0, kDeg);
  EXPECT_FALSE(fit.Fit(0.0).valid);  // fewer than min_frames
  for (int i = 0; i < 4; ++i) fit.Add(-179.0 * kDeg, 0.0, 0.0, kDeg);
  AxialParallaxEstimate e = fit.Fit(0.0);
  ASSERT_TRUE(e.valid);
  EXPECT_NEAR(std::abs(e.heading_rad), std::numbers::pi, 0.01 * kDeg);  // 180, not 0
  // The window keeps the last 20 frames: after 20 at 10 degrees the old ones are gone.
  for (int i = 0; i < 20; ++i) fit.Add(10.0 * kDeg, 0.0, 0.0, kDeg);
  e = fit.Fit(0.0);
  EXPECT_EQ(e.frames, 20);
  EXPECT_NEAR(e.heading_rad, 10.0 * kDeg, 1e-9);
  // Non-finite input is ignored; Clear forgets.
  fit.Add(std::nan(""), 0.0, 0.0, kDeg);
  EXPECT_EQ(fit.size(), 20);
  fit.Clear();
  EXPECT_FALSE(fit.Fit(0.0).valid);
}

TEST(AxialParallaxTest, ViewAzimuthIsTheCentreOfTheObservedSectors) {
  const std::vector<int> ahead_left = {0, 1, 2, 3, 4, 5};  // 0 .. 27 degrees
  EXPECT_NEAR(ViewAzimuth(ahead_left), 13.5 * kDeg, 1e-9);
  const std::vector<int> across = {78, 79, 0, 1};  // -9 .. 9 degrees
  EXPECT_NEAR(ViewAzimuth(across), 0.0, 1e-9);
  const std::vector<int> right = {60};  // 270-274.5 degrees
  EXPECT_NEAR(ViewAzimuth(right), -87.75 * kDeg, 1e-9);
  EXPECT_EQ(ViewAzimuth({}), 0.0);
}

TEST(AxialParallaxTest, BadOptionsAreNamed) {
  AxialParallaxOptions o;
  o.min_frames = 50;
  EXPECT_NE(o.Validate().find("min_frames"), std::string::npos);
  o = {};
  o.slope_prior_deg = 0.0;
  EXPECT_NE(o.Validate().find("slope_prior_deg"), std::string::npos);
  o = {};
  o.huber_k = -1.0;
  EXPECT_NE(o.Validate().find("huber_k"), std::string::npos);
  EXPECT_THROW(AxialParallaxFit({.window_frames = 2}), std::invalid_argument);
  EXPECT_TRUE(AxialParallaxOptions{}.Validate().empty());
}

}  // namespace
}  // namespace panoloc::core
