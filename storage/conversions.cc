#include "storage/conversions.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/sector_features.h"

namespace panoloc::storage {
namespace {

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

Status CheckVersion(uint32_t version, uint32_t current, const char* message_name) {
  if (version == 0) {
    return InvalidArgumentError(std::string(message_name) +
                                ".format_version is 0 (missing); expected 1.." +
                                std::to_string(current));
  }
  if (version > current) {
    return FailedPreconditionError(std::string(message_name) + " format version " +
                                   std::to_string(version) +
                                   " is newer than this panoloc supports (up to " +
                                   std::to_string(current) + "); upgrade panoloc to read it");
  }
  return OkStatus();
}

Status CheckFinite(double v, const std::string& field) {
  if (!std::isfinite(v)) return InvalidArgumentError(field + " is not finite (" + Num(v) + ")");
  return OkStatus();
}

// A coordinate in metres: finite and within kMaxCoordinateM of the origin.
Status CheckCoordinate(double v, const std::string& field) {
  if (Status s = CheckFinite(v, field); !s.ok()) return s;
  if (std::abs(v) > kMaxCoordinateM) {
    return InvalidArgumentError(field + " is " + Num(v) + " m; expected within +-" +
                                Num(kMaxCoordinateM) + " m of the origin");
  }
  return OkStatus();
}

// A heading in radians: finite and at most one turn either way.
Status CheckHeading(double v, const std::string& field) {
  if (Status s = CheckFinite(v, field); !s.ok()) return s;
  if (std::abs(v) > kMaxHeadingRad) {
    return InvalidArgumentError(field + " is " + Num(v) + " rad; expected within +-2 pi");
  }
  return OkStatus();
}

Status CheckCamera(int gain, int shutter, const std::string& prefix) {
  if (gain < 0 || gain > 2) {
    return InvalidArgumentError(prefix + ".gain is " + std::to_string(gain) + "; expected 0..2");
  }
  if (shutter < 0 || shutter > 2) {
    return InvalidArgumentError(prefix + ".shutter is " + std::to_string(shutter) +
                                "; expected 0..2");
  }
  return OkStatus();
}

Status CheckSpotFields(const std::string& name, double x, double y, double heading,
                       double self_confidence, const std::string& prefix) {
  if (Status s = ValidateName(name, (prefix + ".name").c_str()); !s.ok()) return s;
  if (Status s = CheckCoordinate(x, prefix + ".x_m"); !s.ok()) return s;
  if (Status s = CheckCoordinate(y, prefix + ".y_m"); !s.ok()) return s;
  if (Status s = CheckHeading(heading, prefix + ".heading_reference_rad"); !s.ok()) return s;
  if (!(self_confidence > 0.0 && self_confidence <= 1.0)) {
    return InvalidArgumentError(prefix + ".self_confidence is " + Num(self_confidence) +
                                "; expected (0, 1]");
  }
  return OkStatus();
}

// Checks the confidences, pose and views of a target; `sorted` and `views` must be sorted.
Status CheckTargetFields(const std::string& name, const std::vector<SpotConfidence>& sorted,
                         const std::optional<PlanarPose>& pose,
                         const std::vector<TargetView>& views, const std::string& prefix) {
  if (Status s = ValidateName(name, (prefix + ".name").c_str()); !s.ok()) return s;
  for (size_t i = 0; i < sorted.size(); ++i) {
    const std::string field = prefix + ".confidences[" + sorted[i].spot_name + "]";
    if (Status s = ValidateName(sorted[i].spot_name, (field + ".spot_name").c_str()); !s.ok()) {
      return s;
    }
    if (i > 0 && sorted[i - 1].spot_name == sorted[i].spot_name) {
      return InvalidArgumentError(prefix + ".confidences lists spot '" + sorted[i].spot_name +
                                  "' twice");
    }
    const double c = sorted[i].confidence;
    if (!std::isfinite(c) || c < 0.0) {
      return InvalidArgumentError(field + " is " + Num(c) + "; expected a finite value >= 0");
    }
  }
  if (pose) {
    if (Status s = CheckCoordinate(pose->x_m, prefix + ".pose.x_m"); !s.ok()) return s;
    if (Status s = CheckCoordinate(pose->y_m, prefix + ".pose.y_m"); !s.ok()) return s;
    if (Status s = CheckHeading(pose->heading_rad, prefix + ".pose.heading_rad"); !s.ok()) {
      return s;
    }
  }
  for (size_t i = 0; i < views.size(); ++i) {
    const TargetView& v = views[i];
    const std::string field = prefix + ".views[" + std::to_string(i) + "]";
    if (v.bin < 0 || v.bin >= kTargetViewBins) {
      return InvalidArgumentError(field + ".bin is " + std::to_string(v.bin) + "; expected 0.." +
                                  std::to_string(kTargetViewBins - 1));
    }
    if (i > 0 && views[i - 1].bin == v.bin) {
      return InvalidArgumentError(prefix + ".views lists bin " + std::to_string(v.bin) + " twice");
    }
    if (Status s = CheckCoordinate(v.x_m, field + ".x_m"); !s.ok()) return s;
    if (Status s = CheckCoordinate(v.y_m, field + ".y_m"); !s.ok()) return s;
    if (v.count <= 0) {
      return InvalidArgumentError(field + ".count is " + std::to_string(v.count) +
                                  "; expected > 0");
    }
  }
  return OkStatus();
}

std::vector<TargetView> SortedViews(std::vector<TargetView> v) {
  std::stable_sort(v.begin(), v.end(),
                   [](const TargetView& a, const TargetView& b) { return a.bin < b.bin; });
  return v;
}

std::vector<SpotConfidence> SortedConfidences(std::vector<SpotConfidence> c) {
  std::stable_sort(c.begin(), c.end(), [](const SpotConfidence& a, const SpotConfidence& b) {
    return a.spot_name < b.spot_name;
  });
  return c;
}

Status CheckMixtureClass(const core::ColorClass& c, const std::string& field) {
  for (int i = 0; i < 3; ++i) {
    if (Status s = CheckFinite(c.mean[i], field + ".mean[" + std::to_string(i) + "]"); !s.ok()) {
      return s;
    }
  }
  for (int i = 0; i < 9; ++i) {
    if (Status s = CheckFinite(c.covariance(i / 3, i % 3),
                               field + ".covariance[" + std::to_string(i) + "]");
        !s.ok()) {
      return s;
    }
  }
  if (!(c.weight >= 0.0 && c.weight <= 1.0)) {
    return InvalidArgumentError(field + ".weight is " + Num(c.weight) + "; expected [0, 1]");
  }
  return OkStatus();
}

// Table shape and contents, before handing it to core::ColorTable (which throws).
Status CheckTable(int64_t bits, int64_t num_classes, const uint8_t* table, size_t size,
                  const std::string& prefix) {
  if (bits < 1 || bits > 8) {
    return InvalidArgumentError(prefix + ".bits_per_channel is " + std::to_string(bits) +
                                "; expected 1..8");
  }
  if (num_classes < 1 || num_classes > 256) {
    return InvalidArgumentError(prefix + ".num_classes is " + std::to_string(num_classes) +
                                "; expected 1..256");
  }
  const size_t expected = size_t{1} << (3 * bits);
  if (size != expected) {
    return InvalidArgumentError(prefix + ".table has " + std::to_string(size) +
                                " entries; expected " + std::to_string(expected) + " for " +
                                std::to_string(bits) + " bits per channel");
  }
  for (size_t i = 0; i < size; ++i) {
    if (table[i] >= num_classes) {
      return InvalidArgumentError(prefix + ".table[" + std::to_string(i) + "] is class " +
                                  std::to_string(table[i]) + "; expected below num_classes " +
                                  std::to_string(num_classes));
    }
  }
  return OkStatus();
}

}  // namespace

// ---------------------------------------------------------------------------- PanoramaModel

proto::StoredPanoramaModel ToProto(const core::PanoramaModel& model) {
  proto::StoredPanoramaModel p;
  p.set_format_version(kPanoramaModelFormatVersion);
  p.set_num_sectors(core::kNumSectors);
  p.set_num_classes(core::kNumClasses);
  p.set_num_bins(core::kNumBins);
  const std::vector<uint16_t>& counts = model.counts();
  std::string bytes(counts.size() * 2, '\0');
  for (size_t i = 0; i < counts.size(); ++i) {
    bytes[2 * i] = static_cast<char>(counts[i] & 0xFF);
    bytes[2 * i + 1] = static_cast<char>(counts[i] >> 8);
  }
  p.set_counts(std::move(bytes));
  for (uint16_t s : model.seen()) p.add_seen(s);
  return p;
}

Status FromProto(const proto::StoredPanoramaModel& stored, core::PanoramaModel* out) {
  const std::string prefix = "StoredPanoramaModel";
  if (Status s = CheckVersion(stored.format_version(), kPanoramaModelFormatVersion, prefix.c_str());
      !s.ok()) {
    return s;
  }
  const auto check_dim = [&](uint32_t got, int want, const char* field) {
    if (got != static_cast<uint32_t>(want)) {
      return InvalidArgumentError(prefix + "." + field + " is " + std::to_string(got) +
                                  "; this panoloc only handles " + std::to_string(want));
    }
    return OkStatus();
  };
  if (Status s = check_dim(stored.num_sectors(), core::kNumSectors, "num_sectors"); !s.ok()) {
    return s;
  }
  if (Status s = check_dim(stored.num_classes(), core::kNumClasses, "num_classes"); !s.ok()) {
    return s;
  }
  if (Status s = check_dim(stored.num_bins(), core::kNumBins, "num_bins"); !s.ok()) return s;
  const std::string& bytes = stored.counts();
  if (bytes.size() != core::PanoramaModel::kNumCounts * 2) {
    return InvalidArgumentError(prefix + ".counts has " + std::to_string(bytes.size()) +
                                " bytes; expected " +
                                std::to_string(core::PanoramaModel::kNumCounts * 2) +
                                " (80 x 100 x 5 little-endian uint16)");
  }
  if (stored.seen_size() != core::kNumSectors) {
    return InvalidArgumentError(prefix + ".seen has " + std::to_string(stored.seen_size()) +
                                " entries; expected " + std::to_string(core::kNumSectors));
  }
  std::array<uint16_t, core::kNumSectors> seen{};
  for (int i = 0; i < core::kNumSectors; ++i) {
    const uint32_t v = stored.seen(i);
    if (v > 0xFFFF) {
      return InvalidArgumentError(prefix + ".seen[" + std::to_string(i) + "] is " +
                                  std::to_string(v) + "; expected 0..65535");
    }
    seen[i] = static_cast<uint16_t>(v);
  }
  std::vector<uint16_t> counts(core::PanoramaModel::kNumCounts);
  for (size_t i = 0; i < counts.size(); ++i) {
    counts[i] = static_cast<uint16_t>(static_cast<unsigned char>(bytes[2 * i]) |
                                      (static_cast<unsigned char>(bytes[2 * i + 1]) << 8));
  }
  try {
    *out = core::PanoramaModel::FromCounts(std::move(counts), seen);
  } catch (const std::exception& e) {
    return InvalidArgumentError(prefix + ": " + e.what());
  }
  return OkStatus();
}

// ---------------------------------------------------------------------------- CameraSetting

proto::CameraSetting ToProto(const CameraSetting& setting) {
  proto::CameraSetting p;
  p.set_gain(static_cast<uint32_t>(setting.gain));
  p.set_shutter(static_cast<uint32_t>(setting.shutter));
  return p;
}

Status FromProto(const proto::CameraSetting& stored, CameraSetting* out) {
  if (stored.gain() > 2) {
    return InvalidArgumentError("CameraSetting.gain is " + std::to_string(stored.gain()) +
                                "; expected 0..2");
  }
  if (stored.shutter() > 2) {
    return InvalidArgumentError("CameraSetting.shutter is " + std::to_string(stored.shutter()) +
                                "; expected 0..2");
  }
  out->gain = static_cast<int>(stored.gain());
  out->shutter = static_cast<int>(stored.shutter());
  return OkStatus();
}

// ---------------------------------------------------------------------------- Calibration

Status Validate(const Calibration& c) {
  const std::string prefix = "Calibration";
  if (c.table.empty()) return InvalidArgumentError(prefix + ".table is empty (not calibrated)");
  if (Status s = CheckTable(c.table.bits_per_channel(), c.table.num_classes(),
                            c.table.table().data(), c.table.table().size(), prefix + ".table");
      !s.ok()) {
    return s;
  }
  const size_t n = c.mixture.classes.size();
  if (n != 0 && n != static_cast<size_t>(c.table.num_classes())) {
    return InvalidArgumentError(prefix + ".mixture has " + std::to_string(n) +
                                " classes; expected 0 or the table's " +
                                std::to_string(c.table.num_classes()));
  }
  for (size_t i = 0; i < n; ++i) {
    if (Status s = CheckMixtureClass(c.mixture.classes[i],
                                     prefix + ".mixture.classes[" + std::to_string(i) + "]");
        !s.ok()) {
      return s;
    }
  }
  if (Status s =
          CheckFinite(c.mixture.mean_log_likelihood, prefix + ".mixture.mean_log_likelihood");
      !s.ok()) {
    return s;
  }
  if (c.mixture.iterations < 0) {
    return InvalidArgumentError(prefix + ".mixture.iterations is negative");
  }
  return CheckCamera(c.camera.gain, c.camera.shutter, prefix + ".camera");
}

proto::StoredColorTable ToProto(const Calibration& c) {
  proto::StoredColorTable p;
  p.set_format_version(kColorTableFormatVersion);
  p.set_bits_per_channel(static_cast<uint32_t>(c.table.bits_per_channel()));
  p.set_num_classes(static_cast<uint32_t>(c.table.num_classes()));
  p.set_table(std::string(c.table.table().begin(), c.table.table().end()));
  for (const core::ColorClass& k : c.mixture.classes) {
    proto::StoredColorClass* pk = p.add_classes();
    for (int i = 0; i < 3; ++i) pk->add_mean(k.mean[i]);
    for (int i = 0; i < 9; ++i) pk->add_covariance(k.covariance(i / 3, i % 3));
    pk->set_weight(k.weight);
  }
  p.set_mean_log_likelihood(c.mixture.mean_log_likelihood);
  p.set_em_iterations(static_cast<uint32_t>(std::max(0, c.mixture.iterations)));
  *p.mutable_camera() = ToProto(c.camera);
  p.set_created_time_us(c.created_time_us);
  if (c.illumination != core::IlluminationOptions::Mode::kOff) {
    p.set_illumination(core::IlluminationModeName(c.illumination));
  }
  return p;
}

Status FromProto(const proto::StoredColorTable& stored, Calibration* out) {
  const std::string prefix = "StoredColorTable";
  if (Status s = CheckVersion(stored.format_version(), kColorTableFormatVersion, prefix.c_str());
      !s.ok()) {
    return s;
  }
  const std::string& table = stored.table();
  if (Status s = CheckTable(stored.bits_per_channel(), stored.num_classes(),
                            reinterpret_cast<const uint8_t*>(table.data()), table.size(), prefix);
      !s.ok()) {
    return s;
  }
  const int num_classes = static_cast<int>(stored.num_classes());
  if (stored.classes_size() != 0 && stored.classes_size() != num_classes) {
    return InvalidArgumentError(prefix + ".classes has " + std::to_string(stored.classes_size()) +
                                " entries; expected 0 or num_classes " +
                                std::to_string(num_classes));
  }
  core::GaussianMixture mixture;
  for (int i = 0; i < stored.classes_size(); ++i) {
    const proto::StoredColorClass& pk = stored.classes(i);
    const std::string field = prefix + ".classes[" + std::to_string(i) + "]";
    if (pk.mean_size() != 3) {
      return InvalidArgumentError(field + ".mean has " + std::to_string(pk.mean_size()) +
                                  " values; expected 3 (Y, Cb, Cr)");
    }
    if (pk.covariance_size() != 9) {
      return InvalidArgumentError(field + ".covariance has " +
                                  std::to_string(pk.covariance_size()) +
                                  " values; expected 9 (row-major 3 x 3)");
    }
    core::ColorClass k;
    for (int j = 0; j < 3; ++j) k.mean[j] = pk.mean(j);
    for (int j = 0; j < 9; ++j) k.covariance(j / 3, j % 3) = pk.covariance(j);
    k.weight = pk.weight();
    if (Status s = CheckMixtureClass(k, field); !s.ok()) return s;
    mixture.classes.push_back(k);
  }
  if (Status s = CheckFinite(stored.mean_log_likelihood(), prefix + ".mean_log_likelihood");
      !s.ok()) {
    return s;
  }
  if (stored.em_iterations() > 1000000000u) {
    return InvalidArgumentError(prefix + ".em_iterations is " +
                                std::to_string(stored.em_iterations()) + "; implausibly large");
  }
  mixture.mean_log_likelihood = stored.mean_log_likelihood();
  mixture.iterations = static_cast<int>(stored.em_iterations());
  CameraSetting camera;
  if (Status s = FromProto(stored.camera(), &camera); !s.ok()) {
    return InvalidArgumentError(prefix + ".camera: " + s.message);
  }
  try {
    out->table = core::ColorTable(static_cast<int>(stored.bits_per_channel()), num_classes,
                                  std::vector<uint8_t>(table.begin(), table.end()));
  } catch (const std::exception& e) {
    return InvalidArgumentError(prefix + ".table: " + e.what());
  }
  auto illumination = core::IlluminationOptions::Mode::kOff;
  if (!stored.illumination().empty()) {
    const auto mode = core::ParseIlluminationMode(stored.illumination());
    if (!mode) {
      return InvalidArgumentError(prefix + ".illumination is '" + stored.illumination() +
                                  "'; expected off, frame or running");
    }
    illumination = *mode;
  }
  out->mixture = std::move(mixture);
  out->camera = camera;
  out->created_time_us = stored.created_time_us();
  out->illumination = illumination;
  return OkStatus();
}

// ---------------------------------------------------------------------------- Spot

Status Validate(const Spot& spot) {
  return CheckSpotFields(spot.name, spot.learned.position.x(), spot.learned.position.y(),
                         spot.heading_reference_rad, spot.learned.self_confidence, "Spot");
}

proto::StoredSpot ToProto(const Spot& spot) {
  proto::StoredSpot p;
  p.set_format_version(kSpotFormatVersion);
  p.set_name(spot.name);
  p.set_x_m(spot.learned.position.x());
  p.set_y_m(spot.learned.position.y());
  p.set_heading_reference_rad(spot.heading_reference_rad);
  p.set_self_confidence(spot.learned.self_confidence);
  p.set_created_time_us(spot.created_time_us);
  *p.mutable_model() = ToProto(spot.model);
  return p;
}

Status FromProto(const proto::StoredSpot& stored, Spot* out) {
  const std::string prefix = "StoredSpot";
  if (Status s = CheckVersion(stored.format_version(), kSpotFormatVersion, prefix.c_str());
      !s.ok()) {
    return s;
  }
  if (Status s = CheckSpotFields(stored.name(), stored.x_m(), stored.y_m(),
                                 stored.heading_reference_rad(), stored.self_confidence(), prefix);
      !s.ok()) {
    return s;
  }
  if (!stored.has_model()) return InvalidArgumentError(prefix + ".model is missing");
  if (Status s = FromProto(stored.model(), &out->model); !s.ok()) {
    return {s.code, prefix + ".model: " + s.message};
  }
  out->name = stored.name();
  out->learned.position = Eigen::Vector2d(stored.x_m(), stored.y_m());
  out->learned.self_confidence = stored.self_confidence();
  out->heading_reference_rad = stored.heading_reference_rad();
  out->created_time_us = stored.created_time_us();
  return OkStatus();
}

// ---------------------------------------------------------------------------- Target

Status Validate(const Target& target) {
  return CheckTargetFields(target.name, SortedConfidences(target.confidences), target.pose,
                           SortedViews(target.views), "Target");
}

proto::StoredTarget ToProto(const Target& target) {
  proto::StoredTarget p;
  p.set_format_version(kTargetFormatVersion);
  p.set_name(target.name);
  for (const SpotConfidence& c : SortedConfidences(target.confidences)) {
    proto::StoredTarget::SpotConfidence* pc = p.add_confidences();
    pc->set_spot_name(c.spot_name);
    pc->set_confidence(c.confidence);
  }
  if (target.pose) {
    proto::StoredTarget::Pose* pose = p.mutable_pose();
    pose->set_x_m(target.pose->x_m);
    pose->set_y_m(target.pose->y_m);
    pose->set_heading_rad(target.pose->heading_rad);
  }
  for (const TargetView& v : SortedViews(target.views)) {
    proto::StoredTarget::View* pv = p.add_views();
    pv->set_bin(static_cast<uint32_t>(v.bin));
    pv->set_x_m(v.x_m);
    pv->set_y_m(v.y_m);
    pv->set_count(static_cast<uint32_t>(v.count));
  }
  p.set_created_time_us(target.created_time_us);
  return p;
}

Status FromProto(const proto::StoredTarget& stored, Target* out) {
  const std::string prefix = "StoredTarget";
  if (Status s = CheckVersion(stored.format_version(), kTargetFormatVersion, prefix.c_str());
      !s.ok()) {
    return s;
  }
  std::vector<SpotConfidence> confidences;
  confidences.reserve(stored.confidences_size());
  for (const auto& pc : stored.confidences()) {
    confidences.push_back({pc.spot_name(), pc.confidence()});
  }
  confidences = SortedConfidences(std::move(confidences));
  std::optional<PlanarPose> pose;
  if (stored.has_pose()) {
    pose = PlanarPose{stored.pose().x_m(), stored.pose().y_m(), stored.pose().heading_rad()};
  }
  std::vector<TargetView> views;
  views.reserve(stored.views_size());
  for (int i = 0; i < stored.views_size(); ++i) {
    const auto& pv = stored.views(i);
    // Checked before narrowing to int; CheckTargetFields checks the rest.
    const std::string field = prefix + ".views[" + std::to_string(i) + "]";
    if (pv.bin() >= static_cast<uint32_t>(kTargetViewBins)) {
      return InvalidArgumentError(field + ".bin is " + std::to_string(pv.bin()) + "; expected 0.." +
                                  std::to_string(kTargetViewBins - 1));
    }
    if (pv.count() > static_cast<uint32_t>(std::numeric_limits<int>::max())) {
      return InvalidArgumentError(field + ".count is " + std::to_string(pv.count()) +
                                  "; too large");
    }
    views.push_back({static_cast<int>(pv.bin()), pv.x_m(), pv.y_m(), static_cast<int>(pv.count())});
  }
  views = SortedViews(std::move(views));
  if (Status s = CheckTargetFields(stored.name(), confidences, pose, views, prefix); !s.ok()) {
    return s;
  }
  out->name = stored.name();
  out->confidences = std::move(confidences);
  out->pose = pose;
  out->views = std::move(views);
  out->created_time_us = stored.created_time_us();
  return OkStatus();
}

}  // namespace panoloc::storage
