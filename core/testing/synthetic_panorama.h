#ifndef PANOLOC_CORE_TESTING_SYNTHETIC_PANORAMA_H_
#define PANOLOC_CORE_TESTING_SYNTHETIC_PANORAMA_H_

#include <cstdint>
#include <vector>

#include "core/camera.h"
#include "core/horizon.h"
#include "core/image.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"

namespace panoloc::core::testing {

// A seeded, procedurally textured 360-degree scene seen from one point: every column of
// `column_width_deg` azimuth holds a random stack of horizontal colour bands. It gives exact
// class images for any camera orientation, without a colour calibration, for tests, benchmarks
// and the core demo.
class SyntheticPanorama {
 public:
  explicit SyntheticPanorama(uint32_t seed, int num_classes = 10, double column_width_deg = 1.5);

  // Class at a direction (radians; azimuth CCW in the scene frame, elevation above horizontal).
  int ClassAt(double azimuth_rad, double elevation_rad) const;
  // Class image (row-major) for the view; `scene_yaw_rad` is the heading of the view geometry's
  // reference frame in the scene frame.
  std::vector<uint8_t> RenderClasses(const ViewGeometry& geometry, double scene_yaw_rad) const;
  // A YCbCr rendering where class c has colour Palette()[c] (plus optional seeded noise).
  YCbCrImage RenderImage(const ViewGeometry& geometry, double scene_yaw_rad, double noise_std = 0,
                         uint32_t noise_seed = 0) const;
  // Ten well separated YCbCr colours.
  static const std::vector<YCbCr>& Palette();

 private:
  struct Band {
    double top_rad;
    uint8_t cls;
  };
  int num_classes_;
  double column_width_rad_;
  std::vector<std::vector<Band>> columns_;  // bands sorted by top elevation, bottom to top
};

// Helpers the tests share. Half the ERS-7 resolution with the same opening angle keeps the
// tests fast.
CameraIntrinsics SmallCamera();
// Sector options for SmallCamera: scan-lines every 2 pixels, 30 samples make a sector visible.
SectorFeatureOptions SmallOptions();
// Learns a model of `scene` on its spot by turning the body in 3-degree steps with the head at
// pan -50, 0 and 50 degrees; the reference frame is the scene's.
PanoramaModel LearnSmall(const SyntheticPanorama& scene);
// Features of a view taken by a robot whose true heading in the scene is `heading_deg`, head
// panned by `pan_deg`, with the sectors in the robot's own body frame (reference heading 0).
FrameFeatures ViewSmall(const SyntheticPanorama& scene, double heading_deg, double pan_deg);

}  // namespace panoloc::core::testing

#endif  // PANOLOC_CORE_TESTING_SYNTHETIC_PANORAMA_H_
