#include "sim/kinematics.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/camera.h"
#include "core/horizon.h"
#include "sim/internal/random.h"

namespace panoloc::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

core::JointState RandomJoints(internal::Rng& rng) {
  core::JointState j;
  j.head_pan = rng.Uniform(-93, 93) * kDeg;
  j.head_tilt = rng.Uniform(-20, 50) * kDeg;
  j.neck_tilt = rng.Uniform(-80, 3) * kDeg;
  j.body_roll = rng.Uniform(-3, 3) * kDeg;
  j.body_pitch = rng.Uniform(-3, 3) * kDeg;
  return j;
}

// Pinhole projection of a world point into the image of `pose`; false when behind the camera.
bool Project(const CameraPose& pose, const core::CameraIntrinsics& k, const Eigen::Vector3d& p,
             Eigen::Vector2d* pixel) {
  const Eigen::Vector3d c = pose.world_from_camera.transpose() * (p - pose.position);
  if (c.z() <= 1e-9) return false;
  const double f = 0.5 * k.width / std::tan(0.5 * k.horizontal_fov_deg * kDeg);
  *pixel = Eigen::Vector2d(k.Cx() + f * c.x() / c.z(), k.Cy() + f * c.y() / c.z());
  return true;
}

TEST(KinematicsTest, AtZeroJointsTheCameraLooksForwardFromItsHeight) {
  const RobotGeometry g;
  const CameraPose pose = CameraPoseInWorld(g, 1.0, 2.0, 0.0, core::JointState());
  EXPECT_NEAR(pose.position.x(), 1.135, 1e-12);
  EXPECT_NEAR(pose.position.y(), 2.0, 1e-12);
  EXPECT_NEAR(pose.position.z(), 0.25, 1e-12);
  // Optical axis forward (+x), image right = -y (the robot's right), image down = -z.
  EXPECT_TRUE(pose.world_from_camera.col(2).isApprox(Eigen::Vector3d(1, 0, 0)));
  EXPECT_TRUE(pose.world_from_camera.col(0).isApprox(Eigen::Vector3d(0, -1, 0)));
  EXPECT_TRUE(pose.world_from_camera.col(1).isApprox(Eigen::Vector3d(0, 0, -1)));
}

TEST(KinematicsTest, PanIsLeftAndTiltsAreUp) {
  core::JointState j;
  j.head_pan = 30 * kDeg;
  Eigen::Vector3d axis = BodyFromCamera(j).col(2);
  EXPECT_NEAR(std::atan2(axis.y(), axis.x()), 30 * kDeg, 1e-12);
  j = core::JointState();
  j.head_tilt = 20 * kDeg;
  axis = BodyFromCamera(j).col(2);
  EXPECT_NEAR(std::asin(axis.z()), 20 * kDeg, 1e-12);
  j = core::JointState();
  j.neck_tilt = -30 * kDeg;
  axis = BodyFromCamera(j).col(2);
  EXPECT_NEAR(std::asin(axis.z()), -30 * kDeg, 1e-12);
  j = core::JointState();
  j.body_pitch = 2 * kDeg;  // nose down
  axis = BodyFromCamera(j).col(2);
  EXPECT_NEAR(std::asin(axis.z()), -2 * kDeg, 1e-12);
  j = core::JointState();
  j.body_roll = 2 * kDeg;  // right side down: the image's right points down
  EXPECT_LT(BodyFromCamera(j).col(0).z(), 0.0);
}

TEST(KinematicsTest, NeckTiltDownLowersAndAdvancesTheCamera) {
  const RobotGeometry g;
  core::JointState j;
  j.neck_tilt = -90 * kDeg;  // beyond the ERS-7's range, to check the chain by hand
  const CameraPose pose = CameraPoseInWorld(g, 0, 0, 0, j);
  // The neck points forward: pivot (0.065, 0, 0.17) + 0.08 forward; the head then looks down
  // and the camera sits 0.07 below the tilt2 axis.
  EXPECT_NEAR(pose.position.x(), 0.065 + 0.08, 1e-12);
  EXPECT_NEAR(pose.position.z(), 0.17 - 0.07, 1e-12);
  EXPECT_TRUE(pose.world_from_camera.col(2).isApprox(Eigen::Vector3d(0, 0, -1)));
}

TEST(KinematicsTest, HeadingRotatesTheWholeChain) {
  const RobotGeometry g;
  const CameraPose pose = CameraPoseInWorld(g, 0, 0, 90 * kDeg, core::JointState());
  EXPECT_NEAR(pose.position.x(), 0.0, 1e-12);
  EXPECT_NEAR(pose.position.y(), 0.135, 1e-12);
  EXPECT_TRUE(pose.world_from_camera.col(2).isApprox(Eigen::Vector3d(0, 1, 0)));
}

TEST(KinematicsTest, RotationMatchesCoreCameraToBody) {
  internal::Rng rng(7);
  for (int i = 0; i < 200; ++i) {
    const core::JointState j = RandomJoints(rng);
    EXPECT_TRUE(BodyFromCamera(j).isApprox(core::CameraToBody(j), 1e-12)) << "sample " << i;
    const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 0, 0, 0.3, j);
    EXPECT_TRUE(
        pose.world_from_camera.isApprox(core::YawRotation(0.3) * core::CameraToBody(j), 1e-12));
  }
}

// Core's camera position (the parallax measurement's lever arm) against this chain's.
TEST(KinematicsTest, PositionMatchesCoreCameraPositionInBody) {
  internal::Rng rng(11);
  for (int i = 0; i < 200; ++i) {
    const core::JointState j = RandomJoints(rng);
    const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 0, 0, 0, j);
    EXPECT_TRUE(pose.position.isApprox(core::CameraPositionInBody(core::HeadGeometry(), j), 1e-12))
        << "sample " << i;
  }
}

// Core computes the horizon from its own kinematics; far-away points at the camera's height,
// projected through this chain, must lie on it.
TEST(KinematicsTest, FarPointsAtCameraHeightLieOnCoresHorizon) {
  const core::CameraIntrinsics k;
  internal::Rng rng(11);
  int checked = 0;
  for (int i = 0; i < 100; ++i) {
    core::JointState j = RandomJoints(rng);
    j.neck_tilt = rng.Uniform(-30, 3) * kDeg;  // keep the horizon in view often
    const double heading = rng.Uniform(-M_PI, M_PI);
    const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 0.5, -0.2, heading, j);
    const auto geometry = core::ViewGeometry::FromJoints(k, j, heading);
    const auto horizon = geometry.ComputeHorizon();
    ASSERT_TRUE(horizon.has_value());
    for (int a = -40; a <= 40; a += 10) {
      const double az =
          std::atan2(pose.world_from_camera(1, 2), pose.world_from_camera(0, 2)) + a * kDeg;
      const Eigen::Vector3d far =
          pose.position + 1e6 * Eigen::Vector3d(std::cos(az), std::sin(az), 0.0);
      Eigen::Vector2d px;
      if (!Project(pose, k, far, &px)) continue;
      if (!(px.x() > -k.width && px.x() < 2 * k.width)) continue;
      const Eigen::Vector2d rel = px - horizon->point;
      EXPECT_NEAR(rel.dot(horizon->up), 0.0, 1e-3) << "sample " << i << " azimuth " << a;
      ++checked;
    }
  }
  EXPECT_GT(checked, 300);
}

TEST(KinematicsTest, ProjectionMatchesCoreViewGeometry) {
  const core::CameraIntrinsics k;
  internal::Rng rng(3);
  for (int i = 0; i < 50; ++i) {
    const core::JointState j = RandomJoints(rng);
    const double heading = rng.Uniform(-M_PI, M_PI);
    const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 0, 0, heading, j);
    const auto geometry = core::ViewGeometry::FromJoints(k, j, heading);
    const Eigen::Vector3d dir = pose.world_from_camera * Eigen::Vector3d(0.1, -0.2, 1.0);
    Eigen::Vector2d mine;
    ASSERT_TRUE(Project(pose, k, pose.position + dir, &mine));
    const auto theirs = geometry.Project(dir);
    ASSERT_TRUE(theirs.has_value());
    EXPECT_NEAR((mine - *theirs).norm(), 0.0, 1e-6);
  }
}

TEST(KinematicsTest, GeometryValidateNamesTheField) {
  RobotGeometry g;
  EXPECT_EQ(g.Validate(), "");
  g.body_radius_m = 0;
  EXPECT_NE(g.Validate().find("body_radius_m"), std::string::npos);
}

}  // namespace
}  // namespace panoloc::sim
