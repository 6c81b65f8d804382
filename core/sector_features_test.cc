#include "core/sector_features.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <optional>
#include <random>
#include <vector>

#include "core/color_calibration.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

int Pair(int i, int j) { return i * kNumClasses + j; }

// The sector features as equation (1) reads: the same scan-lines and sample positions as
// ExtractSectorFeatures (clipped to the image, bisected at the maximum elevation, samples in
// 32.32 fixed point), each sample's class read from the class image, each pair counted as it
// comes in 16-bit counts that saturate, the samples counted one by one.
FrameFeatures DirectSectorFeatures(const std::vector<uint8_t>& classes,
                                   const ViewGeometry& geometry,
                                   const SectorFeatureOptions& options) {
  FrameFeatures out;
  const auto horizon = geometry.ComputeHorizon();
  if (!horizon) return out;
  const CameraIntrinsics& cam = geometry.intrinsics();
  const double w = cam.width, h = cam.height;
  const double f = cam.FocalPx();
  const Eigen::Vector3d up_cam = geometry.camera_to_world().transpose() * Eigen::Vector3d::UnitZ();
  const double sin_max = std::sin(options.max_elevation_deg * std::numbers::pi / 180.0);
  auto sin_elevation = [&](const Eigen::Vector2d& q) {
    const Eigen::Vector3d ray((q.x() - cam.Cx()) / f, (q.y() - cam.Cy()) / f, 1.0);
    return up_cam.dot(ray) / ray.norm();
  };
  auto clip = [&](const Eigen::Vector2d& origin, const Eigen::Vector2d& dir, double* t0,
                  double* t1) {
    double lo = 0.0, hi = 1e9;
    for (int axis = 0; axis < 2; ++axis) {
      const double o = origin[axis], d = dir[axis];
      const double max = (axis == 0 ? w : h) - 1e-6;
      if (std::abs(d) < 1e-12) {
        if (o < 0 || o > max) return false;
        continue;
      }
      double a = (0 - o) / d, b = (max - o) / d;
      if (a > b) std::swap(a, b);
      lo = std::max(lo, a);
      hi = std::min(hi, b);
    }
    *t0 = lo;
    *t1 = hi;
    return hi > lo;
  };
  double s_min = 1e18, s_max = -1e18;
  for (const Eigen::Vector2d& corner : {Eigen::Vector2d(0, 0), Eigen::Vector2d(w, 0),
                                        Eigen::Vector2d(0, h), Eigen::Vector2d(w, h)}) {
    const double s = (corner - horizon->point).dot(horizon->direction);
    s_min = std::min(s_min, s);
    s_max = std::max(s_max, s);
  }
  std::vector<SectorObservation> acc(kNumSectors);
  const double step = options.sample_step_px;
  for (double s = s_min + 0.5 * options.scanline_spacing_px; s < s_max;
       s += options.scanline_spacing_px) {
    const Eigen::Vector2d origin = horizon->point + s * horizon->direction;
    double t0, t1;
    if (!clip(origin, horizon->up, &t0, &t1)) continue;
    if (sin_elevation(origin + t1 * horizon->up) > sin_max) {
      double lo = t0, hi = t1;
      if (sin_elevation(origin + lo * horizon->up) >= sin_max) continue;
      for (int it = 0; it < 30; ++it) {
        const double mid = 0.5 * (lo + hi);
        (sin_elevation(origin + mid * horizon->up) > sin_max ? hi : lo) = mid;
      }
      t1 = lo;
    }
    const int n = static_cast<int>((t1 - t0) / step);
    if (n < 2) continue;
    const Eigen::Vector2d mid = origin + (0.5 * (t0 + t1)) * horizon->up;
    SectorObservation& a = acc[SectorOfAzimuth(geometry.Azimuth(mid.x(), mid.y()))];
    ++a.scanlines;
    constexpr double kOne = 4294967296.0;
    const Eigen::Vector2d q0 = origin + (t0 + 0.5 * step) * horizon->up;
    int64_t fx = static_cast<int64_t>(std::floor(q0.x() * kOne));
    int64_t fy = static_cast<int64_t>(std::floor(q0.y() * kOne));
    const int64_t dfx = std::llround(step * horizon->up.x() * kOne);
    const int64_t dfy = std::llround(step * horizon->up.y() * kOne);
    int prev = -1;
    for (int k = 0; k < n; ++k, fx += dfx, fy += dfy) {
      const int c = classes[static_cast<size_t>(fy >> 32) * cam.width + (fx >> 32)];
      if (c >= kNumClasses) {
        prev = -1;
        continue;
      }
      if (prev >= 0) {
        uint16_t& count = a.counts[prev * kNumClasses + c];
        if (count < 65535) ++count;
        ++a.samples;
      }
      prev = c;
    }
  }
  for (int k = 0; k < kNumSectors; ++k) {
    SectorObservation& a = acc[k];
    if (a.scanlines < options.min_scanlines_per_sector ||
        a.samples < options.min_samples_per_sector) {
      continue;
    }
    a.sector = k;
    for (int p = 0; p < kNumPairs; ++p) {
      a.bins[p] = static_cast<uint8_t>(FrequencyBin(a.counts[p] * 100.0 / a.samples, options));
    }
    out.sectors.push_back(a);
  }
  return out;
}

void ExpectSameFeatures(const FrameFeatures& a, const FrameFeatures& b) {
  ASSERT_EQ(a.sectors.size(), b.sectors.size());
  for (size_t i = 0; i < a.sectors.size(); ++i) {
    const SectorObservation& x = a.sectors[i];
    const SectorObservation& y = b.sectors[i];
    EXPECT_EQ(x.sector, y.sector);
    EXPECT_EQ(x.scanlines, y.scanlines) << "sector " << x.sector;
    EXPECT_EQ(x.samples, y.samples) << "sector " << x.sector;
    EXPECT_EQ(x.counts, y.counts) << "sector " << x.sector;
    EXPECT_EQ(x.bins, y.bins) << "sector " << x.sector;
  }
}

// Both ExtractSectorFeatures give what the direct formulation gives, count for count: class
// images in random runs with classes outside the 10 (which break a run), a frame classified on
// the fly by a colour table, head poses that tilt and roll the horizon (scan-lines that are
// not vertical), several scan-line spacings and sample steps.
TEST(SectorFeaturesTest, ExtractionMatchesTheDirectFormulation) {
  std::mt19937 rng(5);
  CameraIntrinsics cam;
  std::vector<uint8_t> cells(size_t{1} << 18);
  for (auto& c : cells) c = static_cast<uint8_t>(rng() % 12);
  const ColorTable table(6, 12, cells);
  JointState level, tilted, rolled, turned;
  tilted.neck_tilt = -0.3;
  tilted.head_tilt = 0.2;
  rolled.body_roll = 0.12;
  turned.head_pan = 0.9;
  turned.head_tilt = 0.35;
  turned.body_pitch = -0.05;
  SectorFeatureOptions dense, sparse;
  dense.scanline_spacing_px = 0.5;
  dense.sample_step_px = 0.5;
  sparse.scanline_spacing_px = 3.3;
  sparse.sample_step_px = 1.7;
  sparse.max_elevation_deg = 12.0;
  int sectors = 0;
  for (const JointState& joints : {level, tilted, rolled, turned}) {
    const ViewGeometry g = ViewGeometry::FromJoints(cam, joints, 0.4);
    for (const SectorFeatureOptions& options : {SectorFeatureOptions{}, dense, sparse}) {
      // Runs of random length and colour, row by row.
      YCbCrImage image(cam.width, cam.height);
      for (size_t i = 0; i < image.data.size();) {
        const uint8_t y = static_cast<uint8_t>(rng()), cb = static_cast<uint8_t>(rng()),
                      cr = static_cast<uint8_t>(rng());
        for (size_t run = 1 + rng() % 40; run > 0 && i < image.data.size(); --run, i += 3) {
          image.data[i] = y;
          image.data[i + 1] = cb;
          image.data[i + 2] = cr;
        }
      }
      const std::vector<uint8_t> classes = table.Segment(image);
      const FrameFeatures direct = DirectSectorFeatures(classes, g, options);
      ExpectSameFeatures(ExtractSectorFeatures(classes, g, options), direct);
      ExpectSameFeatures(ExtractSectorFeatures(image, table, g, options), direct);
      sectors += static_cast<int>(direct.sectors.size());
    }
  }
  EXPECT_GT(sectors, 100);
}

// A sector with more than 65535 pairs of one kind: its count saturates at 65535, its samples
// are all the pairs, as in the direct formulation.
TEST(SectorFeaturesTest, CountsSaturateAndSamplesCountEveryPair) {
  CameraIntrinsics cam;
  cam.width = 1600;
  cam.height = 1200;
  cam.horizontal_fov_deg = 12.0;
  std::vector<uint8_t> classes(static_cast<size_t>(cam.width) * cam.height, 4);
  const ViewGeometry g = ViewGeometry::FromJoints(cam, JointState{}, 0.0);
  SectorFeatureOptions options;
  options.scanline_spacing_px = 0.5;
  options.sample_step_px = 0.5;
  const FrameFeatures f = ExtractSectorFeatures(classes, g, options);
  ASSERT_FALSE(f.sectors.empty());
  bool saturated = false;
  for (const SectorObservation& s : f.sectors) {
    if (s.samples > 65535) {
      saturated = true;
      EXPECT_EQ(s.counts[Pair(4, 4)], 65535);
    }
  }
  EXPECT_TRUE(saturated);
  ExpectSameFeatures(f, DirectSectorFeatures(classes, g, options));
}

TEST(SectorFeaturesTest, SectorOfAzimuthWrapsAround) {
  EXPECT_EQ(SectorOfAzimuth(0.0), 0);
  EXPECT_EQ(SectorOfAzimuth(4.4 * kDeg), 0);
  EXPECT_EQ(SectorOfAzimuth(4.6 * kDeg), 1);
  EXPECT_EQ(SectorOfAzimuth(-0.1 * kDeg), 79);
  EXPECT_EQ(SectorOfAzimuth(360.1 * kDeg), 0);
  EXPECT_EQ(SectorOfAzimuth(-180 * kDeg), 40);
}

TEST(SectorFeaturesTest, BinsAreLogarithmicWithDocumentedEdges) {
  SectorFeatureOptions o;
  EXPECT_EQ(FrequencyBin(0.0, o), 0);
  EXPECT_EQ(FrequencyBin(0.1, o), 1);
  EXPECT_EQ(FrequencyBin(0.5, o), 2);
  EXPECT_EQ(FrequencyBin(1.99, o), 2);
  EXPECT_EQ(FrequencyBin(2.0, o), 3);
  EXPECT_EQ(FrequencyBin(7.9, o), 3);
  EXPECT_EQ(FrequencyBin(8.0, o), 4);
  EXPECT_EQ(FrequencyBin(100.0, o), 4);
}

// Rows above the level horizon (row 160) are painted in 10-row stripes, class 1 at the bottom,
// then 2, 1, 2, ...; below the horizon class 3. Every scan-line reads rows 159..0 (160 samples,
// 159 pairs): 8 stripes of class 1 and 8 of class 2 give 72 (1,1) and 72 (2,2) pairs, 8
// transitions 1->2 and 7 transitions 2->1, and nothing from below the horizon.
TEST(SectorFeaturesTest, StripedImageGivesExactTransitionCounts) {
  CameraIntrinsics cam;
  std::vector<uint8_t> classes(cam.width * cam.height);
  for (int v = 0; v < cam.height; ++v) {
    const uint8_t c = v >= 160 ? 3 : (((159 - v) / 10) % 2 == 0 ? 1 : 2);
    for (int u = 0; u < cam.width; ++u) classes[v * cam.width + u] = c;
  }
  const ViewGeometry g = ViewGeometry::FromJoints(cam, JointState{}, 0.0);
  const FrameFeatures f = ExtractSectorFeatures(classes, g, SectorFeatureOptions{});
  // The view spans +-28.45 degrees: sectors 73..79 and 0..6. The outer ones are 12 px wide
  // (27 to 28.45 degrees), just enough for 3 scan-lines at 4 px spacing.
  std::vector<int> sectors;
  for (const auto& s : f.sectors) sectors.push_back(s.sector);
  EXPECT_EQ(sectors, (std::vector<int>{0, 1, 2, 3, 4, 5, 6, 73, 74, 75, 76, 77, 78, 79}));
  EXPECT_EQ(f.sectors[6].scanlines, 3);
  for (const auto& s : f.sectors) {
    SCOPED_TRACE(s.sector);
    EXPECT_EQ(s.samples, 159 * s.scanlines);
    EXPECT_EQ(s.counts[Pair(1, 1)], 72 * s.scanlines);
    EXPECT_EQ(s.counts[Pair(2, 2)], 72 * s.scanlines);
    EXPECT_EQ(s.counts[Pair(1, 2)], 8 * s.scanlines);
    EXPECT_EQ(s.counts[Pair(2, 1)], 7 * s.scanlines);
    EXPECT_EQ(s.counts[Pair(3, 3)], 0);
    EXPECT_EQ(s.counts[Pair(1, 3)] + s.counts[Pair(3, 1)], 0);
    // 45.3, 5.03 and 4.40 pairs per 100 samples.
    EXPECT_EQ(s.bins[Pair(1, 1)], 4);
    EXPECT_EQ(s.bins[Pair(1, 2)], 3);
    EXPECT_EQ(s.bins[Pair(2, 1)], 3);
    EXPECT_EQ(s.bins[Pair(5, 6)], 0);
  }
}

// Stripes of `rows` image rows above the level horizon, classes 1 and 2 in turn (as above).
FrameFeatures StripedFeatures(int rows) {
  CameraIntrinsics cam;
  std::vector<uint8_t> classes(cam.width * cam.height);
  for (int v = 0; v < cam.height; ++v) {
    const uint8_t c = v >= 160 ? 3 : (((159 - v) / rows) % 2 == 0 ? 1 : 2);
    for (int u = 0; u < cam.width; ++u) classes[v * cam.width + u] = c;
  }
  return ExtractSectorFeatures(classes, ViewGeometry::FromJoints(cam, JointState{}, 0.0),
                               SectorFeatureOptions{});
}

// The same striped wall from four times as near: stripes of 40 rows instead of 10. Its 1->2 and
// 2->1 transitions (1.26 and 0.63 per 100 samples, bin 2) are a quarter of the far view's (5.03
// and 4.40, bin 3); rescaled by 4 the near view's signature is the far view's, and rescaled by
// 1 it is its own.
TEST(SectorFeaturesTest, RescaledSignatureOfANearerViewMatchesTheFartherView) {
  const SectorFeatureOptions o;
  const FrameFeatures far = StripedFeatures(10), near = StripedFeatures(40);
  ASSERT_EQ(far.sectors.size(), near.sectors.size());
  for (size_t k = 0; k < near.sectors.size(); ++k) {
    SCOPED_TRACE(near.sectors[k].sector);
    const SectorObservation& n = near.sectors[k];
    EXPECT_EQ(n.bins[Pair(1, 2)], 2);
    EXPECT_NE(n.bins, far.sectors[k].bins);
    EXPECT_EQ(RescaledSignature(n, 1.0, o), n.bins);
    EXPECT_EQ(RescaledSignature(n, 4.0, o), far.sectors[k].bins);
    // Seen from much farther the transitions take the samples of the classes' own pairs, which
    // stop at zero: (1, 1) had 49.1 per 100 and its row's transitions gain 49 times 1.26.
    const SectorSignature very_far = RescaledSignature(n, 50.0, o);
    EXPECT_EQ(very_far[Pair(1, 1)], 0);
    EXPECT_EQ(very_far[Pair(1, 2)], 4);
  }
}

// The world is painted by azimuth: every sector has its own class (sector mod 10). A scan-line
// that stays within one azimuth sees only its own class, so the diagonal dominates. With the
// body rolled by 20 degrees this holds only if scan-lines run perpendicular to the horizon.
class AzimuthPaintedTest : public ::testing::TestWithParam<double> {};

TEST_P(AzimuthPaintedTest, EachSectorSeesItsOwnClass) {
  CameraIntrinsics cam;
  JointState j;
  j.body_roll = GetParam() * kDeg;
  j.head_pan = 33 * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(cam, j, 1.0);
  std::vector<uint8_t> classes(cam.width * cam.height);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      classes[v * cam.width + u] = SectorOfAzimuth(g.Azimuth(u + 0.5, v + 0.5)) % 10;
    }
  }
  const FrameFeatures f = ExtractSectorFeatures(classes, g, SectorFeatureOptions{});
  ASSERT_GE(f.sectors.size(), 10u);
  for (const auto& s : f.sectors) {
    SCOPED_TRACE(s.sector);
    const int own = s.sector % 10;
    EXPECT_GE(s.counts[Pair(own, own)], 0.7 * s.samples);
    EXPECT_EQ(s.bins[Pair(own, own)], 4);
  }
}

INSTANTIATE_TEST_SUITE_P(Rolls, AzimuthPaintedTest, ::testing::Values(0.0, 20.0, -20.0));

TEST(SectorFeaturesTest, HorizonAboveTheImageGivesNoSectors) {
  CameraIntrinsics cam;
  JointState j;
  j.head_tilt = -40 * kDeg;  // horizon 322 px above the centre row
  std::vector<uint8_t> classes(cam.width * cam.height, 1);
  const FrameFeatures f =
      ExtractSectorFeatures(classes, ViewGeometry::FromJoints(cam, j, 0.0), SectorFeatureOptions{});
  EXPECT_TRUE(f.sectors.empty());
}

TEST(SectorFeaturesTest, ScanLinesStopAtMaximumElevation) {
  CameraIntrinsics cam;
  std::vector<uint8_t> classes(cam.width * cam.height, 4);
  SectorFeatureOptions o;
  o.max_elevation_deg = 10.0;
  const FrameFeatures f =
      ExtractSectorFeatures(classes, ViewGeometry::FromJoints(cam, JointState{}, 0.0), o);
  ASSERT_FALSE(f.sectors.empty());
  // Up to 10 degrees: about f * tan(10 deg) = 67.8 rows above the horizon in the centre.
  const auto& s = f.sectors.front();
  const double per_line = static_cast<double>(s.samples) / s.scanlines;
  EXPECT_GT(per_line, 60);
  EXPECT_LT(per_line, 72);
}

TEST(SectorFeaturesTest, RejectsAFrameOfTheWrongSize) {
  CameraIntrinsics cam;
  std::vector<uint8_t> classes(100, 1);
  EXPECT_THROW(ExtractSectorFeatures(classes, ViewGeometry::FromJoints(cam, JointState{}, 0.0),
                                     SectorFeatureOptions{}),
               std::invalid_argument);
}

TEST(SectorFeaturesTest, ValidateNamesTheField) {
  SectorFeatureOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.sample_step_px = 0;
  EXPECT_NE(o.Validate().find("sample_step_px"), std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
