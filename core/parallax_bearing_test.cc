#include "core/parallax_bearing.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "core/alignment.h"
#include "core/bearing_refinement.h"
#include "core/testing/textured_room.h"

namespace panoloc::core {
namespace {

using testing::TexturedRoom;
constexpr double kDeg = std::numbers::pi / 180.0;

struct Errors {
  std::vector<double> rigid, warp;
  int covered = 0;  // warp errors within 3 sigma
};

// A spot learned at the origin of `room` (frame = map); queried from every position of
// `positions` at headings every 30 degrees with a full 360-degree view.
Errors Query(const TexturedRoom& room, const std::vector<Eigen::Vector2d>& positions,
             const ParallaxBearingOptions& options, double fov_deg = 360.0) {
  const PanoramaModel learned = room.LearnSpot({0.0, 0.0});
  const MatchModel model(learned, AlignmentOptions{});
  Errors out;
  for (const Eigen::Vector2d& p : positions) {
    for (int h = 0; h < 360; h += 30) {
      const FrameFeatures f = room.View({p.x(), p.y(), h * kDeg}, 0.0, fov_deg * kDeg, 5);
      ParallaxBearingTracker tracker(options);
      const ParallaxBearing b = tracker.Update(f, model);
      EXPECT_TRUE(b.valid);
      const double truth = WrapDeg(h);
      const double warp = std::abs(WrapDeg(b.rotation_deg - truth));
      out.warp.push_back(warp);
      if (warp <= 3.0 * b.sigma_deg) ++out.covered;
      const AlignmentResult a = Align(f, model, AlignmentOptions{}, false);
      const RefinedBearing r = RefineBearing(a, BearingRefinementOptions{});
      out.rigid.push_back(std::abs(WrapDeg(r.rotation_deg - truth)));
    }
  }
  return out;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}
double Max(const std::vector<double>& v) {
  return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end());
}

TEST(ParallaxBearingTest, OptionsNameTheBadField) {
  ParallaxBearingOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.max_depth_ratio = 1.0;
  EXPECT_NE(o.Validate().find("parallax_bearing.max_depth_ratio"), std::string::npos);
  o = {};
  o.directions = 0;
  EXPECT_NE(o.Validate().find("parallax_bearing.directions"), std::string::npos);
  o = {};
  o.shift_penalty_nats = -1;
  EXPECT_NE(o.Validate().find("parallax_bearing.shift_penalty_nats"), std::string::npos);
  o = {};
  o.window_frames = 0;
  EXPECT_NE(o.Validate().find("parallax_bearing.window_frames"), std::string::npos);
  EXPECT_THROW(ParallaxBearingTracker{o}, std::invalid_argument);
}

TEST(ParallaxBearingTest, ArcsRunTowardTheStepDirection) {
  // A step toward azimuth 0: a point seen at 90 degrees after the step was seen nearer to 0 from
  // the spot (smaller sector indices), one seen at -90 nearer to 0 from the other side, and the
  // points straight ahead and behind do not move.
  const auto arcs = WarpArcs(0.0, 0.5);
  const int left = 20, right = 60;  // centres 92.25 and 272.25 degrees
  EXPECT_EQ(arcs[left].step, -1);
  EXPECT_EQ(arcs[right].step, 1);
  // asin(0.5) = 30 degrees at most: about 6-7 sectors.
  EXPECT_GE(arcs[left].length, 6);
  EXPECT_LE(arcs[left].length, 7);
  EXPECT_LE(arcs[0].length, 1);
  EXPECT_LE(arcs[40].length, 1);
  for (const WarpArc& a : WarpArcs(1.0, 0.0)) EXPECT_EQ(a.length, 0);
}

TEST(ParallaxBearingTest, RefusesMismatchedRowsAndBadSectors) {
  Eigen::Matrix<float, Eigen::Dynamic, kNumSectors, Eigen::RowMajor> rows(2, kNumSectors);
  rows.setZero();
  const std::vector<int> one = {3};
  EXPECT_THROW(EstimateParallaxBearing(rows, one, ParallaxBearingOptions{}), std::invalid_argument);
  const std::vector<int> bad = {3, 80};
  EXPECT_THROW(EstimateParallaxBearing(rows, bad, ParallaxBearingOptions{}), std::invalid_argument);
  Eigen::Matrix<float, Eigen::Dynamic, kNumSectors, Eigen::RowMajor> none(0, kNumSectors);
  EXPECT_FALSE(EstimateParallaxBearing(none, {}, ParallaxBearingOptions{}).valid);
}

TEST(ParallaxBearingTest, AtTheSpotItIsTheRigidBearing) {
  const TexturedRoom room = TexturedRoom::Irregular(5, 20);
  const Errors e = Query(room, {{0.0, 0.0}}, ParallaxBearingOptions{});
  EXPECT_LT(Max(e.warp), 1.5) << "median " << Median(e.warp);
  EXPECT_LT(Max(e.rigid), 1.5);
}

std::vector<Eigen::Vector2d> AMetreAway() {
  return {{1.0, 0.0}, {0.0, 1.0}, {-1.0, 0.0}, {0.0, -1.0}, {0.7, 0.7}, {-0.7, -0.7}};
}

// A step of a metre in a room whose walls are 1.5-4.5 m away: the near wall's sectors move
// more than the far ones, which the rigid alignment averages into a wrong rotation.
TEST(ParallaxBearingTest, HoldsWhereTheRigidAlignmentFailsAMetreAway) {
  const TexturedRoom room = TexturedRoom::Irregular(5, 20);
  const Errors e = Query(room, AMetreAway(), ParallaxBearingOptions{});
  EXPECT_GT(Median(e.rigid), 4.0);
  EXPECT_LT(Median(e.warp), 2.0);
  EXPECT_LT(Max(e.warp), 3.0);
  EXPECT_GT(Median(e.rigid), 3.0 * Median(e.warp));
}

// What the head's pan range shows of the room (about 240 degrees): rotation and step are
// harder to tell apart, and the warp still halves the rigid alignment's error.
TEST(ParallaxBearingTest, HoldsOnTheViewOfAHeadSweep) {
  const TexturedRoom room = TexturedRoom::Irregular(5, 20);
  const Errors e = Query(room, AMetreAway(), ParallaxBearingOptions{}, 240.0);
  EXPECT_GT(Median(e.rigid), 8.0);
  EXPECT_LT(Median(e.warp), 4.0);
  EXPECT_GT(Median(e.rigid), 2.0 * Median(e.warp));
}

// Away from the spot the sigma widens with the warp it needed: 3 sigma covers the errors.
TEST(ParallaxBearingTest, ThreeSigmaCoversTheErrorsAwayFromTheSpot) {
  const TexturedRoom room = TexturedRoom::Irregular(5, 20);
  for (const double fov : {360.0, 240.0}) {
    const Errors e = Query(room, AMetreAway(), ParallaxBearingOptions{}, fov);
    EXPECT_GE(e.covered, 0.9 * e.warp.size()) << fov;
  }
}

TEST(ParallaxBearingTest, APoolForgetsSectorsOlderThanItsWindow) {
  const TexturedRoom room = TexturedRoom::Irregular(5, 20);
  const MatchModel model(room.LearnSpot({0.0, 0.0}), AlignmentOptions{});
  ParallaxBearingOptions o;
  o.window_frames = 3;
  ParallaxBearingTracker tracker(o);
  const double fov = 60 * kDeg;
  const int first = tracker.Update(room.View({0, 0, 0}, 0.0, fov, 5), model).observed_sectors;
  EXPECT_GT(first, 10);
  EXPECT_GT(tracker.Update(room.View({0, 0, 0}, 1.5, fov, 5), model).observed_sectors, first);
  tracker.Update(room.View({0, 0, 0}, 1.5, fov, 5), model);
  // The first view's sectors are now three frames old.
  EXPECT_EQ(tracker.Update(room.View({0, 0, 0}, 1.5, fov, 5), model).observed_sectors, first);
  tracker.Reset();
  EXPECT_FALSE(tracker.Update(FrameFeatures{}, model).valid);
}

}  // namespace
}  // namespace panoloc::core
