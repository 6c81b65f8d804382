#include "core/goto_controller.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

namespace panoloc::core {

std::string GotoOptions::Validate() const {
  std::ostringstream err;
  if (!(arrival_radius_m > 0)) {
    err << "goto.arrival_radius_m must be > 0, got " << arrival_radius_m;
  } else if (arrival_updates < 1) {
    err << "goto.arrival_updates must be >= 1, got " << arrival_updates;
  } else if (!(max_forward_speed_m_s > 0)) {
    err << "goto.max_forward_speed_m_s must be > 0, got " << max_forward_speed_m_s;
  } else if (!(max_turn_rate_rad_s > 0)) {
    err << "goto.max_turn_rate_rad_s must be > 0, got " << max_turn_rate_rad_s;
  } else if (!(turn_in_place_deg > 0 && turn_in_place_deg <= 180)) {
    err << "goto.turn_in_place_deg must be in (0, 180], got " << turn_in_place_deg;
  } else if (!(progress_window_s > 0)) {
    err << "goto.progress_window_s must be > 0, got " << progress_window_s;
  } else if (!(timeout_s > 0)) {
    err << "goto.timeout_s must be > 0, got " << timeout_s;
  }
  return err.str();
}

const char* GotoStatusName(GotoStatus status) {
  switch (status) {
    case GotoStatus::kRunning:
      return "running";
    case GotoStatus::kArrived:
      return "arrived";
    case GotoStatus::kNoProgress:
      return "no progress";
    case GotoStatus::kTimeout:
      return "timeout";
  }
  return "unknown";
}

GotoController::GotoController(const GotoOptions& options) : options_(options) {}

void GotoController::Reset() {
  started_ = false;
  inside_count_ = 0;
}

GotoDecision GotoController::Update(const Eigen::Vector2d& displacement, double heading_rad,
                                    double time_s) {
  GotoDecision d;
  d.distance_m = displacement.norm();
  double bearing = std::atan2(displacement.y(), displacement.x()) - heading_rad;
  bearing = std::remainder(bearing, 2.0 * std::numbers::pi);
  d.bearing_to_target_rad = bearing;
  if (!started_) {
    started_ = true;
    start_time_ = best_time_ = time_s;
    best_distance_ = d.distance_m;
    inside_count_ = 0;
  }
  if (d.distance_m < best_distance_ - options_.progress_min_m) {
    best_distance_ = d.distance_m;
    best_time_ = time_s;
  }
  inside_count_ = d.distance_m < options_.arrival_radius_m ? inside_count_ + 1 : 0;
  if (inside_count_ >= options_.arrival_updates) {
    d.status = GotoStatus::kArrived;
    return d;
  }
  if (time_s - start_time_ > options_.timeout_s) {
    d.status = GotoStatus::kTimeout;
    return d;
  }
  if (time_s - best_time_ > options_.progress_window_s) {
    d.status = GotoStatus::kNoProgress;
    return d;
  }
  if (d.distance_m < options_.arrival_radius_m) return d;  // inside: stand still and confirm
  d.command.turn_rate_rad_s = std::clamp(
      options_.heading_gain * bearing, -options_.max_turn_rate_rad_s, options_.max_turn_rate_rad_s);
  if (std::abs(bearing) < options_.turn_in_place_deg * std::numbers::pi / 180.0) {
    d.command.forward_m_s =
        std::min(options_.max_forward_speed_m_s, options_.distance_gain * d.distance_m) *
        std::cos(bearing);
  }
  return d;
}

GotoOptions FinalStepOptions(const GotoOptions& walk, const FinalApproachOptions& options) {
  GotoOptions step = walk;
  step.arrival_radius_m = options.step_radius_m;
  step.timeout_s = std::min(walk.timeout_s, options.step_timeout_s);
  return step;
}

Eigen::Vector2d FinalStepGoal(const Eigen::Vector2d& odom_xy, double odom_heading_rad,
                              double map_heading_rad, const Eigen::Vector2d& displacement) {
  return odom_xy + Eigen::Rotation2Dd(odom_heading_rad - map_heading_rad) * displacement;
}

void FinalApproachTarget::Add(const Eigen::Vector2d& odom_xy, double odom_heading_rad,
                              double map_heading_rad, const Eigen::Vector2d& displacement) {
  sum_ += FinalStepGoal(odom_xy, odom_heading_rad, map_heading_rad, displacement);
  ++count_;
}

std::optional<Eigen::Vector2d> FinalApproachTarget::Mean() const {
  if (count_ == 0) return std::nullopt;
  return Eigen::Vector2d(sum_ / count_);
}

FinalApproachNext NextFinalApproachStep(double averaged_distance_m, int steps_walked,
                                        const FinalApproachOptions& options, double accept_m) {
  if (averaged_distance_m < options.tolerance_m) return FinalApproachNext::kArrived;
  if (steps_walked < options.max_steps) return FinalApproachNext::kStep;
  return averaged_distance_m <= accept_m ? FinalApproachNext::kArrived
                                         : FinalApproachNext::kNotArrived;
}

}  // namespace panoloc::core
