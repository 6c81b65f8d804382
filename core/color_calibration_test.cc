#include "core/color_calibration.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/image.h"
#include "core/internal/color_segment.h"

namespace panoloc::core {
namespace {

// Seeded randomness that does not depend on the standard library's distributions.
class Rng {
 public:
  explicit Rng(uint32_t seed) : engine_(seed) {}
  double Uniform() { return (static_cast<double>(engine_()) + 0.5) * (1.0 / 4294967296.0); }
  double Normal() {  // Box-Muller
    const double u = Uniform();
    const double v = Uniform();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v);
  }
  Eigen::Vector3d Normal3() { return {Normal(), Normal(), Normal()}; }

 private:
  std::mt19937 engine_;
};

struct TrueCluster {
  Eigen::Vector3d mean;
  Eigen::Matrix3d factor;  // covariance = factor * factor^T
  int count;
  Eigen::Matrix3d Covariance() const { return factor * factor.transpose(); }
};

Eigen::Matrix3d Lower(double a, double b, double c, double d, double e, double f) {
  Eigen::Matrix3d m;
  m << a, 0, 0, b, c, 0, d, e, f;
  return m;
}

// Four well separated clusters (means >= 80 apart, standard deviations <= 10) with weights
// 0.1, 0.2, 0.3, 0.4 of 20000 samples.
std::vector<TrueCluster> FourClusters() {
  return {{{60, 100, 150}, Lower(6, 0, 4, 0, 0, 5), 2000},
          {{200, 90, 110}, Lower(8, 3, 5, -2, 1, 4), 4000},
          {{130, 180, 70}, Lower(5, -2, 6, 1, 2, 7), 6000},
          {{100, 60, 200}, Lower(7, 0, 3, 0, 0, 3), 8000}};
}

// Samples cluster by cluster; `repeat` copies of each sample are made in a row.
std::vector<Eigen::Vector3d> Draw(const std::vector<TrueCluster>& clusters, uint32_t seed,
                                  int repeat = 1) {
  Rng rng(seed);
  std::vector<Eigen::Vector3d> out;
  for (const TrueCluster& c : clusters) {
    for (int i = 0; i < c.count; ++i) {
      const Eigen::Vector3d x = c.mean + c.factor * rng.Normal3();
      for (int r = 0; r < repeat; ++r) out.push_back(x);
    }
  }
  return out;
}

// Index of the fitted class nearest to `mean`.
int NearestClass(const GaussianMixture& mixture, const Eigen::Vector3d& mean) {
  int best = 0;
  for (int j = 1; j < static_cast<int>(mixture.classes.size()); ++j) {
    if ((mixture.classes[j].mean - mean).norm() < (mixture.classes[best].mean - mean).norm()) {
      best = j;
    }
  }
  return best;
}

void ExpectRecovers(const GaussianMixture& mixture, const std::vector<TrueCluster>& clusters,
                    double floor) {
  ASSERT_EQ(mixture.classes.size(), clusters.size());
  int total = 0;
  for (const TrueCluster& c : clusters) total += c.count;
  std::set<int> matched;
  for (const TrueCluster& c : clusters) {
    const int j = NearestClass(mixture, c.mean);
    matched.insert(j);
    const ColorClass& fitted = mixture.classes[j];
    EXPECT_LT((fitted.mean - c.mean).norm(), 1.0) << "cluster at " << c.mean.transpose();
    EXPECT_NEAR(fitted.weight, static_cast<double>(c.count) / total, 0.005);
    // EM adds the floor to the diagonal of the sample covariance.
    const Eigen::Matrix3d expected = c.Covariance() + floor * Eigen::Matrix3d::Identity();
    EXPECT_LT((fitted.covariance - expected).norm() / expected.norm(), 0.1)
        << "fitted\n"
        << fitted.covariance << "\nexpected\n"
        << expected;
  }
  EXPECT_EQ(matched.size(), clusters.size()) << "two true clusters matched the same class";
}

std::string ErrorOf(const auto& callable) {
  try {
    callable();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no std::invalid_argument thrown)";
}

// ---------------------------------------------------------------------------------------------
// Colour conversion.

TEST(ImageTest, ConvertsKnownColoursToFullRangeYCbCr) {
  EXPECT_EQ(RgbToYCbCr(255, 255, 255), (YCbCr{255, 128, 128}));
  EXPECT_EQ(RgbToYCbCr(0, 0, 0), (YCbCr{0, 128, 128}));
  EXPECT_EQ(RgbToYCbCr(128, 128, 128), (YCbCr{128, 128, 128}));
  // Y = 0.299 R + 0.587 G + 0.114 B; Cb = 128 + 0.5 B - ...; Cr = 128 + 0.5 R - ...; Cr of pure
  // red (255.5) and Cb of pure blue (255.5) are clamped.
  EXPECT_EQ(RgbToYCbCr(255, 0, 0), (YCbCr{76, 85, 255}));
  EXPECT_EQ(RgbToYCbCr(0, 255, 0), (YCbCr{150, 44, 21}));
  EXPECT_EQ(RgbToYCbCr(0, 0, 255), (YCbCr{29, 255, 107}));
}

TEST(ImageTest, ConvertsKnownYCbCrBackToRgb) {
  uint8_t r, g, b;
  YCbCrToRgb({255, 128, 128}, &r, &g, &b);
  EXPECT_EQ((std::vector<int>{r, g, b}), (std::vector<int>{255, 255, 255}));
  YCbCrToRgb({0, 128, 128}, &r, &g, &b);
  EXPECT_EQ((std::vector<int>{r, g, b}), (std::vector<int>{0, 0, 0}));
  // Out-of-gamut YCbCr is clamped: Y 0 with Cr 255 would need negative green and blue.
  YCbCrToRgb({0, 128, 255}, &r, &g, &b);
  EXPECT_EQ((std::vector<int>{r, g, b}), (std::vector<int>{178, 0, 0}));
}

TEST(ImageTest, RoundTripsRgbWithinOneUnit) {
  int worst = 0;
  for (int r = 0; r < 256; r += 3) {
    for (int g = 0; g < 256; g += 3) {
      for (int b = 0; b < 256; b += 3) {
        uint8_t r2, g2, b2;
        YCbCrToRgb(RgbToYCbCr(r, g, b), &r2, &g2, &b2);
        worst = std::max({worst, std::abs(r2 - r), std::abs(g2 - g), std::abs(b2 - b)});
      }
    }
  }
  EXPECT_LE(worst, 1);
}

// ---------------------------------------------------------------------------------------------
// Options.

TEST(ColorClusteringOptionsTest, DefaultsAreValid) {
  EXPECT_EQ(ColorClusteringOptions{}.Validate(), "");
  EXPECT_EQ(ColorClusteringOptions{}.num_classes, 10);  // the paper's value
}

TEST(ColorClusteringOptionsTest, ValidateNamesTheBadField) {
  ColorClusteringOptions o;
  o.num_classes = 0;
  EXPECT_EQ(o.Validate(), "num_classes must be in [1, 255], got 0");
  o = {};
  o.num_classes = 256;
  EXPECT_NE(o.Validate().find("num_classes"), std::string::npos);
  o = {};
  o.max_iterations = 0;
  EXPECT_NE(o.Validate().find("max_iterations"), std::string::npos);
  o = {};
  o.tolerance = -1.0;
  EXPECT_NE(o.Validate().find("tolerance"), std::string::npos);
  o = {};
  o.tolerance = std::nan("");
  EXPECT_NE(o.Validate().find("tolerance"), std::string::npos);
  o = {};
  o.covariance_floor = 0.0;
  EXPECT_NE(o.Validate().find("covariance_floor"), std::string::npos);
  o = {};
  o.max_samples = 5;
  EXPECT_NE(o.Validate().find("max_samples"), std::string::npos);
}

TEST(ColorClusteringOptionsTest, FitRejectsInvalidOptionsAndTooFewSamples) {
  const std::vector<Eigen::Vector3d> samples(20, Eigen::Vector3d(1, 2, 3));
  ColorClusteringOptions o;
  o.covariance_floor = -1.0;
  EXPECT_NE(ErrorOf([&] { FitGaussianMixture(samples, o); }).find("covariance_floor"),
            std::string::npos);
  o = {};
  const std::vector<Eigen::Vector3d> few(9, Eigen::Vector3d(1, 2, 3));
  EXPECT_NE(ErrorOf([&] { FitGaussianMixture(few, o); }).find("num_classes"), std::string::npos);
  EXPECT_THROW(FitGaussianMixture({}, o), std::invalid_argument);
  std::vector<Eigen::Vector3d> with_nan = samples;
  with_nan[3].y() = std::nan("");
  EXPECT_THROW(FitGaussianMixture(with_nan, o), std::invalid_argument);
}

TEST(AutoShutterOptionsTest, ValidateNamesTheBadField) {
  EXPECT_EQ(AutoShutterOptions{}.Validate(), "");
  AutoShutterOptions o;
  o.clip_low = -1;
  EXPECT_NE(o.Validate().find("clip_low"), std::string::npos);
  o = {};
  o.clip_high = 300;
  EXPECT_NE(o.Validate().find("clip_high"), std::string::npos);
  o = {};
  o.clip_low = 200;
  o.clip_high = 100;
  EXPECT_NE(o.Validate().find("clip_low"), std::string::npos);
  o = {};
  o.max_clipped_fraction = 1.5;
  EXPECT_NE(o.Validate().find("max_clipped_fraction"), std::string::npos);
  o = {};
  o.clip_penalty = -2.0;
  EXPECT_NE(o.Validate().find("clip_penalty"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// EM.

TEST(FitGaussianMixtureTest, RecoversMeansWeightsAndCovariancesOfFourSeparatedGaussians) {
  const std::vector<TrueCluster> clusters = FourClusters();
  ColorClusteringOptions options;
  options.num_classes = 4;
  const GaussianMixture mixture = FitGaussianMixture(Draw(clusters, 7), options);
  ExpectRecovers(mixture, clusters, options.covariance_floor);
  EXPECT_GT(mixture.iterations, 0);
  EXPECT_LE(mixture.iterations, options.max_iterations);
  // Per-sample log-likelihood of the generating mixture: -H ~ -(3/2) log(2 pi e) - log|L| ~ -9.
  EXPECT_GT(mixture.mean_log_likelihood, -12.0);
  EXPECT_LT(mixture.mean_log_likelihood, -6.0);
}

TEST(FitGaussianMixtureTest, SameSeedGivesIdenticalMixture) {
  const std::vector<Eigen::Vector3d> samples = Draw(FourClusters(), 11);
  ColorClusteringOptions options;
  options.num_classes = 6;  // more classes than clusters, so seeding matters
  options.seed = 42;
  const GaussianMixture a = FitGaussianMixture(samples, options);
  const GaussianMixture b = FitGaussianMixture(samples, options);
  ASSERT_EQ(a.classes.size(), b.classes.size());
  for (size_t j = 0; j < a.classes.size(); ++j) {
    EXPECT_EQ(a.classes[j].mean, b.classes[j].mean);
    EXPECT_EQ(a.classes[j].covariance, b.classes[j].covariance);
    EXPECT_EQ(a.classes[j].weight, b.classes[j].weight);
  }
  EXPECT_EQ(a.mean_log_likelihood, b.mean_log_likelihood);
  EXPECT_EQ(a.iterations, b.iterations);
}

TEST(FitGaussianMixtureTest, DifferentSeedsFindTheSameSeparatedClusters) {
  const std::vector<TrueCluster> clusters = FourClusters();
  const std::vector<Eigen::Vector3d> samples = Draw(clusters, 13);
  ColorClusteringOptions options;
  options.num_classes = 4;
  for (uint32_t seed : {1u, 2u, 3u, 99u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    options.seed = seed;
    ExpectRecovers(FitGaussianMixture(samples, options), clusters, options.covariance_floor);
  }
}

TEST(FitGaussianMixtureTest, SubsamplesEvenlyToMaxSamples) {
  // Every sample appears three times in a row, so the even subsample of 60000 down to 20000 is
  // exactly the 20000 distinct samples.
  const std::vector<TrueCluster> clusters = FourClusters();
  const std::vector<Eigen::Vector3d> tripled = Draw(clusters, 17, 3);
  const std::vector<Eigen::Vector3d> single = Draw(clusters, 17, 1);
  ASSERT_EQ(tripled.size(), 60000u);
  ColorClusteringOptions options;
  options.num_classes = 4;
  options.max_samples = 20000;
  const GaussianMixture from_tripled = FitGaussianMixture(tripled, options);
  const GaussianMixture from_single = FitGaussianMixture(single, options);
  ExpectRecovers(from_tripled, clusters, options.covariance_floor);
  for (size_t j = 0; j < from_single.classes.size(); ++j) {
    EXPECT_EQ(from_tripled.classes[j].mean, from_single.classes[j].mean);
    EXPECT_EQ(from_tripled.classes[j].weight, from_single.classes[j].weight);
  }
}

bool AllFinite(const GaussianMixture& m) {
  if (!std::isfinite(m.mean_log_likelihood)) return false;
  for (const ColorClass& c : m.classes) {
    if (!c.mean.allFinite() || !c.covariance.allFinite() || !std::isfinite(c.weight)) return false;
  }
  return true;
}

double WeightSum(const GaussianMixture& m) {
  double sum = 0.0;
  for (const ColorClass& c : m.classes) sum += c.weight;
  return sum;
}

// Three colours on cell centres of a 6-bit table (multiples of 4, plus 2).
const std::vector<Eigen::Vector3d> kThreeColours = {{34, 130, 198}, {150, 66, 110}, {226, 170, 38}};

// Checks that every sample of colour i gets one class, different for each colour, and that the
// table built from the mixture agrees.
void ExpectConsistentClasses(const GaussianMixture& mixture,
                             const std::vector<std::vector<Eigen::Vector3d>>& by_colour) {
  const ColorTable table(mixture);
  std::set<int> seen;
  for (size_t i = 0; i < by_colour.size(); ++i) {
    const int expected = mixture.Classify(kThreeColours[i]);
    ASSERT_GE(expected, 0);
    seen.insert(expected);
    for (const Eigen::Vector3d& x : by_colour[i]) ASSERT_EQ(mixture.Classify(x), expected);
    const Eigen::Vector3d& c = kThreeColours[i];
    EXPECT_EQ(table.Classify(static_cast<uint8_t>(c[0]), static_cast<uint8_t>(c[1]),
                             static_cast<uint8_t>(c[2])),
              expected);
  }
  EXPECT_EQ(seen.size(), by_colour.size());
}

TEST(FitGaussianMixtureTest, TenClassesOnThreeNoisyColoursStayFiniteAndConsistent) {
  Rng rng(5);
  std::vector<std::vector<Eigen::Vector3d>> by_colour(3);
  std::vector<Eigen::Vector3d> samples;
  for (int n = 0; n < 3000; ++n) {
    for (int i = 0; i < 3; ++i) {
      by_colour[i].push_back(kThreeColours[i] + 0.2 * rng.Normal3());
      samples.push_back(by_colour[i].back());
    }
  }
  const GaussianMixture mixture = FitGaussianMixture(samples, ColorClusteringOptions{});
  ASSERT_EQ(mixture.classes.size(), 10u);
  EXPECT_TRUE(AllFinite(mixture));
  EXPECT_NEAR(WeightSum(mixture), 1.0, 1e-9);
  ExpectConsistentClasses(mixture, by_colour);
}

TEST(FitGaussianMixtureTest, ReseedsEmptyComponentsOnExactlyRepeatedColours) {
  // Three exact colours and ten classes: k-means++ must duplicate centres, which leaves empty
  // clusters that EM re-seeds.
  std::vector<std::vector<Eigen::Vector3d>> by_colour(3);
  std::vector<Eigen::Vector3d> samples;
  for (int n = 0; n < 1000; ++n) {
    for (int i = 0; i < 3; ++i) {
      by_colour[i].push_back(kThreeColours[i]);
      samples.push_back(kThreeColours[i]);
    }
  }
  const GaussianMixture mixture = FitGaussianMixture(samples, ColorClusteringOptions{});
  ASSERT_EQ(mixture.classes.size(), 10u);
  EXPECT_GT(mixture.reseeds, 0);
  EXPECT_TRUE(AllFinite(mixture));
  EXPECT_NEAR(WeightSum(mixture), 1.0, 1e-9);
  for (const ColorClass& c : mixture.classes) EXPECT_GE(c.weight, 0.0);
  ExpectConsistentClasses(mixture, by_colour);
}

TEST(FitGaussianMixtureTest, ClassifyPicksHighestPosteriorIncludingWeights) {
  GaussianMixture m;
  m.classes.resize(2);
  m.classes[0].mean = {100, 128, 128};
  m.classes[1].mean = {120, 128, 128};
  m.classes[0].covariance = m.classes[1].covariance = 25.0 * Eigen::Matrix3d::Identity();
  m.classes[0].weight = m.classes[1].weight = 0.5;
  EXPECT_EQ(m.Classify({109, 128, 128}), 0);
  EXPECT_EQ(m.Classify({111, 128, 128}), 1);
  EXPECT_EQ(m.Classify({110, 128, 128}), 0);  // tie: lowest index
  // With weights 0.9 / 0.1 the boundary moves to y = 110 + (25 / 20) log 9 = 112.75.
  m.classes[0].weight = 0.9;
  m.classes[1].weight = 0.1;
  EXPECT_EQ(m.Classify({112.7, 128, 128}), 0);
  EXPECT_EQ(m.Classify({112.8, 128, 128}), 1);
  m.classes[1].weight = 0.0;  // never wins
  EXPECT_EQ(m.Classify({200, 128, 128}), 0);
}

// ---------------------------------------------------------------------------------------------
// Colour table.

double CellCentre(int c, int bits) { return (c << (8 - bits)) + (1 << (8 - bits)) / 2; }

// Segment's per-channel tables give what Classify gives, pixel by pixel, at every table
// resolution and for image sizes that are not a multiple of four pixels.
TEST(ColorTableTest, SegmentClassifiesEveryPixelAsClassify) {
  std::mt19937 rng(7);
  for (int bits = 1; bits <= 8; ++bits) {
    std::vector<uint8_t> cells(size_t{1} << (3 * bits));
    for (auto& c : cells) c = static_cast<uint8_t>(rng() % 10);
    const ColorTable table(bits, 10, cells);
    for (const auto& [w, h] : {std::pair{7, 3}, std::pair{416, 320}}) {
      YCbCrImage image(w, h);
      for (auto& v : image.data) v = static_cast<uint8_t>(rng());
      const std::vector<uint8_t> classes = table.Segment(image);
      ASSERT_EQ(classes.size(), static_cast<size_t>(w) * h);
      for (size_t i = 0; i < classes.size(); ++i) {
        const uint8_t* p = &image.data[3 * i];
        ASSERT_EQ(classes[i], table.Classify(p[0], p[1], p[2])) << bits << " bits, pixel " << i;
      }
    }
  }
}

// Each of Segment's pixel loops (the scalar one everywhere, the SIMD one where the CPU has it)
// gives what Classify gives, at every table resolution, for pixel counts around the SIMD
// group of 16, with extreme channel values, reading a buffer that ends with the last pixel.
TEST(ColorTableTest, EverySegmentPathClassifiesEveryPixelAsClassify) {
  std::mt19937 rng(11);
  int simd_runs = 0;
  for (int bits = 1; bits <= 8; ++bits) {
    std::vector<uint8_t> cells(size_t{1} << (3 * bits));
    for (auto& c : cells) c = static_cast<uint8_t>(rng() % 10);
    const ColorTable table(bits, 10, cells);
    const internal::ChannelIndex index(bits);
    for (size_t n : {size_t{0}, size_t{1}, size_t{15}, size_t{16}, size_t{17}, size_t{18},
                     size_t{33}, size_t{2048}, size_t{2053}}) {
      std::vector<uint8_t> ycbcr(3 * n);  // exactly the pixels: no slack after the last one
      for (size_t i = 0; i < ycbcr.size(); ++i) {
        ycbcr[i] = i % 7 == 0 ? 255 : i % 11 == 0 ? 0 : static_cast<uint8_t>(rng());
      }
      std::vector<uint8_t> expected(n);
      for (size_t i = 0; i < n; ++i) {
        expected[i] = table.Classify(ycbcr[3 * i], ycbcr[3 * i + 1], ycbcr[3 * i + 2]);
      }
      std::vector<uint8_t> scalar(n, 255);
      internal::SegmentPixelsScalar(ycbcr.data(), n, index, table.table().data(), scalar.data());
      EXPECT_EQ(scalar, expected) << bits << " bits, " << n << " pixels";
      if (internal::HasSimdSegment(bits)) {
        std::vector<uint8_t> simd(n, 255);
        internal::SegmentPixelsSimd(ycbcr.data(), n, ycbcr.data() + ycbcr.size(), bits,
                                    table.table().data(), simd.data());
        EXPECT_EQ(simd, expected) << bits << " bits, " << n << " pixels";
        ++simd_runs;
      }
    }
  }
  // Tables of more than 6 bits per channel always take the scalar loop.
  EXPECT_FALSE(internal::HasSimdSegment(7));
  EXPECT_FALSE(internal::HasSimdSegment(8));
  if (simd_runs == 0) GTEST_SKIP() << "this CPU has no SIMD segmentation (SSSE3)";
}

TEST(ColorTableTest, EveryCellMapsToNearestMeanForEqualIsotropicClasses) {
  // Equal weights and equal isotropic covariances: the highest posterior is the nearest mean.
  Rng rng(3);
  GaussianMixture m;
  for (int j = 0; j < 10; ++j) {
    ColorClass c;
    c.mean = {255 * rng.Uniform(), 255 * rng.Uniform(), 255 * rng.Uniform()};
    c.covariance = 100.0 * Eigen::Matrix3d::Identity();
    c.weight = 0.1;
    m.classes.push_back(c);
  }
  const ColorTable table(m);
  ASSERT_EQ(table.bits_per_channel(), 6);
  ASSERT_EQ(table.num_classes(), 10);
  ASSERT_EQ(table.table().size(), 262144u);
  int checked = 0;
  for (int y = 0; y < 64; ++y) {
    for (int cb = 0; cb < 64; ++cb) {
      for (int cr = 0; cr < 64; ++cr) {
        const Eigen::Vector3d centre(CellCentre(y, 6), CellCentre(cb, 6), CellCentre(cr, 6));
        std::vector<std::pair<double, int>> d;
        for (int j = 0; j < 10; ++j) d.push_back({(centre - m.classes[j].mean).squaredNorm(), j});
        std::sort(d.begin(), d.end());
        if (d[1].first - d[0].first < 1e-6) continue;  // a tie within rounding
        ++checked;
        const uint8_t got = table.table()[(y << 12) | (cb << 6) | cr];
        ASSERT_EQ(got, d[0].second) << "cell " << y << " " << cb << " " << cr;
        // Every colour inside the cell reads the same entry.
        ASSERT_EQ(table.Classify(static_cast<uint8_t>(y * 4), static_cast<uint8_t>(cb * 4 + 3),
                                 static_cast<uint8_t>(cr * 4 + 1)),
                  got);
      }
    }
  }
  EXPECT_GT(checked, 262000);
}

TEST(ColorTableTest, AgreesWithMixtureClassifyForFullCovariancesAndUnequalWeights) {
  Rng rng(8);
  GaussianMixture m;
  double weight_sum = 0.0;
  for (int j = 0; j < 7; ++j) {
    ColorClass c;
    c.mean = {255 * rng.Uniform(), 255 * rng.Uniform(), 255 * rng.Uniform()};
    Eigen::Matrix3d a;
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) a(r, k) = 20.0 * rng.Normal();
    }
    c.covariance = a * a.transpose() + 4.0 * Eigen::Matrix3d::Identity();
    c.weight = 0.2 + rng.Uniform();
    weight_sum += c.weight;
    m.classes.push_back(c);
  }
  for (ColorClass& c : m.classes) c.weight /= weight_sum;
  const int bits = 5;
  const ColorTable table(m, bits);
  ASSERT_EQ(table.table().size(), 32768u);
  std::set<int> used;
  for (int y = 0; y < 32; ++y) {
    for (int cb = 0; cb < 32; ++cb) {
      for (int cr = 0; cr < 32; ++cr) {
        const Eigen::Vector3d centre(CellCentre(y, bits), CellCentre(cb, bits),
                                     CellCentre(cr, bits));
        const int expected = m.Classify(centre);
        ASSERT_EQ(table.table()[(y << 10) | (cb << 5) | cr], expected);
        used.insert(expected);
      }
    }
  }
  EXPECT_GT(used.size(), 3u);
}

TEST(ColorTableTest, RejectsUnusableMixtures) {
  GaussianMixture m;
  EXPECT_THROW(ColorTable{m}, std::invalid_argument);  // no classes
  m.classes.resize(2);
  m.classes[0].weight = 1.0;
  EXPECT_THROW(ColorTable(m, 0), std::invalid_argument);
  EXPECT_THROW(ColorTable(m, 9), std::invalid_argument);
  m.classes[1].weight = 0.5;
  m.classes[1].covariance(2, 2) = -1.0;  // not positive definite
  EXPECT_NE(ErrorOf([&] { ColorTable{m}; }).find("class 1"), std::string::npos);
  m.classes[0].weight = 0.0;
  m.classes[1] = ColorClass{};  // weight 0
  EXPECT_THROW(ColorTable{m}, std::invalid_argument);
}

TEST(ColorTableTest, RawTableConstructorValidates) {
  std::vector<uint8_t> raw(64);  // 2 bits per channel
  for (size_t i = 0; i < raw.size(); ++i) raw[i] = static_cast<uint8_t>(i % 3);
  const ColorTable table(2, 3, raw);
  EXPECT_EQ(table.bits_per_channel(), 2);
  EXPECT_EQ(table.num_classes(), 3);
  // Cell (y, cb, cr) = (1, 2, 3) is entry 16 + 8 + 3 = 27 -> class 0.
  EXPECT_EQ(table.Classify(64, 128, 192), 27 % 3);
  EXPECT_EQ(table.Classify(YCbCr{127, 191, 255}), 27 % 3);

  EXPECT_NE(ErrorOf([&] { ColorTable(2, 3, std::vector<uint8_t>(63)); }).find("entries"),
            std::string::npos);
  EXPECT_THROW(ColorTable(3, 3, raw), std::invalid_argument);  // 3 bits need 512 entries
  std::vector<uint8_t> bad = raw;
  bad[40] = 3;
  EXPECT_NE(ErrorOf([&] { ColorTable(2, 3, bad); }).find("entry 40"), std::string::npos);
  EXPECT_THROW(ColorTable(0, 3, {0}), std::invalid_argument);
  EXPECT_THROW(ColorTable(9, 3, raw), std::invalid_argument);
  EXPECT_THROW(ColorTable(2, 0, raw), std::invalid_argument);
  EXPECT_THROW(ColorTable(2, 256, raw), std::invalid_argument);
}

TEST(ColorTableTest, SegmentsFrameRowMajor) {
  std::vector<uint8_t> raw(512);  // 3 bits: class = the cell's Y index
  for (size_t i = 0; i < raw.size(); ++i) raw[i] = static_cast<uint8_t>(i >> 6);
  const ColorTable table(3, 8, raw);
  YCbCrImage image(4, 2);
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 4; ++x) image.Set(x, y, {static_cast<uint8_t>(32 * (y * 4 + x)), 9, 250});
  }
  EXPECT_EQ(table.Segment(image), (std::vector<uint8_t>{0, 1, 2, 3, 4, 5, 6, 7}));
  image.data.pop_back();
  EXPECT_THROW(table.Segment(image), std::invalid_argument);
  EXPECT_THROW(ColorTable{}.Segment(YCbCrImage(2, 2)), std::logic_error);
}

// ---------------------------------------------------------------------------------------------
// Pixel samples.

TEST(AppendPixelSamplesTest, TakesEveryStrideThPixelAndAppends) {
  YCbCrImage image(4, 3);
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 4; ++x) image.Set(x, y, {static_cast<uint8_t>(y * 4 + x), 1, 2});
  }
  std::vector<Eigen::Vector3d> out = {{-1, -1, -1}};
  AppendPixelSamples(image, 5, &out);  // pixels 0, 5, 10
  ASSERT_EQ(out.size(), 4u);
  EXPECT_EQ(out[1], Eigen::Vector3d(0, 1, 2));
  EXPECT_EQ(out[2], Eigen::Vector3d(5, 1, 2));
  EXPECT_EQ(out[3], Eigen::Vector3d(10, 1, 2));
  AppendPixelSamples(image, 1, &out);
  EXPECT_EQ(out.size(), 16u);
  EXPECT_THROW(AppendPixelSamples(image, 0, &out), std::invalid_argument);
  image.height = 4;  // data no longer matches
  EXPECT_THROW(AppendPixelSamples(image, 1, &out), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Auto-shutter.

// A frame of `columns` x 100 pixels whose column x has brightness y_of_column(x).
YCbCrImage ColumnFrame(int columns, const auto& y_of_column) {
  YCbCrImage image(columns, 100);
  for (int y = 0; y < 100; ++y) {
    for (int x = 0; x < columns; ++x)
      image.Set(x, y, {static_cast<uint8_t>(y_of_column(x)), 128, 128});
  }
  return image;
}

// 200 columns, each brightness on 100 pixels. With 20000 pixels the 5th percentile is the 1000th
// pixel (column 9) and the 95th the 19000th (column 189).
// Y 20..219.
YCbCrImage GoodFrame() {
  return ColumnFrame(200, [](int x) { return 20 + x; });
}
// Y 0..39.
YCbCrImage DarkFrame() {
  return ColumnFrame(200, [](int x) { return x / 5; });
}
// Y 216..255.
YCbCrImage SaturatedFrame() {
  return ColumnFrame(200, [](int x) { return 216 + x / 5; });
}

TEST(ScoreExposureTest, ComputesSpreadClippingAndScoreByConstruction) {
  const AutoShutterOptions options;
  const ExposureScore good = ScoreExposure(GoodFrame(), options);
  EXPECT_EQ(good.spread, 209 - 29);
  EXPECT_EQ(good.clipped_fraction, 0.0);
  EXPECT_EQ(good.score, 180.0);
  // Dark: Y 0..5 clipped = 6 of 40 values = 15%; percentiles at columns 9 and 189 -> Y 1 and 37.
  const ExposureScore dark = ScoreExposure(DarkFrame(), options);
  EXPECT_EQ(dark.spread, 36.0);
  EXPECT_DOUBLE_EQ(dark.clipped_fraction, 0.15);
  EXPECT_NEAR(dark.score, 36.0 * (1.0 - 10.0 * (0.15 - 0.01)), 1e-9);
  // Saturated: Y 250..255 clipped = 15%; Y 217 and 253.
  const ExposureScore saturated = ScoreExposure(SaturatedFrame(), options);
  EXPECT_EQ(saturated.spread, 36.0);
  EXPECT_DOUBLE_EQ(saturated.clipped_fraction, 0.15);
}

TEST(ScoreExposureTest, ToleratesClippingUpToMaxClippedFraction) {
  // 100 columns: the first `clipped_columns` black, the rest Y = 10 + 2x. Percentiles at the
  // 500th and 9500th pixel: columns 4 and 94 -> Y 18 and 198.
  const AutoShutterOptions options;
  const ExposureScore one =
      ScoreExposure(ColumnFrame(100, [](int x) { return x < 1 ? 0 : 10 + 2 * x; }), options);
  EXPECT_DOUBLE_EQ(one.clipped_fraction, 0.01);
  EXPECT_EQ(one.score, 180.0);  // exactly at the limit: no penalty
  const ExposureScore two =
      ScoreExposure(ColumnFrame(100, [](int x) { return x < 2 ? 0 : 10 + 2 * x; }), options);
  EXPECT_DOUBLE_EQ(two.clipped_fraction, 0.02);
  EXPECT_NEAR(two.score, 180.0 * (1.0 - 10.0 * 0.01), 1e-9);
}

TEST(ScoreExposureTest, RejectsEmptyImageAndBadOptions) {
  EXPECT_THROW(ScoreExposure(YCbCrImage{}, AutoShutterOptions{}), std::invalid_argument);
  AutoShutterOptions bad;
  bad.clip_penalty = -1;
  EXPECT_THROW(ScoreExposure(GoodFrame(), bad), std::invalid_argument);
}

TEST(ChooseExposureTest, PicksWidestUnclippedSpreadAmongDarkGoodAndSaturated) {
  const AutoShutterOptions options;
  std::vector<ExposureScore> scores;
  EXPECT_EQ(ChooseExposure({DarkFrame(), GoodFrame(), SaturatedFrame()}, options, &scores), 1);
  ASSERT_EQ(scores.size(), 3u);
  EXPECT_EQ(scores[1].score, 180.0);
  EXPECT_EQ(ChooseExposure({GoodFrame(), DarkFrame(), SaturatedFrame()}, options), 0);
  EXPECT_EQ(ChooseExposure({SaturatedFrame(), DarkFrame(), GoodFrame()}, options), 2);
}

TEST(ChooseExposureTest, PrefersNarrowerUnclippedOverWiderClipped) {
  // Wide: 10% black, 10% white, a ramp between: spread 255 but 20% clipped.
  const YCbCrImage wide =
      ColumnFrame(100, [](int x) { return x < 10 ? 0 : (x >= 90 ? 255 : 10 + 3 * (x - 10)); });
  const YCbCrImage narrow = ColumnFrame(100, [](int x) { return 100 + x; });  // spread 90
  std::vector<ExposureScore> scores;
  EXPECT_EQ(ChooseExposure({wide, narrow}, AutoShutterOptions{}, &scores), 1);
  EXPECT_EQ(scores[0].spread, 255.0);
  EXPECT_EQ(scores[1].spread, 90.0);
}

TEST(ChooseExposureTest, RejectsEmptyFrameList) {
  EXPECT_THROW(ChooseExposure({}, AutoShutterOptions{}), std::invalid_argument);
}

}  // namespace
}  // namespace panoloc::core
