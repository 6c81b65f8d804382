#ifndef PANOLOC_DAEMON_POSITION_ESTIMATOR_H_
#define PANOLOC_DAEMON_POSITION_ESTIMATOR_H_

// The position estimate behind a small interface, so that Monte Carlo localization fusing
// odometry ("mcl", the default) and the paper's equation (6) ("multi_spot") sit side by side and
// are chosen by `localization.position_method` (docs/daemon.md, "Localize").

#include <Eigen/Core>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/appearance_model.h"
#include "core/camera.h"
#include "core/localizer.h"
#include "core/mcl.h"
#include "core/multi_spot.h"
#include "core/spot_depth.h"
#include "core/view_target.h"
#include "daemon/robot.h"

namespace panoloc::daemon {

// Confidences memorised at a target, by spot name.
using TargetConfidences = std::map<std::string, double>;

// A memorised target as a goal sees it: the confidences (the paper's imprinted target) and the
// position estimate stored with them, if any.
struct MemorisedTarget {
  TargetConfidences confidences;
  std::optional<Eigen::Vector2d> position;  // metres, map frame
  // The position per view direction (MemorizeTarget with mcl and a turn); empty otherwise.
  core::ViewTarget views;
};

// One frame of a learning scan as PositionEstimator::FitHeadingAt takes it: its alignment
// against each spot of the last SetSpots (index = spot; with the correlation matrix), the map
// heading its features were extracted in (the dead-reckoned one), and the head's joints.
struct ScanFrameMatches {
  double reference_rad = 0.0;
  core::JointState joints;
  std::vector<core::AlignmentResult> matches;
};

// The map heading of a learning scan at a known position, fitted over its frames.
struct HeadingFit {
  // The best correction to the frames' reference headings (map heading = reference +
  // correction), radians in (-pi, pi], on a 1-degree grid.
  double correction_rad = 0.0;
  // Log-likelihood at the best correction minus that at 0 (nats, >= 0): how strongly the
  // frames prefer it to the dead-reckoned heading.
  double margin = 0.0;
  // Log-likelihood at the best correction minus the best more than 15 degrees from it (nats,
  // >= 0): how decisive the fit is.
  double lead = 0.0;
  int frames = 0;  // frames that gave a measurement
};

class PositionEstimator {
 public:
  virtual ~PositionEstimator() = default;
  // The method's name, as GetStatusReply.position_method reports it.
  virtual const char* method() const = 0;
  // The learned spots changed (also called once at start). Forgets the previous estimate's
  // confidences; a method that tracks the pose keeps it (the spots moved, not the robot).
  virtual void SetSpots(const std::vector<core::LocalizerSpot>& spots) = 0;
  // One localized frame: the localizer's verdict (with every matched spot's alignment cost
  // curve), its sliding-average confidences (one per spot, in SetSpots order), the odometry
  // and the joints at capture.
  virtual void Update(const core::LocalizationResult& result,
                      const std::vector<double>& smoothed_confidences, const Odometry& odometry,
                      const core::JointState& joints) = 0;
  // Metres, map frame; empty when there is no estimate yet.
  virtual std::optional<Eigen::Vector2d> Position() const = 0;
  // Uncertainty of Position(), metres (sqrt of the covariance's trace).
  virtual double PositionStdM() const = 0;
  // Covariance of Position(), m^2. Default: isotropic, PositionStdM()^2 / 2 per axis.
  virtual Eigen::Matrix2d PositionCovariance() const;
  // The method's own heading estimate (radians, map frame) and its standard deviation; empty
  // when the method does not estimate the heading (the engine then uses the localizer's).
  virtual std::optional<double> HeadingRad() const { return std::nullopt; }
  virtual double HeadingStdRad() const { return 0.0; }
  // Displacement (metres, map frame) from the robot to a memorised target, with the head at
  // `head` (a target with per-view positions is compared with the one for the current view);
  // empty when it cannot be computed (no estimate; for the paper's rule: no spot shared with the
  // current set).
  virtual std::optional<Eigen::Vector2d> DisplacementToTarget(
      const MemorisedTarget& target, const core::JointState& head) const = 0;
  // The current sliding confidences by spot name (what MemorizeTarget stores).
  virtual TargetConfidences CurrentConfidences() const = 0;
  // An observation of a spot from a known place (the robot on a spot it is learning):
  // methods with an appearance model fit it (core::AppearanceModel) from these. Kept in memory
  // for this run; ignored by methods that do not use it.
  virtual void AddAppearanceSample(const std::string& spot, const core::AppearanceSample& s) {}
  // The heading of a learning scan at `position` (map frame, metres) from its frames' matches
  // against the spots learned before: each candidate correction's measurement log-likelihood
  // (MCL's parallax term, from the robot at `position` with heading reference + correction)
  // summed over the frames. Nullopt where the method has no such measurement ("multi_spot", or
  // without sector depths: fewer than two spots).
  virtual std::optional<HeadingFit> FitHeadingAt(const Eigen::Vector2d& position,
                                                 const std::vector<ScanFrameMatches>& frames) {
    return std::nullopt;
  }

  // Model jobs (docs/daemon.md, "Spot model jobs"). A method with a per-spot model computed
  // from all the spots (the MCL's spot frames and sector depths) computes it beside
  // localization after SetSpots and installs it at a fixed point in robot time, the frame
  // model_install_frames frames after SetSpots, so that a run gives the same estimates however
  // long the job took. The engine calls BeginFrame before it takes each frame: it installs a
  // finished job whose frame has come and counts the frame (true). When the frame has come and
  // the job is not finished it waits for it with `wait` (then true), and without returns false
  // at once: the caller must not take a frame and calls again later (the frame is not counted).
  virtual bool BeginFrame(bool wait) { return true; }
  // A job's result is not installed yet.
  virtual bool ModelPending() const { return false; }
  // Called on the job's thread whenever a job finishes (an engine waiting in BeginFrame(false)
  // is woken by it); empty: nothing. Safe to call while a job runs; after it returns the old
  // callback is not called any more.
  virtual void SetModelReadyCallback(std::function<void()> callback) {}
};

// The paper's method (section 2.3, equation 6): the confidence-weighted mean of the spots'
// positions; a target's displacement is equation (6) on its confidences minus equation (6) on
// the current ones, over the spots both know (the stored position is not used).
std::unique_ptr<PositionEstimator> MakeMultiSpotPositionEstimator(
    const core::MultiSpotOptions& options);

class ParticleTap;  // daemon/particle_tap.h

// Options of the Monte Carlo estimator.
struct MclEstimatorOptions {
  // Particles, motion noise, recovery, seed, parallax temperature: core's, except that recovery
  // replaces at most 3 % of the particles per frame (core::MclOptions::max_random_fraction):
  // between the spots of a small room the parallax measurement fits the true pose worse than
  // at the spots, and unlimited recovery then replaced 150-370 of the 500 particles on every
  // frame, which made the estimate jump by 1-2 m while walking (docs/daemon.md). The confidence
  // term while the set is spread (parallax_confidence_above_spread_m), panoloc-eval's
  // default there, stays off: at 0.3 m the living-room demo ended 3 of seeds 1-6 SUCCESS against
  // 5 without it.
  // The recovery's fast average keeps its rate of 0.1 (core's is 0.03, tuned for
  // panoloc-eval's return experiment): with 0.03 the living-room demo ended as well (12 of 12
  // SUCCESS, median 0.080 m against 0.110 m, one run per seed), but in "tiny" the test suite's
  // walk back never settled into an arrival (its estimate swung 0.01-0.08 m for 20 s) where
  // with 0.1 it did. That is the walk's arrival rule with a noisy estimate (0.1 took 27 s
  // there too), and the tests' "tiny" walk back ends nearer with 0.1 (median 0.041 m against
  // 0.070 m, seeds 1-6): neither rate is better on the evidence (docs/experiments-log.md).
  core::MclOptions mcl = [] {
    core::MclOptions o;
    o.max_random_fraction = 0.03;
    o.alpha_fast = 0.1;
    return o;
  }();
  // Parallax measurement (core::MclOptions, "Parallax"): with two or more spots whose learned
  // models are known, every spot's sectors get a depth from the others (EstimateSectorDepths,
  // recomputed when the spots change) and the particles are weighted by the frame's per-sector
  // correlations along the parallax each particle predicts, instead of the bearing curve.
  bool parallax = true;
  // ... reading each sector at the scale of its view (core::MclMeasurement::scaled_correlation):
  // a sector seen from nearer than the spot shows fewer, larger colour transitions. Off: in the
  // living room demo it ended 5 of 6 seeds SUCCESS as without it, but the README's seed 1 went
  // from 0.074 m SUCCESS to 0.144 m FAILURE (docs/daemon.md).
  bool parallax_scale = false;
  // The parallax measurement's rays start at the camera, placed from the frame's joints through
  // `head` (core::MclMeasurement::camera_in_body), rather than at the body's turning axis. Off:
  // panoloc-eval's return found kidnapped robots faster with it, but in the living room demo it
  // ended 7 of 12 seeds SUCCESS against 8 without, and the README's seed 1 went from 0.074 m
  // SUCCESS to 0.658 m FAILURE (docs/daemon.md).
  bool camera_offset = false;
  core::HeadGeometry head;
  core::SpotDepthOptions depth;
  // With three or more spots, refine the spots' frames by how well their models agree
  // (core::RefineSpotFrames) before the depths are estimated; the measurements use them.
  // Up to refine_whole_max_spots spots the whole set is refined from the learned frames
  // whenever the spots change (its cost grows with the square of the spots: 0.13 s of CPU for
  // 4, 1.6 s for 12, docs/performance.md "Spot model jobs"). Beyond, incrementally: the frames
  // of the spots refined before are held (matched by their model and position, so a renamed
  // spot keeps its frame) and only the spots new to the set are searched (0.5 s for the 20th);
  // a set with no refined frame yet (a restart) is refined whole. Whole refinement of small
  // sets kept the return experiment's figures (panoloc-eval return, robocup_field, seed 1: the
  // 4th spot refined incrementally ended a median 0.114 m from the target against 0.089 m).
  bool refine_spot_frames = true;
  int refine_whole_max_spots = 8;
  // The frames and depths are computed on a worker thread whenever the spots change (a model
  // job, docs/daemon.md "Spot model jobs"); localization meanwhile keeps the previous ones,
  // matched to the spots by their model and position (a spot new to the set is measured by its
  // bearing curve until then). The job's result is installed before the frame this many frames
  // after the change; a job not finished by then holds the frames back until it is. 0 (the
  // default): the first frame after the change waits for the job, and the estimates are those
  // of a computation in place. With 30, panoloc-eval's return (robocup_field, seed 1, 20 trials)
  // ended a median 0.106 m from the target (p95 0.234 m, recovery at most 16.1 s) against
  // 0.089 m (0.190 m, 30.7 s) with 0 (docs/daemon.md, "Spot model jobs").
  int model_install_frames = 0;
  // Called on the worker thread as a job starts, before any work (tests hold a job back with
  // it). Not a configuration key.
  std::function<void()> before_model_job;
  // The map bounds (where particles live, and recovery particles are drawn) are the spots'
  // bounding box grown by this much on every side, metres.
  double bounds_margin_m = 0.5;
  // The particles are weighted on every n-th localized frame (predicted on every one). 1, as
  // core's parallax temperature is for: every third with temperature 40 gave a median error of
  // 1.21 m while walking back in the living room demo, every frame with 100 gave 0.24 m.
  int update_every_frames = 1;
  // When the spots change while an estimate exists, the particles restart as a Gaussian around
  // it with at least these standard deviations (metres, degrees).
  double reinit_position_std_m = 0.1;
  double reinit_heading_std_deg = 10.0;
  // Appearance fitting (core::AppearanceModel::Fit on the samples of AddAppearanceSample).
  // The model of a spot without enough samples is default_params scaled to the spot's self
  // confidence: wider in bearing than core's guess (1 + 6 d^2 degrees), because parallax in a
  // small room makes a spot's bearing tens of degrees wrong within a metre.
  core::AppearanceModelOptions appearance = [] {
    core::AppearanceModelOptions o;
    o.default_params.confidence = Eigen::Vector3d(0.5, 0.0, -0.1);
    o.default_params.confidence_spread = Eigen::Vector3d(0.15, 0.0, 0.0);
    o.default_params.bearing_sigma_deg = Eigen::Vector3d(2.0, 0.0, 30.0);
    return o;
  }();
  // Where a sample of the particles goes when it asks for one (the PARTICLES events); none:
  // no sampling. Not a configuration key: panolocd sets it.
  std::shared_ptr<ParticleTap> particle_tap;
  std::string Validate() const;  // names the first bad field ("localization.mcl.…")
};

// Monte Carlo localization (core::MonteCarloLocalizer) over (x, y, heading) in the map frame:
// predicted with the frames' odometry, weighted on every frame by every matched spot's bearing
// curve and frame confidence through the spot's core::AppearanceModel, with augmented recovery
// so that a kidnapped robot is found again. A spot's appearance model is fitted from the samples
// of this run when there are enough (AppearanceModel::Fit); otherwise it is core's default
// model scaled so that the confidence on the spot is the spot's measured self confidence.
// The sliding confidences of the paper are kept too (memorised with every target; the rule of
// equation 6 is the fallback for targets stored without a position).
std::unique_ptr<PositionEstimator> MakeMclPositionEstimator(const MclEstimatorOptions& options,
                                                            const core::MultiSpotOptions& multi);

// The appearance model the MCL estimator uses for a spot without enough samples: core's
// default shape, scaled so that the expected confidence on the spot is `self_confidence`.
core::AppearanceModel ScaledDefaultAppearance(double self_confidence,
                                              const core::AppearanceModelOptions& options);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_POSITION_ESTIMATOR_H_
