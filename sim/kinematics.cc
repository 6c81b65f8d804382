#include "sim/kinematics.h"

#include <cmath>
#include <sstream>

namespace panoloc::sim {

Eigen::Matrix3d RotX(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << 1, 0, 0, 0, c, -s, 0, s, c;
  return m;
}

Eigen::Matrix3d RotY(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << c, 0, s, 0, 1, 0, -s, 0, c;
  return m;
}

Eigen::Matrix3d RotZ(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << c, -s, 0, s, c, 0, 0, 0, 1;
  return m;
}

namespace {

// Columns: the camera's x (right), y (down) and z (optical axis) in head coordinates.
Eigen::Matrix3d CameraAxes() {
  Eigen::Matrix3d m;
  m << 0, 0, 1,  //
      -1, 0, 0,  //
      0, -1, 0;
  return m;
}

}  // namespace

std::string RobotGeometry::Validate() const {
  std::ostringstream err;
  if (std::string e = head.Validate(); !e.empty()) {
    err << "geometry." << e;
  } else if (!(body_radius_m > 0 && body_radius_m < 2.0)) {
    err << "geometry.body_radius_m must be in (0, 2), got " << body_radius_m;
  } else if (!(body_height_m > 0 && body_height_m < 3.0)) {
    err << "geometry.body_height_m must be in (0, 3), got " << body_height_m;
  }
  return err.str();
}

Eigen::Matrix3d BodyFromCamera(const core::JointState& j) {
  return RotX(j.body_roll) * RotY(j.body_pitch) * RotY(-j.neck_tilt) * RotZ(j.head_pan) *
         RotY(-j.head_tilt) * CameraAxes();
}

CameraPose CameraPoseInWorld(const RobotGeometry& g, double x, double y, double heading,
                             const core::JointState& j, double body_lift_m) {
  const Eigen::Matrix3d trunk = RotX(j.body_roll) * RotY(j.body_pitch);
  const Eigen::Matrix3d neck = RotY(-j.neck_tilt);
  const Eigen::Matrix3d head = RotZ(j.head_pan) * RotY(-j.head_tilt);
  // Chain of translations, each in the frame of its joint.
  const Eigen::Vector3d in_body =
      trunk * (g.head.neck_pivot +
               neck * (Eigen::Vector3d(0, 0, g.head.neck_length_m) + head * g.head.camera_in_head));
  const Eigen::Matrix3d yaw = RotZ(heading);
  CameraPose pose;
  pose.position = Eigen::Vector3d(x, y, body_lift_m) + yaw * in_body;
  pose.world_from_camera = yaw * trunk * neck * head * CameraAxes();
  return pose;
}

}  // namespace panoloc::sim
