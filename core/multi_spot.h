#ifndef PANOLOC_CORE_MULTI_SPOT_H_
#define PANOLOC_CORE_MULTI_SPOT_H_

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace panoloc::core {

// How per-spot confidences are made comparable before equation (6). The paper saw a drift
// toward spots that give stronger confidences and named normalisation as the fix.
enum class ConfidenceNormalization {
  kNone,    // the paper's equation (6) as published
  kBySelf,  // divide each spot's confidence by the confidence it gave on its own spot
};

// Options of the multi-spot position estimate (paper section 2.3).
struct MultiSpotOptions {
  double smoothing = 0.2;  // weight of a new frame in the sliding average, (0, 1]
  ConfidenceNormalization normalization = ConfidenceNormalization::kNone;
  std::string Validate() const;
};

struct LearnedSpot {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // metres, map frame
  double self_confidence = 1.0;  // confidence measured on the spot itself after learning, (0, 1]
};

// Sliding-average confidence per learned spot, the imprinted-target comparison, and the
// confidence-weighted position of equation (6).
class MultiSpotEstimator {
 public:
  MultiSpotEstimator(const MultiSpotOptions& options, std::vector<LearnedSpot> spots);

  // Folds one frame's confidence for spot `index` into its sliding average. The first update of
  // a spot sets the average directly.
  void Update(int index, double frame_confidence);
  void Reset();

  const std::vector<double>& confidences() const { return confidences_; }
  const std::vector<LearnedSpot>& spots() const { return spots_; }

  // Equation (6) on the current confidences (after normalisation). Empty when all are zero.
  std::optional<Eigen::Vector2d> Position() const { return PositionFrom(confidences_); }
  // Equation (6) on any confidence vector, e.g. a memorised target's.
  std::optional<Eigen::Vector2d> PositionFrom(const std::vector<double>& confidences) const;
  // The paper's imprinted-target rule: the displacement from the robot to the target, as
  // equation (6) on the target's confidences minus equation (6) on the current ones. It is zero
  // when the confidences balance as they did at the target.
  std::optional<Eigen::Vector2d> DisplacementToTarget(
      const std::vector<double>& target_confidences) const;

 private:
  MultiSpotOptions options_;
  std::vector<LearnedSpot> spots_;
  std::vector<double> confidences_;
  std::vector<bool> initialised_;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_MULTI_SPOT_H_
