#ifndef PANOLOC_SIM_FAKE_ROBOT_H_
#define PANOLOC_SIM_FAKE_ROBOT_H_

// CONTRACT (shared with daemon/ and tools/): the fake robot's public face. The sim owner may add
// members, but must keep these names and meanings.

#include <array>
#include <cstdint>
#include <memory>
#include <numbers>
#include <string>

#include "core/camera.h"
#include "core/image.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "sim/world.h"

namespace panoloc::sim {

// A planar pose: metres and radians (heading CCW from the world x axis).
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double heading = 0.0;
};

// The ERS-7 camera has 3 gains x 3 shutter speeds; index 0..2 each (1 = middle).
struct CameraSetting {
  int gain = 1;
  int shutter = 1;
};

inline constexpr double kDegree = std::numbers::pi / 180.0;  // radians

// Joint ranges (radians) and speed limits (radians per second) of the ERS-7 head.
struct JointLimits {
  double pan_min = -93.0 * kDegree;        // head pan, right
  double pan_max = 93.0 * kDegree;         // head pan, left
  double head_tilt_min = -20.0 * kDegree;  // tilt2 (nod)
  double head_tilt_max = 50.0 * kDegree;
  double neck_tilt_min = -80.0 * kDegree;  // tilt1
  double neck_tilt_max = 3.0 * kDegree;
  double pan_speed = 300.0 * kDegree;
  double tilt_speed = 200.0 * kDegree;  // both tilts
  std::string Validate() const;
};

// The walking gait: speed limits and the bobbing of the body while walking.
struct GaitOptions {
  double max_forward_m_s = 0.3;          // forward
  double max_backward_m_s = 0.15;        // backward (a negative forward command)
  double max_turn_rad_s = 1.5;           // either way
  double bob_frequency_hz = 2.0;         // roll at this frequency, pitch and lift at twice it
  double bob_pitch_rad = 1.5 * kDegree;  // amplitude of the body pitch
  double bob_roll_rad = 1.0 * kDegree;   // amplitude of the body roll
  double bob_lift_m = 0.004;             // peak-to-peak rise of the body
  std::string Validate() const;
};

struct FakeRobotOptions {
  core::CameraIntrinsics intrinsics;  // ERS-7 defaults
  double frame_rate_hz = 30.0;
  // Odometry noise: standard deviations per unit of motion.
  double odom_forward_noise = 0.05;  // metres per metre walked
  double odom_turn_noise = 0.03;     // radians per radian turned
  double odom_drift_noise = 0.02;    // radians of heading per metre walked
  double sensor_noise_std = 2.0;     // 8-bit units on Y, Cb, Cr
  double readout_time_s = 0.0;       // rolling-shutter readout; 0 = global shutter
  bool gait_bobbing = true;          // camera bobs while walking (reported in the joints)
  uint32_t seed = 1;
  // Additions of the sim owner.
  RobotGeometry geometry;  // lengths of the kinematic chain, body radius and height
  JointLimits joint_limits;
  GaitOptions gait;
  // Exposure multipliers of the 3 gains and the 3 shutter speeds (index 0..2 of CameraSetting).
  // Sensor noise scales with the gain factor.
  std::array<double, 3> gain_factors = {0.6, 1.0, 1.6};
  std::array<double, 3> shutter_factors = {0.5, 1.0, 2.0};
  // False: odometry integrates the motion the body really made (a blocked step counts as none).
  // True: it integrates the command even when a wall stops the body, as a legged robot's
  // walking engine would.
  bool odometry_counts_blocked_steps = false;
  // Empty when valid, otherwise a message naming the bad field.
  std::string Validate() const;
};

// One captured frame with the joint state at capture and the integrated odometry.
struct SimFrame {
  double time_s = 0.0;  // simulated time of capture
  core::YCbCrImage image;
  core::JointState joints;  // as the joint sensors report them
  Pose2 odometry;           // integrated (noisy) odometry, in the odometry frame
};

// A simulated robot in a world. Deterministic for a given seed. Time advances only in Step().
// The odometry frame is the robot's start pose: odometry starts at (0, 0, 0). The rolling-shutter
// skew of a frame comes from the head pan rate only (as JointState::head_pan_rate reports it).
class FakeRobot {
 public:
  // Throws std::invalid_argument when options.Validate() is not empty or `world` is null.
  FakeRobot(std::shared_ptr<const World> world, const FakeRobotOptions& options, Pose2 start);
  ~FakeRobot();

  // Advances simulated time by one frame period (1 / frame_rate_hz): moves joints toward their
  // targets at their speed limits, integrates the walk command (walls and furniture stop the
  // body), updates odometry with noise, and renders the frame.
  SimFrame Step();

  // Joint targets in radians, clamped to the joint limits.
  void SetHeadTarget(double head_pan, double head_tilt, double neck_tilt);
  // Walk command: forward speed (m/s, clamped to the gait's maximum) and turn rate (rad/s, CCW).
  void SetWalk(double forward_m_s, double turn_rate_rad_s);
  void SetCameraSetting(CameraSetting setting);
  // Changes the light of the scene and the camera's response from the next frame on (lamps
  // dimmed, daylight, another white balance); throws std::invalid_argument for an invalid one.
  void SetLightChange(const LightChange& light);
  const LightChange& light_change() const;

  // Ground truth, for tests and experiments only.
  Pose2 true_pose() const;
  // The paper's kidnapping: moves the robot without telling the odometry.
  void Teleport(Pose2 pose);
  // Why the robot cannot stand at `pose` (outside the room, in a wall or in furniture, for its
  // body's radius and height), or empty when it can. Reads only the world and the options.
  std::string WhyCannotStand(Pose2 pose) const;
  double time_s() const;
  const World& world() const;
  const FakeRobotOptions& options() const;

  // Additions of the sim owner.
  // Like Step(), but renders no image (the frame's image is empty): for fast walking.
  SimFrame StepWithoutImage();
  // Renders the current state without advancing time (same noise as the last Step()'s frame
  // would have for the same frame number).
  SimFrame Capture();
  // The joint state the sensors report now, and the integrated odometry.
  core::JointState joints() const;
  Pose2 odometry() const;
  CameraSetting camera_setting() const;
  // The camera's true pose in the world now.
  CameraPose camera_pose() const;
  // True when the last step's translation was refused because of a collision.
  bool last_step_blocked() const;
  // Puts the head at these angles (and targets) at once, clamped to the limits: for tests and
  // experiments that need a known view without waiting for the joints.
  void SetHeadNow(double head_pan, double head_tilt, double neck_tilt);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace panoloc::sim

#endif  // PANOLOC_SIM_FAKE_ROBOT_H_
