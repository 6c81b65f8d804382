#ifndef PANOLOC_CORE_SECTOR_FEATURES_H_
#define PANOLOC_CORE_SECTOR_FEATURES_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/color_calibration.h"
#include "core/horizon.h"
#include "core/image.h"

namespace panoloc::core {

inline constexpr int kNumSectors = 80;  // 360 / 80 = 4.5 degrees each
inline constexpr int kNumClasses = 10;
inline constexpr int kNumPairs = kNumClasses * kNumClasses;
inline constexpr int kNumBins = 5;
inline constexpr double kSectorWidthDeg = 360.0 / kNumSectors;

// Options of the sector feature extraction (paper section 2.1, equation 1).
//
// Scan-lines start on the horizon (or at the image border where the horizon lies outside the
// image) and run perpendicular to it, toward the sky, until they leave the image or reach
// max_elevation_deg. One scan-line every scanline_spacing_px along the horizon; each belongs to
// the sector of the azimuth of its middle point. Along a scan-line we read one sample every
// sample_step_px, at (k + 0.5) steps from its start, and count each ordered pair (class at
// sample k, class at sample k+1), including equal classes (the diagonal measures how much of
// the sector a class covers).
//
// Frequency and bins: freq(i, j) = count(i, j) * 100 / samples, i.e. pairs per 100 samples, so
// that a sector cut by the image border is comparable with a whole one. Bins are logarithmic
// with a factor of 4: bin 0: freq == 0; bin 1: (0, 0.5); bin 2: [0.5, 2); bin 3: [2, 8);
// bin 4: [8, inf). The edges are bin_edges below (upper edges of bins 1..3).
struct SectorFeatureOptions {
  double scanline_spacing_px = 4.0;
  double sample_step_px = 1.0;
  double max_elevation_deg = 25.0;
  int min_scanlines_per_sector = 3;  // sectors with fewer scan-lines in this frame are dropped
  int min_samples_per_sector = 60;
  std::array<double, 3> bin_edges = {0.5, 2.0, 8.0};
  std::string Validate() const;
};

// The discretised transition histogram of one sector: bin index (0..4) for each of the 100
// ordered colour pairs (i * 10 + j).
using SectorSignature = std::array<uint8_t, kNumPairs>;

struct SectorObservation {
  int sector = 0;     // 0..79, sector k spans azimuth [k*4.5, (k+1)*4.5) degrees in the frame
  int scanlines = 0;  // scan-lines that contributed
  int samples = 0;    // sample pairs counted
  SectorSignature bins{};
  std::array<uint16_t, kNumPairs> counts{};  // raw pair counts before discretisation
};

// The sectors one frame sees, sorted by sector index.
struct FrameFeatures {
  std::vector<SectorObservation> sectors;
};

// Sector index for an azimuth in radians (any range).
int SectorOfAzimuth(double azimuth_rad);
// Bin of a frequency (pairs per 100 samples).
int FrequencyBin(double freq, const SectorFeatureOptions& options);

// View scales for MCL's parallax measurement (MclMeasurement::scaled_correlation): a sector
// seen from t metres whose scene point a spot saw from r metres matches the spot's sector best
// after its colour-transition frequencies are multiplied by r / t. Half-octave steps.
inline constexpr std::array<double, 5> kParallaxScales = {0.5, 0.70710678118654752, 1.0,
                                                          1.41421356237309505, 2.0};

// The signature `obs` would have seen from `scale` times as far (beyond the paper): each
// off-diagonal pair's frequency (a colour transition) multiplied by `scale`, each class's
// diagonal pair given what its row's transitions lost or gained, so that the class keeps its
// share of the samples (clamped at 0), binned again. scale 1 gives obs.bins. A sector seen
// from nearer shows fewer, larger transitions (scale < 1 for the farther view's signature).
SectorSignature RescaledSignature(const SectorObservation& obs, double scale,
                                  const SectorFeatureOptions& options);

// Extracts the sector features of one frame. `classes` is the segmented image (row-major,
// geometry.intrinsics() size), for example from ColorTable::Segment. A frame whose horizon lies
// entirely above the image gives no sectors.
FrameFeatures ExtractSectorFeatures(const std::vector<uint8_t>& classes,
                                    const ViewGeometry& geometry,
                                    const SectorFeatureOptions& options);

// Convenience: segments with `table` on the fly (no intermediate class image).
FrameFeatures ExtractSectorFeatures(const YCbCrImage& image, const ColorTable& table,
                                    const ViewGeometry& geometry,
                                    const SectorFeatureOptions& options);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_SECTOR_FEATURES_H_
