#include "core/alignment.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "core/panorama_model.h"
#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

using testing::LearnSmall;
using testing::ViewSmall;

class AlignmentTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scene_ = new testing::SyntheticPanorama(42);
    model_ = new PanoramaModel(LearnSmall(*scene_));
  }
  static void TearDownTestSuite() {
    delete scene_;
    delete model_;
  }
  static testing::SyntheticPanorama* scene_;
  static PanoramaModel* model_;
};
testing::SyntheticPanorama* AlignmentTest::scene_ = nullptr;
PanoramaModel* AlignmentTest::model_ = nullptr;

TEST_F(AlignmentTest, EverySectorWasLearned) {
  for (int s = 0; s < kNumSectors; ++s) EXPECT_GT(model_->times_seen(s), 10) << s;
}

TEST_F(AlignmentTest, ViewRotatedByKSectorsAlignsAtExactlyK) {
  const AlignmentOptions opts;
  const MatchModel match(*model_, opts);
  for (int k : {0, 1, 3, 17, 40, 63, 79}) {
    for (double pan : {-40.0, 0.0, 25.0}) {
      SCOPED_TRACE(::testing::Message() << "k=" << k << " pan=" << pan);
      const AlignmentResult r = Align(ViewSmall(*scene_, k * kSectorWidthDeg, pan), match, opts);
      ASSERT_TRUE(r.valid);
      EXPECT_EQ(r.offset_sectors, k);
      EXPECT_NEAR(r.rotation_deg, WrapDeg(k * 4.5), 1e-9);
      EXPECT_GT(r.snr, 1.2);
      int sep = std::abs(r.noise_offset_sectors - k);
      EXPECT_GE(std::min(sep, kNumSectors - sep), opts.noise_min_separation_sectors);
      EXPECT_EQ(r.matrix.rows(), static_cast<int>(r.observed_sectors.size()));
      EXPECT_EQ(r.matrix.cols(), kNumSectors);
      EXPECT_EQ(r.offset_log_likelihood.size(), 80u);
    }
  }
}

TEST_F(AlignmentTest, UnrelatedSceneGivesALowerSnr) {
  const AlignmentOptions opts;
  const MatchModel match(*model_, opts);
  const testing::SyntheticPanorama other(7);
  double same = 0, unrelated = 0;
  for (int k = 0; k < 8; ++k) {
    same += Align(ViewSmall(*scene_, k * 45.0, 0.0), match, opts).snr;
    unrelated += Align(ViewSmall(other, k * 45.0, 0.0), match, opts).snr;
  }
  EXPECT_GT(same, unrelated * 1.1);
  EXPECT_LT(unrelated / 8, 1.3);
}

TEST_F(AlignmentTest, FloorKeepsUnseenBinsFinite) {
  AlignmentOptions opts;
  const MatchModel match(*model_, opts);
  SectorSignature never_seen;
  never_seen.fill(4);  // every pair in the top bin: not one learned sector looks like this
  const float lc = match.LogCorrelation(never_seen, 10);
  EXPECT_TRUE(std::isfinite(lc));
  EXPECT_GE(lc, 100 * std::log(opts.log_floor_probability) - 1e-3);
  float all[kNumSectors];
  match.LogCorrelationAll(never_seen, all);
  EXPECT_FLOAT_EQ(all[10], lc);
}

// Equations (3) and (4) as they read, with LogCorrelation (one learned sector at a time): the
// curve is the sum, in double and in row order, of log Corr along each diagonal; the best offset
// is the first maximum, the noise offset the first maximum at a circular distance of at least
// noise_min_separation_sectors from it.
struct DirectAlignment {
  std::vector<double> curve;
  int offset = 0;
  int noise_offset = 0;
  double path = 0.0;
  double noise = 0.0;
};

DirectAlignment AlignDirectly(const FrameFeatures& f, const MatchModel& model,
                              const AlignmentOptions& options) {
  DirectAlignment a;
  a.curve.assign(kNumSectors, 0.0);
  for (const SectorObservation& obs : f.sectors) {
    for (int d = 0; d < kNumSectors; ++d) {
      a.curve[d] += model.LogCorrelation(obs.bins, (obs.sector + d) % kNumSectors);
    }
  }
  for (int d = 1; d < kNumSectors; ++d) {
    if (a.curve[d] > a.curve[a.offset]) a.offset = d;
  }
  double best = -std::numeric_limits<double>::infinity();
  for (int d = 0; d < kNumSectors; ++d) {
    const int sep = std::min(std::abs(d - a.offset), kNumSectors - std::abs(d - a.offset));
    if (sep >= options.noise_min_separation_sectors && a.curve[d] > best) {
      best = a.curve[d];
      a.noise_offset = d;
    }
  }
  for (const SectorObservation& obs : f.sectors) {
    a.path += std::exp(model.LogCorrelation(obs.bins, (obs.sector + a.offset) % kNumSectors) /
                       static_cast<double>(kNumPairs));
    a.noise +=
        std::exp(model.LogCorrelation(obs.bins, (obs.sector + a.noise_offset) % kNumSectors) /
                 static_cast<double>(kNumPairs));
  }
  return a;
}

// LogCorrelationAll is LogCorrelation for all 80 sectors, bit for bit (the same sums in the
// same order), for signatures with any set of pairs outside bin 0; Align's curve and offsets are
// the direct formulation's exactly, its path and noise correlations within 1e-5 (float exp).
// Frames from the learned scene and another one, and random signatures (every pair set, none,
// the last pairs only), at several noise separations.
TEST_F(AlignmentTest, AlignMatchesTheDirectFormulation) {
  const AlignmentOptions defaults;
  const MatchModel match(*model_, defaults);
  const testing::SyntheticPanorama other(9);
  std::vector<FrameFeatures> frames;
  for (int k : {0, 7, 33, 61}) {
    frames.push_back(ViewSmall(*scene_, k * kSectorWidthDeg, 10.0 * (k % 3 - 1)));
    frames.push_back(ViewSmall(other, k * kSectorWidthDeg, 0.0));
  }
  std::mt19937 rng(3);
  FrameFeatures random;
  for (int i = 0; i < 12; ++i) {
    SectorObservation obs;
    obs.sector = static_cast<int>(rng() % kNumSectors);
    for (int p = 0; p < kNumPairs; ++p) {
      if (i == 1) {
        obs.bins[p] = static_cast<uint8_t>(1 + rng() % 4);  // every pair outside bin 0
      } else if (i == 2) {
        obs.bins[p] = p >= 84 ? static_cast<uint8_t>(1 + rng() % 4) : 0;  // the last pairs
      } else if (i != 3) {  // sector 3 stays all bin 0
        obs.bins[p] = rng() % 5 == 0 ? static_cast<uint8_t>(1 + rng() % 4) : 0;
      }
    }
    random.sectors.push_back(obs);
  }
  frames.push_back(random);
  int rows = 0;
  for (const FrameFeatures& f : frames) {
    for (const SectorObservation& obs : f.sectors) {
      float all[kNumSectors];
      match.LogCorrelationAll(obs.bins, all);
      for (int s = 0; s < kNumSectors; ++s) {
        ASSERT_EQ(all[s], match.LogCorrelation(obs.bins, s)) << "sector " << s;
      }
      ++rows;
    }
    for (int separation : {1, 10, 40}) {
      AlignmentOptions options = defaults;
      options.noise_min_separation_sectors = separation;
      const DirectAlignment direct = AlignDirectly(f, match, options);
      for (bool keep_matrix : {false, true}) {
        const AlignmentResult r = Align(f, match, options, keep_matrix);
        ASSERT_TRUE(r.valid);
        EXPECT_EQ(r.offset_log_likelihood, direct.curve);
        EXPECT_EQ(r.offset_sectors, direct.offset);
        EXPECT_EQ(r.noise_offset_sectors, direct.noise_offset);
        EXPECT_NEAR(r.path_correlation, direct.path, 1e-5 * direct.path);
        EXPECT_NEAR(r.noise_correlation, direct.noise, 1e-5 * direct.noise);
      }
    }
  }
  EXPECT_GT(rows, 50);
}

TEST(AlignmentBasicsTest, EmptyFrameIsInvalid) {
  PanoramaModel m;
  const AlignmentOptions opts;
  EXPECT_FALSE(Align(FrameFeatures{}, MatchModel(m, opts), opts).valid);
}

TEST(AlignmentBasicsTest, WrapAndConfidence) {
  EXPECT_DOUBLE_EQ(WrapDeg(360.0), 0.0);
  EXPECT_DOUBLE_EQ(WrapDeg(270.0), -90.0);
  EXPECT_DOUBLE_EQ(WrapDeg(-180.0), 180.0);
  EXPECT_DOUBLE_EQ(WrapDeg(180.0), 180.0);
  EXPECT_DOUBLE_EQ(ConfidenceFromSnr(1.0), 0.0);
  EXPECT_DOUBLE_EQ(ConfidenceFromSnr(4.0), 0.75);
  AlignmentOptions o;
  o.noise_min_separation_sectors = 0;
  EXPECT_NE(o.Validate().find("noise_min_separation_sectors"), std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
