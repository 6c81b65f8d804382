// Rendering speed of one ERS-7 frame (416 x 320) in the built-in worlds.
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>
#include <string>

#include "core/testing/stage_main.h"
#include "sim/fake_robot.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "sim/world.h"

namespace panoloc::sim {
namespace {

void RenderFrame(benchmark::State& state, const char* world_name) {
  auto world = BuiltinWorld(world_name);
  const core::CameraIntrinsics intrinsics;
  Renderer renderer(world, intrinsics);
  const auto start = world->FindPose("start");
  core::JointState joints;
  core::YCbCrImage image;
  RenderSettings settings;
  settings.noise_std = 2.0;
  int i = 0;
  for (auto _ : state) {
    // A new heading every frame, so that nothing is cached between frames.
    const double heading = 0.1 * i;
    settings.noise_seed = static_cast<uint64_t>(i++);
    const CameraPose pose =
        CameraPoseInWorld(RobotGeometry(), start->x_m, start->y_m, heading, joints);
    renderer.Render(pose, settings, &image);
    benchmark::DoNotOptimize(image.data.data());
  }
  state.SetItemsProcessed(state.iterations());
}

void FakeRobotStep(benchmark::State& state) {
  auto world = BuiltinWorld("living_room");
  const auto start = world->FindPose("start");
  FakeRobot robot(world, FakeRobotOptions(), {start->x_m, start->y_m, start->heading_rad});
  robot.SetWalk(0.0, 1.0);
  robot.SetHeadTarget(1.5, 0.2, 0.0);
  for (auto _ : state) {
    SimFrame frame = robot.Step();
    benchmark::DoNotOptimize(frame.image.data.data());
  }
}

BENCHMARK_CAPTURE(RenderFrame, tiny, "tiny")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(RenderFrame, living_room, "living_room")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(RenderFrame, childs_room, "childs_room")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(RenderFrame, office, "office")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(RenderFrame, robocup_field, "robocup_field")->Unit(benchmark::kMillisecond);
BENCHMARK(FakeRobotStep)->Unit(benchmark::kMillisecond);

// One frame as RenderFrame renders it, for instruction counts (core/testing/stage_main.h).
struct RenderStage {
  std::shared_ptr<const World> world;
  Renderer renderer;
  CameraPose pose;
  core::YCbCrImage image;
  int i = 0;
  explicit RenderStage(const char* name)
      : world(BuiltinWorld(name)), renderer(world, core::CameraIntrinsics()) {}
  void Step() {
    const auto start = world->FindPose("start");
    RenderSettings settings;
    settings.noise_std = 2.0;
    settings.noise_seed = static_cast<uint64_t>(i);
    pose =
        CameraPoseInWorld(RobotGeometry(), start->x_m, start->y_m, 0.1 * i++, core::JointState{});
    renderer.Render(pose, settings, &image);
    benchmark::DoNotOptimize(image.data.data());
  }
};

const core::testing::StageRegistration stage_render_living_room("render_living_room", [] {
  static RenderStage* s = new RenderStage("living_room");
  s->Step();
});
const core::testing::StageRegistration stage_render_robocup_field("render_robocup_field", [] {
  static RenderStage* s = new RenderStage("robocup_field");
  s->Step();
});

}  // namespace
}  // namespace panoloc::sim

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
