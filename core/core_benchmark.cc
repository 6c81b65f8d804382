// Google Benchmark timings of the per-frame pipeline (issue: paper budget 16 ms a frame on the
// Aibo's 576 MHz CPU, 6 ms of it from image to sectors, one spot matched per frame).
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <numbers>
#include <string>

#include "core/alignment.h"
#include "core/appearance_model.h"
#include "core/bearing_refinement.h"
#include "core/color_calibration.h"
#include "core/drift_correction.h"
#include "core/heading_filter.h"
#include "core/localizer.h"
#include "core/mcl.h"
#include "core/panorama_model.h"
#include "core/parallax_bearing.h"
#include "core/sector_features.h"
#include "core/spot_depth.h"
#include "core/testing/stage_main.h"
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

  Fixture() { frame = scene.RenderImage(geometry, 0.7, 3.0, 1); }

  // Spot i's match model, learned on first use (so that a stage without models does not pay for
  // them under callgrind): spot 0 on the frame's scene, the others on other scenes.
  const MatchModel& Model(int i) {
    for (uint32_t seed = 42 + static_cast<uint32_t>(models.size()); seed <= 42u + i; ++seed) {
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
    return models[i];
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
    benchmark::DoNotOptimize(Align(feats, f.Model(0), f.align, /*keep_matrix=*/false));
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
      benchmark::DoNotOptimize(Align(feats, f.Model(i), f.align, /*keep_matrix=*/false));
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
      benchmark::DoNotOptimize(ScaledCorrelations(sigs, kParallaxScales.size(), f.Model(i)));
    }
  }
}
BENCHMARK(BM_ScaledCorrelations)->Arg(4)->Arg(20)->Unit(benchmark::kMicrosecond);

// Min-warping on a pooled head sweep (N sectors of the textured test room, a metre from the
// spot): the search over 36 step directions and 80 rotations of one frame's Update.
void BM_ParallaxBearing(benchmark::State& state) {
  const testing::TexturedRoom room = testing::TexturedRoom::Irregular();
  const MatchModel model(room.LearnSpot({0.0, 0.0}), AlignmentOptions{});
  const double fov = state.range(0) * kSectorWidthDeg * kDeg;
  const FrameFeatures f = room.View({1.0, 0.0, 0.3}, 0.0, fov, 5);
  for (auto _ : state) {
    ParallaxBearingTracker tracker(ParallaxBearingOptions{});
    benchmark::DoNotOptimize(tracker.Update(f, model));
  }
}
BENCHMARK(BM_ParallaxBearing)->Arg(53)->Arg(80)->Unit(benchmark::kMicrosecond);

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
BENCHMARK(BM_RefineSpotFrames)->Arg(4)->Arg(12)->Arg(20)->Unit(benchmark::kMillisecond);

// The incremental refinement when the N-th spot is added: the others hold their frames.
void BM_RefineSpotFramesAddingOne(benchmark::State& state) {
  const DepthFixture& f = Depths(static_cast<int>(state.range(0)));
  std::vector<SpotView> views = f.views;
  for (size_t j = 0; j + 1 < views.size(); ++j) views[j].hold_frame = true;
  for (auto _ : state) benchmark::DoNotOptimize(RefineSpotFrames(views));
}
BENCHMARK(BM_RefineSpotFramesAddingOne)->Arg(9)->Arg(20)->Unit(benchmark::kMillisecond);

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

// The daemon's default localization of one frame (panolocd with position_method mcl,
// daemon/position_estimator.cc and Engine::LocalizeStep), rebuilt from core so that it is
// measured here: the frame's sectors aligned against every spot (with the correlation matrix),
// MCL's prediction and update with the parallax measurement (two or more spots; one spot: the
// bearing curve), each spot's refined bearing and the heading filter's step. Spots in the
// textured test room (1: at the origin; 4: about 1.2 m apart; 20: a 5 x 4 grid 0.5 m apart),
// their true sector depths; the robot walks a circle of 0.6 m radius, 57-degree view, one of 36
// frames a call.
struct DaemonFixture {
  testing::TexturedRoom room = testing::TexturedRoom::Irregular();
  std::vector<std::shared_ptr<const PanoramaModel>> panoramas;
  std::vector<SectorDepths> depths;
  std::vector<AppearanceModel> appearance;
  std::vector<Eigen::Vector2d> at;
  std::unique_ptr<Localizer> localizer;
  MonteCarloLocalizer mcl{[] {
    MclOptions o;  // the daemon's MclEstimatorOptions::mcl
    o.max_random_fraction = 0.03;
    o.alpha_fast = 0.1;
    return o;
  }()};
  HeadingFilter heading;
  std::vector<FrameFeatures> frames;
  std::vector<Eigen::Vector3d> odometry;
  std::vector<MclMeasurement> measurements;
  std::vector<BearingMode> spot_modes, frame_modes;
  size_t next = 0;

  explicit DaemonFixture(int n) {
    if (n == 1) at = {{0.0, 0.0}};
    if (n == 4) at = {{-0.6, -0.5}, {0.7, -0.4}, {0.5, 0.7}, {-0.5, 0.6}};
    if (n == 20) {
      for (int j = 0; j < n; ++j) at.emplace_back(-1.0 + 0.5 * (j % 5), -0.75 + 0.5 * (j / 5));
    }
    AppearanceParams p;  // the daemon's ScaledDefaultAppearance at self confidence 0.5
    p.confidence = Eigen::Vector3d(0.5, 0.0, -0.1);
    p.confidence_spread = Eigen::Vector3d(0.15, 0.0, 0.0);
    p.bearing_sigma_deg = Eigen::Vector3d(2.0, 0.0, 30.0);
    std::vector<LocalizerSpot> spots;
    for (size_t j = 0; j < at.size(); ++j) {
      auto model = std::make_shared<PanoramaModel>(room.LearnSpot(at[j], 0.0));
      panoramas.push_back(model);
      LocalizerSpot s;
      s.name = "spot" + std::to_string(j);
      s.position = at[j];
      s.self_confidence = 0.5;
      s.model = std::make_shared<MatchModel>(*model, AlignmentOptions{});
      s.panorama = model;
      spots.push_back(s);
      appearance.emplace_back(p);
      if (at.size() >= 2) {
        SectorDepths d;
        for (int k = 0; k < kNumSectors; ++k) {
          d.depth_m[k] = room.SectorDepth(at[j], 0.0, k);
          d.seen[k] = d.measured[k] = true;
        }
        d.num_measured = kNumSectors;
        depths.push_back(d);
      }
    }
    LocalizerOptions lo;
    lo.keep_sector_correlation = true;
    localizer = std::make_unique<Localizer>(lo, spots);
    MapBounds b;
    b.min = b.max = at.front();
    for (const auto& q : at) b.min = b.min.cwiseMin(q), b.max = b.max.cwiseMax(q);
    b.min -= Eigen::Vector2d::Constant(0.5);
    b.max += Eigen::Vector2d::Constant(0.5);
    mcl.Initialize(b);
    constexpr int kFrames = 36;
    for (int i = 0; i < kFrames; ++i) {
      const double a = 2.0 * std::numbers::pi * i / kFrames;
      const Eigen::Vector3d pose(0.6 * std::cos(a), 0.1 + 0.6 * std::sin(a),
                                 a + 0.5 * std::numbers::pi);
      // The odometry frame is the map frame turned by 0.3 rad.
      odometry.emplace_back(pose.x(), pose.y(), pose.z() + 0.3);
      frames.push_back(room.View(pose, pose.z() + 0.3, 57.0 * kDeg));
    }
  }

  void Step() {
    const size_t i = next;
    const size_t prev = (i + frames.size() - 1) % frames.size();
    next = (next + 1) % frames.size();
    const double odom_heading = odometry[i].z();
    const LocalizationResult r = localizer->Update(frames[i], odom_heading);
    mcl.Predict(OdometryDelta(odometry[prev], odometry[i]));
    measurements.clear();
    for (const SpotMatch& m : r.matches) {
      if (!m.valid) continue;
      MclMeasurement z;
      z.spot_position = at[m.spot];
      z.offset_log_likelihood = m.offset_log_likelihood;
      z.snr = m.snr;
      z.odom_heading_rad = odom_heading;
      z.confidence = m.confidence;
      z.appearance = &appearance[m.spot];
      if (!depths.empty()) {
        z.sector_correlation = &m.sector_correlation;
        z.observed_sectors = m.observed_sectors;
        z.depths = &depths[m.spot];
      }
      measurements.push_back(z);
    }
    if (!measurements.empty()) mcl.Update(measurements);
    benchmark::DoNotOptimize(mcl.Estimate());
    // Engine::LocalizeStep's refined bearings and Engine::HeadingFilterStep.
    const BearingRefinementOptions& bearing = heading.options().bearing;
    double total = 0.0;
    for (const SpotMatch& m : r.matches) {
      if (!m.valid) continue;
      benchmark::DoNotOptimize(RefineBearing(m.offset_log_likelihood, m.snr, bearing));
      if (m.confidence > 0) total += m.confidence;
    }
    heading.Predict(WrapRad(odom_heading - odometry[prev].z()));
    if (!(total > 0)) return;
    frame_modes.clear();
    double ratio = 0.0;
    for (const SpotMatch& m : r.matches) {
      if (!m.valid || !(m.confidence > 0)) continue;
      const double w = m.confidence / total;
      ratio += w * heading.PredictiveRatio(m.offset_log_likelihood, odom_heading,
                                           bearing.temperature, m.snr);
      BearingModes(m.offset_log_likelihood, m.snr, bearing, &spot_modes);
      for (BearingMode mode : spot_modes) {
        mode.weight *= w;
        frame_modes.push_back(mode);
      }
    }
    benchmark::DoNotOptimize(ratio);
    heading.UpdateWithModes(frame_modes, odom_heading);
  }
};

DaemonFixture& Daemon(int n) {
  static std::map<int, DaemonFixture*> fixtures;
  auto it = fixtures.find(n);
  if (it == fixtures.end()) it = fixtures.emplace(n, new DaemonFixture(n)).first;
  return *it->second;
}

void BM_DaemonLocalization(benchmark::State& state) {
  DaemonFixture& f = Daemon(static_cast<int>(state.range(0)));
  for (auto _ : state) f.Step();
}
BENCHMARK(BM_DaemonLocalization)->Arg(1)->Arg(4)->Arg(20)->Unit(benchmark::kMicrosecond);

// The daemon's whole frame: image to sectors (colour segmentation and sector features of the
// 416 x 320 synthetic frame), then the localization above.
void DaemonFrame(int n) {
  Fixture& f = GetFixture();
  benchmark::DoNotOptimize(ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features));
  Daemon(n).Step();
}

void BM_DaemonFrame(benchmark::State& state) {
  for (auto _ : state) DaemonFrame(static_cast<int>(state.range(0)));
}
BENCHMARK(BM_DaemonFrame)->Arg(1)->Arg(4)->Arg(20)->Unit(benchmark::kMicrosecond);

// The same stages for instruction counts (core/testing/stage_main.h).
#define PANOLOC_STAGE(name, body) \
  const panoloc::core::testing::StageRegistration stage_##name(#name, [] { body; })
PANOLOC_STAGE(segment, benchmark::DoNotOptimize(GetFixture().table.Segment(GetFixture().frame)));
PANOLOC_STAGE(sector_features, {
  Fixture& f = GetFixture();
  benchmark::DoNotOptimize(ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features));
});
PANOLOC_STAGE(match_one, {
  Fixture& f = GetFixture();
  static const FrameFeatures feats =
      ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features);
  benchmark::DoNotOptimize(Align(feats, f.Model(0), f.align, /*keep_matrix=*/false));
});
void PaperFrame(int n) {
  Fixture& f = GetFixture();
  const FrameFeatures feats = ExtractSectorFeatures(f.frame, f.table, f.geometry, f.features);
  for (int i = 0; i < n; ++i) {
    benchmark::DoNotOptimize(Align(feats, f.Model(i), f.align, /*keep_matrix=*/false));
  }
}
PANOLOC_STAGE(paper_frame_1, PaperFrame(1));
PANOLOC_STAGE(paper_frame_4, PaperFrame(4));
PANOLOC_STAGE(paper_frame_20, PaperFrame(20));
PANOLOC_STAGE(daemon_localization_1, Daemon(1).Step());
PANOLOC_STAGE(daemon_localization_4, Daemon(4).Step());
PANOLOC_STAGE(daemon_localization_20, Daemon(20).Step());
// localization.bearing "warp": what it adds to the daemon's frame, one ParallaxBearingTracker
// per spot fed the frame (the daemon fixture's frames, in turn; 13 sectors each, pooled).
void WarpFrame(int n) {
  static std::map<int, std::vector<ParallaxBearingTracker>> trackers;
  static std::map<int, size_t> next;
  DaemonFixture& d = Daemon(n);
  auto& t = trackers[n];
  if (t.empty()) t.assign(d.at.size(), ParallaxBearingTracker(ParallaxBearingOptions{}));
  const size_t i = next[n];
  next[n] = (i + 1) % d.frames.size();
  for (size_t j = 0; j < t.size(); ++j) {
    benchmark::DoNotOptimize(t[j].Update(d.frames[i], *d.localizer->spots()[j].model));
  }
}
void BM_WarpFrame(benchmark::State& state) {
  for (auto _ : state) WarpFrame(static_cast<int>(state.range(0)));
}
BENCHMARK(BM_WarpFrame)->Arg(1)->Arg(4)->Unit(benchmark::kMicrosecond);
PANOLOC_STAGE(warp_frame_1, WarpFrame(1));
PANOLOC_STAGE(warp_frame_4, WarpFrame(4));
PANOLOC_STAGE(daemon_frame_1, DaemonFrame(1));
PANOLOC_STAGE(daemon_frame_4, DaemonFrame(4));
PANOLOC_STAGE(daemon_frame_20, DaemonFrame(20));

}  // namespace
}  // namespace panoloc::core

// Google Benchmark's main, for StageMain.
int BenchmarkMain(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

int main(int argc, char** argv) {
  return panoloc::core::testing::StageMain(argc, argv, BenchmarkMain);
}
