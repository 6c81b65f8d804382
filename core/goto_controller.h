#ifndef PANOLOC_CORE_GOTO_CONTROLLER_H_
#define PANOLOC_CORE_GOTO_CONTROLLER_H_

#include <Eigen/Core>
#include <limits>
#include <optional>
#include <string>

namespace panoloc::core {

// Arrival rule: the estimated distance to the target stays below arrival_radius_m for
// arrival_updates consecutive updates. No-progress rule: abort when the best distance so far has
// not improved by at least progress_min_m within progress_window_s, or after timeout_s.
struct GotoOptions {
  double arrival_radius_m = 0.12;
  int arrival_updates = 5;
  double max_forward_speed_m_s = 0.2;
  double max_turn_rate_rad_s = 1.0;
  double heading_gain = 1.5;        // turn rate per radian of heading error
  double distance_gain = 0.8;       // forward speed per metre of distance
  double turn_in_place_deg = 50.0;  // no forward motion while the heading error is larger
  double progress_min_m = 0.05;
  double progress_window_s = 30.0;
  double timeout_s = 180.0;
  std::string Validate() const;
};

struct WalkCommand {
  double forward_m_s = 0.0;
  double turn_rate_rad_s = 0.0;  // CCW positive
};

enum class GotoStatus { kRunning, kArrived, kNoProgress, kTimeout };
const char* GotoStatusName(GotoStatus status);

struct GotoDecision {
  WalkCommand command;
  GotoStatus status = GotoStatus::kRunning;
  double distance_m = 0.0;
  double bearing_to_target_rad = 0.0;  // relative to the robot's heading, CCW positive
};

// Walks toward a target from a position estimate. Pure: time comes in as a value.
class GotoController {
 public:
  explicit GotoController(const GotoOptions& options);
  // `displacement`: target minus robot position in the map frame (metres); `heading_rad`: the
  // robot's heading estimate in the map frame; `time_s`: any monotonic time.
  GotoDecision Update(const Eigen::Vector2d& displacement, double heading_rad, double time_s);
  void Reset();
  // The smallest estimated distance so far (that the no-progress rule counts as progress); +inf
  // before the first Update.
  double best_distance_m() const {
    return started_ ? best_distance_ : std::numeric_limits<double>::infinity();
  }
  // Seconds from the update that set best_distance_m() to `time_s`; 0 before the first Update.
  double seconds_without_progress(double time_s) const {
    return started_ ? time_s - best_time_ : 0.0;
  }

 private:
  GotoOptions options_;
  bool started_ = false;
  double start_time_ = 0.0;
  double best_distance_ = 0.0;
  double best_time_ = 0.0;
  int inside_count_ = 0;
};

// The final approach (panoloc-eval's method best; the daemon's go-to with "mcl"): the estimate
// swings from frame to frame as the head sweeps, so once arrived the robot stands look_s
// seconds with the head sweeping, averages the displacement to the target, and walks it by
// dead reckoning (a GotoController on odometry with FinalStepOptions); at most max_steps
// times, until the average is below tolerance_m.
struct FinalApproachOptions {
  int max_steps = 3;
  double look_s = 3.0;
  double tolerance_m = 0.03;
  double step_radius_m = 0.01;  // a step's arrival radius, by odometry
  double step_timeout_s = 10.0;
};

// A step's controller options: `walk` with the step's arrival radius and time limit.
GotoOptions FinalStepOptions(const GotoOptions& walk, const FinalApproachOptions& options);

// A step's goal in the odometry frame: the averaged map-frame `displacement` turned from the
// map frame to the odometry frame (by odometry heading minus map heading) and added to the
// odometry position.
Eigen::Vector2d FinalStepGoal(const Eigen::Vector2d& odom_xy, double odom_heading_rad,
                              double map_heading_rad, const Eigen::Vector2d& displacement);

// The target of the final approach in the odometry frame, pooled over every estimate of every
// look. The target does not move, so each estimate (a map-frame displacement taken at an
// odometry pose under a map heading) places the same odometry-frame point (FinalStepGoal), and
// over a few centimetres of steps the odometry is far better than one look's average: the
// estimate also wanders over seconds, not only with the head's sweep, so that a single look
// can end 0.1-0.3 m off while the robot stands at the target. The next step walks to the pooled
// mean and the verdict reads the distance to it.
class FinalApproachTarget {
 public:
  void Add(const Eigen::Vector2d& odom_xy, double odom_heading_rad, double map_heading_rad,
           const Eigen::Vector2d& displacement);
  int count() const { return count_; }
  // The mean of the placed points (odometry frame); nullopt before the first Add.
  std::optional<Eigen::Vector2d> Mean() const;

 private:
  Eigen::Vector2d sum_ = Eigen::Vector2d::Zero();
  int count_ = 0;
};

// What the final approach does after a look whose averaged displacement to the target is
// `averaged_distance_m`, with `steps_walked` steps walked so far.
enum class FinalApproachNext {
  kArrived,     // the average is below tolerance_m, or within accept_m after every step
  kStep,        // walk another step
  kNotArrived,  // every step walked and the average still beyond accept_m: the steps did not
                // bring the estimate to the target (it disagrees with the dead reckoning)
};
FinalApproachNext NextFinalApproachStep(double averaged_distance_m, int steps_walked,
                                        const FinalApproachOptions& options, double accept_m);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_GOTO_CONTROLLER_H_
