#ifndef PANOLOC_CORE_TESTING_STAGE_MAIN_H_
#define PANOLOC_CORE_TESTING_STAGE_MAIN_H_

// A main for the benchmark programs that also runs one named stage a fixed number of times, for
// instruction counts under callgrind (deterministic, unlike timings on a shared machine):
//
//   valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*RunStageMeasured*'
//       PROGRAM --stage=NAME --stage_iterations=N
//
// counts only the N measured calls (after one unmeasured warm-up call that builds the fixtures);
// instructions per call = callgrind's total / N. Without --stage, StageMain returns
// `benchmark_main(argc, argv)` (the program's Google Benchmark main: core may not include
// benchmark's header); --list_stages prints the stages' names.

#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <string>

namespace panoloc::core::testing {

inline std::map<std::string, std::function<void()>>& Stages() {
  static auto* stages = new std::map<std::string, std::function<void()>>();
  return *stages;
}

// Registers a stage at static initialisation: `static StageRegistration r("name", fn);`.
struct StageRegistration {
  StageRegistration(const std::string& name, std::function<void()> fn) {
    Stages()[name] = std::move(fn);
  }
};

[[gnu::noinline]] inline void RunStageMeasured(const std::function<void()>& stage, int n) {
  for (int i = 0; i < n; ++i) stage();
}

inline int StageMain(int argc, char** argv, int (*benchmark_main)(int, char**)) {
  std::string stage;
  int iterations = 10;
  bool list = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--stage=", 0) == 0) stage = a.substr(8);
    if (a.rfind("--stage_iterations=", 0) == 0) iterations = std::atoi(a.c_str() + 19);
    if (a == "--list_stages") list = true;
  }
  if (list) {
    for (const auto& [name, fn] : Stages()) std::printf("%s\n", name.c_str());
    return 0;
  }
  if (!stage.empty()) {
    auto it = Stages().find(stage);
    if (it == Stages().end()) {
      std::fprintf(stderr, "unknown stage '%s' (--list_stages lists them)\n", stage.c_str());
      return 2;
    }
    if (iterations < 1) {
      std::fprintf(stderr, "--stage_iterations must be >= 1\n");
      return 2;
    }
    it->second();  // warm-up: fixtures, buffers
    RunStageMeasured(it->second, iterations);
    std::printf("stage %s: %d measured calls\n", stage.c_str(), iterations);
    return 0;
  }
  return benchmark_main(argc, argv);
}

}  // namespace panoloc::core::testing

#endif  // PANOLOC_CORE_TESTING_STAGE_MAIN_H_
