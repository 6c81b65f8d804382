#ifndef PANOLOC_DAEMON_ROBOT_H_
#define PANOLOC_DAEMON_ROBOT_H_

// The robot seam (docs/architecture.md, "Seams"): what the engine needs from a robot, and nothing
// about which robot it is. Backends: SimRobot (the fake robot of sim/), the robot link and replay
// robots.

#include <memory>
#include <string>

#include "core/camera.h"
#include "core/image.h"

namespace panoloc::daemon {

// Integrated odometry in the odometry frame: metres, and radians CCW.
struct Odometry {
  double x = 0.0;
  double y = 0.0;
  double heading = 0.0;
};

// One camera frame with the robot state at capture. `time_s` is the robot's clock (simulated
// time for the fake robot); the engine uses no other clock.
struct RobotFrame {
  double time_s = 0.0;
  core::YCbCrImage image;
  core::JointState joints;
  Odometry odometry;
};

// Head joint targets, radians (the robot moves there at its own speed, clamped to its limits).
struct HeadCommand {
  double pan = 0.0;
  double tilt = 0.0;
  double neck_tilt = 0.0;
};

// Body motion: forward m/s, turn rad/s CCW.
struct BodyCommand {
  double forward_m_s = 0.0;
  double turn_rate_rad_s = 0.0;
};

// Camera gain and shutter indices, 0..2 each (the ERS-7's 3 x 3 settings).
struct CameraSettings {
  int gain = 1;
  int shutter = 1;
  friend bool operator==(const CameraSettings&, const CameraSettings&) = default;
};

// A planar pose: metres and radians (for the fake robot's ground truth).
struct TruePose {
  double x = 0.0;
  double y = 0.0;
  double heading = 0.0;
};

// Ground-truth access of a simulated robot (for tests and the demo only).
class SimulatorControl {
 public:
  virtual ~SimulatorControl() = default;
  virtual TruePose GetTruePose() const = 0;
  // Moves the robot without telling its odometry (the paper's kidnapping).
  virtual void Teleport(const TruePose& pose) = 0;
  // Why the robot cannot stand at `pose` (outside the room, in a wall or furniture), empty when
  // it can. Thread-safe: reads only what does not change.
  virtual std::string WhyCannotStand(const TruePose& pose) const { return {}; }
};

// A robot with one camera on a pan/tilt head. Not thread-safe: the engine calls it from its own
// thread only. Methods may throw std::runtime_error when the robot fails; the engine then
// enters its fault state.
class Robot {
 public:
  virtual ~Robot() = default;
  // "sim:living_room", or a real robot's address.
  virtual std::string Describe() const = 0;
  virtual core::CameraIntrinsics intrinsics() const = 0;
  // Where the camera sits on the head and the head on the body (metres). The default is the
  // ERS-7's (core::HeadGeometry's defaults); a robot of another build reports its own.
  virtual core::HeadGeometry head_geometry() const { return {}; }
  // Rolling-shutter readout time, seconds (0 = global shutter).
  virtual double readout_time_s() const = 0;
  // Seconds between frames.
  virtual double frame_period_s() const = 0;
  // The next frame. The fake robot advances its simulated time by one frame period; a real
  // robot blocks until the next frame arrives.
  virtual RobotFrame NextFrame() = 0;
  virtual void SetHead(const HeadCommand& command) = 0;
  virtual void SetBody(const BodyCommand& command) = 0;
  virtual void SetCamera(const CameraSettings& settings) = 0;
  // Non-null for simulated robots.
  virtual SimulatorControl* simulator() { return nullptr; }
};

// Options of the fake-robot backend.
struct SimRobotOptions {
  std::string world = "living_room";  // a built-in world name, or a world file path
  uint32_t seed = 1;
  // Start pose in the world, metres and degrees. Without has_start: the world's pose named
  // "start", else the centre of the room facing +x.
  bool has_start = false;
  double start_x = 0.0;
  double start_y = 0.0;
  double start_heading_deg = 0.0;
};

// Creates the fake robot in a built-in world (or a world file when `options.world` names an
// existing file). On failure returns null and sets `*error` (naming the world and listing the
// built-in ones).
std::unique_ptr<Robot> MakeSimRobot(const SimRobotOptions& options, std::string* error);

// Parses a --robot value: "sim" or "sim:WORLD". Returns the error text, empty on success.
std::string ParseRobotSpec(const std::string& spec, SimRobotOptions* options);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_ROBOT_H_
