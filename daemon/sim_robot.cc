// The fake-robot backend of the robot seam: sim::FakeRobot behind daemon::Robot.

#include <filesystem>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "daemon/robot.h"
#include "sim/fake_robot.h"
#include "sim/world.h"

namespace panoloc::daemon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

class SimRobot : public Robot, public SimulatorControl {
 public:
  SimRobot(std::string description, std::shared_ptr<const sim::World> world,
           const sim::FakeRobotOptions& options, sim::Pose2 start)
      : description_(std::move(description)), robot_(std::move(world), options, start) {}

  std::string Describe() const override { return description_; }
  core::CameraIntrinsics intrinsics() const override { return robot_.options().intrinsics; }
  core::HeadGeometry head_geometry() const override { return robot_.options().geometry.head; }
  double readout_time_s() const override { return robot_.options().readout_time_s; }
  double frame_period_s() const override { return 1.0 / robot_.options().frame_rate_hz; }

  RobotFrame NextFrame() override {
    sim::SimFrame f = robot_.Step();
    RobotFrame out;
    out.time_s = f.time_s;
    out.image = std::move(f.image);
    out.joints = f.joints;
    out.odometry = {f.odometry.x, f.odometry.y, f.odometry.heading};
    return out;
  }
  void SetHead(const HeadCommand& c) override { robot_.SetHeadTarget(c.pan, c.tilt, c.neck_tilt); }
  void SetBody(const BodyCommand& c) override { robot_.SetWalk(c.forward_m_s, c.turn_rate_rad_s); }
  void SetCamera(const CameraSettings& s) override { robot_.SetCameraSetting({s.gain, s.shutter}); }
  SimulatorControl* simulator() override { return this; }

  TruePose GetTruePose() const override {
    const sim::Pose2 p = robot_.true_pose();
    return {p.x, p.y, p.heading};
  }
  void Teleport(const TruePose& pose) override { robot_.Teleport({pose.x, pose.y, pose.heading}); }
  std::string WhyCannotStand(const TruePose& pose) const override {
    return robot_.WhyCannotStand({pose.x, pose.y, pose.heading});
  }

 private:
  std::string description_;
  sim::FakeRobot robot_;
};

}  // namespace

std::string ParseRobotSpec(const std::string& spec, SimRobotOptions* options) {
  if (spec == "sim") return {};
  if (spec.rfind("sim:", 0) == 0) {
    options->world = spec.substr(4);
    if (options->world.empty()) return "--robot sim:WORLD needs a world name after 'sim:'";
    return {};
  }
  return "unknown robot '" + spec + "': only the fake robot is available (--robot sim:WORLD)";
}

std::unique_ptr<Robot> MakeSimRobot(const SimRobotOptions& options, std::string* error) {
  std::shared_ptr<const sim::World> world;
  try {
    std::error_code ec;
    if (std::filesystem::is_regular_file(options.world, ec)) {
      world = sim::LoadWorldFile(options.world);
    } else {
      world = sim::BuiltinWorld(options.world);
    }
  } catch (const std::exception& e) {
    std::ostringstream msg;
    msg << "cannot load world '" << options.world << "': " << e.what();
    *error = msg.str();
    return nullptr;
  }
  sim::FakeRobotOptions robot_options;
  robot_options.seed = options.seed;
  if (std::string err = robot_options.Validate(); !err.empty()) {
    *error = "fake robot options: " + err;
    return nullptr;
  }
  sim::Pose2 start{options.start_x, options.start_y, options.start_heading_deg * kDeg};
  if (!options.has_start) {
    if (auto pose = world->FindPose("start")) {
      start = {pose->x_m, pose->y_m, pose->heading_rad};
    } else {
      const Eigen::Vector2d c = 0.5 * (world->min_corner() + world->max_corner());
      start = {c.x(), c.y(), 0.0};
    }
  }
  try {
    return std::make_unique<SimRobot>("sim:" + world->name, world, robot_options, start);
  } catch (const std::exception& e) {
    *error = std::string("cannot create the fake robot: ") + e.what();
    return nullptr;
  }
}

}  // namespace panoloc::daemon
