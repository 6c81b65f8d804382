#include "core/horizon.h"

#include <algorithm>
#include <cmath>

namespace panoloc::core {

ViewGeometry::ViewGeometry(const CameraIntrinsics& intrinsics,
                           const Eigen::Matrix3d& camera_to_world,
                           double rolling_shutter_yaw_per_row)
    : intrinsics_(intrinsics),
      camera_to_world_(camera_to_world),
      shutter_yaw_per_row_(rolling_shutter_yaw_per_row),
      focal_(intrinsics.FocalPx()) {}

ViewGeometry ViewGeometry::FromJoints(const CameraIntrinsics& intrinsics, const JointState& joints,
                                      double body_heading_rad, double readout_time_s) {
  const double per_row =
      intrinsics.height > 0 ? joints.head_pan_rate * readout_time_s / intrinsics.height : 0.0;
  return ViewGeometry(intrinsics, YawRotation(body_heading_rad) * CameraToBody(joints), per_row);
}

Eigen::Vector3d ViewGeometry::Ray(double u, double v) const {
  const Eigen::Vector3d cam((u - intrinsics_.Cx()) / focal_, (v - intrinsics_.Cy()) / focal_, 1.0);
  Eigen::Vector3d world = camera_to_world_ * cam.normalized();
  if (shutter_yaw_per_row_ != 0.0) {
    world = YawRotation(shutter_yaw_per_row_ * (v - intrinsics_.Cy())) * world;
  }
  return world;
}

double ViewGeometry::Azimuth(double u, double v) const {
  const Eigen::Vector3d r = Ray(u, v);
  return std::atan2(r.y(), r.x());
}

double ViewGeometry::Elevation(double u, double v) const {
  const Eigen::Vector3d r = Ray(u, v);
  return std::asin(std::clamp(r.z(), -1.0, 1.0));
}

std::optional<ViewGeometry::Horizon> ViewGeometry::ComputeHorizon() const {
  // World up in camera coordinates. A pixel's ray (x, y, 1) with x = (u - cx) / f and
  // y = (v - cy) / f is horizontal when n . (x, y, 1) = 0: a line in the image.
  const Eigen::Vector3d n = camera_to_world_.transpose() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector2d ab(n.x(), n.y());
  const double norm = ab.norm();
  if (norm < 1e-9) return std::nullopt;
  Horizon h;
  h.up = ab / norm;  // n . r grows toward the sky
  h.direction = Eigen::Vector2d(-h.up.y(), h.up.x());
  const Eigen::Vector2d centre(intrinsics_.Cx(), intrinsics_.Cy());
  h.point = centre - (n.z() * focal_ / (norm * norm)) * ab;
  h.roll_rad = std::atan2(-h.direction.y(), h.direction.x());
  return h;
}

std::optional<Eigen::Vector2d> ViewGeometry::Project(const Eigen::Vector3d& direction) const {
  const Eigen::Vector3d cam = camera_to_world_.transpose() * direction;
  if (cam.z() <= 1e-12) return std::nullopt;
  return Eigen::Vector2d(intrinsics_.Cx() + focal_ * cam.x() / cam.z(),
                         intrinsics_.Cy() + focal_ * cam.y() / cam.z());
}

}  // namespace panoloc::core
