#include "core/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/horizon.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(CameraIntrinsicsTest, FocalLengthFromOpeningAngle) {
  CameraIntrinsics cam;
  // 208 px half width over tan(28.45 deg).
  EXPECT_NEAR(cam.FocalPx(), 208.0 / std::tan(28.45 * kDeg), 1e-9);
  EXPECT_EQ(cam.Validate(), "");
  cam.horizontal_fov_deg = 0;
  EXPECT_NE(cam.Validate().find("horizontal_fov_deg"), std::string::npos);
}

TEST(HeadGeometryTest, CameraSitsAheadOfTheTurningAxisAndSwingsWithThePan) {
  const HeadGeometry g;
  EXPECT_EQ(g.Validate(), "");
  JointState j;
  EXPECT_TRUE(CameraPositionInBody(g, j).isApprox(Eigen::Vector3d(0.135, 0.0, 0.25), 1e-12));
  // Panned left by 90 degrees: the camera swings about the pan axis to the left.
  j.head_pan = 90 * kDeg;
  EXPECT_TRUE(CameraPositionInBody(g, j).isApprox(Eigen::Vector3d(0.065, 0.07, 0.25), 1e-12));
  // The neck tilted down by 90 degrees points the neck forward.
  j = JointState{};
  j.neck_tilt = -90 * kDeg;
  EXPECT_TRUE(CameraPositionInBody(g, j).isApprox(Eigen::Vector3d(0.145, 0.0, 0.10), 1e-12));
  HeadGeometry bad;
  bad.neck_length_m = -0.1;
  EXPECT_NE(bad.Validate().find("neck_length_m"), std::string::npos);
}

TEST(ViewGeometryTest, LevelCameraLooksForwardAndRightIsClockwise) {
  CameraIntrinsics cam;
  const ViewGeometry g = ViewGeometry::FromJoints(cam, JointState{}, 0.0);
  const Eigen::Vector3d centre = g.Ray(cam.Cx(), cam.Cy());
  EXPECT_NEAR(centre.x(), 1.0, 1e-12);
  EXPECT_NEAR(centre.y(), 0.0, 1e-12);
  EXPECT_NEAR(centre.z(), 0.0, 1e-12);
  const double f = cam.FocalPx();
  EXPECT_NEAR(g.Azimuth(cam.Cx() + f * std::tan(10 * kDeg), cam.Cy()), -10 * kDeg, 1e-9);
  EXPECT_NEAR(g.Elevation(cam.Cx(), cam.Cy() - f * std::tan(10 * kDeg)), 10 * kDeg, 1e-9);
}

TEST(ViewGeometryTest, PanAndBodyHeadingAddUp) {
  CameraIntrinsics cam;
  JointState j;
  j.head_pan = 30 * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(cam, j, 45 * kDeg);
  EXPECT_NEAR(g.Azimuth(cam.Cx(), cam.Cy()), 75 * kDeg, 1e-9);
}

TEST(ViewGeometryTest, LevelHorizonIsTheCentreRow) {
  CameraIntrinsics cam;
  const auto h = ViewGeometry::FromJoints(cam, JointState{}, 0.0).ComputeHorizon();
  ASSERT_TRUE(h.has_value());
  EXPECT_NEAR(h->point.y(), cam.Cy(), 1e-9);
  EXPECT_NEAR(h->up.x(), 0.0, 1e-12);
  EXPECT_NEAR(h->up.y(), -1.0, 1e-12);
  EXPECT_NEAR(h->roll_rad, 0.0, 1e-12);
}

TEST(ViewGeometryTest, TiltingUpMovesTheHorizonDownByTheTangent) {
  CameraIntrinsics cam;
  JointState j;
  j.head_tilt = 10 * kDeg;
  const auto h = ViewGeometry::FromJoints(cam, j, 0.0).ComputeHorizon();
  ASSERT_TRUE(h.has_value());
  EXPECT_NEAR(h->point.y(), cam.Cy() + cam.FocalPx() * std::tan(10 * kDeg), 1e-9);
  // Neck tilt and head tilt with no pan between them add up.
  JointState k;
  k.neck_tilt = 4 * kDeg;
  k.head_tilt = 6 * kDeg;
  const auto h2 = ViewGeometry::FromJoints(cam, k, 0.0).ComputeHorizon();
  EXPECT_NEAR(h2->point.y(), h->point.y(), 1e-9);
}

TEST(ViewGeometryTest, RolledBodyTiltsHorizonAndKeepsAzimuthsAlongIt) {
  CameraIntrinsics cam;
  JointState j;
  j.body_roll = 8 * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(cam, j, 0.0);
  const auto h = g.ComputeHorizon();
  ASSERT_TRUE(h.has_value());
  EXPECT_NEAR(h->roll_rad, 8 * kDeg, 1e-9);
  // With roll only, the horizon passes through the principal point, and the point s pixels
  // along it (toward the image right) sees azimuth -atan(s / f), elevation 0.
  EXPECT_NEAR((h->point - Eigen::Vector2d(cam.Cx(), cam.Cy())).norm(), 0.0, 1e-9);
  for (double s : {-150.0, -60.0, 40.0, 180.0}) {
    const Eigen::Vector2d p = h->point + s * h->direction;
    EXPECT_NEAR(g.Azimuth(p.x(), p.y()), -std::atan(s / cam.FocalPx()), 1e-9) << s;
    EXPECT_NEAR(g.Elevation(p.x(), p.y()), 0.0, 1e-9) << s;
  }
  // Moving along `up` raises the elevation.
  const Eigen::Vector2d above = h->point + 50.0 * h->up;
  EXPECT_GT(g.Elevation(above.x(), above.y()), 5 * kDeg);
}

TEST(ViewGeometryTest, ProjectInvertsRay) {
  CameraIntrinsics cam;
  JointState j;
  j.head_pan = -20 * kDeg;
  j.head_tilt = 12 * kDeg;
  j.neck_tilt = -15 * kDeg;
  j.body_pitch = 3 * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(cam, j, 1.0);
  for (const auto& [u, v] : {std::pair{10.5, 20.5}, {200.0, 160.0}, {400.0, 300.0}}) {
    const auto p = g.Project(g.Ray(u, v));
    ASSERT_TRUE(p.has_value());
    EXPECT_NEAR(p->x(), u, 1e-6);
    EXPECT_NEAR(p->y(), v, 1e-6);
  }
  EXPECT_FALSE(g.Project(-g.Ray(cam.Cx(), cam.Cy())).has_value());
}

TEST(ViewGeometryTest, RollingShutterSkewsAzimuthByRow) {
  CameraIntrinsics cam;
  JointState j;
  j.head_pan_rate = 3.0;  // rad/s
  // 30 ms readout: rows differ by 3 * 0.03 = 0.09 rad from top to bottom.
  const ViewGeometry g = ViewGeometry::FromJoints(cam, j, 0.0, 0.03);
  const double top = g.Azimuth(cam.Cx(), 0.0);
  const double bottom = g.Azimuth(cam.Cx(), cam.height);
  EXPECT_NEAR(bottom - top, 0.09, 1e-3);
}

TEST(ViewGeometryTest, LookingStraightDownHasNoHorizon) {
  CameraIntrinsics cam;
  JointState j;
  j.head_tilt = -90 * kDeg;
  EXPECT_FALSE(ViewGeometry::FromJoints(cam, j, 0.0).ComputeHorizon().has_value());
}

}  // namespace
}  // namespace panoloc::core
