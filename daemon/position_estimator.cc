#include "daemon/position_estimator.h"

#include <algorithm>
#include <cmath>
#include <future>
#include <limits>
#include <numbers>
#include <sstream>

#include "daemon/particle_tap.h"

namespace panoloc::daemon {

Eigen::Matrix2d PositionEstimator::PositionCovariance() const {
  const double s = PositionStdM();
  return Eigen::Matrix2d::Identity() * (s * s / 2.0);
}

namespace {

class MultiSpotPositionEstimator : public PositionEstimator {
 public:
  explicit MultiSpotPositionEstimator(const core::MultiSpotOptions& options) : options_(options) {}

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

  void Update(const core::LocalizationResult&, const std::vector<double>& smoothed, const Odometry&,
              const core::JointState&) override {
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

  std::optional<Eigen::Vector2d> DisplacementToTarget(const MemorisedTarget& memorised,
                                                      const core::JointState&) const override {
    const TargetConfidences& target = memorised.confidences;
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

class MclPositionEstimator : public PositionEstimator {
 public:
  MclPositionEstimator(const MclEstimatorOptions& options, const core::MultiSpotOptions& multi)
      : options_(options), multi_(MakeMultiSpotPositionEstimator(multi)), mcl_(options.mcl) {}

  const char* method() const override { return "mcl"; }

  void SetSpots(const std::vector<core::LocalizerSpot>& spots) override {
    multi_->SetSpots(spots);
    spots_.clear();
    for (const auto& s : spots) spots_.push_back({s.name, s.position, s.self_confidence});
    // A forgotten spot's appearance samples go with it (a spot learned again under its name
    // starts afresh).
    std::erase_if(samples_, [&](const auto& entry) {
      return std::none_of(spots.begin(), spots.end(),
                          [&](const core::LocalizerSpot& s) { return s.name == entry.first; });
    });
    appearance_dirty_ = true;
    depths_.clear();
    frames_.assign(spots.size(), 0.0);  // the daemon builds every model in the map frame
    pending_depths_ = {};  // waits for a job still running for the previous spots, drops it
    if (options_.parallax && spots.size() >= 2) {
      std::vector<std::shared_ptr<const core::PanoramaModel>> models;
      std::vector<Eigen::Vector2d> positions;
      for (const auto& s : spots) {
        if (!s.panorama) break;
        models.push_back(s.panorama);
        positions.push_back(s.position);
      }
      if (models.size() == spots.size()) {
        // The refinement takes 0.24 s with 4 spots (docs/results.md, "Speed"): it runs on a
        // worker thread, and the first Update after this installs its result (waiting for it
        // only if it is not done yet), so the estimates are the same as if it ran here.
        const bool refine = options_.refine_spot_frames &&
                            static_cast<int>(models.size()) <= options_.refine_max_spots;
        pending_depths_ = std::async(std::launch::async, [models, positions, refine,
                                                          depth = options_.depth] {
          std::vector<core::SpotView> views;
          for (size_t i = 0; i < models.size(); ++i) {
            views.push_back({positions[i], 0.0, models[i].get()});  // models are in the map frame
          }
          SpotDepthJob job;
          if (refine) {
            // The models carry the odometry heading error left between their scans
            // (core::RefineSpotFrames; a no-op with fewer than 3 spots). It gives the depths at
            // the refined frames too.
            core::SpotFrameResult fr = core::RefineSpotFrames(views, {}, depth);
            job.frames = fr.frame_rad;
            job.depths = std::move(fr.depths);
          } else {
            job.frames.assign(views.size(), 0.0);
            job.depths = core::EstimateSectorDepths(views, depth);
          }
          int measured = 0;
          for (const auto& d : job.depths) measured += d.num_measured;
          if (measured == 0) job.depths.clear();  // e.g. all spots learned at one place
          return job;
        });
      }
    }
    if (spots_.empty()) {
      have_estimate_ = false;
      return;
    }
    core::MapBounds bounds;
    bounds.min = bounds.max = spots_.front().position;
    for (const auto& s : spots_) {
      bounds.min = bounds.min.cwiseMin(s.position);
      bounds.max = bounds.max.cwiseMax(s.position);
    }
    const Eigen::Vector2d margin = Eigen::Vector2d::Constant(options_.bounds_margin_m);
    bounds.min -= margin;
    bounds.max += margin;
    if (have_estimate_) {
      // The spots changed, not the robot: carry the estimate over, a little widened.
      const core::MclEstimate e = mcl_.Estimate();
      const double sxy = std::max(options_.reinit_position_std_m,
                                  std::sqrt(std::max(e.covariance(0, 0), e.covariance(1, 1))));
      const double sh = std::max(options_.reinit_heading_std_deg * std::numbers::pi / 180.0,
                                 std::sqrt(std::max(0.0, e.covariance(2, 2))));
      mcl_.InitializeAround(e.pose, Eigen::Vector3d(sxy, sxy, sh), bounds);
      estimate_ = mcl_.Estimate();
    } else {
      mcl_.Initialize(bounds);
    }
  }

  void Update(const core::LocalizationResult& result, const std::vector<double>& smoothed,
              const Odometry& odometry, const core::JointState& joints) override {
    multi_->Update(result, smoothed, odometry, joints);
    TakePendingDepths();
    if (spots_.empty() || !mcl_.initialized()) return;
    const Eigen::Vector3d odom(odometry.x, odometry.y, odometry.heading);
    if (last_odom_) mcl_.Predict(core::OdometryDelta(*last_odom_, odom));
    last_odom_ = odom;
    if (++frames_since_update_ < options_.update_every_frames && have_estimate_) {
      estimate_ = mcl_.Estimate();  // predicted only
      OfferParticles();
      return;
    }
    frames_since_update_ = 0;
    if (appearance_dirty_) RebuildAppearance();
    measurements_.clear();
    Eigen::Vector2d camera = Eigen::Vector2d::Zero();
    if (options_.camera_offset)
      camera = core::CameraPositionInBody(options_.head, joints).head<2>();
    for (const auto& m : result.matches) {
      if (!m.valid || m.spot < 0 || m.spot >= static_cast<int>(spots_.size())) continue;
      if (static_cast<int>(m.offset_log_likelihood.size()) != core::kNumSectors) continue;
      measurements_.push_back(Measurement(m.spot, m.offset_log_likelihood, m.snr, m.confidence,
                                          odometry.heading, m.sector_correlation,
                                          m.observed_sectors, m.scaled_correlation, camera));
    }
    if (!measurements_.empty() && mcl_.Update(measurements_)) have_estimate_ = true;
    if (have_estimate_) estimate_ = mcl_.Estimate();
    OfferParticles();
  }

  // A sample of the set for the PARTICLES events, when one is wanted.
  void OfferParticles() {
    if (options_.particle_tap && options_.particle_tap->Wanted()) {
      options_.particle_tap->Put(SampleParticles(mcl_.Particles()));
    }
  }

  std::optional<HeadingFit> FitHeadingAt(const Eigen::Vector2d& position,
                                         const std::vector<ScanFrameMatches>& frames) override {
    TakePendingDepths();
    if (depths_.empty() || depths_.size() != spots_.size()) return std::nullopt;
    if (appearance_dirty_) RebuildAppearance();
    constexpr int kCandidates = 360;  // corrections every degree
    std::vector<double> score(kCandidates, 0.0);
    std::vector<Eigen::Vector3d> poses(kCandidates);
    core::MonteCarloLocalizer scorer(options_.mcl);
    HeadingFit fit;
    for (const ScanFrameMatches& f : frames) {
      measurements_.clear();
      Eigen::Vector2d camera = Eigen::Vector2d::Zero();
      if (options_.camera_offset)
        camera = core::CameraPositionInBody(options_.head, f.joints).head<2>();
      for (size_t j = 0; j < f.matches.size() && j < spots_.size(); ++j) {
        const core::AlignmentResult& a = f.matches[j];
        if (!a.valid || a.offset_log_likelihood.size() != core::kNumSectors ||
            a.matrix.cols() != core::kNumSectors) {
          continue;
        }
        // The features' reference heading stands for the odometry heading here. (A scan's
        // alignments carry no view-scaled correlations.)
        measurements_.push_back(Measurement(static_cast<int>(j), a.offset_log_likelihood, a.snr,
                                            core::ConfidenceFromSnr(a.snr), f.reference_rad,
                                            a.matrix, a.observed_sectors, {}, camera));
      }
      if (measurements_.empty()) continue;
      for (int k = 0; k < kCandidates; ++k) {
        poses[k] = {position.x(), position.y(),
                    f.reference_rad + (k - kCandidates / 2) * std::numbers::pi / 180.0};
      }
      scorer.ScorePoses(measurements_, poses, score);
      ++fit.frames;
    }
    if (fit.frames == 0) return std::nullopt;
    const int best = static_cast<int>(std::max_element(score.begin(), score.end()) - score.begin());
    fit.correction_rad = core::WrapRad((best - kCandidates / 2) * std::numbers::pi / 180.0);
    fit.margin = score[best] - score[kCandidates / 2];
    // The best correction more than kSeparateDeg from it: how much the fit prefers its best
    // to any other heading.
    constexpr int kSeparateDeg = 15;
    double other = -std::numeric_limits<double>::infinity();
    for (int k = 0; k < kCandidates; ++k) {
      const int apart =
          std::abs((k - best + kCandidates + kCandidates / 2) % kCandidates - kCandidates / 2);
      if (apart > kSeparateDeg) other = std::max(other, score[k]);
    }
    fit.lead = score[best] - other;
    return fit;
  }

  std::optional<Eigen::Vector2d> Position() const override {
    if (!have_estimate_ || spots_.empty()) return std::nullopt;
    return estimate_.pose.head<2>();
  }

  double PositionStdM() const override {
    if (!Position()) return 0.0;
    return std::sqrt(std::max(0.0, estimate_.covariance(0, 0) + estimate_.covariance(1, 1)));
  }

  Eigen::Matrix2d PositionCovariance() const override {
    if (!Position()) return Eigen::Matrix2d::Zero();
    return estimate_.covariance.topLeftCorner<2, 2>();
  }

  std::optional<double> HeadingRad() const override {
    if (!Position()) return std::nullopt;
    return estimate_.pose.z();
  }

  double HeadingStdRad() const override {
    if (!Position()) return 0.0;
    return std::sqrt(std::max(0.0, estimate_.covariance(2, 2)));
  }

  std::optional<Eigen::Vector2d> DisplacementToTarget(const MemorisedTarget& target,
                                                      const core::JointState& head) const override {
    if (target.position) {
      const auto p = Position();
      if (!p) return std::nullopt;
      // The target as the current view saw it at memorising time, where it was seen that way.
      const Eigen::Vector2d goal = target.views.At(estimate_.pose, head).value_or(*target.position);
      return goal - *p;
    }
    // A target stored without a position: the paper's rule on its confidences.
    return multi_->DisplacementToTarget(target, head);
  }

  TargetConfidences CurrentConfidences() const override { return multi_->CurrentConfidences(); }

  void AddAppearanceSample(const std::string& spot, const core::AppearanceSample& s) override {
    if (!(std::isfinite(s.distance_m) && s.distance_m >= 0 && std::isfinite(s.confidence) &&
          s.confidence >= 0 && std::isfinite(s.bearing_error_deg))) {
      return;
    }
    auto& v = samples_[spot];
    if (v.size() >= kMaxSamplesPerSpot) v.erase(v.begin());
    v.push_back({s.distance_m, s.confidence, std::abs(s.bearing_error_deg)});
    appearance_dirty_ = true;
  }

 private:
  static constexpr size_t kMaxSamplesPerSpot = 4000;
  struct Spot {
    std::string name;
    Eigen::Vector2d position;
    double self_confidence;
  };

  // Spot `spot`'s measurement from one frame's alignment against it (the curve, its SNR and
  // confidence, taken at odometry heading `odom_heading_rad`); with sector depths, the parallax
  // measurement from `correlation` (and `scaled` with parallax_scale) as well.
  core::MclMeasurement Measurement(int spot, std::span<const double> curve, double snr,
                                   double confidence, double odom_heading_rad,
                                   const Eigen::MatrixXf& correlation,
                                   std::span<const int> observed_sectors,
                                   std::span<const Eigen::MatrixXf> scaled,
                                   const Eigen::Vector2d& camera) const {
    core::MclMeasurement z;
    z.spot_position = spots_[spot].position;
    z.spot_frame_rad = frames_[spot];
    z.offset_log_likelihood = curve;
    if (std::isfinite(snr)) z.snr = snr;
    z.odom_heading_rad = odom_heading_rad;
    z.confidence = confidence;
    z.appearance = &appearance_[spot];
    if (!depths_.empty() && correlation.cols() == core::kNumSectors) {
      z.sector_correlation = &correlation;
      z.observed_sectors = observed_sectors;
      z.depths = &depths_[spot];
      if (options_.parallax_scale) z.scaled_correlation = scaled;
      z.camera_in_body = camera;
    }
    return z;
  }

  // Installs the spot frames and depths of the last SetSpots once computed (waiting for them).
  void TakePendingDepths() {
    if (!pending_depths_.valid()) return;
    SpotDepthJob job = pending_depths_.get();
    frames_ = std::move(job.frames);
    depths_ = std::move(job.depths);
  }

  void RebuildAppearance() {
    appearance_.clear();
    for (const auto& s : spots_) {
      auto it = samples_.find(s.name);
      core::AppearanceModel model = ScaledDefaultAppearance(s.self_confidence, options_.appearance);
      if (it != samples_.end()) {
        core::AppearanceModel fitted = core::AppearanceModel::Fit(it->second, options_.appearance);
        if (!fitted.is_default()) model = fitted;
      }
      appearance_.push_back(std::move(model));
    }
    appearance_dirty_ = false;
  }

  MclEstimatorOptions options_;
  std::unique_ptr<PositionEstimator> multi_;
  core::MonteCarloLocalizer mcl_;
  std::vector<Spot> spots_;
  std::vector<core::AppearanceModel> appearance_;  // one per spot; measurements point here
  std::vector<core::SectorDepths> depths_;  // one per spot, or empty: no parallax measurement
  std::vector<double> frames_;  // per spot: its model's frame in the map frame (refined or 0)
  // The spots' frames and depths being computed for the last SetSpots, until an Update takes
  // them.
  struct SpotDepthJob {
    std::vector<double> frames;
    std::vector<core::SectorDepths> depths;
  };
  std::future<SpotDepthJob> pending_depths_;
  bool appearance_dirty_ = true;
  std::map<std::string, std::vector<core::AppearanceSample>> samples_;
  std::vector<core::MclMeasurement> measurements_;
  std::optional<Eigen::Vector3d> last_odom_;
  bool have_estimate_ = false;
  int frames_since_update_ = 0;
  core::MclEstimate estimate_;
};

}  // namespace

std::string MclEstimatorOptions::Validate() const {
  if (std::string e = mcl.Validate(); !e.empty()) return "localization." + e;
  if (!(std::isfinite(bounds_margin_m) && bounds_margin_m > 0)) {
    return "localization.mcl.bounds_margin_m must be > 0";
  }
  if (update_every_frames < 1) return "localization.mcl.update_every_frames must be >= 1";
  if (refine_max_spots < 3) return "localization.mcl.refine_max_spots must be >= 3";
  if (!(std::isfinite(reinit_position_std_m) && reinit_position_std_m > 0)) {
    return "localization.mcl.reinit_position_std_m must be > 0";
  }
  if (!(std::isfinite(reinit_heading_std_deg) && reinit_heading_std_deg > 0)) {
    return "localization.mcl.reinit_heading_std_deg must be > 0";
  }
  if (std::string e = appearance.Validate(); !e.empty()) return "localization.mcl.appearance: " + e;
  if (std::string e = depth.Validate(); !e.empty()) return "localization.mcl." + e;
  if (std::string e = head.Validate(); !e.empty()) return "localization.mcl." + e;
  return {};
}

core::AppearanceModel ScaledDefaultAppearance(double self_confidence,
                                              const core::AppearanceModelOptions& options) {
  core::AppearanceParams p = options.default_params;
  const double c0 = p.confidence[0];
  if (c0 > 0 && std::isfinite(self_confidence) && self_confidence > 0) {
    const double f = std::clamp(self_confidence, 1e-3, 1.0) / c0;
    p.confidence *= f;
    p.confidence_spread *= f;
  }
  return core::AppearanceModel(p, options);
}

std::unique_ptr<PositionEstimator> MakeMclPositionEstimator(const MclEstimatorOptions& options,
                                                            const core::MultiSpotOptions& multi) {
  return std::make_unique<MclPositionEstimator>(options, multi);
}

std::unique_ptr<PositionEstimator> MakeMultiSpotPositionEstimator(
    const core::MultiSpotOptions& options) {
  return std::make_unique<MultiSpotPositionEstimator>(options);
}

}  // namespace panoloc::daemon
