#ifndef PANOLOC_CORE_SCAN_PLANNER_H_
#define PANOLOC_CORE_SCAN_PLANNER_H_

#include <array>
#include <cstdint>
#include <string>

#include "core/sector_features.h"

namespace panoloc::core {

// Options of the learning scan: the head sweeps from side to side while the body turns on the
// spot, until every sector has been seen at least min_views_per_sector times and the body has
// turned at least min_body_turn_deg.
struct ScanOptions {
  int min_views_per_sector = 12;
  double head_pan_limit_deg = 75.0;
  double head_tilt_deg = 0.0;
  double body_turn_rate_deg_s = 20.0;
  double min_body_turn_deg = 360.0;
  double max_duration_s = 120.0;  // give up (done, incomplete) after this much time
  std::string Validate() const;
};

struct ScanCommand {
  double head_pan_target_rad = 0.0;
  double head_tilt_rad = 0.0;
  double body_turn_rate_rad_s = 0.0;
  bool done = false;
  bool complete = false;  // done because coverage was reached (false: timed out)
  double coverage = 0.0;  // fraction of sectors seen enough times, [0, 1]
};

// Decides the head and body motion of a learning scan from the coverage so far. Pure: the caller
// passes the time and the state; the planner remembers only which way the head sweeps.
class ScanPlanner {
 public:
  explicit ScanPlanner(const ScanOptions& options);
  // `seen`: times each sector has been seen so far; `head_pan_rad`: the current head pan;
  // `body_turned_rad`: how far the body has turned since the scan began (absolute);
  // `elapsed_s`: time since the scan began.
  ScanCommand Next(const std::array<uint16_t, kNumSectors>& seen, double head_pan_rad,
                   double body_turned_rad, double elapsed_s);
  double Coverage(const std::array<uint16_t, kNumSectors>& seen) const;

 private:
  ScanOptions options_;
  int sweep_direction_ = 1;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_SCAN_PLANNER_H_
