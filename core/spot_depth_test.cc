#include "core/spot_depth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "core/panorama_model.h"
#include "core/sector_features.h"
#include "core/testing/textured_room.h"

namespace panoloc::core {
namespace {

using testing::TexturedRoom;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kSectorRad = kSectorWidthDeg * kDeg;

// Four spots about 1.2 m apart near the room's centre.
std::vector<Eigen::Vector2d> SpotPositions() {
  return {{-0.6, -0.5}, {0.7, -0.4}, {0.5, 0.7}, {-0.5, 0.6}};
}

struct Learned {
  std::vector<PanoramaModel> models;
  std::vector<SpotView> views;
};

// Learns every spot of `positions` in `room`, spot j's frame rotated by frames[j].
Learned Learn(const TexturedRoom& room, const std::vector<Eigen::Vector2d>& positions,
              const std::vector<double>& frames) {
  Learned l;
  l.models.reserve(positions.size());
  for (size_t j = 0; j < positions.size(); ++j) {
    l.models.push_back(room.LearnSpot(positions[j], frames[j]));
  }
  for (size_t j = 0; j < positions.size(); ++j) {
    l.views.push_back({positions[j], frames[j], &l.models[j]});
  }
  return l;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// |log(estimate / truth)| of every measured sector of spot j.
std::vector<double> LogErrors(const TexturedRoom& room, const SpotView& view,
                              const SectorDepths& d) {
  std::vector<double> err;
  for (int k = 0; k < kNumSectors; ++k) {
    if (!d.measured[k]) continue;
    err.push_back(
        std::abs(std::log(d.depth_m[k] / room.SectorDepth(view.position, view.frame_rad, k))));
  }
  return err;
}

TEST(SpotDepthTest, OptionsNameTheBadField) {
  SpotDepthOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.min_depth_m = 0.0;
  EXPECT_NE(o.Validate().find("spot_depth.min_depth_m"), std::string::npos) << o.Validate();
  o.min_depth_m = -1.0;
  EXPECT_NE(o.Validate().find("spot_depth.min_depth_m"), std::string::npos) << o.Validate();
  o = {};
  o.max_depth_m = o.min_depth_m;
  EXPECT_NE(o.Validate().find("spot_depth.max_depth_m"), std::string::npos) << o.Validate();
  o.max_depth_m = 0.1;
  EXPECT_NE(o.Validate().find("spot_depth.max_depth_m"), std::string::npos) << o.Validate();
  o = {};
  o.num_depths = 1;
  EXPECT_NE(o.Validate().find("spot_depth.num_depths"), std::string::npos) << o.Validate();
  o.num_depths = 2;
  EXPECT_EQ(o.Validate(), "");
  o = {};
  o.default_depth_m = 0.5 * o.min_depth_m;
  EXPECT_NE(o.Validate().find("spot_depth.default_depth_m"), std::string::npos) << o.Validate();
  o.default_depth_m = 2.0 * o.max_depth_m;
  EXPECT_NE(o.Validate().find("spot_depth.default_depth_m"), std::string::npos) << o.Validate();
  o = {};
  for (int bad : {0, 2, -1}) {
    o.median_window = bad;
    EXPECT_NE(o.Validate().find("spot_depth.median_window"), std::string::npos)
        << bad << ": " << o.Validate();
  }
  o.median_window = 1;
  EXPECT_EQ(o.Validate(), "");
  o = {};
  o.min_margin = -1.0;
  EXPECT_NE(o.Validate().find("spot_depth.min_margin"), std::string::npos) << o.Validate();
  o = {};
  for (double bad : {0.0, 1.0, -0.1, 2.0}) {
    o.log_floor_probability = bad;
    EXPECT_NE(o.Validate().find("spot_depth.log_floor_probability"), std::string::npos)
        << bad << ": " << o.Validate();
  }
}

TEST(SpotDepthTest, ThrowsOnInvalidOptionsOrANullModel) {
  const PanoramaModel model;
  const std::vector<SpotView> views = {{{0.0, 0.0}, 0.0, &model}, {{1.0, 0.0}, 0.0, &model}};
  SpotDepthOptions bad;
  bad.num_depths = 0;
  EXPECT_THROW(EstimateSectorDepths(views, bad), std::invalid_argument);
  bad = {};
  bad.log_floor_probability = 0.0;
  EXPECT_THROW(EstimateSectorDepths(views, bad), std::invalid_argument);
  const std::vector<SpotView> null_model = {{{0.0, 0.0}, 0.0, &model}, {{1.0, 0.0}, 0.0, nullptr}};
  EXPECT_THROW(EstimateSectorDepths(null_model), std::invalid_argument);
  EXPECT_NO_THROW(EstimateSectorDepths(views));
  EXPECT_TRUE(EstimateSectorDepths({}).empty());
}

TEST(SpotDepthTest, RecoversTheDepthsOfATexturedRoom) {
  // Independent patches, and a texture that changes gradually along the walls.
  for (const TexturedRoom& room : {TexturedRoom::Irregular(5), TexturedRoom::Irregular(11, 10)}) {
    const std::vector<Eigen::Vector2d> spots = SpotPositions();
    const Learned l = Learn(room, spots, std::vector<double>(spots.size(), 0.0));
    const SpotDepthOptions options;
    const std::vector<SectorDepths> depths = EstimateSectorDepths(l.views, options);
    ASSERT_EQ(depths.size(), spots.size());
    for (size_t j = 0; j < spots.size(); ++j) {
      const SectorDepths& d = depths[j];
      const std::vector<double> err = LogErrors(room, l.views[j], d);
      std::vector<double> sorted = err;
      std::sort(sorted.begin(), sorted.end());
      const double p90 = sorted.empty() ? 0.0 : sorted[sorted.size() * 9 / 10];
      std::cout << "spot " << j << ": " << d.num_measured << "/80 measured, median |log| "
                << Median(err) << ", p90 " << p90 << "\n";
      EXPECT_GE(d.num_measured, 60) << j;
      EXPECT_LT(Median(err), 0.2) << j;
      EXPECT_LT(p90, 0.5) << j;
      int measured = 0;
      for (int k = 0; k < kNumSectors; ++k) {
        EXPECT_TRUE(d.seen[k]) << j << " " << k;
        EXPECT_GE(d.depth_m[k], options.min_depth_m) << j << " " << k;
        EXPECT_LE(d.depth_m[k], options.max_depth_m) << j << " " << k;
        if (d.measured[k]) {
          ++measured;
          EXPECT_GE(d.margin[k], options.min_margin) << j << " " << k;
        } else {
          EXPECT_EQ(d.margin[k], 0.0) << j << " " << k;
        }
      }
      EXPECT_EQ(measured, d.num_measured) << j;
    }
  }
}

TEST(SpotDepthTest, RotatedSpotFramesGiveTheDepthsOfTheirOwnSectors) {
  // The same room and spots, every spot learned in a frame of its own (not a multiple of a
  // sector): sector k of spot j looks along frames[j] + (k + 0.5) * 4.5 degrees.
  const TexturedRoom room = TexturedRoom::Irregular();
  const std::vector<Eigen::Vector2d> spots = SpotPositions();
  const std::vector<double> frames = {0.7, -2.1, 3.0, 1.234};
  const Learned l = Learn(room, spots, frames);
  const std::vector<SectorDepths> depths = EstimateSectorDepths(l.views);
  ASSERT_EQ(depths.size(), spots.size());
  for (size_t j = 0; j < spots.size(); ++j) {
    const std::vector<double> err = LogErrors(room, l.views[j], depths[j]);
    EXPECT_GE(depths[j].num_measured, 60) << j;
    EXPECT_LT(Median(err), 0.2) << j;
  }
  // Ignoring the frames (all taken as 0) breaks the geometry: far fewer good depths.
  Learned wrong = Learn(room, spots, frames);
  for (SpotView& v : wrong.views) v.frame_rad = 0.0;
  const std::vector<SectorDepths> bad = EstimateSectorDepths(wrong.views);
  int good_right = 0, good_wrong = 0;
  for (size_t j = 0; j < spots.size(); ++j) {
    for (double e : LogErrors(room, l.views[j], depths[j])) good_right += e < 0.2;
    for (double e : LogErrors(room, l.views[j], bad[j])) good_wrong += e < 0.2;
  }
  std::cout << "sectors within 20%: right frames " << good_right << ", frames ignored "
            << good_wrong << "\n";
  EXPECT_LT(good_wrong, good_right / 2);
}

TEST(SpotDepthTest, ASingleSpotOrCoincidentSpotsMeasureNothing) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const PanoramaModel a = room.LearnSpot({0.2, 0.1});
  const PanoramaModel b = room.LearnSpot({0.2, 0.1}, 0.3);
  SpotDepthOptions options;
  options.default_depth_m = 3.7;
  for (const std::vector<SpotView>& views :
       {std::vector<SpotView>{{{0.2, 0.1}, 0.0, &a}},
        std::vector<SpotView>{{{0.2, 0.1}, 0.0, &a}, {{0.2, 0.1}, 0.3, &b}}}) {
    const std::vector<SectorDepths> depths = EstimateSectorDepths(views, options);
    ASSERT_EQ(depths.size(), views.size());
    for (const SectorDepths& d : depths) {
      EXPECT_EQ(d.num_measured, 0);
      for (int k = 0; k < kNumSectors; ++k) {
        EXPECT_FALSE(d.measured[k]) << k;
        EXPECT_TRUE(d.seen[k]) << k;
        EXPECT_EQ(d.depth_m[k], 3.7) << k;
        EXPECT_EQ(d.margin[k], 0.0) << k;
      }
    }
  }
}

// Spot 0 of SpotPositions never saw sectors 10..24; the others saw everything.
std::vector<PanoramaModel> LearnWithABlindSpot(const TexturedRoom& room) {
  const std::vector<Eigen::Vector2d> spots = SpotPositions();
  std::array<bool, kNumSectors> learn;
  learn.fill(true);
  for (int k = 10; k < 25; ++k) learn[k] = false;
  std::vector<PanoramaModel> models;
  models.push_back(room.LearnSpot(spots[0], 0.0, 5, learn));
  for (size_t j = 1; j < spots.size(); ++j) models.push_back(room.LearnSpot(spots[j]));
  return models;
}

TEST(SpotDepthTest, SeenMirrorsTheModelAndUnmeasuredSectorsGetTheMedianDepth) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const std::vector<Eigen::Vector2d> spots = SpotPositions();
  const std::vector<PanoramaModel> models = LearnWithABlindSpot(room);
  std::vector<SpotView> views;
  for (size_t j = 0; j < spots.size(); ++j) views.push_back({spots[j], 0.0, &models[j]});
  SpotDepthOptions options;
  options.median_window = 1;  // the measured sectors keep their own sweep's depth
  const std::vector<SectorDepths> depths = EstimateSectorDepths(views, options);
  ASSERT_EQ(depths.size(), spots.size());
  for (size_t j = 0; j < spots.size(); ++j) {
    std::vector<double> measured;
    for (int k = 0; k < kNumSectors; ++k) {
      EXPECT_EQ(depths[j].seen[k], models[j].times_seen(k) > 0) << j << " " << k;
      if (depths[j].measured[k]) measured.push_back(depths[j].depth_m[k]);
    }
    ASSERT_FALSE(measured.empty()) << j;
    std::sort(measured.begin(), measured.end());
    const double median = measured[measured.size() / 2];
    for (int k = 0; k < kNumSectors; ++k) {
      if (!depths[j].measured[k]) {
        EXPECT_EQ(depths[j].depth_m[k], median) << j << " " << k;
      }
    }
  }
  for (int k = 10; k < 25; ++k) {
    EXPECT_FALSE(depths[0].seen[k]) << k;
    EXPECT_FALSE(depths[0].measured[k]) << k;
  }
  // The other spots' depths stay good although spot 0 is blind over part of the room.
  for (size_t j = 1; j < spots.size(); ++j) {
    EXPECT_LT(Median(LogErrors(room, views[j], depths[j])), 0.2) << j;
    EXPECT_GE(depths[j].num_measured, 60) << j;
  }
}

TEST(SpotDepthTest, MedianWindowTakesTheMedianOfTheMeasuredNeighbours) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const std::vector<Eigen::Vector2d> spots = SpotPositions();
  const std::vector<PanoramaModel> models = LearnWithABlindSpot(room);
  std::vector<SpotView> views;
  for (size_t j = 0; j < spots.size(); ++j) views.push_back({spots[j], 0.0, &models[j]});
  SpotDepthOptions raw_options;
  raw_options.median_window = 1;
  const std::vector<SectorDepths> raw = EstimateSectorDepths(views, raw_options);
  for (int window : {3, 7}) {
    SpotDepthOptions options;
    options.median_window = window;
    const std::vector<SectorDepths> smooth = EstimateSectorDepths(views, options);
    int changed = 0;
    for (size_t j = 0; j < spots.size(); ++j) {
      EXPECT_EQ(smooth[j].measured, raw[j].measured) << window << " " << j;
      EXPECT_EQ(smooth[j].num_measured, raw[j].num_measured) << window << " " << j;
      for (int k = 0; k < kNumSectors; ++k) {
        if (!raw[j].measured[k]) continue;
        // The measured sectors within the window (wrapping round), their median (the upper
        // one of an even count).
        std::vector<double> w;
        for (int d = -window / 2; d <= window / 2; ++d) {
          const int i = (k + d + kNumSectors) % kNumSectors;
          if (raw[j].measured[i]) w.push_back(raw[j].depth_m[i]);
        }
        std::sort(w.begin(), w.end());
        EXPECT_EQ(smooth[j].depth_m[k], w[w.size() / 2]) << window << " " << j << " " << k;
        changed += smooth[j].depth_m[k] != raw[j].depth_m[k];
      }
    }
    EXPECT_GT(changed, 0) << window;  // the window did something here
  }
}

// Disabled: fails. A learned sector that spot B never saw scores 0 in S_AB, the best a row can
// score, so a candidate depth that projects into B's blind sectors ties with the true depth, and
// std::max_element takes the first, nearest, candidate. With B blind toward A (where A's near
// candidates all project), 71 of A's 80 sectors come out measured at min_depth_m = 0.3 m (margins
// 9 nats and more), none within 20% of the truth; with B's model complete, 74 are measured, 70
// of them within 20%.
TEST(SpotDepthTest, ASpotBlindTowardItsNeighbourDoesNotPullDepthsToTheMinimum) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const Eigen::Vector2d a(-0.6, -0.5), b(0.7, -0.4);
  // B never saw the 40 degrees around its direction to A (about 184 degrees).
  const double to_a = std::atan2(a.y() - b.y(), a.x() - b.x());
  std::array<bool, kNumSectors> learn;
  for (int k = 0; k < kNumSectors; ++k) {
    const double centre = (k + 0.5) * kSectorRad;
    learn[k] = std::abs(std::remainder(centre - to_a, 2.0 * std::numbers::pi)) > 20.0 * kDeg;
  }
  const PanoramaModel ma = room.LearnSpot(a), mb = room.LearnSpot(b, 0.0, 5, learn);
  const std::vector<SpotView> views = {{a, 0.0, &ma}, {b, 0.0, &mb}};
  const SpotDepthOptions options;
  const std::vector<SectorDepths> depths = EstimateSectorDepths(views, options);
  int at_min = 0;
  for (int k = 0; k < kNumSectors; ++k) {
    at_min += depths[0].measured[k] && depths[0].depth_m[k] <= options.min_depth_m * 1.0001;
  }
  std::cout << "A: " << depths[0].num_measured << " measured, " << at_min << " at min_depth_m\n";
  EXPECT_LT(at_min, 5);
  if (depths[0].num_measured > 0) {
    EXPECT_LT(Median(LogErrors(room, views[0], depths[0])), 0.2);
  }
}

TEST(SpotDepthTest, AHigherMarginMeasuresFewerSectors) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const std::vector<Eigen::Vector2d> spots = SpotPositions();
  const Learned l = Learn(room, spots, std::vector<double>(spots.size(), 0.0));
  SpotDepthOptions loose, strict;
  loose.min_margin = 0.0;
  strict.min_margin = 1e6;
  const std::vector<SectorDepths> a = EstimateSectorDepths(l.views, loose);
  const std::vector<SectorDepths> b = EstimateSectorDepths(l.views, strict);
  const std::vector<SectorDepths> c = EstimateSectorDepths(l.views);
  for (size_t j = 0; j < spots.size(); ++j) {
    EXPECT_EQ(a[j].num_measured, kNumSectors) << j;  // every sector has voters
    EXPECT_EQ(b[j].num_measured, 0) << j;
    EXPECT_GE(a[j].num_measured, c[j].num_measured) << j;
    for (int k = 0; k < kNumSectors; ++k) EXPECT_EQ(b[j].depth_m[k], strict.default_depth_m);
  }
}

TEST(SpotDepthTest, DepthAtInterpolatesBetweenSectorCentresAndWraps) {
  SectorDepths d;
  for (int k = 0; k < kNumSectors; ++k) d.depth_m[k] = 1.0 + 0.1 * k;
  for (int k = 0; k < kNumSectors; ++k) {
    const double centre = (k + 0.5) * kSectorRad;
    EXPECT_NEAR(DepthAt(d, centre), d.depth_m[k], 1e-9) << k;
    EXPECT_NEAR(DepthAt(d, centre + 2.0 * std::numbers::pi), d.depth_m[k], 1e-9) << k;
    EXPECT_NEAR(DepthAt(d, centre - 4.0 * std::numbers::pi), d.depth_m[k], 1e-9) << k;
  }
  // A quarter of the way from sector 10's centre to sector 11's.
  EXPECT_NEAR(DepthAt(d, 10.75 * kSectorRad), 0.75 * d.depth_m[10] + 0.25 * d.depth_m[11], 1e-9);
  // Between sector 79 (centre 357.75 degrees) and sector 0 (centre 2.25 degrees).
  const double mid = 0.5 * (d.depth_m[79] + d.depth_m[0]);
  EXPECT_NEAR(DepthAt(d, 0.0), mid, 1e-9);
  EXPECT_NEAR(DepthAt(d, 2.0 * std::numbers::pi), mid, 1e-9);
  EXPECT_NEAR(DepthAt(d, -2.0 * std::numbers::pi), mid, 1e-9);
  EXPECT_NEAR(DepthAt(d, 1.0 * kDeg),
              d.depth_m[79] + (1.0 + 2.25) / 4.5 * (d.depth_m[0] - d.depth_m[79]), 1e-9);
  EXPECT_NEAR(DepthAt(d, -1.0 * kDeg),
              d.depth_m[79] + (2.25 - 1.0) / 4.5 * (d.depth_m[0] - d.depth_m[79]), 1e-9);
  // Continuous everywhere, including across the wrap.
  // The steepest stretch is the wrap, 7.9 m over one sector width.
  double prev = DepthAt(d, 0.0);
  for (int i = 1; i <= 3600; ++i) {
    const double v = DepthAt(d, i * 0.1 * kDeg);
    EXPECT_LE(std::abs(v - prev), 7.9 * 0.1 / kSectorWidthDeg + 1e-9) << i;
    prev = v;
  }
}

TEST(SpotFramesTest, OptionsNameTheBadField) {
  SpotFrameOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.max_correction_deg = 0.0;
  EXPECT_NE(o.Validate().find("spot_frames.max_correction_deg"), std::string::npos);
  o = {};
  o.step_deg = 2.0 * o.max_correction_deg;
  EXPECT_NE(o.Validate().find("spot_frames.step_deg"), std::string::npos);
  o = {};
  o.rounds = 0;
  EXPECT_NE(o.Validate().find("spot_frames.rounds"), std::string::npos);
  o.rounds = 1;
  const TexturedRoom room = TexturedRoom::Irregular();
  Learned l = Learn(room, SpotPositions(), {0.0, 0.0, 0.0, 0.0});
  o.step_deg = -1.0;
  EXPECT_THROW(RefineSpotFrames(l.views, o), std::invalid_argument);
}

// Three spots' models carry a heading error (their views are told frames 3, -2 and 4 degrees
// off what they were learned in, the first none): the refinement finds each error to within a
// step and a half, and the models' agreement grows. Frames that are right stay within two steps
// (measured: two of the three move by -0.5 degrees, the sweep's interpolation between
// 4.5-degree sectors).
TEST(SpotFramesTest, FindsTheRotationErrorsOfTheModels) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const std::vector<double> truth = {0.0, 0.3, -0.2, 0.5};
  Learned l = Learn(room, SpotPositions(), truth);
  const SpotFrameResult right = RefineSpotFrames(l.views);
  for (size_t j = 0; j < truth.size(); ++j) {
    EXPECT_NEAR(right.correction_rad[j], 0.0, 0.5 * kDeg + 1e-9) << j;
  }
  const std::vector<double> error_deg = {0.0, 3.0, -2.0, 4.0};
  for (size_t j = 0; j < truth.size(); ++j) l.views[j].frame_rad = truth[j] + error_deg[j] * kDeg;
  const SpotFrameResult r = RefineSpotFrames(l.views);
  ASSERT_EQ(r.frame_rad.size(), truth.size());
  EXPECT_EQ(r.correction_rad[0], 0.0);  // the first spot fixes the map frame
  for (size_t j = 1; j < truth.size(); ++j) {
    EXPECT_NEAR(r.correction_rad[j] / kDeg, -error_deg[j], 0.375) << j;
    EXPECT_NEAR(r.frame_rad[j], l.views[j].frame_rad + r.correction_rad[j], 1e-12) << j;
  }
  EXPECT_GT(r.consistency, r.initial_consistency);
  EXPECT_GE(r.rounds, 1);
  // The depths it gives are EstimateSectorDepths' at the refined frames.
  std::vector<SpotView> refined = l.views;
  for (size_t j = 0; j < truth.size(); ++j) refined[j].frame_rad = r.frame_rad[j];
  const std::vector<SectorDepths> expected = EstimateSectorDepths(refined);
  ASSERT_EQ(r.depths.size(), expected.size());
  for (size_t j = 0; j < truth.size(); ++j) {
    EXPECT_EQ(r.depths[j].depth_m, expected[j].depth_m) << j;
    EXPECT_EQ(r.depths[j].measured, expected[j].measured) << j;
    EXPECT_EQ(r.depths[j].num_measured, expected[j].num_measured) << j;
  }
}

// Incremental: the frames refined before are held, and only the new spot's is searched.
TEST(SpotFramesTest, HeldFramesStayAndTheNewSpotsErrorIsFound) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const std::vector<double> truth = {0.0, 0.3, -0.2, 0.5};
  Learned l = Learn(room, SpotPositions(), truth);
  // Spots 0-2 hold frames refined before (one of them a degree off, as a refinement leaves
  // it); spot 3 is new, 4 degrees off.
  const std::vector<double> given_deg = {0.0, 1.0, 0.0, 4.0};
  for (size_t j = 0; j < truth.size(); ++j) {
    l.views[j].frame_rad = truth[j] + given_deg[j] * kDeg;
    l.views[j].hold_frame = j < 3;
  }
  const SpotFrameResult r = RefineSpotFrames(l.views);
  for (size_t j = 0; j < 3; ++j) {
    EXPECT_EQ(r.frame_rad[j], l.views[j].frame_rad) << j;
    EXPECT_EQ(r.correction_rad[j], 0.0) << j;
  }
  EXPECT_NEAR(r.correction_rad[3] / kDeg, -given_deg[3], 0.75);
  EXPECT_GT(r.consistency, r.initial_consistency);
  EXPECT_FALSE(r.stopped);
  // The same as the whole refinement finds for it from the same start (its other spots' errors
  // are small), within a step or two.
  for (auto& v : l.views) v.hold_frame = false;
  const SpotFrameResult whole = RefineSpotFrames(l.views);
  EXPECT_NEAR(r.frame_rad[3], whole.frame_rad[3], 0.5 * kDeg + 1e-9);
  // Every frame held: nothing is searched, the depths are those at the given frames.
  for (auto& v : l.views) v.hold_frame = true;
  const SpotFrameResult none = RefineSpotFrames(l.views);
  EXPECT_EQ(none.rounds, 0);
  const std::vector<SectorDepths> expected = EstimateSectorDepths(l.views);
  ASSERT_EQ(none.depths.size(), expected.size());
  for (size_t j = 0; j < truth.size(); ++j) EXPECT_EQ(none.depths[j].depth_m, expected[j].depth_m);
}

TEST(SpotFramesTest, StopAbandonsTheWork) {
  const TexturedRoom room = TexturedRoom::Irregular();
  Learned l = Learn(room, SpotPositions(), {0.0, 0.0, 0.0, 0.0});
  int asked = 0;
  const SpotFrameResult early = RefineSpotFrames(l.views, {}, {}, [&] { return true; });
  EXPECT_TRUE(early.stopped);
  EXPECT_TRUE(early.depths.empty());
  // Asked again and again through the work: stopping after the 20th question.
  const SpotFrameResult later = RefineSpotFrames(l.views, {}, {}, [&] { return ++asked > 20; });
  EXPECT_TRUE(later.stopped);
  EXPECT_EQ(asked, 21);
  const SpotFrameResult done = RefineSpotFrames(l.views, {}, {}, [] { return false; });
  EXPECT_FALSE(done.stopped);
  EXPECT_EQ(done.depths.size(), 4u);
}

// Two spots: a rotation of one trades against the depths, so nothing is changed.
TEST(SpotFramesTest, LeavesTwoSpotsAlone) {
  const TexturedRoom room = TexturedRoom::Irregular();
  const auto positions = SpotPositions();
  Learned l = Learn(room, {positions[0], positions[1]}, {0.0, 0.0});
  l.views[1].frame_rad = 3.0 * kDeg;
  const SpotFrameResult r = RefineSpotFrames(l.views);
  EXPECT_EQ(r.rounds, 0);
  EXPECT_EQ(r.frame_rad[1], 3.0 * kDeg);
  EXPECT_EQ(r.correction_rad[1], 0.0);
  EXPECT_EQ(r.depths.size(), 2u);
}

}  // namespace
}  // namespace panoloc::core
