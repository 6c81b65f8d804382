#include "core/alignment.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>

namespace panoloc::core {

std::string AlignmentOptions::Validate() const {
  std::ostringstream err;
  if (!(log_floor_probability > 0 && log_floor_probability < 1)) {
    err << "alignment.log_floor_probability must be in (0, 1), got " << log_floor_probability;
  } else if (noise_min_separation_sectors < 1 || noise_min_separation_sectors > kNumSectors / 2) {
    err << "alignment.noise_min_separation_sectors must be in [1, " << kNumSectors / 2 << "], got "
        << noise_min_separation_sectors;
  }
  return err.str();
}

double WrapDeg(double deg) {
  double d = std::fmod(deg, 360.0);
  if (d <= -180.0) d += 360.0;
  if (d > 180.0) d -= 360.0;
  return d;
}

double ConfidenceFromSnr(double snr) { return snr > 1.0 ? 1.0 - 1.0 / snr : 0.0; }

// Layout [pair][bin][sector]: the log-correlation of one observed signature with all 80 learned
// sectors is a sum of 100 contiguous rows of 80 floats, which the compiler vectorises.
MatchModel::MatchModel(const PanoramaModel& model, const AlignmentOptions& options)
    : log_p_(static_cast<size_t>(kNumPairs) * kNumBins * kNumSectors) {
  const float log_floor = static_cast<float>(std::log(options.log_floor_probability));
  for (int s = 0; s < kNumSectors; ++s) {
    for (int p = 0; p < kNumPairs; ++p) {
      uint32_t total = 0;
      for (int b = 0; b < kNumBins; ++b) total += model.count(s, p, b);
      for (int b = 0; b < kNumBins; ++b) {
        const double prob = total ? static_cast<double>(model.count(s, p, b)) / total : 0.0;
        log_p_[(static_cast<size_t>(p) * kNumBins + b) * kNumSectors + s] =
            prob > options.log_floor_probability ? static_cast<float>(std::log(prob)) : log_floor;
      }
    }
  }
}

void MatchModel::LogCorrelationAll(const SectorSignature& sig, float* out) const {
  std::fill(out, out + kNumSectors, 0.0f);
  for (int p = 0; p < kNumPairs; ++p) {
    const float* row = &log_p_[(static_cast<size_t>(p) * kNumBins + sig[p]) * kNumSectors];
    for (int s = 0; s < kNumSectors; ++s) out[s] += row[s];
  }
}

float MatchModel::LogCorrelation(const SectorSignature& sig, int sector) const {
  float sum = 0.0f;
  for (int p = 0; p < kNumPairs; ++p) {
    sum += log_p_[(static_cast<size_t>(p) * kNumBins + sig[p]) * kNumSectors + sector];
  }
  return sum;
}

AlignmentResult Align(const FrameFeatures& features, const MatchModel& model,
                      const AlignmentOptions& options, bool keep_matrix) {
  AlignmentResult r;
  const int m = static_cast<int>(features.sectors.size());
  if (m == 0 || model.empty()) return r;
  Eigen::MatrixXf log_corr(m, kNumSectors);
  // Eigen is column-major by default; fill row by row through a small buffer.
  std::array<float, kNumSectors> row{};
  r.observed_sectors.reserve(m);
  for (int i = 0; i < m; ++i) {
    model.LogCorrelationAll(features.sectors[i].bins, row.data());
    for (int k = 0; k < kNumSectors; ++k) log_corr(i, k) = row[k];
    r.observed_sectors.push_back(features.sectors[i].sector);
  }
  r.offset_log_likelihood.assign(kNumSectors, 0.0);
  for (int d = 0; d < kNumSectors; ++d) {
    double sum = 0.0;
    for (int i = 0; i < m; ++i) sum += log_corr(i, (r.observed_sectors[i] + d) % kNumSectors);
    r.offset_log_likelihood[d] = sum;
  }
  const auto& ll = r.offset_log_likelihood;
  r.offset_sectors = static_cast<int>(std::max_element(ll.begin(), ll.end()) - ll.begin());
  double best_noise = -std::numeric_limits<double>::infinity();
  for (int d = 0; d < kNumSectors; ++d) {
    int sep = std::abs(d - r.offset_sectors);
    sep = std::min(sep, kNumSectors - sep);
    if (sep >= options.noise_min_separation_sectors && ll[d] > best_noise) {
      best_noise = ll[d];
      r.noise_offset_sectors = d;
    }
  }
  const Eigen::MatrixXf corr = (log_corr / static_cast<float>(kNumPairs)).array().exp().matrix();
  for (int i = 0; i < m; ++i) {
    r.path_correlation += corr(i, (r.observed_sectors[i] + r.offset_sectors) % kNumSectors);
    r.noise_correlation += corr(i, (r.observed_sectors[i] + r.noise_offset_sectors) % kNumSectors);
  }
  r.snr = r.noise_correlation > 0 ? r.path_correlation / r.noise_correlation : 1.0;
  r.rotation_deg = WrapDeg(r.offset_sectors * kSectorWidthDeg);
  r.valid = true;
  if (keep_matrix) r.matrix = corr;
  return r;
}

Eigen::MatrixXf CorrelationMatrix(std::span<const SectorSignature> signatures,
                                  const MatchModel& model) {
  Eigen::MatrixXf corr(static_cast<Eigen::Index>(signatures.size()), kNumSectors);
  std::array<float, kNumSectors> row{};
  for (size_t i = 0; i < signatures.size(); ++i) {
    model.LogCorrelationAll(signatures[i], row.data());
    for (int k = 0; k < kNumSectors; ++k) {
      corr(static_cast<Eigen::Index>(i), k) = std::exp(row[k] / static_cast<float>(kNumPairs));
    }
  }
  return corr;
}

std::vector<SectorSignature> RescaledSignatures(const FrameFeatures& features,
                                                std::span<const double> scales,
                                                const SectorFeatureOptions& options) {
  std::vector<SectorSignature> out;
  out.reserve(scales.size() * features.sectors.size());
  for (const double scale : scales) {
    for (const SectorObservation& obs : features.sectors) {
      out.push_back(RescaledSignature(obs, scale, options));
    }
  }
  return out;
}

std::vector<Eigen::MatrixXf> ScaledCorrelations(std::span<const SectorSignature> rescaled,
                                                size_t num_scales, const MatchModel& model) {
  std::vector<Eigen::MatrixXf> out;
  if (num_scales == 0) return out;
  const size_t per_scale = rescaled.size() / num_scales;
  out.reserve(num_scales);
  for (size_t q = 0; q < num_scales; ++q) {
    out.push_back(CorrelationMatrix(rescaled.subspan(q * per_scale, per_scale), model));
  }
  return out;
}

}  // namespace panoloc::core
