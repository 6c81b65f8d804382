// Google Benchmark timings of the filters beyond the paper: the Monte Carlo update
// with every spot every frame, its prediction, and the heading filter.
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <numbers>
#include <utility>
#include <vector>

#include "core/appearance_model.h"
#include "core/bearing_refinement.h"
#include "core/heading_filter.h"
#include "core/internal/seeded_random.h"
#include "core/mcl.h"
#include "core/sector_features.h"
#include "core/spot_depth.h"
#include "core/testing/stage_main.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A V-shaped alignment cost curve peaked at `rotation_deg`, with noise.
std::vector<double> Curve(double rotation_deg, internal::SeededRandom* rng) {
  std::vector<double> c(kNumSectors);
  for (int k = 0; k < kNumSectors; ++k) {
    double d = std::fmod(std::abs(k - rotation_deg / kSectorWidthDeg), double{kNumSectors});
    d = std::min(d, kNumSectors - d);
    c[k] = -600.0 - 400.0 * d + 10.0 * rng->Normal();
  }
  return c;
}

struct MclFixture {
  AppearanceModel model;
  std::vector<std::vector<double>> curves;
  std::vector<MclMeasurement> measurements;

  explicit MclFixture(int spots) {
    internal::SeededRandom rng(1);
    const Eigen::Vector2d truth(0.2, -0.3);
    for (int s = 0; s < spots; ++s) {
      const Eigen::Vector2d p(1.2 * std::cos(s * 2 * std::numbers::pi / spots),
                              1.2 * std::sin(s * 2 * std::numbers::pi / spots));
      curves.push_back(Curve(40.0 + 3.0 * rng.Normal(), &rng));
      MclMeasurement m;
      m.spot_position = p;
      m.confidence = model.ExpectedConfidence((p - truth).norm());
      m.snr = 1.0 / (1.0 - m.confidence);
      m.appearance = &model;
      measurements.push_back(m);
    }
    for (int s = 0; s < spots; ++s) measurements[s].offset_log_likelihood = curves[s];
  }
};

MapBounds Room() {
  MapBounds b;
  b.min = Eigen::Vector2d(-1.5, -1.5);
  b.max = Eigen::Vector2d(1.5, 1.5);
  return b;
}

// One frame's measurement update (weighting, recovery, resampling when due).
void BM_MclUpdate(benchmark::State& state) {
  const MclFixture f(static_cast<int>(state.range(1)));
  MclOptions o;
  o.num_particles = static_cast<int>(state.range(0));
  MonteCarloLocalizer mcl(o);
  mcl.Initialize(Room());
  for (auto _ : state) {
    mcl.Predict(Eigen::Vector3d(0.0, 0.0, 0.0));  // no motion: measures Update alone
    benchmark::DoNotOptimize(mcl.Update(f.measurements));
  }
  state.SetItemsProcessed(state.iterations() * state.range(0) * state.range(1));
}
BENCHMARK(BM_MclUpdate)
    ->Args({500, 4})
    ->Args({500, 20})
    ->Args({2000, 20})
    ->Unit(benchmark::kMicrosecond);

// MclFixture's measurements with the parallax measurement: 13 observed sectors (a 57-degree
// view) per spot, random correlations, every sector at 2.5 m; `scaled`: read at the scale of
// the view (the same matrix at every kParallaxScales).
struct ParallaxFixture : MclFixture {
  SectorDepths depths;
  Eigen::MatrixXf corr = Eigen::MatrixXf(13, kNumSectors);
  std::vector<int> sectors = std::vector<int>(13);
  std::vector<Eigen::MatrixXf> scaled;

  ParallaxFixture(int spots, bool scale) : MclFixture(spots) {
    internal::SeededRandom rng(2);
    depths.depth_m.fill(2.5);
    depths.seen.fill(true);
    for (Eigen::Index i = 0; i < corr.rows(); ++i) {
      for (int k = 0; k < kNumSectors; ++k) {
        corr(i, k) = static_cast<float>(0.2 + 0.1 * rng.Uniform());
      }
    }
    for (int i = 0; i < 13; ++i) sectors[i] = 10 + i;
    scaled.assign(kParallaxScales.size(), corr);
    for (MclMeasurement& m : measurements) {
      m.sector_correlation = &corr;
      m.observed_sectors = sectors;
      m.depths = &depths;
      if (scale) m.scaled_correlation = scaled;
    }
  }
};

// One frame's update with the parallax measurement; the third argument 1: the scaled reading.
void BM_MclUpdateParallax(benchmark::State& state) {
  const ParallaxFixture f(static_cast<int>(state.range(1)), state.range(2) != 0);
  MclOptions o;
  o.num_particles = static_cast<int>(state.range(0));
  // Third argument 2: the scaled reading and the confidence term while the set is spread
  // (panoloc-eval's best; the set over the whole room stays spread, so the term
  // is added on every update: the worst case).
  if (state.range(2) == 2) o.parallax_confidence_above_spread_m = 0.3;
  MonteCarloLocalizer mcl(o);
  mcl.Initialize(Room());
  for (auto _ : state) {
    mcl.Predict(Eigen::Vector3d(0.0, 0.0, 0.0));
    benchmark::DoNotOptimize(mcl.Update(f.measurements));
  }
  state.SetItemsProcessed(state.iterations() * state.range(0) * state.range(1));
}
BENCHMARK(BM_MclUpdateParallax)
    ->Args({500, 4, 0})
    ->Args({500, 4, 1})
    ->Args({500, 4, 2})
    ->Args({500, 20, 0})
    ->Args({500, 20, 1})
    ->Args({500, 20, 2})
    ->Unit(benchmark::kMicrosecond);

// One learning-scan frame of the daemon's heading fit at a known position
// (PositionEstimator::FitHeadingAt): the parallax measurement against `spots` spots scored at
// 360 headings (first argument), one frame a call; the fit makes one call per kept frame.
void BM_MclScorePoses(benchmark::State& state) {
  const ParallaxFixture f(static_cast<int>(state.range(1)), false);
  std::vector<Eigen::Vector3d> poses;
  for (int k = 0; k < state.range(0); ++k)
    poses.push_back({0.2, -0.3, k * 2 * std::numbers::pi / state.range(0)});
  std::vector<double> ll(poses.size());
  MonteCarloLocalizer mcl;
  for (auto _ : state) {
    std::fill(ll.begin(), ll.end(), 0.0);
    mcl.ScorePoses(f.measurements, poses, ll);
    benchmark::DoNotOptimize(ll.data());
  }
  state.SetItemsProcessed(state.iterations() * state.range(0) * state.range(1));
}
BENCHMARK(BM_MclScorePoses)
    ->Args({360, 2})
    ->Args({360, 3})
    ->Args({360, 20})
    ->Unit(benchmark::kMicrosecond);

void BM_MclPredict(benchmark::State& state) {
  MclOptions o;
  o.num_particles = static_cast<int>(state.range(0));
  MonteCarloLocalizer mcl(o);
  mcl.Initialize(Room());
  for (auto _ : state) mcl.Predict(Eigen::Vector3d(0.007, 0.001, 0.01));
}
BENCHMARK(BM_MclPredict)->Arg(500)->Unit(benchmark::kMicrosecond);

void BM_HeadingFilterPredictUpdate(benchmark::State& state) {
  internal::SeededRandom rng(2);
  const std::vector<double> curve = Curve(123.0, &rng);
  HeadingFilter f;
  for (auto _ : state) {
    f.Predict(0.6 * kDeg);
    benchmark::DoNotOptimize(f.Update(curve, 0.0, 10.0));
  }
}
BENCHMARK(BM_HeadingFilterPredictUpdate)->Unit(benchmark::kMicrosecond);

void BM_BearingModes(benchmark::State& state) {
  internal::SeededRandom rng(3);
  const std::vector<double> curve = Curve(77.0, &rng);
  std::vector<BearingMode> modes;
  const BearingRefinementOptions o;
  for (auto _ : state) {
    BearingModes(curve, 2.0, o, &modes);
    benchmark::DoNotOptimize(modes.data());
  }
}
BENCHMARK(BM_BearingModes);

// MCL's update with the parallax measurement (500 particles, 4 / 20 spots) and the heading
// filter's step, for instruction counts (core/testing/stage_main.h).
void MclParallaxStage(int spots) {
  static std::map<int, std::pair<ParallaxFixture*, MonteCarloLocalizer*>> states;
  auto it = states.find(spots);
  if (it == states.end()) {
    auto* mcl = new MonteCarloLocalizer(MclOptions{});
    mcl->Initialize(Room());
    it = states.emplace(spots, std::make_pair(new ParallaxFixture(spots, false), mcl)).first;
  }
  it->second.second->Predict(Eigen::Vector3d(0.0, 0.0, 0.0));
  benchmark::DoNotOptimize(it->second.second->Update(it->second.first->measurements));
}
const testing::StageRegistration stage_mcl_parallax_4("mcl_update_parallax_4",
                                                      [] { MclParallaxStage(4); });
const testing::StageRegistration stage_mcl_parallax_20("mcl_update_parallax_20",
                                                       [] { MclParallaxStage(20); });
const testing::StageRegistration stage_heading_filter("heading_filter", [] {
  static HeadingFilter* f = new HeadingFilter();
  static std::vector<double>* curve = [] {
    internal::SeededRandom rng(2);
    return new std::vector<double>(Curve(123.0, &rng));
  }();
  f->Predict(0.6 * kDeg);
  benchmark::DoNotOptimize(f->Update(*curve, 0.0, 10.0));
});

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
