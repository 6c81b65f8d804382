#include "core/alignment.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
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

// Layout: base_[sector] = sum over pairs of the log-probability of bin 0 (no transitions of the
// pair), then delta_[pair][bin][sector] = log p(bin) - log p(bin 0). A signature has few pairs
// outside bin 0 (about 14 of 100 in a frame), so its log-correlation with all 80 learned sectors
// is base_ plus a few contiguous rows of 80 floats.
MatchModel::MatchModel(const PanoramaModel& model, const AlignmentOptions& options)
    : base_(kNumSectors, 0.0f), delta_(static_cast<size_t>(kNumPairs) * kNumBins * kNumSectors) {
  const float log_floor = static_cast<float>(std::log(options.log_floor_probability));
  for (int s = 0; s < kNumSectors; ++s) {
    double base = 0.0;
    for (int p = 0; p < kNumPairs; ++p) {
      uint32_t total = 0;
      for (int b = 0; b < kNumBins; ++b) total += model.count(s, p, b);
      std::array<float, kNumBins> log_p;
      for (int b = 0; b < kNumBins; ++b) {
        const double prob = total ? static_cast<double>(model.count(s, p, b)) / total : 0.0;
        log_p[b] =
            prob > options.log_floor_probability ? static_cast<float>(std::log(prob)) : log_floor;
      }
      base += log_p[0];
      for (int b = 0; b < kNumBins; ++b) {
        delta_[(static_cast<size_t>(p) * kNumBins + b) * kNumSectors + s] = log_p[b] - log_p[0];
      }
    }
    base_[s] = static_cast<float>(base);
  }
}

void MatchModel::LogCorrelationAll(const SectorSignature& sig, float* out) const {
  // The rows of the pairs outside bin 0, then the 80 sums in blocks of 16 held in registers
  // (GCC / Clang vector types: SSE on x86, NEON on ARM, scalar code elsewhere).
  std::array<const float*, kNumPairs> rows;
  int n = 0;
  for (int p = 0; p < kNumPairs; ++p) {
    if (sig[p] != 0)
      rows[n++] = &delta_[(static_cast<size_t>(p) * kNumBins + sig[p]) * kNumSectors];
  }
  using V4 = float __attribute__((vector_size(16)));
  static_assert(kNumSectors % 16 == 0);
  for (int s = 0; s < kNumSectors; s += 16) {
    V4 a0, a1, a2, a3;
    std::memcpy(&a0, &base_[s], 16);
    std::memcpy(&a1, &base_[s + 4], 16);
    std::memcpy(&a2, &base_[s + 8], 16);
    std::memcpy(&a3, &base_[s + 12], 16);
    for (int j = 0; j < n; ++j) {
      const float* r = rows[j] + s;
      V4 r0, r1, r2, r3;
      std::memcpy(&r0, r, 16);
      std::memcpy(&r1, r + 4, 16);
      std::memcpy(&r2, r + 8, 16);
      std::memcpy(&r3, r + 12, 16);
      a0 += r0;
      a1 += r1;
      a2 += r2;
      a3 += r3;
    }
    std::memcpy(out + s, &a0, 16);
    std::memcpy(out + s + 4, &a1, 16);
    std::memcpy(out + s + 8, &a2, 16);
    std::memcpy(out + s + 12, &a3, 16);
  }
}

float MatchModel::LogCorrelation(const SectorSignature& sig, int sector) const {
  float sum = base_[sector];
  for (int p = 0; p < kNumPairs; ++p) {
    if (sig[p] != 0)
      sum += delta_[(static_cast<size_t>(p) * kNumBins + sig[p]) * kNumSectors + sector];
  }
  return sum;
}

AlignmentResult Align(const FrameFeatures& features, const MatchModel& model,
                      const AlignmentOptions& options, bool keep_matrix) {
  AlignmentResult r;
  const int m = static_cast<int>(features.sectors.size());
  if (m == 0 || model.empty()) return r;
  // Row-major: each row is one LogCorrelationAll.
  Eigen::Matrix<float, Eigen::Dynamic, kNumSectors, Eigen::RowMajor> log_corr(m, kNumSectors);
  r.observed_sectors.reserve(m);
  for (int i = 0; i < m; ++i) {
    model.LogCorrelationAll(features.sectors[i].bins, log_corr.row(i).data());
    r.observed_sectors.push_back(features.sectors[i].sector);
  }
  // The curve: for each row, the diagonal's columns o + d wrap once, at d = 80 - o.
  r.offset_log_likelihood.assign(kNumSectors, 0.0);
  double* curve = r.offset_log_likelihood.data();
  for (int i = 0; i < m; ++i) {
    const int o = r.observed_sectors[i];
    for (int d = 0; d < kNumSectors - o; ++d) curve[d] += log_corr(i, o + d);
    for (int d = kNumSectors - o; d < kNumSectors; ++d)
      curve[d] += log_corr(i, o + d - kNumSectors);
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
  auto column = [&](int i, int offset) {
    const int c = r.observed_sectors[i] + offset;
    return c >= kNumSectors ? c - kNumSectors : c;
  };
  if (keep_matrix) {
    r.matrix = (log_corr / static_cast<float>(kNumPairs)).array().exp().matrix();
    for (int i = 0; i < m; ++i) {
      r.path_correlation += r.matrix(i, column(i, r.offset_sectors));
      r.noise_correlation += r.matrix(i, column(i, r.noise_offset_sectors));
    }
  } else {
    // Only the two paths' values.
    Eigen::ArrayXXf paths(m, 2);
    for (int i = 0; i < m; ++i) {
      paths(i, 0) = log_corr(i, column(i, r.offset_sectors));
      paths(i, 1) = log_corr(i, column(i, r.noise_offset_sectors));
    }
    paths = (paths / static_cast<float>(kNumPairs)).exp();
    for (int i = 0; i < m; ++i) {
      r.path_correlation += paths(i, 0);
      r.noise_correlation += paths(i, 1);
    }
  }
  r.snr = r.noise_correlation > 0 ? r.path_correlation / r.noise_correlation : 1.0;
  r.rotation_deg = WrapDeg(r.offset_sectors * kSectorWidthDeg);
  r.valid = true;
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
