#include "sim/fake_robot.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include "sim/kinematics.h"
#include "sim/world.h"

namespace panoloc::sim {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;

// A 6 x 4 m room with a low box (stops the robot) and a table top (does not).
std::shared_ptr<const World> TestWorld() {
  static const auto world = ParseWorldText(
      "room {\n"
      "  outline { x_m: 0 y_m: 0 } outline { x_m: 6 y_m: 0 }\n"
      "  outline { x_m: 6 y_m: 4 } outline { x_m: 0 y_m: 4 }\n"
      "  default_wall { stripes { horizontal: true width_m: 0.1 colors { hex: \"#204080\" }\n"
      "                           colors { hex: \"#e0c040\" } } }\n"
      "  furniture { name: \"box\" box { x_m: 4 y_m: 3 size_x_m: 0.5 size_y_m: 0.5 }\n"
      "              height_m: 0.4 }\n"
      "  furniture { name: \"table\" box { x_m: 4 y_m: 1 size_x_m: 0.8 size_y_m: 0.8 }\n"
      "              z_min_m: 0.7 height_m: 0.04 }\n"
      "}\n",
      "robot_test");
  return world;
}

FakeRobotOptions QuietOptions() {
  FakeRobotOptions o;
  o.odom_forward_noise = 0;
  o.odom_turn_noise = 0;
  o.odom_drift_noise = 0;
  return o;
}

void Walk(FakeRobot& robot, int steps) {
  for (int i = 0; i < steps; ++i) robot.StepWithoutImage();
}

TEST(FakeRobotTest, ValidateNamesTheBadField) {
  EXPECT_EQ(FakeRobotOptions().Validate(), "");
  FakeRobotOptions o;
  o.frame_rate_hz = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("frame_rate_hz"));
  o = FakeRobotOptions();
  o.odom_forward_noise = -0.1;
  EXPECT_THAT(o.Validate(), HasSubstr("odom_forward_noise"));
  o = FakeRobotOptions();
  o.readout_time_s = 0.1;
  EXPECT_THAT(o.Validate(), HasSubstr("readout_time_s"));
  o = FakeRobotOptions();
  o.intrinsics.width = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("width"));
  o = FakeRobotOptions();
  o.gain_factors[2] = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("gain_factors[2]"));
  o = FakeRobotOptions();
  o.joint_limits.pan_speed = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("joint_limits.pan_speed"));
  o = FakeRobotOptions();
  o.gait.max_forward_m_s = -1;
  EXPECT_THAT(o.Validate(), HasSubstr("gait.max_forward_m_s"));
  o = FakeRobotOptions();
  o.geometry.body_radius_m = -1;
  EXPECT_THAT(o.Validate(), HasSubstr("geometry.body_radius_m"));
  o = FakeRobotOptions();
  o.sensor_noise_std = NAN;
  EXPECT_THAT(o.Validate(), HasSubstr("sensor_noise_std"));
  EXPECT_THROW(FakeRobot(TestWorld(), o, {}), std::invalid_argument);
  EXPECT_THROW(FakeRobot(nullptr, FakeRobotOptions(), {}), std::invalid_argument);
}

TEST(FakeRobotTest, FramesComeAtTheFrameRateWithTheirJoints) {
  FakeRobot robot(TestWorld(), FakeRobotOptions(), {1, 2, 0});
  const SimFrame a = robot.Step();
  const SimFrame b = robot.Step();
  EXPECT_NEAR(a.time_s, 1.0 / 30, 1e-12);
  EXPECT_NEAR(b.time_s - a.time_s, 1.0 / 30, 1e-12);
  EXPECT_NEAR(robot.time_s(), 2.0 / 30, 1e-12);
  EXPECT_EQ(a.image.width, 416);
  EXPECT_EQ(a.image.height, 320);
  EXPECT_TRUE(a.image.IsConsistent());
  EXPECT_TRUE(robot.StepWithoutImage().image.data.empty());
}

TEST(FakeRobotTest, JointsMoveAtTheirSpeedLimitsWithinTheirRanges) {
  FakeRobot robot(TestWorld(), QuietOptions(), {1, 2, 0});
  robot.SetHeadTarget(120 * kDeg, 80 * kDeg, -100 * kDeg);  // beyond every limit
  SimFrame f = robot.StepWithoutImage();
  EXPECT_NEAR(f.joints.head_pan, 10 * kDeg, 1e-9);  // 300 deg/s for 1/30 s
  EXPECT_NEAR(f.joints.head_pan_rate, 300 * kDeg, 1e-9);
  EXPECT_NEAR(f.joints.head_tilt, 200.0 / 30 * kDeg, 1e-9);
  EXPECT_NEAR(f.joints.neck_tilt, -200.0 / 30 * kDeg, 1e-9);
  Walk(robot, 30);
  f = robot.StepWithoutImage();
  EXPECT_NEAR(f.joints.head_pan, 93 * kDeg, 1e-9);
  EXPECT_NEAR(f.joints.head_tilt, 50 * kDeg, 1e-9);
  EXPECT_NEAR(f.joints.neck_tilt, -80 * kDeg, 1e-9);
  EXPECT_EQ(f.joints.head_pan_rate, 0.0);
  robot.SetHeadNow(-30 * kDeg, 0, 0);
  EXPECT_NEAR(robot.joints().head_pan, -30 * kDeg, 1e-12);
}

TEST(FakeRobotTest, WalkingIntegratesThePoseAndClampsTheCommand) {
  FakeRobot robot(TestWorld(), QuietOptions(), {1, 2, 0});
  robot.SetWalk(1.0, 0.0);  // clamped to 0.3 m/s
  Walk(robot, 30);
  EXPECT_NEAR(robot.true_pose().x, 1.3, 1e-9);
  EXPECT_NEAR(robot.true_pose().y, 2.0, 1e-9);
  robot.SetWalk(0.0, 10.0);  // clamped to 1.5 rad/s
  Walk(robot, 30);
  EXPECT_NEAR(robot.true_pose().heading, 1.5, 1e-9);
  EXPECT_NEAR(robot.true_pose().x, 1.3, 1e-9);
  // Noise-free odometry follows, in the frame of the start pose.
  EXPECT_NEAR(robot.odometry().x, 0.3, 1e-9);
  EXPECT_NEAR(robot.odometry().heading, 1.5, 1e-9);
}

TEST(FakeRobotTest, OdometryStartsAtZeroInTheStartFrame) {
  FakeRobot robot(TestWorld(), QuietOptions(), {2, 2, M_PI / 2});
  robot.SetWalk(0.3, 0.0);
  Walk(robot, 30);
  EXPECT_NEAR(robot.true_pose().y, 2.3, 1e-9);
  EXPECT_NEAR(robot.odometry().x, 0.3, 1e-9);
  EXPECT_NEAR(robot.odometry().y, 0.0, 1e-9);
}

TEST(FakeRobotTest, WallsStopTheRobot) {
  FakeRobot robot(TestWorld(), QuietOptions(), {5.5, 2, 0});
  robot.SetWalk(0.3, 0.0);
  Walk(robot, 60);
  EXPECT_LE(robot.true_pose().x, 6.0 - 0.15);
  EXPECT_GT(robot.true_pose().x, 6.0 - 0.15 - 0.011);
  EXPECT_TRUE(robot.last_step_blocked());
  // Odometry counts only what the body did.
  EXPECT_NEAR(robot.odometry().x, robot.true_pose().x - 5.5, 1e-9);
  // Turning on the spot is still possible, and walking away.
  robot.SetWalk(0.3, 0.0);
  robot.Teleport({robot.true_pose().x, 2, M_PI});
  Walk(robot, 10);
  EXPECT_FALSE(robot.last_step_blocked());
  EXPECT_LT(robot.true_pose().x, 5.8);
}

TEST(FakeRobotTest, LowFurnitureStopsTheRobotButTableTopsDoNot) {
  FakeRobot robot(TestWorld(), QuietOptions(), {2.5, 3, 0});
  robot.SetWalk(0.3, 0.0);
  Walk(robot, 150);  // toward the box at x = 3.75..4.25
  EXPECT_LE(robot.true_pose().x, 3.75 - 0.15 + 1e-9);
  EXPECT_GT(robot.true_pose().x, 3.75 - 0.15 - 0.011);
  FakeRobot under(TestWorld(), QuietOptions(), {2.5, 1, 0});
  under.SetWalk(0.3, 0.0);
  Walk(under, 150);                                   // under the table at x = 3.6..4.4
  EXPECT_NEAR(under.true_pose().x, 2.5 + 1.5, 1e-6);  // 5 s at 0.3 m/s, unhindered
  EXPECT_FALSE(under.last_step_blocked());
}

TEST(FakeRobotTest, BlockedStepsCountInOdometryWhenConfigured) {
  FakeRobotOptions o = QuietOptions();
  o.odometry_counts_blocked_steps = true;
  FakeRobot robot(TestWorld(), o, {5.5, 2, 0});
  robot.SetWalk(0.3, 0.0);
  Walk(robot, 60);
  EXPECT_NEAR(robot.odometry().x, 0.6, 1e-9);
  EXPECT_LT(robot.true_pose().x, 5.86);
}

TEST(FakeRobotTest, TeleportDoesNotTellTheOdometry) {
  FakeRobot robot(TestWorld(), QuietOptions(), {1, 1, 0});
  robot.Teleport({3, 2, 1.0});
  EXPECT_NEAR(robot.true_pose().x, 3.0, 1e-12);
  EXPECT_NEAR(robot.true_pose().heading, 1.0, 1e-12);
  EXPECT_EQ(robot.odometry().x, 0.0);
  EXPECT_EQ(robot.odometry().heading, 0.0);
}

struct Stats {
  double mean = 0, std = 0;
};
Stats Of(const std::vector<double>& v) {
  Stats s;
  for (double x : v) s.mean += x;
  s.mean /= v.size();
  for (double x : v) s.std += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(s.std / (v.size() - 1));
  return s;
}

// Walks 1 m straight (and turns 90 degrees) many times with fixed seeds: the odometry's error
// has the configured per-metre and per-radian spread, at any frame rate.
TEST(FakeRobotTest, OdometryNoiseHasTheConfiguredStatistics) {
  for (double rate : {30.0, 60.0}) {
    std::vector<double> forward, heading, turn;
    for (uint32_t seed = 1; seed <= 400; ++seed) {
      FakeRobotOptions o;
      o.frame_rate_hz = rate;
      o.seed = seed;
      FakeRobot robot(TestWorld(), o, {1, 2, 0});
      robot.SetWalk(0.25, 0.0);
      Walk(robot, static_cast<int>(std::lround(4.0 * rate)));  // 1 m
      forward.push_back(robot.odometry().x);
      heading.push_back(robot.odometry().heading);
      robot.SetWalk(0.0, M_PI / 4);
      Walk(robot, static_cast<int>(std::lround(2.0 * rate)));  // pi / 2 rad
      turn.push_back(robot.odometry().heading - heading.back());
      EXPECT_NEAR(robot.true_pose().x, 2.0, 1e-9);
    }
    const Stats f = Of(forward), h = Of(heading), t = Of(turn);
    // 400 samples: the mean is within ~3 standard errors, the spread within ~15 %.
    EXPECT_NEAR(f.mean, 1.0, 3 * 0.05 / 20) << rate;
    EXPECT_NEAR(f.std, 0.05, 0.0075) << rate;
    EXPECT_NEAR(h.mean, 0.0, 3 * 0.02 / 20) << rate;
    EXPECT_NEAR(h.std, 0.02, 0.003) << rate;  // drift: radians per metre
    const double turn_std = 0.03 * std::sqrt(M_PI / 2);
    EXPECT_NEAR(t.mean, M_PI / 2, 3 * turn_std / 20) << rate;
    EXPECT_NEAR(t.std, turn_std, 0.15 * turn_std) << rate;
  }
}

TEST(FakeRobotTest, GaitBobbingIsReportedInTheJoints) {
  FakeRobot robot(TestWorld(), QuietOptions(), {1, 2, 0});
  double max_pitch = 0, max_roll = 0;
  robot.SetWalk(0.2, 0.0);
  for (int i = 0; i < 60; ++i) {
    const SimFrame f = robot.StepWithoutImage();
    max_pitch = std::max(max_pitch, std::abs(f.joints.body_pitch));
    max_roll = std::max(max_roll, std::abs(f.joints.body_roll));
    // The camera pose agrees with the reported joints (up to the body's lift).
    const Pose2 p = robot.true_pose();
    const CameraPose from_joints =
        CameraPoseInWorld(RobotGeometry(), p.x, p.y, p.heading, f.joints);
    EXPECT_TRUE(
        robot.camera_pose().world_from_camera.isApprox(from_joints.world_from_camera, 1e-12));
    EXPECT_NEAR((robot.camera_pose().position - from_joints.position).norm(), 0.0, 0.0041);
  }
  EXPECT_GT(max_pitch, 1.0 * kDeg);
  EXPECT_LE(max_pitch, 1.5 * kDeg + 1e-12);
  EXPECT_GT(max_roll, 0.5 * kDeg);
  EXPECT_LE(max_roll, 1.0 * kDeg + 1e-12);
  robot.SetWalk(0.0, 0.0);
  Walk(robot, 15);
  EXPECT_EQ(robot.joints().body_pitch, 0.0);
  EXPECT_EQ(robot.joints().body_roll, 0.0);
  FakeRobotOptions still = QuietOptions();
  still.gait_bobbing = false;
  FakeRobot steady(TestWorld(), still, {1, 2, 0});
  steady.SetWalk(0.2, 0.0);
  Walk(steady, 10);
  EXPECT_EQ(steady.joints().body_pitch, 0.0);
}

TEST(FakeRobotTest, DeterministicForASeed) {
  auto run = [](uint32_t seed) {
    FakeRobotOptions o;
    o.seed = seed;
    FakeRobot robot(TestWorld(), o, {1, 2, 0});
    robot.SetWalk(0.2, 0.3);
    robot.SetHeadTarget(0.5, 0.1, 0.0);
    SimFrame f;
    for (int i = 0; i < 5; ++i) f = robot.Step();
    return f;
  };
  const SimFrame a = run(3), b = run(3), c = run(4);
  EXPECT_EQ(a.image.data, b.image.data);
  EXPECT_EQ(a.odometry.x, b.odometry.x);
  EXPECT_NE(a.image.data, c.image.data);
  EXPECT_NE(a.odometry.x, c.odometry.x);
}

double MeanY(const core::YCbCrImage& img) {
  double sum = 0;
  for (size_t i = 0; i < img.data.size(); i += 3) sum += img.data[i];
  return sum / (img.data.size() / 3);
}

TEST(FakeRobotTest, CameraSettingsChangeBrightness) {
  FakeRobot robot(TestWorld(), FakeRobotOptions(), {1, 2, 0});
  double last = -1;
  for (CameraSetting s : {CameraSetting{0, 0}, CameraSetting{0, 1}, CameraSetting{1, 1},
                          CameraSetting{2, 1}, CameraSetting{2, 2}}) {
    robot.SetCameraSetting(s);
    const double y = MeanY(robot.Capture().image);
    EXPECT_GT(y, last);
    last = y;
  }
  robot.SetCameraSetting({7, -3});
  EXPECT_EQ(robot.camera_setting().gain, 2);
  EXPECT_EQ(robot.camera_setting().shutter, 0);
}

TEST(FakeRobotTest, RollingShutterFollowsTheHeadPanRate) {
  FakeRobotOptions o = QuietOptions();
  o.sensor_noise_std = 0;
  o.readout_time_s = 0.018;  // 5.4 degrees at 300 deg/s
  FakeRobot robot(TestWorld(), o, {3, 2, 0});
  const SimFrame still = robot.Capture();
  robot.SetHeadTarget(60 * kDeg, 0, 0);
  const SimFrame moving = robot.Step();
  EXPECT_NEAR(moving.joints.head_pan_rate, 300 * kDeg, 1e-9);
  o.readout_time_s = 0;
  FakeRobot global(TestWorld(), o, {3, 2, 0});
  global.SetHeadTarget(60 * kDeg, 0, 0);
  EXPECT_NE(moving.image.data, global.Step().image.data);
  EXPECT_EQ(still.image.width, 416);
}

// Where the robot cannot stand is named: outside the room, in low furniture, against a wall; a
// free place, or above a table top it walks under, is fine.
TEST(FakeRobotTest, WhyCannotStandNamesThePlace) {
  FakeRobot robot(TestWorld(), QuietOptions(), {1, 1, 0});
  EXPECT_EQ(robot.WhyCannotStand({1, 1, 0}), "");
  EXPECT_EQ(robot.WhyCannotStand({4, 1, 0}), "");  // under the table top
  EXPECT_THAT(robot.WhyCannotStand({50, 50, 0}), HasSubstr("outside the room"));
  EXPECT_THAT(robot.WhyCannotStand({4, 3, 0}), HasSubstr("in the furniture 'box'"));
  EXPECT_THAT(robot.WhyCannotStand({4, 2.7, 0}), HasSubstr("in the furniture 'box'"));
  EXPECT_THAT(robot.WhyCannotStand({0.05, 2, 0}), HasSubstr("closer to a wall"));
  // Asking does not move the robot.
  EXPECT_DOUBLE_EQ(robot.true_pose().x, 1.0);
}

}  // namespace
}  // namespace panoloc::sim
