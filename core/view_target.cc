#include "core/view_target.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/bearing_refinement.h"

namespace panoloc::core {

int ViewTarget::Index(double heading_rad, const JointState& joints) {
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  double view = WrapRad(heading_rad + joints.head_pan) + std::numbers::pi;  // [0, 2 pi]
  if (!std::isfinite(view)) view = 0.0;
  const int k = std::clamp(static_cast<int>(view / kTwoPi * kViewBins), 0, kViewBins - 1);
  return 2 * k + (joints.head_pan_rate >= 0 ? 1 : 0);
}

void ViewTarget::Add(const Eigen::Vector3d& pose, const JointState& joints) {
  if (!pose.allFinite()) return;
  Bin& b = bins_[Index(pose.z(), joints)];
  b.sum += pose.head<2>();
  ++b.count;
}

std::optional<Eigen::Vector2d> ViewTarget::Mean() const {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int n = 0;
  for (const Bin& b : bins_) {
    sum += b.sum;
    n += b.count;
  }
  if (n == 0) return std::nullopt;
  return Eigen::Vector2d(sum / n);
}

std::optional<Eigen::Vector2d> ViewTarget::At(const Eigen::Vector3d& pose,
                                              const JointState& joints) const {
  const Bin& b = bins_[Index(pose.z(), joints)];
  if (b.count >= kMinSamples) return Eigen::Vector2d(b.sum / b.count);
  return Mean();
}

int ViewTarget::NumUsableBins() const {
  return static_cast<int>(std::count_if(bins_.begin(), bins_.end(),
                                        [](const Bin& b) { return b.count >= kMinSamples; }));
}

bool ViewTarget::SetBins(const std::array<Bin, kNumBins>& bins) {
  for (const Bin& b : bins) {
    if (b.count < 0 || !b.sum.allFinite()) return false;
  }
  bins_ = bins;
  return true;
}

}  // namespace panoloc::core
