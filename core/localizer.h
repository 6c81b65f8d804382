#ifndef PANOLOC_CORE_LOCALIZER_H_
#define PANOLOC_CORE_LOCALIZER_H_

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/bearing_uncertainty.h"
#include "core/multi_spot.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"

namespace panoloc::core {

// Options of the per-frame localization with the paper's method (sections 2.2 and 2.3).
struct LocalizerOptions {
  AlignmentOptions alignment;
  MultiSpotOptions multi_spot;
  // The paper matched one spot per frame, cycling through them; we can afford all of them.
  bool match_all_spots = true;
  // Keep each match's correlation matrix (SpotMatch::sector_correlation), for MCL's parallax
  // measurement.
  bool keep_sector_correlation = false;
  // With keep_sector_correlation, also keep the matrices of the frame's sectors rescaled to
  // each of kParallaxScales (SpotMatch::scaled_correlation), binned with `features`' edges.
  bool keep_scaled_correlation = false;
  SectorFeatureOptions features;
  // How each match's own uncertainty is measured (SpotMatch::uncertainty).
  BearingUncertaintyOptions uncertainty;
  std::string Validate() const;
};

// A learned spot as the localizer sees it. Models are shared, read-only.
struct LocalizerSpot {
  std::string name;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // metres, map frame
  double self_confidence = 1.0;
  std::shared_ptr<const MatchModel> model;
  // The learned counts the model was built from, for the sector depths of MCL's parallax
  // measurement (EstimateSectorDepths); may be null.
  std::shared_ptr<const PanoramaModel> panorama;
};

// One spot's verdict on one frame.
struct SpotMatch {
  int spot = -1;
  bool valid = false;
  double heading_deg = 0.0;                   // robot heading in the spot's frame, (-180, 180]
  double offset_deg = 0.0;                    // odometry frame -> spot frame rotation, equation (4)
  double snr = 0.0;                           // equation (5)
  double confidence = 0.0;                    // this frame's confidence from the SNR
  double smoothed_confidence = 0.0;           // the spot's sliding average after this frame
  std::vector<double> offset_log_likelihood;  // the alignment cost curve (80 values)
  // This frame's bearing uncertainty against the spot: a sigma that counts the curve's other
  // peaks, and whether another peak (or a 180-degree flip) is nearly as likely.
  BearingUncertainty uncertainty;
  // With LocalizerOptions::keep_sector_correlation: AlignmentResult::matrix and
  // observed_sectors; empty otherwise.
  Eigen::MatrixXf sector_correlation;
  std::vector<int> observed_sectors;
  // With LocalizerOptions::keep_scaled_correlation: one matrix per kParallaxScales (the middle
  // one is sector_correlation's), for MclMeasurement::scaled_correlation; empty otherwise.
  std::vector<Eigen::MatrixXf> scaled_correlation;
};

struct LocalizationResult {
  std::vector<SpotMatch> matches;           // the spots matched this frame
  std::optional<Eigen::Vector2d> position;  // equation (6), map frame
  std::optional<double> heading_rad;        // map frame, confidence-weighted over spots
  double confidence = 0.0;                  // the largest smoothed spot confidence
};

// The paper's localization: each frame's sectors (extracted in the odometry frame) are aligned
// against the learned spots; each spot's confidence is a sliding average; the position is the
// confidence-weighted mean of the spots' positions, the heading the confidence-weighted circular
// mean of the spots' heading estimates, each carried forward with odometry.
class Localizer {
 public:
  Localizer(const LocalizerOptions& options, std::vector<LocalizerSpot> spots);

  // `features` were extracted with the odometry heading as reference; `odom_heading_rad` is the
  // body's odometry heading at capture.
  LocalizationResult Update(const FrameFeatures& features, double odom_heading_rad);

  const std::vector<LocalizerSpot>& spots() const { return spots_; }
  const MultiSpotEstimator& multi_spot() const { return multi_spot_; }
  const LocalizerOptions& options() const { return options_; }

 private:
  LocalizerOptions options_;
  std::vector<LocalizerSpot> spots_;
  MultiSpotEstimator multi_spot_;
  std::vector<std::optional<double>> offsets_rad_;  // last odometry->spot rotation per spot
  std::vector<SectorSignature> rescaled_;           // scratch: RescaledSignatures of the frame
  size_t next_spot_ = 0;
};

// Learns one spot's panorama model from the frames of a scan (ScanPlanner), in the reference
// frame of the odometry heading passed with each frame.
class SpotLearner {
 public:
  SpotLearner() = default;
  // Adds a frame; `odom_heading_rad` is the body's odometry heading at capture, which also
  // measures how far the body has turned.
  void Add(const FrameFeatures& features, double odom_heading_rad);
  const PanoramaModel& model() const { return model_; }
  double body_turned_rad() const { return turned_; }
  int frames() const { return frames_; }

 private:
  PanoramaModel model_;
  std::optional<double> last_heading_;
  double turned_ = 0.0;
  int frames_ = 0;
};

// Confidence-weighted circular mean of angles (radians); empty when all weights are zero.
std::optional<double> CircularMean(const std::vector<double>& angles,
                                   const std::vector<double>& weights);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_LOCALIZER_H_
