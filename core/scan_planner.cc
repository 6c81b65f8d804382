#include "core/scan_planner.h"

#include <cmath>
#include <numbers>
#include <sstream>

namespace panoloc::core {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

std::string ScanOptions::Validate() const {
  std::ostringstream err;
  if (min_views_per_sector < 1) {
    err << "scan.min_views_per_sector must be >= 1, got " << min_views_per_sector;
  } else if (!(head_pan_limit_deg >= 0 && head_pan_limit_deg <= 90)) {
    err << "scan.head_pan_limit_deg must be in [0, 90], got " << head_pan_limit_deg;
  } else if (!(body_turn_rate_deg_s > 0 && body_turn_rate_deg_s <= 180)) {
    err << "scan.body_turn_rate_deg_s must be in (0, 180], got " << body_turn_rate_deg_s;
  } else if (!(min_body_turn_deg >= 0)) {
    err << "scan.min_body_turn_deg must be >= 0, got " << min_body_turn_deg;
  } else if (!(max_duration_s > 0)) {
    err << "scan.max_duration_s must be > 0, got " << max_duration_s;
  }
  return err.str();
}

ScanPlanner::ScanPlanner(const ScanOptions& options) : options_(options) {}

double ScanPlanner::Coverage(const std::array<uint16_t, kNumSectors>& seen) const {
  int covered = 0;
  for (uint16_t s : seen) covered += s >= options_.min_views_per_sector;
  return static_cast<double>(covered) / kNumSectors;
}

ScanCommand ScanPlanner::Next(const std::array<uint16_t, kNumSectors>& seen, double head_pan_rad,
                              double body_turned_rad, double elapsed_s) {
  ScanCommand cmd;
  cmd.coverage = Coverage(seen);
  cmd.head_tilt_rad = options_.head_tilt_deg * kDeg;
  if (cmd.coverage >= 1.0 && std::abs(body_turned_rad) >= options_.min_body_turn_deg * kDeg) {
    cmd.done = cmd.complete = true;
    return cmd;
  }
  if (elapsed_s >= options_.max_duration_s) {
    cmd.done = true;
    return cmd;
  }
  // The head sweeps between the pan limits; it turns back a little before reaching a limit so
  // that a joint which cannot quite reach it does not stall the sweep.
  const double limit = options_.head_pan_limit_deg * kDeg;
  const double tolerance = 2.0 * kDeg;
  if (sweep_direction_ > 0 && head_pan_rad >= limit - tolerance) sweep_direction_ = -1;
  if (sweep_direction_ < 0 && head_pan_rad <= -limit + tolerance) sweep_direction_ = 1;
  cmd.head_pan_target_rad = sweep_direction_ * limit;
  cmd.body_turn_rate_rad_s = options_.body_turn_rate_deg_s * kDeg;
  return cmd;
}

}  // namespace panoloc::core
