#ifndef PANOLOC_CORE_AXIAL_PARALLAX_H_
#define PANOLOC_CORE_AXIAL_PARALLAX_H_

// A heading that removes the parallax of a step along the body's axis, beyond the paper.
//
// Away from the learned spot every frame's bearing is off by the parallax of the scene it looks
// at. For a robot displaced by d along its own axis (it walked, or was carried, forward or back
// from the spot) a scene point at body azimuth psi and distance D shifts by about
// (d / D) sin(psi): the view ahead stays, the views abeam shift most, left and right the other
// way round. A head that sweeps sees both sides, so over its last frames the bearings follow
//
//   h_i = H + b sin(psi_i)
//
// with h_i the frame's heading estimate referred to the current frame through the odometry,
// psi_i the frame's view azimuth (the centre of its observed sectors, body frame), H the heading
// and b the parallax's amplitude (degrees at psi = 90). The fit is weighted least squares with
// the frames' bearing sigmas, a Gaussian prior on b (so that a narrow view leaves b near 0), and
// a few rounds of Huber reweighting, so that a frame whose alignment took another peak counts
// for little. A sideways step shifts the views by cos(psi), which over a head's sweep looks like
// a turn (docs/results.md, "Translation"); it is not modelled, and stays in H.
//
// In panoloc-eval's translation through the child's room the heading from the fit stays within
// 6 degrees over the 1.5 m (docs/results.md).

#include <span>
#include <string>
#include <vector>

namespace panoloc::core {

struct AxialParallaxOptions {
  int window_frames = 40;         // frames fitted (the last ones), >= 3: about one head sweep
  int min_frames = 10;            // fewer: no estimate, in [3, window_frames]
  double slope_prior_deg = 20.0;  // standard deviation of the prior on b, > 0
  double min_sigma_deg = 0.5;     // floor on a frame's bearing sigma, > 0
  double robust_scale_deg = 3.0;  // Huber: residuals beyond huber_k * max(sigma, this) ...
  double huber_k = 2.0;           // ... count with weight huber_k * scale / |residual|; > 0
  int reweight_rounds = 3;        // least-squares rounds, >= 1 (1: no reweighting)
  std::string Validate() const;
};

struct AxialParallaxEstimate {
  bool valid = false;        // false with fewer than min_frames frames
  double heading_rad = 0.0;  // H at the odometry heading Fit was given, (-pi, pi]
  double slope_rad = 0.0;    // b
  double sigma_rad = 0.0;    // standard deviation of H from the fit's weights
  int frames = 0;            // frames in the window
};

// The view azimuth of a frame that observed `sectors` (indices of the kNumSectors sectors,
// body frame): the circular mean of their centres, radians, (-pi, pi]. 0 for none.
double ViewAzimuth(std::span<const int> sectors);

class AxialParallaxFit {
 public:
  // Throws std::invalid_argument naming the option when options.Validate() fails.
  explicit AxialParallaxFit(const AxialParallaxOptions& options = {});

  // One frame: its heading estimate `frame_heading_rad` (odometry heading plus the refined
  // bearing's rotation), taken at `odom_heading_rad`, viewing at body azimuth
  // `view_azimuth_rad`, with bearing standard deviation `sigma_rad`. Non-finite input is ignored.
  void Add(double frame_heading_rad, double odom_heading_rad, double view_azimuth_rad,
           double sigma_rad);
  // Forgets every frame (e.g. after a kidnapping).
  void Clear() { frames_.clear(); }

  // The fit over the window, H referred to odometry heading `odom_heading_rad`.
  AxialParallaxEstimate Fit(double odom_heading_rad) const;

  int size() const { return static_cast<int>(frames_.size()); }
  const AxialParallaxOptions& options() const { return options_; }

 private:
  struct Frame {
    double offset_rad;  // frame heading minus its odometry heading
    double sin_psi;
    double sigma_rad;
  };
  AxialParallaxOptions options_;
  std::vector<Frame> frames_;  // oldest first, at most window_frames
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_AXIAL_PARALLAX_H_
