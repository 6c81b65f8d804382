#ifndef PANOLOC_CORE_PARALLAX_BEARING_H_
#define PANOLOC_CORE_PARALLAX_BEARING_H_

// A bearing that survives a step away from the learned spot (beyond the paper): min-warping
// (Franz, Schoelkopf, Mallot, Buelthoff 1998; Moeller, Krzykawski, Gerstmayr 2010) on the
// sector correlations the alignment already computes.
//
// The paper's alignment (equation 4) shifts every observed sector by one rotation psi. After a
// step of length d in direction alpha (spot frame) from the spot, a scene point that the spot saw
// at azimuth theta_l and depth r is seen at
//   theta = atan2(r sin theta_l - d sin alpha, r cos theta_l - d cos alpha),
// moved away from alpha by up to asin(d / r): near sectors move more than far ones. For each
// candidate (alpha, psi) every observed sector, at spot-frame azimuth theta = its odometry
// azimuth + psi, may match any learned sector on the arc from theta toward alpha that a depth
// ratio nu = d / r <= max_depth_ratio allows; only the best match per observed sector counts (the
// "min" of min-warping; log-correlations here, so the max), less shift_penalty_nats per sector of
// shift. The score of (alpha, psi) is the sum over the observed sectors; alpha = any and nu = 0
// is the rigid alignment.
//
// The rotation's curve is the best score over alpha per psi (80 values, the alignment cost
// curve's scale): its argmax is the bearing, refined to a sub-sector fraction with each observed
// sector's matched learned sector held fixed. The uncertainty reads the curve marginalised over
// alpha (log-sum-exp at the refinement's temperature) as MeasureBearingUncertainty does, and adds
// in quadrature what the parallax model knows it cannot resolve: the distance between the warped
// and the rigid bearing (times disagreement_weight), since one of them is wrong by about that.

#include <Eigen/Core>
#include <array>
#include <span>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/bearing_uncertainty.h"
#include "core/sector_features.h"

namespace panoloc::core {

struct ParallaxBearingOptions {
  int directions = 36;                    // alpha candidates, evenly spaced over 360 degrees, >= 1
  double max_depth_ratio = 0.9;           // largest step / depth, in [0, 1)
  double shift_penalty_nats = 0.0;        // per sector of warp, >= 0
  double disagreement_weight = 0.5;       // of |warped - rigid bearing| in the sigma, >= 0
  double shift_sigma_weight = 0.3;        // of the mean warp (degrees) in the sigma, >= 0
  BearingUncertaintyOptions uncertainty;  // the curve's modes, temperature and floor
  // ParallaxBearingTracker: sectors seen within this many frames are pooled, >= 1.
  int window_frames = 40;
  // ParallaxBearingTracker: each sector is also read at these view scales (RescaledSignature,
  // binned with `features`' edges) and the best scale counts: a near sector seen from nearer
  // or farther shows larger or smaller colour transitions. Empty: as seen.
  std::vector<double> scales;
  SectorFeatureOptions features;
  std::string Validate() const;
};

struct ParallaxBearing {
  bool valid = false;
  int observed_sectors = 0;             // sectors that took part
  int best_offset_sectors = 0;          // integer argmax of the curve, [0, 80)
  double rotation_deg = 0.0;            // odometry -> spot frame, refined, (-180, 180]
  double movement_direction_deg = 0.0;  // alpha of the best score: the step from the spot
  double rigid_rotation_deg = 0.0;      // the rigid alignment's refined rotation, for comparison
  double warp_gain_nats = 0.0;          // best warped score minus the best rigid score
  double mean_shift_sectors = 0.0;      // mean |warp| of the observed sectors at the best score
  // The rotation's curve (max over alpha) and the marginal over alpha, kNumSectors values each.
  std::vector<double> rotation_log_likelihood;
  std::vector<double> marginal_log_likelihood;
  // The marginal curve's modes: ambiguity and flips (its sigma_deg is the curve's part). When
  // the rigid rotation lies at least uncertainty.separation_deg from the warped one, it is an
  // alternative too: `ambiguous`, its weight at least ambiguous_weight, and `likely_flip` when
  // it lies within flip_window_deg of half a turn away.
  BearingUncertainty uncertainty;
  // disagreement_weight * |rotation - rigid rotation| and shift_sigma_weight * the mean warp
  // in degrees, in quadrature.
  double parallax_sigma_deg = 0.0;
  double sigma_deg = 0.0;  // uncertainty.sigma_deg and parallax_sigma_deg in quadrature
};

// The arc of learned sectors an observed sector may match: for a step in direction alpha, an
// observed sector whose spot-frame azimuth is the centre of sector j matches learned sectors
// j, j + s, ..., j + s * length (mod kNumSectors), s = +1 or -1 toward alpha.
struct WarpArc {
  int step = 1;    // +1 or -1
  int length = 0;  // >= 0 sectors
};
// The arcs of every spot-frame sector for a step in direction alpha_rad with depth ratios up to
// max_depth_ratio (in [0, 1)).
std::array<WarpArc, kNumSectors> WarpArcs(double alpha_rad, double max_depth_ratio);

// Min-warping on log-correlations: row i of `log_corr` (kNumSectors columns, as
// MatchModel::LogCorrelationAll gives them) is observed sector observed_sectors[i] (odometry
// frame) against every learned sector. Invalid without rows. Throws std::invalid_argument for
// invalid options or mismatched sizes.
ParallaxBearing EstimateParallaxBearing(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, kNumSectors, Eigen::RowMajor>>&
        log_corr,
    std::span<const int> observed_sectors, const ParallaxBearingOptions& options);

// Pools the sectors of consecutive frames (each sector's latest observation within the last
// window_frames frames, in the odometry frame the features were extracted in), so that a head
// sweep's frames make one wide view, and estimates the bearing on the pool after every frame.
class ParallaxBearingTracker {
 public:
  explicit ParallaxBearingTracker(const ParallaxBearingOptions& options);
  ParallaxBearing Update(const FrameFeatures& features, const MatchModel& model);
  void Reset();
  const ParallaxBearingOptions& options() const { return options_; }

 private:
  ParallaxBearingOptions options_;
  Eigen::Matrix<float, kNumSectors, kNumSectors, Eigen::RowMajor> pool_;
  std::array<long, kNumSectors> seen_at_{};
  long frame_ = 0;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_PARALLAX_BEARING_H_
