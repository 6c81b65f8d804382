#ifndef PANOLOC_CORE_DRIFT_CORRECTION_H_
#define PANOLOC_CORE_DRIFT_CORRECTION_H_

// Drift-corrected spot model (method "best"): a loop closure of the learning scan.
//
// The odometry's heading error while the body turns is a random walk in the angle turned; the
// learning scan turns a full circle, so its last frames see what its first frames saw. Every
// frame after the body turned (total - closure_turn_deg) is aligned (Align + RefineBearing)
// against a model of the frames of the first anchor_turn_deg of the turn whose body heading is
// within body_window_deg of its own (modulo a full turn: the camera then stands where it stood,
// so a near wall shows no parallax), on that model's well-seen sectors. That measures the
// odometry error between the two. The error is modelled as
//   e(u) = e0 + m * u,   u = turned / total in [0, 1]
// (e0 the error carried over from earlier scans; e - e0 is the mean of a random walk pinned at
// zero at the start of the scan: a Brownian bridge), m is fitted by weighted least squares on
// u - (the anchor frames' mean u) (weights 1 / sigma^2 of the refined bearings), and every
// frame is extracted again at the corrected heading (odometry - e) for the corrected model.
// A sub-sector peak fit pulls toward
// the nearest sector centre, so the late frames are aligned again at the corrected heading and
// the residual fitted again, up to max_iterations times.
//
// The scan's frames are kept as class images (the colour table applied), so re-extracting them
// needs no colour calibration. Pure: no state between calls; the caller carries the error and
// its sigma from one scan to the next (the odometry error does not reset between spots), so
// several spots' corrected models share one frame: the odometry frame at the first scan.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/bearing_refinement.h"
#include "core/camera.h"
#include "core/horizon.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"

namespace panoloc::core {

struct DriftCorrectionOptions {
  double anchor_turn_deg = 60.0;    // frames up to this turn form the anchor model; > 0
  double closure_turn_deg = 120.0;  // frames in the last this much of the turn close the loop; > 0
  double min_total_turn_deg = 324.0;  // a shorter scan is not closed (no fit; m = 0); > 0
  // A late frame is compared only with the anchor frames whose body heading (turned, modulo a
  // full turn) is within this of its own. The camera sits ahead of the body's axis, so frames
  // that see one direction at different body headings see it from points up to 0.13 m apart;
  // comparing them all let a near wall's parallax bias the closure by 2-5 degrees. > 0.
  double body_window_deg = 15.0;
  int min_seen = 3;             // anchor sectors must be seen this often to compare; >= 1
  int min_overlap_sectors = 6;  // and a frame must have this many of them; >= 1
  // A fit on fewer loop-closure frames is refused (fitted false, m = 0). A 20 deg/s scan
  // closes on 7-20 frames (panoloc-eval return, seed 1: 17, 9, 7, 11; the 7-frame fit was
  // within 1 degree), the daemon tests' 60 deg/s scans on 1-5. >= 1.
  int min_corrections = 6;
  double gate_deg = 9.0;          // larger loop-closure residuals are ignored; > 0
  int max_iterations = 4;         // re-alignments of the late frames; >= 1
  double convergence_deg = 0.05;  // stop when m changes by less; >= 0
  // The smoother (after a fitted loop closure): the error is a random walk in the angle turned,
  // which a line pinned at the scan's two ends cannot follow (seed 1's living-room scan wanders
  // 3-5 degrees inside one turn). Knots every knot_spacing_deg of turning carry the error, linear
  // in between; each frame is aligned against the model of every other knot interval whose
  // middle lies within smooth_window_deg of its body heading (modulo a full turn: the loop
  // closure is one of these), which measures the error difference; the knots are the weighted
  // least-squares fit of these differences with the random walk's increments (turn_noise per
  // square root of the angle turned) as the prior, re-aligned smooth_iterations times.
  bool smooth = true;
  double knot_spacing_deg = 10.0;   // > 0
  double smooth_window_deg = 20.0;  // > 0
  double turn_noise = 0.03;         // odometry heading noise, rad per sqrt(rad turned); > 0
  double min_sigma_deg = 0.25;      // floor of a difference's standard deviation; > 0
  // The frames of one interval against another's model measure one difference, whose error
  // has a floor: the parallax of the camera, 0.065 m ahead of the body's axis, between the two
  // intervals' body headings, about 0.065 m / 1.5 m (a wall's distance) per radian. >= 0.
  double parallax_per_rad = 0.045;
  int smooth_iterations = 6;  // >= 1
  AlignmentOptions alignment;
  BearingRefinementOptions bearing;
  std::string Validate() const;
};

// One frame of the learning scan as the correction needs it.
struct ScanFrame {
  std::vector<uint8_t> classes;  // class image (row-major, the camera's size)
  JointState joints;
  double odom_heading_rad = 0.0;  // body odometry heading at capture
  double turned_rad = 0.0;  // body turned since the scan's start (SpotLearner::body_turned_rad)
};

// How the scan's frames become sector features.
struct ScanGeometry {
  CameraIntrinsics intrinsics;
  double readout_time_s = 0.0;
  SectorFeatureOptions features;
};

struct DriftCorrectionResult {
  // The scan's frames at the corrected headings: sectors in the odometry frame at the start of
  // the correction (the spot frame), odometry drift removed.
  PanoramaModel model;
  double prior_error_rad = 0.0;  // e0
  double slope_rad = 0.0;        // m (smoothed: the last knot minus e0); 0 when nothing was fitted
  double total_turn_rad = 0.0;   // the last frame's turned_rad
  double error_rad = 0.0;        // e0 + m: the odometry heading error at the end (odom - true)
  double error_sigma_rad = 0.0;  // hypot(prior sigma, sigma of m)
  int corrections = 0;  // loop-closure frames of the last accepted iteration (refused: the first)
  bool fitted = false;  // at least min_corrections frames closed the loop
  // The smoother's knots (empty when it did not run): the error at knot_turned_rad[k], linear
  // in between; knot_turned_rad starts at 0 and ends at total_turn_rad.
  std::vector<double> knot_turned_rad;
  std::vector<double> knot_error_rad;
  int smoothed_differences = 0;     // frame-to-interval differences of the smoother's last solve
  double smoothed_sigma_rad = 0.0;  // the smoother's sigma of the error at the end (vs e0)

  // e at a frame that turned `turned_rad`: the correction to subtract from its odometry heading.
  double ErrorAt(double turned_rad) const;
};

// Corrects one learning scan. `prior_error_rad` / `prior_sigma_rad`: the odometry heading error
// and its sigma estimated at the previous scans (0 at the first). With no frames the model is
// empty and the error stays the prior. Precondition: options.Validate() is empty.
DriftCorrectionResult CorrectScanDrift(std::span<const ScanFrame> frames,
                                       const ScanGeometry& geometry, double prior_error_rad,
                                       double prior_sigma_rad,
                                       const DriftCorrectionOptions& options);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_DRIFT_CORRECTION_H_
