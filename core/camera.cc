#include "core/camera.h"

#include <cmath>
#include <numbers>
#include <sstream>

namespace panoloc::core {
namespace {

Eigen::Matrix3d RotX(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).matrix(); }
Eigen::Matrix3d RotY(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).matrix(); }

}  // namespace

double CameraIntrinsics::FocalPx() const {
  return 0.5 * width / std::tan(0.5 * horizontal_fov_deg * std::numbers::pi / 180.0);
}

std::string CameraIntrinsics::Validate() const {
  std::ostringstream err;
  if (width <= 0 || width > 8192) {
    err << "camera.width must be in [1, 8192], got " << width;
  } else if (height <= 0 || height > 8192) {
    err << "camera.height must be in [1, 8192], got " << height;
  } else if (!(horizontal_fov_deg > 1.0 && horizontal_fov_deg < 170.0)) {
    err << "camera.horizontal_fov_deg must be in (1, 170), got " << horizontal_fov_deg;
  }
  return err.str();
}

std::string HeadGeometry::Validate() const {
  std::ostringstream err;
  if (!neck_pivot.allFinite() || neck_pivot.norm() > 1.0) {
    err << "head geometry: neck_pivot must be finite and within 1 m of the body's origin";
  } else if (!(neck_length_m >= 0.0 && neck_length_m < 1.0)) {
    err << "head geometry: neck_length_m must be in [0, 1), got " << neck_length_m;
  } else if (!camera_in_head.allFinite() || camera_in_head.norm() > 1.0) {
    err << "head geometry: camera_in_head must be finite and within 1 m of the head's axes";
  }
  return err.str();
}

Eigen::Vector3d CameraPositionInBody(const HeadGeometry& g, const JointState& j) {
  const Eigen::Vector3d in_neck = Eigen::Vector3d(0.0, 0.0, g.neck_length_m) +
                                  YawRotation(j.head_pan) * RotY(-j.head_tilt) * g.camera_in_head;
  return RotX(j.body_roll) * RotY(j.body_pitch) * (g.neck_pivot + RotY(-j.neck_tilt) * in_neck);
}

Eigen::Matrix3d YawRotation(double yaw) {
  return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).matrix();
}

Eigen::Matrix3d CameraToBody(const JointState& j) {
  Eigen::Matrix3d axes;
  // Columns: images of the camera's x (right), y (down), z (optical axis) in body coordinates.
  axes << 0, 0, 1,  //
      -1, 0, 0,     //
      0, -1, 0;
  return RotX(j.body_roll) * RotY(j.body_pitch) * RotY(-j.neck_tilt) * YawRotation(j.head_pan) *
         RotY(-j.head_tilt) * axes;
}

}  // namespace panoloc::core
