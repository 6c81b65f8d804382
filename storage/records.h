#ifndef PANOLOC_STORAGE_RECORDS_H_
#define PANOLOC_STORAGE_RECORDS_H_

// The records the model library stores: plain structs around the core types, with the
// bookkeeping (names, creation times, camera setting) that core/ does not need.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/color_calibration.h"
#include "core/illumination.h"
#include "core/multi_spot.h"
#include "core/panorama_model.h"
#include "storage/status.h"

namespace panoloc::storage {

// Physical ranges of stored and requested values (docs/security.md, "Range checks"). A home or
// an office fits in a square of 2 km: coordinates beyond are a typing error or an attack, and a
// filter spread over them would lose its precision (or overflow).
inline constexpr double kMaxCoordinateM = 1000.0;                   // |x|, |y| in metres, map frame
inline constexpr double kMaxHeadingRad = 6.283185307179586 + 1e-9;  // |heading| <= 2 pi

// A camera setting of the robot: the ERS-7 has 3 gains x 3 shutter speeds, index 0..2 each
// (1 = middle). Same meaning as sim::CameraSetting.
struct CameraSetting {
  int gain = 1;
  int shutter = 1;
  friend bool operator==(const CameraSetting&, const CameraSetting&) = default;
};

// The result of a calibration: the setting the auto-shutter chose, the EM mixture, and the
// lookup table built from it.
struct Calibration {
  core::ColorTable table;
  // Either empty (only the table is known) or one class per table value.
  core::GaussianMixture mixture;
  CameraSetting camera;
  int64_t created_time_us = 0;  // caller's clock (the daemon passes Unix time), microseconds
  // How every frame the table reads is normalised first (the table was built from such frames).
  core::IlluminationOptions::Mode illumination = core::IlluminationOptions::Mode::kOff;
};

// A learned place.
struct Spot {
  std::string name;           // unique; see ValidateName
  core::LearnedSpot learned;  // position (metres, map frame) and self-confidence, (0, 1]
  // Heading of the model's reference direction (where sector 0 starts), radians CCW from the
  // map x axis.
  double heading_reference_rad = 0.0;
  int64_t created_time_us = 0;  // caller's clock, microseconds
  core::PanoramaModel model;
};

// A planar pose estimate: metres, and radians CCW from the map x axis.
struct PlanarPose {
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
  friend bool operator==(const PlanarPose&, const PlanarPose&) = default;
};

// Confidence seen for one learned spot.
struct SpotConfidence {
  std::string spot_name;
  double confidence = 0.0;  // dimensionless, finite, >= 0
  friend bool operator==(const SpotConfidence&, const SpotConfidence&) = default;
};

// Bins of a target's per-view positions (core::ViewTarget: 12 view directions times 2 head sweep
// directions).
inline constexpr int kTargetViewBins = 24;

// The mean position estimate at a target while the camera looked along one view direction
// (beyond the paper: the Monte Carlo estimate swings with the view, docs/algorithm.md).
struct TargetView {
  int bin = 0;       // [0, kTargetViewBins)
  double x_m = 0.0;  // mean estimate, map frame, finite
  double y_m = 0.0;
  int count = 0;  // estimates averaged, > 0
  friend bool operator==(const TargetView&, const TargetView&) = default;
};

// A memorised target (the paper's imprinted target).
struct Target {
  std::string name;  // unique; see ValidateName
  // Sorted by spot_name on the way out of the store; names unique.
  std::vector<SpotConfidence> confidences;
  std::optional<PlanarPose> pose;  // empty when there was no pose estimate
  // Per view direction; sorted by bin on the way out of the store, bins unique. Empty when the
  // target was memorised without them (the paper's method, or before they existed).
  std::vector<TargetView> views;
  int64_t created_time_us = 0;  // caller's clock, microseconds
  friend bool operator==(const Target&, const Target&) = default;
};

// A stored row that could not be read, and why (code kDataLoss, message naming the row).
struct CorruptRecord {
  std::string name;
  Status status;
};

struct SpotListing {
  std::vector<Spot> spots;             // sorted by name; only rows that read back intact
  std::vector<CorruptRecord> corrupt;  // the others, sorted by name
};

struct TargetListing {
  std::vector<Target> targets;         // sorted by name
  std::vector<CorruptRecord> corrupt;  // sorted by name
};

// Names of spots and targets: 1..128 bytes of valid UTF-8, no control characters (U+0000..U+001F,
// U+007F), no leading or trailing space. Returns kInvalidArgument naming the problem; `what` is
// used in the message ("spot name", "target name").
Status ValidateName(const std::string& name, const char* what);

}  // namespace panoloc::storage

#endif  // PANOLOC_STORAGE_RECORDS_H_
