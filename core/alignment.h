#ifndef PANOLOC_CORE_ALIGNMENT_H_
#define PANOLOC_CORE_ALIGNMENT_H_

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "core/panorama_model.h"
#include "core/sector_features.h"

namespace panoloc::core {

// Options of correlation (equation 3) and alignment (equations 4 and 5).
//
// Correlation floor: equation (3) multiplies P_learned over the 100 colour pairs. We sum
// logarithms instead, and a probability below log_floor_probability counts as that floor, so a
// bin never seen while learning costs log(1e-3) instead of zeroing the product.
// Per-sector correlation: we report corr = exp(log_corr / 100), the geometric mean over the 100
// pairs, in (floor, 1]; SNR (equation 5) is the ratio of these summed along the two paths.
struct AlignmentOptions {
  double log_floor_probability = 1e-3;
  // The noise path is the best diagonal whose offset differs from the best one by at least
  // this many sectors (circularly).
  int noise_min_separation_sectors = 10;
  std::string Validate() const;
};

// A learned model prepared for fast matching: log P_learned with the floor applied, as floats,
// laid out [sector][pair][bin].
class MatchModel {
 public:
  MatchModel() = default;
  MatchModel(const PanoramaModel& model, const AlignmentOptions& options);
  // log Corr between an observed signature and learned sector `sector` (equation 3, as a sum).
  float LogCorrelation(const SectorSignature& sig, int sector) const;
  // The same for all 80 learned sectors at once; `out` has room for kNumSectors floats.
  void LogCorrelationAll(const SectorSignature& sig, float* out) const;
  bool empty() const { return base_.empty(); }

 private:
  std::vector<float> base_;  // per learned sector: the sum of every pair's bin-0 log p
  // [pair][bin][sector]: log p(bin) - log p(bin 0); 16-byte aligned (rows of 80 floats).
  std::vector<float, Eigen::aligned_allocator<float>> delta_;
};

struct AlignmentResult {
  bool valid = false;         // false when the frame had no sectors
  int offset_sectors = 0;     // delta of equation (4), in [0, 80)
  double rotation_deg = 0.0;  // equation (4), in (-180, 180]: frame's reference -> spot's
  int noise_offset_sectors = 0;
  double path_correlation = 0.0;   // sum of corr along the best path
  double noise_correlation = 0.0;  // sum of corr along the noise path
  double snr = 0.0;                // equation (5); normally >= 1
  // log Corr summed along each of the 80 diagonals (index = offset): the alignment cost curve.
  std::vector<double> offset_log_likelihood;
  // The correlation matrix: rows = observed sectors (in FrameFeatures order), columns = the 80
  // learned sectors, values corr in (0, 1].
  Eigen::MatrixXf matrix;
  std::vector<int> observed_sectors;
};

// Correlates every sector of the frame with every learned sector and finds the best diagonal.
AlignmentResult Align(const FrameFeatures& features, const MatchModel& model,
                      const AlignmentOptions& options, bool keep_matrix = true);

// The correlation matrix of `signatures` (one row each) against every learned sector of `model`,
// values corr in (0, 1] as AlignmentResult::matrix. With the frame's RescaledSignature at one of
// kParallaxScales per row it is one of MclMeasurement::scaled_correlation (ScaledCorrelations).
Eigen::MatrixXf CorrelationMatrix(std::span<const SectorSignature> signatures,
                                  const MatchModel& model);

// Every sector of `features` rescaled at each of `scales` (RescaledSignature), scale-major:
// entry q * sectors + i is sector i at scales[q].
std::vector<SectorSignature> RescaledSignatures(const FrameFeatures& features,
                                                std::span<const double> scales,
                                                const SectorFeatureOptions& options);

// The correlation matrices of RescaledSignatures' output (num_scales blocks of equal size)
// against `model`, one per scale: MclMeasurement::scaled_correlation.
std::vector<Eigen::MatrixXf> ScaledCorrelations(std::span<const SectorSignature> rescaled,
                                                size_t num_scales, const MatchModel& model);

// Per-frame confidence from the SNR: 1 - 1/SNR, in [0, 1).
double ConfidenceFromSnr(double snr);

// Wraps degrees into (-180, 180].
double WrapDeg(double deg);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_ALIGNMENT_H_
