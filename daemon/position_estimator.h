#ifndef PANOLOC_DAEMON_POSITION_ESTIMATOR_H_
#define PANOLOC_DAEMON_POSITION_ESTIMATOR_H_

// The position estimate behind a small interface, so that a better method (e.g. Monte Carlo
// localization fusing odometry) can sit beside the paper's one and be chosen by an option.

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/localizer.h"
#include "core/multi_spot.h"
#include "daemon/robot.h"

namespace panoloc::daemon {

// Confidences memorised at a target, by spot name.
using TargetConfidences = std::map<std::string, double>;

class PositionEstimator {
 public:
  virtual ~PositionEstimator() = default;
  // The method's name, as GetStatusReply.position_method reports it.
  virtual const char* method() const = 0;
  // The learned spots changed (also called once at start). Forgets the previous estimate.
  virtual void SetSpots(const std::vector<core::LocalizerSpot>& spots) = 0;
  // One localized frame: the localizer's verdict, its sliding-average confidences (one per spot,
  // in SetSpots order) and the odometry at capture.
  virtual void Update(const core::LocalizationResult& result,
                      const std::vector<double>& smoothed_confidences,
                      const Odometry& odometry) = 0;
  // Metres, map frame; empty when there is no estimate yet.
  virtual std::optional<Eigen::Vector2d> Position() const = 0;
  // Uncertainty of Position(), metres.
  virtual double PositionStdM() const = 0;
  // Displacement (metres, map frame) from the robot to a memorised target; empty when the
  // target shares no spot with the current set or there is no estimate.
  virtual std::optional<Eigen::Vector2d> DisplacementToTarget(
      const TargetConfidences& target) const = 0;
  // The current confidences by spot name (what MemorizeTarget stores).
  virtual TargetConfidences CurrentConfidences() const = 0;
};

// The paper's method (section 2.3, equation 6): the confidence-weighted mean of the spots'
// positions; a target's displacement is equation (6) on its confidences minus equation (6) on
// the current ones, over the spots both know.
std::unique_ptr<PositionEstimator> MakeMultiSpotPositionEstimator(
    const core::MultiSpotOptions& options);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_POSITION_ESTIMATOR_H_
