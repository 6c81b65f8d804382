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

namespace {

// GCC / Clang vector types: SSE on x86, NEON on ARM, scalar code elsewhere.
using V4 = float __attribute__((vector_size(16)));

// The pairs of `sig` outside bin 0, as offsets of their rows ([pair][bin], kNumSectors floats
// each) in MatchModel's delta table, in pair order. Returns how many.
int NonZeroRows(const SectorSignature& sig, uint32_t* rows) {
  int n = 0;
#if defined(__SSE2__)
  // Sixteen bins at a time: one compare and a byte mask, then one step per non-empty pair.
  using I8x16 = char __attribute__((vector_size(16)));
  const I8x16 zero = {};
  auto take = [&](uint32_t mask, int first) {
    for (; mask != 0; mask &= mask - 1) {
      const int p = first + __builtin_ctz(mask);
      rows[n++] = static_cast<uint32_t>((p * kNumBins + sig[p]) * kNumSectors);
    }
  };
  auto nonzero = [&](int first) {
    I8x16 v;
    std::memcpy(&v, sig.data() + first, 16);
    return ~static_cast<uint32_t>(__builtin_ia32_pmovmskb128((I8x16)(v == zero))) & 0xFFFFu;
  };
  static_assert(kNumPairs == 100);
  for (int first = 0; first < 96; first += 16) take(nonzero(first), first);
  take(nonzero(84) >> 12, 96);  // bins 96..99: the last 4 of the 16 from bin 84
#else
  for (int p = 0; p < kNumPairs; ++p) {
    if (sig[p] != 0) rows[n++] = static_cast<uint32_t>((p * kNumBins + sig[p]) * kNumSectors);
  }
#endif
  return n;
}

using D2 = double __attribute__((vector_size(16)));

// x[0], x[1] as doubles; reads x[0..3] (on x86, one cvtps2pd from memory).
inline D2 TwoToDouble(const float* x) {
#if defined(__clang__)
  V4 v;
  std::memcpy(&v, x, 16);
  return __builtin_convertvector(__builtin_shufflevector(v, v, 0, 1), D2);
#elif defined(__SSE2__)
  V4 v;
  std::memcpy(&v, x, 16);
  return __builtin_ia32_cvtps2pd(v);
#else
  return D2{x[0], x[1]};
#endif
}

}  // namespace

void MatchModel::LogCorrelationAll(const SectorSignature& sig, float* out) const {
  // The rows of the pairs outside bin 0 added to the bin-0 sums, in pair order, in two halves
  // of 40 sums held in registers (ten vectors of four).
  std::array<uint32_t, kNumPairs> rows;
  const int n = NonZeroRows(sig, rows.data());
  const float* delta = static_cast<const float*>(__builtin_assume_aligned(delta_.data(), 16));
  constexpr int kHalf = kNumSectors / 2;
  constexpr int kVectors = kHalf / 4;
  static_assert(kNumSectors % 8 == 0);
  for (int s = 0; s < kNumSectors; s += kHalf) {
    V4 a[kVectors];
    for (int k = 0; k < kVectors; ++k) std::memcpy(&a[k], &base_[s + 4 * k], 16);
    for (int j = 0; j < n; ++j) {
      const float* r = static_cast<const float*>(__builtin_assume_aligned(delta + rows[j] + s, 16));
      for (int k = 0; k < kVectors; ++k) {
        V4 v;
        std::memcpy(&v, r + 4 * k, 16);
        a[k] += v;
      }
    }
    for (int k = 0; k < kVectors; ++k) std::memcpy(out + s + 4 * k, &a[k], 16);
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
  // Row-major: each row is one LogCorrelationAll, written twice (columns 0..79 and again 80..159)
  // so that the diagonal of offset d reads row i at column observed_sectors[i] + d without a wrap;
  // 4 more columns for the last vector load of a row.
  constexpr int kColumns = 2 * kNumSectors + 4;
  Eigen::Matrix<float, Eigen::Dynamic, kColumns, Eigen::RowMajor> log_corr(m, kColumns);
  log_corr.rightCols<4>().setZero();
  r.observed_sectors.reserve(m);
  for (int i = 0; i < m; ++i) {
    float* row = log_corr.row(i).data();
    model.LogCorrelationAll(features.sectors[i].bins, row);
    std::memcpy(row + kNumSectors, row, kNumSectors * sizeof(float));
    r.observed_sectors.push_back(features.sectors[i].sector);
  }
  // The curve: curve[d] = sum over rows, in row order, of row i at column o_i + d, in double.
  // Sixteen offsets at a time in registers (eight pairs of doubles).
  r.offset_log_likelihood.assign(kNumSectors, 0.0);
  double* curve = r.offset_log_likelihood.data();
  constexpr int kBlock = 16;
  static_assert(kNumSectors % kBlock == 0);
  for (int d = 0; d < kNumSectors; d += kBlock) {
    D2 sum[kBlock / 2] = {};
    for (int i = 0; i < m; ++i) {
      const float* x = &log_corr(i, r.observed_sectors[i] + d);
      for (int k = 0; k < kBlock / 2; ++k) sum[k] += TwoToDouble(x + 2 * k);
    }
    std::memcpy(curve + d, sum, sizeof(sum));
  }
  const auto& ll = r.offset_log_likelihood;
  r.offset_sectors = static_cast<int>(std::max_element(ll.begin(), ll.end()) - ll.begin());
  // The noise path: the best offset (the first on a tie) at a circular distance of at least
  // `separation` from the best one, i.e. in [best + separation, best + 80 - separation] modulo
  // 80: two ranges, taken in increasing order.
  const int separation = options.noise_min_separation_sectors;
  const int lo = r.offset_sectors + separation;
  const int hi = r.offset_sectors + kNumSectors - separation;
  double best_noise = -std::numeric_limits<double>::infinity();
  auto search = [&](int first, int last) {
    for (int d = first; d <= last; ++d) {
      if (ll[d] > best_noise) {
        best_noise = ll[d];
        r.noise_offset_sectors = d;
      }
    }
  };
  search(std::max(0, lo - kNumSectors), hi - kNumSectors);
  search(lo, std::min(kNumSectors - 1, hi));
  auto column = [&](int i, int offset) {
    const int c = r.observed_sectors[i] + offset;
    return c >= kNumSectors ? c - kNumSectors : c;
  };
  if (keep_matrix) {
    r.matrix =
        (log_corr.leftCols<kNumSectors>() / static_cast<float>(kNumPairs)).array().exp().matrix();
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
