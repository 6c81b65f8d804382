// Google Benchmark timings of the per-frame pipeline (issue: paper budget 16 ms a frame on the
// Aibo's 576 MHz CPU, 6 ms of it from image to sectors, one spot matched per frame).
#include <benchmark/benchmark.h>

#include <map>
#include <numbers>

#include "core/alignment.h"
#include "core/color_calibration.h"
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

}  // namespace
}  // namespace panoloc::core

BENCHMARK_MAIN();
