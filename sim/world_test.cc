#include "sim/world.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "sim/image_io.h"

namespace panoloc::sim {
namespace {

using ::testing::HasSubstr;

// A 4 x 3 m room; `extra` is inserted into the room block.
std::string Room(const std::string& extra = "") {
  return "name: \"test\"\n"               // line 1
         "room {\n"                       // line 2
         "  outline { x_m: 0 y_m: 0 }\n"  // line 3
         "  outline { x_m: 4 y_m: 0 }\n"  // line 4
         "  outline { x_m: 4 y_m: 3 }\n"  // line 5
         "  outline { x_m: 0 y_m: 3 }\n"  // line 6
         "  wall_height_m: 2.0\n" +       // line 7
         extra +                          // line 8...
         "}\n";
}

std::string ErrorOf(const std::string& text, const std::string& file = "bad.textproto") {
  try {
    ParseWorldText(text, file);
  } catch (const WorldError& e) {
    return e.what();
  }
  return "";
}

class TempDir {
 public:
  TempDir() {
    path_ = std::filesystem::temp_directory_path() /
            ("panoloc_world_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  static inline int counter_ = 0;
  std::filesystem::path path_;
};

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

TEST(WorldTest, ParsesARoomIntoWallsAndDefaults) {
  auto world = ParseWorldText(Room(), "room.textproto");
  EXPECT_EQ(world->kind, World::Kind::kRoom);
  EXPECT_EQ(world->name, "test");
  EXPECT_EQ(world->num_walls, 4);
  EXPECT_EQ(world->faces.size(), 4u);
  EXPECT_DOUBLE_EQ(world->wall_height_m, 2.0);
  EXPECT_DOUBLE_EQ(world->light_level, 1.0);
  EXPECT_GE(world->floor_texture, 0);
  EXPECT_GE(world->ceiling_texture, 0);
  EXPECT_EQ(world->min_corner(), Eigen::Vector2d(0, 0));
  EXPECT_EQ(world->max_corner(), Eigen::Vector2d(4, 3));
}

TEST(WorldTest, WallUStartsAtTheLeftEndSeenFromInsideForEitherOrientation) {
  // Counter-clockwise: wall 1 joins (4,0) to (4,3); seen from inside, its left end is (4,3).
  auto ccw = ParseWorldText(Room(), "ccw.textproto");
  EXPECT_EQ(ccw->faces[1].a, Eigen::Vector2d(4, 3));
  EXPECT_EQ(ccw->faces[1].b, Eigen::Vector2d(4, 0));
  // Clockwise outline: wall 0 joins (0,0) to (0,3); seen from inside (facing -x), left is (0,0).
  auto cw = ParseWorldText(
      "room { outline { x_m: 0 y_m: 0 } outline { x_m: 0 y_m: 3 } outline { x_m: 4 y_m: 3 } "
      "outline { x_m: 4 y_m: 0 } }",
      "cw.textproto");
  EXPECT_EQ(cw->faces[0].a, Eigen::Vector2d(0, 0));
  EXPECT_EQ(cw->faces[0].b, Eigen::Vector2d(0, 3));
  EXPECT_DOUBLE_EQ(cw->wall_height_m, 2.5);  // the default
}

TEST(WorldTest, ParsesNamedLightingChangesWithDefaults) {
  auto world = ParseWorldText(Room() +
                                  "lighting_change { name: \"evening\" gain: 0.7 red_gain: 1.1 }\n"
                                  "lighting_change { name: \"flat\" gamma: 0.8 }\n",
                              "light.textproto");
  ASSERT_EQ(world->lighting_changes.size(), 2u);
  EXPECT_EQ(world->lighting_changes[0].name, "evening");
  EXPECT_DOUBLE_EQ(world->lighting_changes[0].gain, 0.7);
  EXPECT_DOUBLE_EQ(world->lighting_changes[0].gamma, 1.0);
  EXPECT_DOUBLE_EQ(world->lighting_changes[0].channel_gain[0], 1.1);
  EXPECT_DOUBLE_EQ(world->lighting_changes[0].channel_gain[2], 1.0);
  EXPECT_DOUBLE_EQ(world->lighting_changes[1].gamma, 0.8);
}

TEST(WorldTest, ALightingChangeWithAZeroGainOrATakenNameIsAnError) {
  const std::string error = ErrorOf(Room() +
                                    "lighting_change { name: \"a\" gain: 0 }\n"
                                    "lighting_change { name: \"a\" }\n");
  EXPECT_THAT(error, HasSubstr("bad.textproto:10:"));
  EXPECT_THAT(error, HasSubstr("gain"));
  EXPECT_THAT(error, HasSubstr("must be in (0, 100)"));
  EXPECT_THAT(error, HasSubstr("\"a\" is given twice"));
}

TEST(WorldTest, UnknownFieldIsAnErrorNamingFileLineAndField) {
  const std::string error = ErrorOf(Room("  wal { index: 0 }\n"), "living.textproto");
  EXPECT_THAT(error, HasSubstr("living.textproto:8:"));
  EXPECT_THAT(error, HasSubstr("\"wal\""));
}

TEST(WorldTest, SyntaxErrorNamesTheLine) {
  const std::string error = ErrorOf(Room("  wall_height_m 2.0\n"));
  EXPECT_THAT(error, HasSubstr("bad.textproto:8:"));
}

TEST(WorldTest, WrongTypeNamesTheField) {
  const std::string error = ErrorOf(Room("  furniture { height_m: \"tall\" }\n"));
  EXPECT_THAT(error, HasSubstr("bad.textproto:8:"));
  EXPECT_THAT(error, HasSubstr("height_m"));
}

TEST(WorldTest, NegativeSizeNamesLineAndFieldPath) {
  const std::string error =
      ErrorOf(Room("  furniture {\n"                                         // line 8
                   "    box { x_m: 1 y_m: 1 size_x_m: -0.5 size_y_m: 1 }\n"  // line 9
                   "    height_m: 0.5\n"
                   "  }\n"));
  EXPECT_THAT(error, HasSubstr("bad.textproto:9:"));
  EXPECT_THAT(error, HasSubstr("room.furniture[0].box.size_x_m"));
  EXPECT_THAT(error, HasSubstr("negative"));
}

TEST(WorldTest, MissingHeightIsAnError) {
  const std::string error =
      ErrorOf(Room("  furniture { box { x_m: 1 y_m: 1 size_x_m: 0.5 size_y_m: 1 } }\n"));
  EXPECT_THAT(error, HasSubstr("room.furniture[0].height_m: must be positive"));
}

TEST(WorldTest, OutlineWithTwoPointsIsAnError) {
  const std::string error = ErrorOf(
      "room {\n"
      "  outline { x_m: 0 y_m: 0 }\n"
      "  outline { x_m: 4 y_m: 0 }\n"
      "}\n");
  EXPECT_THAT(error, HasSubstr("bad.textproto:2:"));
  EXPECT_THAT(error, HasSubstr("room.outline"));
  EXPECT_THAT(error, HasSubstr("at least 3 points"));
}

TEST(WorldTest, SelfIntersectingOutlineIsAnError) {
  const std::string error = ErrorOf(
      "room { outline { x_m: 0 y_m: 0 } outline { x_m: 4 y_m: 3 } outline { x_m: 4 y_m: 0 } "
      "outline { x_m: 0 y_m: 3 } }");
  EXPECT_THAT(error, HasSubstr("room.outline"));
  EXPECT_THAT(error, HasSubstr("cross"));
}

TEST(WorldTest, MissingImageFileIsAnErrorNamingTheField) {
  const std::string error =
      ErrorOf(Room("  wall { index: 2 surface { image { path: \"no_such_poster.png\" } } }\n"));
  EXPECT_THAT(error, HasSubstr("bad.textproto:8:"));
  EXPECT_THAT(error, HasSubstr("room.wall[0].surface.image.path"));
  EXPECT_THAT(error, HasSubstr("no_such_poster.png"));
}

TEST(WorldTest, WallIndexOutOfRangeAndTwiceAreErrors) {
  EXPECT_THAT(ErrorOf(Room("  wall { index: 4 }\n")), HasSubstr("room.wall[0].index: wall 4"));
  EXPECT_THAT(ErrorOf(Room("  wall { index: 1 }\n  wall { index: 1 }\n")),
              HasSubstr("room.wall[1].index: wall 1 is given twice"));
}

TEST(WorldTest, BadColourAndFractionAreErrors) {
  EXPECT_THAT(ErrorOf(Room("  default_wall { paint { color { r: 300 } } }\n")),
              HasSubstr("room.default_wall.paint.color.r: must be in 0..255"));
  EXPECT_THAT(ErrorOf(Room("  default_wall { paint { color { hex: \"red\" } } }\n")),
              HasSubstr("color.hex"));
  EXPECT_THAT(ErrorOf(Room("  default_wall { window { curtain_fraction: 0.7 } }\n")),
              HasSubstr("window.curtain_fraction"));
}

TEST(WorldTest, DecalNeedsASize) {
  EXPECT_THAT(ErrorOf(Room("  default_wall { decal { u_m: 1 v_m: 1 width_m: 0.5 } }\n")),
              HasSubstr("room.default_wall.decal[0].height_m: must be positive"));
}

TEST(WorldTest, NewerFormatVersionIsRefused) {
  EXPECT_THAT(ErrorOf("format_version: 2\n" + Room()),
              HasSubstr("format_version: version 2 is newer than this reader (1)"));
}

TEST(WorldTest, ASceneIsRequired) {
  EXPECT_THAT(ErrorOf("name: \"empty\"\n"), HasSubstr("needs a scene"));
}

TEST(WorldTest, SeveralErrorsAreAllReported) {
  const std::string error =
      ErrorOf(Room("  wall { index: 9 }\n  furniture { box { size_x_m: 1 } height_m: 1 }\n"));
  EXPECT_THAT(error, HasSubstr("room.wall[0].index"));
  EXPECT_THAT(error, HasSubstr("room.furniture[0].box.size_y_m"));
}

TEST(WorldTest, LoadWorldFileResolvesImagesNextToTheFile) {
  TempDir dir;
  RgbImage poster(4, 2);
  for (auto& b : poster.data) b = 200;
  std::string error;
  ASSERT_TRUE(SavePng(dir.File("poster.png"), poster, &error)) << error;
  WriteFile(dir.File("room.textproto"),
            Room("  default_wall { image { path: \"poster.png\" width_m: 0.4 } }\n"));
  auto world = LoadWorldFile(dir.File("room.textproto"));
  const Texture& t = world->textures[world->faces[0].texture];
  EXPECT_EQ(t.Texel(0.5, 0.5, 0)[0], 200);
}

TEST(WorldTest, LoadWorldFileNamesAMissingFile) {
  try {
    LoadWorldFile("/nonexistent/world.textproto");
    FAIL();
  } catch (const WorldError& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/world.textproto"));
  }
}

TEST(WorldTest, FurnitureBecomesSolidsWithFacesAndCaps) {
  auto world = ParseWorldText(
      Room("  furniture { name: \"table\" box { x_m: 2 y_m: 1.5 size_x_m: 1 size_y_m: 0.6 }\n"
           "              z_min_m: 0.7 height_m: 0.04 }\n"
           "  furniture { polygon { point { x_m: 0.5 y_m: 0.5 } point { x_m: 0.5 y_m: 1 }\n"
           "              point { x_m: 1 y_m: 0.5 } } height_m: 0.4 }\n"),
      "f.textproto");
  ASSERT_EQ(world->solids.size(), 2u);
  EXPECT_EQ(world->faces.size(), 4u + 4u + 3u);
  const Solid& table = world->solids[0];
  EXPECT_EQ(table.name, "table");
  EXPECT_GE(table.top_texture, 0);
  EXPECT_GE(table.bottom_texture, 0);  // raised: its underside is visible
  EXPECT_LT(world->solids[1].bottom_texture, 0);
  EXPECT_GT(table.polygon.size(), 0u);
  EXPECT_TRUE(table.Contains({2.4, 1.7}));
  EXPECT_FALSE(table.Contains({2.6, 1.5}));
}

TEST(WorldTest, GroupsRepeatFurnitureAtEachInstance) {
  auto world = ParseWorldText(
      Room("  group {\n"
           "    furniture { box { x_m: 0.5 y_m: 0 size_x_m: 0.2 size_y_m: 0.2 } height_m: 1 }\n"
           "    instance { x_m: 1 y_m: 1 }\n"
           "    instance { x_m: 3 y_m: 1 yaw_deg: 90 }\n"
           "  }\n"),
      "g.textproto");
  ASSERT_EQ(world->solids.size(), 2u);
  EXPECT_TRUE(world->solids[0].Contains({1.5, 1.0}));
  EXPECT_TRUE(world->solids[1].Contains({3.0, 1.5}));  // turned 90 degrees about (3, 1)
  // Both instances share one raster per side.
  EXPECT_EQ(world->faces[4].texture, world->faces[8].texture);
}

TEST(WorldTest, CollidesWithWallsAndLowFurnitureOnly) {
  auto world = ParseWorldText(
      Room("  furniture { box { x_m: 2 y_m: 1.5 size_x_m: 0.4 size_y_m: 0.4 } height_m: 0.5 }\n"
           "  furniture { box { x_m: 3.2 y_m: 1.5 size_x_m: 0.6 size_y_m: 0.6 }\n"
           "              z_min_m: 0.7 height_m: 0.05 }\n"),
      "c.textproto");
  EXPECT_FALSE(world->Collides({1.0, 1.5}, 0.15, 0.3));
  EXPECT_TRUE(world->Collides({0.1, 1.5}, 0.15, 0.3));   // near the west wall
  EXPECT_TRUE(world->Collides({-1.0, 1.5}, 0.15, 0.3));  // outside
  EXPECT_TRUE(world->Collides({1.7, 1.5}, 0.15, 0.3));   // touching the box
  EXPECT_TRUE(world->Collides({2.0, 1.5}, 0.15, 0.3));   // inside the box
  EXPECT_FALSE(world->Collides({3.2, 1.5}, 0.15, 0.3));  // under the table top
  EXPECT_TRUE(world->Collides({3.2, 1.5}, 0.15, 0.8));   // a taller robot would hit it
}

TEST(WorldTest, NamedPosesAreFound) {
  auto world = ParseWorldText("pose { name: \"spot\" x_m: 1 y_m: 2 heading_deg: 90 }\n" + Room(),
                              "p.textproto");
  auto spot = world->FindPose("spot");
  ASSERT_TRUE(spot.has_value());
  EXPECT_DOUBLE_EQ(spot->x_m, 1.0);
  EXPECT_NEAR(spot->heading_rad, M_PI / 2, 1e-12);
  EXPECT_FALSE(world->FindPose("nowhere").has_value());
  EXPECT_THAT(ErrorOf("pose { name: \"a\" } pose { name: \"a\" }\n" + Room()),
              HasSubstr("pose[1].name: \"a\" is given twice"));
}

TEST(WorldTest, StartPoseOutsideTheRoomIsRefusedNamingIt) {
  const std::string error = ErrorOf("pose { name: \"start\" x_m: 9 y_m: 1 }\n" + Room());
  EXPECT_THAT(error, HasSubstr("pose[0]"));
  EXPECT_THAT(error, HasSubstr("\"start\" at (9, 1) m is outside the room's floor outline"));
  EXPECT_NO_THROW(
      ParseWorldText("pose { name: \"start\" x_m: 2 y_m: 1 }\n" + Room(), "in.textproto"));
}

TEST(WorldTest, LoadWorldFileStopsReadingAFileWithoutEnd) {
  try {
    LoadWorldFile("/dev/zero");
    FAIL();
  } catch (const WorldError& e) {
    EXPECT_THAT(e.what(), HasSubstr("/dev/zero: larger than"));
  }
}

TEST(WorldTest, TextureMipLevelsAverage) {
  RgbImage base(4, 2);
  for (int x = 0; x < 4; ++x) {
    for (int y = 0; y < 2; ++y) base.Pixel(x, y)[0] = x < 2 ? 0 : 200;
  }
  Texture t(base, 0.01);
  EXPECT_EQ(t.levels(), 2);
  EXPECT_EQ(t.Texel(0.005, 0.005, 0)[0], 0);
  EXPECT_EQ(t.Texel(0.035, 0.005, 0)[0], 200);
  EXPECT_EQ(t.Texel(0.005, 0.005, 1)[0], 0);
  EXPECT_EQ(t.Texel(0.035, 0.005, 1)[0], 200);
  EXPECT_EQ(t.LevelFor(0.005), 0);
  EXPECT_EQ(t.LevelFor(0.025), 1);
  EXPECT_EQ(t.LevelFor(10.0), 1);
}

}  // namespace
}  // namespace panoloc::sim
