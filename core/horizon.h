#ifndef PANOLOC_CORE_HORIZON_H_
#define PANOLOC_CORE_HORIZON_H_

#include <Eigen/Core>
#include <optional>

#include "core/camera.h"

namespace panoloc::core {

// The image geometry of one frame: rays, azimuths and the horizon, computed from the kinematic
// chain. The reference frame ("world") is gravity aligned, with its x axis at heading 0 of the
// caller's choice (the odometry frame, or the body itself when heading is 0).
class ViewGeometry {
 public:
  // `camera_to_world` rotates camera coordinates into the reference frame.
  // `rolling_shutter_yaw_per_row` is the extra yaw (radians, CCW) of each image row relative to
  // the centre row, caused by the head panning while the rows are read out (0 for a global
  // shutter).
  ViewGeometry(const CameraIntrinsics& intrinsics, const Eigen::Matrix3d& camera_to_world,
               double rolling_shutter_yaw_per_row = 0.0);

  // Convenience: body heading (radians, CCW, in the reference frame) plus the joint state. The
  // rolling-shutter skew is derived from joints.head_pan_rate and `readout_time_s`.
  static ViewGeometry FromJoints(const CameraIntrinsics& intrinsics, const JointState& joints,
                                 double body_heading_rad, double readout_time_s = 0.0);

  const CameraIntrinsics& intrinsics() const { return intrinsics_; }
  const Eigen::Matrix3d& camera_to_world() const { return camera_to_world_; }

  // Unit ray through pixel (u, v) (pixel centres at +0.5) in the reference frame.
  Eigen::Vector3d Ray(double u, double v) const;
  // Azimuth of the ray through (u, v): radians in (-pi, pi], CCW from the reference x axis.
  double Azimuth(double u, double v) const;
  // Elevation of the ray above the horizontal plane, radians.
  double Elevation(double u, double v) const;

  // The horizon line in the image: the points whose ray is horizontal. Empty when the camera
  // looks straight up or down (the horizon is at infinity in the image plane).
  struct Horizon {
    Eigen::Vector2d point;      // the horizon point closest to the principal point
    Eigen::Vector2d direction;  // unit vector along the horizon, pointing to the image right
    Eigen::Vector2d up;         // unit normal pointing from the horizon toward the sky
    double roll_rad = 0.0;      // angle of the horizon against the image rows (CCW positive)
  };
  std::optional<Horizon> ComputeHorizon() const;

  // Projects a direction given in the reference frame into the image. Empty when it points
  // behind the camera.
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& direction) const;

 private:
  CameraIntrinsics intrinsics_;
  Eigen::Matrix3d camera_to_world_;
  double shutter_yaw_per_row_;
  double focal_;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_HORIZON_H_
