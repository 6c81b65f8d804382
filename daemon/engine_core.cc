#include "daemon/engine_core.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <iostream>
#include <numbers>
#include <sstream>

#include "core/bearing_refinement.h"
#include "core/horizon.h"
#include "proto/engine_state.h"
#include "storage/conversions.h"
#include "storage/records.h"

namespace panoloc::daemon {

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
constexpr int kNumCameraSettings = 9;  // 3 gains x 3 shutters
// The learning scan keeps every this-many-th frame's matches for the heading fit at the spot.
constexpr int kHeadingFitEvery = 3;

using core::WrapRad;  // (-pi, pi]

proto::Status::Code ToCode(storage::StatusCode code) {
  // The storage codes are numbered as gRPC's.
  return static_cast<proto::Status::Code>(static_cast<int>(code));
}

proto::Reply StorageError(uint64_t id, const storage::Status& status) {
  return MakeReply(id, ToCode(status.code), status.message);
}

proto::SpotInfo ToSpotInfo(const storage::Spot& spot) {
  proto::SpotInfo info;
  info.set_name(spot.name);
  info.set_x_m(spot.learned.position.x());
  info.set_y_m(spot.learned.position.y());
  info.set_heading_reference_deg(spot.heading_reference_rad / kDeg);
  info.set_self_confidence(spot.learned.self_confidence);
  info.set_created_time_us(spot.created_time_us);
  return info;
}

proto::TargetInfo ToTargetInfo(const storage::Target& target) {
  proto::TargetInfo info;
  info.set_name(target.name);
  for (const auto& c : target.confidences) {
    auto* sc = info.add_confidences();
    sc->set_spot_name(c.spot_name);
    sc->set_confidence(c.confidence);
  }
  if (target.pose) {
    auto* p = info.mutable_pose();
    p->set_valid(true);
    p->set_heading_valid(true);
    p->set_x_m(target.pose->x_m);
    p->set_y_m(target.pose->y_m);
    p->set_heading_deg(core::WrapDeg(target.pose->heading_rad / kDeg));
  }
  info.set_created_time_us(target.created_time_us);
  info.set_num_views(static_cast<uint32_t>(target.views.size()));
  return info;
}

const char* KindName(proto::GoalInfo::Kind kind) {
  switch (kind) {
    case proto::GoalInfo::CALIBRATE:
      return "calibrate";
    case proto::GoalInfo::LEARN_SPOT:
      return "learn spot";
    case proto::GoalInfo::GO_TO:
      return "go to";
    default:
      return "goal";
  }
}

std::string Fixed(double v, int digits = 2) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << v;
  return s.str();
}

// Why a learning scan at `position` contradicts that position (empty when it does not): it sees
// a spot learned before as from that spot's own place.
std::string ScanPlaceContradiction(const core::ScanPlaceVerdict& v,
                                   const std::vector<core::LocalizerSpot>& before,
                                   const Eigen::Vector2d& position) {
  if (!v.contradicts || v.spot >= static_cast<int>(before.size())) return {};
  const core::LocalizerSpot& spot = before[v.spot];
  const std::string at = "(" + Fixed(position.x()) + ", " + Fixed(position.y()) + ")";
  const std::string there = "(" + Fixed(spot.position.x()) + ", " + Fixed(spot.position.y()) + ")";
  const std::string d = Fixed(v.distance_m);
  return "the scan contradicts the position " + at + ": " + std::to_string(v.agree_with_odometry) +
         " of " + std::to_string(v.votes) + " frame matches with spot '" + spot.name + "', " + d +
         " m from there, agree with its model at rotation 0, as they do on that spot's own place " +
         "(" + d + " m away the parallax would shift many of them): the robot stands at or near '" +
         spot.name + "' " + there + ". Nothing stored. Carry the robot to " + at +
         ", or give the position it stands at with --at, and learn again "
         "(learning.place_check_min_agreement)";
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Options

std::string EngineOptions::Validate() const {
  const auto& c = calibration;
  if (std::string e = c.procedure.Validate(); !e.empty()) return e;
  if (c.procedure.num_settings != kNumCameraSettings) {
    return "calibration.num_settings must be 9 (3 gains x 3 shutters)";
  }
  if (c.procedure.clustering.num_classes != core::kNumClasses) {
    return "calibration.clustering.num_classes must be " + std::to_string(core::kNumClasses) +
           " (the sector features use 10 x 10 colour pairs)";
  }
  if (!(c.body_turn_rate_deg_s >= 0 && c.body_turn_rate_deg_s <= 180)) {
    return "calibration.body_turn_rate_deg_s must be in [0, 180]";
  }
  if (std::string e = learning.scan.Validate(); !e.empty()) return "learning." + e;
  if (learning.self_check_frames < 1) return "learning.self_check_frames must be >= 1";
  if (std::string e = learning.drift.Validate(); !e.empty()) return "learning." + e;
  if (learning.reference_min_updates < 1) return "learning.reference_min_updates must be >= 1";
  if (!(learning.reference_max_std_deg > 0 && learning.reference_max_std_deg <= 180)) {
    return "learning.reference_max_std_deg must be in (0, 180]";
  }
  if (learning.drift_buffer_bytes < 1) return "learning.drift_buffer_bytes must be >= 1";
  if (std::string e = learning.unseen_turn.Validate(); !e.empty()) return "learning." + e;
  if (std::string e = learning.place_check.Validate(); !e.empty()) return "learning." + e;
  const auto& l = localization;
  if (std::string e = l.features.Validate(); !e.empty()) return "localization." + e;
  if (std::string e = l.localizer.Validate(); !e.empty()) return "localization." + e;
  if (!(l.head_sweep_limit_deg >= 0 && l.head_sweep_limit_deg <= 90)) {
    return "localization.head_sweep_limit_deg must be in [0, 90]";
  }
  if (l.memorize_frames < 1) return "localization.memorize_frames must be >= 1";
  if (!(l.memorize_turn_rate_deg_s >= 0 && l.memorize_turn_rate_deg_s <= 90)) {
    return "localization.memorize_turn_rate_deg_s must be in [0, 90]";
  }
  if (l.position_method != "mcl" && l.position_method != "multi_spot") {
    return "localization.position_method must be \"mcl\" (Monte Carlo localization, the "
           "default) or \"multi_spot\" (the paper's equation 6), got \"" +
           l.position_method + "\"";
  }
  if (std::string e = l.mcl.Validate(); !e.empty()) return e;
  if (std::string e = l.axial_parallax.Validate(); !e.empty()) return "localization." + e;
  if (std::string e = l.heading_filter_options.Validate(); !e.empty()) {
    return "localization.heading_filter " + e;
  }
  if (!(l.heading_kidnap_ratio >= 0 && l.heading_kidnap_ratio < 1)) {
    return "localization.heading_kidnap_ratio must be in [0, 1)";
  }
  if (l.bearing != "rigid" && l.bearing != "warp") {
    return "localization.bearing must be \"rigid\" (the paper's alignment, the default) or "
           "\"warp\" (min-warping), got \"" +
           l.bearing + "\"";
  }
  if (std::string e = l.warp.Validate(); !e.empty()) return "localization." + e;
  if (!(l.ambiguous_frame_weight >= 0 && l.ambiguous_frame_weight <= 1)) {
    return "localization.ambiguous_frame_weight must be in [0, 1]";
  }
  if (std::string e = go_to.controller.Validate(); !e.empty()) return "go_to." + e;
  if (std::string e = go_to.mcl_controller.Validate(); !e.empty()) return "go_to.mcl " + e;
  if (!(go_to.mcl_settle_std_m > 0)) return "go_to.mcl_settle_std_m must be > 0";
  if (!(go_to.settle_max_s >= go_to.settle_s))
    return "go_to.settle_max_s must be >= go_to.settle_s";
  if (!(go_to.no_estimate_timeout_s > 0)) return "go_to.no_estimate_timeout_s must be > 0";
  if (go_to.final_approach.max_steps < 0) return "go_to.final_steps must be >= 0";
  if (!(go_to.final_approach.look_s > 0)) return "go_to.final_look_s must be > 0";
  if (!(go_to.final_approach.tolerance_m >= 0)) return "go_to.final_tolerance_m must be >= 0";
  if (!(go_to.final_no_progress_m >= 0)) return "go_to.final_no_progress_m must be >= 0";
  if (!(go_to.final_handover_s > 0)) return "go_to.final_handover_s must be > 0";
  if (!(go_to.progress_interval_s >= 0)) return "go_to.progress_interval_s must be >= 0";
  if (!(go_to.settle_s >= 0)) return "go_to.settle_s must be >= 0";
  if (!(go_to.update_interval_s >= 0)) return "go_to.update_interval_s must be >= 0";
  if (!(idle_time_factor >= 0)) return "idle_time_factor must be >= 0";
  if (recent_goals < 1) return "recent_goals must be >= 1";
  return {};
}

// ---------------------------------------------------------------------------------------------
// Jobs

struct EngineCore::Goal {
  uint64_t id = 0;
  uint64_t owner = 0;
  proto::GoalInfo::Kind kind = proto::GoalInfo::KIND_UNSPECIFIED;
  std::string name;
  bool started = false;
  double start_time_s = 0.0;
  bool cancel = false;
  double last_progress_s = -1e300;
  proto::GoalInfo result;  // kind-specific result fields, merged on success

  // Calibrate.
  std::unique_ptr<core::CalibrationProcedure> calibration;

  // Learn spot.
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double ref_offset_rad = 0.0;  // map heading of the odometry frame while learning
  std::unique_ptr<core::ScanPlanner> planner;
  core::SpotLearner learner;
  // The scan's frames for the drift correction (every keep_every-th frame).
  std::vector<core::ScanFrame> scan_frames;
  size_t scan_frame_bytes = 0;
  int keep_every = 1;
  int scan_frame_count = 0;
  std::optional<core::PanoramaModel> corrected_model;
  std::string drift_summary;
  // The scan's frames against the spots learned before: a turn the odometry did not see.
  core::UnseenTurnCheck turn_check;
  std::vector<ScanFrameMatches> heading_frames;  // for PositionEstimator::FitHeadingAt
  std::string turn_summary;
  double turn_correction_rad = 0.0;  // the heading fit's, added to the scan's headings
  // The scan's frames against the spots learned before: the place it was taken at.
  core::ScanPlaceCheck place_check;
  std::string place_summary;
  double coverage = 0.0;
  bool self_check = false;
  std::shared_ptr<const core::MatchModel> self_model;
  int self_frames = 0;
  int self_valid = 0;
  double self_sum = 0.0;
  std::vector<core::AppearanceSample> self_samples;  // the new spot seen from itself

  // Go to.
  bool to_target = false;
  MemorisedTarget target;
  Eigen::Vector2d spot_position = Eigen::Vector2d::Zero();
  std::unique_ptr<core::GotoController> controller;
  std::optional<double> initial_distance;
  double last_estimate_s = 0.0;
  double last_update_s = -1e300;
  bool controller_started = false;  // the settle period is over
  // The final approach (mcl; go_to.final_*): looking (no step controller) or walking a step.
  bool final_phase = false;
  std::string walk_end;  // how the walk before it ended, for the result
  int final_steps = 0;   // steps walked
  double final_look_start_s = 0.0;
  int final_looks = 0;                     // frames of the current look with an estimate
  core::FinalApproachTarget final_target;  // every look's estimates, pooled (odometry frame)
  Eigen::Vector2d step_goal = Eigen::Vector2d::Zero();  // odometry frame
  std::unique_ptr<core::GotoController> step_controller;
};

struct EngineCore::Memorize {
  Command command;
  std::string name;
  bool overwrite = false;
  int frames = 0;
  int total = 0;
  int used = 0;
  // The settling part is over: at least the first third of `total`, and with mcl until the
  // position estimate is sure (go_to.mcl_settle_std_m, at most go_to.settle_max_s).
  bool settled = false;
  double start_s = 0.0;  // robot time of the first frame
  TargetConfidences sum;
  // mcl with localization.memorize_turn_rate_deg_s > 0: after the settling third the robot
  // turns once in place and the position estimate is kept per view direction.
  bool turn = false;
  double turned_rad = 0.0;
  std::optional<double> last_odom_heading;
  std::optional<double> turn_start_s;  // robot time of the turn's first frame
  core::ViewTarget views;
};

EngineCore::EngineCore(const EngineOptions& options, std::unique_ptr<Robot> robot,
                       std::unique_ptr<storage::ModelStore> store, EventSink* sink,
                       std::function<int64_t()> unix_micros)
    : options_(options),
      robot_(std::move(robot)),
      store_(std::move(store)),
      sink_(sink),
      unix_micros_(std::move(unix_micros)) {
  // The camera's place on the robot is the robot's to say (the parallax measurement's rays
  // start there).
  options_.localization.mcl.head = robot_->head_geometry();
  position_ = options_.localization.position_method == "multi_spot"
                  ? MakeMultiSpotPositionEstimator(options_.localization.localizer.multi_spot)
                  : MakeMclPositionEstimator(options_.localization.mcl,
                                             options_.localization.localizer.multi_spot);
}

EngineCore::~EngineCore() {
  // The scan end reads the position estimator and calls the ready callback.
  if (scan_end_thread_.joinable()) scan_end_thread_.join();
}

std::string EngineCore::Load() {
  if (std::string err = options_.Validate(); !err.empty()) return err;
  if (options_.localization.heading_filter) {
    heading_filter_.emplace(options_.localization.heading_filter_options);
  }
  intrinsics_ = robot_->intrinsics();
  auto cal = store_->LoadColorTable();
  if (cal.ok()) {
    calibration_ = std::move(cal).value();
    camera_ = {calibration_->camera.gain, calibration_->camera.shutter};
  } else if (cal.status().code != storage::StatusCode::kNotFound) {
    std::cerr << "panolocd: warning: the stored colour table cannot be used ("
              << cal.status().ToString() << "); calibrate again\n";
  }
  try {
    robot_->SetCamera(camera_);
  } catch (const std::exception& e) {
    return std::string("robot: ") + e.what();
  }
  if (std::string err = ReloadSpots(); !err.empty()) return err;
  UpdateRestingState();
  return {};
}

void EngineCore::Execute(uint64_t session_id, const proto::Request& request, ReplyFn reply) {
  Command c{session_id, request, std::move(reply)};
  Execute(c);
}

bool EngineCore::WantsFrames() const {
  if (state_ == proto::ENGINE_STATE_FAULT) return false;
  if (goal_ || memorize_ || advance_) return true;
  return calibration_.has_value() && localizer_ != nullptr;
}

bool EngineCore::Step() {
  if (!WantsFrames()) return false;
  if (scan_end_) {
    waiting_for_model_ = !FinishScanEnd(wait_for_model_);
    if (waiting_for_model_) return false;
    if (!WantsFrames()) return false;
  }
  waiting_for_model_ = !position_->BeginFrame(wait_for_model_);
  if (waiting_for_model_) return false;
  RobotFrame frame;
  try {
    frame = robot_->NextFrame();
  } catch (const std::exception& e) {
    EnterFault(std::string("robot failed: ") + e.what());
    return true;
  }
  try {
    ProcessFrame(frame);
  } catch (const std::exception& e) {
    // A bug or a bad model, not a robot failure: end the job, keep running.
    std::cerr << "panolocd: error while processing a frame: " << e.what() << "\n";
    if (goal_) FinishGoal(proto::GoalInfo::ABORTED, std::string("internal error: ") + e.what());
    if (memorize_) AbortMemorize(proto::Status::INTERNAL, e.what());
  }
  if (advance_ && frame.time_s >= advance_->until_s) FinishAdvance();
  return true;
}

void EngineCore::Shutdown(const std::string& reason) {
  if (goal_) FinishGoal(proto::GoalInfo::ABORTED, reason);
  if (memorize_) AbortMemorize(proto::Status::UNAVAILABLE, reason);
  if (advance_) FinishAdvance(proto::Status::UNAVAILABLE, reason);
  try {
    robot_->SetBody({});
  } catch (const std::exception&) {
  }
}

void EngineCore::NormalizeIllumination(RobotFrame& frame) {
  using Mode = core::IlluminationOptions::Mode;
  Mode mode = Mode::kOff;
  if (goal_ && goal_->kind == proto::GoalInfo::CALIBRATE) {
    if (goal_->calibration->ChoosingExposure()) return;
    mode = options_.calibration.illumination;
  } else if (calibration_) {
    mode = calibration_->illumination;
  }
  if (mode == Mode::kOff) return;
  if (!normalizer_ || normalizer_mode_ != mode) {
    core::IlluminationOptions o;
    o.mode = mode;
    normalizer_.emplace(o);
    normalizer_mode_ = mode;
  }
  normalizer_->Normalize(&frame.image);
}

void EngineCore::ProcessFrame(RobotFrame& frame) {
  NormalizeIllumination(frame);
  ++frames_;
  have_frame_ = true;
  last_frame_.time_s = frame.time_s;
  last_frame_.joints = frame.joints;
  last_frame_.odometry = frame.odometry;
  matched_last_frame_.clear();

  if (goal_) {
    Goal& g = *goal_;
    if (!g.started) {
      g.started = true;
      g.start_time_s = frame.time_s;
      if (auto* info = FindGoal(g.id)) info->set_start_time_s(frame.time_s);
    }
    if (g.cancel) {
      FinishGoal(proto::GoalInfo::CANCELED, "canceled by request");
    }
  }
  if (goal_ && goal_->kind == proto::GoalInfo::CALIBRATE) {
    CalibrateStep(frame);
    return;
  }
  if (goal_ && goal_->kind == proto::GoalInfo::LEARN_SPOT) {
    LearnStep(frame);
    return;
  }
  if (!calibration_ || !localizer_) {
    SweepHead(frame, 0.0);
    return;
  }
  LocalizeStep(frame);
  if (goal_ && goal_->kind == proto::GoalInfo::GO_TO) GotoStep(frame);
  SweepHead(frame, options_.localization.head_sweep_limit_deg);
  if (memorize_) MemorizeStep(frame);
}

void EngineCore::Execute(Command& c) {
  const auto& r = c.request;
  switch (r.body_case()) {
    case proto::Request::kGetStatus:
      return DoGetStatus(c);
    case proto::Request::kStartGoal:
      return DoStartGoal(c);
    case proto::Request::kCancelGoal:
      return DoCancelGoal(c);
    case proto::Request::kGetGoalResult:
      return DoGetGoalResult(c);
    case proto::Request::kListSpots:
      return DoListSpots(c);
    case proto::Request::kRenameSpot:
      return DoRenameSpot(c);
    case proto::Request::kForgetSpot:
      return DoForgetSpot(c);
    case proto::Request::kListTargets:
      return DoListTargets(c);
    case proto::Request::kRenameTarget:
      return DoRenameTarget(c);
    case proto::Request::kForgetTarget:
      return DoForgetTarget(c);
    case proto::Request::kMemorizeTarget:
      return DoMemorizeTarget(c);
    case proto::Request::kExportSpot:
      return DoExportSpot(c);
    case proto::Request::kImportSpot:
      return DoImportSpot(c);
    case proto::Request::kSimTeleport:
      return DoSimTeleport(c);
    case proto::Request::kSimTruePose:
      return DoSimTruePose(c);
    case proto::Request::kSimAdvance:
      return DoSimAdvance(c);
    case proto::Request::kClearFault:
      return DoClearFault(c);
    default:
      c.reply(MakeReply(
          r.id(), proto::Status::UNIMPLEMENTED,
          "request type " + std::to_string(r.body_case()) + " is not handled by the engine"));
  }
}

// ---------------------------------------------------------------------------------------------
// State

proto::EngineState EngineCore::RestingState() const {
  if (!fault_reason_.empty()) return proto::ENGINE_STATE_FAULT;
  if (goal_) {
    switch (goal_->kind) {
      case proto::GoalInfo::CALIBRATE:
        return proto::ENGINE_STATE_CALIBRATING;
      case proto::GoalInfo::LEARN_SPOT:
        return proto::ENGINE_STATE_LEARNING;
      default:
        return proto::ENGINE_STATE_GOING_TO_TARGET;
    }
  }
  if (calibration_ && localizer_) return proto::ENGINE_STATE_LOCALIZING;
  return proto::ENGINE_STATE_IDLE;
}

void EngineCore::UpdateRestingState() {
  const auto s = RestingState();
  std::string reason;
  switch (s) {
    case proto::ENGINE_STATE_FAULT:
      reason = fault_reason_;
      break;
    case proto::ENGINE_STATE_CALIBRATING:
    case proto::ENGINE_STATE_LEARNING:
    case proto::ENGINE_STATE_GOING_TO_TARGET:
      reason = std::string(KindName(goal_->kind)) +
               (goal_->name.empty() ? "" : " '" + goal_->name + "'") + " (goal " +
               std::to_string(goal_->id) + ")";
      break;
    case proto::ENGINE_STATE_LOCALIZING:
      reason = "matching " + std::to_string(spots_.size()) + " spot(s) on every frame";
      break;
    default:
      reason = !calibration_ ? "not calibrated" : "no spots learned";
      break;
  }
  SetState(s, reason);
}

void EngineCore::SetState(proto::EngineState state, const std::string& reason) {
  const auto previous = state_;
  state_reason_ = reason;
  if (state == previous) return;
  state_ = state;
  proto::Event ev;
  auto* se = ev.mutable_state();
  se->set_state(state);
  se->set_previous(previous);
  se->set_reason(reason);
  Publish(std::move(ev));
}

void EngineCore::EnterFault(const std::string& reason) {
  std::cerr << "panolocd: fault: " << reason << "\n";
  fault_reason_ = reason;
  if (goal_) FinishGoal(proto::GoalInfo::ABORTED, reason);
  if (memorize_) AbortMemorize(proto::Status::ABORTED, reason);
  if (advance_) FinishAdvance(proto::Status::UNAVAILABLE, reason);
  UpdateRestingState();
}

// ---------------------------------------------------------------------------------------------
// Helpers

int64_t EngineCore::UnixMicros() const {
  // Creation times of stored records only (bookkeeping, never a decision).
  return unix_micros_ ? unix_micros_() : 0;
}

void EngineCore::Publish(proto::Event event, uint64_t owner) {
  if (!sink_) return;
  if (event.time_s() == 0.0 && have_frame_) event.set_time_s(last_frame_.time_s);
  sink_->Publish(std::move(event), owner);
}

core::FrameFeatures EngineCore::Features(const RobotFrame& frame,
                                         double reference_heading_rad) const {
  const auto geometry = core::ViewGeometry::FromJoints(
      intrinsics_, frame.joints, reference_heading_rad, robot_->readout_time_s());
  return core::ExtractSectorFeatures(frame.image, calibration_->table, geometry,
                                     options_.localization.features);
}

double EngineCore::MapFromOdomOffset() const { return map_offset_rad_.value_or(0.0); }

std::optional<double> EngineCore::SettledMapOffset(std::string* why) const {
  const int min_updates = options_.learning.reference_min_updates;
  const double max_std = options_.learning.reference_max_std_deg * kDeg;
  if (!have_frame_) {
    *why = "no frame yet";
    return std::nullopt;
  }
  if (heading_filter_) {
    // The heading filter's estimate: predicted with the odometry, updated with every matched
    // spot's bearing modes.
    if (static_cast<int>(heading_filter_frames_) < min_updates) {
      *why = "the heading filter has run for " + std::to_string(heading_filter_frames_) + " of " +
             std::to_string(min_updates) + " frames";
      return std::nullopt;
    }
    const core::HeadingEstimate h = heading_filter_->Estimate();
    if (!(h.mode_sigma_rad <= max_std)) {
      *why = "the filtered heading's std is " + Fixed(h.mode_sigma_rad / kDeg, 1) +
             " degrees, more than " + Fixed(max_std / kDeg, 1);
      return std::nullopt;
    }
    return WrapRad(h.heading_rad - last_frame_.odometry.heading);
  }
  // Without the filter: the circular mean of the last frames' headings, their spread checked.
  if (static_cast<int>(recent_offsets_.size()) < min_updates) {
    *why = std::to_string(recent_offsets_.size()) + " of " + std::to_string(min_updates) +
           " consecutive frames localized";
    return std::nullopt;
  }
  double s = 0.0, c = 0.0;
  for (double o : recent_offsets_) {
    s += std::sin(o);
    c += std::cos(o);
  }
  const double r = std::clamp(std::hypot(s, c) / recent_offsets_.size(), 1e-12, 1.0);
  const double spread = std::sqrt(std::max(0.0, -2.0 * std::log(r)));
  if (!(spread <= max_std)) {
    *why = "the last frames' headings spread by " + Fixed(spread / kDeg, 1) +
           " degrees, more than " + Fixed(max_std / kDeg, 1);
    return std::nullopt;
  }
  return std::atan2(s, c);
}

double EngineCore::HeadingNow(const Odometry& odometry) const {
  if (auto h = position_->HeadingRad()) return *h;
  return WrapRad(odometry.heading + MapFromOdomOffset());
}

proto::PoseEstimate EngineCore::PoseNow() const {
  proto::PoseEstimate pose;
  const auto p = position_->Position();
  if (p) {
    pose.set_valid(true);
    pose.set_x_m(p->x());
    pose.set_y_m(p->y());
    pose.set_position_std_m(position_->PositionStdM());
    const Eigen::Matrix2d cov = position_->PositionCovariance();
    pose.set_x_std_m(std::sqrt(std::max(0.0, cov(0, 0))));
    pose.set_y_std_m(std::sqrt(std::max(0.0, cov(1, 1))));
    pose.set_xy_covariance_m2(cov(0, 1));
  }
  pose.set_method(position_->method());
  pose.set_bearing_method(options_.localization.bearing);
  if (last_measurement_) {
    const core::BearingUncertainty& u = last_measurement_->uncertainty;
    const double odom_deg = last_measurement_->odom_heading_rad / kDeg;
    pose.set_measured_heading_valid(true);
    pose.set_measured_heading_deg(core::WrapDeg(u.rotation_deg + odom_deg));
    pose.set_measured_heading_sigma_deg(u.sigma_deg);
    pose.set_measured_heading_ambiguous(u.ambiguous);
    pose.set_measured_heading_likely_flip(u.likely_flip);
    pose.set_measured_heading_alternative_weight(u.alternative_weight);
    if (u.alternative_weight > 0) {
      pose.set_measured_heading_alternative_deg(
          core::WrapDeg(u.alternative_rotation_deg + odom_deg));
    }
  }
  if (heading_filter_) {
    pose.set_heading_filter_restarts(heading_filter_restarts_);
    if (heading_filter_updates_ > 0) {
      const core::HeadingEstimate h = heading_filter_->Estimate();
      pose.set_filtered_heading_valid(true);
      pose.set_filtered_heading_deg(core::WrapDeg(h.heading_rad / kDeg));
      pose.set_filtered_heading_std_deg(h.mode_sigma_rad / kDeg);
    }
  }
  if (auto h = position_->HeadingRad()) {
    // The estimator tracks the heading itself (mcl).
    pose.set_heading_deg(core::WrapDeg(*h / kDeg));
    pose.set_heading_valid(true);
    pose.set_heading_std_deg(position_->HeadingStdRad() / kDeg);
    return pose;
  }
  if (have_frame_) {
    pose.set_heading_deg(
        core::WrapDeg((last_frame_.odometry.heading + MapFromOdomOffset()) / kDeg));
  }
  pose.set_heading_valid(map_offset_rad_.has_value());
  if (last_localization_) {
    // Circular spread of the per-spot headings, weighted by their sliding confidences.
    double s = 0, c = 0, total = 0;
    for (const auto& m : last_localization_->matches) {
      if (!m.valid) continue;
      const double w = std::max(0.0, m.smoothed_confidence);
      s += w * std::sin(m.heading_deg * kDeg);
      c += w * std::cos(m.heading_deg * kDeg);
      total += w;
    }
    if (total > 0) {
      const double r = std::clamp(std::hypot(s, c) / total, 1e-9, 1.0);
      pose.set_heading_std_deg(std::sqrt(std::max(0.0, -2.0 * std::log(r))) / kDeg);
    }
  }
  return pose;
}

std::string EngineCore::ReloadSpots() {
  axial_fits_.clear();  // a spot learned again has a new model
  auto listing = store_->ListSpots();
  if (!listing.ok()) return "cannot read the spots: " + listing.status().ToString();
  for (const auto& bad : listing->corrupt) {
    std::cerr << "panolocd: warning: spot '" << bad.name
              << "' is unreadable and skipped: " << bad.status.ToString() << "\n";
  }
  spots_ = std::move(listing->spots);
  RebuildLocalizer();
  return {};
}

void EngineCore::ResetMapFrame() {
  anchor_.reset();
  learn_offset_rad_.reset();
  drift_error_rad_ = 0.0;
  drift_sigma_rad_ = 0.0;
  map_offset_rad_.reset();
  recent_offsets_.clear();
  if (heading_filter_) heading_filter_.emplace(options_.localization.heading_filter_options);
  heading_filter_last_odom_.reset();
  heading_filter_updates_ = 0;
  heading_filter_frames_ = 0;
}

void EngineCore::RebuildLocalizer() {
  last_localization_.reset();
  last_measurement_.reset();
  warp_trackers_.clear();
  warp_last_.clear();
  warp_offsets_rad_.clear();
  if (spots_.empty()) {
    localizer_.reset();
    position_->SetSpots({});
    return;
  }
  std::vector<core::LocalizerSpot> spots;
  for (const auto& s : spots_) {
    core::LocalizerSpot ls;
    ls.name = s.name;
    ls.position = s.learned.position;
    ls.self_confidence = s.learned.self_confidence;
    // A spot whose name and model are unchanged keeps its match model (a learn or forget of
    // another spot builds only what changed: a match model is 40,000 logarithms).
    if (localizer_) {
      for (const core::LocalizerSpot& old : localizer_->spots()) {
        if (old.name == s.name && old.panorama && old.model && *old.panorama == s.model) {
          ls.model = old.model;
          ls.panorama = old.panorama;
          break;
        }
      }
    }
    if (!ls.model) {
      ls.model =
          std::make_shared<core::MatchModel>(s.model, options_.localization.localizer.alignment);
      ls.panorama = std::make_shared<core::PanoramaModel>(s.model);
    }
    spots.push_back(std::move(ls));
  }
  position_->SetSpots(spots);
  core::LocalizerOptions lo = options_.localization.localizer;
  lo.keep_sector_correlation =
      options_.localization.position_method == "mcl" && options_.localization.mcl.parallax;
  lo.keep_scaled_correlation =
      lo.keep_sector_correlation && options_.localization.mcl.parallax_scale;
  lo.features = options_.localization.features;
  localizer_ = std::make_unique<core::Localizer>(lo, std::move(spots));
  if (options_.localization.bearing == "warp") {
    warp_trackers_.assign(localizer_->spots().size(),
                          core::ParallaxBearingTracker(options_.localization.warp));
    warp_last_.assign(localizer_->spots().size(), core::ParallaxBearing{});
    warp_offsets_rad_.assign(localizer_->spots().size(), std::nullopt);
  }
}

proto::GoalInfo* EngineCore::FindGoal(uint64_t goal_id) {
  for (auto& g : recent_goals_) {
    if (g.goal_id() == goal_id) return &g;
  }
  return nullptr;
}

void EngineCore::SweepHead(const RobotFrame& frame, double limit_deg) {
  const double tilt = options_.localization.head_tilt_deg * kDeg;
  if (limit_deg <= 0) {
    robot_->SetHead({0.0, tilt, 0.0});
    return;
  }
  const double limit = limit_deg * kDeg;
  const double tolerance = 2.0 * kDeg;
  const double pan = frame.joints.head_pan;
  if (head_sweep_direction_ > 0 && pan >= limit - tolerance) head_sweep_direction_ = -1;
  if (head_sweep_direction_ < 0 && pan <= -limit + tolerance) head_sweep_direction_ = 1;
  robot_->SetHead({head_sweep_direction_ * limit, tilt, 0.0});
}

// ---------------------------------------------------------------------------------------------
// Goals

proto::Event EngineCore::ProgressEvent(const std::string& phase, double fraction) const {
  const Goal& g = *goal_;
  proto::Event ev;
  auto* p = ev.mutable_goal_progress();
  p->set_goal_id(g.id);
  p->set_kind(g.kind);
  p->set_fraction(std::clamp(fraction, 0.0, 1.0));
  p->set_phase(phase);
  p->set_elapsed_s(have_frame_ ? last_frame_.time_s - g.start_time_s : 0.0);
  return ev;
}

void EngineCore::PublishProgress(const std::string& phase, double fraction, double coverage) {
  proto::Event ev = ProgressEvent(phase, fraction);
  ev.mutable_goal_progress()->set_coverage(coverage);
  Publish(std::move(ev), goal_->owner);
}

void EngineCore::PublishGotoProgress(const std::string& phase, double fraction, double distance_m,
                                     double bearing_rad, double confidence) {
  proto::Event ev = ProgressEvent(phase, fraction);
  auto* p = ev.mutable_goal_progress();
  p->set_bearing_to_target_deg(bearing_rad / kDeg);
  p->set_distance_m(distance_m);
  p->set_confidence(confidence);
  Publish(std::move(ev), goal_->owner);
}

void EngineCore::AbortMemorize(proto::Status::Code code, const std::string& reason) {
  if (!memorize_) return;
  std::unique_ptr<Memorize> m = std::move(memorize_);
  if (m->turn) {
    try {
      robot_->SetBody({});
    } catch (const std::exception&) {
    }
  }
  m->command.reply(MakeReply(m->command.request.id(), code, reason));
}

void EngineCore::FinishGoal(proto::GoalInfo::State state, const std::string& reason) {
  if (!goal_) return;
  try {
    robot_->SetBody({});
  } catch (const std::exception&) {
  }
  std::unique_ptr<Goal> g = std::move(goal_);
  proto::GoalInfo* info = FindGoal(g->id);
  proto::GoalInfo finished;
  if (info) {
    // The kind's result fields describe how it ended, also when it did not succeed (a go-to's
    // final approach that did not converge reports its steps).
    info->MergeFrom(g->result);
    info->set_state(state);
    info->set_reason(reason);
    info->set_end_time_s(have_frame_ ? last_frame_.time_s : 0.0);
    finished = *info;
  }
  proto::Event ev;
  *ev.mutable_goal_result() = finished;
  Publish(std::move(ev), g->owner);
  UpdateRestingState();
}

void EngineCore::DoStartGoal(Command& c) {
  const uint64_t rid = c.request.id();
  const auto& req = c.request.start_goal();
  if (state_ == proto::ENGINE_STATE_FAULT) {
    return c.reply(
        MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                  "the engine is in fault (" + fault_reason_ + "); send ClearFault first"));
  }
  if (goal_) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             std::string("busy: ") + KindName(goal_->kind) + " goal " +
                                 std::to_string(goal_->id) + " is running; cancel it first"));
  }
  if (memorize_) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "busy: memorizing target '" + memorize_->name + "'"));
  }
  auto g = std::make_unique<Goal>();
  switch (req.goal_case()) {
    case proto::StartGoalRequest::kCalibrate:
      g->kind = proto::GoalInfo::CALIBRATE;
      break;
    case proto::StartGoalRequest::kLearnSpot: {
      const auto& l = req.learn_spot();
      g->kind = proto::GoalInfo::LEARN_SPOT;
      g->name = l.name();
      if (auto s = storage::ValidateName(l.name(), "spot name"); !s.ok()) {
        return c.reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT, s.message));
      }
      if (!calibration_) {
        return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                                 "not calibrated: run calibrate before learning a spot"));
      }
      for (const auto& s : spots_) {
        if (s.name == l.name()) {
          return c.reply(
              MakeReply(rid, proto::Status::ALREADY_EXISTS,
                        "a spot named '" + l.name() + "' exists; forget or rename it first"));
        }
      }
      const Odometry odom = have_frame_ ? last_frame_.odometry : Odometry{};
      if (l.has_position()) {
        if (!std::isfinite(l.position().x_m()) || !std::isfinite(l.position().y_m())) {
          return c.reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT,
                                   "learn_spot.position must be finite"));
        }
        g->position = {l.position().x_m(), l.position().y_m()};
      } else if (anchor_) {
        const Eigen::Vector2d d(odom.x - anchor_->odometry.x, odom.y - anchor_->odometry.y);
        g->position = anchor_->map_position + Eigen::Rotation2Dd(anchor_->map_offset_rad) * d;
      } else if (spots_.empty()) {
        g->position = Eigen::Vector2d::Zero();
      } else if (auto p = position_->Position()) {
        g->position = *p;
      } else {
        return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                                 "no position for the new spot: give one (--at X Y); there is "
                                 "no odometry anchor in this run and no position estimate"));
      }
      if (spots_.empty()) {
        g->ref_offset_rad = 0.0;
      } else if (learn_offset_rad_) {
        g->ref_offset_rad = *learn_offset_rad_;
      } else {
        // The first learn in this run against spots learned before: its model is built in the
        // map heading localization gives, so that heading must have settled (one frame's
        // heading swings by a sector and more between spots).
        std::string why;
        const std::optional<double> settled = SettledMapOffset(&why);
        if (!settled) {
          return c.reply(MakeReply(
              rid, proto::Status::FAILED_PRECONDITION,
              "no settled heading estimate yet against the " + std::to_string(spots_.size()) +
                  (spots_.size() == 1 ? " spot" : " spots") + " learned before (" + why +
                  "): let the daemon localize first (status shows the filtered heading and its "
                  "std once it has one)"));
        }
        g->ref_offset_rad = *settled;
      }
      g->planner = std::make_unique<core::ScanPlanner>(options_.learning.scan);
      break;
    }
    case proto::StartGoalRequest::kGoTo: {
      const std::string& name = req.go_to().name();
      g->kind = proto::GoalInfo::GO_TO;
      g->name = name;
      if (name.empty()) {
        return c.reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT, "go_to.name is empty"));
      }
      auto target = store_->GetTarget(name);
      if (target.ok()) {
        g->to_target = true;
        for (const auto& sc : target->confidences) {
          g->target.confidences[sc.spot_name] = sc.confidence;
        }
        // The paper's rule walks by the confidences; mcl walks to the stored position estimate
        // (and falls back to the confidences for a target stored without one).
        const bool by_confidences = options_.localization.position_method == "multi_spot";
        if (!by_confidences && target->pose) {
          g->target.position = Eigen::Vector2d(target->pose->x_m, target->pose->y_m);
          std::array<core::ViewTarget::Bin, core::ViewTarget::kNumBins> bins{};
          for (const auto& v : target->views) {
            bins[v.bin] = {Eigen::Vector2d(v.x_m, v.y_m) * v.count, v.count};
          }
          g->target.views.SetBins(bins);  // the store checked the values
        }
        bool shared = false;
        for (const auto& s : spots_) shared |= g->target.confidences.count(s.name) > 0;
        if (!shared && !g->target.position) {
          return c.reply(
              MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                        "target '" + name + "' was memorised with spots that no longer exist"));
        }
      } else if (target.status().code != storage::StatusCode::kNotFound) {
        return c.reply(StorageError(rid, target.status()));
      } else {
        bool found = false;
        for (const auto& s : spots_) {
          if (s.name == name) {
            found = true;
            g->spot_position = s.learned.position;
          }
        }
        if (!found) {
          return c.reply(
              MakeReply(rid, proto::Status::NOT_FOUND, "no target or spot named '" + name + "'"));
        }
      }
      if (!calibration_ || !localizer_) {
        return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                                 "cannot localize: calibrate and learn spots first"));
      }
      g->controller = std::make_unique<core::GotoController>(
          options_.localization.position_method == "multi_spot" ? options_.go_to.controller
                                                                : options_.go_to.mcl_controller);
      g->last_estimate_s = have_frame_ ? last_frame_.time_s : 0.0;
      break;
    }
    default:
      return c.reply(
          MakeReply(rid, proto::Status::INVALID_ARGUMENT,
                    "StartGoal without a goal (or of a kind this daemon does not know)"));
  }
  g->id = next_goal_id_++;
  g->owner = c.session;
  proto::GoalInfo info;
  info.set_goal_id(g->id);
  info.set_kind(g->kind);
  info.set_name(g->name);
  info.set_state(proto::GoalInfo::EXECUTING);
  info.set_start_time_s(have_frame_ ? last_frame_.time_s : 0.0);
  recent_goals_.push_back(info);
  while (static_cast<int>(recent_goals_.size()) > options_.recent_goals) {
    recent_goals_.pop_front();
  }
  proto::Reply reply = OkReply(rid);
  reply.mutable_start_goal()->set_goal_id(g->id);
  c.reply(std::move(reply));  // the reply goes out before any event of the goal
  if (g->kind == proto::GoalInfo::CALIBRATE) {
    g->calibration = std::make_unique<core::CalibrationProcedure>(options_.calibration.procedure);
    const core::CalibrationCommand cmd = g->calibration->Start();
    camera_ = {cmd.camera_setting / 3, cmd.camera_setting % 3};
    robot_->SetCamera(camera_);
  }
  goal_ = std::move(g);
  UpdateRestingState();
}

void EngineCore::DoCancelGoal(Command& c) {
  const uint64_t rid = c.request.id();
  const uint64_t id = c.request.cancel_goal().goal_id();
  proto::GoalInfo* info = FindGoal(id);
  if (!info) {
    return c.reply(
        MakeReply(rid, proto::Status::NOT_FOUND, "no recent goal with id " + std::to_string(id)));
  }
  if (!goal_ || goal_->id != id) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "goal " + std::to_string(id) + " already finished (" +
                                 proto::GoalInfo::State_Name(info->state()) + ")"));
  }
  goal_->cancel = true;
  info->set_state(proto::GoalInfo::CANCELING);
  c.reply(OkReply(rid));
}

void EngineCore::DoGetGoalResult(Command& c) {
  const uint64_t rid = c.request.id();
  const uint64_t id = c.request.get_goal_result().goal_id();
  proto::GoalInfo* info = FindGoal(id);
  if (!info) {
    return c.reply(MakeReply(rid, proto::Status::NOT_FOUND,
                             "no recent goal with id " + std::to_string(id) + " (the last " +
                                 std::to_string(options_.recent_goals) + " are kept)"));
  }
  proto::Reply reply = OkReply(rid);
  *reply.mutable_goal() = *info;
  c.reply(std::move(reply));
}

// ---- calibrate ----

void EngineCore::CalibrateStep(const RobotFrame& frame) {
  Goal& g = *goal_;
  const auto& o = options_.calibration;
  const core::CalibrationCommand cmd = g.calibration->OnFrame(frame.image, frame.joints.head_pan);
  const CameraSettings camera{cmd.camera_setting / 3, cmd.camera_setting % 3};
  if (!(camera == camera_)) {
    robot_->SetCamera(camera);
    camera_ = camera;
  }
  robot_->SetHead({cmd.head_pan_target_rad, 0.0, 0.0});
  // The procedure reports progress (settings scored + frames collected) / (settings + frames).
  const bool collecting = cmd.progress * (o.procedure.num_settings + o.procedure.sweep_frames) >=
                          o.procedure.num_settings - 0.5;
  robot_->SetBody({0.0, collecting && !cmd.done ? o.body_turn_rate_deg_s * kDeg : 0.0});
  if (!cmd.done) {
    if (frame.time_s - g.last_progress_s >= options_.go_to.progress_interval_s) {
      g.last_progress_s = frame.time_s;
      PublishProgress(collecting ? "collecting pixels" : "auto-shutter", cmd.progress);
    }
    return;
  }
  const core::CalibrationResult& result = g.calibration->result();
  storage::Calibration cal;
  cal.mixture = result.mixture;
  cal.table = result.table;
  cal.camera = {camera.gain, camera.shutter};
  cal.created_time_us = UnixMicros();
  cal.illumination = options_.calibration.illumination;
  if (auto s = store_->SaveColorTable(cal); !s.ok()) {
    return FinishGoal(proto::GoalInfo::ABORTED, "cannot store the colour table: " + s.ToString());
  }
  auto* r = g.result.mutable_calibrate();
  r->mutable_camera()->set_gain(camera.gain);
  r->mutable_camera()->set_shutter(camera.shutter);
  r->set_samples(static_cast<uint32_t>(result.samples));
  r->set_em_iterations(cal.mixture.iterations);
  r->set_mean_log_likelihood(cal.mixture.mean_log_likelihood);
  const std::string summary = "camera gain " + std::to_string(camera.gain) + " shutter " +
                              std::to_string(camera.shutter) + ", " +
                              std::to_string(result.samples) + " pixels, " +
                              std::to_string(cal.mixture.iterations) + " EM iterations" +
                              (cal.illumination == core::IlluminationOptions::Mode::kOff
                                   ? ""
                                   : ", frames normalised (illumination " +
                                         core::IlluminationModeName(cal.illumination) + ")");
  calibration_ = std::move(cal);
  RebuildLocalizer();  // same spots, fresh confidences under the new table
  FinishGoal(proto::GoalInfo::SUCCEEDED, summary);
}

// ---- learn spot ----

void EngineCore::LearnStep(const RobotFrame& frame) {
  Goal& g = *goal_;
  const double reference = frame.odometry.heading + g.ref_offset_rad;
  const core::FrameFeatures features = Features(frame, reference);
  if (!g.self_check) {
    g.learner.Add(features, reference);
    const int index = g.scan_frame_count++;
    if (localizer_) {
      const auto& before = localizer_->spots();
      if (index == 0) {
        std::vector<double> distances;
        for (const auto& spot : before) distances.push_back((spot.position - g.position).norm());
        g.place_check = core::ScanPlaceCheck(std::move(distances));
      }
      // Every kHeadingFitEvery-th frame also keeps its matches (with the correlation matrices)
      // for the heading fit at the spot's position.
      const bool turn_check = options_.learning.unseen_turn_check;
      const bool keep = turn_check && options_.localization.position_method != "multi_spot" &&
                        index % kHeadingFitEvery == 0;
      ScanFrameMatches kept{reference, frame.joints, {}};
      for (size_t j = 0; j < before.size(); ++j) {
        core::AlignmentResult a = core::Align(features, *before[j].model,
                                              options_.localization.localizer.alignment, keep);
        g.place_check.Add(j, a, options_.learning.unseen_turn);
        if (turn_check) g.turn_check.Add(a, options_.learning.unseen_turn);
        if (keep) kept.matches.push_back(std::move(a));
      }
      if (keep) g.heading_frames.push_back(std::move(kept));
    }
    if (options_.learning.drift_correction && index % g.keep_every == 0) {
      const size_t bytes = static_cast<size_t>(frame.image.width) * frame.image.height;
      if (g.scan_frame_bytes + bytes > options_.learning.drift_buffer_bytes &&
          !g.scan_frames.empty()) {
        // Over the memory bound: keep every second frame kept so far, and from now on every
        // (2 keep_every)-th frame of the scan.
        size_t kept = 0;
        for (size_t i = 0; i < g.scan_frames.size(); i += 2, ++kept) {
          if (i != kept) g.scan_frames[kept] = std::move(g.scan_frames[i]);
        }
        g.scan_frames.resize(kept);
        g.scan_frame_bytes = kept * bytes;
        g.keep_every *= 2;
      }
      if (index % g.keep_every == 0) {
        g.scan_frames.push_back({calibration_->table.Segment(frame.image), frame.joints, reference,
                                 g.learner.body_turned_rad()});
        g.scan_frame_bytes += bytes;
      }
    }
    const core::ScanCommand cmd =
        g.planner->Next(g.learner.model().seen(), frame.joints.head_pan,
                        g.learner.body_turned_rad(), frame.time_s - g.start_time_s);
    g.coverage = cmd.coverage;
    if (!cmd.done) {
      robot_->SetHead({cmd.head_pan_target_rad, cmd.head_tilt_rad, 0.0});
      robot_->SetBody({0.0, cmd.body_turn_rate_rad_s});
      if (frame.time_s - g.last_progress_s >= options_.go_to.progress_interval_s) {
        g.last_progress_s = frame.time_s;
        PublishProgress("scanning", 0.95 * cmd.coverage, cmd.coverage);
      }
      return;
    }
    robot_->SetBody({});
    if (!cmd.complete) {
      return FinishGoal(proto::GoalInfo::ABORTED,
                        "coverage reached only " + Fixed(100.0 * cmd.coverage, 1) + "% after " +
                            Fixed(frame.time_s - g.start_time_s, 1) +
                            " s (learning.scan.max_duration_s); nothing stored");
    }
    g.self_check = true;
    if (localizer_) {
      const core::ScanPlaceVerdict place =
          g.place_check.Decide(options_.learning.unseen_turn, options_.learning.place_check);
      const auto& before = localizer_->spots();
      if (std::string err = ScanPlaceContradiction(place, before, g.position); !err.empty()) {
        return FinishGoal(proto::GoalInfo::ABORTED, "learning spot '" + g.name + "': " + err);
      }
      if (place.spot >= 0 && place.spot < static_cast<int>(before.size())) {
        g.place_summary = ", place check: " + std::to_string(place.agree_with_odometry) + " of " +
                          std::to_string(place.votes) + " frame matches with '" +
                          before[place.spot].name + "' (" + Fixed(place.distance_m) +
                          " m away) at rotation 0, the most of the spots learned before";
      }
    }
    return StartScanEnd(g);
  }
  // Self-check: align frames taken on the spot against the fresh model.
  SweepHead(frame, options_.localization.head_sweep_limit_deg);
  const auto a = core::Align(features, *g.self_model, options_.localization.localizer.alignment,
                             /*keep_matrix=*/false);
  if (a.valid) {
    g.self_sum += core::ConfidenceFromSnr(a.snr);
    ++g.self_valid;
    // The robot stands on a known place: an appearance sample of the new spot at distance 0
    // (features and models are in the map frame, so the true rotation is 0) ...
    g.self_samples.push_back({0.0, core::ConfidenceFromSnr(a.snr), std::abs(a.rotation_deg)});
  }
  // ... and of every spot learned before, at its distance from here.
  if (localizer_) {
    for (const auto& spot : localizer_->spots()) {
      const auto b = core::Align(features, *spot.model, options_.localization.localizer.alignment,
                                 /*keep_matrix=*/false);
      if (!b.valid) continue;
      position_->AddAppearanceSample(
          spot.name, {(spot.position - g.position).norm(), core::ConfidenceFromSnr(b.snr),
                      std::abs(b.rotation_deg)});
    }
  }
  if (++g.self_frames < options_.learning.self_check_frames) return;
  double self = g.self_valid ? g.self_sum / g.self_valid : 0.0;
  self = std::clamp(self, 1e-3, 1.0);
  storage::Spot spot;
  spot.name = g.name;
  spot.learned.position = g.position;
  spot.learned.self_confidence = self;
  spot.heading_reference_rad = 0.0;  // models are built in the map frame
  spot.created_time_us = UnixMicros();
  spot.model = g.corrected_model ? *g.corrected_model : g.learner.model();
  if (auto s = store_->PutSpot(spot, storage::ModelStore::WriteMode::kInsertOnly); !s.ok()) {
    return FinishGoal(proto::GoalInfo::ABORTED, "cannot store the spot: " + s.ToString());
  }
  for (const auto& sample : g.self_samples) position_->AddAppearanceSample(spot.name, sample);
  if (!anchor_) anchor_ = Anchor{g.position, frame.odometry, g.ref_offset_rad};
  learn_offset_rad_ = g.ref_offset_rad;
  if (!map_offset_rad_) map_offset_rad_ = g.ref_offset_rad;
  if (std::string err = ReloadSpots(); !err.empty()) {
    (void)store_->ForgetSpot(spot.name);  // a learn that fails stores nothing
    return FinishGoal(proto::GoalInfo::ABORTED, err);
  }
  *g.result.mutable_spot() = ToSpotInfo(spot);
  FinishGoal(proto::GoalInfo::SUCCEEDED, "learned spot '" + spot.name + "' at (" +
                                             Fixed(g.position.x()) + ", " + Fixed(g.position.y()) +
                                             ") in " + Fixed(frame.time_s - g.start_time_s, 1) +
                                             " s, self confidence " + Fixed(self, 3) +
                                             g.turn_summary + g.place_summary + g.drift_summary);
}

namespace {

// The verdict on a turn the odometry did not see, from the heading fit at the spot's position
// (`fit`, when the MCL's sector depths allowed one) or else from the scan's frame votes.
struct UnseenTurnVerdictText {
  std::string error;  // the reason to refuse the spot; empty: keep it
  std::string summary;
  double correction_rad = 0.0;  // the fitted heading, to add to the scan's headings
};

UnseenTurnVerdictText DecideUnseenTurn(const std::optional<HeadingFit>& fit,
                                       const core::UnseenTurnCheck& votes, size_t n,
                                       const Eigen::Vector2d& position, bool have_frames,
                                       const EngineOptions::Learning& o) {
  UnseenTurnVerdictText out;
  const std::string spots = std::to_string(n) + (n == 1 ? " spot" : " spots") + " learned before";
  if (fit && fit->lead >= o.unseen_turn_fit_min_lead * fit->frames) {
    const double deg = fit->correction_rad / kDeg;
    const std::string where = "the heading fit at (" + Fixed(position.x()) + ", " +
                              Fixed(position.y()) + ") over " + std::to_string(fit->frames) +
                              " frames against the " + spots;
    if (std::abs(deg) < o.unseen_turn_fit_min_deg) {
      out.summary =
          ", heading check: " + where + " is " + Fixed(deg, 0) + " deg from the odometry's";
      return out;
    }
    if (have_frames) {
      // The drift correction rebuilds the model from its kept frames at the fitted heading.
      out.correction_rad = fit->correction_rad;
      out.summary = ", heading corrected by " + Fixed(deg, 0) +
                    " deg: the robot was turned since the last spot without the odometry "
                    "seeing it (carried?), by " +
                    where;
      return out;
    }
    out.error =
        "the robot was turned by about " + Fixed(deg, 0) +
        " deg since the last spot without the odometry seeing it (carried?), by " + where +
        ". Without learning.drift_correction no frames are kept to rebuild the model at that "
        "heading; nothing stored. Turn the robot back, or enable the drift correction, and "
        "learn again (learning.unseen_turn_check)";
    return out;
  }
  const core::UnseenTurnVerdict v = votes.Decide(o.unseen_turn);
  const std::string count = std::to_string(v.votes) + " frame matches with the " + spots;
  if (!v.turned) {
    out.summary = ", heading check: " + std::to_string(v.agree_with_odometry) + " of " + count +
                  " agree with the odometry";
    return out;
  }
  // The votes' rotation is off by the parallax between the spots (27-48 degrees off in the living
  // room, docs/daemon.md), too far to turn the model by it: refuse rather than store a model turned
  // against the map.
  out.error = "the robot was turned by about " + Fixed(v.turn_deg, 0) +
              " deg since the last spot without the odometry seeing it (carried?): " +
              std::to_string(v.agree_with_turn) + " of " + count + " say so, " +
              std::to_string(v.agree_with_odometry) +
              " agree with the odometry. The new model would be turned against the map; nothing "
              "stored. Carry the robot without turning it (or let it walk), turn it back, and "
              "learn again (learning.unseen_turn_check)";
  return out;
}

}  // namespace

// The end of a learn's scan, computed on its own thread from what the learn hands over. The
// engine thread takes no frame meanwhile (Step applies it first), and refuses changes of the
// spots (BusySpots), so the position estimator it fits the heading with stays as it was.
struct EngineCore::ScanEnd {
  // Input.
  uint64_t goal_id = 0;
  PositionEstimator* estimator = nullptr;  // the heading fit; null: none
  size_t spots_before = 0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  std::vector<ScanFrameMatches> heading_frames;
  core::UnseenTurnCheck turn_check;
  std::vector<core::ScanFrame> scan_frames;
  bool drift_correction = false;
  core::ScanGeometry geometry;
  double drift_sigma_rad = 0.0;
  core::PanoramaModel model;  // the scan's model as learned
  EngineOptions::Learning learning;
  core::AlignmentOptions alignment;
  // Output.
  bool checked_turn = false;
  UnseenTurnVerdictText turn;
  std::optional<core::DriftCorrectionResult> drift;
  std::shared_ptr<const core::MatchModel> self_model;
  std::string failure;  // an exception's message
  // Done, under mutex.
  std::mutex mutex;
  std::condition_variable done_cv;
  bool done = false;

  void Compute() {
    if (learning.before_scan_end) learning.before_scan_end();
    try {
      if (estimator) {
        checked_turn = true;
        const std::optional<HeadingFit> fit = estimator->FitHeadingAt(position, heading_frames);
        turn = DecideUnseenTurn(fit, turn_check, spots_before, position, !scan_frames.empty(),
                                learning);
        if (!turn.error.empty()) return;
      }
      heading_frames = {};
      if (turn.correction_rad != 0.0) {
        for (core::ScanFrame& f : scan_frames) {
          f.odom_heading_rad = WrapRad(f.odom_heading_rad + turn.correction_rad);
        }
      }
      if (drift_correction && !scan_frames.empty()) {
        drift = core::CorrectScanDrift(scan_frames, geometry, 0.0, drift_sigma_rad, learning.drift);
      }
      scan_frames = {};
      // Not fitted, but turned: the kept frames at the fitted heading, without drift removed.
      const bool corrected = drift && (drift->fitted || turn.correction_rad != 0.0);
      self_model = std::make_shared<core::MatchModel>(corrected ? drift->model : model, alignment);
    } catch (const std::exception& e) {
      failure = e.what();
    }
  }
};

void EngineCore::StartScanEnd(Goal& g) {
  auto job = std::make_shared<ScanEnd>();
  job->goal_id = g.id;
  if (options_.learning.unseen_turn_check && localizer_) {
    job->estimator = position_.get();
    job->spots_before = localizer_->spots().size();
  }
  job->position = g.position;
  job->heading_frames = std::move(g.heading_frames);
  job->turn_check = g.turn_check;
  job->scan_frames = std::move(g.scan_frames);
  g.heading_frames = {};
  g.scan_frames = {};
  job->drift_correction = options_.learning.drift_correction;
  job->geometry = {intrinsics_, robot_->readout_time_s(), options_.localization.features};
  job->drift_sigma_rad = drift_sigma_rad_;
  job->model = g.learner.model();
  job->learning = options_.learning;
  job->alignment = options_.localization.localizer.alignment;
  scan_end_ = job;
  scan_end_thread_ = std::thread([this, job] {
    job->Compute();
    {
      std::lock_guard<std::mutex> lock(job->mutex);
      job->done = true;
    }
    job->done_cv.notify_all();
    std::lock_guard<std::mutex> lock(ready_mutex_);
    if (ready_callback_) ready_callback_();
  });
}

bool EngineCore::FinishScanEnd(bool wait) {
  {
    std::unique_lock<std::mutex> lock(scan_end_->mutex);
    if (!scan_end_->done && !wait) return false;
    scan_end_->done_cv.wait(lock, [&] { return scan_end_->done; });
  }
  scan_end_thread_.join();
  const std::shared_ptr<ScanEnd> job = std::move(scan_end_);
  scan_end_.reset();
  if (!goal_ || goal_->id != job->goal_id) return true;  // the learn was canceled meanwhile
  Goal& g = *goal_;
  if (!job->failure.empty()) {
    std::cerr << "panolocd: error at the end of a learn's scan: " << job->failure << "\n";
    FinishGoal(proto::GoalInfo::ABORTED, "internal error: " + job->failure);
    return true;
  }
  if (job->checked_turn) {
    if (!job->turn.error.empty()) {
      FinishGoal(proto::GoalInfo::ABORTED, "learning spot '" + g.name + "': " + job->turn.error);
      return true;
    }
    g.turn_summary = job->turn.summary;
    g.turn_correction_rad = job->turn.correction_rad;
  }
  if (g.turn_correction_rad != 0.0)
    g.ref_offset_rad = WrapRad(g.ref_offset_rad + g.turn_correction_rad);
  if (job->drift) {
    // The frames' headings are the map headings by dead reckoning (odometry + ref_offset_rad),
    // whose error at the scan's start is 0 by definition of ref_offset_rad; the scan's drift
    // is then the error at its end, removed from ref_offset_rad for the self-check, the anchor
    // and the map offset (panoloc-eval starts its calibration walk at odometry minus error).
    core::DriftCorrectionResult& dc = *job->drift;
    if (dc.fitted || g.turn_correction_rad != 0.0) g.corrected_model = std::move(dc.model);
    if (dc.fitted) {
      g.ref_offset_rad = WrapRad(g.ref_offset_rad - dc.error_rad);
      drift_error_rad_ = WrapRad(drift_error_rad_ + dc.error_rad);
      drift_sigma_rad_ = dc.error_sigma_rad;
      g.drift_summary = ", odometry drift corrected by " + Fixed(dc.error_rad / kDeg, 1) +
                        " deg (" + std::to_string(dc.corrections) +
                        " loop-closure frames; estimated odometry heading error " +
                        Fixed(drift_error_rad_ / kDeg, 1) + " +- " +
                        Fixed(drift_sigma_rad_ / kDeg, 1) + " deg)";
    } else {
      g.drift_summary = ", odometry drift not corrected (the scan did not close its loop: " +
                        std::to_string(dc.corrections) + " loop-closure frames, fewer than " +
                        std::to_string(options_.learning.drift.min_corrections) + ")";
    }
  }
  g.self_model = job->self_model;
  PublishProgress("self-check", 0.95, g.coverage);
  return true;
}

// ---- localize, go to, memorize ----

void EngineCore::LocalizeStep(const RobotFrame& frame) {
  const core::FrameFeatures features = Features(frame, frame.odometry.heading);
  core::LocalizationResult r = localizer_->Update(features, frame.odometry.heading);
  if (!warp_trackers_.empty()) ApplyWarp(features, frame, &r);
  position_->Update(r, localizer_->multi_spot().confidences(), frame.odometry, frame.joints);
  if (r.heading_rad) {
    map_offset_rad_ = WrapRad(*r.heading_rad - frame.odometry.heading);
    recent_offsets_.push_back(*map_offset_rad_);
  } else {
    recent_offsets_.clear();  // the run of localized frames is broken
  }
  while (static_cast<int>(recent_offsets_.size()) > options_.learning.reference_min_updates) {
    recent_offsets_.pop_front();
  }
  frame_extra_sigma_rad_.assign(localizer_->spots().size(), 0.0);
  proto::Event ev;
  auto* b = ev.mutable_bearing();
  std::vector<int> seen;
  seen.reserve(features.sectors.size());
  for (const auto& o : features.sectors) seen.push_back(o.sector);
  const double view_azimuth = core::ViewAzimuth(seen);
  for (auto& m : r.matches) {
    const auto& spot = localizer_->spots()[m.spot];
    if (m.valid) matched_last_frame_.push_back(spot.name);
    auto* sb = b->add_spots();
    sb->set_spot_name(spot.name);
    sb->set_matched(m.valid);
    sb->set_bearing_deg(m.heading_deg);
    sb->set_snr(m.snr);
    sb->set_confidence(m.confidence);
    sb->set_average_confidence(m.smoothed_confidence);
    if (m.valid) {
      sb->set_frame_sigma_deg(m.uncertainty.sigma_deg);
      sb->set_ambiguous(m.uncertainty.ambiguous);
      sb->set_likely_flip(m.uncertainty.likely_flip);
      if (m.uncertainty.alternative_weight > 0) {
        sb->set_alternative_bearing_deg(
            core::WrapDeg(m.uncertainty.alternative_rotation_deg + frame.odometry.heading / kDeg));
      }
      core::RefinedBearing rb = core::RefineBearing(
          m.offset_log_likelihood, m.snr, options_.localization.heading_filter_options.bearing);
      if (!warp_last_.empty() && warp_last_[m.spot].valid) {
        // The warped bearing is refined with each sector's match held fixed; its sigma counts
        // the parallax model's disagreement with the rigid alignment.
        rb.valid = true;
        rb.rotation_deg = warp_last_[m.spot].rotation_deg;
        rb.sigma_deg = warp_last_[m.spot].sigma_deg;
      }
      if (rb.valid) {
        // The same conversion as bearing_deg: rotation (odometry -> spot = map frame) plus the
        // odometry heading.
        sb->set_refined_bearing_deg(core::WrapDeg(rb.rotation_deg + frame.odometry.heading / kDeg));
        sb->set_bearing_sigma_deg(rb.sigma_deg);
        core::AxialParallaxFit& fit =
            axial_fits_.try_emplace(spot.name, options_.localization.axial_parallax).first->second;
        fit.Add(rb.rotation_deg * kDeg + frame.odometry.heading, frame.odometry.heading,
                view_azimuth, rb.sigma_deg * kDeg);
        if (const core::AxialParallaxEstimate e = fit.Fit(frame.odometry.heading); e.valid) {
          if (warp_last_.empty()) {
            // What the rigid curve cannot see: this frame's distance from the spot's fitted,
            // parallax-free heading (a sweeping head's views off the spot are off by the
            // parallax, one way on the left and the other on the right), and the fit's own
            // sigma.
            const double off =
                std::abs(WrapRad(rb.rotation_deg * kDeg + frame.odometry.heading - e.heading_rad));
            frame_extra_sigma_rad_[m.spot] = std::hypot(off, e.sigma_rad);
            sb->set_frame_sigma_deg(
                std::hypot(m.uncertainty.sigma_deg, frame_extra_sigma_rad_[m.spot] / kDeg));
          }
          sb->set_fitted_bearing_valid(true);
          sb->set_fitted_bearing_deg(core::WrapDeg(e.heading_rad / kDeg));
          sb->set_fitted_bearing_std_deg(e.sigma_rad / kDeg);
          sb->set_axial_parallax_deg(e.slope_rad / kDeg);
        }
      }
    }
  }
  MeasureFrameHeading(r, frame);
  HeadingFilterStep(r, frame);
  // Frames with a filtered heading since the filter's first update after its (re)start.
  heading_filter_frames_ =
      heading_filter_ && heading_filter_updates_ > 0 ? heading_filter_frames_ + 1 : 0;
  for (auto& m : r.matches) m.offset_log_likelihood.clear();  // not needed any more
  ev.set_time_s(frame.time_s);
  Publish(std::move(ev));
  last_localization_ = std::move(r);
  proto::Event pe;
  *pe.mutable_pose()->mutable_pose() = PoseNow();
  pe.set_time_s(frame.time_s);
  Publish(std::move(pe));
}

void EngineCore::ApplyWarp(const core::FrameFeatures& features, const RobotFrame& frame,
                           core::LocalizationResult* r) {
  const double odom = frame.odometry.heading;
  for (auto& m : r->matches) {
    if (m.spot < 0 || m.spot >= static_cast<int>(warp_trackers_.size())) continue;
    // Every frame goes into the spot's pool, matched or not: a sweep's frames make one view.
    core::ParallaxBearing& pb = warp_last_[m.spot];
    pb = warp_trackers_[m.spot].Update(features, *localizer_->spots()[m.spot].model);
    if (!m.valid || !pb.valid || !pb.uncertainty.valid) {
      pb.valid = false;
      continue;
    }
    m.offset_log_likelihood = pb.marginal_log_likelihood;
    m.offset_deg = pb.rotation_deg;
    m.heading_deg = core::WrapDeg(pb.rotation_deg + odom / kDeg);
    m.uncertainty = pb.uncertainty;
    m.uncertainty.rotation_deg = pb.rotation_deg;
    m.uncertainty.sigma_deg = pb.sigma_deg;
    warp_offsets_rad_[m.spot] = pb.rotation_deg * kDeg;
  }
  // The localizer's heading (equation 6's companion): the confidence-weighted circular mean
  // of the spots' last warped headings.
  const auto& confs = localizer_->multi_spot().confidences();
  std::vector<double> headings, weights;
  for (size_t i = 0; i < warp_offsets_rad_.size() && i < confs.size(); ++i) {
    if (!warp_offsets_rad_[i]) continue;
    headings.push_back(*warp_offsets_rad_[i] + odom);
    weights.push_back(confs[i]);
  }
  if (auto h = core::CircularMean(headings, weights)) r->heading_rad = *h;
}

void EngineCore::MeasureFrameHeading(const core::LocalizationResult& r, const RobotFrame& frame) {
  // The frame's likelihood over the map heading: the mixture of the matched spots' bearing
  // modes (spot frame = map frame), each spot weighted by its frame confidence. A mixture, not
  // a product: away from a spot parallax puts the spots' peaks degrees apart, and a product of
  // narrow peaks would leave nothing between them.
  frame_modes_.clear();
  measured_modes_.clear();
  last_measurement_.reset();
  const auto& bearing = options_.localization.heading_filter_options.bearing;
  double total = 0.0;
  for (const auto& m : r.matches) {
    if (m.valid && m.confidence > 0) total += m.confidence;
  }
  if (!(total > 0)) return;
  for (const auto& m : r.matches) {
    if (!m.valid || !(m.confidence > 0)) continue;
    const double w = m.confidence / total;
    core::BearingModes(m.offset_log_likelihood, m.snr, bearing, &spot_modes_);
    // What the spot's measurement knows it cannot resolve widens every mode: with warp the
    // parallax part of its sigma, rigid the frame's distance from the spot's axial-parallax fit.
    double extra_rad = 0.0;
    if (!warp_last_.empty()) {
      if (warp_last_[m.spot].valid) extra_rad = warp_last_[m.spot].parallax_sigma_deg * kDeg;
    } else if (m.spot >= 0 && m.spot < static_cast<int>(frame_extra_sigma_rad_.size())) {
      extra_rad = frame_extra_sigma_rad_[m.spot];
    }
    // The heading filter takes the warp's widened modes; the rigid ones as the curve gives them
    // (widened, the filter's mode std stayed above learning.reference_max_std_deg in "tiny" and
    // followed a kidnapping more slowly), the measurement reported with their widening.
    for (auto mode : spot_modes_) {
      mode.weight *= w;
      auto widened = mode;
      widened.sigma_rad = std::hypot(mode.sigma_rad, extra_rad);
      frame_modes_.push_back(warp_last_.empty() ? mode : widened);
      measured_modes_.push_back(widened);
    }
  }
  core::BearingUncertainty u =
      core::SummarizeBearingModes(measured_modes_, options_.localization.localizer.uncertainty);
  if (!u.valid) return;
  // Spots whose own measurement is ambiguous (with "warp" also when the rigid alignment
  // disputes it by half a turn) make the frame ambiguous when they hold at least half of the
  // confidence.
  double ambiguous_share = 0.0, flip_share = 0.0, heaviest = 0.0;
  const core::BearingUncertainty* alternative = nullptr;
  for (const auto& m : r.matches) {
    if (!m.valid || !(m.confidence > 0) || !m.uncertainty.ambiguous) continue;
    const double w = m.confidence / total;
    ambiguous_share += w;
    if (m.uncertainty.likely_flip) flip_share += w;
    if (w > heaviest) heaviest = w, alternative = &m.uncertainty;
  }
  if (!u.ambiguous && ambiguous_share >= 0.5 && alternative) {
    u.ambiguous = true;
    u.likely_flip = flip_share >= 0.5;
    u.alternative_weight = std::max(u.alternative_weight, alternative->alternative_weight);
    u.alternative_rotation_deg = alternative->alternative_rotation_deg;
  }
  last_measurement_ = HeadingMeasurement{u, frame.odometry.heading};
}

void EngineCore::HeadingFilterStep(const core::LocalizationResult& r, const RobotFrame& frame) {
  if (!heading_filter_) return;
  core::HeadingFilter& f = *heading_filter_;
  const double odom = frame.odometry.heading;
  // Learning and goals in between are part of the odometry's change since the last frame.
  if (heading_filter_last_odom_) f.Predict(WrapRad(odom - *heading_filter_last_odom_));
  heading_filter_last_odom_ = odom;
  if (frame_modes_.empty()) return;
  const auto& bearing = f.options().bearing;
  double total = 0.0;
  for (const auto& m : r.matches) {
    if (m.valid && m.confidence > 0) total += m.confidence;
  }
  double ratio = 0.0;
  if (heading_filter_updates_ > 0) {
    for (const auto& m : r.matches) {
      if (!m.valid || !(m.confidence > 0)) continue;
      // The predictive ratio is linear in the normalised likelihood, so the mixture's is the
      // weighted mean of the spots'.
      ratio += m.confidence / total *
               f.PredictiveRatio(m.offset_log_likelihood, odom, bearing.temperature, m.snr);
    }
  }
  if (heading_filter_updates_ > 0 && ratio < options_.localization.heading_kidnap_ratio) {
    // A kidnapping the odometry did not see (core/heading_filter.h, docs/eval.md): start over.
    f.Reset();
    heading_filter_updates_ = 0;
    heading_filter_frames_ = 0;
    ++heading_filter_restarts_;
    // The warp's pooled sectors were seen before the kidnapping, elsewhere.
    for (auto& t : warp_trackers_) t.Reset();
  }
  // An ambiguous frame (two peaks, a likely flip) counts for less: it cannot move the belief
  // confidently toward either peak.
  const double weight = last_measurement_ && last_measurement_->uncertainty.ambiguous
                            ? options_.localization.ambiguous_frame_weight
                            : 1.0;
  if (f.UpdateWithModes(frame_modes_, odom, std::nullopt, weight)) ++heading_filter_updates_;
}

void EngineCore::GotoStep(const RobotFrame& frame) {
  Goal& g = *goal_;
  const double elapsed = frame.time_s - g.start_time_s;
  // mcl: also settle until the filter is sure where the robot is (after a kidnapping it must
  // find it again first), within settle_max_s.
  const bool unsure = !g.controller_started && position_->HeadingRad().has_value() &&
                      !(position_->PositionStdM() < options_.go_to.mcl_settle_std_m);
  if (elapsed < options_.go_to.settle_s || (unsure && elapsed < options_.go_to.settle_max_s)) {
    robot_->SetBody({});
    if (frame.time_s - g.last_progress_s >= options_.go_to.progress_interval_s) {
      g.last_progress_s = frame.time_s;
      PublishProgress("settling", 0.0);
    }
    g.last_estimate_s = frame.time_s;
    return;
  }
  if (g.final_phase) return FinalApproachStep(frame);
  if (frame.time_s - g.last_update_s < options_.go_to.update_interval_s) return;
  g.last_update_s = frame.time_s;
  const std::optional<Eigen::Vector2d> displacement = GotoDisplacement(frame);
  double mean_conf = 0.0;
  const auto& confs = localizer_->multi_spot().confidences();
  for (double cf : confs) mean_conf += cf;
  if (!confs.empty()) mean_conf /= confs.size();
  if (!displacement) {
    robot_->SetBody({});
    if (frame.time_s - g.last_estimate_s > options_.go_to.no_estimate_timeout_s) {
      return FinishGoal(proto::GoalInfo::ABORTED,
                        "no position estimate for " +
                            Fixed(options_.go_to.no_estimate_timeout_s, 1) +
                            " s (go_to.no_estimate_timeout_s)");
    }
    return;
  }
  g.last_estimate_s = frame.time_s;
  g.controller_started = true;
  const double heading = HeadingNow(frame.odometry);
  const core::GotoDecision d = g.controller->Update(*displacement, heading, frame.time_s);
  robot_->SetBody({d.command.forward_m_s, d.command.turn_rate_rad_s});
  if (!g.initial_distance) g.initial_distance = std::max(d.distance_m, 1e-6);
  auto fill_result = [&] {
    auto* r = g.result.mutable_go_to();
    r->set_distance_m(d.distance_m);
    *r->mutable_pose() = PoseNow();
    r->set_elapsed_s(frame.time_s - g.start_time_s);
  };
  const bool mcl = options_.localization.position_method != "multi_spot";
  const core::GotoOptions& co = mcl ? options_.go_to.mcl_controller : options_.go_to.controller;
  // A walk without progress that came within final_no_progress_m of the target (its best
  // estimate, not the last: near the target the estimate swings by 0.2-0.4 m from one second to
  // the next) hands over to the final approach, whose pooled looks decide: after
  // final_handover_s without progress, or the controller's whole window if that is shorter.
  const bool stalled_near =
      g.controller->best_distance_m() <= options_.go_to.final_no_progress_m &&
      (d.status == core::GotoStatus::kNoProgress ||
       (d.status == core::GotoStatus::kRunning &&
        g.controller->seconds_without_progress(frame.time_s) >= options_.go_to.final_handover_s));
  const bool final_approach = mcl && options_.go_to.final_approach.max_steps > 0 &&
                              (d.status == core::GotoStatus::kArrived || stalled_near);
  if (final_approach) {
    robot_->SetBody({});
    g.final_phase = true;
    const std::string at = Fixed(frame.time_s - g.start_time_s, 1) + " s";
    g.walk_end = d.status == core::GotoStatus::kArrived
                     ? "the walk arrived at " + at
                     : "the walk handed over at " + at + " after " +
                           Fixed(g.controller->seconds_without_progress(frame.time_s), 1) +
                           " s without progress (best " + Fixed(g.controller->best_distance_m()) +
                           " m)";
    g.final_look_start_s = frame.time_s;
    return;
  }
  switch (d.status) {
    case core::GotoStatus::kArrived:
      fill_result();
      return FinishGoal(proto::GoalInfo::SUCCEEDED,
                        "arrived: estimated distance " + Fixed(d.distance_m) + " m after " +
                            Fixed(frame.time_s - g.start_time_s, 1) + " s");
    case core::GotoStatus::kNoProgress:
      return FinishGoal(proto::GoalInfo::ABORTED,
                        "no progress: the estimated distance (" + Fixed(d.distance_m) +
                            " m, best " + Fixed(g.controller->best_distance_m()) +
                            " m) did not shrink by " + Fixed(co.progress_min_m) + " m within " +
                            Fixed(co.progress_window_s, 0) + " s");
    case core::GotoStatus::kTimeout:
      return FinishGoal(proto::GoalInfo::ABORTED, "timeout after " + Fixed(co.timeout_s, 0) +
                                                      " s, estimated distance " +
                                                      Fixed(d.distance_m) + " m");
    case core::GotoStatus::kRunning:
      break;
  }
  if (frame.time_s - g.last_progress_s >= options_.go_to.progress_interval_s) {
    g.last_progress_s = frame.time_s;
    PublishGotoProgress("walking", 1.0 - d.distance_m / *g.initial_distance, d.distance_m,
                        d.bearing_to_target_rad, mean_conf);
  }
}

std::optional<Eigen::Vector2d> EngineCore::GotoDisplacement(const RobotFrame& frame) const {
  const Goal& g = *goal_;
  if (g.to_target) return position_->DisplacementToTarget(g.target, frame.joints);
  if (auto p = position_->Position()) return Eigen::Vector2d(g.spot_position - *p);
  return std::nullopt;
}

void EngineCore::FinalApproachStep(const RobotFrame& frame) {
  Goal& g = *goal_;
  const core::FinalApproachOptions& fa = options_.go_to.final_approach;
  const Eigen::Vector2d odom_xy(frame.odometry.x, frame.odometry.y);
  if (g.step_controller) {
    // Walking a step: the controller runs in the odometry frame.
    if (frame.time_s - g.last_update_s < options_.go_to.update_interval_s) return;
    g.last_update_s = frame.time_s;
    const core::GotoDecision d =
        g.step_controller->Update(g.step_goal - odom_xy, frame.odometry.heading, frame.time_s);
    if (d.status == core::GotoStatus::kRunning) {
      robot_->SetBody({d.command.forward_m_s, d.command.turn_rate_rad_s});
      return;
    }
    robot_->SetBody({});
    g.step_controller.reset();
    ++g.final_steps;
    g.final_look_start_s = frame.time_s;
    g.final_looks = 0;
    return;
  }
  // Looking: stand with the head sweeping and pool the displacements (odometry frame).
  robot_->SetBody({});
  const std::optional<Eigen::Vector2d> disp = GotoDisplacement(frame);
  const std::optional<double> heading = position_->HeadingRad();
  if (disp && heading) {
    g.final_target.Add(odom_xy, frame.odometry.heading, *heading, *disp);
    ++g.final_looks;
  }
  // The pooled target as seen from here, in the odometry frame.
  const std::optional<Eigen::Vector2d> pooled = g.final_target.Mean();
  const Eigen::Vector2d d = pooled ? Eigen::Vector2d(*pooled - odom_xy) : Eigen::Vector2d::Zero();
  if (frame.time_s - g.final_look_start_s < fa.look_s) {
    if (frame.time_s - g.last_progress_s >= options_.go_to.progress_interval_s) {
      g.last_progress_s = frame.time_s;
      // The pooled average so far, as the walk's progress reports its estimate.
      PublishGotoProgress("final approach", 0.95, d.norm(),
                          pooled ? WrapRad(std::atan2(d.y(), d.x()) - frame.odometry.heading) : 0.0,
                          0.0);
    }
    return;
  }
  if (g.final_looks == 0) {
    return FinishGoal(proto::GoalInfo::ABORTED,
                      "no position estimate for " + Fixed(fa.look_s, 1) +
                          " s of the final approach (go_to.final_look_s)");
  }
  // After every step, an average within final_no_progress_m (where the final approach starts)
  // still counts as arrived; beyond it the steps did not bring the estimate to the target.
  const core::FinalApproachNext next =
      core::NextFinalApproachStep(d.norm(), g.final_steps, fa, options_.go_to.final_no_progress_m);
  if (next != core::FinalApproachNext::kStep) {
    auto* r = g.result.mutable_go_to();
    r->set_distance_m(d.norm());
    *r->mutable_pose() = PoseNow();
    r->set_elapsed_s(frame.time_s - g.start_time_s);
    r->set_final_steps(g.final_steps);
    const std::string averaged =
        "estimated distance " + Fixed(d.norm()) + " m (averaged over " +
        std::to_string(g.final_steps + 1) + (g.final_steps == 0 ? " look of " : " looks of ") +
        Fixed(fa.look_s, 1) + " s) after " + std::to_string(g.final_steps) +
        " final-approach steps, " + Fixed(frame.time_s - g.start_time_s, 1) + " s";
    if (next == core::FinalApproachNext::kNotArrived) {
      return FinishGoal(proto::GoalInfo::ABORTED,
                        "final approach did not converge: " + averaged + "; more than " +
                            Fixed(options_.go_to.final_no_progress_m) +
                            " m (go_to.final_no_progress_m) after go_to.final_steps steps; " +
                            g.walk_end);
    }
    return FinishGoal(proto::GoalInfo::SUCCEEDED, "arrived: " + averaged + "; " + g.walk_end);
  }
  g.step_goal = *pooled;
  g.step_controller = std::make_unique<core::GotoController>(
      core::FinalStepOptions(options_.go_to.mcl_controller, fa));
  g.last_update_s = -1e300;
}

void EngineCore::MemorizeStep(const RobotFrame& frame) {
  Memorize& m = *memorize_;
  if (++m.frames == 1) m.start_s = frame.time_s;
  // The first third lets the sliding averages (and the filter) settle; the rest is averaged.
  // A target is what later walks come back to, so with mcl the estimate must also have found
  // the robot first: a robot carried to the target is not yet localized there, and a target
  // memorized from the particles still on their way there is off by where they were.
  if (!m.settled && m.frames > m.total / 3) {
    const bool sure = options_.localization.position_method != "mcl" ||
                      position_->PositionStdM() < options_.go_to.mcl_settle_std_m;
    m.settled = sure || frame.time_s - m.start_s >= options_.go_to.settle_max_s;
  }
  const bool settling = !m.settled;
  if (!settling) {
    for (const auto& [name, c] : position_->CurrentConfidences()) m.sum[name] += c;
    ++m.used;
    if (m.turn) {
      const auto p = position_->Position();
      const auto h = position_->HeadingRad();
      if (p && h) m.views.Add(Eigen::Vector3d(p->x(), p->y(), *h), frame.joints);
      if (m.last_odom_heading) {
        m.turned_rad += std::abs(WrapRad(frame.odometry.heading - *m.last_odom_heading));
      }
      m.last_odom_heading = frame.odometry.heading;
      if (!m.turn_start_s) m.turn_start_s = frame.time_s;
    }
  }
  // The turn ends after a full circle by odometry, or after twice the time one takes (a body
  // that does not turn, or odometry that does not show it, must not hold the request forever).
  const double turn_limit_s = 2.0 * 360.0 / options_.localization.memorize_turn_rate_deg_s;
  const bool turning =
      m.turn && (settling || (m.turned_rad < 2.0 * std::numbers::pi &&
                              frame.time_s - m.turn_start_s.value_or(frame.time_s) < turn_limit_s));
  if (m.turn) {
    robot_->SetBody(
        {0.0, turning && !settling ? options_.localization.memorize_turn_rate_deg_s * kDeg : 0.0});
  }
  if (turning || m.used < m.total - m.total / 3) return;
  const uint64_t rid = m.command.request.id();
  storage::Target target;
  target.name = m.name;
  for (const auto& [name, sum] : m.sum) {
    target.confidences.push_back({name, m.used ? sum / m.used : 0.0});
  }
  if (auto p = position_->Position()) {
    // With the turn: the mean over it (what the walk back compares with where a view direction
    // has too few estimates), and the mean per view direction.
    const Eigen::Vector2d xy = m.views.Mean().value_or(*p);
    target.pose = storage::PlanarPose{xy.x(), xy.y(), HeadingNow(frame.odometry)};
    static_assert(storage::kTargetViewBins == core::ViewTarget::kNumBins);
    const auto& bins = m.views.bins();
    for (int b = 0; b < core::ViewTarget::kNumBins; ++b) {
      if (bins[b].count == 0) continue;
      const Eigen::Vector2d mean = bins[b].sum / bins[b].count;
      target.views.push_back({b, mean.x(), mean.y(), bins[b].count});
    }
  }
  target.created_time_us = UnixMicros();
  const auto mode = m.overwrite ? storage::ModelStore::WriteMode::kInsertOrReplace
                                : storage::ModelStore::WriteMode::kInsertOnly;
  ReplyFn reply = std::move(m.command.reply);
  memorize_.reset();
  if (auto s = store_->PutTarget(target, mode); !s.ok()) return reply(StorageError(rid, s));
  proto::Reply r = OkReply(rid);
  *r.mutable_target() = ToTargetInfo(target);
  reply(std::move(r));
}

void EngineCore::DoMemorizeTarget(Command& c) {
  const uint64_t rid = c.request.id();
  const auto& req = c.request.memorize_target();
  if (auto s = storage::ValidateName(req.name(), "target name"); !s.ok()) {
    return c.reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT, s.message));
  }
  if (state_ != proto::ENGINE_STATE_LOCALIZING || memorize_) {
    return c.reply(
        MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                  std::string("memorize target needs the localizing state; the engine "
                              "is ") +
                      (memorize_ ? "memorizing another target" : proto::EngineStateName(state_)) +
                      (state_ == proto::ENGINE_STATE_IDLE ? " (" + state_reason_ + ")" : "")));
  }
  if (!req.overwrite()) {
    auto existing = store_->GetTarget(req.name());
    if (existing.ok()) {
      return c.reply(MakeReply(
          rid, proto::Status::ALREADY_EXISTS,
          "a target named '" + req.name() + "' exists; forget it or memorize with overwrite"));
    }
  }
  auto m = std::make_unique<Memorize>();
  m->name = req.name();
  m->overwrite = req.overwrite();
  m->total = options_.localization.memorize_frames;
  m->turn = options_.localization.position_method == "mcl" &&
            options_.localization.memorize_turn_rate_deg_s > 0.0;
  m->command = std::move(c);
  memorize_ = std::move(m);
}

// ---------------------------------------------------------------------------------------------
// Other requests

void EngineCore::DoGetStatus(Command& c) {
  proto::Reply reply = OkReply(c.request.id());
  auto* s = reply.mutable_get_status();
  s->set_state(state_);
  if (!WaitingForModel()) {
    s->set_state_reason(state_reason_);
  } else if (scan_end_) {
    s->set_state_reason(state_reason_ +
                        "; frames wait for the end of the learn's scan (heading fit, drift "
                        "correction, model) being computed");
  } else {
    s->set_state_reason(state_reason_ +
                        "; frames wait for the spot model (sector depths and spot frames) being "
                        "computed");
  }
  s->set_calibrated(calibration_.has_value());
  if (calibration_) s->set_illumination(core::IlluminationModeName(calibration_->illumination));
  s->mutable_camera()->set_gain(camera_.gain);
  s->mutable_camera()->set_shutter(camera_.shutter);
  s->set_num_spots(static_cast<uint32_t>(spots_.size()));
  auto targets = store_->ListTargets();
  s->set_num_targets(targets.ok() ? static_cast<uint32_t>(targets->targets.size()) : 0);
  s->set_matching_policy(options_.localization.localizer.match_all_spots ? "all" : "cycle");
  for (const auto& n : matched_last_frame_) s->add_matched_spots(n);
  s->set_frames(frames_);
  s->set_robot_time_s(have_frame_ ? last_frame_.time_s : 0.0);
  if (rate_source_) {
    double fps = 0.0, factor = 0.0;
    if (rate_source_(&fps, &factor)) {
      s->set_frames_per_second(fps);
      s->set_time_factor(factor);
    }
  }
  s->set_active_goal_id(goal_ ? goal_->id : 0);
  s->set_robot(robot_->Describe());
  s->set_robot_is_simulated(robot_->simulator() != nullptr);
  s->set_realtime(options_.realtime);
  *s->mutable_pose() = PoseNow();
  s->set_position_method(position_->method());
  s->set_daemon_version(kDaemonVersion);
  c.reply(std::move(reply));
}

void EngineCore::DoListSpots(Command& c) {
  auto listing = store_->ListSpots();
  if (!listing.ok()) return c.reply(StorageError(c.request.id(), listing.status()));
  proto::Reply reply = OkReply(c.request.id());
  for (const auto& s : listing->spots) *reply.mutable_spots()->add_spots() = ToSpotInfo(s);
  if (!listing->corrupt.empty()) {
    std::string msg = "unreadable spots skipped:";
    for (const auto& bad : listing->corrupt) msg += " '" + bad.name + "'";
    reply.mutable_status()->set_message(msg);
  }
  c.reply(std::move(reply));
}

namespace {
// Changing the spot set while a job uses it would pull the rug from under it.
std::string BusyForSpots(proto::EngineState state, bool memorizing, bool finishing_scan) {
  if (memorizing) return "busy memorizing a target";
  // A learn canceled while the end of its scan is computed: that computation reads the spots.
  if (finishing_scan)
    return "busy: the end of a canceled learn's scan is being computed; try again";
  if (state == proto::ENGINE_STATE_LEARNING || state == proto::ENGINE_STATE_GOING_TO_TARGET ||
      state == proto::ENGINE_STATE_CALIBRATING) {
    return std::string("busy: the engine is ") + proto::EngineStateName(state) +
           "; cancel the goal first";
  }
  return {};
}
}  // namespace

void EngineCore::DoRenameSpot(Command& c) {
  const uint64_t rid = c.request.id();
  const auto& req = c.request.rename_spot();
  if (auto busy = BusyForSpots(state_, memorize_ != nullptr, scan_end_ != nullptr); !busy.empty()) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION, busy));
  }
  if (auto s = store_->RenameSpot(req.name(), req.new_name()); !s.ok()) {
    return c.reply(StorageError(rid, s));
  }
  ReloadSpots();
  proto::Reply reply = OkReply(rid);
  for (const auto& s : spots_) {
    if (s.name == req.new_name()) *reply.mutable_spot() = ToSpotInfo(s);
  }
  c.reply(std::move(reply));
}

void EngineCore::DoForgetSpot(Command& c) {
  const uint64_t rid = c.request.id();
  if (auto busy = BusyForSpots(state_, memorize_ != nullptr, scan_end_ != nullptr); !busy.empty()) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION, busy));
  }
  if (auto s = store_->ForgetSpot(c.request.forget_spot().name()); !s.ok()) {
    return c.reply(StorageError(rid, s));
  }
  ReloadSpots();
  if (spots_.empty()) ResetMapFrame();
  UpdateRestingState();
  c.reply(OkReply(rid));
}

void EngineCore::DoListTargets(Command& c) {
  auto listing = store_->ListTargets();
  if (!listing.ok()) return c.reply(StorageError(c.request.id(), listing.status()));
  proto::Reply reply = OkReply(c.request.id());
  for (const auto& t : listing->targets) *reply.mutable_targets()->add_targets() = ToTargetInfo(t);
  if (!listing->corrupt.empty()) {
    std::string msg = "unreadable targets skipped:";
    for (const auto& bad : listing->corrupt) msg += " '" + bad.name + "'";
    reply.mutable_status()->set_message(msg);
  }
  c.reply(std::move(reply));
}

void EngineCore::DoRenameTarget(Command& c) {
  const uint64_t rid = c.request.id();
  const auto& req = c.request.rename_target();
  if (state_ == proto::ENGINE_STATE_GOING_TO_TARGET) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "busy going to a target; cancel the goal first"));
  }
  if (auto s = store_->RenameTarget(req.name(), req.new_name()); !s.ok()) {
    return c.reply(StorageError(rid, s));
  }
  proto::Reply reply = OkReply(rid);
  if (auto t = store_->GetTarget(req.new_name()); t.ok())
    *reply.mutable_target() = ToTargetInfo(*t);
  c.reply(std::move(reply));
}

void EngineCore::DoForgetTarget(Command& c) {
  const uint64_t rid = c.request.id();
  if (state_ == proto::ENGINE_STATE_GOING_TO_TARGET) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "busy going to a target; cancel the goal first"));
  }
  if (auto s = store_->ForgetTarget(c.request.forget_target().name()); !s.ok()) {
    return c.reply(StorageError(rid, s));
  }
  c.reply(OkReply(rid));
}

void EngineCore::DoExportSpot(Command& c) {
  auto bytes = store_->ExportSpotBytes(c.request.export_spot().name());
  if (!bytes.ok()) return c.reply(StorageError(c.request.id(), bytes.status()));
  proto::Reply reply = OkReply(c.request.id());
  reply.mutable_export_spot()->set_file(std::move(bytes).value());
  c.reply(std::move(reply));
}

void EngineCore::DoImportSpot(Command& c) {
  const uint64_t rid = c.request.id();
  const auto& req = c.request.import_spot();
  if (auto busy = BusyForSpots(state_, memorize_ != nullptr, scan_end_ != nullptr); !busy.empty()) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION, busy));
  }
  std::optional<std::string> name;
  if (!req.name().empty()) name = req.name();
  auto stored = store_->ImportSpotBytes(req.file(), name, "uploaded spot file");
  if (!stored.ok()) return c.reply(StorageError(rid, stored.status()));
  ReloadSpots();
  UpdateRestingState();
  proto::Reply reply = OkReply(rid);
  for (const auto& s : spots_) {
    if (s.name == *stored) *reply.mutable_spot() = ToSpotInfo(s);
  }
  c.reply(std::move(reply));
}

void EngineCore::DoSimTeleport(Command& c) {
  const uint64_t rid = c.request.id();
  SimulatorControl* sim = robot_->simulator();
  if (!sim) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "teleport needs the fake robot; this is " + robot_->Describe()));
  }
  const auto& t = c.request.sim_teleport();
  if (!std::isfinite(t.x_m()) || !std::isfinite(t.y_m()) || !std::isfinite(t.heading_deg())) {
    return c.reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT, "teleport pose must be finite"));
  }
  sim->Teleport({t.x_m(), t.y_m(), t.heading_deg() * kDeg});
  DoSimTruePose(c);
}

void EngineCore::DoSimTruePose(Command& c) {
  const uint64_t rid = c.request.id();
  SimulatorControl* sim = robot_->simulator();
  if (!sim) {
    return c.reply(
        MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                  "the true pose is known only for the fake robot; this is " + robot_->Describe()));
  }
  const TruePose p = sim->GetTruePose();
  proto::Reply reply = OkReply(rid);
  auto* sp = reply.mutable_sim_pose();
  sp->set_x_m(p.x);
  sp->set_y_m(p.y);
  sp->set_heading_deg(core::WrapDeg(p.heading / kDeg));
  sp->set_time_s(have_frame_ ? last_frame_.time_s : 0.0);
  c.reply(std::move(reply));
}

void EngineCore::DoSimAdvance(Command& c) {
  const uint64_t rid = c.request.id();
  if (!robot_->simulator()) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "advancing time needs the fake robot; this is " + robot_->Describe()));
  }
  const double seconds = c.request.sim_advance().seconds();
  if (!(seconds > 0 && seconds <= 3600)) {
    return c.reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT,
                             "sim_advance.seconds must be in (0, 3600], got " + Fixed(seconds, 3)));
  }
  if (state_ == proto::ENGINE_STATE_FAULT) {
    return c.reply(MakeReply(rid, proto::Status::FAILED_PRECONDITION,
                             "the engine is in fault (" + fault_reason_ + "): clear it first"));
  }
  if (advance_) {
    return c.reply(MakeReply(
        rid, proto::Status::FAILED_PRECONDITION,
        "another sim_advance is running (until robot time " + Fixed(advance_->until_s, 3) + " s)"));
  }
  const double now = have_frame_ ? last_frame_.time_s : 0.0;
  advance_ = Advance{std::move(c), now + seconds};
}

void EngineCore::FinishAdvance(proto::Status::Code code, const std::string& reason) {
  Command c = std::move(advance_->command);
  advance_.reset();
  if (code != proto::Status::OK) return c.reply(MakeReply(c.request.id(), code, reason));
  DoSimTruePose(c);
}

void EngineCore::DoClearFault(Command& c) {
  if (state_ != proto::ENGINE_STATE_FAULT) {
    return c.reply(MakeReply(
        c.request.id(), proto::Status::FAILED_PRECONDITION,
        std::string("not in fault (the engine is ") + proto::EngineStateName(state_) + ")"));
  }
  fault_reason_.clear();
  UpdateRestingState();
  c.reply(OkReply(c.request.id()));
}

}  // namespace panoloc::daemon
