#include "tools/eval/panoset.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include "sim/image_io.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "tools/eval/panorama_manifest.h"

namespace panoloc::eval {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class PanosetManifestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // A directory of its own (mkdtemp), so that runs side by side do not share it.
    std::string tmpl =
        (std::filesystem::temp_directory_path() /
         ("panoset_test_" +
          std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_XXXXXX"))
            .string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    Copy("lab.jpg");
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  void Copy(const std::string& name) {
    std::filesystem::copy_file(std::filesystem::path(PANOLOC_TESTDATA_DIR) / "panoramas" / name,
                               dir_ / name, std::filesystem::copy_options::overwrite_existing);
  }
  std::string Write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name, std::ios::binary) << text;
    return (dir_ / name).string();
  }
  void WritePng(const std::string& name, int w, int h) {
    sim::RgbImage img(w, h);
    for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = static_cast<uint8_t>(i * 7);
    std::string err;
    ASSERT_TRUE(sim::SavePng((dir_ / name).string(), img, &err)) << err;
  }
  // The message of the WorldError that loading `manifest` throws; empty when it loads.
  std::string Error(const std::string& manifest, double vertical_fov = 0) {
    try {
      LoadPanoramaManifest(manifest, vertical_fov);
    } catch (const sim::WorldError& e) {
      return e.what();
    }
    return "";
  }
  std::filesystem::path dir_;
};

TEST_F(PanosetManifestTest, AcceptsAByteOrderMarkQuotedFieldsAndComments) {
  const std::string m = Write("m.csv",
                              "\xEF\xBB\xBFimage,x_m,y_m,yaw_deg\r\n"
                              "# a comment\r\n"
                              "\"lab.jpg\",\"1.5\",-2,30\r\n"
                              "\n");
  const auto world = LoadPanoramaManifest(m, 0);
  ASSERT_EQ(world->captures.size(), 1u);
  EXPECT_DOUBLE_EQ(world->captures[0].x_m, 1.5);
  EXPECT_DOUBLE_EQ(world->captures[0].y_m, -2.0);
  EXPECT_EQ(world->captures[0].image->width, 512);
}

TEST_F(PanosetManifestTest, AQuotedImageNameMayHoldACommaAndAQuote) {
  std::filesystem::copy_file(dir_ / "lab.jpg", dir_ / "a,\"b.jpg");
  const std::string m = Write("m.csv", "image,x_m,y_m,yaw_deg\n\"a,\"\"b.jpg\",0,0,0\n");
  EXPECT_EQ(Error(m), "");
}

TEST_F(PanosetManifestTest, RefusesNumbersThatAreNotFiniteOrOutOfRangeNamingTheLine) {
  const std::string m = Write("m.csv",
                              "image,x_m,y_m,yaw_deg\n"
                              "lab.jpg,0,0,1e300\n"
                              "lab.jpg,nan,0,0\n"
                              "lab.jpg,0,2e4,0\n"
                              "lab.jpg,0,0,12abc\n");
  const std::string e = Error(m);
  EXPECT_THAT(e, HasSubstr("m.csv:2: yaw_deg: 1e300 is out of range"));
  EXPECT_THAT(e, HasSubstr("m.csv:3: x_m: not a number"));
  EXPECT_THAT(e, HasSubstr("m.csv:4: y_m: 2e4 is out of range"));
  EXPECT_THAT(e, HasSubstr("m.csv:5: yaw_deg: not a number: \"12abc\""));
}

TEST_F(PanosetManifestTest, RefusesABadHeaderAnUnclosedQuoteAndAWrongColumnCount) {
  EXPECT_THAT(Error(Write("h.csv", "img,x,y,yaw\nlab.jpg,0,0,0\n")),
              HasSubstr("h.csv:1: the header must be \"image,x_m,y_m,yaw_deg\""));
  const std::string e =
      Error(Write("q.csv", "image,x_m,y_m,yaw_deg\n\"lab.jpg,0,0,0\nlab.jpg,0,0\n"));
  EXPECT_THAT(e, HasSubstr("q.csv:2: a quoted field has no closing quote"));
  EXPECT_THAT(e, HasSubstr("q.csv:3: expected 4 columns"));
  EXPECT_THAT(Error(Write("e.csv", "")), HasSubstr("e.csv: empty"));
  EXPECT_THAT(Error((dir_ / "missing.csv").string()), HasSubstr("cannot open"));
}

TEST(PanoramaManifestParseTest, ParsesTextWithoutReadingAnyImage) {
  const ParsedManifest p = ParsePanoramaManifest(
      "\xEF\xBB\xBFimage,x_m,y_m,yaw_deg\r\n# c\n\"a, b.jpg\",1.5,-2,30\nno-such.png,0,0,nan\n"
      "last.jpg,0,0,-720",
      "m.csv");
  EXPECT_TRUE(p.has_header);
  ASSERT_EQ(p.rows.size(), 2u);
  EXPECT_EQ(p.rows[0].line, 3);
  EXPECT_EQ(p.rows[0].image, "a, b.jpg");
  EXPECT_DOUBLE_EQ(p.rows[0].x_m, 1.5);
  EXPECT_DOUBLE_EQ(p.rows[0].yaw_deg, 30.0);
  EXPECT_EQ(p.rows[1].line, 5);  // a last line without a newline
  EXPECT_DOUBLE_EQ(p.rows[1].yaw_deg, -720.0);
  ASSERT_EQ(p.errors.size(), 1u);
  EXPECT_EQ(p.errors[0].first, 4);
  EXPECT_THAT(p.errors[0].second, HasSubstr("m.csv:4: yaw_deg: not a number"));
  EXPECT_FALSE(ParsePanoramaManifest("", "e.csv").has_header);
  EXPECT_THROW(ParsePanoramaManifest("a,b\n", "h.csv"), sim::WorldError);
}

TEST_F(PanosetManifestTest, ImageAndRowErrorsComeInTheOrderOfTheLines) {
  const std::string e = Error(Write("m.csv",
                                    "image,x_m,y_m,yaw_deg\n"
                                    "missing.jpg,0,0,0\n"
                                    "lab.jpg,x,0,0\n"
                                    "missing2.jpg,0,0,0\n"));
  const size_t a = e.find("m.csv:2:"), b = e.find("m.csv:3:"), c = e.find("m.csv:4:");
  ASSERT_NE(a, std::string::npos) << e;
  ASSERT_NE(b, std::string::npos) << e;
  ASSERT_NE(c, std::string::npos) << e;
  EXPECT_LT(a, b);
  EXPECT_LT(b, c);
}

TEST_F(PanosetManifestTest, RefusesATruncatedJpeg) {
  std::ifstream in(dir_ / "lab.jpg", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  Write("cut.jpg", bytes.substr(0, bytes.size() / 2));
  const std::string e = Error(Write("m.csv", "image,x_m,y_m,yaw_deg\ncut.jpg,0,0,0\n"));
  EXPECT_THAT(e, HasSubstr("m.csv:2: image: "));
  EXPECT_THAT(e, HasSubstr("truncated"));
}

TEST_F(PanosetManifestTest, RefusesATinyImageAndASquareOneUnlessItsVerticalFovIsGiven) {
  WritePng("dot.png", 1, 1);
  WritePng("square.png", 256, 256);
  WritePng("band.png", 512, 128);
  EXPECT_THAT(Error(Write("a.csv", "image,x_m,y_m,yaw_deg\ndot.png,0,0,0\n")),
              HasSubstr("a.csv:2: image: " + (dir_ / "dot.png").string() +
                        " is 1 x 1, smaller than 64 x 32"));
  EXPECT_THAT(Error(Write("b.csv", "image,x_m,y_m,yaw_deg\nsquare.png,0,0,0\n")),
              HasSubstr("not 2:1 (a full sphere); give its vertical field of view"));
  // 1:1 with square pixels would span 360 degrees vertically: never a panorama.
  EXPECT_THAT(Error(Write("c.csv", "image,x_m,y_m,yaw_deg\nsquare.png,0,0,0\n"), 90),
              HasSubstr("span 360 degrees vertically"));
  const std::string band = Write("d.csv", "image,x_m,y_m,yaw_deg\nband.png,0,0,0\n");
  EXPECT_THAT(Error(band), HasSubstr("not 2:1"));
  EXPECT_EQ(Error(band, 90), "");
  EXPECT_THAT(Error(band, 60), HasSubstr("span 90 degrees vertically, not the 60 given"));
}

TEST_F(PanosetManifestTest, RunRefusesAWorldWithAManifestAndABadLearnPointBeforeAnyWork) {
  ExperimentConfig c;
  c.manifest = Write("m.csv", "image,x_m,y_m,yaw_deg\nlab.jpg,0,0,0\n");
  c.world = "living_room";
  EXPECT_THROW(
      {
        try {
          RunPanoset(c, nullptr);
        } catch (const std::invalid_argument& e) {
          EXPECT_THAT(e.what(), HasSubstr("--world and --manifest"));
          throw;
        }
      },
      std::invalid_argument);
  c.world.clear();
  c.learn_at = {3};
  try {
    RunPanoset(c, nullptr);
    ADD_FAILURE() << "a learn point beyond the manifest was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("--learn-at 3"));
  }
  c.learn_at = {0, 0};
  try {
    RunPanoset(c, nullptr);
    ADD_FAILURE() << "a learn point given twice was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("capture 0 twice"));
  }
  c.learn_at = {0, 1};
  c.vertical_fov_deg = 90.0;
  try {
    RunPanoset(c, nullptr);
    ADD_FAILURE() << "position scoring was accepted with --vertical-fov";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("--vertical-fov is not supported"));
  }
  c.vertical_fov_deg = 0.0;
  c.learn_at = {0};
  c.light_spec = "gain=0";
  try {
    RunPanoset(c, nullptr);
    ADD_FAILURE() << "a zero gain was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("light gain"));
  }
}

// The whole pipeline on a real photo: learned in its own light, queried with the lamps dimmed
// and a warm cast, with each frame normalised before the colour table.
TEST_F(PanosetManifestTest, ARealPhotoKeepsItsBearingUnderAnotherLightWhenNormalised) {
  ExperimentConfig c;
  c.manifest = Write("m.csv", "image,x_m,y_m,yaw_deg\nlab.jpg,0,0,0\n");
  c.methods = {"best"};
  c.quick = true;  // 4 headings
  c.out_dir = dir_.string();
  c.light_spec = "gain=0.7,cast=1.1:1:0.9";
  c.runner.illumination.mode = core::IlluminationOptions::Mode::kFrame;
  const nlohmann::json r = RunPanoset(c, nullptr);
  const auto& s = r["summary"]["best"]["by_light"]["gain=0.7,cast=1.1:1:0.9"];
  EXPECT_EQ(s["samples"], 4);
  EXPECT_LE(s["max_abs_error_deg"].get<double>(), 3.0) << s.dump();
  for (const auto& sample : r["samples"]) {
    EXPECT_EQ(sample["image"], "lab.jpg");
    EXPECT_EQ(sample["distance_m"], 0.0);
    EXPECT_TRUE(sample.contains("frame_spread_sigma_deg"));
  }
}

// The synthetic living-room set (five captures 0.5-1 m apart): min-warping follows the
// parallax of a step away from the learned spot better than the rigid alignment, and its sigma
// widens with it.
TEST_F(PanosetManifestTest, WarpFollowsTheParallaxOfAStepAwayFromTheSpot) {
  ExperimentConfig c;
  c.methods = {"best", "warp"};
  c.quick = true;  // 4 headings at each of the 5 captures
  c.out_dir = dir_.string();
  const nlohmann::json r = RunPanoset(c, nullptr);
  const auto& best = r["summary"]["best"]["by_distance"]["0-1 m"];
  const auto& warp = r["summary"]["warp"]["by_distance"]["0-1 m"];
  ASSERT_EQ(warp["samples"], 16) << warp.dump();
  EXPECT_LT(warp["median_abs_error_deg"].get<double>(), 3.0) << warp.dump();
  EXPECT_LT(warp["median_abs_error_deg"].get<double>(), best["median_abs_error_deg"].get<double>())
      << best.dump();
  EXPECT_GE(warp["uncertainty"]["bearing_sigma_deg"]["coverage_3_sigma"].get<double>(), 0.9)
      << warp.dump();
  const auto& at_spot = r["summary"]["warp"]["by_distance"]["learn point"];
  EXPECT_LT(at_spot["max_abs_error_deg"].get<double>(), 3.0) << at_spot.dump();
}

// With several learn points the daemon's engine learns them all as spots and is queried at
// every capture point: here three captures of the living room, two of them learned.
TEST_F(PanosetManifestTest, SeveralLearnPointsScoreTheEnginesPositionEstimate) {
  ExperimentConfig c;
  c.methods = {"best"};
  c.quick = true;  // one heading per capture, 10 s of localization each
  c.capture_offsets = {{0.0, 0.0}, {0.5, 0.0}, {0.0, 0.5}};
  c.learn_at = {0, 1};
  c.out_dir = dir_.string();
  const nlohmann::json r = RunPanoset(c, nullptr);
  ASSERT_TRUE(r.contains("positions")) << r.dump();
  const auto& p = r["positions"];
  EXPECT_EQ(p["learned_at"], (std::vector<int>{0, 1}));
  EXPECT_EQ(p["summary"]["queries"], 3);
  ASSERT_EQ(p["samples"].size(), 3u);
  for (const auto& s : p["samples"]) {
    const int ci = s["capture"];
    EXPECT_EQ(s["image"], "capture" + std::to_string(ci) + ".png");
    ASSERT_TRUE(s["valid"].get<bool>()) << s.dump();
    // On a learned spot the estimate is there; the third capture is 0.5 m from both.
    if (ci < 2) {
      EXPECT_EQ(s["nearest_spot_m"], 0.0);
      EXPECT_LT(s["position_error_m"].get<double>(), 0.15) << s.dump();
    } else {
      EXPECT_NEAR(s["nearest_spot_m"].get<double>(), 0.5, 1e-9);
    }
  }
}

// Perspective photos made from the shipped panorama: what a pinhole camera at the capture point
// sees with its optical axis at world heading `yaw_deg`, pitched up by `pitch_deg`.
sim::RgbImage RenderPhoto(const std::shared_ptr<const sim::World>& pano, int width, int height,
                          double hfov_deg, double yaw_deg, double pitch_deg) {
  core::CameraIntrinsics intr;
  intr.width = width;
  intr.height = height;
  intr.horizontal_fov_deg = hfov_deg;
  sim::Renderer renderer(pano, intr);
  Eigen::Matrix3d axes;
  axes << 0, 0, 1, -1, 0, 0, 0, -1, 0;  // camera z forward, x right, y down
  constexpr double kDeg = std::numbers::pi / 180.0;
  sim::CameraPose pose;
  pose.world_from_camera = sim::RotZ(yaw_deg * kDeg) * sim::RotY(-pitch_deg * kDeg) * axes;
  sim::RgbImage out;
  renderer.RenderRgb(pose, sim::RenderSettings{}, &out);
  return out;
}

double FocalOf(int width, double hfov_deg) {
  return 0.5 * width / std::tan(0.5 * hfov_deg * std::numbers::pi / 180.0);
}

double MeanAbsDifference(const sim::RgbImage& a, const sim::RgbImage& b) {
  double sum = 0;
  for (size_t i = 0; i < a.data.size(); ++i) sum += std::abs(int{a.data[i]} - int{b.data[i]});
  return sum / a.data.size();
}

// A photo with twice the target's pixels per degree, a principal point off the centre and
// non-square pixels comes out as the camera of the target resolution would have seen it.
TEST_F(PanosetManifestTest, ResamplesAPinholePhotoToTheRobotCamerasPixels) {
  const auto pano =
      LoadPanoramaManifest(Write("m.csv", "image,x_m,y_m,yaw_deg\nlab.jpg,0,0,0\n"), 0);
  const double f = FocalOf(416, 56.9);
  // 1000 x 600 at twice f, cropped to its columns 100.. (cx = 400) and every row doubled
  // (fy = 2 fx, cy = 2 x 300).
  const sim::RgbImage big =
      RenderPhoto(pano, 1000, 600, 2 * std::atan(500 / (2 * f)) * 180 / std::numbers::pi, 40, 5);
  sim::RgbImage photo(900, 1200);
  for (int y = 0; y < 1200; ++y) {
    for (int x = 0; x < 900; ++x) std::copy_n(big.Pixel(x + 100, y / 2), 3, photo.Pixel(x, y));
  }
  core::CameraIntrinsics intr;
  const sim::RgbImage out =
      ResamplePinhole(photo, 2 * f, 4 * f, 400, 600, f, kMaxQueryHalfFovDeg, &intr);
  // The narrower side of the principal point (400 source pixels = 200 target pixels) sets the
  // width; the height keeps the photo's 300 target pixels either side.
  EXPECT_NEAR(intr.width, 400, 2);
  EXPECT_NEAR(intr.height, 300, 2);
  EXPECT_NEAR(intr.FocalPx(), f, 1e-9);
  const sim::RgbImage direct =
      RenderPhoto(pano, intr.width, intr.height, intr.horizontal_fov_deg, 40, 5);
  EXPECT_LT(MeanAbsDifference(out, direct), 1.0);
  // The same view one degree further round differs by far more.
  const sim::RgbImage off =
      RenderPhoto(pano, intr.width, intr.height, intr.horizontal_fov_deg, 41, 5);
  EXPECT_GT(MeanAbsDifference(out, off), 4.0);
}

class PanosetQueryTest : public PanosetManifestTest {
 protected:
  // Writes the photo as PNG and returns its query manifest row.
  std::string Photo(const std::string& name, int width, int height, double hfov_deg, double yaw_deg,
                    double pitch_deg) {
    if (!pano_) {
      pano_ = LoadPanoramaManifest(Write("lab.csv", "image,x_m,y_m,yaw_deg\nlab.jpg,0,0,0\n"), 0);
    }
    const sim::RgbImage img = RenderPhoto(pano_, width, height, hfov_deg, yaw_deg, pitch_deg);
    std::string err;
    EXPECT_TRUE(sim::SavePng((dir_ / name).string(), img, &err)) << err;
    const double f = FocalOf(width, hfov_deg);
    std::ostringstream row;
    row << name << "," << f << "," << f << "," << 0.5 * width << "," << 0.5 * height << ","
        << yaw_deg << "," << pitch_deg << ",0,0\n";
    return row.str();
  }
  std::string QueryError(const std::string& manifest) {
    try {
      LoadQueryManifest(manifest, FocalOf(416, 56.9));
    } catch (const sim::WorldError& e) {
      return e.what();
    }
    return "";
  }
  std::shared_ptr<const sim::World> pano_;
};

constexpr const char* kQueryHeader = "image,fx,fy,cx,cy,yaw_deg,pitch_deg,x_m,y_m\n";

// Perspective photos of the lab, learned at its panorama: each photo's bearing, with its own
// camera (a phone's 66 degrees, a wide 1600-pixel one that is box-averaged first, one pitched
// up and one down), is within 3 degrees for best and within a sector for the paper's method.
TEST_F(PanosetQueryTest, PerspectivePhotosGiveTheirBearingAtTheLearnPoint) {
  std::string csv = kQueryHeader;
  csv += Photo("phone.png", 640, 480, 66, 0, 0);
  csv += Photo("wide.png", 1600, 1200, 70, 100, 0);
  csv += Photo("up.png", 640, 480, 60, -130, 12);
  csv += Photo("down.png", 500, 500, 60, 215, -8);
  ExperimentConfig c;
  c.manifest = (dir_ / "lab.csv").string();
  c.queries = Write("q.csv", csv);
  c.methods = {"paper", "best"};
  c.quick = true;
  c.yaw_step_deg = 360;
  c.out_dir = dir_.string();
  const nlohmann::json r = RunPanoset(c, nullptr);
  ASSERT_EQ(r["query_photos"].size(), 4u);
  EXPECT_EQ(r["query_photos"][1]["resampled_width"],
            2 * static_cast<int>(FocalOf(416, 56.9) * std::tan(35 * std::numbers::pi / 180)));
  int photos = 0;
  for (const auto& s : r["samples"]) {
    if (s["query"] != "photo") continue;
    ++photos;
    SCOPED_TRACE(s.dump());
    ASSERT_TRUE(s["valid"].get<bool>());
    EXPECT_GT(s["sectors"].get<int>(), 8);
    EXPECT_EQ(s["distance_m"], 0.0);
    EXPECT_EQ(s["learn_at"], 0);
    EXPECT_LT(std::abs(s["error_deg"].get<double>()), s["method"] == "best" ? 3.0 : 4.5);
    if (s["method"] == "best") {
      EXPECT_TRUE(s.contains("bearing_sigma_deg"));
    }
  }
  EXPECT_EQ(photos, 8);
  const auto& best = r["summary"]["best"];
  EXPECT_EQ(best["by_query"]["photo"]["samples"], 4);
  EXPECT_EQ(best["by_query"]["rendered"]["samples"], 4);
  EXPECT_EQ(best["by_distance"]["learn point"]["samples"], 8);
  EXPECT_EQ(best["by_capture"]["learned at 0, photo wide.png"]["samples"], 1);
}

TEST_F(PanosetQueryTest, RefusesBadRowsAndImagesNamingTheLineBeforeAnyWork) {
  const std::string good = Photo("p.png", 320, 240, 60, 0, 0);
  std::ifstream in(dir_ / "lab.jpg", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  Write("cut.jpg", bytes.substr(0, bytes.size() / 2));
  const std::string m =
      Write("q.csv", std::string("\xEF\xBB\xBF") + kQueryHeader + "# a comment\n" + good +
                         "p.png,0,277,160,120,0,0,0,0\n"
                         "p.png,277,-1,160,120,0,0,0,0\n"
                         "p.png,277,277,400,120,0,0,0,0\n"
                         "p.png,277,277,160,120,1e300,0,0,0\n"
                         "p.png,277,277,160,120,0,95,0,0\n"
                         "p.png,277,277,160,120,0,0,nan,0\n"
                         "p.png,277,277,160\n"
                         "cut.jpg,277,277,160,120,0,0,0,0\n"
                         "missing.png,277,277,160,120,0,0,0,0\n"
                         "\"p.png\",277,277,160,-3,0,0,0,0\n"
                         "p.png,50000,50000,160,120,0,0,0,0\n");
  const std::string e = QueryError(m);
  EXPECT_THAT(e, HasSubstr("q.csv:4: fx: 0 is out of range"));
  EXPECT_THAT(e, HasSubstr("q.csv:5: fy: -1 is out of range"));
  EXPECT_THAT(e, HasSubstr("q.csv:6: cx: 400 is outside the image"));
  EXPECT_THAT(e, HasSubstr("q.csv:7: yaw_deg: 1e300 is out of range"));
  EXPECT_THAT(e, HasSubstr("q.csv:8: pitch_deg: 95 is out of range"));
  EXPECT_THAT(e, HasSubstr("q.csv:9: x_m: not a number"));
  EXPECT_THAT(e, HasSubstr("q.csv:10: expected 9 columns"));
  EXPECT_THAT(e, HasSubstr("q.csv:11: image: "));
  EXPECT_THAT(e, HasSubstr("truncated"));
  EXPECT_THAT(e, HasSubstr("q.csv:12: image: cannot load"));
  EXPECT_THAT(e, HasSubstr("q.csv:13: cy: -3 is out of range"));
  EXPECT_THAT(e, HasSubstr("q.csv:14: image: "));
  EXPECT_THAT(e, HasSubstr("too small a field of view"));
  EXPECT_THAT(e, Not(HasSubstr("q.csv:3:")));
  EXPECT_THAT(QueryError(Write("h.csv", "image,fx,fy,cx,cy,yaw_deg,x_m,y_m\n")),
              HasSubstr("h.csv:1: the header must be"));
  EXPECT_EQ(QueryError(Write("ok.csv", kQueryHeader + good)), "");

  // RunPanoset refuses it before learning, and --queries without --manifest.
  ExperimentConfig c;
  c.manifest = (dir_ / "lab.csv").string();
  c.queries = m;
  c.out_dir = dir_.string();
  bool learned = false;
  try {
    RunPanoset(c, [&](const std::string&) { learned = true; });
    ADD_FAILURE() << "a bad query manifest was accepted";
  } catch (const sim::WorldError& err) {
    EXPECT_THAT(err.what(), HasSubstr("q.csv:4:"));
  }
  EXPECT_FALSE(learned);
  c.manifest.clear();
  try {
    RunPanoset(c, nullptr);
    ADD_FAILURE() << "--queries without --manifest was accepted";
  } catch (const std::invalid_argument& err) {
    EXPECT_THAT(err.what(), HasSubstr("--queries needs --manifest"));
  }
}

TEST(PanosetLightTest, ParsesChangesNamesAndTheSweep) {
  const sim::LightChange l = ParseLightChange("gain=0.8,gamma=1.25,cast=1.1:1:0.9");
  EXPECT_DOUBLE_EQ(l.gain, 0.8);
  EXPECT_DOUBLE_EQ(l.gamma, 1.25);
  EXPECT_DOUBLE_EQ(l.channel_gain[0], 1.1);
  EXPECT_DOUBLE_EQ(l.channel_gain[2], 0.9);
  EXPECT_DOUBLE_EQ(ParseLightChange("warm").channel_gain[0], 1.1);
  EXPECT_EQ(ParseLightList("sweep").size(), 10u);
  EXPECT_EQ(ParseLightList("gain=0.9;cool").size(), 2u);
  EXPECT_THROW(ParseLightChange("cast=1:1"), std::invalid_argument);
  EXPECT_THROW(ParseLightChange("brightness=2"), std::invalid_argument);
  const auto world = sim::BuiltinWorld("living_room");
  EXPECT_DOUBLE_EQ(ParseLightChange("evening", world.get()).gain, 0.7);
  try {
    ParseLightChange("dusk", world.get());
    ADD_FAILURE();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("evening, daylight"));
  }
}

}  // namespace
}  // namespace panoloc::eval
