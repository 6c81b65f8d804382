// Google Benchmark timings of the per-frame pipeline (issue: paper budget 16 ms a frame on the
// Aibo's 576 MHz CPU, 6 ms of it from image to sectors, one spot matched per frame).
#include <benchmark/benchmark.h>

#include <map>
#include <numbers>

#include "core/alignment.h"
#include "core/color_calibration.h"
#include "core/drift_correction.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"
#include "core/spot_depth.h"
#include "core/testing/synthetic_panorama.h"
#include "core/testing/textured_room.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A colour table whose classes sit on the synthetic panorama's palette.
ColorTable PaletteTable() {
  GaussianMixture mix;
  for (const YCbCr& c : testing::SyntheticPanorama::Palette()) {
    ColorClass k;
    k.mean = Eigen::Vector3d(c.y, c.cb, c.cr);
    k.covariance = Eigen::Matrix3d::Identity() * 100.0;
    k.weight = 0.1;
    mix.classes.push_back(k);
  }
  return ColorTable(mix);
}

struct Fixture {
  CameraIntrinsics cam;
  testing::SyntheticPanorama scene{42};
  ColorTable table = PaletteTable();
  SectorFeatureOptions features;
  AlignmentOptions align;
  YCbCrImage frame;
  ViewGeometry geometry = ViewGeometry::FromJoints(cam, JointState{}, 0.0);
  std::vector<MatchModel> models;

  Fixture() {
    frame = scene.RenderImage(geometry, 0.7, 3.0, 1);
    // Learn one model on the scene; the other "spots" are models of other scenes.
    for (uint32_t seed = 42; seed < 62; ++seed) {
      testing::SyntheticPanorama s(seed);
      PanoramaModel m;
      CameraIntrinsics small = cam;
      small.width = 208;
      small.height = 160;
      SectorFeatureOptions o = features;
      o.scanline_spacing_px = 2;
      o.min_samples_per_sector = 30;
      for (double h = 0; h < 360; h += 6) {
        const ViewGeometry g = ViewGeometry::FromJoints(small, JointState{}, h * kDeg);
        m.Add(ExtractSectorFeatures(s.RenderClasses(g, 0.0), g, o));
      }
      models.emplace_back(m, align);
    }
  }
};

Fixture& GetFixture() {
  static Fixture* f = new Fixture();
  return *f;
}

void BM_SegmentFrame(benchmark::State& state) {
  Fixture& f = GetFixture();
  for (auto _ : state) benchmark::DoNotOptimize(f.table.Segment(f.frame));
}
BENCHMARK(BM_SegmentFrame)->Unit(benchmark::kMicrosecond);

void BM_SectorFeatures(benchmark::State& state) {
  Fixture& f = GetFixture();
  for (auto _ : state) {
    benchmark::DoNotOptimize(ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features));
  }
}
BENCHMARK(BM_SectorFeatures)->Unit(benchmark::kMicrosecond);

void BM_MatchOneModel(benchmark::State& state) {
  Fixture& f = GetFixture();
  const FrameFeatures feats = ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features);
  for (auto _ : state) {
    benchmark::DoNotOptimize(Align(feats, f.models[0], f.align, /*keep_matrix=*/false));
  }
}
BENCHMARK(BM_MatchOneModel)->Unit(benchmark::kMicrosecond);

void BM_BuildMatchModel(benchmark::State& state) {
  PanoramaModel m;
  const AlignmentOptions align;
  for (auto _ : state) benchmark::DoNotOptimize(MatchModel(m, align));
}
BENCHMARK(BM_BuildMatchModel)->Unit(benchmark::kMicrosecond);

// A whole frame: image to sectors once, then alignment against N learned spots.
void BM_FrameAgainstSpots(benchmark::State& state) {
  Fixture& f = GetFixture();
  const int n = static_cast<int>(state.range(0));
  for (auto _ : state) {
    const FrameFeatures feats = ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features);
    for (int i = 0; i < n; ++i) {
      benchmark::DoNotOptimize(Align(feats, f.models[i], f.align, /*keep_matrix=*/false));
    }
  }
}
BENCHMARK(BM_FrameAgainstSpots)->Arg(1)->Arg(4)->Arg(20)->Unit(benchmark::kMicrosecond);

// What the view-scaled parallax measurement adds per frame for N spots: the frame's sectors
// rescaled at the five kParallaxScales, and one correlation matrix per scale and spot.
void BM_ScaledCorrelations(benchmark::State& state) {
  Fixture& f = GetFixture();
  const int n = static_cast<int>(state.range(0));
  const FrameFeatures feats = ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features);
  for (auto _ : state) {
    const std::vector<SectorSignature> sigs =
        RescaledSignatures(feats, kParallaxScales, f.features);
    for (int i = 0; i < n; ++i) {
      benchmark::DoNotOptimize(ScaledCorrelations(sigs, kParallaxScales.size(), f.models[i]));
    }
  }
}
BENCHMARK(BM_ScaledCorrelations)->Arg(4)->Arg(20)->Unit(benchmark::kMicrosecond);

// Work done once when the spots change (MCL's parallax measurement): N spots in the textured
// test room (4: about 1.2 m apart; more: on a grid 0.5 m apart), every later frame turned by 2
// degrees more; the sector depths, and the frames' refinement before them.
struct DepthFixture {
  std::vector<PanoramaModel> models;
  std::vector<SpotView> views;
  explicit DepthFixture(int n) {
    const testing::TexturedRoom room = testing::TexturedRoom::Irregular();
    std::vector<Eigen::Vector2d> at = {{-0.6, -0.5}, {0.7, -0.4}, {0.5, 0.7}, {-0.5, 0.6}};
    if (n > 4) {
      at.clear();
      for (int j = 0; j < n; ++j) at.emplace_back(-0.75 + 0.5 * (j % 4), -0.75 + 0.5 * (j / 4));
    }
    for (const auto& p : at) models.push_back(room.LearnSpot(p, 0.0));
    for (size_t j = 0; j < at.size(); ++j) {
      views.push_back({at[j], j == 0 ? 0.0 : 2.0 * kDeg * j, &models[j]});
    }
  }
};

const DepthFixture& Depths(int n) {
  static std::map<int, DepthFixture> fixtures;
  auto it = fixtures.find(n);
  if (it == fixtures.end()) it = fixtures.emplace(n, DepthFixture(n)).first;
  return it->second;
}

void BM_EstimateSectorDepths(benchmark::State& state) {
  const DepthFixture& f = Depths(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(EstimateSectorDepths(f.views));
}
BENCHMARK(BM_EstimateSectorDepths)->Arg(4)->Arg(12)->Unit(benchmark::kMillisecond);

void BM_RefineSpotFrames(benchmark::State& state) {
  const DepthFixture& f = Depths(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(RefineSpotFrames(f.views));
}
BENCHMARK(BM_RefineSpotFrames)->Arg(4)->Arg(12)->Unit(benchmark::kMillisecond);

// Work done once at the end of a learning scan (method best): the loop closure alone (arg 0)
// and with the smoother (arg 1), on a scan shaped like the fake robot's: 30 frames a second
// while the body turns 370 degrees at 20 degrees/s (555 frames) and the head sweeps +-75 degrees
// at 90 degrees/s, with a drift of 4 degrees over the turn.
struct ScanFixture {
  ScanGeometry geometry;
  std::vector<ScanFrame> frames;
  ScanFixture() {
    geometry.intrinsics.width = 208;
    geometry.intrinsics.height = 160;
    const testing::SyntheticPanorama scene(7);
    double pan = 0.0, pan_step = 3.0;
    for (double turned = 0.0; turned <= 370.0 + 1e-9; turned += 20.0 / 30.0) {
      ScanFrame f;
      f.joints.head_pan = pan * kDeg;
      f.turned_rad = turned * kDeg;
      const double error = 4.0 * turned / 370.0 * kDeg;
      f.odom_heading_rad = turned * kDeg + error;
      const ViewGeometry view =
          ViewGeometry::FromJoints(geometry.intrinsics, f.joints, f.odom_heading_rad);
      f.classes = scene.RenderClasses(view, -error);
      frames.push_back(std::move(f));
      if (std::abs(pan + pan_step) > 75.0) pan_step = -pan_step;
      pan += pan_step;
    }
  }
};

void BM_CorrectScanDrift(benchmark::State& state) {
  static const ScanFixture* f = new ScanFixture();
  DriftCorrectionOptions o;
  o.smooth = state.range(0) != 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(CorrectScanDrift(f->frames, f->geometry, 0.0, 0.0, o));
  }
}
BENCHMARK(BM_CorrectScanDrift)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace panoloc::core

BENCHMARK_MAIN();
