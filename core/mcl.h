#ifndef PANOLOC_CORE_MCL_H_
#define PANOLOC_CORE_MCL_H_

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/appearance_model.h"
#include "core/bearing_refinement.h"
#include "core/internal/seeded_random.h"
#include "core/spot_depth.h"

namespace panoloc::core {

// How the odometry noise of one Predict scales with the motion. Both follow
// sample_motion_model_odometry (Probabilistic Robotics, table 5.6): the motion is split into a
// turn rot1 toward the direction of travel, a straight line trans and a final turn rot2, each
// perturbed by a zero-mean Gaussian; AMCL's rule treats walking backwards as a small rot1.
enum class MotionNoiseModel {
  // Variances linear in the motion: var(rot1) = a1 |rot1| + a2 |trans|, var(trans) = a3 |trans|
  // + a4 (|rot1| + |rot2|), var(rot2) = a1 |rot2| + a2 |trans|. Independent of how often Predict
  // is called (the sim's odometry noise has this form). Units: a1 rad, a2 rad^2/m, a3 m,
  // a4 m^2/rad.
  kLinear,
  // The book's: variances a1 rot1^2 + a2 trans^2, a3 trans^2 + a4 (rot1^2 + rot2^2), and
  // a1 rot2^2 + a2 trans^2. Depends on the step size: call Predict at a fixed motion interval.
  kSquared,
};

// Options of Monte Carlo localization over (x, y, heading) in the spots' map frame.
//
// Measurement model, per particle and per spot matched this frame, at the particle's distance
// d from the spot:
//   heading:    p_h = (1 - e) sum_j w_j N(wrap(theta - mu_j); 0, sigma_j^2 + sigma_a(d)^2)
//                     + e / (2 pi)
//     with the curve's modes j (BearingModes: weight w_j, sigma_j) moved to map headings
//     mu_j = spot_frame + odometry heading + rotation_j, sigma_a(d) the spot's
//     AppearanceModel::BearingSigmaDeg and e = heading_outlier_weight;
//   confidence: AppearanceModel::Likelihood(frame confidence, d).
// The particle's weight is multiplied by the product of both over the spots. The appearance
// functions of d are tabulated per Update on 64 distances over each model's evaluation range and
// interpolated linearly.
//
// Recovery (Probabilistic Robotics table 8.3, as in AMCL): w_avg is the prior-weighted mean
// likelihood of the frame, taken to the power 1 / (spots matched) so that frames with different
// numbers of spots compare; w_slow and w_fast follow it with rates alpha_slow and alpha_fast
// (both start at the first frame's value), and a fraction max(0, 1 - w_fast / w_slow) of the
// particles is replaced by random ones: uniform in the map bounds, the heading drawn from this
// frame's most confident spot's bearing modes (with probability
// recovery_heading_from_measurement; otherwise uniform). A random particle x gets weight
// L(x) / w_avg^M relative to a resampled one, so that poor random particles do not move the
// estimate. When the effective sample size is below resample_ess_fraction * N the set is
// resampled (low-variance) with the random particles among the draws, then roughened; otherwise
// the random particles replace the lightest ones.
struct MclOptions {
  int num_particles = 500;  // >= 10
  MotionNoiseModel motion_noise = MotionNoiseModel::kLinear;
  // Defaults for kLinear: 0.07 rad of heading per sqrt(rad) turned, 0.045 rad per sqrt(m) and
  // 0.1 m per sqrt(m) walked: about twice the sim's odometry noise.
  double alpha1 = 0.005;      // rotation noise from rotation, >= 0
  double alpha2 = 0.002;      // rotation noise from translation, >= 0
  double alpha3 = 0.01;       // translation noise from translation, >= 0
  double alpha4 = 0.001;      // translation noise from rotation, >= 0
  double alpha_slow = 0.001;  // (0, 1), < alpha_fast
  // (0, 1]. 0.03 averages w_fast over about 33 frames, one sweep of a head panning at 300 deg/s:
  // a sweeping view fits better in some directions than in others, at the true pose too (by
  // about 8 nats at panoloc-eval's return experiment), and with 0.1 (10 frames) w_fast
  // followed that swing, so recovery replaced particles of a set that was right in the poorer
  // half of every sweep and the estimate jumped between places that fitted one view.
  double alpha_fast = 0.03;
  double resample_ess_fraction = 0.5;  // (0, 1]
  // At most this fraction of the particles is replaced by random ones per Update, (0, 1]. Where
  // the measurement model fits the true pose worse than where w_slow was learned (between the
  // spots of a small room), 1 - w_fast / w_slow stays high for many frames, and replacing that
  // many particles on every frame lets random ones that happen to fit this frame win.
  double max_random_fraction = 1.0;
  // After resampling each copy is moved by a Gaussian with covariance h^2 C + diag(r_xy^2,
  // r_xy^2, r_heading^2): C the weighted covariance of the set before resampling, h =
  // regularization * 0.97 N^(-1/7) (the optimal bandwidth of a regularised particle filter in 3
  // dimensions, 0.4 for 500 particles), r the fixed roughening. It keeps a set that collapsed on
  // a sharp likelihood exploring at the scale of its own uncertainty.
  double regularization = 1.0;                     // >= 0; 0: fixed roughening only
  double roughening_xy_m = 0.005;                  // >= 0
  double roughening_heading_deg = 0.25;            // >= 0
  double heading_outlier_weight = 0.05;            // e above, [0, 1)
  double recovery_heading_from_measurement = 0.8;  // [0, 1]
  // Parallax measurement (a measurement with sector_correlation and depths set): per observed
  // sector k, at relative azimuth c_k from the body, the particle (x, y, theta) looks along
  // alpha = theta + c_k; the scene point L on that ray lies at the spot's sector depth D(psi) in
  // its own direction psi from the spot (two fixed-point steps from psi = alpha), and the frame's
  // sector should match the spot's sector at psi. The term is
  //   sum_k max(l_k(psi_k) - max_b l_k(b), -parallax_clip) / parallax_temperature,
  // l_k(b) = log Corr of sector k with learned sector b (equation 3 as a sum, interpolated
  // between sectors); a learned sector the spot never saw (SectorDepths::seen) is neutral: it
  // scores the mean of the row's seen sectors. It replaces the heading term; at the spot itself the
  // predicted psi_k are the alignment's diagonal, away from it they bend with the parallax of near
  // scene points, which is what tells positions apart. With every frame weighted; the frames of a
  // sweeping head are far from independent, and 40 made the filter settle confidently on wrong
  // poses in panoloc-eval's return experiment.
  double parallax_temperature = 100.0;    // nats per unit log-likelihood, > 0
  double parallax_clip = 80.0;            // nats, > 0
  bool parallax_keep_confidence = false;  // also multiply by the appearance confidence term
  // ... or only while the particles' position spread (sqrt of the mean of the x and y variances
  // before the update) is above this, metres (0: never). The confidence term tells places apart
  // coarsely (it sped up the recovery from kidnappings), but it pulls a set that has found the
  // place off the parallax measurement's finer best.
  double parallax_confidence_above_spread_m = 0.0;  // >= 0
  BearingRefinementOptions bearing;  // the curve's modes (temperature, widths, SNR inflation)
  uint32_t seed = 1;
  std::string Validate() const;
};

// An axis-aligned rectangle of the map, metres.
struct MapBounds {
  Eigen::Vector2d min = Eigen::Vector2d::Zero();
  Eigen::Vector2d max = Eigen::Vector2d::Zero();
  std::string Validate() const;  // min < max in both coordinates, finite
};

// One spot's verdict on the current frame, as the filter needs it. The pointed-to curve and
// model must outlive the Update call.
struct MclMeasurement {
  Eigen::Vector2d spot_position = Eigen::Vector2d::Zero();  // map frame, metres
  double spot_frame_rad = 0.0;  // orientation of the spot's frame in the map frame
  // The frame's alignment cost curve against this spot (AlignmentResult::offset_log_likelihood,
  // kNumSectors values): rotation from the odometry frame to the spot's frame.
  std::span<const double> offset_log_likelihood;
  std::optional<double> snr;      // the frame's SNR (equation 5): widens the modes when low
  double odom_heading_rad = 0.0;  // the body's odometry heading at capture
  double confidence = 0.0;        // the frame's confidence for this spot (as the model's samples)
  const AppearanceModel* appearance = nullptr;  // null: the default AppearanceModel
  // Parallax measurement (see MclOptions): the frame's correlation matrix against this spot
  // (AlignmentResult::matrix, corr values, rows = observed_sectors, kNumSectors columns), its
  // rows' sectors in the odometry frame, and the spot's sector depths (EstimateSectorDepths).
  // All three or none.
  const Eigen::MatrixXf* sector_correlation = nullptr;
  std::span<const int> observed_sectors;
  const SectorDepths* depths = nullptr;
  // Optional, with the three above: the frame's correlation matrices against this spot after
  // each observed sector's transition frequencies were multiplied by kParallaxScales[q]
  // (RescaledSignature), one per scale, each shaped as sector_correlation. Then each sector's
  // term is read at the scale r / t of its scene point (interpolated in log scale between the
  // matrices): nearer than the spot, a sector shows fewer and larger colour transitions.
  std::span<const Eigen::MatrixXf> scaled_correlation;
  // Optional, with the parallax measurement: where the camera was at capture in the body frame
  // (x forward, y left, metres). The rays then start there rather than at the body's origin. On
  // the ERS-7 the camera sits 0.135 m ahead of the body's turning axis with the head straight
  // and moves sideways by up to 0.07 m as the head pans, which in a small room is several
  // degrees of parallax. The learned sector depths stay measured from the spot (the body's
  // origin there): over a learning scan the camera's sideways offsets from each ray cancel.
  Eigen::Vector2d camera_in_body = Eigen::Vector2d::Zero();
};

struct MclEstimate {
  bool valid = false;                              // false before initialisation
  Eigen::Vector3d pose = Eigen::Vector3d::Zero();  // x, y (m), heading (rad, (-pi, pi])
  // Weighted covariance of (x, y, heading); heading deviations wrapped around the mean.
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double effective_sample_size = 0.0;  // 1 / sum w^2, in [1, N]
};

struct MclParticle {
  Eigen::Vector3d pose = Eigen::Vector3d::Zero();
  double weight = 0.0;  // normalised
};

// Particle filter over the robot's pose in the map frame of the learned spots: predicted with
// odometry, weighted by every matched spot's bearing curve and match confidence through the
// spot's AppearanceModel, with AMCL-style augmented recovery so that a kidnapped robot is found
// again. Deterministic for a given seed and input sequence. Update does not allocate once its
// buffers have grown to the largest frame seen.
class MonteCarloLocalizer {
 public:
  // Throws std::invalid_argument for invalid options.
  explicit MonteCarloLocalizer(const MclOptions& options = {});

  // Uniform over `bounds`, uniform heading; `bounds` also limits the recovery particles, and
  // Predict and the resampling's jitter keep every particle inside them (clamped): without that
  // a flat likelihood lets the regularisation inflate the set without limit.
  void Initialize(const MapBounds& bounds);
  // Gaussian around `pose` (x, y, heading) with standard deviations `stddev` (m, m, rad).
  void InitializeAround(const Eigen::Vector3d& pose, const Eigen::Vector3d& stddev,
                        const MapBounds& bounds);
  bool initialized() const { return initialized_; }

  // Odometry motion since the last Predict: (dx, dy, dtheta), dx, dy in metres in the previous
  // odometry pose's frame (x forward, y left), dtheta in radians CCW. See OdometryDelta.
  void Predict(const Eigen::Vector3d& odometry_delta);

  // Weights the particles with this frame's measurements (invalid or flat curves are skipped),
  // then recovers and resamples as needed. Returns whether any measurement was used.
  bool Update(std::span<const MclMeasurement> measurements);

  MclEstimate Estimate() const;
  // The log-likelihood of the last Update's measurements at `pose` (x, y, heading), up to a
  // constant; 0 before any measurement was used. For tests and diagnostics.
  double MeasurementLogLikelihood(const Eigen::Vector3d& pose) const {
    return TotalLogLikelihood(pose.x(), pose.y(), pose.z());
  }
  // Adds the log-likelihood of `measurements` (one frame's, as Update takes them) at each of
  // `poses` (x, y, heading) to `log_likelihood[k]`, up to a constant shared by the poses, without
  // touching the particles; afterwards MeasurementLogLikelihood reports these measurements. The
  // appearance confidence term is in it only with parallax_keep_confidence. For scoring chosen
  // poses, e.g. headings at a known position over the frames of a learning scan. Throws
  // std::invalid_argument unless there is one log-likelihood per pose.
  void ScorePoses(std::span<const MclMeasurement> measurements,
                  std::span<const Eigen::Vector3d> poses, std::span<double> log_likelihood);
  double EffectiveSampleSize() const;
  // A copy of the particle set (for display and tests).
  std::vector<MclParticle> Particles() const;

  double w_slow() const { return w_slow_; }
  double w_fast() const { return w_fast_; }
  int last_injected() const { return last_injected_; }  // random particles of the last Update
  bool last_resampled() const { return last_resampled_; }
  const MapBounds& bounds() const { return bounds_; }
  const MclOptions& options() const { return options_; }

 private:
  struct Mode {
    double mean_rad;  // map heading
    double var_rad2;  // the mode's own variance
    double weight;
  };
  struct Prepared {
    double sx, sy;           // spot position
    double d_min, inv_step;  // distance grid
    int table = -1;          // offset of this measurement's tables in tables_ (-1: none yet)
    const AppearanceModel* appearance = nullptr;
    int mode_begin = -1, mode_end = -1;  // in modes_ (-1: not computed)
    int source = 0;                      // index of the measurement
    double confidence;
    // Parallax rows [row_begin, row_end) in rows_ / rel_az_, or empty.
    int row_begin = 0, row_end = 0;
    bool scaled = false;  // rows also in scaled_rows_
    double frame_rad = 0.0;
    double cam_x = 0.0, cam_y = 0.0;  // MclMeasurement::camera_in_body
    const SectorDepths* depths = nullptr;
    int depth_table = 0;  // offset of the wrapped depths in depth_tables_
    // Unscaled parallax rows packed four at a time: [lane_begin, lane_end) in lane_*.
    int lane_begin = 0, lane_end = 0, lane_depth = 0;
  };
  static constexpr int kTableSize = 64;

  bool Prepare(std::span<const MclMeasurement> measurements);
  // The measurement's tables over distance (log p_conf, sigma_a^2) into tables_.
  void FillTables(Prepared* p);
  // log p_conf and sigma_a^2 at the particle's distance from the measurement's spot.
  void Lookup(const Prepared& m, double x, double y, double* log_conf, double* var_a) const;
  // The modes' mixture density at map heading theta, widened by var_a.
  double HeadingDensity(const Prepared& m, double var_a, double theta) const;
  // ct, st: cos and sin of theta; tv: theta in sectors, wrapped into [-40, 40).
  double LogLikelihood(const Prepared& m, double x, double y, double theta, double ct, double st,
                       double tv) const;
  double ParallaxLogLikelihood(const Prepared& m, double x, double y, double ct, double st,
                               double tv) const;
  double ParallaxLogLikelihood4(const Prepared& m, double x, double y, double ct, double st,
                                double tv) const;
  // bx4, by4, tv4: four particles' camera positions relative to the spot in the body frame and
  // headings in sectors (as ParallaxLogLikelihood4 rounds them to float); their terms into out.
  void ParallaxLogLikelihoodLanes(const Prepared& m, const float* bx4, const float* by4,
                                  const float* tv4, double* out) const;
  double TotalLogLikelihood(double x, double y, double theta) const;
  void LogLikelihoods(const double* x, const double* y, const double* theta, int count, double* out,
                      double* cos_out = nullptr, double* sin_out = nullptr) const;
  // Draws a recovery particle; returns the uniform heading density over the proposal's.
  double DrawRandomParticle(double* x, double* y, double* theta);
  // The weights of the `count` recovery particles in rx_, ry_, rtheta_ with importance ratios
  // rratio_, relative to a resampled particle (weight 1 / n), into rll_: each one's likelihood
  // over the frame's prior-weighted average, times the ratio.
  void RandomParticleWeights(int count, double log_avg);
  void Resample(int num_random, double log_avg);
  void ReplaceLightest(int num_random, double log_avg);
  void Normalize();

  MclOptions options_;
  internal::SeededRandom rng_;
  MapBounds bounds_;
  bool initialized_ = false;
  std::vector<double> x_, y_, theta_, w_;
  // Scratch, reused across updates.
  std::vector<double> loglik_;
  std::vector<double> nx_, ny_, ntheta_;
  std::vector<double> rx_, ry_, rtheta_, rratio_, rll_;  // recovery particles
  // cos and sin of trig_theta_[i], the heading particle i had at the last Update (NaN: none).
  std::vector<double> cos_theta_, sin_theta_, trig_theta_;
  std::vector<int> order_;
  std::vector<Prepared> prepared_;
  std::vector<Mode> modes_;
  std::vector<BearingMode> bearing_modes_;
  std::vector<double> tables_;  // per prepared measurement: kTableSize log p_conf, then sigma_a^2
  std::vector<float> rows_;     // parallax rows, kNumSectors + 1 values each (wrapped)
  // Per parallax row of a scaled measurement: kParallaxScales.size() rows as rows_ (else unused).
  std::vector<float> scaled_rows_;
  std::vector<double> cos_az_, sin_az_;  // per parallax row: the relative azimuth c_k
  // Per parallax row: (c_k - spot frame) in sector units - 0.5, in [0, kNumSectors).
  std::vector<double> row_offset_;
  std::vector<double> depth_tables_;  // per parallax measurement: kNumSectors + 1 depths
  // The unscaled measurements' rows in float, padded to whole groups of four (Prepared::lane_*).
  std::vector<float> lane_cos_, lane_sin_, lane_offset_, lane_rows_, lane_depths_;
  // The same rows' cos, sin and offset, each four times (a lane per particle), and the rows and
  // depths as pairs of a value and the next one's difference from it.
  std::vector<float> lane_rays_, lane_row_pairs_, lane_depth_pairs_;
  int best_measurement_ = -1;
  double w_slow_ = 0.0, w_fast_ = 0.0;
  int num_averaged_ = 0;
  bool global_pending_ = false;  // Initialize(bounds) called, no frame used since
  int last_injected_ = 0;
  bool last_resampled_ = false;
  bool use_confidence_ = false;  // this update's parallax terms include the confidence term
  AppearanceModel default_appearance_;
};

// The motion from odometry pose `from` to `to` (both (x, y, heading) in the odometry frame),
// expressed in `from`'s frame, as Predict takes it.
Eigen::Vector3d OdometryDelta(const Eigen::Vector3d& from, const Eigen::Vector3d& to);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_MCL_H_
