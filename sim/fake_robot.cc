#include "sim/fake_robot.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "sim/internal/random.h"
#include "sim/renderer.h"

namespace panoloc::sim {
namespace {

double MoveToward(double current, double target, double max_step) {
  if (std::abs(target - current) <= max_step) return target;
  return current + (target > current ? max_step : -max_step);
}

double WrapAngle(double a) {
  a = std::fmod(a + std::numbers::pi, 2 * std::numbers::pi);
  if (a < 0) a += 2 * std::numbers::pi;
  return a - std::numbers::pi;
}

}  // namespace

std::string JointLimits::Validate() const {
  std::ostringstream err;
  if (!(pan_min < pan_max)) {
    err << "joint_limits.pan_min must be below pan_max";
  } else if (!(head_tilt_min < head_tilt_max)) {
    err << "joint_limits.head_tilt_min must be below head_tilt_max";
  } else if (!(neck_tilt_min < neck_tilt_max)) {
    err << "joint_limits.neck_tilt_min must be below neck_tilt_max";
  } else if (!(pan_speed > 0 && std::isfinite(pan_speed))) {
    err << "joint_limits.pan_speed must be positive, got " << pan_speed;
  } else if (!(tilt_speed > 0 && std::isfinite(tilt_speed))) {
    err << "joint_limits.tilt_speed must be positive, got " << tilt_speed;
  }
  return err.str();
}

std::string GaitOptions::Validate() const {
  std::ostringstream err;
  if (!(max_forward_m_s > 0 && max_forward_m_s < 5)) {
    err << "gait.max_forward_m_s must be in (0, 5), got " << max_forward_m_s;
  } else if (!(max_backward_m_s >= 0 && max_backward_m_s < 5)) {
    err << "gait.max_backward_m_s must be in [0, 5), got " << max_backward_m_s;
  } else if (!(max_turn_rad_s > 0 && max_turn_rad_s < 20)) {
    err << "gait.max_turn_rad_s must be in (0, 20), got " << max_turn_rad_s;
  } else if (!(bob_frequency_hz > 0 && bob_frequency_hz < 20)) {
    err << "gait.bob_frequency_hz must be in (0, 20), got " << bob_frequency_hz;
  } else if (!(std::abs(bob_pitch_rad) < 0.3)) {
    err << "gait.bob_pitch_rad must be within +-0.3, got " << bob_pitch_rad;
  } else if (!(std::abs(bob_roll_rad) < 0.3)) {
    err << "gait.bob_roll_rad must be within +-0.3, got " << bob_roll_rad;
  } else if (!(bob_lift_m >= 0 && bob_lift_m < 0.1)) {
    err << "gait.bob_lift_m must be in [0, 0.1), got " << bob_lift_m;
  }
  return err.str();
}

std::string FakeRobotOptions::Validate() const {
  std::string e = intrinsics.Validate();
  if (!e.empty()) return "intrinsics: " + e;
  std::ostringstream err;
  auto nonneg = [&](const char* name, double v) {
    if (err.tellp() == 0 && !(v >= 0 && std::isfinite(v))) {
      err << name << " must be a finite number >= 0, got " << v;
    }
  };
  if (!(frame_rate_hz > 0 && frame_rate_hz <= 1000)) {
    err << "frame_rate_hz must be in (0, 1000], got " << frame_rate_hz;
  }
  nonneg("odom_forward_noise", odom_forward_noise);
  nonneg("odom_turn_noise", odom_turn_noise);
  nonneg("odom_drift_noise", odom_drift_noise);
  nonneg("sensor_noise_std", sensor_noise_std);
  nonneg("readout_time_s", readout_time_s);
  if (err.tellp() == 0 && frame_rate_hz > 0 && readout_time_s > 1.0 / frame_rate_hz) {
    err << "readout_time_s must not exceed the frame period 1/frame_rate_hz, got "
        << readout_time_s;
  }
  for (int i = 0; i < 3 && err.tellp() == 0; ++i) {
    if (!(gain_factors[i] > 0 && std::isfinite(gain_factors[i]))) {
      err << "gain_factors[" << i << "] must be positive, got " << gain_factors[i];
    } else if (!(shutter_factors[i] > 0 && std::isfinite(shutter_factors[i]))) {
      err << "shutter_factors[" << i << "] must be positive, got " << shutter_factors[i];
    }
  }
  if (err.tellp() != 0) return err.str();
  if (e = geometry.Validate(); !e.empty()) return e;
  if (e = joint_limits.Validate(); !e.empty()) return e;
  if (e = gait.Validate(); !e.empty()) return e;
  return "";
}

struct FakeRobot::Impl {
  std::shared_ptr<const World> world;
  FakeRobotOptions options;
  Renderer renderer;
  internal::Rng odom_rng;

  Pose2 pose;
  Pose2 odom;
  double time = 0.0;
  uint64_t frame_index = 0;
  // Joints: current and targets.
  double pan = 0, head_tilt = 0, neck_tilt = 0;
  double pan_target = 0, head_tilt_target = 0, neck_tilt_target = 0;
  double pan_rate = 0;
  // Walk command.
  double cmd_forward = 0, cmd_turn = 0;
  bool blocked = false;
  // Gait.
  double gait_phase = 0, gait_activity = 0;
  CameraSetting setting;
  LightChange light;

  Impl(std::shared_ptr<const World> w, const FakeRobotOptions& o, Pose2 start)
      : world(std::move(w)),
        options(o),
        renderer(world, o.intrinsics),
        odom_rng(internal::HashCombine(o.seed, 0x0d0e)),
        pose(start) {}

  double Lift() const {
    if (!options.gait_bobbing) return 0.0;
    return gait_activity * options.gait.bob_lift_m * 0.5 * (1.0 - std::cos(2.0 * gait_phase));
  }

  core::JointState Joints() const {
    core::JointState j;
    j.head_pan = pan;
    j.head_tilt = head_tilt;
    j.neck_tilt = neck_tilt;
    j.head_pan_rate = pan_rate;
    if (options.gait_bobbing) {
      j.body_pitch = gait_activity * options.gait.bob_pitch_rad * std::sin(2.0 * gait_phase);
      j.body_roll = gait_activity * options.gait.bob_roll_rad * std::sin(gait_phase);
    }
    return j;
  }

  CameraPose Camera() const {
    return CameraPoseInWorld(options.geometry, pose.x, pose.y, pose.heading, Joints(), Lift());
  }

  SimFrame Frame(bool render) {
    SimFrame frame;
    frame.time_s = time;
    frame.joints = Joints();
    frame.odometry = odom;
    if (render) {
      RenderSettings rs;
      const double gain = options.gain_factors[setting.gain];
      rs.exposure = gain * options.shutter_factors[setting.shutter];
      rs.noise_std = options.sensor_noise_std * gain;
      rs.noise_seed = internal::HashCombine(options.seed, frame_index);
      rs.shutter_yaw_per_row =
          pan_rate * options.readout_time_s / static_cast<double>(options.intrinsics.height);
      rs.light = light;
      renderer.Render(Camera(), rs, &frame.image);
    }
    return frame;
  }

  void Advance() {
    const double dt = 1.0 / options.frame_rate_hz;
    const JointLimits& lim = options.joint_limits;
    const double old_pan = pan;
    pan = MoveToward(pan, pan_target, lim.pan_speed * dt);
    head_tilt = MoveToward(head_tilt, head_tilt_target, lim.tilt_speed * dt);
    neck_tilt = MoveToward(neck_tilt, neck_tilt_target, lim.tilt_speed * dt);
    pan_rate = (pan - old_pan) / dt;

    // Walking: rotate, and translate along the mean heading unless that collides.
    const double ds = cmd_forward * dt;
    const double dtheta = cmd_turn * dt;
    const double mid = pose.heading + 0.5 * dtheta;
    const Eigen::Vector2d here(pose.x, pose.y);
    const Eigen::Vector2d there = here + ds * Eigen::Vector2d(std::cos(mid), std::sin(mid));
    const double radius = options.geometry.body_radius_m;
    const double height = options.geometry.body_height_m;
    blocked = false;
    if (ds != 0.0 && world->Collides(there, radius, height) &&
        !world->Collides(here, radius, height)) {
      blocked = true;  // the step is not taken (a robot already stuck may move out)
    } else {
      pose.x = there.x();
      pose.y = there.y();
    }
    pose.heading = WrapAngle(pose.heading + dtheta);

    // Odometry: per-step Gaussian noise whose variance grows linearly with the motion, so that
    // the per-metre (per-radian) standard deviations hold at any frame rate.
    // No motion, no draw: the noise of a walk does not depend on how many frames the robot
    // stood still before it (a daemon localizes for a wall-clock-dependent number of frames).
    const double ds_odo = (blocked && !options.odometry_counts_blocked_steps) ? 0.0 : ds;
    if (ds_odo != 0.0 || dtheta != 0.0) {
      const double ds_noisy =
          ds_odo + options.odom_forward_noise * std::sqrt(std::abs(ds_odo)) * odom_rng.Normal();
      const double dth_noisy =
          dtheta + options.odom_turn_noise * std::sqrt(std::abs(dtheta)) * odom_rng.Normal() +
          options.odom_drift_noise * std::sqrt(std::abs(ds_odo)) * odom_rng.Normal();
      const double omid = odom.heading + 0.5 * dth_noisy;
      odom.x += ds_noisy * std::cos(omid);
      odom.y += ds_noisy * std::sin(omid);
      odom.heading = WrapAngle(odom.heading + dth_noisy);
    }

    // Gait bobbing fades in and out over a quarter of a second.
    const bool walking = cmd_forward != 0.0 || cmd_turn != 0.0;
    gait_activity = std::clamp(gait_activity + (walking ? dt : -dt) / 0.25, 0.0, 1.0);
    if (gait_activity > 0.0) {
      gait_phase = std::fmod(gait_phase + 2 * std::numbers::pi * options.gait.bob_frequency_hz * dt,
                             2 * std::numbers::pi);
    }
    time += dt;
    ++frame_index;
  }
};

FakeRobot::FakeRobot(std::shared_ptr<const World> world, const FakeRobotOptions& options,
                     Pose2 start) {
  if (!world) throw std::invalid_argument("FakeRobot: the world is null");
  const std::string error = options.Validate();
  if (!error.empty()) throw std::invalid_argument("FakeRobotOptions: " + error);
  impl_ = std::make_unique<Impl>(std::move(world), options, start);
}

FakeRobot::~FakeRobot() = default;

SimFrame FakeRobot::Step() {
  impl_->Advance();
  return impl_->Frame(true);
}

SimFrame FakeRobot::StepWithoutImage() {
  impl_->Advance();
  return impl_->Frame(false);
}

SimFrame FakeRobot::Capture() { return impl_->Frame(true); }

void FakeRobot::SetHeadTarget(double head_pan, double head_tilt, double neck_tilt) {
  const JointLimits& l = impl_->options.joint_limits;
  impl_->pan_target = std::clamp(head_pan, l.pan_min, l.pan_max);
  impl_->head_tilt_target = std::clamp(head_tilt, l.head_tilt_min, l.head_tilt_max);
  impl_->neck_tilt_target = std::clamp(neck_tilt, l.neck_tilt_min, l.neck_tilt_max);
}

void FakeRobot::SetHeadNow(double head_pan, double head_tilt, double neck_tilt) {
  SetHeadTarget(head_pan, head_tilt, neck_tilt);
  impl_->pan = impl_->pan_target;
  impl_->head_tilt = impl_->head_tilt_target;
  impl_->neck_tilt = impl_->neck_tilt_target;
  impl_->pan_rate = 0.0;
}

void FakeRobot::SetWalk(double forward_m_s, double turn_rate_rad_s) {
  const GaitOptions& g = impl_->options.gait;
  impl_->cmd_forward = std::isfinite(forward_m_s)
                           ? std::clamp(forward_m_s, -g.max_backward_m_s, g.max_forward_m_s)
                           : 0.0;
  impl_->cmd_turn = std::isfinite(turn_rate_rad_s)
                        ? std::clamp(turn_rate_rad_s, -g.max_turn_rad_s, g.max_turn_rad_s)
                        : 0.0;
}

void FakeRobot::SetCameraSetting(CameraSetting setting) {
  impl_->setting.gain = std::clamp(setting.gain, 0, 2);
  impl_->setting.shutter = std::clamp(setting.shutter, 0, 2);
}

Pose2 FakeRobot::true_pose() const { return impl_->pose; }
void FakeRobot::Teleport(Pose2 pose) { impl_->pose = pose; }

std::string FakeRobot::WhyCannotStand(Pose2 pose) const {
  const World& world = *impl_->world;
  const Eigen::Vector2d p(pose.x, pose.y);
  const double radius = impl_->options.geometry.body_radius_m;
  const double height = impl_->options.geometry.body_height_m;
  if (!world.Collides(p, radius, height)) return {};
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(2);
  s << "(" << pose.x << ", " << pose.y << ") ";
  if (!world.InsideRoom(p)) {
    const Eigen::Vector2d lo = world.min_corner(), hi = world.max_corner();
    s << "is outside the room (x " << lo.x() << " to " << hi.x() << " m, y " << lo.y() << " to "
      << hi.y() << " m)";
    return s.str();
  }
  for (const Solid& solid : world.solids) {
    if (solid.z_min >= height) continue;
    bool near = solid.Contains(p);
    for (size_t i = 0; i < solid.polygon.size() && !near; ++i) {
      const Eigen::Vector2d a = solid.polygon[i];
      const Eigen::Vector2d ab = solid.polygon[(i + 1) % solid.polygon.size()] - a;
      const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-18), 0.0, 1.0);
      near = (a + t * ab - p).norm() < radius;
    }
    if (near) {
      s << "is in the furniture '" << solid.name << "' (the robot's body needs " << radius
        << " m around its centre)";
      return s.str();
    }
  }
  s << "is closer to a wall than the robot's body allows (" << radius << " m)";
  return s.str();
}
double FakeRobot::time_s() const { return impl_->time; }
const World& FakeRobot::world() const { return *impl_->world; }
const FakeRobotOptions& FakeRobot::options() const { return impl_->options; }
core::JointState FakeRobot::joints() const { return impl_->Joints(); }
Pose2 FakeRobot::odometry() const { return impl_->odom; }
CameraSetting FakeRobot::camera_setting() const { return impl_->setting; }

void FakeRobot::SetLightChange(const LightChange& light) {
  if (const std::string e = light.Validate(); !e.empty()) throw std::invalid_argument(e);
  impl_->light = light;
}

const LightChange& FakeRobot::light_change() const { return impl_->light; }
CameraPose FakeRobot::camera_pose() const { return impl_->Camera(); }
bool FakeRobot::last_step_blocked() const { return impl_->blocked; }

}  // namespace panoloc::sim
