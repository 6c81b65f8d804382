// The built-in worlds load, and give the method what it needs: many colour transitions along
// vertical lines in the band 0..25 degrees above the horizon, different in every direction.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "sim/world.h"

namespace panoloc::sim {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;

TEST(BuiltinWorldsTest, AllFiveAreThere) {
  const auto names = BuiltinWorldNames();
  for (const char* name : {"living_room", "childs_room", "office", "robocup_field", "tiny"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name;
  }
}

TEST(BuiltinWorldsTest, EveryOneLoadsWithAFreeStartPose) {
  for (const auto& name : BuiltinWorldNames()) {
    SCOPED_TRACE(name);
    const auto world = BuiltinWorld(name);
    ASSERT_NE(world, nullptr);
    EXPECT_EQ(world->name, name);
    EXPECT_FALSE(world->description.empty());
    EXPECT_EQ(world->kind, World::Kind::kRoom);
    const auto start = world->FindPose("start");
    ASSERT_TRUE(start.has_value());
    EXPECT_FALSE(world->Collides({start->x_m, start->y_m}, 0.15, 0.3));
    for (const auto& pose : world->poses) {
      EXPECT_FALSE(world->Collides({pose.x_m, pose.y_m}, 0.15, 0.3)) << pose.name;
    }
    // Cached: the same object twice.
    EXPECT_EQ(BuiltinWorld(name).get(), world.get());
  }
}

TEST(BuiltinWorldsTest, SizesAreThoseOfThePapersRooms) {
  auto size = [](const std::string& name) {
    const auto w = BuiltinWorld(name);
    return Eigen::Vector2d(w->max_corner() - w->min_corner());
  };
  EXPECT_EQ(size("living_room"), Eigen::Vector2d(5, 4));
  EXPECT_EQ(size("childs_room"), Eigen::Vector2d(3, 3));
  EXPECT_EQ(size("office"), Eigen::Vector2d(16, 8));
  EXPECT_EQ(size("robocup_field"), Eigen::Vector2d(6, 4));
  EXPECT_EQ(size("tiny"), Eigen::Vector2d(2, 2));
  EXPECT_GT(BuiltinWorld("living_room")->solids.size(), 10u);
  EXPECT_GT(BuiltinWorld("childs_room")->solids.size(), 15u);
  EXPECT_GT(BuiltinWorld("office")->solids.size(), 100u);
}

TEST(BuiltinWorldsTest, ExperimentLinesAreWalkable) {
  // The translation experiments walk straight lines; nothing may stand on them.
  for (const char* name : {"childs_room", "office"}) {
    SCOPED_TRACE(name);
    const auto world = BuiltinWorld(name);
    const auto a = world->FindPose("line_start"), b = world->FindPose("line_end");
    ASSERT_TRUE(a.has_value() && b.has_value());
    for (double t = 0; t <= 1.0; t += 0.01) {
      const Eigen::Vector2d p =
          Eigen::Vector2d(a->x_m, a->y_m) * (1 - t) + Eigen::Vector2d(b->x_m, b->y_m) * t;
      EXPECT_FALSE(world->Collides(p, 0.15, 0.3)) << p.transpose();
    }
  }
  const auto field = BuiltinWorld("robocup_field");
  for (const char* spot : {"spot_east", "spot_north", "spot_west", "spot_south", "centre"}) {
    const auto p = field->FindPose(spot);
    ASSERT_TRUE(p.has_value()) << spot;
    EXPECT_NEAR(std::hypot(p->x_m - 3.0, p->y_m - 2.0), std::string(spot) == "centre" ? 0 : 1,
                1e-9);
  }
}

TEST(BuiltinWorldsTest, TheTextIsEmbedded) {
  const std::filesystem::path cwd = std::filesystem::current_path();
  std::filesystem::current_path(std::filesystem::temp_directory_path());
  const std::string text = BuiltinWorldText("living_room");
  std::filesystem::current_path(cwd);
  EXPECT_THAT(text, HasSubstr("name: \"living_room\""));
  EXPECT_EQ(BuiltinWorldText("no_such_world"), "");
  try {
    BuiltinWorld("no_such_world");
    FAIL();
  } catch (const WorldError& e) {
    EXPECT_THAT(e.what(), HasSubstr("no_such_world"));
    EXPECT_THAT(e.what(), HasSubstr("living_room"));
  }
}

// Vertical colour transitions per column in the band 0..25 degrees above the horizon (the
// paper's sectors), as a coarse stand-in for its colour classes: a jump of more than 40 in
// |dY| + |dCb| + |dCr| between neighbouring rows.
struct BandStats {
  double transitions_per_column = 0;
  std::vector<double> signature;  // mean Y, Cb, Cr of 8 column strips
};

BandStats Band(const core::YCbCrImage& img, const core::CameraIntrinsics& k) {
  const double f = 0.5 * k.width / std::tan(0.5 * k.horizontal_fov_deg * kDeg);
  const int top = std::max(1, static_cast<int>(k.Cy() - f * std::tan(25 * kDeg)));
  const int bottom = static_cast<int>(k.Cy());
  BandStats s;
  s.signature.assign(8 * 3, 0.0);
  int transitions = 0;
  for (int x = 0; x < img.width; ++x) {
    for (int y = top; y < bottom; ++y) {
      const core::YCbCr a = img.At(x, y - 1), b = img.At(x, y);
      if (std::abs(a.y - b.y) + std::abs(a.cb - b.cb) + std::abs(a.cr - b.cr) > 40) ++transitions;
      const int strip = x * 8 / img.width;
      s.signature[strip * 3 + 0] += b.y;
      s.signature[strip * 3 + 1] += b.cb;
      s.signature[strip * 3 + 2] += b.cr;
    }
  }
  const double n = static_cast<double>(bottom - top) * img.width / 8;
  for (double& v : s.signature) v /= n;
  s.transitions_per_column = static_cast<double>(transitions) / img.width;
  return s;
}

TEST(BuiltinWorldsTest, RichAndDistinctAboveTheHorizonInEveryDirection) {
  const core::CameraIntrinsics k;
  for (const auto& name : BuiltinWorldNames()) {
    SCOPED_TRACE(name);
    const auto world = BuiltinWorld(name);
    Renderer renderer(world, k);
    const auto start = world->FindPose("spot").value_or(*world->FindPose("start"));
    std::vector<BandStats> views;
    for (int i = 0; i < 16; ++i) {
      const double heading = i * 22.5 * kDeg;
      core::YCbCrImage img;
      renderer.Render(CameraPoseInWorld(RobotGeometry(), start.x_m, start.y_m, heading, {}),
                      RenderSettings(), &img);
      views.push_back(Band(img, k));
    }
    double total = 0;
    for (int i = 0; i < 16; ++i) {
      total += views[i].transitions_per_column;
      // Furnished rooms have edges in every direction; even the plain RoboCup lab (plain
      // walls, a few posters, as in the paper's lab) has some.
      EXPECT_GT(views[i].transitions_per_column, name == "robocup_field" ? 0.1 : 0.5)
          << "heading " << i * 22.5;
    }
    EXPECT_GT(total / 16, name == "robocup_field" ? 0.8 : 2.0);
    // In the furnished rooms, views 90 degrees or more apart look different. The RoboCup
    // field is plain by design (two of its walls are alike); its posters are what tells
    // the directions apart, and the return experiment measures what that costs.
    if (name == "robocup_field") continue;
    for (int i = 0; i < 16; ++i) {
      for (int j = i + 4; j < 16 && j <= i + 12; ++j) {
        double d = 0;
        for (size_t c = 0; c < views[i].signature.size(); ++c) {
          d += std::abs(views[i].signature[c] - views[j].signature[c]);
        }
        EXPECT_GT(d / views[i].signature.size(), 4.0)
            << "headings " << i * 22.5 << " and " << j * 22.5;
      }
    }
  }
}

}  // namespace
}  // namespace panoloc::sim
