#ifndef PANOLOC_CORE_CAMERA_H_
#define PANOLOC_CORE_CAMERA_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

namespace panoloc::core {

// Pinhole camera intrinsics. The principal point is the image centre, pixels are square.
struct CameraIntrinsics {
  int width = 416;                   // pixels
  int height = 320;                  // pixels
  double horizontal_fov_deg = 56.9;  // degrees, the ERS-7 nose camera

  // Focal length in pixels.
  double FocalPx() const;
  double Cx() const { return 0.5 * width; }
  double Cy() const { return 0.5 * height; }
  // Empty when valid, otherwise a message naming the bad field.
  std::string Validate() const;
};

// Joint and body state at the time a frame was captured. All angles in radians.
// Conventions: the body frame is gravity aligned with x forward, y left, z up. Head pan is
// positive to the left (counter-clockwise seen from above); neck tilt and head tilt are positive
// looking up. Body roll is a right-handed rotation about the forward axis (right side down);
// body pitch is a right-handed rotation about the left axis (nose down).
struct JointState {
  double neck_tilt = 0.0;  // ERS-7 "tilt1", at the neck base, about the body's y axis
  double head_pan = 0.0;   // about the neck's z axis, after neck tilt
  double head_tilt = 0.0;  // ERS-7 "tilt2" (nod), about the head's y axis, after pan
  double body_roll = 0.0;
  double body_pitch = 0.0;
  // Rate of head pan (rad/s) during the exposure, for the rolling-shutter skew; 0 if unknown.
  double head_pan_rate = 0.0;
};

// Rotation from camera coordinates (x right, y down, z along the optical axis) to the
// body's heading-aligned, gravity-aligned frame (x forward, y left, z up):
//   Rx(body_roll) * Ry(body_pitch) * Ry(-neck_tilt) * Rz(head_pan) * Ry(-head_tilt) * R_axes,
// with right-handed elementary rotations and R_axes mapping camera z to body x, camera x to
// body -y and camera y to body -z. Translations (neck height, head length) do not matter for
// directions, the horizon and azimuths, so they are not modelled here.
Eigen::Matrix3d CameraToBody(const JointState& joints);

// Where the camera sits on the robot: the translations of the chain whose rotations
// CameraToBody gives, in metres, ERS-7 defaults. Positions matter only where the scene is near:
// the parallax measurement (MclMeasurement::camera_in_body).
struct HeadGeometry {
  Eigen::Vector3d neck_pivot{0.065, 0.0, 0.17};    // the tilt1 axis, in the body frame
  double neck_length_m = 0.08;                     // tilt1 to the pan / tilt2 axes, along the neck
  Eigen::Vector3d camera_in_head{0.07, 0.0, 0.0};  // camera centre from tilt2, head frame
  // Empty when valid, otherwise a message naming the bad field.
  std::string Validate() const;
};

// The camera centre in the body frame (x forward, y left, z up, origin on the body's turning
// axis at the floor): neck_pivot + Ry(-neck_tilt) ((0, 0, neck_length) + Rz(head_pan)
// Ry(-head_tilt) camera_in_head), rotated by the body's roll and pitch as CameraToBody is.
Eigen::Vector3d CameraPositionInBody(const HeadGeometry& geometry, const JointState& joints);

// Rotation about z (counter-clockwise seen from above) by `yaw` radians.
Eigen::Matrix3d YawRotation(double yaw);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_CAMERA_H_
