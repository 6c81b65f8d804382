#include "core/sector_features.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {

std::string SectorFeatureOptions::Validate() const {
  std::ostringstream err;
  if (!(scanline_spacing_px >= 0.5 && scanline_spacing_px <= 64)) {
    err << "sector_features.scanline_spacing_px must be in [0.5, 64], got " << scanline_spacing_px;
  } else if (!(sample_step_px >= 0.5 && sample_step_px <= 16)) {
    err << "sector_features.sample_step_px must be in [0.5, 16], got " << sample_step_px;
  } else if (!(max_elevation_deg > 0 && max_elevation_deg <= 90)) {
    err << "sector_features.max_elevation_deg must be in (0, 90], got " << max_elevation_deg;
  } else if (min_scanlines_per_sector < 1) {
    err << "sector_features.min_scanlines_per_sector must be >= 1, got "
        << min_scanlines_per_sector;
  } else if (min_samples_per_sector < 1) {
    err << "sector_features.min_samples_per_sector must be >= 1, got " << min_samples_per_sector;
  } else if (!(bin_edges[0] > 0 && bin_edges[0] < bin_edges[1] && bin_edges[1] < bin_edges[2])) {
    err << "sector_features.bin_edges must be positive and increasing";
  }
  return err.str();
}

int SectorOfAzimuth(double azimuth_rad) {
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  double a = std::fmod(azimuth_rad, kTwoPi);
  if (a < 0) a += kTwoPi;
  const int s = static_cast<int>(a / kTwoPi * kNumSectors);
  return std::clamp(s, 0, kNumSectors - 1);
}

int FrequencyBin(double freq, const SectorFeatureOptions& options) {
  if (freq <= 0.0) return 0;
  if (freq < options.bin_edges[0]) return 1;
  if (freq < options.bin_edges[1]) return 2;
  if (freq < options.bin_edges[2]) return 3;
  return 4;
}

namespace {

// Pair counts of one sector, entry prev * kNumClasses + c. A pair whose first sample has no
// class (the first sample of a scan-line, or one after a sample outside the classes) goes to the
// kNumClasses entries after the pairs, which are ignored: the inner loop has no branch for it.
// 32-bit counts do not overflow (a frame has fewer samples), so they saturate at 65535 only when
// they become a SectorObservation; its samples is their sum. The counts are zeroed when the sector
// gets its first scan-line.
struct SectorAccumulator {
  int scanlines = 0;
  std::array<uint32_t, kNumPairs + kNumClasses> counts;
};
constexpr int kNoPrevious = kNumPairs;  // the row of pairs without a first class

// Counts the pairs of one scan-line's n samples at (fx, fy) + k (dfx, dfy) (32.32 fixed point).
// pixels.Column(x) and pixels.ClassAt(column, y) give the class of pixel (x, y); a class >=
// kNumClasses ends the current run. kVertical: dfx == 0, the column is fixed.
template <bool kVertical, typename Pixels>
void CountScanline(const Pixels& pixels, int64_t fx, int64_t fy, int64_t dfx, int64_t dfy, int n,
                   uint32_t* counts) {
  size_t row = kNoPrevious;
  const auto column = pixels.Column(static_cast<int>(fx >> 32));
  for (int k = n; k > 0; --k, fy += dfy) {
    int c;
    if constexpr (kVertical) {
      c = pixels.ClassAt(column, static_cast<int>(fy >> 32));
    } else {
      c = pixels.ClassAt(pixels.Column(static_cast<int>(fx >> 32)), static_cast<int>(fy >> 32));
      fx += dfx;
    }
    if (c >= kNumClasses) {
      row = kNoPrevious;
      continue;
    }
    ++counts[row + static_cast<size_t>(c)];
    row = static_cast<size_t>(c) * kNumClasses;
  }
}

// The class image (ExtractSectorFeatures from classes).
struct ClassImagePixels {
  const uint8_t* classes;
  size_t width;
  const uint8_t* Column(int x) const { return classes + x; }
  int ClassAt(const uint8_t* column, int y) const { return column[static_cast<size_t>(y) * width]; }
};

// A YCbCr frame classified on the fly: ColorTable::Classify's index per channel from a table.
struct YCbCrPixels {
  const uint8_t* data;
  size_t row_bytes;
  const uint32_t* channel;  // [3][256]: Y, Cb, Cr
  const uint8_t* table;
  const uint8_t* Column(int x) const { return data + 3 * static_cast<size_t>(x); }
  int ClassAt(const uint8_t* column, int y) const {
    const uint8_t* p = column + static_cast<size_t>(y) * row_bytes;
    return table[channel[p[0]] | channel[256 + p[1]] | channel[512 + p[2]]];
  }
};

// Clips the ray origin + t * dir, t >= 0, to the open image rectangle; returns false if it misses.
bool ClipToImage(const Eigen::Vector2d& origin, const Eigen::Vector2d& dir, double w, double h,
                 double* t0, double* t1) {
  double lo = 0.0, hi = 1e9;
  const double eps = 1e-6;
  for (int axis = 0; axis < 2; ++axis) {
    const double o = origin[axis];
    const double d = dir[axis];
    const double max = (axis == 0 ? w : h) - eps;
    if (std::abs(d) < 1e-12) {
      if (o < 0 || o > max) return false;
      continue;
    }
    double a = (0 - o) / d;
    double b = (max - o) / d;
    if (a > b) std::swap(a, b);
    lo = std::max(lo, a);
    hi = std::min(hi, b);
  }
  *t0 = lo;
  *t1 = hi;
  return hi > lo;
}

template <typename Pixels>
FrameFeatures Extract(const Pixels& pixels, const ViewGeometry& geometry,
                      const SectorFeatureOptions& options) {
  FrameFeatures out;
  const auto horizon = geometry.ComputeHorizon();
  if (!horizon) return out;
  const CameraIntrinsics& cam = geometry.intrinsics();
  const double w = cam.width, h = cam.height;
  const double f = cam.FocalPx();
  const Eigen::Matrix3d& r = geometry.camera_to_world();
  const Eigen::Vector3d up_cam = r.transpose() * Eigen::Vector3d::UnitZ();
  const double sin_max = std::sin(options.max_elevation_deg * std::numbers::pi / 180.0);
  auto sin_elevation = [&](const Eigen::Vector2d& q) {
    const Eigen::Vector3d ray((q.x() - cam.Cx()) / f, (q.y() - cam.Cy()) / f, 1.0);
    return up_cam.dot(ray) / ray.norm();
  };

  // Horizon points cover the image: project the corners onto the horizon direction.
  double s_min = 1e18, s_max = -1e18;
  for (const Eigen::Vector2d& corner : {Eigen::Vector2d(0, 0), Eigen::Vector2d(w, 0),
                                        Eigen::Vector2d(0, h), Eigen::Vector2d(w, h)}) {
    const double s = (corner - horizon->point).dot(horizon->direction);
    s_min = std::min(s_min, s);
    s_max = std::max(s_max, s);
  }

  std::array<SectorAccumulator, kNumSectors> acc;  // counts zeroed on first use
  const double step = options.sample_step_px;
  const double half = 0.5 * options.scanline_spacing_px;
  for (double s = s_min + half; s < s_max; s += options.scanline_spacing_px) {
    const Eigen::Vector2d origin = horizon->point + s * horizon->direction;
    double t0, t1;
    if (!ClipToImage(origin, horizon->up, w, h, &t0, &t1)) continue;
    // Stop at max_elevation: elevation grows monotonically along the scan-line; bisect.
    if (sin_elevation(origin + t1 * horizon->up) > sin_max) {
      double lo = t0, hi = t1;
      if (sin_elevation(origin + lo * horizon->up) >= sin_max) continue;
      for (int it = 0; it < 30; ++it) {
        const double mid = 0.5 * (lo + hi);
        (sin_elevation(origin + mid * horizon->up) > sin_max ? hi : lo) = mid;
      }
      t1 = lo;
    }
    const int n = static_cast<int>((t1 - t0) / step);
    if (n < 2) continue;
    const Eigen::Vector2d mid = origin + (0.5 * (t0 + t1)) * horizon->up;
    const int sector = SectorOfAzimuth(geometry.Azimuth(mid.x(), mid.y()));
    SectorAccumulator& a = acc[sector];
    if (a.scanlines++ == 0) a.counts.fill(0);
    // The samples origin + (t0 + (k + 0.5) step) up in 32.32 fixed point: within 1e-7 px of
    // the exact positions over a scan-line (non-negative inside the image, so the shift
    // truncates as the cast of the exact position would).
    constexpr double kOne = 4294967296.0;
    const Eigen::Vector2d q0 = origin + (t0 + 0.5 * step) * horizon->up;
    const int64_t fx = static_cast<int64_t>(std::floor(q0.x() * kOne));
    const int64_t fy = static_cast<int64_t>(std::floor(q0.y() * kOne));
    const int64_t dfx = std::llround(step * horizon->up.x() * kOne);
    const int64_t dfy = std::llround(step * horizon->up.y() * kOne);
    if (dfx == 0) {
      CountScanline<true>(pixels, fx, fy, dfx, dfy, n, a.counts.data());
    } else {
      CountScanline<false>(pixels, fx, fy, dfx, dfy, n, a.counts.data());
    }
  }

  for (int k = 0; k < kNumSectors; ++k) {
    const SectorAccumulator& a = acc[k];
    if (a.scanlines == 0 || a.scanlines < options.min_scanlines_per_sector) continue;
    int samples = 0;
    for (int p = 0; p < kNumPairs; ++p) samples += static_cast<int>(a.counts[p]);
    if (samples < options.min_samples_per_sector) continue;
    SectorObservation obs;
    obs.sector = k;
    obs.scanlines = a.scanlines;
    obs.samples = samples;
    for (int p = 0; p < kNumPairs; ++p) {
      obs.counts[p] = static_cast<uint16_t>(std::min<uint32_t>(a.counts[p], 65535));
    }
    const double scale = 100.0 / samples;
    for (int p = 0; p < kNumPairs; ++p) {
      obs.bins[p] = static_cast<uint8_t>(FrequencyBin(obs.counts[p] * scale, options));
    }
    out.sectors.push_back(obs);
  }
  return out;
}

}  // namespace

SectorSignature RescaledSignature(const SectorObservation& obs, double scale,
                                  const SectorFeatureOptions& options) {
  if (obs.samples <= 0) return obs.bins;
  const double per_100 = 100.0 / obs.samples;
  SectorSignature out{};
  for (int i = 0; i < kNumClasses; ++i) {
    double off = 0.0;
    for (int j = 0; j < kNumClasses; ++j) {
      if (j == i) continue;
      const double f = obs.counts[i * kNumClasses + j] * per_100;
      off += f;
      out[i * kNumClasses + j] = static_cast<uint8_t>(FrequencyBin(f * scale, options));
    }
    const double diag = obs.counts[i * kNumClasses + i] * per_100;
    out[i * kNumClasses + i] =
        static_cast<uint8_t>(FrequencyBin(std::max(diag + off * (1.0 - scale), 0.0), options));
  }
  return out;
}

FrameFeatures ExtractSectorFeatures(const std::vector<uint8_t>& classes,
                                    const ViewGeometry& geometry,
                                    const SectorFeatureOptions& options) {
  const int w = geometry.intrinsics().width;
  if (classes.size() != static_cast<size_t>(w) * geometry.intrinsics().height) {
    throw std::invalid_argument("class image size does not match the camera intrinsics");
  }
  return Extract(ClassImagePixels{classes.data(), static_cast<size_t>(w)}, geometry, options);
}

FrameFeatures ExtractSectorFeatures(const YCbCrImage& image, const ColorTable& table,
                                    const ViewGeometry& geometry,
                                    const SectorFeatureOptions& options) {
  if (!image.IsConsistent() || image.width != geometry.intrinsics().width ||
      image.height != geometry.intrinsics().height) {
    throw std::invalid_argument("frame is " + std::to_string(image.width) + "x" +
                                std::to_string(image.height) + ", camera intrinsics say " +
                                std::to_string(geometry.intrinsics().width) + "x" +
                                std::to_string(geometry.intrinsics().height));
  }
  // ColorTable::Classify's index per channel from a table.
  const int bits = table.bits_per_channel(), shift = 8 - bits;
  std::array<uint32_t, 3 * 256> channel;
  for (uint32_t v = 0; v < 256; ++v) {
    channel[v] = (v >> shift) << (2 * bits);
    channel[256 + v] = (v >> shift) << bits;
    channel[512 + v] = v >> shift;
  }
  const YCbCrPixels pixels{image.data.data(), 3 * static_cast<size_t>(image.width), channel.data(),
                           table.table().data()};
  return Extract(pixels, geometry, options);
}

}  // namespace panoloc::core
