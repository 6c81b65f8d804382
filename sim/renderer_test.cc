#include "sim/renderer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>

#include "core/horizon.h"
#include "sim/kinematics.h"
#include "sim/world.h"

namespace panoloc::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A 4 x 4 m room, walls 1 m high, exact colours (no shading, no grain). `east_decals` go on the
// east wall (x = 4), whose u runs from y = 4 (u = 0) to y = 0 (u = 4). `extra` goes into the room.
std::string TestRoom(const std::string& east_decals, const std::string& extra = "",
                     const std::string& wall_color = "#323232") {
  return "texel_size_m: 0.0025\n"
         "room {\n"
         "  outline { x_m: 0 y_m: 0 } outline { x_m: 4 y_m: 0 }\n"
         "  outline { x_m: 4 y_m: 4 } outline { x_m: 0 y_m: 4 }\n"
         "  wall_height_m: 1.0\n"
         "  lighting { wall_shading: 0 ceiling_level: 1 }\n"
         "  default_wall { paint { color { hex: \"" +
         wall_color +
         "\" } } }\n"
         "  floor { paint { color { hex: \"#00c800\" } } }\n"
         "  ceiling { paint { color { hex: \"#0000c8\" } } }\n"
         "  wall { index: 1 surface { paint { color { hex: \"" +
         wall_color + "\" } } " + east_decals + " } }\n" + extra + "}\n";
}

std::string Decal(double u, double v, double w, double h, const std::string& hex) {
  std::ostringstream s;
  s << "decal { u_m: " << u << " v_m: " << v << " width_m: " << w << " height_m: " << h
    << " surface { paint { color { hex: \"" << hex << "\" } } } }";
  return s.str();
}

double Focal(const core::CameraIntrinsics& k) {
  return 0.5 * k.width / std::tan(0.5 * k.horizontal_fov_deg * kDeg);
}

Eigen::Vector2d Project(const CameraPose& pose, const core::CameraIntrinsics& k,
                        const Eigen::Vector3d& p) {
  const Eigen::Vector3d c = pose.world_from_camera.transpose() * (p - pose.position);
  const double f = Focal(k);
  return {k.Cx() + f * c.x() / c.z(), k.Cy() + f * c.y() / c.z()};
}

// Centre of mass (in x) of the pixels brighter than `threshold` in row y, between x0 and x1.
double BrightColumn(const RgbImage& img, int y, int x0, int x1, int threshold = 150) {
  double sum = 0, n = 0;
  for (int x = std::max(0, x0); x < std::min(img.width, x1); ++x) {
    if (img.Pixel(x, y)[0] > threshold) {
      sum += x + 0.5;
      n += 1;
    }
  }
  return n > 0 ? sum / n : -1.0;
}

// Centre of mass (in y) of the pixels darker than `threshold` in all channels in column x.
double DarkRow(const RgbImage& img, int x, int threshold = 60) {
  double sum = 0, n = 0;
  for (int y = 0; y < img.height; ++y) {
    const uint8_t* p = img.Pixel(x, y);
    if (std::max({p[0], p[1], p[2]}) < threshold) {
      sum += y + 0.5;
      n += 1;
    }
  }
  return n > 0 ? sum / n : -1.0;
}

TEST(RendererTest, AVerticalStripeAppearsWhereTheGeometrySays) {
  // A white stripe 2 cm wide, centred at y = 2.5 on the east wall (u = 4 - 2.5 = 1.5).
  auto world = ParseWorldText(TestRoom(Decal(1.49, 0, 0.02, 1, "#ffffff")), "stripe");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  core::JointState joints;
  joints.head_pan = 10 * kDeg;
  joints.head_tilt = 5 * kDeg;
  joints.neck_tilt = -3 * kDeg;
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 1.5, 2.0, 0.0, joints);
  RgbImage img;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  const Eigen::Vector2d expected = Project(pose, k, {4.0, 2.5, 0.5});
  ASSERT_GT(expected.y(), 0);
  ASSERT_LT(expected.y(), k.height);
  const int row = static_cast<int>(expected.y());
  const double found = BrightColumn(img, row, static_cast<int>(expected.x()) - 20,
                                    static_cast<int>(expected.x()) + 20);
  EXPECT_NEAR(found, expected.x(), 1.0);
}

TEST(RendererTest, StripesOnAnObliqueWallArePerspectiveCorrect) {
  auto world = ParseWorldText(
      TestRoom(Decal(0.79, 0, 0.02, 1, "#ffffff") + " " + Decal(2.49, 0, 0.02, 1, "#ffffff")),
      "oblique");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  // Looking 20 degrees left of the wall's normal: the wall recedes to the left.
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 1.0, 1.6, 20 * kDeg, {});
  RgbImage img;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  for (double y_world : {4.0 - 0.8, 4.0 - 2.5}) {
    const Eigen::Vector2d expected = Project(pose, k, {4.0, y_world, 0.3});
    ASSERT_GT(expected.x(), 0);
    ASSERT_LT(expected.x(), k.width);
    const double found =
        BrightColumn(img, static_cast<int>(expected.y()), static_cast<int>(expected.x()) - 15,
                     static_cast<int>(expected.x()) + 15);
    EXPECT_NEAR(found, expected.x(), 1.0) << "stripe at y = " << y_world;
  }
}

TEST(RendererTest, AHorizontalLineAtCameraHeightIsOnThePredictedRow) {
  const core::CameraIntrinsics k;
  core::JointState joints;
  joints.head_tilt = 10 * kDeg;
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 2.0, 2.0, 0.0, joints);
  const double z = pose.position.z();  // 0.25 + 0.07 sin(10 deg)
  auto world =
      ParseWorldText(TestRoom(Decal(0, z - 0.004, 4, 0.008, "#000000"), "", "#c8c8c8"), "line");
  Renderer renderer(world, k);
  RgbImage img;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  // At camera height the line is on the horizon: f tan(10 deg) below the centre.
  const double expected = Project(pose, k, {4.0, 2.0, z}).y();
  EXPECT_NEAR(expected, k.Cy() + Focal(k) * std::tan(10 * kDeg), 1e-6);
  EXPECT_NEAR(DarkRow(img, k.width / 2), expected, 1.0);
}

// Core finds the horizon from the joint angles; the renderer, with its own kinematics, must
// draw a line at camera height exactly there, even with the body rolled and pitched.
TEST(RendererTest, RenderedHorizonMatchesCoresHorizon) {
  const core::CameraIntrinsics k;
  core::JointState joints;
  joints.head_pan = -25 * kDeg;
  joints.head_tilt = 12 * kDeg;
  joints.neck_tilt = -8 * kDeg;
  joints.body_roll = 2.0 * kDeg;
  joints.body_pitch = -1.5 * kDeg;
  const double heading = 0.4;
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 2.0, 2.0, heading, joints);
  const double z = pose.position.z();
  const std::string band = Decal(0, z - 0.003, 4, 0.006, "#000000");
  auto world = ParseWorldText(
      "texel_size_m: 0.0025\n"
      "room {\n"
      "  outline { x_m: 0 y_m: 0 } outline { x_m: 4 y_m: 0 }\n"
      "  outline { x_m: 4 y_m: 4 } outline { x_m: 0 y_m: 4 }\n"
      "  wall_height_m: 1.0\n"
      "  lighting { wall_shading: 0 }\n"
      "  default_wall { paint { color { hex: \"#c8c8c8\" } } " +
          band +
          " }\n"
          "  floor { paint { color { hex: \"#c8c8c8\" } } }\n"
          "}\n",
      "horizon");
  Renderer renderer(world, k);
  RgbImage img;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  const auto horizon = core::ViewGeometry::FromJoints(k, joints, heading).ComputeHorizon();
  ASSERT_TRUE(horizon.has_value());
  EXPECT_NEAR(horizon->roll_rad, 0.0, 5 * kDeg);
  EXPECT_GT(std::abs(horizon->roll_rad), 0.5 * kDeg);  // the roll shows
  for (int x : {30, 120, 208, 300, 390}) {
    const double t = (x + 0.5 - horizon->point.x()) / horizon->direction.x();
    const double expected = horizon->point.y() + t * horizon->direction.y();
    EXPECT_NEAR(DarkRow(img, x), expected, 1.0) << "column " << x;
  }
}

TEST(RendererTest, FurnitureHidesTheWallBehindIt) {
  auto world = ParseWorldText(
      TestRoom("",
               "  furniture { box { x_m: 3 y_m: 2 size_x_m: 0.4 size_y_m: 0.4 } height_m: 0.6\n"
               "              side { paint { color { hex: \"#0000ff\" } } } }\n",
               "#ff0000"),
      "occlusion");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 1.0, 2.0, 0.0, {});
  RgbImage img;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  const uint8_t* centre = img.Pixel(k.width / 2, k.height / 2);
  EXPECT_EQ(centre[0], 0);
  EXPECT_EQ(centre[2], 255);
  // Beside the box, the red wall.
  const Eigen::Vector2d beside = Project(pose, k, {4.0, 1.0, 0.3});
  const uint8_t* wall = img.Pixel(static_cast<int>(beside.x()), static_cast<int>(beside.y()));
  EXPECT_EQ(wall[0], 255);
  EXPECT_EQ(wall[2], 0);
  // The box's edge (y = 1.8 at x = 2.8) is where the geometry says.
  const Eigen::Vector2d edge = Project(pose, k, {2.8, 1.8, 0.3});
  const int row = static_cast<int>(edge.y());
  EXPECT_EQ(img.Pixel(static_cast<int>(edge.x()) - 2, row)[2], 255);
  EXPECT_EQ(img.Pixel(static_cast<int>(edge.x()) + 2, row)[0], 255);
}

TEST(RendererTest, TableTopsShowTheirUndersideAndTheWallBelow) {
  auto world = ParseWorldText(
      TestRoom("",
               "  furniture { box { x_m: 3 y_m: 2 size_x_m: 1 size_y_m: 1.5 } z_min_m: 0.4\n"
               "              height_m: 0.04 side { paint { color { hex: \"#0000ff\" } } }\n"
               "              bottom { paint { color { hex: \"#ffff00\" } } } }\n",
               "#ff0000"),
      "table");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 1.0, 2.0, 0.0, {});
  RgbImage img;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  // Straight ahead, below the top: the red wall behind.
  const uint8_t* centre = img.Pixel(k.width / 2, k.height / 2);
  EXPECT_EQ(centre[0], 255);
  EXPECT_EQ(centre[1], 0);
  // A point of the underside (yellow), seen from below.
  const Eigen::Vector2d under = Project(pose, k, {3.0, 2.0, 0.4});
  const uint8_t* p = img.Pixel(static_cast<int>(under.x()), static_cast<int>(under.y()));
  EXPECT_EQ(p[0], static_cast<uint8_t>(std::lround(255 * 0.55)));  // underside shading
  EXPECT_EQ(p[2], 0);
  // The front edge of the top (blue), seen edge-on.
  const Eigen::Vector2d front = Project(pose, k, {2.5, 2.0, 0.42});
  EXPECT_EQ(img.Pixel(static_cast<int>(front.x()), static_cast<int>(front.y()))[2], 255);
}

TEST(RendererTest, FloorBelowAndCeilingAbove) {
  auto world = ParseWorldText(TestRoom(""), "floor");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  core::JointState down, up;
  down.neck_tilt = -60 * kDeg;
  up.head_tilt = 50 * kDeg;
  RgbImage img;
  renderer.RenderRgb(CameraPoseInWorld(RobotGeometry(), 2, 2, 0, down), RenderSettings(), &img);
  EXPECT_EQ(img.Pixel(k.width / 2, k.height / 2)[1], 200);  // green floor
  renderer.RenderRgb(CameraPoseInWorld(RobotGeometry(), 2, 2, 0, up), RenderSettings(), &img);
  EXPECT_EQ(img.Pixel(k.width / 2, 0)[2], 200);  // blue ceiling
  // Straight down and straight up still render (the nadir and zenith are in view).
  CameraPose pose;
  pose.position = {2, 2, 0.25};
  pose.world_from_camera =
      RotY(M_PI / 2) * CameraPoseInWorld(RobotGeometry(), 0, 0, 0, {}).world_from_camera;
  renderer.RenderRgb(pose, RenderSettings(), &img);
  EXPECT_EQ(img.Pixel(k.width / 2, k.height / 2)[1], 200);
}

double MeanY(const core::YCbCrImage& img) {
  double sum = 0;
  for (size_t i = 0; i < img.data.size(); i += 3) sum += img.data[i];
  return sum / (img.data.size() / 3);
}

TEST(RendererTest, SameSeedSamePixelsOtherSeedOtherNoise) {
  auto world = ParseWorldText(TestRoom("", "", "#808080"), "noise");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 1.0, 2.0, 0.0, {});
  RenderSettings s;
  s.noise_std = 2.0;
  s.noise_seed = 5;
  core::YCbCrImage a, b, c, clean;
  renderer.Render(pose, s, &a);
  renderer.Render(pose, s, &b);
  EXPECT_EQ(a.data, b.data);
  s.noise_seed = 6;
  renderer.Render(pose, s, &c);
  EXPECT_NE(a.data, c.data);
  s.noise_std = 0.0;
  renderer.Render(pose, s, &clean);
  // The noise has the configured spread on the flat grey wall (between the ceiling's edge, 100
  // rows above the centre, and the floor's, 23 below).
  double sum = 0, sum2 = 0, n = 0;
  for (int y = 70; y < k.height / 2 + 15; ++y) {
    for (int x = 0; x < k.width; ++x) {
      for (int ch = 0; ch < 3; ++ch) {
        const size_t i = (static_cast<size_t>(y) * k.width + x) * 3 + ch;
        const double d = static_cast<double>(a.data[i]) - clean.data[i];
        sum += d;
        sum2 += d * d;
        n += 1;
      }
    }
  }
  const double mean = sum / n;
  const double std = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.05);
  EXPECT_NEAR(std, std::sqrt(2.0 * 2.0 + 1.0 / 12.0), 0.1);  // plus rounding
}

TEST(RendererTest, ExposureChangesBrightnessMonotonicallyAndClips) {
  auto world = ParseWorldText(TestRoom("", "", "#808080"), "exposure");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  const CameraPose pose = CameraPoseInWorld(RobotGeometry(), 1.0, 2.0, 0.0, {});
  const double gains[] = {0.6, 1.0, 1.6}, shutters[] = {0.5, 1.0, 2.0};
  std::vector<std::pair<double, double>> by_exposure;
  for (double g : gains) {
    for (double sh : shutters) {
      RenderSettings s;
      s.exposure = g * sh;
      core::YCbCrImage img;
      renderer.Render(pose, s, &img);
      by_exposure.emplace_back(g * sh, MeanY(img));
    }
  }
  std::sort(by_exposure.begin(), by_exposure.end());
  for (size_t i = 1; i < by_exposure.size(); ++i) {
    EXPECT_GE(by_exposure[i].second, by_exposure[i - 1].second);
    if (by_exposure[i].first > by_exposure[i - 1].first && by_exposure[i].first <= 1.6) {
      EXPECT_GT(by_exposure[i].second, by_exposure[i - 1].second);
    }
  }
  // The brightest setting saturates the grey wall.
  RenderSettings s;
  s.exposure = 3.2;
  core::YCbCrImage img;
  renderer.Render(pose, s, &img);
  EXPECT_EQ(img.At(k.width / 2, k.height / 2 - 20).y, 255);
}

TEST(RendererTest, RollingShutterSkewsVerticalEdges) {
  auto world = ParseWorldText(TestRoom(Decal(1.99, 0, 0.02, 1, "#ffffff")), "skew");
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  CameraPose pose = CameraPoseInWorld(RobotGeometry(), 3.0, 2.0, 0.0, {});
  pose.position.z() = 0.5;  // the whole image is wall at 1 m
  RenderSettings s;
  const double total = 5.0 * kDeg;  // top to bottom
  s.shutter_yaw_per_row = total / k.height;
  RgbImage img;
  renderer.RenderRgb(pose, s, &img);
  const double top = BrightColumn(img, 0, 0, k.width);
  const double bottom = BrightColumn(img, k.height - 1, 0, k.width);
  // Later rows are turned further left, so the stripe sits further right in them.
  EXPECT_NEAR(bottom - top, Focal(k) * std::tan(total * (k.height - 1) / k.height), 1.5);
  EXPECT_NEAR(BrightColumn(img, k.height / 2, 0, k.width), k.Cx(), 1.5);
}

TEST(RendererTest, OutputHasTheIntrinsicsSize) {
  auto world = ParseWorldText(TestRoom(""), "size");
  core::CameraIntrinsics k;
  k.width = 208;
  k.height = 160;
  Renderer renderer(world, k);
  core::YCbCrImage img;
  renderer.Render(CameraPoseInWorld(RobotGeometry(), 2, 2, 0, {}), RenderSettings(), &img);
  EXPECT_EQ(img.width, 208);
  EXPECT_EQ(img.height, 160);
  EXPECT_TRUE(img.IsConsistent());
}

}  // namespace
}  // namespace panoloc::sim
