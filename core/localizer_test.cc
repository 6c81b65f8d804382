#include "core/localizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

using testing::SmallCamera;
using testing::SmallOptions;

// Features of a frame taken with the body at odometry heading `odom_deg` while its true heading
// in the scene is `true_deg`.
FrameFeatures Frame(const testing::SyntheticPanorama& scene, double odom_deg, double true_deg,
                    double pan_deg = 0) {
  JointState j;
  j.head_pan = pan_deg * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(SmallCamera(), j, odom_deg * kDeg);
  return ExtractSectorFeatures(scene.RenderClasses(g, (true_deg - odom_deg) * kDeg), g,
                               SmallOptions());
}

std::shared_ptr<const MatchModel> LearnSpot(const testing::SyntheticPanorama& scene) {
  SpotLearner learner;
  for (double h = 0; h < 360; h += 4.0) {
    for (double pan : {-45.0, 45.0}) learner.Add(Frame(scene, h, h, pan), h * kDeg);
  }
  EXPECT_NEAR(learner.body_turned_rad(), (356.0) * kDeg, 1e-9);
  EXPECT_EQ(learner.frames(), 180);
  return std::make_shared<MatchModel>(learner.model(), AlignmentOptions{});
}

TEST(LocalizerTest, HeadingIsOdometryPlusTheSpotOffset) {
  const testing::SyntheticPanorama scene(5);
  Localizer loc(LocalizerOptions{}, {{"a", Eigen::Vector2d(1, 2), 1.0, LearnSpot(scene), nullptr}});
  // The odometry believes heading 10 degrees; the robot truly faces 55 degrees.
  const LocalizationResult r = loc.Update(Frame(scene, 10.0, 55.0), 10.0 * kDeg);
  ASSERT_EQ(r.matches.size(), 1u);
  ASSERT_TRUE(r.matches[0].valid);
  EXPECT_NEAR(r.matches[0].offset_deg, 45.0, 1e-9);
  EXPECT_NEAR(r.matches[0].heading_deg, 55.0, 1e-9);
  ASSERT_TRUE(r.heading_rad.has_value());
  EXPECT_NEAR(*r.heading_rad, 55.0 * kDeg, 1e-9);
  // One spot: the position is that spot's.
  EXPECT_NEAR((*r.position - Eigen::Vector2d(1, 2)).norm(), 0.0, 1e-12);
}

TEST(LocalizerTest, TheSpotWhoseSceneIsSeenGetsTheConfidence) {
  const testing::SyntheticPanorama a(5), b(6);
  Localizer loc(LocalizerOptions{}, {{"a", Eigen::Vector2d(0, 0), 1.0, LearnSpot(a), nullptr},
                                     {"b", Eigen::Vector2d(2, 0), 1.0, LearnSpot(b), nullptr}});
  LocalizationResult r;
  for (int k = 0; k < 10; ++k) r = loc.Update(Frame(a, 36.0 * k, 36.0 * k), 36.0 * k * kDeg);
  EXPECT_GT(r.matches[0].smoothed_confidence, r.matches[1].smoothed_confidence);
  ASSERT_TRUE(r.position.has_value());
  EXPECT_LT(r.position->x(), 1.0);  // pulled toward spot a at x = 0
}

TEST(LocalizerTest, PaperModeCyclesOneSpotPerFrame) {
  const testing::SyntheticPanorama a(5);
  LocalizerOptions o;
  o.match_all_spots = false;
  auto model = LearnSpot(a);
  Localizer loc(o, {{"a", Eigen::Vector2d(0, 0), 1.0, model, nullptr},
                    {"b", Eigen::Vector2d(1, 0), 1.0, model, nullptr},
                    {"c", Eigen::Vector2d(2, 0), 1.0, model, nullptr}});
  std::vector<int> order;
  for (int k = 0; k < 4; ++k) order.push_back(loc.Update(Frame(a, 0, 0), 0).matches.at(0).spot);
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 0}));
}

TEST(LocalizerTest, KeepsTheScaledCorrelationsOnlyWhenAsked) {
  const testing::SyntheticPanorama scene(5);
  const std::vector<LocalizerSpot> spots = {
      {"a", Eigen::Vector2d(0, 0), 1.0, LearnSpot(scene), nullptr}};
  const FrameFeatures f = Frame(scene, 10.0, 55.0);
  LocalizerOptions o;
  o.keep_sector_correlation = true;
  o.features = SmallOptions();
  const SpotMatch plain = Localizer(o, spots).Update(f, 10.0 * kDeg).matches.at(0);
  EXPECT_TRUE(plain.scaled_correlation.empty());
  o.keep_scaled_correlation = true;
  const SpotMatch m = Localizer(o, spots).Update(f, 10.0 * kDeg).matches.at(0);
  ASSERT_TRUE(m.valid);
  ASSERT_EQ(m.scaled_correlation.size(), kParallaxScales.size());
  for (size_t q = 0; q < kParallaxScales.size(); ++q) {
    SCOPED_TRACE(kParallaxScales[q]);
    ASSERT_EQ(m.scaled_correlation[q].rows(), m.sector_correlation.rows());
    ASSERT_EQ(m.scaled_correlation[q].cols(), kNumSectors);
    // Scale 1 is the frame as seen; the others bin the transitions differently.
    const float diff = (m.scaled_correlation[q] - m.sector_correlation).cwiseAbs().maxCoeff();
    if (kParallaxScales[q] == 1.0) {
      EXPECT_LT(diff, 1e-6f);
    } else {
      EXPECT_GT(diff, 1e-3f);
    }
  }
  // Without the plain matrix there is nothing to scale.
  o.keep_sector_correlation = false;
  EXPECT_TRUE(Localizer(o, spots).Update(f, 10.0 * kDeg).matches.at(0).scaled_correlation.empty());
}

TEST(LocalizerTest, CircularMeanWrapsAround) {
  const auto m = CircularMean({179 * kDeg, -179 * kDeg}, {1, 1});
  ASSERT_TRUE(m.has_value());
  EXPECT_NEAR(std::abs(*m), std::numbers::pi, 1e-9);
  EXPECT_FALSE(CircularMean({0.3}, {0.0}).has_value());
}

}  // namespace
}  // namespace panoloc::core
