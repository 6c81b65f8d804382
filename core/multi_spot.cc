#include "core/multi_spot.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {

std::string MultiSpotOptions::Validate() const {
  std::ostringstream err;
  if (!(smoothing > 0.0 && smoothing <= 1.0)) {
    err << "multi_spot.smoothing must be in (0, 1], got " << smoothing;
  }
  return err.str();
}

MultiSpotEstimator::MultiSpotEstimator(const MultiSpotOptions& options,
                                       std::vector<LearnedSpot> spots)
    : options_(options),
      spots_(std::move(spots)),
      confidences_(spots_.size(), 0.0),
      initialised_(spots_.size(), false) {}

void MultiSpotEstimator::Update(int index, double frame_confidence) {
  if (index < 0 || index >= static_cast<int>(spots_.size())) {
    throw std::out_of_range("spot index " + std::to_string(index));
  }
  if (!initialised_[index]) {
    confidences_[index] = frame_confidence;
    initialised_[index] = true;
  } else {
    confidences_[index] += options_.smoothing * (frame_confidence - confidences_[index]);
  }
}

void MultiSpotEstimator::Reset() {
  std::fill(confidences_.begin(), confidences_.end(), 0.0);
  std::fill(initialised_.begin(), initialised_.end(), false);
}

std::optional<Eigen::Vector2d> MultiSpotEstimator::PositionFrom(
    const std::vector<double>& confidences) const {
  if (confidences.size() != spots_.size()) {
    throw std::invalid_argument("confidence vector has " + std::to_string(confidences.size()) +
                                " entries for " + std::to_string(spots_.size()) + " spots");
  }
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double total = 0.0;
  for (size_t i = 0; i < spots_.size(); ++i) {
    double c = std::max(0.0, confidences[i]);
    if (options_.normalization == ConfidenceNormalization::kBySelf &&
        spots_[i].self_confidence > 0.0) {
      c /= spots_[i].self_confidence;
    }
    sum += c * spots_[i].position;
    total += c;
  }
  if (total <= 0.0) return std::nullopt;
  return sum / total;
}

std::optional<Eigen::Vector2d> MultiSpotEstimator::DisplacementToTarget(
    const std::vector<double>& target_confidences) const {
  const auto here = Position();
  const auto there = PositionFrom(target_confidences);
  if (!here || !there) return std::nullopt;
  return *there - *here;
}

}  // namespace panoloc::core
