#ifndef PANOLOC_CORE_COLOR_CALIBRATION_H_
#define PANOLOC_CORE_COLOR_CALIBRATION_H_

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/image.h"

namespace panoloc::core {

// Options for the colour clustering (paper section 2: EM on a Gaussian mixture, 10 classes).
struct ColorClusteringOptions {
  int num_classes = 10;
  int max_iterations = 100;
  double tolerance = 1e-5;          // stop when the mean log-likelihood per sample improves less
  double covariance_floor = 4.0;    // added to each covariance diagonal (8-bit units squared)
  int max_samples = 20000;          // pixels used; more are subsampled deterministically
  uint32_t seed = 1;                // k-means++ seeding
  std::string Validate() const;
};

// One Gaussian component over (Y, Cb, Cr).
struct ColorClass {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  double weight = 0.0;
};

struct GaussianMixture {
  std::vector<ColorClass> classes;
  double mean_log_likelihood = 0.0;  // per sample, at the end of EM
  int iterations = 0;
  // Index of the class with the highest posterior for `x`.
  int Classify(const Eigen::Vector3d& x) const;
};

// Fits a Gaussian mixture with full covariances by EM. Samples are (Y, Cb, Cr). Seeding by
// k-means++ (deterministic for a given options.seed). A component that becomes empty or
// collapses is re-seeded at the sample worst explained by the mixture.
// Precondition: samples.size() >= options.num_classes (checked; throws std::invalid_argument).
GaussianMixture FitGaussianMixture(const std::vector<Eigen::Vector3d>& samples,
                                   const ColorClusteringOptions& options);

// Collects pixels from frames for clustering: every `stride`-th pixel of each frame.
void AppendPixelSamples(const YCbCrImage& image, int stride, std::vector<Eigen::Vector3d>* out);

// Maps every YCbCr colour to a class. 6 bits per channel by default (64^3 = 262144 entries);
// each cell holds the class of the Gaussian with the highest posterior at the cell's centre.
class ColorTable {
 public:
  static constexpr int kDefaultBits = 6;
  ColorTable() = default;
  ColorTable(const GaussianMixture& mixture, int bits_per_channel = kDefaultBits);
  // Builds from a raw table (e.g. read from storage). Throws std::invalid_argument when the
  // size does not match the bits or a class index is out of range.
  ColorTable(int bits_per_channel, int num_classes, std::vector<uint8_t> table);

  uint8_t Classify(uint8_t y, uint8_t cb, uint8_t cr) const {
    const int s = 8 - bits_;
    return table_[((y >> s) << (2 * bits_)) | ((cb >> s) << bits_) | (cr >> s)];
  }
  uint8_t Classify(YCbCr c) const { return Classify(c.y, c.cb, c.cr); }
  // Segments a whole frame into class indices (row-major).
  std::vector<uint8_t> Segment(const YCbCrImage& image) const;

  int bits_per_channel() const { return bits_; }
  int num_classes() const { return num_classes_; }
  const std::vector<uint8_t>& table() const { return table_; }
  bool empty() const { return table_.empty(); }

 private:
  int bits_ = kDefaultBits;
  int num_classes_ = 0;
  std::vector<uint8_t> table_;
};

// Auto-shutter (paper section 2, calibration). Criterion: for each candidate camera setting we
// compute the spread of brightness as the 5th..95th percentile range of Y, and the fraction of
// clipped pixels (Y <= clip_low or Y >= clip_high). Settings with more than max_clipped_fraction
// clipped are penalised in proportion; the chosen setting maximises
// spread * (1 - clip_penalty * max(0, clipped - max_clipped_fraction)).
struct AutoShutterOptions {
  int clip_low = 5;
  int clip_high = 250;
  double max_clipped_fraction = 0.01;
  double clip_penalty = 10.0;
  std::string Validate() const;
};

struct ExposureScore {
  double spread = 0.0;            // Y percentile range, 8-bit units
  double clipped_fraction = 0.0;  // [0, 1]
  double score = 0.0;
};

ExposureScore ScoreExposure(const YCbCrImage& image, const AutoShutterOptions& options);

// Index of the best frame; `frames` holds one frame per candidate setting (non-empty).
int ChooseExposure(const std::vector<YCbCrImage>& frames, const AutoShutterOptions& options,
                   std::vector<ExposureScore>* scores = nullptr);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_COLOR_CALIBRATION_H_
