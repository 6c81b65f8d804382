#include "core/illumination.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/bearing_refinement.h"
#include "core/bearing_uncertainty.h"
#include "core/color_calibration.h"
#include "core/horizon.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"
#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A change of light and camera response, as sim::LightChange models it: each RGB channel c
// becomes 255 * (gain * cast[c] * c / 255)^gamma, clipped.
struct Light {
  double gain = 1.0;
  double gamma = 1.0;
  std::array<double, 3> cast = {1, 1, 1};
};

uint8_t Change(double c, double k, double gamma) {
  return static_cast<uint8_t>(
      std::clamp(std::lround(255.0 * std::pow(k * c / 255.0, gamma)), 0L, 255L));
}

// testdata/panoramas/lab.ppm: a real 360-degree photo, 512 x 256, binary PPM.
struct Equirect {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;
};

Equirect LoadLab() {
  Equirect e;
  std::ifstream in(std::string(PANOLOC_TESTDATA_DIR) + "/panoramas/lab.ppm", std::ios::binary);
  std::string magic;
  int maxval = 0;
  in >> magic >> e.width >> e.height >> maxval;
  in.get();
  if (!in || magic != "P6" || maxval != 255) return {};
  e.rgb.resize(static_cast<size_t>(e.width) * e.height * 3);
  in.read(reinterpret_cast<char*>(e.rgb.data()), static_cast<std::streamsize>(e.rgb.size()));
  if (!in) return {};
  return e;
}

// The view of a camera at `heading_deg` with the head panned by `pan_deg`, from the photo
// (bilinear), under `light`. The photo's centre column looks along heading 0; columns to the
// right are clockwise.
YCbCrImage View(const Equirect& pano, double heading_deg, double pan_deg, const Light& light) {
  JointState j;
  j.head_pan = pan_deg * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(testing::SmallCamera(), j, heading_deg * kDeg);
  const CameraIntrinsics& cam = g.intrinsics();
  YCbCrImage out(cam.width, cam.height);
  const double px_per_rad = pano.width / (2 * std::numbers::pi);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const double az = g.Azimuth(u + 0.5, v + 0.5), el = g.Elevation(u + 0.5, v + 0.5);
      double col = 0.5 * pano.width - az * px_per_rad - 0.5;
      col -= pano.width * std::floor(col / pano.width);
      const double row =
          std::clamp(0.5 * pano.height - el * px_per_rad - 0.5, 0.0, pano.height - 1.0);
      const int c0 = std::min(static_cast<int>(col), pano.width - 1), c1 = (c0 + 1) % pano.width;
      const int r0 = static_cast<int>(row), r1 = std::min(r0 + 1, pano.height - 1);
      const double tx = col - c0, ty = row - r0;
      uint8_t rgb[3];
      for (int k = 0; k < 3; ++k) {
        auto at = [&](int r, int c) {
          return pano.rgb[(static_cast<size_t>(r) * pano.width + c) * 3 + k];
        };
        const double top = at(r0, c0) + (at(r0, c1) - at(r0, c0)) * tx;
        const double bottom = at(r1, c0) + (at(r1, c1) - at(r1, c0)) * tx;
        rgb[k] = Change(top + (bottom - top) * ty, light.gain * light.cast[k], light.gamma);
      }
      out.Set(u, v, RgbToYCbCr(rgb[0], rgb[1], rgb[2]));
    }
  }
  return out;
}

ViewGeometry Geometry(double heading_deg, double pan_deg) {
  JointState j;
  j.head_pan = pan_deg * kDeg;
  return ViewGeometry::FromJoints(testing::SmallCamera(), j, heading_deg * kDeg);
}

// A spot learned on the photo in its own light: the colour classes calibrated and the panorama
// learned through one normaliser, as a camera stream would see them.
class LearnedPhoto {
 public:
  LearnedPhoto(const Equirect& pano, IlluminationOptions::Mode mode)
      : pano_(pano), normalizer_(Options(mode)) {
    std::vector<Eigen::Vector3d> samples;
    for (double h = 0; h < 360; h += 30) AppendPixelSamples(Frame(h, 0, {}), 7, &samples);
    table_ = ColorTable(FitGaussianMixture(samples, ColorClusteringOptions{}));
    PanoramaModel model;
    for (double h = 0; h < 360; h += 4) {
      for (const double pan : {-45.0, 45.0}) {
        model.Add(ExtractSectorFeatures(Frame(h, pan, {}), table_, Geometry(h, pan),
                                        testing::SmallOptions()));
      }
    }
    match_ = MatchModel(model, AlignmentOptions{});
  }

  // The largest bearing error of views under `light`, headings every 40 degrees. The light
  // changes once, before the first view; a sweep of the head (12 frames) precedes every view.
  double LargestError(const Light& light) {
    double worst = 0.0;
    for (double truth = 10; truth < 360; truth += 40) {
      for (double pan = -75; pan <= 75; pan += 15) Frame(truth, pan, light);
      // The odometry frame is the spot's: the alignment's rotation is the heading itself.
      const FrameFeatures f = ExtractSectorFeatures(Frame(truth, 0, light), table_, Geometry(0, 0),
                                                    testing::SmallOptions());
      const RefinedBearing rb = RefineBearing(Align(f, match_, AlignmentOptions{}, false), {});
      worst = std::max(worst, rb.valid ? std::abs(WrapDeg(rb.rotation_deg - truth)) : 180.0);
    }
    return worst;
  }

 private:
  static IlluminationOptions Options(IlluminationOptions::Mode mode) {
    IlluminationOptions o;
    o.mode = mode;
    return o;
  }
  YCbCrImage Frame(double heading, double pan, const Light& light) {
    YCbCrImage img = View(pano_, heading, pan, light);
    normalizer_.Normalize(&img);
    return img;
  }
  const Equirect& pano_;
  IlluminationNormalizer normalizer_;
  ColorTable table_;
  MatchModel match_;
};

TEST(IlluminationTest, AGainGammaAndCastChangeIsUndoneExactlyUpToQuantisation) {
  const Equirect pano = LoadLab();
  ASSERT_GT(pano.width, 0) << "cannot read testdata/panoramas/lab.ppm";
  const YCbCrImage a = View(pano, 40, 0, {});
  const YCbCrImage b = View(pano, 40, 0, {0.75, 1.2, {1.08, 1.0, 0.93}});
  IlluminationOptions o;
  o.mode = IlluminationOptions::Mode::kFrame;
  YCbCrImage na = a, nb = b;
  IlluminationNormalizer(o).Normalize(&na);
  IlluminationNormalizer(o).Normalize(&nb);
  double before = 0, after = 0;
  for (size_t i = 0; i < a.data.size(); ++i) {
    before += std::abs(a.data[i] - b.data[i]);
    after += std::abs(na.data[i] - nb.data[i]);
  }
  before /= a.data.size();
  after /= a.data.size();
  EXPECT_GT(before, 10.0);
  EXPECT_LT(after, 3.0) << "mean |difference| per channel before " << before;
}

TEST(IlluminationTest, OffLeavesTheFrameAsCaptured) {
  const Equirect pano = LoadLab();
  ASSERT_GT(pano.width, 0);
  const YCbCrImage a = View(pano, 0, 0, {});
  YCbCrImage b = a;
  IlluminationNormalizer().Normalize(&b);
  EXPECT_EQ(a.data, b.data);
}

TEST(IlluminationTest, AFlatFrameKeepsAFiniteMapping) {
  YCbCrImage flat(64, 48, {120, 128, 128});
  IlluminationOptions o;
  o.mode = IlluminationOptions::Mode::kFrame;
  IlluminationNormalizer(o).Normalize(&flat);
  // One colour: the median maps to the target, the missing spread is capped by max_exponent.
  EXPECT_NEAR(flat.At(10, 10).y, 110, 2);
  YCbCrImage black(64, 48, {0, 128, 128});
  IlluminationNormalizer(o).Normalize(&black);  // no usable pixel: kept
  EXPECT_EQ(black.At(0, 0).y, 0);
}

TEST(IlluminationTest, RejectsInvalidOptions) {
  IlluminationOptions o;
  o.running_frames = 0;
  EXPECT_NE(o.Validate().find("running_frames"), std::string::npos);
  EXPECT_THROW(IlluminationNormalizer{o}, std::invalid_argument);
  o = {};
  o.target_median = 300;
  EXPECT_NE(o.Validate().find("target_median"), std::string::npos);
  EXPECT_EQ(ParseIlluminationMode("running"), IlluminationOptions::Mode::kRunning);
  EXPECT_FALSE(ParseIlluminationMode("auto").has_value());
}

// On a real photo, a learned spot's bearing after the light changed: without the normalisation
// the table learned in the old light misreads the colours, with it the bearing holds.
TEST(IlluminationTest, BearingOnARealPhotoSurvivesDimmedLampsAnotherGammaAndACast) {
  const Equirect pano = LoadLab();
  ASSERT_GT(pano.width, 0);
  const Light lights[] = {{0.7, 1.0, {1, 1, 1}},
                          {1.3, 1.0, {1, 1, 1}},
                          {1.0, 1.25, {1, 1, 1}},
                          {1.0, 0.8, {1, 1, 1}},
                          {1.0, 1.0, {1.1, 1.0, 0.9}}};
  using M = IlluminationOptions::Mode;
  LearnedPhoto off(pano, M::kOff);
  EXPECT_LE(off.LargestError({}), 3.0) << "in the learning light";
  EXPECT_GT(off.LargestError(lights[0]), 10.0) << "dimmed lamps should break the paper's table";
  // Each frame's own statistics follow a sudden change at once (the running average needs
  // about its time constant, 30 frames, which a head sweep of 11 frames does not give).
  LearnedPhoto learned(pano, M::kFrame);
  for (const Light& l : lights) {
    EXPECT_LE(learned.LargestError(l), 3.0) << "gain " << l.gain << " gamma " << l.gamma << " cast "
                                            << l.cast[0] << ":" << l.cast[1] << ":" << l.cast[2];
  }
}

}  // namespace
}  // namespace panoloc::core
