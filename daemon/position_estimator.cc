#include "daemon/position_estimator.h"

#include <cmath>

namespace panoloc::daemon {
namespace {

class MultiSpotPositionEstimator : public PositionEstimator {
 public:
  explicit MultiSpotPositionEstimator(const core::MultiSpotOptions& options)
      : options_(options) {}

  const char* method() const override { return "multi_spot"; }

  void SetSpots(const std::vector<core::LocalizerSpot>& spots) override {
    names_.clear();
    std::vector<core::LearnedSpot> learned;
    for (const auto& s : spots) {
      names_.push_back(s.name);
      learned.push_back({s.position, s.self_confidence});
    }
    estimator_.emplace(options_, std::move(learned));
    confidences_.assign(spots.size(), 0.0);
  }

  void Update(const core::LocalizationResult&, const std::vector<double>& smoothed,
              const Odometry&) override {
    if (smoothed.size() == confidences_.size()) confidences_ = smoothed;
  }

  std::optional<Eigen::Vector2d> Position() const override {
    if (!estimator_ || names_.empty()) return std::nullopt;
    return estimator_->PositionFrom(confidences_);
  }

  double PositionStdM() const override {
    const auto p = Position();
    if (!p) return 0.0;
    double total = 0.0, sum = 0.0;
    for (size_t i = 0; i < names_.size(); ++i) {
      const double w = Weight(i, confidences_[i]);
      total += w;
      sum += w * (estimator_->spots()[i].position - *p).squaredNorm();
    }
    return total > 0 ? std::sqrt(sum / total) : 0.0;
  }

  std::optional<Eigen::Vector2d> DisplacementToTarget(
      const TargetConfidences& target) const override {
    if (!estimator_) return std::nullopt;
    // Equation (6) over the spots that both the target and the current set know.
    std::vector<double> here(names_.size(), 0.0), there(names_.size(), 0.0);
    bool any = false;
    for (size_t i = 0; i < names_.size(); ++i) {
      auto it = target.find(names_[i]);
      if (it == target.end()) continue;
      here[i] = confidences_[i];
      there[i] = it->second;
      any = true;
    }
    if (!any) return std::nullopt;
    const auto a = estimator_->PositionFrom(here);
    const auto b = estimator_->PositionFrom(there);
    if (!a || !b) return std::nullopt;
    return *b - *a;
  }

  TargetConfidences CurrentConfidences() const override {
    TargetConfidences out;
    for (size_t i = 0; i < names_.size(); ++i) out[names_[i]] = confidences_[i];
    return out;
  }

 private:
  double Weight(size_t i, double c) const {
    c = std::max(0.0, c);
    const double self = estimator_->spots()[i].self_confidence;
    if (options_.normalization == core::ConfidenceNormalization::kBySelf && self > 0) c /= self;
    return c;
  }

  core::MultiSpotOptions options_;
  std::vector<std::string> names_;
  std::optional<core::MultiSpotEstimator> estimator_;
  std::vector<double> confidences_;
};

}  // namespace

std::unique_ptr<PositionEstimator> MakeMultiSpotPositionEstimator(
    const core::MultiSpotOptions& options) {
  return std::make_unique<MultiSpotPositionEstimator>(options);
}

}  // namespace panoloc::daemon
