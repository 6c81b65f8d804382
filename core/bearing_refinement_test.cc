#include "core/bearing_refinement.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "core/panorama_model.h"
#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Circular distance in sectors.
double SectorDistance(double a, double b) {
  double d = std::fmod(std::abs(a - b), static_cast<double>(kNumSectors));
  return std::min(d, kNumSectors - d);
}

// A curve sampled from a shape peaked at `peak` sectors: value(distance in sectors).
template <typename Shape>
std::vector<double> SampledCurve(double peak, Shape shape) {
  std::vector<double> c(kNumSectors);
  for (int d = 0; d < kNumSectors; ++d) c[d] = shape(SectorDistance(d, peak));
  return c;
}

BearingRefinementOptions WithFit(PeakFit fit) {
  BearingRefinementOptions o;
  o.fit = fit;
  return o;
}

TEST(BearingRefinementTest, ParabolaRecoversTheSubSectorPeakOfASampledParabola) {
  const auto curve = SampledCurve(17.3, [](double x) { return -500.0 - 300.0 * x * x; });
  const RefinedBearing r = RefineBearing(curve, 3.0, WithFit(PeakFit::kParabola));
  ASSERT_TRUE(r.valid);
  EXPECT_EQ(r.best_offset_sectors, 17);
  EXPECT_NEAR(r.offset_sectors, 17.3, 0.05);
  EXPECT_NEAR(r.offset_sectors, 17.3, 1e-9);  // exact for a parabola
  EXPECT_NEAR(r.rotation_deg, 17.3 * kSectorWidthDeg, 1e-6);
  EXPECT_NEAR(r.curvature, 600.0, 1e-6);
  EXPECT_NEAR(r.peak_log_likelihood, -500.0, 1e-6);
}

TEST(BearingRefinementTest, ParabolaRecoversThePeakOfASampledGaussian) {
  for (double peak : {17.3, 0.4, 79.6, 40.0, 62.75}) {
    SCOPED_TRACE(peak);
    const auto curve =
        SampledCurve(peak, [](double x) { return 1000.0 * std::exp(-0.5 * x * x / 4.0); });
    const RefinedBearing r = RefineBearing(curve, std::nullopt, WithFit(PeakFit::kParabola));
    ASSERT_TRUE(r.valid);
    EXPECT_LT(SectorDistance(r.offset_sectors, peak), 0.05);
  }
}

TEST(BearingRefinementTest, EquiangularRecoversTheSubSectorPeakOfAV) {
  for (double peak : {17.3, 17.7, 0.2, 79.9, 33.0}) {
    SCOPED_TRACE(peak);
    const auto curve = SampledCurve(peak, [](double x) { return -800.0 * x; });
    const RefinedBearing r = RefineBearing(curve, std::nullopt, WithFit(PeakFit::kEquiangular));
    ASSERT_TRUE(r.valid);
    EXPECT_LT(SectorDistance(r.offset_sectors, peak), 1e-9);
    EXPECT_NEAR(r.peak_log_likelihood, 0.0, 1e-6);
  }
}

TEST(BearingRefinementTest, FractionStaysWithinHalfASector) {
  // A plateau: the best two samples are equal.
  std::vector<double> curve(kNumSectors, -100.0);
  curve[30] = curve[31] = 0.0;
  for (PeakFit fit : {PeakFit::kParabola, PeakFit::kEquiangular}) {
    const RefinedBearing r = RefineBearing(curve, std::nullopt, WithFit(fit));
    ASSERT_TRUE(r.valid);
    EXPECT_LE(std::abs(r.fraction), 0.5);
    EXPECT_NEAR(r.offset_sectors, 30.5, 1e-9);
  }
}

TEST(BearingRefinementTest, SigmaGrowsWhenTheCurveIsFlatter) {
  const BearingRefinementOptions o;
  double last = 0.0;
  for (double sharpness : {2000.0, 500.0, 100.0, 20.0}) {
    const auto curve = SampledCurve(10.2, [&](double x) { return -sharpness * x * x; });
    const RefinedBearing r = RefineBearing(curve, std::nullopt, o);
    EXPECT_GT(r.sigma_deg, last) << sharpness;
    EXPECT_GE(r.sigma_deg, o.min_sigma_deg);
    EXPECT_NEAR(r.laplace_sigma_deg, kSectorWidthDeg * std::sqrt(o.temperature / (2.0 * sharpness)),
                1e-9);
    last = r.sigma_deg;
  }
}

TEST(BearingRefinementTest, LowSnrInflatesSigma) {
  const BearingRefinementOptions o;
  const auto curve = SampledCurve(5.0, [](double x) { return -1000.0 * x; });
  const double good = RefineBearing(curve, 2.5, o).sigma_deg;
  EXPECT_DOUBLE_EQ(RefineBearing(curve, std::nullopt, o).sigma_deg, good);
  const double weak = RefineBearing(curve, 1.25, o).sigma_deg;
  const double awful = RefineBearing(curve, 1.02, o).sigma_deg;
  EXPECT_NEAR(weak, 2.0 * good, 1e-9);  // (1.5 - 1) / (1.25 - 1)
  EXPECT_GT(awful, 10.0 * good);
  EXPECT_DOUBLE_EQ(RefineBearing(curve, 0.9, o).sigma_deg, o.max_sigma_deg);
}

TEST(BearingRefinementTest, InvalidCurvesAreInvalid) {
  const BearingRefinementOptions o;
  EXPECT_FALSE(RefineBearing(std::vector<double>(10, 0.0), std::nullopt, o).valid);
  std::vector<double> nan(kNumSectors, 0.0);
  nan[3] = std::nan("");
  EXPECT_FALSE(RefineBearing(nan, std::nullopt, o).valid);
  EXPECT_FALSE(RefineBearing(AlignmentResult{}, o).valid);
  std::vector<BearingMode> modes(3);
  BearingModes(std::vector<double>(kNumSectors, -5.0), std::nullopt, o, &modes);
  EXPECT_TRUE(modes.empty());  // a flat curve has no mode
}

TEST(BearingRefinementTest, ModesOfASymmetricRoomHaveEqualWeights) {
  const BearingRefinementOptions o;
  // Two equal peaks 180 degrees apart and a third one 100 nats lower (weight ~ exp(-10)).
  std::vector<double> curve(kNumSectors);
  for (int d = 0; d < kNumSectors; ++d) {
    curve[d] = -std::min({400.0 * SectorDistance(d, 10.3), 400.0 * SectorDistance(d, 50.3),
                          100.0 + 400.0 * SectorDistance(d, 70.0)});
  }
  std::vector<BearingMode> modes;
  BearingModes(curve, std::nullopt, o, &modes);
  ASSERT_EQ(modes.size(), 2u);  // the third is below min_mode_weight
  EXPECT_NEAR(modes[0].weight, 0.5, 1e-6);
  EXPECT_NEAR(modes[1].weight, 0.5, 1e-6);
  double a = modes[0].rotation_rad / kDeg, b = modes[1].rotation_rad / kDeg;
  if (a < b) std::swap(a, b);
  EXPECT_NEAR(a, WrapDeg(10.3 * kSectorWidthDeg), 1e-6);  //  46.35
  EXPECT_NEAR(b, WrapDeg(50.3 * kSectorWidthDeg), 1e-6);  // -133.65
  EXPECT_NEAR(WrapRad(3 * std::numbers::pi), std::numbers::pi, 1e-12);
  EXPECT_NEAR(WrapRad(-std::numbers::pi), std::numbers::pi, 1e-12);
}

// HasBearingModes says whether BearingModes finds a mode, on curves with one or many peaks,
// plateaus (at either end of the array too), flat, constant-but-one, non-finite and short ones.
TEST(BearingRefinementTest, HasBearingModesSaysWhetherBearingModesFindsOne) {
  std::vector<std::vector<double>> curves;
  curves.push_back(SampledCurve(12.3, [](double d) { return -d * d; }));
  curves.push_back(std::vector<double>(kNumSectors, -1.0));  // flat
  std::vector<double> c(kNumSectors, -1.0);
  c[0] = 0.0;  // a peak at the first sample
  curves.push_back(c);
  c.assign(kNumSectors, -1.0);
  c[kNumSectors - 1] = 0.0;  // at the last
  curves.push_back(c);
  c.assign(kNumSectors, 0.0);
  c[5] = -1.0;  // one dip: the plateau's end is a maximum
  curves.push_back(c);
  for (int k = 0; k < kNumSectors; ++k) c[k] = std::sin(0.7 * k) + 0.01 * k;  // many peaks
  curves.push_back(c);
  for (int k = 0; k < kNumSectors; ++k) c[k] = k;  // rising: the wrap makes the last a peak
  curves.push_back(c);
  c[3] = std::numeric_limits<double>::quiet_NaN();
  curves.push_back(c);
  curves.push_back(std::vector<double>(10, 0.0));  // wrong length
  int with_modes = 0;
  std::vector<BearingMode> modes;
  for (size_t i = 0; i < curves.size(); ++i) {
    BearingModes(curves[i], std::nullopt, BearingRefinementOptions{}, &modes);
    EXPECT_EQ(HasBearingModes(curves[i]), !modes.empty()) << "curve " << i;
    with_modes += modes.empty() ? 0 : 1;
  }
  EXPECT_EQ(with_modes, 6);
}

TEST(BearingRefinementTest, OptionsNameTheBadField) {
  BearingRefinementOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.temperature = 0.0;
  EXPECT_NE(o.Validate().find("bearing.temperature"), std::string::npos);
  o = {};
  o.max_sigma_deg = 0.1;
  EXPECT_NE(o.Validate().find("bearing.max_sigma_deg"), std::string::npos);
  o = {};
  o.snr_reference = 1.0;
  EXPECT_NE(o.Validate().find("bearing.snr_reference"), std::string::npos);
  o = {};
  o.max_modes = 0;
  EXPECT_NE(o.Validate().find("bearing.max_modes"), std::string::npos);
}

// The synthetic panorama: views rotated by a non-integer number of sectors.

using testing::LearnSmall;
using testing::ViewSmall;

TEST(BearingRefinementSceneTest, NonIntegerRotationsAreEstimatedBetterThanByWholeSectors) {
  const testing::SyntheticPanorama scene(42);
  const AlignmentOptions align;
  const MatchModel match(LearnSmall(scene), align);
  for (PeakFit fit : {PeakFit::kParabola, PeakFit::kEquiangular}) {
    const BearingRefinementOptions o = WithFit(fit);
    double sq_int = 0, sq_refined = 0, max_refined = 0, sq_over_var = 0;
    int n = 0;
    for (double truth : {10.5, 47.0, 101.8, 200.9, 303.1, 333.3}) {
      for (double pan : {-30.0, 0.0, 30.0}) {
        const AlignmentResult a = Align(ViewSmall(scene, truth, pan), match, align, false);
        const RefinedBearing r = RefineBearing(a, o);
        ASSERT_TRUE(r.valid);
        const double e_int = WrapDeg(a.rotation_deg - truth);
        const double e_ref = WrapDeg(r.rotation_deg - truth);
        sq_int += e_int * e_int;
        sq_refined += e_ref * e_ref;
        sq_over_var += (e_ref / r.sigma_deg) * (e_ref / r.sigma_deg);
        max_refined = std::max(max_refined, std::abs(e_ref));
        ++n;
      }
    }
    const double rms_int = std::sqrt(sq_int / n), rms_ref = std::sqrt(sq_refined / n);
    const std::string summary = (fit == PeakFit::kParabola ? "parabola" : "equiangular") +
                                std::string(": rms integer ") + std::to_string(rms_int) +
                                ", refined " + std::to_string(rms_ref) + ", max refined " +
                                std::to_string(max_refined) + ", rms error/sigma " +
                                std::to_string(std::sqrt(sq_over_var / n));
    std::cout << summary << "\n";
    SCOPED_TRACE(summary);
    EXPECT_LT(rms_ref, 0.6 * rms_int);
    EXPECT_LT(max_refined, 1.5);
    // The sigma is of the right order: errors are neither far above nor far below it.
    EXPECT_LT(std::sqrt(sq_over_var / n), 2.0);
    EXPECT_GT(std::sqrt(sq_over_var / n), 0.1);
  }
}

}  // namespace
}  // namespace panoloc::core
