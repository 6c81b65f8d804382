#ifndef PANOLOC_SIM_FAKE_ROBOT_H_
#define PANOLOC_SIM_FAKE_ROBOT_H_

// CONTRACT (shared with daemon/ and tools/): the fake robot's public face. The sim owner may add
// members, but must keep these names and meanings.

#include <cstdint>
#include <memory>
#include <string>

#include "core/camera.h"
#include "core/image.h"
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
class FakeRobot {
 public:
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

  // Ground truth, for tests and experiments only.
  Pose2 true_pose() const;
  // The paper's kidnapping: moves the robot without telling the odometry.
  void Teleport(Pose2 pose);
  double time_s() const;
  const World& world() const;
  const FakeRobotOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace panoloc::sim

#endif  // PANOLOC_SIM_FAKE_ROBOT_H_
