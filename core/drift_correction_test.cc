#include "core/drift_correction.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <vector>

#include "core/localizer.h"
#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

ScanGeometry SmallGeometry() {
  ScanGeometry g;
  g.intrinsics.width = 208;
  g.intrinsics.height = 160;
  g.features.scanline_spacing_px = 2.0;
  g.features.min_samples_per_sector = 30;
  return g;
}

// A learning scan of a synthetic panorama: the body turns from true heading 0 by `step_deg` a
// frame up to `total_deg` while the head sweeps +-60 degrees of pan. The odometry heading is the
// true heading plus `prior_deg + drift_deg * turned / total` (an injected linear drift on top of
// an error carried over from earlier scans), so the scan frame's x axis is the scene's.
// `body_shift_deg` (optional) turns the scene a frame sees by an amount that depends on the
// body's heading alone, as the parallax of a camera ahead of the body's axis does.
// `error_deg` (optional) replaces the linear drift by any error of the angle turned (degrees).
std::vector<ScanFrame> Scan(const testing::SyntheticPanorama& scene, double drift_deg,
                            double prior_deg = 0.0, double total_deg = 370.0, double step_deg = 2.0,
                            const std::function<double(double)>& body_shift_deg = nullptr,
                            const std::function<double(double)>& error_deg = nullptr) {
  const ScanGeometry geo = SmallGeometry();
  std::vector<ScanFrame> frames;
  double pan = 0.0, pan_step = 15.0;
  for (double turned = 0.0; turned <= total_deg + 1e-9; turned += step_deg) {
    ScanFrame f;
    f.joints.head_pan = pan * kDeg;
    f.turned_rad = turned * kDeg;
    const double error =
        (error_deg ? error_deg(turned) : prior_deg + drift_deg * turned / total_deg) * kDeg;
    f.odom_heading_rad = turned * kDeg + error;
    // The view in the odometry frame, whose x axis is at -error in the scene.
    const ViewGeometry view =
        ViewGeometry::FromJoints(geo.intrinsics, f.joints, f.odom_heading_rad);
    const double shift = body_shift_deg ? body_shift_deg(turned) * kDeg : 0.0;
    f.classes = scene.RenderClasses(view, shift - error);
    frames.push_back(std::move(f));
    if (std::abs(pan + pan_step) > 60.0) pan_step = -pan_step;
    pan += pan_step;
  }
  return frames;
}

// The model the same scan would give at the true headings.
PanoramaModel TrueModel(const std::vector<ScanFrame>& frames, double prior_deg, double drift_deg) {
  const ScanGeometry geo = SmallGeometry();
  const double total = frames.back().turned_rad;
  PanoramaModel model;
  for (const ScanFrame& f : frames) {
    const double error = prior_deg * kDeg + drift_deg * kDeg * f.turned_rad / total;
    const ViewGeometry view =
        ViewGeometry::FromJoints(geo.intrinsics, f.joints, f.odom_heading_rad - error);
    model.Add(ExtractSectorFeatures(f.classes, view, geo.features));
  }
  return model;
}

// Refined bearing (degrees, odometry -> spot frame) of a view at true heading `true_deg`, taken
// with an exact odometry, against `model`.
double BearingAgainst(const PanoramaModel& model, const testing::SyntheticPanorama& scene,
                      double true_deg, double pan_deg) {
  const ScanGeometry geo = SmallGeometry();
  JointState j;
  j.head_pan = pan_deg * kDeg;
  const ViewGeometry view = ViewGeometry::FromJoints(geo.intrinsics, j, true_deg * kDeg);
  const FrameFeatures feats =
      ExtractSectorFeatures(scene.RenderClasses(view, 0.0), view, geo.features);
  const MatchModel match(model, AlignmentOptions{});
  const RefinedBearing rb =
      RefineBearing(Align(feats, match, AlignmentOptions{}, false), BearingRefinementOptions{});
  EXPECT_TRUE(rb.valid);
  return rb.rotation_deg;
}

// Measured: 5 -> 4.87, -4 -> -4.09 degrees from 9 loop-closure frames (those of the last 40
// degrees of the 370-degree turn); halfway the smoother reads 2.58 / -1.95.
TEST(DriftCorrectionTest, RecoversAnInjectedLinearDriftToATenthOfASector) {
  const testing::SyntheticPanorama scene(11);
  for (double drift : {5.0, -4.0}) {
    const std::vector<ScanFrame> frames = Scan(scene, drift);
    const DriftCorrectionResult r = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, {});
    ASSERT_TRUE(r.fitted) << drift;
    EXPECT_GT(r.corrections, 8) << drift;  // the frames of the last 40 degrees
    EXPECT_NEAR(r.total_turn_rad, 370.0 * kDeg, 1e-9);
    EXPECT_NEAR(r.error_rad / kDeg, drift, 0.1 * kSectorWidthDeg) << drift;
    EXPECT_NEAR(r.slope_rad, r.error_rad, 1e-12);
    EXPECT_NEAR(r.ErrorAt(r.total_turn_rad / 2) / kDeg, drift / 2, 0.05 * kSectorWidthDeg);
    EXPECT_GT(r.error_sigma_rad, 0.0);
    EXPECT_LT(r.error_sigma_rad, 1.0 * kDeg);
  }
}

// The camera ahead of the body's axis sees a near wall from another point at every body
// heading. Modelled as a scene turned by 3 sin(body heading) degrees: closing the loop against
// the whole anchor (body_window_deg 180) fits that as a drift; comparing views at about the same
// body heading does not. Measured (the loop closure alone): 0.20 degrees against 3.12 with the
// whole anchor.
TEST(DriftCorrectionTest, BodyHeadingDependentViewsDoNotBiasTheClosure) {
  const testing::SyntheticPanorama scene(13);
  const auto parallax = [](double turned_deg) { return 3.0 * std::sin(turned_deg * kDeg); };
  const std::vector<ScanFrame> frames = Scan(scene, 0.0, 0.0, 370.0, 2.0, parallax);
  DriftCorrectionOptions line;  // the loop closure alone
  line.smooth = false;
  const DriftCorrectionResult r = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, line);
  ASSERT_TRUE(r.fitted);
  EXPECT_NEAR(r.error_rad / kDeg, 0.0, 0.1 * kSectorWidthDeg);
  // The smoother compares neighbouring body headings, between which this model's whole scene
  // turns: it reads that as heading error and ends at minus the shift at 370 degrees (-0.52;
  // measured -0.43). A real near wall shifts only its own sectors.
  const DriftCorrectionResult smoothed = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, {});
  ASSERT_TRUE(smoothed.fitted);
  EXPECT_NEAR(smoothed.error_rad / kDeg, -parallax(370.0), 0.1 * kSectorWidthDeg);
  DriftCorrectionOptions whole = line;
  whole.body_window_deg = 180.0;
  const DriftCorrectionResult w = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, whole);
  ASSERT_TRUE(w.fitted);
  EXPECT_GT(std::abs(w.error_rad / kDeg), 0.2 * kSectorWidthDeg);
}

// Measured: 0.05 degrees.
TEST(DriftCorrectionTest, ZeroDriftStaysNearZero) {
  const testing::SyntheticPanorama scene(12);
  const std::vector<ScanFrame> frames = Scan(scene, 0.0);
  const DriftCorrectionResult r = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, {});
  ASSERT_TRUE(r.fitted);
  EXPECT_NEAR(r.error_rad / kDeg, 0.0, 0.1 * kSectorWidthDeg);
}

// The odometry's error wanders inside the turn and comes back: 3 sin(3 pi turned / total)
// degrees, 0 at both ends. The loop closure's line sees no drift at all; the smoother follows
// the wander. Measured: largest error 1.24 degrees (this scene has no parallax, so the
// smoother's parallax floor only costs here), of the line 3.00.
TEST(DriftCorrectionTest, SmootherFollowsAWanderThatTheLineCannotSee) {
  const testing::SyntheticPanorama scene(16);
  const double total = 370.0;
  const auto wander = [&](double turned) {
    return 3.0 * std::sin(3.0 * std::numbers::pi * turned / total);
  };
  const std::vector<ScanFrame> frames = Scan(scene, 0.0, 0.0, total, 2.0, nullptr, wander);
  const DriftCorrectionResult r = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, {});
  ASSERT_TRUE(r.fitted);
  ASSERT_GE(r.knot_turned_rad.size(), 30u);
  ASSERT_EQ(r.knot_turned_rad.size(), r.knot_error_rad.size());
  EXPECT_GT(r.smoothed_differences, 100);
  EXPECT_DOUBLE_EQ(r.knot_turned_rad.front(), 0.0);
  EXPECT_DOUBLE_EQ(r.knot_turned_rad.back(), r.total_turn_rad);
  DriftCorrectionOptions line;
  line.smooth = false;
  const DriftCorrectionResult l = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, line);
  EXPECT_TRUE(l.knot_turned_rad.empty());
  double worst = 0.0, worst_line = 0.0;
  for (const ScanFrame& f : frames) {
    const double truth = wander(f.turned_rad / kDeg);
    worst = std::max(worst, std::abs(r.ErrorAt(f.turned_rad) / kDeg - truth));
    worst_line = std::max(worst_line, std::abs(l.ErrorAt(f.turned_rad) / kDeg - truth));
  }
  EXPECT_LT(worst, 0.3 * kSectorWidthDeg);
  EXPECT_GT(worst_line, 2.5);
  EXPECT_NEAR(r.error_rad / kDeg, 0.0, 0.1 * kSectorWidthDeg);
  EXPECT_GT(r.error_sigma_rad, 0.0);
}

TEST(DriftCorrectionTest, CorrectedModelGivesTheTrueHeadingWhereThePlainOneIsOff) {
  const testing::SyntheticPanorama scene(13);
  const double drift = 6.0;
  const std::vector<ScanFrame> frames = Scan(scene, drift);
  const DriftCorrectionResult r = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, {});
  SpotLearner plain;
  const ScanGeometry geo = SmallGeometry();
  for (const ScanFrame& f : frames) {
    const ViewGeometry view =
        ViewGeometry::FromJoints(geo.intrinsics, f.joints, f.odom_heading_rad);
    plain.Add(ExtractSectorFeatures(f.classes, view, geo.features), f.odom_heading_rad);
  }
  // Views late in the turn (where the plain model learned the scene about `drift` degrees off).
  // Measured RMS: corrected 0.21, plain 3.84 degrees.
  double corrected_sq = 0.0, plain_sq = 0.0;
  int n = 0;
  for (double h = 250.0; h < 360.0; h += 10.0) {
    const double c = BearingAgainst(r.model, scene, h, 0.0);
    const double p = BearingAgainst(plain.model(), scene, h, 0.0);
    corrected_sq += c * c;
    plain_sq += p * p;
    ++n;
  }
  const double corrected_rms = std::sqrt(corrected_sq / n), plain_rms = std::sqrt(plain_sq / n);
  EXPECT_LT(corrected_rms, 0.25 * kSectorWidthDeg);
  EXPECT_GT(plain_rms, corrected_rms + 1.0);
}

TEST(DriftCorrectionTest, PriorErrorCarriesOverAndSigmasAdd) {
  const testing::SyntheticPanorama scene(14);
  const std::vector<ScanFrame> frames = Scan(scene, 3.0, /*prior_deg=*/7.0);
  const double prior_sigma = 1.0 * kDeg;
  const DriftCorrectionResult r =
      CorrectScanDrift(frames, SmallGeometry(), 7.0 * kDeg, prior_sigma, {});
  ASSERT_TRUE(r.fitted);
  EXPECT_DOUBLE_EQ(r.prior_error_rad, 7.0 * kDeg);
  EXPECT_NEAR(r.ErrorAt(0.0), 7.0 * kDeg, 1e-12);
  EXPECT_NEAR(r.error_rad / kDeg, 10.0, 0.1 * kSectorWidthDeg);
  EXPECT_GT(r.error_sigma_rad, prior_sigma);
}

TEST(DriftCorrectionTest, ShortScanIsNotClosedAndOnlyRemovesThePrior) {
  const testing::SyntheticPanorama scene(15);
  const std::vector<ScanFrame> frames = Scan(scene, 0.0, /*prior_deg=*/2.0, /*total_deg=*/300.0);
  const DriftCorrectionResult r =
      CorrectScanDrift(frames, SmallGeometry(), 2.0 * kDeg, 0.5 * kDeg, {});
  EXPECT_FALSE(r.fitted);
  EXPECT_EQ(r.corrections, 0);
  EXPECT_EQ(r.slope_rad, 0.0);
  EXPECT_EQ(r.error_rad, 2.0 * kDeg);
  EXPECT_EQ(r.error_sigma_rad, 0.5 * kDeg);
  EXPECT_TRUE(r.model == TrueModel(frames, 2.0, 0.0));
}

// A fit on fewer loop-closure frames than min_corrections is refused: only the prior is
// removed, and the result says how many frames did close the loop.
TEST(DriftCorrectionTest, TooFewLoopClosureFramesAreRefused) {
  const testing::SyntheticPanorama scene(15);
  const std::vector<ScanFrame> frames = Scan(scene, 5.0);
  DriftCorrectionOptions o;
  const DriftCorrectionResult accepted = CorrectScanDrift(frames, SmallGeometry(), 0.0, 0.0, o);
  ASSERT_TRUE(accepted.fitted);
  o.min_corrections = accepted.corrections + 1;
  const DriftCorrectionResult r =
      CorrectScanDrift(frames, SmallGeometry(), 1.0 * kDeg, 0.5 * kDeg, o);
  EXPECT_FALSE(r.fitted);
  EXPECT_EQ(r.corrections, accepted.corrections);
  EXPECT_DOUBLE_EQ(r.slope_rad, 0.0);
  EXPECT_DOUBLE_EQ(r.error_rad, 1.0 * kDeg);
  EXPECT_DOUBLE_EQ(r.error_sigma_rad, 0.5 * kDeg);
}

TEST(DriftCorrectionTest, NoFramesKeepThePrior) {
  const DriftCorrectionResult r = CorrectScanDrift({}, SmallGeometry(), 0.1, 0.02, {});
  EXPECT_FALSE(r.fitted);
  EXPECT_EQ(r.error_rad, 0.1);
  EXPECT_EQ(r.error_sigma_rad, 0.02);
  EXPECT_TRUE(r.model == PanoramaModel());
}

TEST(DriftCorrectionTest, ValidateNamesTheBadField) {
  EXPECT_EQ(DriftCorrectionOptions{}.Validate(), "");
  auto bad = [](auto mutate) {
    DriftCorrectionOptions o;
    mutate(o);
    return o.Validate();
  };
  EXPECT_NE(bad([](auto& o) { o.anchor_turn_deg = 0; }).find("anchor_turn_deg"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.closure_turn_deg = -1; }).find("closure_turn_deg"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.min_total_turn_deg = NAN; }).find("min_total_turn_deg"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.body_window_deg = 0; }).find("body_window_deg"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.min_seen = 0; }).find("min_seen"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.min_overlap_sectors = 0; }).find("min_overlap_sectors"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.min_corrections = 0; }).find("min_corrections"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.gate_deg = 0; }).find("gate_deg"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.max_iterations = 0; }).find("max_iterations"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.convergence_deg = -1; }).find("convergence_deg"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.knot_spacing_deg = 0; }).find("knot_spacing_deg"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.smooth_window_deg = INFINITY; }).find("smooth_window_deg"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.turn_noise = 0; }).find("turn_noise"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.min_sigma_deg = -1; }).find("min_sigma_deg"), std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.parallax_per_rad = -0.1; }).find("parallax_per_rad"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.smooth_iterations = 0; }).find("smooth_iterations"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) {
              o.alignment.log_floor_probability = 2;
            }).find("drift.alignment.log_floor_probability"),
            std::string::npos);
  EXPECT_NE(bad([](auto& o) { o.bearing.temperature = 0; }).find("drift.bearing.temperature"),
            std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
