#ifndef PANOLOC_DAEMON_ENGINE_CORE_H_
#define PANOLOC_DAEMON_ENGINE_CORE_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/alignment.h"
#include "core/axial_parallax.h"
#include "core/calibration_procedure.h"
#include "core/color_calibration.h"
#include "core/drift_correction.h"
#include "core/goto_controller.h"
#include "core/heading_filter.h"
#include "core/illumination.h"
#include "core/localizer.h"
#include "core/parallax_bearing.h"
#include "core/scan_planner.h"
#include "core/sector_features.h"
#include "core/unseen_turn.h"
#include "daemon/position_estimator.h"
#include "daemon/robot.h"
#include "daemon/service.h"
#include "proto/api.pb.h"
#include "storage/model_store.h"

namespace panoloc::daemon {

// Options of the engine, nested like its jobs. Defaults are the paper's values where it gives
// them (docs/daemon.md lists them all); Validate() names the first bad field.
struct EngineOptions {
  struct Calibration {
    // The paper's calibration phase (auto-shutter, pixels while the head sweeps, EM, table).
    core::CalibrationOptions procedure;
    // The body turns while pixels are collected, so that colours all around are seen
    // (degrees per second; 0: head only, as the paper describes it).
    double body_turn_rate_deg_s = 90.0;
    // Frame normalisation before the colour table, stored with the calibration it makes.
    core::IlluminationOptions::Mode illumination = core::IlluminationOptions::Mode::kOff;
  } calibration;

  struct Learning {
    core::ScanOptions scan;
    int self_check_frames = 45;  // frames aligned on the spot after learning (self confidence)
    // Loop closure of the learning scan (core/drift_correction.h, docs/daemon.md "Drift-
    // corrected learning"): the scan's frames are kept as class images, and after the scan the
    // odometry heading drift of the turn is fitted and removed from the stored model.
    // On by default: with it the default "mcl" demo in the living room ended 0.074 / 0.138 /
    // 0.032 m from its target (seeds 1-3), without it 0.286 / 0.151 / 0.054 m (docs/daemon.md).
    // A scan that closes its loop on fewer than drift.min_corrections frames keeps the plain
    // model. Scans much faster than 20 deg/s fit worse with the smoother (docs/daemon.md).
    bool drift_correction = true;
    // The daemon keeps every 2nd frame of a 20 deg/s scan (a 40 MB bound), so the loop closure
    // compares each late frame with the anchor frames within 30 degrees of its body heading
    // (core's default 15 left 3-4 frames in the demo's scans, fewer than min_corrections).
    core::DriftCorrectionOptions drift = [] {
      core::DriftCorrectionOptions o;
      o.body_window_deg = 30.0;
      return o;
    }();
    // Memory bound of the kept frames: when the next frame would exceed it, every second kept
    // frame is dropped and from then on only every (twice as many)-th frame is kept.
    size_t drift_buffer_bytes = 40u << 20;
    // A turn the odometry did not see (the robot carried and turned on the way; its model would
    // be turned against the map). With the MCL's sector depths (two spots or more learned
    // before) the scan's heading is fitted at the spot's position
    // (PositionEstimator::FitHeadingAt): a fit unseen_turn_fit_min_deg or more from the
    // dead-reckoned heading corrects the new model by it (the drift correction's kept frames are
    // rebuilt at the fitted heading), or refuses the learn when no frames were kept. Otherwise
    // (core/unseen_turn.h) every scan frame is aligned against the spots learned before, and
    // when many put the rotation 60 degrees or more from the dead-reckoned heading the learn is
    // refused with nothing stored.
    bool unseen_turn_check = true;
    core::UnseenTurnOptions unseen_turn;
    // Test hook: called on the scan end's thread before it computes (docs/daemon.md, "The end
    // of a learn's scan"); empty: nothing.
    std::function<void()> before_scan_end;
    // The fit counts only when it leads every heading more than 15 degrees from its best by
    // unseen_turn_fit_min_lead nats per frame (else the check above decides); it corrects at
    // unseen_turn_fit_min_deg from the dead-reckoned heading or more. Measured (docs/daemon.md):
    // without a turn the fits were 3-7 degrees off, with leads of 2.6-4.4 nats a frame in the
    // living room and 0.5 in "tiny" between spots 0.6 m apart, where the fit was wrong.
    double unseen_turn_fit_min_lead = 1.0;
    double unseen_turn_fit_min_deg = 15.0;
    // A scan that contradicts its position (core::ScanPlaceCheck): the scan's frames match a
    // spot learned before, place_check.min_distance_m or farther from the new spot's position,
    // as from that spot's own place (place_check.min_agreement of them at rotation 0): the
    // robot stands there, not where the learn says. Refused with nothing stored.
    core::ScanPlaceOptions place_check;
    // The first learn in a run with spots learned before builds its model in the map heading
    // localization gives, and waits until that heading has settled: the heading filter's
    // estimate after it has run for at least reference_min_updates frames since its first
    // update after its last (re)start, its mode's std at most
    // reference_max_std_deg (without the filter: the circular mean of the last
    // reference_min_updates localized frames' headings, their spread at most that). Until then
    // the learn is refused.
    int reference_min_updates = 15;
    double reference_max_std_deg = 5.0;
  } learning;

  struct Localization {
    core::SectorFeatureOptions features;
    // Every spot is matched on every frame, where the paper cycled one spot per frame; the
    // sliding average's weight is therefore lower than core's default (0.05 per frame on each of
    // 4 spots is about the time constant of 0.2 per visit while cycling through 4).
    core::LocalizerOptions localizer = [] {
      core::LocalizerOptions o;
      o.multi_spot.smoothing = 0.05;
      return o;
    }();
    // The head sweeps side to side while localizing and walking, so that sectors all around
    // are seen; 0 keeps it straight ahead.
    double head_sweep_limit_deg = 60.0;
    double head_tilt_deg = 0.0;
    // MemorizeTarget averages the sliding confidences over this many frames.
    int memorize_frames = 60;
    // With "mcl", MemorizeTarget also turns the robot once in place at this rate (degrees per
    // second, head sweeping) and stores the position estimate per view direction
    // (core::ViewTarget): the estimate swings with the direction the camera looks, and go-to
    // compares like with like. 0: it stands still and stores one position.
    double memorize_turn_rate_deg_s = 20.0;
    // Position estimation method: "mcl" (Monte Carlo localization with odometry, the parallax
    // measurement and recovery; the default) or "multi_spot" (the paper's equation 6 and its
    // imprinted-target rule).
    std::string position_method = "mcl";
    // Options of "mcl".
    MclEstimatorOptions mcl;
    // The heading filter (docs/daemon.md, "Heading filter"): one core::HeadingFilter over the
    // map heading, predicted with each localized frame's odometry heading change and updated
    // with the mixture of every matched spot's bearing modes (weighted by the spots' frame
    // confidences). Reported in PoseEstimate.filtered_heading_*; the position methods keep
    // their own heading. Sub-sector bearings (BearingEvent.refined_bearing_deg) are computed
    // with heading_filter_options.bearing whether the filter runs or not.
    bool heading_filter = true;
    core::HeadingFilterOptions heading_filter_options;
    // A kidnapping the odometry did not see: the frame's predictive ratio (the confidence-
    // weighted mean of the spots' HeadingFilter::PredictiveRatio) below this restarts the
    // filter from uniform (the value of core's heading experiments, docs/eval.md).
    double heading_kidnap_ratio = 0.1;
    // The per-spot bearing measurement (docs/daemon.md, "Bearing measurement"): "rigid" (the
    // paper's alignment, equation 4: one rotation for every sector) or "warp" (min-warping,
    // core/parallax_bearing.h: one core::ParallaxBearingTracker per spot pools the last frames'
    // sectors and lets each shift as a step away from the spot and its own depth would shift
    // it). The measurement's curve and uncertainty feed the heading filter, the MCL's bearing
    // term, the localizer's heading (multi_spot) and BearingEvent; the MCL's parallax term
    // reads the sector correlations either way.
    std::string bearing = "rigid";
    core::ParallaxBearingOptions warp;
    // A frame whose heading measurement is ambiguous (PoseEstimate.measured_heading_ambiguous:
    // another peak, or a likely 180-degree flip, holds at least
    // localizer.uncertainty.ambiguous_weight of the mixture) updates the heading filter with its
    // likelihood raised to this power (core::HeadingFilter::UpdateWithModes' frame_weight), so
    // that it cannot move the filter confidently. In [0, 1]; 1: as any other frame.
    double ambiguous_frame_weight = 0.25;
    // Per spot, the heading fitted over the last frames' refined bearings with the parallax of a
    // step along the body's axis removed (core/axial_parallax.h, docs/daemon.md "Fitted
    // bearing"): BearingEvent.SpotBearing.fitted_bearing_*. Not in the config file.
    core::AxialParallaxOptions axial_parallax;
  } localization;

  struct Goto {
    // The controller's options, with a tighter arrival radius and progress step than
    // core::GotoOptions' defaults: equation (6) compresses distances toward the spots' centroid
    // (a true 0.36 m reads as about 0.08 m in the world "tiny"), so the estimate is used as a
    // direction signal until the confidences balance (docs/daemon.md, "Arrival rule").
    core::GotoOptions controller = [] {
      core::GotoOptions o;
      o.arrival_radius_m = 0.03;
      o.progress_min_m = 0.01;
      return o;
    }();
    // The controller with "mcl": its estimate is in true metres (equation 6's compression does
    // not apply), so the arrival radius is core's scale, not the paper rule's.
    core::GotoOptions mcl_controller = [] {
      core::GotoOptions o;
      o.arrival_radius_m = 0.06;
      o.progress_min_m = 0.02;
      return o;
    }();
    // With "mcl" the settle period (of a go-to, and of MemorizeTarget) also lasts until the
    // estimate's position_std_m is below this (metres), at most settle_max_s robot seconds:
    // after a kidnapping the filter first has to find the robot again.
    double mcl_settle_std_m = 0.15;
    double settle_max_s = 10.0;
    // With "mcl", the final approach (core::FinalApproachOptions, as panoloc-eval's best): once
    // the controller arrives, or stops making progress after its best distance came within
    // final_no_progress_m of the target. Every look is pooled (core::FinalApproachTarget). The
    // config's final_steps, final_look_s and final_tolerance_m are its max_steps (0: no final
    // approach), look_s and tolerance_m. After the last step an average beyond final_no_progress_m
    // aborts the goal ("did not converge") instead of calling it arrived.
    core::FinalApproachOptions final_approach;
    double final_no_progress_m = 0.25;
    // ... and a walk whose best distance came within final_no_progress_m hands over to the
    // final approach after this many robot seconds without progress (mcl_controller's
    // progress_min_m), not the controller's progress_window_s: near the target the estimate
    // swings by 0.1-0.3 m and the walk chased it for the whole window (living room, seeds 1-12:
    // the go-to took a median 54 s with 30 s, 30 s with 8 s; docs/daemon.md, "Final approach").
    double final_handover_s = 8.0;
    // Abort when no position estimate was available for this long (robot seconds).
    double no_estimate_timeout_s = 10.0;
    // Robot seconds of localizing (head sweeping, body still) before the first step, so that
    // the sliding confidences reflect where the robot is now.
    double settle_s = 1.5;
    // Robot seconds between two controller updates (the arrival rule counts updates); the walk
    // command holds in between.
    double update_interval_s = 0.2;
    // Robot seconds between two progress events.
    double progress_interval_s = 0.25;
  } go_to;

  // Pace every frame to the robot's real time (--realtime). Without it goals and memorizing run
  // as fast as the machine allows, and plain localization is paced at idle_time_factor.
  bool realtime = false;
  // Robot seconds per wall second while localizing with nothing else to do (0: unpaced).
  double idle_time_factor = 1.0;
  // Lockstep (--lockstep): no frame is taken while no goal or memorize runs, so each request
  // lands on the frame its predecessors determine, not on one the wall clock picks. With the
  // fake robot a scripted session is then reproducible under any load; the robot does not
  // localize between goals. Not for a robot over the link, whose time is its own.
  bool lockstep = false;
  // Recent goals kept for GetGoalResult.
  int recent_goals = 64;

  std::string Validate() const;
};

// The state machine of panolocd (docs/daemon.md): idle, calibrating, learning, localizing,
// going to a target, fault. Synchronous: no thread and no clock. Execute() runs one request,
// Step() takes the robot's next frame and runs the jobs on it; time comes only from the robot's
// frames, so the same requests between the same frames give the same result however loaded the
// machine. The daemon's thread shell (daemon/engine.h) queues requests and paces the frames;
// tests and the experiments step it directly.
class EngineCore {
 public:
  // `sink` receives the events (may be null) and must outlive the core. `unix_micros` gives the
  // creation time of stored records (bookkeeping only; null: 0).
  EngineCore(const EngineOptions& options, std::unique_ptr<Robot> robot,
             std::unique_ptr<storage::ModelStore> store, EventSink* sink,
             std::function<int64_t()> unix_micros = nullptr);
  ~EngineCore();
  EngineCore(const EngineCore&) = delete;
  EngineCore& operator=(const EngineCore&) = delete;

  // Validates the options and loads the colour table, spots and targets from the store.
  // Returns an error message, empty on success. Problems with single records (a corrupt spot)
  // are logged to stderr and skipped, not fatal.
  std::string Load();
  // Runs one request. `reply` is called exactly once: before Execute returns, or for
  // MemorizeTarget at the frame that ends it.
  void Execute(uint64_t session_id, const proto::Request& request, ReplyFn reply);
  // Whether there is work for frames: a goal, a memorize, a SimAdvance, or localizing
  // (calibrated, spots).
  bool WantsFrames() const;
  // A goal, a memorize or a SimAdvance is running (the shell runs these unpaced).
  bool Busy() const { return goal_ != nullptr || memorize_ != nullptr || advance_.has_value(); }
  // Takes the robot's next frame and runs the jobs on it. Returns false (and takes no frame)
  // when nothing wants frames, or when the frame waits for the spot model (below). A robot
  // failure enters the fault state.
  bool Step();
  // The spot model (the MCL's spot frames and sector depths) is computed beside the frames
  // whenever the spots change and installed at a fixed frame after the change
  // (PositionEstimator::BeginFrame, docs/daemon.md "Spot model jobs"). When that frame comes
  // before the job is done, Step waits for it (the default: stepped runs stay deterministic),
  // or with set_wait_for_model(false) returns false at once without taking a frame, and
  // WaitingForModel() is true until a Step takes one; the callback of
  // set_model_ready_callback (called on the job's thread) says when to try again.
  void set_wait_for_model(bool wait) { wait_for_model_ = wait; }
  // The end of a learn's scan (the heading fit against the spots learned before, the drift
  // correction and the new model) is computed the same way on a thread of its own: the next
  // Step applies it before it takes a frame, waiting for it as for the spot model.
  bool WaitingForModel() const {
    return waiting_for_model_ && (scan_end_ != nullptr || position_->ModelPending()) &&
           WantsFrames();
  }
  void set_model_ready_callback(std::function<void()> callback) {
    {
      std::lock_guard<std::mutex> lock(ready_mutex_);
      ready_callback_ = callback;
    }
    position_->SetModelReadyCallback(std::move(callback));
  }
  // Aborts the running goal and memorize with `reason` and stops the body.
  void Shutdown(const std::string& reason);

  // The robot time of the last frame (0 before the first) and the robot's frame period.
  double robot_time_s() const { return have_frame_ ? last_frame_.time_s : 0.0; }
  double frame_period_s() const { return robot_->frame_period_s(); }
  uint64_t frames() const { return frames_; }
  const EngineOptions& options() const { return options_; }
  // GetStatus's frames_per_second and time_factor come from here (the shell measures them on
  // the wall clock; the core never reads one). Returns false when there is no recent figure.
  void set_rate_source(std::function<bool(double* frames_per_second, double* time_factor)> f) {
    rate_source_ = std::move(f);
  }

 private:
  struct Goal;
  struct Memorize;
  struct Command {
    uint64_t session = 0;
    proto::Request request;
    ReplyFn reply;
  };

  void Execute(Command& command);
  void ProcessFrame(RobotFrame& frame);
  void EnterFault(const std::string& reason);
  // Answers the pending MemorizeTarget with `code` and stops its turn.
  void AbortMemorize(proto::Status::Code code, const std::string& reason);
  void SetState(proto::EngineState state, const std::string& reason);
  proto::EngineState RestingState() const;
  void UpdateRestingState();

  // Request handlers (engine thread); each answers through `reply` exactly once.
  void DoGetStatus(Command& c);
  void DoStartGoal(Command& c);
  void DoCancelGoal(Command& c);
  void DoGetGoalResult(Command& c);
  void DoListSpots(Command& c);
  void DoRenameSpot(Command& c);
  void DoForgetSpot(Command& c);
  void DoListTargets(Command& c);
  void DoRenameTarget(Command& c);
  void DoForgetTarget(Command& c);
  void DoMemorizeTarget(Command& c);
  void DoExportSpot(Command& c);
  void DoImportSpot(Command& c);
  void DoSimTeleport(Command& c);
  void DoSimTruePose(Command& c);
  void DoSimAdvance(Command& c);
  // Answers a pending SimAdvance: with the true pose once its time has passed, or with `code`
  // and `reason` when it cannot finish.
  void FinishAdvance(proto::Status::Code code = proto::Status::OK, const std::string& reason = {});
  void DoClearFault(Command& c);

  // Jobs, one frame at a time.
  void CalibrateStep(const RobotFrame& frame);
  void LearnStep(const RobotFrame& frame);
  // At the end of a learn's scan: starts its computation on scan_end_thread_ (the heading fit
  // of a turn the odometry did not see, the drift correction, the new model).
  void StartScanEnd(Goal& g);
  // Applies the finished scan end to its learn, when that is still the goal (a refusal ends
  // it). Without `wait` returns false at once while it is being computed.
  bool FinishScanEnd(bool wait);
  void LocalizeStep(const RobotFrame& frame);
  // localization.bearing "warp": each spot's min-warping bearing replaces its rigid one in `r`
  // (curve, rotation, heading, uncertainty), and the localizer's heading is recomputed from
  // them.
  void ApplyWarp(const core::FrameFeatures& features, const RobotFrame& frame,
                 core::LocalizationResult* r);
  // The frame's heading measurement: the mixture of the matched spots' bearing modes (each
  // spot weighted by its frame confidence) into frame_modes_ for the heading filter (with warp
  // each mode widened by what the spot's measurement knows it cannot resolve), and the summary
  // of the widened mixture (rigid too) into last_measurement_.
  void MeasureFrameHeading(const core::LocalizationResult& r, const RobotFrame& frame);
  // Predicts and updates the heading filter with one localized frame (frame_modes_).
  void HeadingFilterStep(const core::LocalizationResult& r, const RobotFrame& frame);
  void GotoStep(const RobotFrame& frame);
  // The final approach of a go-to with "mcl" (Goto::final_steps).
  void FinalApproachStep(const RobotFrame& frame);
  // The goal's displacement to its target or spot in the map frame, if there is an estimate.
  std::optional<Eigen::Vector2d> GotoDisplacement(const RobotFrame& frame) const;
  void MemorizeStep(const RobotFrame& frame);
  void SweepHead(const RobotFrame& frame, double limit_deg);

  // Goals.
  void FinishGoal(proto::GoalInfo::State state, const std::string& reason);
  // The current goal's progress event with its id, kind, phase, fraction and elapsed time.
  proto::Event ProgressEvent(const std::string& phase, double fraction) const;
  void PublishProgress(const std::string& phase, double fraction, double coverage = 0.0);
  // A go-to's progress with its estimate: distance (m) and bearing (rad) to the target.
  void PublishGotoProgress(const std::string& phase, double fraction, double distance_m,
                           double bearing_rad, double confidence);
  proto::GoalInfo* FindGoal(uint64_t goal_id);

  // Spots and localization.
  std::string ReloadSpots();  // from the store; rebuilds the localizer
  // With no spot left the map frame is gone: forgets the odometry anchor, the learns' reference
  // heading and drift estimate and the heading filter, so the next learn starts a new map at
  // the origin instead of being placed and turned by spots that no longer exist.
  void ResetMapFrame();
  // Normalises the frame's exposure, gamma and white balance as the colour table in use expects
  // (the stored calibration's mode; while calibrating the configured one, and the frames that
  // score the camera settings stay as captured).
  void NormalizeIllumination(RobotFrame& frame);
  void RebuildLocalizer();
  core::FrameFeatures Features(const RobotFrame& frame, double reference_heading_rad) const;
  double MapFromOdomOffset() const;  // radians; the heading of the odometry frame in the map
  double HeadingNow(const Odometry& odometry) const;  // map heading: the estimator's, else ours
  // The settled map heading of the odometry frame (Learning::reference_*), or null with the
  // reason in `*why`.
  std::optional<double> SettledMapOffset(std::string* why) const;
  proto::PoseEstimate PoseNow() const;
  void Publish(proto::Event event, uint64_t owner = 0);
  int64_t UnixMicros() const;

  EngineOptions options_;
  std::unique_ptr<Robot> robot_;
  std::unique_ptr<storage::ModelStore> store_;
  EventSink* sink_;
  core::CameraIntrinsics intrinsics_;

  std::function<int64_t()> unix_micros_;
  std::function<bool(double*, double*)> rate_source_;

  proto::EngineState state_ = proto::ENGINE_STATE_IDLE;
  std::string state_reason_;
  std::string fault_reason_;
  std::optional<storage::Calibration> calibration_;
  std::optional<core::IlluminationNormalizer> normalizer_;  // of normalizer_mode_
  core::IlluminationOptions::Mode normalizer_mode_ = core::IlluminationOptions::Mode::kOff;
  CameraSettings camera_;
  std::vector<storage::Spot> spots_;  // sorted by name
  std::unique_ptr<core::Localizer> localizer_;
  std::unique_ptr<PositionEstimator> position_;
  std::optional<double> map_offset_rad_;  // last heading estimate minus odometry heading
  std::deque<double> recent_offsets_;     // map_offset_rad_ of the last localized frames
  std::optional<core::LocalizationResult> last_localization_;
  std::vector<std::string> matched_last_frame_;
  // The heading filter (map frame) and its bookkeeping.
  std::optional<core::HeadingFilter> heading_filter_;
  std::optional<double> heading_filter_last_odom_;
  uint64_t heading_filter_updates_ = 0;   // since the last (re)start
  uint64_t heading_filter_frames_ = 0;    // localized frames since its first update
  uint32_t heading_filter_restarts_ = 0;  // kidnappings detected in this run
  std::vector<core::BearingMode> frame_modes_, spot_modes_, measured_modes_;  // scratch
  // localization.bearing "warp": one tracker per localizer spot (same order), the last frame's
  // bearing per spot, and each spot's last valid rotation (odometry -> map frame).
  std::vector<core::ParallaxBearingTracker> warp_trackers_;
  std::vector<core::ParallaxBearing> warp_last_;
  std::vector<std::optional<double>> warp_offsets_rad_;
  // Per localizer spot, this frame's widening of the rigid bearing's modes (radians; 0 until
  // the spot's axial-parallax fit is valid).
  std::vector<double> frame_extra_sigma_rad_;
  // The last localized frame's heading measurement (MeasureFrameHeading) and the odometry
  // heading it was taken at; empty when no spot matched.
  struct HeadingMeasurement {
    core::BearingUncertainty uncertainty;  // rotation odometry -> map frame
    double odom_heading_rad = 0.0;
  };
  std::optional<HeadingMeasurement> last_measurement_;
  // Per spot name: the axial-parallax fit of its refined bearings (emptied when spots reload).
  std::map<std::string, core::AxialParallaxFit> axial_fits_;
  // The spot learned in this run that anchors odometry-based spot positions.
  struct Anchor {
    Eigen::Vector2d map_position;
    Odometry odometry;
    double map_offset_rad = 0.0;
  };
  std::optional<Anchor> anchor_;
  // The map heading of the odometry frame by dead reckoning from the first spot learned in this
  // run, with every later scan's fitted drift removed: the reference heading of the next learn.
  // (The localizer's heading, map_offset_rad_, is off by up to a sector and more between spots;
  // spots learned in its frames disagreed by that much, which the MCL took for position.)
  std::optional<double> learn_offset_rad_;
  // The odometry heading error estimated by the learning scans' loop closures (as panoloc-eval's
  // Runner carries it): the sum of the scans' fitted drifts and its sigma. The drift itself is
  // removed from the map heading through the learn's ref_offset_rad (anchor_, map_offset_rad_).
  double drift_error_rad_ = 0.0;
  double drift_sigma_rad_ = 0.0;
  std::unique_ptr<Goal> goal_;
  // The scan end being computed (StartScanEnd) and its thread; null when none.
  struct ScanEnd;
  std::shared_ptr<ScanEnd> scan_end_;
  std::thread scan_end_thread_;
  std::mutex ready_mutex_;
  std::function<void()> ready_callback_;  // set_model_ready_callback's, under ready_mutex_
  std::unique_ptr<Memorize> memorize_;
  // A SimAdvance waiting for the robot time `until_s` (its reply is sent then).
  struct Advance {
    Command command;
    double until_s = 0.0;
  };
  std::optional<Advance> advance_;
  std::deque<proto::GoalInfo> recent_goals_;
  uint64_t next_goal_id_ = 1;
  RobotFrame last_frame_;
  bool have_frame_ = false;
  uint64_t frames_ = 0;
  double head_sweep_direction_ = 1.0;
  bool wait_for_model_ = true;
  bool waiting_for_model_ = false;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_ENGINE_CORE_H_
