#ifndef PANOLOC_TOOLS_EVAL_ENGINE_RETURN_H_
#define PANOLOC_TOOLS_EVAL_ENGINE_RETURN_H_

// The return experiment driven through the daemon's own engine (daemon::EngineCore) in
// process, on the fake robot, stepped frame by frame: calibrate, learn the spots, memorize the
// target, then the kidnappings, each a go-to goal. A method here is a daemon configuration, so
// its figures are what panolocd does with that configuration.

#include <Eigen/Core>
#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "daemon/engine_core.h"
#include "sim/world.h"
#include "tools/eval/experiments.h"

namespace panoloc::eval {

struct EngineReturnSetup {
  std::string method;  // the samples' "method"
  daemon::EngineOptions options;
  std::string world;  // as daemon::SimRobotOptions::world
  uint32_t seed = 1;
  std::vector<Eigen::Vector2d> spots;  // world = map coordinates
  Eigen::Vector2d target = Eigen::Vector2d::Zero();
  std::vector<std::array<double, 3>> starts;  // kidnappings: x, y (m), heading (rad)
  double trial_s = 90.0;                      // robot seconds per go-to at most
  double recovered_within_m = 0.3;
  int recovered_hold_frames = 30;
};

// Appends one sample per kidnapping to `samples` (the keys of RunReturn's). Throws
// std::runtime_error when the engine refuses a step of the setup (naming it).
void RunReturnWithEngine(const EngineReturnSetup& setup, const ProgressFn& progress,
                         nlohmann::json* samples);

// The position estimate from several learned spots, through the same engine: calibrate at the
// first spot, learn every spot (the robot carried there keeping its heading, so that odometry
// sees no turn), then carry the robot to each query pose (a kidnapping) and let it localize for
// localize_s robot seconds.
struct EnginePositionSetup {
  daemon::EngineOptions options;
  std::string world;  // as daemon::SimRobotOptions::world
  uint32_t seed = 1;
  std::vector<Eigen::Vector2d> spots;          // world = map coordinates
  std::vector<std::array<double, 3>> queries;  // x, y (m), heading (rad)
  double localize_s = 20.0;
};

// Appends one sample per query to `samples`: the true pose, the estimate (`valid`, `x_m`,
// `y_m`, `heading_deg`, `position_std_m`, `heading_std_deg`), `position_error_m` and
// `heading_error_deg` (against the world heading: it includes the map frame's own rotation,
// the odometry's heading error when the first spot was learned). Throws std::runtime_error
// when the engine refuses a step of the setup.
void RunPositionsWithEngine(const EnginePositionSetup& setup, const ProgressFn& progress,
                            nlohmann::json* samples);

}  // namespace panoloc::eval

#endif  // PANOLOC_TOOLS_EVAL_ENGINE_RETURN_H_
