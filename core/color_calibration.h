#ifndef PANOLOC_CORE_COLOR_CALIBRATION_H_
#define PANOLOC_CORE_COLOR_CALIBRATION_H_

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "core/image.h"

namespace panoloc::core {

// Options for the colour clustering (paper section 2: EM on a Gaussian mixture, 10 classes).
struct ColorClusteringOptions {
  int num_classes = 10;
  int max_iterations = 100;
  double tolerance = 1e-5;        // stop when the mean log-likelihood per sample changes less
                                  // (the floor makes EM not strictly monotone)
  double covariance_floor = 4.0;  // added to each covariance diagonal (8-bit units squared)
  int max_samples = 20000;        // pixels used; more are subsampled deterministically
  uint32_t seed = 1;              // k-means++ seeding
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
  int iterations = 0;                // EM steps (M steps) performed
  int reseeds = 0;                   // times an empty or collapsed component was re-seeded
  // Index of the class with the highest posterior (weight * density) for `x`; the lowest index
  // wins a tie. Classes of weight 0 or with an unusable covariance are skipped; -1 when none is
  // left.
  int Classify(const Eigen::Vector3d& x) const;
};

// Fits a Gaussian mixture with full covariances by EM. Samples are (Y, Cb, Cr). Seeding by
// k-means++ (deterministic for a given options.seed). A component that becomes empty or
// collapses is re-seeded at the sample worst explained by the mixture; a component that keeps
// collapsing (more than 3 times) is dropped and returned with weight 0.
// Precondition: samples.size() >= options.num_classes and every sample finite (checked; throws
// std::invalid_argument, as for invalid options).
GaussianMixture FitGaussianMixture(const std::vector<Eigen::Vector3d>& samples,
                                   const ColorClusteringOptions& options);

// Collects pixels from frames for clustering: every `stride`-th pixel of each frame, in row-major
// order starting with the first. Throws std::invalid_argument when stride < 1 or the image's
// data size does not match its width and height.
void AppendPixelSamples(const YCbCrImage& image, int stride, std::vector<Eigen::Vector3d>* out);

// Maps every YCbCr colour to a class. 6 bits per channel by default (64^3 = 262144 entries);
// each cell holds the class of the Gaussian with the highest posterior at the cell's centre.
class ColorTable {
 public:
  static constexpr int kDefaultBits = 6;
  ColorTable() = default;
  // Classes of weight 0 never win. Throws std::invalid_argument when bits_per_channel is not in
  // [1, 8], the mixture has no class of positive weight or more than 255 classes, or a class has
  // a non-finite mean or a covariance that is not symmetric positive definite.
  ColorTable(const GaussianMixture& mixture, int bits_per_channel = kDefaultBits);
  // Builds from a raw table (e.g. read from storage). Throws std::invalid_argument when the
  // size does not match the bits or a class index is out of range.
  ColorTable(int bits_per_channel, int num_classes, std::vector<uint8_t> table);

  uint8_t Classify(uint8_t y, uint8_t cb, uint8_t cr) const {
    const int s = 8 - bits_;
    return table_[((y >> s) << (2 * bits_)) | ((cb >> s) << bits_) | (cr >> s)];
  }
  uint8_t Classify(YCbCr c) const { return Classify(c.y, c.cb, c.cr); }
  // Segments a whole frame into class indices (row-major). Throws std::invalid_argument when the
  // image's data size does not match its width and height, std::logic_error on an empty table.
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
// Percentiles are by nearest rank over a 256-bin histogram of the N pixels: the p-th is the
// smallest Y whose cumulative count reaches ceil(p / 100 * N).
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

// Throws std::invalid_argument for invalid options or an image that is empty or inconsistent.
ExposureScore ScoreExposure(const YCbCrImage& image, const AutoShutterOptions& options);

// Index of the best frame (the first one on a tie); `frames` holds one frame per candidate setting
// (non-empty; throws std::invalid_argument otherwise). `scores`, when given, receives every frame's
// score.
int ChooseExposure(const std::vector<YCbCrImage>& frames, const AutoShutterOptions& options,
                   std::vector<ExposureScore>* scores = nullptr);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_COLOR_CALIBRATION_H_
