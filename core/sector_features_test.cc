#include "core/sector_features.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

int Pair(int i, int j) { return i * kNumClasses + j; }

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
