#include "core/testing/synthetic_panorama.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

namespace panoloc::core::testing {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

// Uniform in [0, 1) from a 32-bit engine, the same on every platform.
double Uniform(std::mt19937& rng) { return rng() / 4294967296.0; }

}  // namespace

SyntheticPanorama::SyntheticPanorama(uint32_t seed, int num_classes, double column_width_deg)
    : num_classes_(num_classes), column_width_rad_(column_width_deg * kDeg) {
  std::mt19937 rng(seed);
  const int columns = static_cast<int>(std::lround(360.0 / column_width_deg));
  columns_.resize(columns);
  // Neighbouring columns share most of their bands (walls look alike over a few degrees) and
  // change a few at a time, as real rooms do.
  std::vector<Band> bands;
  for (int c = 0; c < columns; ++c) {
    if (c == 0 || Uniform(rng) < 0.3) {
      bands.clear();
      double top = -40 * kDeg;
      while (top < 90 * kDeg) {
        top += (1.0 + 7.0 * Uniform(rng)) * kDeg;
        bands.push_back({top, static_cast<uint8_t>(rng() % num_classes)});
      }
    } else {
      const int changes = 1 + static_cast<int>(rng() % 3);
      for (int k = 0; k < changes; ++k) {
        bands[rng() % bands.size()].cls = static_cast<uint8_t>(rng() % num_classes);
      }
    }
    columns_[c] = bands;
  }
}

int SyntheticPanorama::ClassAt(double azimuth_rad, double elevation_rad) const {
  double a = std::fmod(azimuth_rad, 2 * std::numbers::pi);
  if (a < 0) a += 2 * std::numbers::pi;
  const int col =
      std::min(static_cast<int>(a / column_width_rad_), static_cast<int>(columns_.size()) - 1);
  const auto& bands = columns_[col];
  auto it = std::lower_bound(bands.begin(), bands.end(), elevation_rad,
                             [](const Band& b, double e) { return b.top_rad < e; });
  return it == bands.end() ? bands.back().cls : it->cls;
}

std::vector<uint8_t> SyntheticPanorama::RenderClasses(const ViewGeometry& geometry,
                                                      double scene_yaw_rad) const {
  const CameraIntrinsics& cam = geometry.intrinsics();
  std::vector<uint8_t> out(static_cast<size_t>(cam.width) * cam.height);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d r = geometry.Ray(u + 0.5, v + 0.5);
      out[static_cast<size_t>(v) * cam.width + u] = static_cast<uint8_t>(ClassAt(
          std::atan2(r.y(), r.x()) + scene_yaw_rad, std::asin(std::clamp(r.z(), -1.0, 1.0))));
    }
  }
  return out;
}

const std::vector<YCbCr>& SyntheticPanorama::Palette() {
  static const std::vector<YCbCr> palette = {
      {30, 128, 128}, {225, 128, 128}, {120, 60, 200}, {120, 200, 60}, {150, 40, 110},
      {80, 200, 200}, {170, 170, 40},  {60, 90, 70},   {200, 90, 170}, {110, 128, 128}};
  return palette;
}

YCbCrImage SyntheticPanorama::RenderImage(const ViewGeometry& geometry, double scene_yaw_rad,
                                          double noise_std, uint32_t noise_seed) const {
  const CameraIntrinsics& cam = geometry.intrinsics();
  const std::vector<uint8_t> classes = RenderClasses(geometry, scene_yaw_rad);
  YCbCrImage img(cam.width, cam.height);
  std::mt19937 rng(noise_seed);
  std::normal_distribution<double> noise(0.0, noise_std > 0 ? noise_std : 1.0);
  auto jitter = [&](uint8_t v) {
    if (noise_std <= 0) return v;
    return static_cast<uint8_t>(std::clamp(std::lround(v + noise(rng)), 0L, 255L));
  };
  for (size_t i = 0; i < classes.size(); ++i) {
    const YCbCr c = Palette()[classes[i] % Palette().size()];
    img.data[3 * i] = jitter(c.y);
    img.data[3 * i + 1] = jitter(c.cb);
    img.data[3 * i + 2] = jitter(c.cr);
  }
  return img;
}

CameraIntrinsics SmallCamera() {
  CameraIntrinsics cam;
  cam.width = 208;
  cam.height = 160;
  return cam;
}

SectorFeatureOptions SmallOptions() {
  SectorFeatureOptions o;
  o.scanline_spacing_px = 2.0;
  o.min_samples_per_sector = 30;
  return o;
}

PanoramaModel LearnSmall(const SyntheticPanorama& scene) {
  const CameraIntrinsics cam = SmallCamera();
  PanoramaModel model;
  for (double heading = 0; heading < 360; heading += 3.0) {
    for (double pan : {-50.0, 0.0, 50.0}) {
      JointState j;
      j.head_pan = pan * kDeg;
      const ViewGeometry g = ViewGeometry::FromJoints(cam, j, heading * kDeg);
      model.Add(ExtractSectorFeatures(scene.RenderClasses(g, 0.0), g, SmallOptions()));
    }
  }
  return model;
}

FrameFeatures ViewSmall(const SyntheticPanorama& scene, double heading_deg, double pan_deg) {
  JointState j;
  j.head_pan = pan_deg * kDeg;
  const ViewGeometry g = ViewGeometry::FromJoints(SmallCamera(), j, 0.0);
  return ExtractSectorFeatures(scene.RenderClasses(g, heading_deg * kDeg), g, SmallOptions());
}

}  // namespace panoloc::core::testing
