// Panorama backdrops: a synthetic equirectangular PNG written with libpng, a CSV manifest, and
// perspective views rendered from it.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <png.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "sim/fake_robot.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "sim/world.h"

namespace panoloc::sim {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;
constexpr int kWidth = 720;  // 0.5 degree per pixel
constexpr int kHeight = 360;

// The colour of 45-degree column sector s (0..7, counted from the image's left edge).
void SectorColor(int s, bool inverted, uint8_t rgb[3]) {
  rgb[0] = static_cast<uint8_t>(s * 30);
  rgb[1] = static_cast<uint8_t>(255 - s * 30);
  rgb[2] = static_cast<uint8_t>((s % 2) * 200);
  if (inverted) {
    for (int k = 0; k < 3; ++k) rgb[k] = static_cast<uint8_t>(255 - rgb[k]);
  }
}

// Writes an equirectangular test image with libpng: 8 column sectors of distinct colours and a
// black line along the horizon.
void WriteEquirectangular(const std::string& path, bool inverted) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  ASSERT_FALSE(setjmp(png_jmpbuf(png)));
  png_init_io(png, f);
  png_set_IHDR(png, info, kWidth, kHeight, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  std::vector<uint8_t> row(kWidth * 3);
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      SectorColor(x / (kWidth / 8), inverted, &row[x * 3]);
      if (y == kHeight / 2 - 1 || y == kHeight / 2)
        row[x * 3] = row[x * 3 + 1] = row[x * 3 + 2] = 0;
    }
    png_write_row(png, row.data());
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  std::fclose(f);
}

class PanoramaTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("panoloc_panorama_test_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_ / "photos");
    WriteEquirectangular((dir_ / "photos" / "a.png").string(), false);
    WriteEquirectangular((dir_ / "photos" / "b.png").string(), true);
    Write("set.csv",
          "image,x_m,y_m,yaw_deg\n"
          "photos/a.png,0.0,0.0,30\n"
          "photos/b.png,3.0,0.0,0\n");
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  void Write(const std::string& name, const std::string& text) const {
    std::ofstream out(Path(name));
    out << text;
  }

  // The colour at the image centre when looking at `heading` from (x, y).
  static std::array<int, 3> CentreColor(Renderer& renderer, double x, double y, double heading) {
    RgbImage img;
    renderer.RenderRgb(CameraPoseInWorld(RobotGeometry(), x, y, heading, {}), RenderSettings(),
                       &img);
    const uint8_t* p = img.Pixel(img.width / 2, img.height / 2 - 20);  // above the black line
    return {p[0], p[1], p[2]};
  }

  std::filesystem::path dir_;
};

std::array<int, 3> Expected(int sector, bool inverted) {
  uint8_t rgb[3];
  SectorColor(sector, inverted, rgb);
  return {rgb[0], rgb[1], rgb[2]};
}

TEST_F(PanoramaTest, ManifestLoadsEveryCapture) {
  auto world = LoadPanoramaSet(Path("set.csv"));
  EXPECT_EQ(world->kind, World::Kind::kPanorama);
  ASSERT_EQ(world->captures.size(), 2u);
  EXPECT_NEAR(world->captures[0].yaw_rad, 30 * kDeg, 1e-12);
  EXPECT_EQ(world->captures[1].x_m, 3.0);
  EXPECT_EQ(world->captures[0].image->width, kWidth);
  EXPECT_FALSE(world->Collides({100, 100}, 0.15, 0.3));
}

TEST_F(PanoramaTest, ViewsFollowTheYawConvention) {
  auto world = LoadPanoramaSet(Path("set.csv"));
  Renderer renderer(world, core::CameraIntrinsics());
  // The image's centre column (the boundary of sectors 3 and 4) looks at heading 30 degrees;
  // headings clockwise from it (smaller) are to the right in the image (sector 4 and on).
  EXPECT_EQ(CentreColor(renderer, 0, 0, (30 - 22.5) * kDeg), Expected(4, false));
  EXPECT_EQ(CentreColor(renderer, 0, 0, (30 + 22.5) * kDeg), Expected(3, false));
  EXPECT_EQ(CentreColor(renderer, 0, 0, (30 - 22.5 - 90) * kDeg), Expected(6, false));
  EXPECT_EQ(CentreColor(renderer, 0, 0, (30 + 180 - 22.5) * kDeg), Expected(0, false));
  EXPECT_EQ(CentreColor(renderer, 0, 0, (30 + 180 + 22.5) * kDeg), Expected(7, false));
}

TEST_F(PanoramaTest, TheNearestCaptureIsSeen) {
  auto world = LoadPanoramaSet(Path("set.csv"));
  Renderer renderer(world, core::CameraIntrinsics());
  // Capture b has yaw 0: heading -22.5 degrees is sector 4 of its (inverted) image.
  EXPECT_EQ(CentreColor(renderer, 2.9, 0.1, -22.5 * kDeg), Expected(4, true));
  EXPECT_EQ(CentreColor(renderer, 0.2, 0.1, -22.5 * kDeg), Expected(5, false));
}

TEST_F(PanoramaTest, TheHorizonOfThePhotoIsTheCamerasHorizon) {
  auto world = LoadPanoramaSet(Path("set.csv"));
  const core::CameraIntrinsics k;
  Renderer renderer(world, k);
  core::JointState joints;
  joints.head_tilt = 10 * kDeg;
  RgbImage img;
  renderer.RenderRgb(CameraPoseInWorld(RobotGeometry(), 0, 0, 0.3, joints), RenderSettings(), &img);
  const double f = 0.5 * k.width / std::tan(0.5 * k.horizontal_fov_deg * kDeg);
  const int expected = static_cast<int>(std::lround(k.Cy() + f * std::tan(10 * kDeg)));
  int darkest = -1, best = 1000;
  for (int y = 0; y < k.height; ++y) {
    const uint8_t* p = img.Pixel(k.width / 2, y);
    if (p[0] + p[1] + p[2] < best) {
      best = p[0] + p[1] + p[2];
      darkest = y;
    }
  }
  EXPECT_NEAR(darkest, expected, 2);
}

TEST_F(PanoramaTest, WorldFileWithCapturesAndManifest) {
  Write("pano.textproto",
        "name: \"photos\"\n"
        "panorama {\n"
        "  capture { image: \"photos/a.png\" x_m: 0 y_m: 0 yaw_deg: 30 }\n"
        "  manifest: \"set.csv\"\n"
        "}\n");
  auto world = LoadWorldFile(Path("pano.textproto"));
  EXPECT_EQ(world->captures.size(), 3u);
  Renderer renderer(world, core::CameraIntrinsics());
  EXPECT_EQ(CentreColor(renderer, 0, 0, (30 - 22.5) * kDeg), Expected(4, false));
}

TEST_F(PanoramaTest, BadManifestsNameTheLineAndColumn) {
  Write("bad.csv", "image,x_m,y_m,yaw_deg\nphotos/a.png,0,0,30\nphotos/b.png,zero,0,0\n");
  try {
    LoadPanoramaSet(Path("bad.csv"));
    FAIL();
  } catch (const WorldError& e) {
    EXPECT_THAT(e.what(), HasSubstr("bad.csv:3: x_m: not a number"));
  }
  Write("header.csv", "file,x,y,yaw\n");
  EXPECT_THROW(LoadPanoramaSet(Path("header.csv")), WorldError);
  Write("missing.csv", "image,x_m,y_m,yaw_deg\nphotos/none.png,0,0,0\n");
  try {
    LoadPanoramaSet(Path("missing.csv"));
    FAIL();
  } catch (const WorldError& e) {
    EXPECT_THAT(e.what(), HasSubstr("missing.csv:2: image: cannot load image"));
  }
  Write("capture.textproto", "panorama {\n  capture { image: \"nope.jpg\" }\n}\n");
  try {
    LoadWorldFile(Path("capture.textproto"));
    FAIL();
  } catch (const WorldError& e) {
    EXPECT_THAT(e.what(),
                HasSubstr("capture.textproto:2:13: panorama.capture[0].image: cannot load image"));
  }
}

TEST_F(PanoramaTest, TheFakeRobotLooksAroundInAPanorama) {
  auto world = LoadPanoramaSet(Path("set.csv"));
  FakeRobotOptions o;
  o.sensor_noise_std = 0;
  FakeRobot robot(world, o, {0, 0, (30 - 22.5) * kDeg});
  robot.SetWalk(0.3, 0.0);
  const SimFrame frame = robot.Step();
  EXPECT_FALSE(robot.last_step_blocked());
  const core::YCbCr c = frame.image.At(frame.image.width / 2, frame.image.height / 2 - 20);
  const auto rgb = Expected(4, false);
  const core::YCbCr want = core::RgbToYCbCr(
      static_cast<uint8_t>(rgb[0]), static_cast<uint8_t>(rgb[1]), static_cast<uint8_t>(rgb[2]));
  EXPECT_NEAR(c.y, want.y, 2);
  EXPECT_NEAR(c.cb, want.cb, 2);
  EXPECT_NEAR(c.cr, want.cr, 2);
}

}  // namespace
}  // namespace panoloc::sim
