#include "tools/eval/runner.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "core/horizon.h"

namespace panoloc::eval {
namespace {
constexpr double kDeg = std::numbers::pi / 180.0;
}

sim::CameraSetting SettingFromIndex(int index) { return {index / 3, index % 3}; }

Runner::Runner(std::shared_ptr<const sim::World> world, const RunnerOptions& options,
               sim::Pose2 start)
    : world_(std::move(world)),
      options_(options),
      robot_(std::make_unique<sim::FakeRobot>(world_, options.robot, start)),
      illumination_(options.illumination) {
  Step();
}

sim::SimFrame& Runner::Step() {
  last_ = robot_->Step();
  illumination_.Normalize(&last_.image);
  return last_;
}

core::CalibrationResult Runner::Calibrate() {
  core::CalibrationProcedure proc(options_.calibration);
  core::CalibrationCommand cmd = proc.Start();
  robot_->SetWalk(0, 0);
  while (!cmd.done) {
    robot_->SetCameraSetting(SettingFromIndex(cmd.camera_setting));
    robot_->SetHeadTarget(cmd.head_pan_target_rad, 0.0, 0.0);
    // The auto-shutter scores frames as captured; the colour classes see normalised ones.
    if (proc.ChoosingExposure()) {
      last_ = robot_->Step();
    } else {
      Step();
    }
    cmd = proc.OnFrame(last_.image, last_.joints.head_pan);
  }
  robot_->SetCameraSetting(SettingFromIndex(cmd.camera_setting));
  table_ = proc.result().table;
  return proc.result();
}

core::FrameFeatures Runner::Features(const sim::SimFrame& frame) const {
  return Features(frame, frame.odometry.heading);
}

core::FrameFeatures Runner::Features(const sim::SimFrame& frame,
                                     double reference_heading_rad) const {
  if (table_.empty()) throw std::logic_error("Features() before Calibrate()");
  const core::ViewGeometry g =
      core::ViewGeometry::FromJoints(options_.robot.intrinsics, frame.joints, reference_heading_rad,
                                     options_.robot.readout_time_s);
  return core::ExtractSectorFeatures(frame.image, table_, g, options_.features);
}

LearnedSpot Runner::LearnSpot() {
  LearnedSpot out;
  out.true_pose = robot_->true_pose();
  core::ScanPlanner planner(options_.scan);
  core::SpotLearner learner;
  std::vector<core::ScanFrame> kept;
  const double t0 = last_.time_s;
  core::ScanCommand cmd = planner.Next(learner.model().seen(), last_.joints.head_pan, 0.0, 0.0);
  while (!cmd.done) {
    robot_->SetHeadTarget(cmd.head_pan_target_rad, cmd.head_tilt_rad, 0.0);
    robot_->SetWalk(0.0, cmd.body_turn_rate_rad_s);
    const sim::SimFrame& f = Step();
    learner.Add(Features(f), f.odometry.heading);
    if (drift_options_) {
      kept.push_back(
          {table_.Segment(f.image), f.joints, f.odometry.heading, learner.body_turned_rad()});
    }
    cmd = planner.Next(learner.model().seen(), f.joints.head_pan, learner.body_turned_rad(),
                       f.time_s - t0);
  }
  robot_->SetWalk(0, 0);
  out.model = learner.model();
  out.frames = learner.frames();
  out.seconds = last_.time_s - t0;
  out.complete = cmd.complete;
  if (!drift_options_ || kept.empty()) {
    out.corrected_model = out.model;
    return out;
  }
  const core::ScanGeometry geometry{options_.robot.intrinsics, options_.robot.readout_time_s,
                                    options_.features};
  // The frames so far carry the error estimated at the previous scans.
  core::DriftCorrectionResult dc =
      core::CorrectScanDrift(kept, geometry, drift_e_, drift_sigma_, *drift_options_);
  out.corrected_model = std::move(dc.model);
  out.corrections = dc.corrections;
  drift_e_ = dc.error_rad;
  drift_sigma_ = dc.error_sigma_rad;
  out.odometry_error_rad = drift_e_;
  out.odometry_error_sigma_rad = drift_sigma_;
  return out;
}

const sim::SimFrame& Runner::Hold(double pan_rad, double tilt_rad, int frames) {
  robot_->SetWalk(0, 0);
  robot_->SetHeadTarget(pan_rad, tilt_rad, 0.0);
  for (int i = 0; i < frames; ++i) Step();
  return last_;
}

double Runner::OdometryFrameHeading() const {
  return std::remainder(robot_->true_pose().heading - last_.odometry.heading, 2 * std::numbers::pi);
}

void Runner::SweepHead(int* direction) {
  const double limit = options_.scan.head_pan_limit_deg * kDeg;
  if (*direction > 0 && last_.joints.head_pan >= limit - 2 * kDeg) *direction = -1;
  if (*direction < 0 && last_.joints.head_pan <= -limit + 2 * kDeg) *direction = 1;
  robot_->SetHeadTarget(*direction * limit, options_.scan.head_tilt_deg * kDeg, 0.0);
}

core::GotoStatus Runner::WalkTo(const EstimateFn& estimate, double max_seconds,
                                const core::GotoOptions* go_to, double idle_turn_rate_rad_s) {
  core::GotoOptions go = go_to ? *go_to : options_.go_to;
  go.timeout_s = std::min(go.timeout_s, max_seconds);
  core::GotoController controller(go);
  int sweep = 1;
  const double t_start = last_.time_s;
  while (true) {
    const sim::SimFrame& f = Step();
    if (f.time_s - t_start > max_seconds) break;
    SweepHead(&sweep);
    const auto est = estimate(f);
    if (!est) {
      robot_->SetWalk(0, idle_turn_rate_rad_s);
      continue;
    }
    const core::GotoDecision d = controller.Update(est->first, est->second, f.time_s);
    if (d.status != core::GotoStatus::kRunning) {
      robot_->SetWalk(0, 0);
      return d.status;
    }
    robot_->SetWalk(d.command.forward_m_s, d.command.turn_rate_rad_s);
  }
  robot_->SetWalk(0, 0);
  return core::GotoStatus::kTimeout;
}

}  // namespace panoloc::eval
