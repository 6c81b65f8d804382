#ifndef PANOLOC_CORE_VIEW_TARGET_H_
#define PANOLOC_CORE_VIEW_TARGET_H_

// A memorised target position per view direction, beyond the paper.
//
// The Monte Carlo position estimate at one place swings with the direction the camera looks:
// the parallax measurement fits some sectors' depths better than others, and a sweeping head
// sees a third of the panorama at a time (docs/algorithm.md, "Target per view direction").
// Remembering the estimate per view direction at the target, and comparing the estimate on the
// way back with the one remembered for the view the robot has now, cancels that swing.

#include <Eigen/Core>
#include <array>
#include <optional>

#include "core/camera.h"

namespace panoloc::core {

class ViewTarget {
 public:
  // Map view directions (estimated heading + head pan) are cut into kViewBins bins, each split
  // by the head's sweep direction (the rolling shutter and the sweep's lag make the two differ).
  static constexpr int kViewBins = 12;
  static constexpr int kNumBins = 2 * kViewBins;
  // A bin with fewer samples falls back to the mean over all bins.
  static constexpr int kMinSamples = 5;

  struct Bin {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();  // metres, map frame
    int count = 0;
    friend bool operator==(const Bin&, const Bin&) = default;
  };

  // One estimate (x, y, heading: metres, radians, map frame) at the target while the head was
  // at `joints` (head_pan and head_pan_rate are used).
  void Add(const Eigen::Vector3d& pose, const JointState& joints);

  // The mean of every estimate added; empty when none.
  std::optional<Eigen::Vector2d> Mean() const;
  // The target as the estimate `pose` with the head at `joints` should see it: the mean of its
  // bin, or Mean() where the bin has fewer than kMinSamples. Empty when nothing was added.
  std::optional<Eigen::Vector2d> At(const Eigen::Vector3d& pose, const JointState& joints) const;

  // Bins with at least kMinSamples estimates.
  int NumUsableBins() const;

  // Storage: bin i's sums, as Add left them.
  const std::array<Bin, kNumBins>& bins() const { return bins_; }
  // Rebuilds a target from stored bins; false (and nothing changed) if a count is negative or a
  // sum is not finite.
  bool SetBins(const std::array<Bin, kNumBins>& bins);

  // The bin of a view: heading + pan wrapped to [-pi, pi), and the sweep direction.
  static int Index(double heading_rad, const JointState& joints);

  friend bool operator==(const ViewTarget&, const ViewTarget&) = default;

 private:
  std::array<Bin, kNumBins> bins_{};
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_VIEW_TARGET_H_
