#include "core/goto_controller.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace panoloc::core {
namespace {

TEST(GotoControllerTest, TurnsInPlaceTowardATargetBehind) {
  GotoController c(GotoOptions{});
  const GotoDecision d = c.Update(Eigen::Vector2d(-1, 0), 0.0, 0.0);
  EXPECT_EQ(d.status, GotoStatus::kRunning);
  EXPECT_DOUBLE_EQ(d.command.forward_m_s, 0.0);
  EXPECT_NEAR(std::abs(d.command.turn_rate_rad_s), 1.0, 1e-12);  // saturated
  EXPECT_NEAR(d.distance_m, 1.0, 1e-12);
}

TEST(GotoControllerTest, WalksForwardTowardATargetAhead) {
  GotoController c(GotoOptions{});
  const GotoDecision d = c.Update(Eigen::Vector2d(0.0, 2.0), std::numbers::pi / 2, 0.0);
  EXPECT_NEAR(d.bearing_to_target_rad, 0.0, 1e-12);
  EXPECT_NEAR(d.command.forward_m_s, 0.2, 1e-12);
  EXPECT_NEAR(d.command.turn_rate_rad_s, 0.0, 1e-12);
  // A target ahead and to the left: turn left (CCW) while walking.
  const GotoDecision e = c.Update(Eigen::Vector2d(-0.5, 2.0), std::numbers::pi / 2, 0.1);
  EXPECT_GT(e.command.turn_rate_rad_s, 0.0);
  EXPECT_GT(e.command.forward_m_s, 0.0);
}

TEST(GotoControllerTest, ClosedLoopReachesTheTargetAndArrives) {
  GotoOptions o;
  GotoController c(o);
  Eigen::Vector2d pos(0, 0);
  double heading = 2.0;
  const Eigen::Vector2d target(1.5, -0.7);
  const double dt = 1.0 / 30;
  GotoStatus status = GotoStatus::kRunning;
  int steps = 0;
  for (; steps < 30 * 120 && status == GotoStatus::kRunning; ++steps) {
    const GotoDecision d = c.Update(target - pos, heading, steps * dt);
    status = d.status;
    heading += d.command.turn_rate_rad_s * dt;
    pos += d.command.forward_m_s * dt * Eigen::Vector2d(std::cos(heading), std::sin(heading));
  }
  EXPECT_EQ(status, GotoStatus::kArrived);
  EXPECT_LT((target - pos).norm(), o.arrival_radius_m);
}

TEST(GotoControllerTest, AbortsWithoutProgress) {
  GotoOptions o;
  o.progress_window_s = 5.0;
  GotoController c(o);
  GotoStatus status = GotoStatus::kRunning;
  double t = 0;
  for (; t < 10 && status == GotoStatus::kRunning; t += 0.1) {
    status = c.Update(Eigen::Vector2d(1, 0), 0.0, t).status;  // the robot never gets closer
  }
  EXPECT_EQ(status, GotoStatus::kNoProgress);
  EXPECT_NEAR(t, 5.1, 0.15);
  EXPECT_STREQ(GotoStatusName(status), "no progress");
}

// The best distance is the smallest the no-progress rule counted: a swing back out does not
// raise it, and a gain under progress_min_m does not lower it.
TEST(GotoControllerTest, RemembersTheBestDistance) {
  GotoOptions o;
  o.progress_min_m = 0.02;
  GotoController c(o);
  EXPECT_TRUE(std::isinf(c.best_distance_m()));
  EXPECT_DOUBLE_EQ(c.seconds_without_progress(5.0), 0.0);
  c.Update(Eigen::Vector2d(0.5, 0), 0.0, 0.0);
  EXPECT_DOUBLE_EQ(c.best_distance_m(), 0.5);
  c.Update(Eigen::Vector2d(0.2, 0), 0.0, 0.2);
  c.Update(Eigen::Vector2d(0.4, 0), 0.0, 0.4);
  EXPECT_DOUBLE_EQ(c.best_distance_m(), 0.2);
  c.Update(Eigen::Vector2d(0.19, 0), 0.0, 0.6);
  EXPECT_DOUBLE_EQ(c.best_distance_m(), 0.2);
  // The clock runs from the update that set the best (0.2 s), not from the last update.
  EXPECT_DOUBLE_EQ(c.seconds_without_progress(0.6), 0.4);
  EXPECT_DOUBLE_EQ(c.seconds_without_progress(2.2), 2.0);
  c.Reset();
  EXPECT_TRUE(std::isinf(c.best_distance_m()));
  EXPECT_DOUBLE_EQ(c.seconds_without_progress(2.2), 0.0);
}

// The body sees the target 1 m ahead in the map (heading 90 deg there) while its odometry reads
// heading 0: the step's goal is 1 m along the odometry's x axis from where the odometry is.
TEST(GotoControllerTest, FinalStepGoalTurnsTheDisplacementIntoTheOdometryFrame) {
  const double quarter = std::numbers::pi / 2;
  const Eigen::Vector2d goal =
      FinalStepGoal(Eigen::Vector2d(2.0, 3.0), 0.0, quarter, Eigen::Vector2d(0.0, 1.0));
  EXPECT_NEAR(goal.x(), 3.0, 1e-12);
  EXPECT_NEAR(goal.y(), 3.0, 1e-12);
  // The same heading in both frames: the displacement as it is.
  const Eigen::Vector2d same =
      FinalStepGoal(Eigen::Vector2d(1.0, 0.0), 0.3, 0.3, Eigen::Vector2d(-0.2, 0.1));
  EXPECT_NEAR(same.x(), 0.8, 1e-12);
  EXPECT_NEAR(same.y(), 0.1, 1e-12);
}

TEST(GotoControllerTest, FinalStepOptionsTightenTheRadiusAndTheTime) {
  GotoOptions walk;
  walk.max_forward_speed_m_s = 0.15;
  FinalApproachOptions fa;
  const GotoOptions step = FinalStepOptions(walk, fa);
  EXPECT_DOUBLE_EQ(step.arrival_radius_m, fa.step_radius_m);
  EXPECT_DOUBLE_EQ(step.timeout_s, fa.step_timeout_s);
  EXPECT_DOUBLE_EQ(step.max_forward_speed_m_s, 0.15);
  walk.timeout_s = 4.0;  // a walk's shorter limit stays
  EXPECT_DOUBLE_EQ(FinalStepOptions(walk, fa).timeout_s, 4.0);
}

TEST(GotoControllerTest, FinalApproachStepsUntilCloseAndRefusesToCallAFarEndArrived) {
  FinalApproachOptions fa;
  fa.max_steps = 3;
  fa.tolerance_m = 0.03;
  const double accept = 0.25;
  EXPECT_EQ(NextFinalApproachStep(0.02, 0, fa, accept), FinalApproachNext::kArrived);
  EXPECT_EQ(NextFinalApproachStep(0.02, 3, fa, accept), FinalApproachNext::kArrived);
  EXPECT_EQ(NextFinalApproachStep(0.60, 0, fa, accept), FinalApproachNext::kStep);
  EXPECT_EQ(NextFinalApproachStep(0.10, 2, fa, accept), FinalApproachNext::kStep);
  // Every step walked: near enough counts as arrived, a far average does not.
  EXPECT_EQ(NextFinalApproachStep(0.10, 3, fa, accept), FinalApproachNext::kArrived);
  EXPECT_EQ(NextFinalApproachStep(0.25, 3, fa, accept), FinalApproachNext::kArrived);
  EXPECT_EQ(NextFinalApproachStep(0.51, 3, fa, accept), FinalApproachNext::kNotArrived);
  fa.max_steps = 0;  // no steps: the first look decides
  EXPECT_EQ(NextFinalApproachStep(0.51, 0, fa, accept), FinalApproachNext::kNotArrived);
}

// Looks taken at different odometry poses and map headings place one target point: their pool
// is the mean of the points, and a look that is off moves it by its share only.
TEST(GotoControllerTest, FinalApproachTargetPoolsEveryLookInTheOdometryFrame) {
  FinalApproachTarget pool;
  EXPECT_FALSE(pool.Mean().has_value());
  const double quarter = std::numbers::pi / 2;
  // The target 1 m along the odometry's x axis, seen from the origin with the map turned by a
  // quarter (map +y = odometry +x) and from (0.5, 0) with both frames alike.
  pool.Add(Eigen::Vector2d(0.0, 0.0), 0.0, quarter, Eigen::Vector2d(0.0, 1.0));
  pool.Add(Eigen::Vector2d(0.5, 0.0), 0.2, 0.2, Eigen::Vector2d(0.5, 0.0));
  ASSERT_EQ(pool.count(), 2);
  EXPECT_NEAR(pool.Mean()->x(), 1.0, 1e-12);
  EXPECT_NEAR(pool.Mean()->y(), 0.0, 1e-12);
  // Two more looks 0.3 m off to the side: the pool moves by half of that.
  pool.Add(Eigen::Vector2d(1.0, 0.0), 0.0, 0.0, Eigen::Vector2d(0.0, 0.3));
  pool.Add(Eigen::Vector2d(1.0, 0.0), 0.0, 0.0, Eigen::Vector2d(0.0, 0.3));
  EXPECT_NEAR(pool.Mean()->x(), 1.0, 1e-12);
  EXPECT_NEAR(pool.Mean()->y(), 0.15, 1e-12);
}

}  // namespace
}  // namespace panoloc::core
