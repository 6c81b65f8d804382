// panorama_demo: the core pipeline end to end on a synthetic panorama, without a robot.
// Calibrates colours by EM on sampled pixels, learns the spot by turning head and body, then
// prints the bearing found for rotated views.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <string>

#include "core/alignment.h"
#include "core/color_calibration.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"
#include "core/testing/synthetic_panorama.h"

using namespace panoloc::core;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

void Usage() {
  std::printf(
      "usage: panorama_demo [--seed N] [--noise STD]\n"
      "Learns a seeded synthetic 360-degree scene with the paper's method (EM colour classes,\n"
      "80 sectors of colour transitions) and prints the bearing it finds for rotated views.\n");
}
}  // namespace

int main(int argc, char** argv) {
  uint32_t seed = 42;
  double noise = 4.0;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
      Usage();
      return 0;
    } else if (!std::strcmp(argv[i], "--seed") && i + 1 < argc) {
      seed = static_cast<uint32_t>(std::stoul(argv[++i]));
    } else if (!std::strcmp(argv[i], "--noise") && i + 1 < argc) {
      noise = std::stod(argv[++i]);
    } else {
      std::fprintf(stderr, "panorama_demo: unknown argument '%s' (try --help)\n", argv[i]);
      return 1;
    }
  }
  const CameraIntrinsics cam;
  const testing::SyntheticPanorama scene(seed);
  uint32_t frame_seed = 1;

  // 1. Calibration: pixels from a head sweep, EM into 10 classes, lookup table.
  std::vector<Eigen::Vector3d> samples;
  for (double pan = -90; pan <= 90; pan += 30) {
    JointState j;
    j.head_pan = pan * kDeg;
    const ViewGeometry g = ViewGeometry::FromJoints(cam, j, 0.0);
    AppendPixelSamples(scene.RenderImage(g, 0.0, noise, frame_seed++), 37, &samples);
  }
  ColorClusteringOptions clustering;
  const GaussianMixture mixture = FitGaussianMixture(samples, clustering);
  const ColorTable table(mixture);
  std::printf("calibrated: %zu pixels, %d classes, EM %d iterations, log-likelihood %.3f\n",
              samples.size(), table.num_classes(), mixture.iterations, mixture.mean_log_likelihood);

  // 2. Learning: the body turns on the spot while the head sweeps.
  const SectorFeatureOptions fo;
  PanoramaModel model;
  int frames = 0;
  for (double heading = 0; heading < 360; heading += 4.0) {
    for (double pan : {-60.0, 0.0, 60.0}) {
      JointState j;
      j.head_pan = pan * kDeg;
      const ViewGeometry g = ViewGeometry::FromJoints(cam, j, heading * kDeg);
      model.Add(
          ExtractSectorFeatures(scene.RenderImage(g, 0.0, noise, frame_seed++), table, g, fo));
      ++frames;
    }
  }
  int min_seen = 65535;
  for (int s = 0; s < kNumSectors; ++s) min_seen = std::min<int>(min_seen, model.times_seen(s));
  std::printf("learned: %d frames, every sector seen at least %d times\n", frames, min_seen);

  // 3. Localization: views with the robot turned by known angles.
  const AlignmentOptions ao;
  const MatchModel match(model, ao);
  std::printf("%10s %10s %8s %6s\n", "true_deg", "found_deg", "err_deg", "snr");
  double worst = 0;
  for (double truth : {0.0, 13.5, 45.0, 90.0, 137.0, 180.0, -100.0, -31.5}) {
    const ViewGeometry g = ViewGeometry::FromJoints(cam, JointState{}, 0.0);
    const FrameFeatures f = ExtractSectorFeatures(
        scene.RenderImage(g, truth * kDeg, noise, frame_seed++), table, g, fo);
    const AlignmentResult r = Align(f, match, ao, false);
    const double err = WrapDeg(r.rotation_deg - truth);
    worst = std::max(worst, std::abs(err));
    std::printf("%10.1f %10.1f %8.1f %6.2f\n", truth, r.rotation_deg, err, r.snr);
  }
  std::printf("largest error %.1f degrees (one sector is %.1f)\n", worst, kSectorWidthDeg);
  return worst <= kSectorWidthDeg ? 0 : 2;
}
