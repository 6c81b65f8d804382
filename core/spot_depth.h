#ifndef PANOLOC_CORE_SPOT_DEPTH_H_
#define PANOLOC_CORE_SPOT_DEPTH_H_

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/panorama_model.h"
#include "core/sector_features.h"

namespace panoloc::core {

// Options of the plane sweep that gives every sector of every learned spot a depth.
//
// For sector a of spot A (centre azimuth phi_a in the map frame) and a candidate depth r, the
// scene point is L = A + r u(phi_a). Every other spot B saw L at azimuth psi_B = az(L - B); the
// score of r is the sum over B of S_AB(a, psi_B), where S_AB(a, b) is the expected log
// correlation of A's sector a under B's sector b,
//   S_AB(a, b) = sum_pairs sum_bins P_A(a, pair, bin) log max(P_B(b, pair, bin), floor),
// taken relative to the best b of that row (so each B contributes <= 0) and interpolated
// linearly between B's sectors; a sector B never saw scores the row's mean (neutral). The depth
// is the best of num_depths candidates spaced evenly in 1 / r between 1 / min_depth_m and
// 1 / max_depth_m (even steps in disparity). A sector whose
// best score beats the score at max_depth_m by less than min_margin nats (a plain wall, or seen
// by no other spot) keeps no depth of its own: it gets the median depth of the sectors that do,
// or default_depth_m when none do.
struct SpotDepthOptions {
  double min_depth_m = 0.3;             // > 0
  double max_depth_m = 12.0;            // > min_depth_m
  int num_depths = 48;                  // >= 2
  double min_margin = 2.0;              // nats, >= 0
  double default_depth_m = 2.5;         // in [min_depth_m, max_depth_m]
  double log_floor_probability = 1e-3;  // as AlignmentOptions
  // The measured depths are then replaced by the median of the measured ones among the
  // median_window sectors centred on each (odd; 1: no smoothing).
  int median_window = 3;
  std::string Validate() const;
};

// One learned spot as the sweep needs it.
struct SpotView {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // map frame, metres
  double frame_rad = 0.0;  // the spot frame's orientation in the map frame
  const PanoramaModel* model = nullptr;
  // RefineSpotFrames keeps this spot's frame as given (a frame refined before, with the spots
  // it was refined against).
  bool hold_frame = false;
};

// Per sector of one spot (index = the model's sector, in the spot's frame).
struct SectorDepths {
  std::array<double, kNumSectors> depth_m{};
  // Best score minus the score at max_depth_m, nats; 0 where the depth was filled in.
  std::array<double, kNumSectors> margin{};
  std::array<bool, kNumSectors> measured{};
  std::array<bool, kNumSectors> seen{};  // the spot's model has observations of the sector
  int num_measured = 0;
};

// Depths of every spot's sectors from the other spots' models. Needs at least two spots with
// distinct positions for any sector to be measured. Throws std::invalid_argument for invalid
// options or a null model.
std::vector<SectorDepths> EstimateSectorDepths(std::span<const SpotView> spots,
                                               const SpotDepthOptions& options = {});

// Refinement of the spots' frames (beyond the paper). A spot's model is built in the frame of
// the odometry heading during its scan, so the models of spots learned one after the other
// carry the odometry heading error left between their scans (each scan's loop closure fixes
// its own turn's drift, not the sum). In panoloc-eval's return experiment a few degrees of that
// error move the parallax measurement's best position by 0.1-0.3 m. The plane sweep tells how
// well the models agree about the scene at the given positions: with three or more spots a
// rotation of one spot's frame cannot be absorbed by the depths, so the frames that make the
// models agree best are the right ones. Coordinate ascent: every free spot in turn, over
// corrections in [-max_correction_deg, max_correction_deg] in steps of step_deg (every 4th
// step, then the 3 either side of the best), maximising the sum over every spot's seen sectors
// of the best depth's score; repeated until no correction changes or `rounds` rounds. The free
// spots are those without SpotView::hold_frame, or, when no spot holds its frame, every spot
// but the first (which fixes the map frame). Holding the frames refined before and freeing a
// new spot is the incremental refinement: one spot's search costs what one spot's turn in a
// full refinement does, a 1 / (n - 1) of its rounds. A rotation of all the models together
// against the positions is not found this way (in the textured test room such a 3-degree error
// moved the objective's best by 0.5 degrees only).
struct SpotFrameOptions {
  double max_correction_deg = 8.0;  // (0, 45]
  double step_deg = 0.25;           // (0, max_correction_deg]
  int rounds = 3;                   // >= 1
  std::string Validate() const;
};

struct SpotFrameResult {
  std::vector<double> frame_rad;       // refined frames, one per spot (input order)
  std::vector<double> correction_rad;  // refined minus given; 0 for the first spot
  double initial_consistency = 0.0;    // the objective at the given frames, nats
  double consistency = 0.0;            // at the refined ones (>= initial_consistency)
  int rounds = 0;                      // rounds run (0 with fewer than 3 spots)
  // EstimateSectorDepths at the refined frames, from the same similarity matrices (the costly
  // part of both), so a caller need not run the sweep's preparation twice.
  std::vector<SectorDepths> depths;
  // `stop` returned true: the result is incomplete (frames as far as they got, no depths).
  bool stopped = false;
};

// Throws std::invalid_argument for invalid options or a null model. With fewer than three
// spots the frames are returned unchanged. `stop`, when given, is asked between the steps of
// the work (each pair's similarity matrix, each candidate frame): true abandons it (a caller
// whose spots changed again no longer needs the result).
SpotFrameResult RefineSpotFrames(std::span<const SpotView> spots,
                                 const SpotFrameOptions& options = {},
                                 const SpotDepthOptions& depth_options = {},
                                 const std::function<bool()>& stop = nullptr);

// The depth of `depths` at a spot-frame azimuth (radians, any range), interpolated linearly
// between sector centres. Inline: MCL's parallax measurement calls it for every particle.
inline double DepthAt(const SectorDepths& depths, double azimuth_rad) {
  constexpr double kSectorsPerRad = kNumSectors / (2.0 * 3.14159265358979323846);
  double u = azimuth_rad * kSectorsPerRad - 0.5;  // sector k's centre is at k + 0.5
  if (u < -kNumSectors || u >= 2 * kNumSectors) u -= kNumSectors * std::floor(u / kNumSectors);
  if (u < 0.0) u += kNumSectors;  // branches: callers pass angles within a turn or two
  if (u >= kNumSectors) u -= kNumSectors;
  int k = static_cast<int>(u);
  if (k >= kNumSectors) k = 0, u = 0.0;  // rounding at the top of the range
  const double f = u - k;
  const int next = k + 1 == kNumSectors ? 0 : k + 1;
  return depths.depth_m[k] + f * (depths.depth_m[next] - depths.depth_m[k]);
}

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_SPOT_DEPTH_H_
