#ifndef PANOLOC_SIM_KINEMATICS_H_
#define PANOLOC_SIM_KINEMATICS_H_

// The fake robot's kinematic chain, from the floor under the body to the camera, with the
// translations of an ERS-7. Written independently of core's CameraToBody and ViewGeometry so that
// tests can check one against the other; the rotations follow the conventions of core/camera.h:
//   R_body_cam = Rx(roll) * Ry(pitch) * Ry(-neck_tilt) * Rz(pan) * Ry(-head_tilt) * R_axes.

#include <Eigen/Core>
#include <string>

#include "core/camera.h"

namespace panoloc::sim {

// Lengths of the chain, metres. The body frame has its origin on the floor under the body
// centre, x forward, y left, z up. At zero joint angles the camera is at
// head.neck_pivot + (0, 0, head.neck_length_m) + head.camera_in_head: (0.135, 0, 0.25) with
// the ERS-7's numbers (core::HeadGeometry's defaults, the one place they are written).
struct RobotGeometry {
  core::HeadGeometry head;
  double body_radius_m = 0.15;  // collision circle around the body origin
  double body_height_m = 0.30;  // furniture whose bottom is below this stops the robot

  std::string Validate() const;  // empty when valid, else names the bad field
};

// A camera pose in the world: position (metres) and the rotation from camera coordinates
// (x right, y down, z optical axis) to the world (x, y horizontal, z up).
struct CameraPose {
  Eigen::Vector3d position = Eigen::Vector3d(0, 0, 0.25);
  Eigen::Matrix3d world_from_camera = Eigen::Matrix3d::Identity();
};

// Rotation about x, y or z, right-handed, radians.
Eigen::Matrix3d RotX(double a);
Eigen::Matrix3d RotY(double a);
Eigen::Matrix3d RotZ(double a);

// Rotation from camera coordinates to the gravity-aligned, heading-aligned body frame.
Eigen::Matrix3d BodyFromCamera(const core::JointState& joints);

// The camera pose for a body at (x, y, heading) on the floor, raised by `body_lift_m` (gait
// bobbing), with the given joint angles.
CameraPose CameraPoseInWorld(const RobotGeometry& geometry, double x, double y, double heading,
                             const core::JointState& joints, double body_lift_m = 0.0);

}  // namespace panoloc::sim

#endif  // PANOLOC_SIM_KINEMATICS_H_
