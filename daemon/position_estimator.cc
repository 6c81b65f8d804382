#include "daemon/position_estimator.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <limits>
#include <mutex>
#include <numbers>
#include <sstream>
#include <thread>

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

// A model job's input: the spots (SetSpots order) with the frames they start from, and which
// of them hold their frame (refined before).
struct ModelJob {
  std::vector<std::shared_ptr<const core::PanoramaModel>> models;
  std::vector<Eigen::Vector2d> positions;
  std::vector<double> frames;
  std::vector<bool> hold;
  bool refine = true;
  core::SpotDepthOptions depth;
  std::function<void()> before;
};

struct ModelResult {
  std::vector<double> frames;
  bool refined = false;  // the frames were refined (three spots or more)
  std::vector<core::SectorDepths> depths;
};

// One worker thread that runs the model jobs, the last submitted one only: a job still running
// when the next is submitted is abandoned (core::RefineSpotFrames's stop), one queued is
// replaced.
class ModelWorker {
 public:
  ModelWorker() = default;
  ModelWorker(const ModelWorker&) = delete;
  ModelWorker& operator=(const ModelWorker&) = delete;
  ~ModelWorker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

  // Queues `job`; returns its id (> 0).
  uint64_t Submit(ModelJob job) {
    std::lock_guard<std::mutex> lock(mutex_);
    const uint64_t id = latest_.load() + 1;
    latest_ = id;
    queued_ = std::move(job);
    result_.reset();
    if (!thread_.joinable()) thread_ = std::thread([this] { Run(); });
    cv_.notify_all();
    return id;
  }

  // Abandons the running job and drops the queued one and any result.
  void Cancel() {
    std::lock_guard<std::mutex> lock(mutex_);
    latest_ = latest_.load() + 1;
    queued_.reset();
    result_.reset();
  }

  // Job `id`'s result once it is finished (waiting for it with `wait`), else nothing.
  std::optional<ModelResult> Take(uint64_t id, bool wait) {
    std::unique_lock<std::mutex> lock(mutex_);
    auto done = [&] { return result_ && result_id_ == id; };
    if (wait) done_cv_.wait(lock, done);
    if (!done()) return std::nullopt;
    std::optional<ModelResult> r = std::move(result_);
    result_.reset();
    return r;
  }

  void SetCallback(std::function<void()> callback) {
    std::lock_guard<std::mutex> lock(callback_mutex_);
    callback_ = std::move(callback);
  }

 private:
  void Run() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (true) {
      cv_.wait(lock, [&] { return stopping_ || queued_.has_value(); });
      if (stopping_) return;
      ModelJob job = std::move(*queued_);
      queued_.reset();
      const uint64_t id = latest_.load();
      lock.unlock();
      if (job.before) job.before();
      auto stale = [this, id] {
        std::lock_guard<std::mutex> l(mutex_);
        return stopping_ || latest_.load() != id;
      };
      std::optional<ModelResult> r = Compute(job, stale);
      lock.lock();
      const bool current = r.has_value() && latest_.load() == id && !stopping_;
      if (current) {
        result_ = std::move(r);
        result_id_ = id;
      }
      lock.unlock();
      if (current) {
        done_cv_.notify_all();
        std::lock_guard<std::mutex> l(callback_mutex_);
        if (callback_) callback_();
      }
      lock.lock();
    }
  }

  static std::optional<ModelResult> Compute(const ModelJob& job,
                                            const std::function<bool()>& stale) {
    std::vector<core::SpotView> views;
    for (size_t i = 0; i < job.models.size(); ++i) {
      views.push_back({job.positions[i], job.frames[i], job.models[i].get(), job.hold[i]});
    }
    ModelResult r;
    r.frames = job.frames;
    try {
      if (job.refine && views.size() >= 3) {
        // The models carry the odometry heading error left between their scans
        // (core::RefineSpotFrames). It gives the depths at the refined frames too.
        core::SpotFrameResult fr = core::RefineSpotFrames(views, {}, job.depth, stale);
        if (fr.stopped) return std::nullopt;
        r.frames = fr.frame_rad;
        r.depths = std::move(fr.depths);
        r.refined = true;
      } else {
        r.depths = core::EstimateSectorDepths(views, job.depth);
      }
    } catch (const std::exception&) {
      // Invalid options are refused at load; nothing else throws. No depths: no parallax.
      r.depths.clear();
    }
    return r;
  }

  std::mutex mutex_;
  std::condition_variable cv_, done_cv_;
  std::thread thread_;
  bool stopping_ = false;
  std::atomic<uint64_t> latest_{0};  // the last submitted job (written under mutex_)
  std::optional<ModelJob> queued_;
  std::optional<ModelResult> result_;  // of job result_id_
  uint64_t result_id_ = 0;
  std::mutex callback_mutex_;
  std::function<void()> callback_;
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
    // The previous model, matched to the new spots by model and position; a spot new to the
    // set starts in its learned frame (the daemon builds every model in the map frame), without
    // depths and not refined.
    std::vector<uint64_t> keys;
    for (const auto& s : spots) keys.push_back(SpotKey(s));
    std::vector<SpotModel> carried(spots.size());
    for (size_t i = 0; i < spots.size(); ++i) {
      carried[i].key = keys[i];
      for (const SpotModel& old : model_) {
        if (old.key == keys[i]) {
          carried[i] = old;
          break;
        }
      }
    }
    model_ = std::move(carried);
    job_id_ = 0;
    job_frames_ = 0;
    if (options_.parallax && spots.size() >= 2 &&
        std::all_of(spots.begin(), spots.end(), [](const auto& s) { return s.panorama; })) {
      // Up to refine_whole_max_spots spots the whole set is refined from the learned frames;
      // beyond, the frames refined before are held and only the new spots' are searched.
      const bool whole = static_cast<int>(spots.size()) <= options_.refine_whole_max_spots;
      ModelJob job;
      for (size_t i = 0; i < spots.size(); ++i) {
        job.models.push_back(spots[i].panorama);
        job.positions.push_back(spots[i].position);
        job.frames.push_back(whole ? 0.0 : model_[i].frame_rad);
        job.hold.push_back(!whole && model_[i].refined);
      }
      job.refine = options_.refine_spot_frames;
      job.depth = options_.depth;
      job.before = options_.before_model_job;
      job_id_ = worker_->Submit(std::move(job));
    } else {
      // Fewer than two spots (or no parallax): no depths.
      worker_->Cancel();
      for (SpotModel& m : model_) m.depths.reset();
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
    if (std::none_of(model_.begin(), model_.end(), [](const SpotModel& m) { return m.depths; })) {
      return std::nullopt;
    }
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
    z.spot_frame_rad = model_[spot].frame_rad;
    z.offset_log_likelihood = curve;
    if (std::isfinite(snr)) z.snr = snr;
    z.odom_heading_rad = odom_heading_rad;
    z.confidence = confidence;
    z.appearance = &appearance_[spot];
    if (model_[spot].depths && correlation.cols() == core::kNumSectors) {
      z.sector_correlation = &correlation;
      z.observed_sectors = observed_sectors;
      z.depths = &*model_[spot].depths;
      if (options_.parallax_scale) z.scaled_correlation = scaled;
      z.camera_in_body = camera;
    }
    return z;
  }

  bool BeginFrame(bool wait) override {
    if (job_id_ != 0 && job_frames_ >= options_.model_install_frames) {
      std::optional<ModelResult> r = worker_->Take(job_id_, wait);
      if (!r) return false;
      Install(std::move(*r));
    }
    ++job_frames_;
    return true;
  }

  bool ModelPending() const override { return job_id_ != 0; }

  void SetModelReadyCallback(std::function<void()> callback) override {
    worker_->SetCallback(std::move(callback));
  }

  // The job's frames and depths replace the spots' (same spots, same order: a job is dropped
  // when the spots change again).
  void Install(ModelResult r) {
    job_id_ = 0;
    int measured = 0;
    for (const auto& d : r.depths) measured += d.num_measured;
    for (size_t i = 0; i < model_.size(); ++i) {
      model_[i].frame_rad = r.frames[i];
      // (A frame refined in a larger set stays refined in a set too small to refine.)
      model_[i].refined = model_[i].refined || r.refined;
      // No depths at all (e.g. every spot learned at one place): no parallax measurement.
      if (measured > 0 && i < r.depths.size()) {
        model_[i].depths = r.depths[i];
      } else {
        model_[i].depths.reset();
      }
    }
  }

  // A spot's identity for matching models across spot sets: its position and learned counts
  // (FNV-1a), not its name, so that a renamed spot keeps its frame and depths.
  static uint64_t SpotKey(const core::LocalizerSpot& s) {
    uint64_t h = 1469598103934665603ull;
    auto mix = [&h](uint64_t v) {
      for (int b = 0; b < 8; ++b) {
        h ^= (v >> (8 * b)) & 0xff;
        h *= 1099511628211ull;
      }
    };
    uint64_t bits;
    for (int k = 0; k < 2; ++k) {
      const double c = s.position[k];
      std::memcpy(&bits, &c, sizeof bits);
      mix(bits);
    }
    if (s.panorama) {
      for (uint16_t c : s.panorama->counts()) mix(c);
    }
    return h;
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
  // Per spot (SetSpots order): the model in use, installed by a job or carried over from the
  // previous spot set.
  struct SpotModel {
    uint64_t key = 0;        // SpotKey
    double frame_rad = 0.0;  // the spot's model's frame in the map frame (refined or 0)
    bool refined = false;    // frame_rad was refined against the other spots
    std::optional<core::SectorDepths> depths;  // none: no parallax measurement for the spot
  };
  std::vector<SpotModel> model_;
  std::unique_ptr<ModelWorker> worker_ = std::make_unique<ModelWorker>();
  uint64_t job_id_ = 0;  // the job of the last SetSpots, 0: none (or installed)
  int job_frames_ = 0;   // frames begun since the last SetSpots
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
  if (model_install_frames < 0) return "localization.mcl.model_install_frames must be >= 0";
  if (refine_whole_max_spots < 0) return "localization.mcl.refine_whole_max_spots must be >= 0";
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
