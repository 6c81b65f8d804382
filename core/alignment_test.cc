#include "core/alignment.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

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
