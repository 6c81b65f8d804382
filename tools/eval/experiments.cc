#include "tools/eval/experiments.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>
#include <stdexcept>

#include "core/alignment.h"
#include "core/appearance_model.h"
#include "core/axial_parallax.h"
#include "core/bearing_refinement.h"
#include "core/bearing_uncertainty.h"
#include "core/heading_filter.h"
#include "core/mcl.h"
#include "core/spot_depth.h"
#include "core/view_target.h"
#include "sim/image_io.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"

namespace panoloc::eval {
namespace {

using nlohmann::json;
constexpr double kDeg = std::numbers::pi / 180.0;

using core::WrapRad;  // (-pi, pi]

// return, method "best": the MCL position counts as recovered once it is within this distance of
// the truth and stays there for kRecoveredHoldFrames frames (1 s), or until the trial ends.
constexpr double kRecoveredWithinM = 0.30;
constexpr int kRecoveredHoldFrames = 30;
// ... and the robot walks only while the particles' position variance (m^2, x plus y) is below
// this; otherwise it turns in place and looks around (kBestLookTurnDegS).
constexpr double kWalkMaxPositionVar = 0.3 * 0.3;
// return: after a kidnapping both methods look around (the head sweeps) for this many frames
// before they walk.
constexpr int kStartLookFrames = 60;
// return, best: while it looks (those frames, and whenever the particles disagree) the body
// turns in place at this rate, so that the camera sees the whole panorama rather than the head
// sweep's 240 degrees: a narrow view fits wrong poses as well as the true one. 12 kidnappings
// of seed 1: 10 held within 0.3 m within 10 s and 12 arrived, largest final distance 0.17 m,
// against 7, 10 and 1.26 m standing (30 deg/s: 7, 12, 0.13 m; 90: 8, 12, 0.16 m).
constexpr double kBestLookTurnDegS = 45.0;
// return, best: the GotoController's arrival radius (the paper's method keeps core's 0.12 m).
constexpr double kBestArrivalRadiusM = 0.06;
// Method "best" starts its filter over after a walk without progress, or after standing unsure
// (position variance above kWalkMaxPositionVar) for kMaxUnsureFrames frames, if this much of the
// trial's time is left.
constexpr double kRestartMinLeftS = 10.0;
constexpr int kMaxUnsureFrames = 300;
// Method "best" imprints the target over a full body turn at this rate.
constexpr double kImprintTurnRateDegS = 20.0;
// Method "best", final approach: core::FinalApproachOptions' defaults, as the daemon's.

std::shared_ptr<const sim::World> LoadWorld(const std::string& name_or_path,
                                            const std::string& fallback) {
  const std::string name = name_or_path.empty() ? fallback : name_or_path;
  if (name.find('/') != std::string::npos || name.find(".textproto") != std::string::npos) {
    return sim::LoadWorldFile(name);
  }
  return sim::BuiltinWorld(name);
}

Eigen::Vector2d RoomCentre(const sim::World& w) { return 0.5 * (w.min_corner() + w.max_corner()); }

sim::Pose2 SpotPose(const sim::World& w) {
  for (const char* n : {"spot", "centre", "center", "start"}) {
    if (auto p = w.FindPose(n)) return {p->x_m, p->y_m, p->heading_rad};
  }
  const Eigen::Vector2d c = RoomCentre(w);
  return {c.x(), c.y(), 0.0};
}

// One orientation estimate from one spot's model, by one method.
struct Estimate {
  bool valid = false;
  double heading_deg = 0.0;  // in the spot's frame
  double snr = 0.0;
  double confidence = 0.0;
  double sigma_deg = -1.0;        // the method's own uncertainty (best); < 0: none
  double frame_sigma_deg = -1.0;  // best: the last frame's refined-bearing sigma
  // The last frame's own uncertainty (core::MeasureBearingUncertainty), both methods.
  core::BearingUncertainty frame;
};

class OrientationMethod {
 public:
  virtual ~OrientationMethod() = default;
  virtual Estimate Update(const core::FrameFeatures& features, double odom_heading_rad) = 0;
};

// The paper: every frame aligned on its own against the spot (sections 2.1-2.2).
class PaperOrientation : public OrientationMethod {
 public:
  explicit PaperOrientation(const core::PanoramaModel& model)
      : localizer_(
            core::LocalizerOptions{},
            {{"spot", Eigen::Vector2d::Zero(), 1.0,
              std::make_shared<core::MatchModel>(model, core::AlignmentOptions{}), nullptr}}) {}
  Estimate Update(const core::FrameFeatures& features, double odom_heading_rad) override {
    const core::LocalizationResult r = localizer_.Update(features, odom_heading_rad);
    Estimate e;
    if (r.matches.empty() || !r.matches[0].valid) return e;
    e.valid = true;
    e.heading_deg = r.matches[0].heading_deg;
    e.snr = r.matches[0].snr;
    e.confidence = r.matches[0].confidence;
    e.frame = r.matches[0].uncertainty;
    return e;
  }

 private:
  core::Localizer localizer_;
};

// Beyond the paper: every frame's whole alignment cost curve is a likelihood over the heading
// (BearingModes, with RefineBearing's sub-sector peaks and per-frame widths) fused by a
// histogram filter predicted with the odometry's heading changes. The belief survives a bad
// frame and the two peaks of a symmetric room. A kidnapping the odometry did not see shows as a
// frame that the belief explains worse than a uniform belief would: then the filter starts over.
// With axial_window > 0 the heading is the fit over the last frames' refined bearings
// with the parallax of a step along the body's axis removed (core::AxialParallaxFit), and the
// filter fuses each frame's curve shifted by that parallax; the filter's estimate stands in
// while the fit has too few frames.
class BestOrientation : public OrientationMethod {
 public:
  BestOrientation(const core::PanoramaModel& model, int axial_window)
      : model_(model, core::AlignmentOptions{}), filter_(FilterOptions()) {
    if (axial_window > 0) {
      core::AxialParallaxOptions o;
      o.window_frames = axial_window;
      o.min_frames = std::min(o.min_frames, axial_window);
      axial_.emplace(o);
    }
  }

  static core::HeadingFilterOptions FilterOptions() {
    core::HeadingFilterOptions o;
    return o;
  }

  Estimate Update(const core::FrameFeatures& features, double odom_heading_rad) override {
    if (last_odom_) filter_.Predict(core::WrapRad(odom_heading_rad - *last_odom_));
    last_odom_ = odom_heading_rad;
    const core::AlignmentResult a =
        core::Align(features, model_, core::AlignmentOptions{}, /*keep_matrix=*/false);
    if (!a.valid) return last_;
    const core::RefinedBearing rb = core::RefineBearing(a, filter_.options().bearing);
    // The frame's parallax by the fit so far (the last frame's b: the slope does not depend on
    // the odometry heading the fit is referred to), removed from its curve: the filter's
    // odometry heading for this frame is shifted by it.
    const double view_az = core::ViewAzimuth(a.observed_sectors);
    const double corrected_odom = odom_heading_rad - axial_slope_rad_ * std::sin(view_az);
    if (updates_ > 0 &&
        filter_.PredictiveRatio(a.offset_log_likelihood, corrected_odom,
                                filter_.options().bearing.temperature, a.snr) < kKidnapRatio) {
      // The fit's window is left alone: it is short, and in the child's room most restarts
      // are false alarms of a belief made too sharp by biased frames (clearing the window on
      // them made translation's first positions 1.5-5 degrees worse).
      filter_.Reset();
      ++resets_;
    }
    if (filter_.Update(a.offset_log_likelihood, corrected_odom,
                       filter_.options().bearing.temperature, std::nullopt, a.snr)) {
      ++updates_;
    }
    const core::HeadingEstimate h = filter_.Estimate();
    last_.valid = true;
    last_.heading_deg = core::WrapDeg(h.heading_rad / kDeg);
    last_.sigma_deg = h.mode_sigma_rad / kDeg;
    if (axial_ && rb.valid) {
      axial_->Add(odom_heading_rad + rb.rotation_deg * kDeg, odom_heading_rad, view_az,
                  rb.sigma_deg * kDeg);
      if (const core::AxialParallaxEstimate e = axial_->Fit(odom_heading_rad); e.valid) {
        last_.heading_deg = core::WrapDeg(e.heading_rad / kDeg);
        last_.sigma_deg = e.sigma_rad / kDeg;
        axial_slope_rad_ = e.slope_rad;
      }
    }
    last_.snr = a.snr;
    last_.confidence = core::ConfidenceFromSnr(a.snr);
    last_.frame_sigma_deg = rb.sigma_deg;
    last_.frame = core::MeasureBearingUncertainty(a, core::BearingUncertaintyOptions{});
    return last_;
  }

 private:
  static constexpr double kKidnapRatio = 0.1;
  core::MatchModel model_;
  core::HeadingFilter filter_;
  std::optional<double> last_odom_;
  Estimate last_;
  int updates_ = 0;
  int resets_ = 0;
  std::optional<core::AxialParallaxFit> axial_;
  double axial_slope_rad_ = 0.0;  // b of the last valid fit
};

// The paper's method uses the spot as the paper learned it; "best" the drift-corrected model of
// the same scan.
std::unique_ptr<OrientationMethod> MakeOrientation(const std::string& method,
                                                   const LearnedSpot& spot, int axial_window) {
  if (method == "paper") return std::make_unique<PaperOrientation>(spot.model);
  if (method == "best") {
    return std::make_unique<BestOrientation>(spot.corrected_model, axial_window);
  }
  throw std::invalid_argument("unknown method '" + method + "'");
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double idx = p / 100.0 * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(idx));
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (idx - lo) * (v[hi] - v[lo]);
}

// Summary of the samples of one method that carry error_deg.
json SummariseErrors(const json& samples, const std::string& method) {
  std::vector<double> abs_err;
  double min_err = 0, max_err = 0;
  int invalid = 0;
  for (const json& s : samples) {
    if (s["method"] != method) continue;
    if (!s.value("valid", true)) {
      ++invalid;
      continue;
    }
    const double e = s["error_deg"];
    abs_err.push_back(std::abs(e));
    min_err = std::min(min_err, e);
    max_err = std::max(max_err, e);
  }
  json out;
  out["samples"] = abs_err.size();
  out["invalid"] = invalid;
  out["max_abs_error_deg"] =
      abs_err.empty() ? 0.0 : *std::max_element(abs_err.begin(), abs_err.end());
  out["median_abs_error_deg"] = Median(abs_err);
  out["min_error_deg"] = min_err;
  out["max_error_deg"] = max_err;
  return out;
}

// Calibrates and learns the spot where the robot stands; reports progress.
struct Setup {
  std::unique_ptr<Runner> runner;
  LearnedSpot spot;
  double spot_frame_heading = 0.0;  // world heading of the spot frame's x axis
};

Setup CalibrateAndLearn(std::shared_ptr<const sim::World> world, const ExperimentConfig& config,
                        sim::Pose2 pose, const ProgressFn& progress) {
  Setup s;
  RunnerOptions ro = config.runner;
  ro.robot.seed = config.seed;
  s.runner = std::make_unique<Runner>(world, ro, pose);
  const core::CalibrationResult cal = s.runner->Calibrate();
  if (progress) {
    progress("calibrated: camera setting " + std::to_string(cal.camera_setting) + ", " +
             std::to_string(cal.samples) + " pixels, EM " + std::to_string(cal.mixture.iterations) +
             " iterations");
  }
  s.spot_frame_heading = s.runner->OdometryFrameHeading();
  s.spot = s.runner->LearnSpot();
  if (progress) {
    std::ostringstream m;
    m << "learned spot at (" << pose.x << ", " << pose.y << "): " << s.spot.frames << " frames, "
      << s.spot.seconds << " s simulated" << (s.spot.complete ? "" : " (incomplete)")
      << "; odometry heading error estimated " << s.spot.odometry_error_rad / kDeg << " +- "
      << s.spot.odometry_error_sigma_rad / kDeg << " deg from " << s.spot.corrections
      << " frames (truth, for scoring only: "
      << core::WrapDeg((s.spot_frame_heading - s.runner->OdometryFrameHeading()) / kDeg) << ")";
    progress(m.str());
  }
  return s;
}

// Puts the robot at `pose` (a kidnapping: odometry is not told), lets the head settle, looks
// around (the head pans to +limit, to -limit and back to the front; skipped when `look_around`
// is 0) and holds the head to the front for `frames` frames. Every frame after the settling goes
// to every method; each method's estimate after the last frame is returned. The paper's method
// aligns each frame on its own, so its estimate is that of the last, front-facing frame, as in
// the paper's experiments.
std::vector<Estimate> Observe(Runner& runner, sim::Pose2 pose,
                              std::vector<std::unique_ptr<OrientationMethod>>& methods, int frames,
                              double look_around_deg) {
  runner.robot().Teleport(pose);
  runner.Hold(0.0, 0.0, 3);
  std::vector<Estimate> out(methods.size());
  auto feed = [&] {
    const sim::SimFrame& f = runner.Step();
    const core::FrameFeatures feats = runner.Features(f);
    for (size_t m = 0; m < methods.size(); ++m)
      out[m] = methods[m]->Update(feats, f.odometry.heading);
  };
  if (look_around_deg > 0) {
    for (const double target : {look_around_deg, -look_around_deg, 0.0}) {
      runner.robot().SetHeadTarget(target * kDeg, 0.0, 0.0);
      for (int i = 0; i < 60; ++i) {
        feed();
        if (std::abs(runner.last().joints.head_pan - target * kDeg) < 0.5 * kDeg) break;
      }
    }
  }
  for (int i = 0; i < frames; ++i) feed();
  return out;
}

json Header(const std::string& experiment, const sim::World& world, const ExperimentConfig& c) {
  json j;
  j["experiment"] = experiment;
  j["world"] = world.name;
  j["seed"] = c.seed;
  j["methods"] = c.methods;
  if (experiment != "return") j["axial_window_frames"] = c.axial_window_frames;
  j["schema_version"] = 1;
  return j;
}

std::vector<std::unique_ptr<OrientationMethod>> MakeAll(const ExperimentConfig& c,
                                                        const LearnedSpot& spot) {
  std::vector<std::unique_ptr<OrientationMethod>> methods;
  for (const auto& m : c.methods) {
    methods.push_back(MakeOrientation(m, spot, c.axial_window_frames));
  }
  return methods;
}

// Heading samples along a list of poses, shared by translation, grid and panoset.
json HeadingSample(const std::string& method, const Estimate& e, double truth_deg) {
  json s;
  s["method"] = method;
  s["valid"] = e.valid;
  s["true_deg"] = truth_deg;
  s["estimated_deg"] = e.heading_deg;
  s["error_deg"] = e.valid ? core::WrapDeg(e.heading_deg - truth_deg) : 0.0;
  s["snr"] = e.snr;
  s["confidence"] = e.confidence;
  if (e.sigma_deg >= 0) s["sigma_deg"] = e.sigma_deg;
  if (e.frame_sigma_deg >= 0) s["frame_sigma_deg"] = e.frame_sigma_deg;
  if (e.frame.valid) {
    s["frame_spread_sigma_deg"] = e.frame.sigma_deg;
    s["alternative_weight"] = e.frame.alternative_weight;
    s["ambiguous"] = e.frame.ambiguous;
    s["likely_flip"] = e.frame.likely_flip;
  }
  return s;
}

}  // namespace

const std::vector<std::string>& KnownMethods() {
  static const std::vector<std::string> known = {"paper", "best"};
  return known;
}

void CheckMethods(const std::vector<std::string>& methods) {
  if (methods.empty()) throw std::invalid_argument("no method given");
  for (const auto& m : methods) {
    if (std::find(KnownMethods().begin(), KnownMethods().end(), m) == KnownMethods().end()) {
      std::string known;
      for (const auto& k : KnownMethods()) known += (known.empty() ? "" : ", ") + k;
      throw std::invalid_argument("unknown method '" + m + "' (known: " + known + ")");
    }
  }
}

json RunRotation(const ExperimentConfig& config, const ProgressFn& progress) {
  CheckMethods(config.methods);
  auto world = LoadWorld(config.world, "living_room");
  const sim::Pose2 spot = SpotPose(*world);
  Setup s = CalibrateAndLearn(world, config, spot, progress);
  auto methods = MakeAll(config, s.spot);
  json out = Header("rotation", *world, config);
  out["samples"] = json::array();
  const double base = s.runner->robot().true_pose().heading;
  const double step = config.quick ? 15.0 : 5.0;
  for (double a = 0; a <= 90.0 + 1e-9; a += step) {
    const sim::Pose2 pose{spot.x, spot.y, WrapRad(base + a * kDeg)};
    const auto est = Observe(*s.runner, pose, methods, 5, config.look_around_deg);
    const double truth = core::WrapDeg((pose.heading - s.spot_frame_heading) / kDeg);
    for (size_t m = 0; m < methods.size(); ++m) {
      json j = HeadingSample(config.methods[m], est[m], truth);
      j["rotation_deg"] = a;
      out["samples"].push_back(j);
    }
    if (progress) progress("rotation " + std::to_string(static_cast<int>(a)) + " deg done");
  }
  for (const auto& m : config.methods) out["summary"][m] = SummariseErrors(out["samples"], m);
  out["paper"] = {{"max_abs_error_deg", 4.5}};
  if (world->name == "living_room") out["goals"] = {{"max_abs_error_deg", 1.5}};  // best's target
  return out;
}

json RunTranslation(const ExperimentConfig& config, const ProgressFn& progress) {
  CheckMethods(config.methods);
  auto world = LoadWorld(config.world, "childs_room");
  const sim::Pose2 spot = SpotPose(*world);
  // The line: the world's line_start -> line_end poses when it has them (the paper's lines),
  // otherwise along x through the spot, offset sideways by --offset; --length overrides.
  Eigen::Vector2d a(spot.x - 0.75, spot.y + config.offset_m),
      b(spot.x + 0.75, spot.y + config.offset_m);
  double heading = spot.heading;
  const auto ls = world->FindPose("line_start");
  const auto le = world->FindPose("line_end");
  if (ls && le) {
    a = {ls->x_m, ls->y_m};
    b = {le->x_m, le->y_m};
    heading = ls->heading_rad;
  }
  if (config.length_m > 0) {
    const Eigen::Vector2d mid = 0.5 * (a + b), dir = (b - a).normalized();
    a = mid - 0.5 * config.length_m * dir;
    b = mid + 0.5 * config.length_m * dir;
  }
  const double length = (b - a).norm();
  const Eigen::Vector2d dir = (b - a) / length;
  Setup s = CalibrateAndLearn(world, config, spot, progress);
  auto methods = MakeAll(config, s.spot);
  json out = Header("translation", *world, config);
  out["config"] = {{"line_start", {a.x(), a.y()}},
                   {"line_end", {b.x(), b.y()}},
                   {"length_m", length},
                   {"heading_deg", heading / kDeg},
                   {"step_m", config.step_m}};
  out["samples"] = json::array();
  const Eigen::Vector2d spot_xy(spot.x, spot.y);
  const double spot_along = (spot_xy - a).dot(dir);
  const double step = config.quick ? std::max(config.step_m, length / 6) : config.step_m;
  int skipped = 0;
  for (double t = 0; t <= length + 1e-9; t += step) {
    const Eigen::Vector2d p = a + t * dir;
    const sim::Pose2 pose{p.x(), p.y(), heading};
    if (world->Collides(p, 0.15, 0.3)) {
      ++skipped;
      continue;
    }
    const auto est = Observe(*s.runner, pose, methods, 5, config.look_around_deg);
    const double truth = core::WrapDeg((pose.heading - s.spot_frame_heading) / kDeg);
    for (size_t m = 0; m < methods.size(); ++m) {
      json j = HeadingSample(config.methods[m], est[m], truth);
      j["position_m"] = t - spot_along;
      j["x_m"] = pose.x;
      j["y_m"] = pose.y;
      j["distance_m"] = (p - spot_xy).norm();
      out["samples"].push_back(j);
    }
  }
  if (progress) progress("translation: " + std::to_string(skipped) + " positions blocked");
  out["skipped_positions"] = skipped;
  for (const auto& m : config.methods) out["summary"][m] = SummariseErrors(out["samples"], m);
  out["paper"] = world->name == "office"
                     ? json{{"note", "error stays low 4 m away: repeating desks"}}
                     : json{{"max_error_deg", 12.1}, {"min_error_deg", -8.6}};
  if (world->name == "childs_room") out["goals"] = {{"max_abs_error_deg", 6.0}};  // best's target
  return out;
}

json RunGrid(const ExperimentConfig& config, const ProgressFn& progress) {
  CheckMethods(config.methods);
  auto world = LoadWorld(config.world, "robocup_field");
  const sim::Pose2 spot = SpotPose(*world);
  Setup s = CalibrateAndLearn(world, config, spot, progress);
  auto methods = MakeAll(config, s.spot);
  json out = Header("grid", *world, config);
  const int nx = config.quick ? 5 : 11, ny = config.quick ? 3 : 9;
  out["config"] = {{"nx", nx}, {"ny", ny}, {"step_m", config.grid_step_m}};
  out["samples"] = json::array();
  std::mt19937 rng(config.seed * 7919u + 1);
  int skipped = 0;
  for (int iy = 0; iy < ny; ++iy) {
    for (int ix = 0; ix < nx; ++ix) {
      const double x = spot.x + (ix - (nx - 1) / 2.0) * config.grid_step_m;
      const double y = spot.y + (iy - (ny - 1) / 2.0) * config.grid_step_m;
      const double heading = WrapRad((rng() / 4294967296.0) * 2 * std::numbers::pi);
      if (world->Collides({x, y}, 0.15, 0.3)) {
        ++skipped;
        continue;
      }
      const auto est = Observe(*s.runner, {x, y, heading}, methods, 5, config.look_around_deg);
      const double truth = core::WrapDeg((heading - s.spot_frame_heading) / kDeg);
      for (size_t m = 0; m < methods.size(); ++m) {
        json j = HeadingSample(config.methods[m], est[m], truth);
        j["x_m"] = x;
        j["y_m"] = y;
        j["distance_m"] = std::hypot(x - spot.x, y - spot.y);
        out["samples"].push_back(j);
      }
    }
    if (progress) progress("grid row " + std::to_string(iy + 1) + "/" + std::to_string(ny));
  }
  out["skipped_positions"] = skipped;
  for (const auto& m : config.methods) {
    json sum = SummariseErrors(out["samples"], m);
    // Least-squares fit |error| = a + b d + c d^2 and SNR = a + b d + c d^2.
    std::vector<double> d, e, snr;
    for (const json& smp : out["samples"]) {
      if (smp["method"] != m || !smp["valid"]) continue;
      d.push_back(smp["distance_m"]);
      e.push_back(std::abs(smp["error_deg"].get<double>()));
      snr.push_back(smp["snr"]);
    }
    if (d.size() >= 3) {
      Eigen::MatrixXd a(d.size(), 3);
      Eigen::VectorXd be(d.size()), bs(d.size());
      for (size_t i = 0; i < d.size(); ++i) {
        a.row(i) << 1.0, d[i], d[i] * d[i];
        be[i] = e[i];
        bs[i] = snr[i];
      }
      const Eigen::Vector3d ce = a.colPivHouseholderQr().solve(be);
      const Eigen::Vector3d cs = a.colPivHouseholderQr().solve(bs);
      sum["fit_abs_error_deg"] = {ce[0], ce[1], ce[2]};
      sum["fit_snr"] = {cs[0], cs[1], cs[2]};
    }
    out["summary"][m] = sum;
  }
  out["paper"] = {{"note", "error grows roughly as a second-order polynomial of distance"}};
  return out;
}

namespace {

// One spot's appearance samples from a calibration walk (method "best").
struct SpotCalibration {
  std::vector<core::AppearanceSample> samples;
};

// The match quality "best" models against distance: the mean per-sector correlation along the
// best path, in (0.001, 1]. On robocup_field it separates 0..0.5 m from the spot (about 0.96)
// from farther (about 0.90) better than the confidence 1 - 1/SNR, which hardly changes with
// distance there.
double MatchQuality(const core::AlignmentResult& a) {
  return a.observed_sectors.empty() ? 0.0 : a.path_correlation / a.observed_sectors.size();
}

// One frame's measurements against every spot, and the storage they point into.
struct SpotMeasurements {
  std::vector<core::AlignmentResult> alignments;  // per spot
  // Per spot, with depths: the frame's correlation matrices at each of core::kParallaxScales.
  std::vector<std::vector<Eigen::MatrixXf>> scaled;
  std::vector<core::MclMeasurement> z;  // one per valid alignment
};

// Aligns a frame against every spot; fills out->z. With depths the measurements are parallax
// measurements; with `scale_features` too they read each sector at the scale of its view
// (core::MclMeasurement::scaled_correlation), binned with its edges.
void MeasureSpots(const core::FrameFeatures& feats, double odom_heading,
                  const std::vector<std::shared_ptr<core::MatchModel>>& models,
                  const std::vector<Eigen::Vector2d>& positions, const std::vector<double>& frames,
                  const std::vector<core::AppearanceModel>* appearance,
                  const std::vector<core::SectorDepths>* depths,
                  const core::SectorFeatureOptions* scale_features,
                  const Eigen::Vector2d& camera_in_body, SpotMeasurements* out) {
  std::vector<core::AlignmentResult>* alignments = &out->alignments;
  alignments->resize(models.size());
  out->z.clear();
  for (size_t j = 0; j < models.size(); ++j) {
    (*alignments)[j] = core::Align(feats, *models[j], core::AlignmentOptions{}, depths != nullptr);
  }
  out->scaled.assign(models.size(), {});
  if (depths && scale_features) {
    const std::vector<core::SectorSignature> sigs =
        core::RescaledSignatures(feats, core::kParallaxScales, *scale_features);
    for (size_t j = 0; j < models.size(); ++j) {
      out->scaled[j] = core::ScaledCorrelations(sigs, core::kParallaxScales.size(), *models[j]);
    }
  }
  for (size_t j = 0; j < models.size(); ++j) {
    const core::AlignmentResult& a = (*alignments)[j];
    if (!a.valid) continue;
    core::MclMeasurement z;
    z.spot_position = positions[j];
    z.spot_frame_rad = frames[j];
    z.offset_log_likelihood = a.offset_log_likelihood;
    z.snr = a.snr;
    z.odom_heading_rad = odom_heading;
    z.confidence = MatchQuality(a);
    z.appearance = appearance ? &(*appearance)[j] : nullptr;
    if (depths) {
      z.sector_correlation = &a.matrix;
      z.observed_sectors = a.observed_sectors;
      z.depths = &(*depths)[j];
      z.scaled_correlation = out->scaled[j];
      z.camera_in_body = camera_in_body;
    }
    out->z.push_back(z);
  }
}

// Where the frame's camera was in the body frame (x forward, y left), from its joints and the
// fake robot's geometry, as core's parallax measurement takes it.
Eigen::Vector2d CameraInBody(const Runner& runner, const sim::SimFrame& f) {
  const sim::RobotGeometry& g = runner.options().robot.geometry;
  core::HeadGeometry head;
  head.neck_pivot = g.neck_pivot;
  head.neck_length_m = g.neck_length_m;
  head.camera_in_head = g.camera_in_head;
  return core::CameraPositionInBody(head, f.joints).head<2>();
}

Eigen::Vector3d OdomPose(const sim::SimFrame& f) {
  return {f.odometry.x, f.odometry.y, f.odometry.heading};
}

struct ReturnSetup {
  std::vector<std::shared_ptr<core::MatchModel>> models;
  std::vector<core::PanoramaModel> corrected;  // the spots' drift-corrected models
  // Orientation of each model's frame in the map frame: 0 for the spots (all corrected models
  // share the first scan's odometry frame); the target snapshot's from the MCL heading.
  std::vector<double> frames;
  std::vector<core::AppearanceModel> appearance;
  json appearance_json = json::array();
  double calibration_walk_s = 0.0;
};

// The calibration walk of method "best": from the last learned spot, whose position the robot
// knows (it just learned it there) and whose heading the drift-corrected scan estimated, it
// walks by dead reckoning over the given waypoints with its head sweeping. Every second frame
// is aligned against every spot; the distance to each spot (from the dead-reckoned position),
// the frame's confidence and its refined bearing's error against the dead-reckoned heading are
// that spot's appearance samples. No ground truth is used.
void CalibrationWalk(Runner& runner, const std::vector<Eigen::Vector2d>& spots,
                     const std::vector<Eigen::Vector2d>& waypoints, ReturnSetup* setup,
                     const ProgressFn& progress) {
  std::vector<SpotCalibration> cal(spots.size());
  const Eigen::Vector3d odom0 = OdomPose(runner.last());
  // Map pose at the start: the last spot, heading = odometry minus its estimated error.
  const Eigen::Vector3d map0(spots.back().x(), spots.back().y(),
                             core::WrapRad(odom0.z() - runner.odometry_error_rad()));
  auto map_pose = [&](const sim::SimFrame& f) {
    const Eigen::Vector3d d = core::OdometryDelta(odom0, OdomPose(f));
    const double c = std::cos(map0.z()), s = std::sin(map0.z());
    return Eigen::Vector3d(map0.x() + c * d.x() - s * d.y(), map0.y() + s * d.x() + c * d.y(),
                           core::WrapRad(map0.z() + d.z()));
  };
  const double t0 = runner.last().time_s;
  SpotMeasurements meas;
  int frame = 0;
  for (const Eigen::Vector2d& w : waypoints) {
    runner.WalkTo(
        [&](const sim::SimFrame& f) -> std::optional<std::pair<Eigen::Vector2d, double>> {
          const Eigen::Vector3d p = map_pose(f);
          if (++frame % 2 == 0) {
            MeasureSpots(runner.Features(f), f.odometry.heading, setup->models, spots,
                         setup->frames, nullptr, nullptr, nullptr, Eigen::Vector2d::Zero(), &meas);
            for (size_t j = 0; j < spots.size(); ++j) {
              const core::AlignmentResult& a = meas.alignments[j];
              if (!a.valid) continue;
              const core::RefinedBearing rb =
                  core::RefineBearing(a, core::BearingRefinementOptions{});
              const double heading = f.odometry.heading + rb.rotation_deg * kDeg;
              cal[j].samples.push_back({(p.head<2>() - spots[j]).norm(), MatchQuality(a),
                                        std::abs(core::WrapDeg((heading - p.z()) / kDeg))});
            }
          }
          return std::make_pair(Eigen::Vector2d(w - p.head<2>()), p.z());
        },
        30.0);
  }
  setup->calibration_walk_s = runner.last().time_s - t0;
  for (size_t j = 0; j < spots.size(); ++j) {
    setup->appearance.push_back(core::AppearanceModel::Fit(cal[j].samples));
    const auto& p = setup->appearance.back().params();
    setup->appearance_json.push_back(
        {{"spot", j},
         {"samples", p.num_samples},
         {"confidence", {p.confidence[0], p.confidence[1], p.confidence[2]}},
         {"confidence_spread",
          {p.confidence_spread[0], p.confidence_spread[1], p.confidence_spread[2]}},
         {"bearing_sigma_deg",
          {p.bearing_sigma_deg[0], p.bearing_sigma_deg[1], p.bearing_sigma_deg[2]}},
         {"distance_range_m", {p.min_distance_m, p.max_distance_m}}});
    if (progress) {
      std::ostringstream m;
      m << "best: spot " << j << " appearance from " << p.num_samples << " frames: confidence "
        << setup->appearance.back().ExpectedConfidence(0.0) << " at 0 m, "
        << setup->appearance.back().ExpectedConfidence(1.0) << " at 1 m, "
        << setup->appearance.back().ExpectedConfidence(2.0) << " at 2 m; bearing sigma "
        << setup->appearance.back().BearingSigmaDeg(1.0) << " deg at 1 m";
      progress(m.str());
    }
  }
}

// Scoring only: the distance from p along world azimuth `az` to the first wall or furniture side
// whose top is above `min_top_m` (what a sector above the horizon sees), metres; 0 when none.
double TrueDepth(const sim::World& w, const Eigen::Vector2d& p, double az, double min_top_m) {
  const Eigen::Vector2d u(std::cos(az), std::sin(az));
  double best = 0.0;
  for (const sim::Face& f : w.faces) {
    if (f.z_max <= min_top_m) continue;
    const Eigen::Vector2d e = f.b - f.a;
    const double den = u.x() * e.y() - u.y() * e.x();
    if (std::abs(den) < 1e-12) continue;
    const Eigen::Vector2d q = f.a - p;
    const double t = (q.x() * e.y() - q.y() * e.x()) / den;
    const double s = (q.x() * u.y() - q.y() * u.x()) / den;
    if (t > 1e-6 && s >= 0.0 && s <= 1.0 && (best == 0.0 || t < best)) best = t;
  }
  return best;
}

// The plane sweep's sector depths (core::EstimateSectorDepths) against the truth: the median
// and 90th percentile of |log(estimated / true)| over the measured sectors.
json ScoreDepths(const sim::World& w, const std::vector<Eigen::Vector2d>& spots,
                 const std::vector<core::SectorDepths>& depths, double frame_heading,
                 const ProgressFn& progress) {
  json out = json::array();
  for (size_t j = 0; j < spots.size(); ++j) {
    std::vector<double> err;
    for (int k = 0; k < core::kNumSectors; ++k) {
      if (!depths[j].measured[k]) continue;
      const double az = frame_heading + (k + 0.5) * 2.0 * std::numbers::pi / core::kNumSectors;
      const double truth = TrueDepth(w, spots[j], az, 0.35);
      if (truth > 0.0) err.push_back(std::abs(std::log(depths[j].depth_m[k] / truth)));
    }
    out.push_back({{"spot", j},
                   {"measured_sectors", depths[j].num_measured},
                   {"median_abs_log_ratio", Median(err)},
                   {"p90_abs_log_ratio", Percentile(err, 90)}});
    if (progress) {
      std::ostringstream m;
      m << "depth: spot " << j << " " << depths[j].num_measured << "/80 sectors measured, "
        << "median |log(estimate/truth)| " << Median(err) << ", p90 " << Percentile(err, 90);
      progress(m.str());
    }
  }
  return out;
}

json Quantiles(std::vector<double> v) {
  return {{"median", Median(v)},
          {"p95", Percentile(v, 95)},
          {"max", v.empty() ? 0.0 : *std::max_element(v.begin(), v.end())}};
}

}  // namespace

json RunReturn(const ExperimentConfig& config, const ProgressFn& progress) {
  CheckMethods(config.methods);
  auto world = LoadWorld(config.world, "robocup_field");
  // The target: the world's "centre" pose, else its spot. The living room names the place the
  // daemon's demo uses, since around its spot the south one would be under the coffee table.
  const auto centre = world->FindPose("centre");
  const sim::Pose2 c =
      centre ? sim::Pose2{centre->x_m, centre->y_m, centre->heading_rad} : SpotPose(*world);
  const double r = config.spot_distance_m;
  const std::vector<Eigen::Vector2d> spots = {
      {c.x + r, c.y}, {c.x, c.y + r}, {c.x - r, c.y}, {c.x, c.y - r}};
  json out = Header("return", *world, config);
  const int trials = config.quick ? 3 : config.trials;
  out["config"] = {{"trials", trials},
                   {"spot_distance_m", r},
                   {"kidnap_radius_m", config.kidnap_radius_m},
                   {"target", {c.x, c.y}},
                   {"recovered_within_m", kRecoveredWithinM},
                   {"recovered_hold_frames", kRecoveredHoldFrames},
                   {"parallax_scale", config.parallax_scale},
                   {"camera_offset", config.camera_offset},
                   {"confidence_spread_m", config.confidence_spread_m},
                   {"alpha_fast", config.alpha_fast}};
  out["samples"] = json::array();
  for (const std::string& method : config.methods) {
    const bool best = method == "best";
    RunnerOptions ro = config.runner;
    ro.robot.seed = config.seed;
    // The MCL's distances are true metres (equation 6 compresses them toward the spots'
    // centroid), so best arrives on a tighter radius, as the daemon's go_to.mcl_arrival_radius_m.
    if (best) ro.go_to.arrival_radius_m = kBestArrivalRadiusM;
    Runner runner(world, ro, {spots[0].x(), spots[0].y(), 0.0});
    runner.Calibrate();
    std::vector<core::LocalizerSpot> learned;
    ReturnSetup setup;
    for (size_t i = 0; i < spots.size(); ++i) {
      runner.robot().Teleport({spots[i].x(), spots[i].y(), runner.robot().true_pose().heading});
      const LearnedSpot ls = runner.LearnSpot();
      learned.push_back({"spot" + std::to_string(i), spots[i], 1.0,
                         std::make_shared<core::MatchModel>(ls.model, core::AlignmentOptions{}),
                         nullptr});
      setup.models.push_back(
          std::make_shared<core::MatchModel>(ls.corrected_model, core::AlignmentOptions{}));
      setup.corrected.push_back(ls.corrected_model);
      setup.frames.push_back(0.0);
      if (progress) {
        std::ostringstream m;
        m << method << ": learned spot " << i + 1 << "/4; odometry heading error estimated "
          << runner.odometry_error_rad() / kDeg << " deg from " << ls.corrections
          << " loop-closure frames (truth, for scoring only: "
          << core::WrapDeg(-runner.OdometryFrameHeading() / kDeg) << ")";
        progress(m.str());
      }
    }
    std::vector<core::SectorDepths> depths;
    if (best) {
      std::vector<core::SpotView> views;
      for (size_t i = 0; i < spots.size(); ++i) {
        views.push_back({spots[i], 0.0, &setup.corrected[i]});
      }
      // The spots' models carry the odometry heading error left between their scans: refine
      // their frames by how well the models agree (core::RefineSpotFrames).
      core::SpotFrameResult fr = core::RefineSpotFrames(views);
      json corrections = json::array();
      for (size_t i = 0; i < spots.size(); ++i) {
        setup.frames[i] = fr.frame_rad[i];
        corrections.push_back(fr.correction_rad[i] / kDeg);
      }
      out["spot_frame_corrections_deg"] = corrections;
      if (progress) {
        std::ostringstream m;
        m << "best: spot frames corrected by";
        for (size_t i = 0; i < spots.size(); ++i) m << " " << fr.correction_rad[i] / kDeg;
        m << " deg (models' agreement " << fr.initial_consistency << " -> " << fr.consistency
          << " nats)";
        progress(m.str());
      }
      depths = std::move(fr.depths);  // at the refined frames
      out["depth"] = ScoreDepths(*world, spots, depths, 0.0, progress);
    }
    core::Localizer localizer(core::LocalizerOptions{}, learned);
    core::MclOptions mo;
    mo.seed = config.seed * 2654435761u + 17;
    mo.parallax_confidence_above_spread_m = config.confidence_spread_m;
    mo.alpha_fast = config.alpha_fast;
    core::MonteCarloLocalizer mcl(mo);
    core::MapBounds bounds{world->min_corner(), world->max_corner()};
    if (best) {
      // From the last spot across the centre to the opposite one, to a side one, across again.
      CalibrationWalk(runner, spots, {spots[1], spots[0], spots[2]}, &setup, progress);
      out["appearance"] = setup.appearance_json;
      out["calibration_walk_s"] = setup.calibration_walk_s;
    }
    SpotMeasurements meas;
    std::optional<Eigen::Vector3d> last_odom;
    const std::vector<Eigen::Vector2d>& positions = spots;
    // One frame of method "best": predict with the odometry since the last frame, weight with
    // every spot.
    auto mcl_step = [&](const sim::SimFrame& f) {
      const Eigen::Vector3d odom = OdomPose(f);
      if (last_odom) mcl.Predict(core::OdometryDelta(*last_odom, odom));
      last_odom = odom;
      MeasureSpots(runner.Features(f), f.odometry.heading, setup.models, positions, setup.frames,
                   &setup.appearance, depths.empty() ? nullptr : &depths,
                   config.parallax_scale ? &runner.options().features : nullptr,
                   config.camera_offset ? CameraInBody(runner, f) : Eigen::Vector2d::Zero(), &meas);
      mcl.Update(meas.z);
    };
    // Memorise the target: stand at the centre and look around. The paper imprints the spots'
    // confidences; "best" imprints the MCL position found there (no map coordinate is given).
    runner.robot().Teleport({c.x, c.y, runner.robot().true_pose().heading});
    if (best) mcl.Initialize(bounds);
    const double limit = config.runner.scan.head_pan_limit_deg * kDeg;
    // "best" imprints what the MCL says at the target as a function of where the camera looks:
    // its estimate swings with the view direction (docs/results.md), so the target is the mean
    // estimate per view direction (map heading + head pan, 12 bins) and sweep direction, over
    // a full body turn with the head sweeping. The walk back compares like with like.
    core::ViewTarget view_target;
    for (int i = 0; i < 120; ++i) {
      runner.robot().SetHeadTarget((i / 30) % 2 ? -limit : limit, 0, 0);
      const sim::SimFrame& f = runner.Step();
      if (best) {
        mcl_step(f);
      } else {
        localizer.Update(runner.Features(f), f.odometry.heading);
      }
    }
    if (best) {
      int sweep = 1;
      double turned = 0.0, prev = runner.last().odometry.heading;
      runner.robot().SetWalk(0.0, kImprintTurnRateDegS * kDeg);
      while (turned < 2 * std::numbers::pi) {
        runner.SweepHead(&sweep);
        const sim::SimFrame& f = runner.Step();
        turned += std::abs(WrapRad(f.odometry.heading - prev));
        prev = f.odometry.heading;
        mcl_step(f);
        view_target.Add(mcl.Estimate().pose, f.joints);
      }
      runner.robot().SetWalk(0.0, 0.0);
    }
    const std::vector<double> target = localizer.multi_spot().confidences();
    const Eigen::Vector2d target_xy =
        best ? view_target.Mean().value_or(Eigen::Vector2d(c.x, c.y)) : Eigen::Vector2d(c.x, c.y);
    if (best) out["best_target_estimate"] = {target_xy.x(), target_xy.y()};
    std::mt19937 rng(config.seed * 104729u + 3);
    auto uniform = [&] { return rng() / 4294967296.0; };
    for (int t = 0; t < trials; ++t) {
      sim::Pose2 start;
      do {
        const double a = uniform() * 2 * std::numbers::pi;
        const double rad = config.kidnap_radius_m * std::sqrt(uniform());
        start = {c.x + rad * std::cos(a), c.y + rad * std::sin(a),
                 WrapRad(uniform() * 2 * std::numbers::pi)};
      } while (world->Collides({start.x, start.y}, 0.2, 0.3));
      runner.robot().Teleport(start);
      const double t0 = runner.last().time_s;
      std::optional<double> recovered_s, first_within_s, run_start_s;
      int run_frames = 0;
      std::vector<double> pose_err;
      int frames_since_put_down = 0;
      int unsure_frames = 0;
      // Best: a walk that makes no progress means the filter has settled on a wrong pose (it
      // steers into a wall or goal); the robot then starts the filter over on the whole field,
      // looks again and walks on, within the trial's time.
      const double trial_s = config.quick ? 40.0 : 90.0;
      int restarts = 0;
      // Scoring only: how far the estimate is from the truth, and when it came back.
      auto score = [&](const sim::SimFrame& f, const core::MclEstimate& e) {
        const sim::Pose2 truth = runner.robot().true_pose();
        const double err = std::hypot(e.pose.x() - truth.x, e.pose.y() - truth.y);
        pose_err.push_back(err);
        if (err <= kRecoveredWithinM) {
          if (!first_within_s) first_within_s = f.time_s - t0;
          if (run_frames++ == 0) run_start_s = f.time_s - t0;
          if (!recovered_s && run_frames >= kRecoveredHoldFrames) recovered_s = run_start_s;
        } else {
          run_frames = 0;
        }
      };
      // Best: start the filter over on the whole field and look again.
      auto restart = [&] {
        mcl.Initialize(bounds);
        frames_since_put_down = 0;
        unsure_frames = 0;
        ++restarts;
      };
      // Best: the displacement to the target as the current view saw it there.
      auto to_target = [&](const core::MclEstimate& e, const core::JointState& joints) {
        return Eigen::Vector2d(view_target.At(e.pose, joints).value_or(target_xy) -
                               e.pose.head<2>());
      };
      core::GotoStatus status = core::GotoStatus::kRunning;
      while (true) {
        status = runner.WalkTo(
            [&](const sim::SimFrame& f) -> std::optional<std::pair<Eigen::Vector2d, double>> {
              // Both methods: put down, the robot first looks around before it walks.
              const bool looking = ++frames_since_put_down <= kStartLookFrames;
              if (!best) {
                const core::LocalizationResult lr =
                    localizer.Update(runner.Features(f), f.odometry.heading);
                const auto disp = localizer.multi_spot().DisplacementToTarget(target);
                if (looking || !disp || !lr.heading_rad) return std::nullopt;
                return std::make_pair(*disp, *lr.heading_rad);
              }
              mcl_step(f);
              const core::MclEstimate e = mcl.Estimate();
              score(f, e);
              // Turn in place and look while the particles disagree (e.g. just after a kidnapping);
              // when they keep disagreeing, start over on the whole field.
              const bool unsure = e.covariance(0, 0) + e.covariance(1, 1) > kWalkMaxPositionVar;
              unsure_frames = unsure ? unsure_frames + 1 : 0;
              if (unsure_frames >= kMaxUnsureFrames &&
                  trial_s - (f.time_s - t0) >= kRestartMinLeftS) {
                restart();
              }
              if (looking || unsure) return std::nullopt;
              return std::make_pair(to_target(e, f.joints), e.pose.z());
            },
            trial_s - (runner.last().time_s - t0), nullptr, best ? kBestLookTurnDegS * kDeg : 0.0);
        const double left_s = trial_s - (runner.last().time_s - t0);
        if (!best || status != core::GotoStatus::kNoProgress || left_s < kRestartMinLeftS) break;
        restart();
      }
      int final_steps = 0;
      if (best && status == core::GotoStatus::kArrived) {
        // Final approach: the estimate swings from frame to frame as the head sweeps; stand,
        // average the displacement over the sweeps, and walk the rest by dead reckoning.
        const core::FinalApproachOptions fa;
        const core::GotoOptions step_go = core::FinalStepOptions(ro.go_to, fa);
        const int look_frames = static_cast<int>(std::lround(fa.look_s * ro.robot.frame_rate_hz));
        // Every look's estimates pooled in the odometry frame, as the daemon does.
        core::FinalApproachTarget pool;
        for (; final_steps < fa.max_steps; ++final_steps) {
          if (runner.last().time_s - t0 > trial_s) break;
          runner.robot().SetWalk(0.0, 0.0);
          int sweep = 1;
          for (int i = 0; i < look_frames; ++i) {
            runner.SweepHead(&sweep);
            const sim::SimFrame& f = runner.Step();
            mcl_step(f);
            const core::MclEstimate e = mcl.Estimate();
            score(f, e);
            const Eigen::Vector3d odom = OdomPose(f);
            pool.Add(odom.head<2>(), odom.z(), e.pose.z(), to_target(e, f.joints));
          }
          const Eigen::Vector2d goal = *pool.Mean();
          if ((goal - OdomPose(runner.last()).head<2>()).norm() < fa.tolerance_m) break;
          runner.WalkTo(
              [&](const sim::SimFrame& f) -> std::optional<std::pair<Eigen::Vector2d, double>> {
                mcl_step(f);
                score(f, mcl.Estimate());
                return std::make_pair(Eigen::Vector2d(goal - OdomPose(f).head<2>()),
                                      f.odometry.heading);
              },
              fa.step_timeout_s, &step_go);
        }
      }
      const sim::Pose2 end = runner.robot().true_pose();
      json s;
      s["method"] = method;
      s["trial"] = t;
      s["start"] = {start.x, start.y, start.heading / kDeg};
      s["final"] = {end.x, end.y};
      s["final_distance_m"] = std::hypot(end.x - c.x, end.y - c.y);
      s["start_distance_m"] = std::hypot(start.x - c.x, start.y - c.y);
      s["status"] = core::GotoStatusName(status);
      s["seconds"] = runner.last().time_s - t0;
      if (best) {
        // Kidnap recovery: simulated seconds from the teleport until the MCL position is within
        // kRecoveredWithinM of the truth to stay for kRecoveredHoldFrames frames or to the end
        // (null: never during the trial); first_within_s: the first frame within it at all.
        if (!recovered_s && run_frames > 0) recovered_s = run_start_s;
        s["recovered_s"] = recovered_s ? json(*recovered_s) : json(nullptr);
        s["first_within_s"] = first_within_s ? json(*first_within_s) : json(nullptr);
        s["final_pose_error_m"] = pose_err.empty() ? 0.0 : pose_err.back();
        s["restarts"] = restarts;
        s["final_steps"] = final_steps;
      }
      out["samples"].push_back(s);
      if (progress) {
        std::ostringstream m;
        m << method << ": trial " << t + 1 << "/" << trials << " " << core::GotoStatusName(status)
          << ", stopped " << s["final_distance_m"].get<double>() << " m from the target";
        if (best) m << ", recovered " << s["recovered_s"].dump() << " s";
        progress(m.str());
      }
    }
  }
  for (const auto& m : config.methods) {
    std::vector<double> dist, xs, ys, rec;
    int arrived = 0, recovered = 0, within_10s = 0, kidnaps = 0, restarts = 0;
    for (const json& s : out["samples"]) {
      if (s["method"] != m) continue;
      dist.push_back(s["final_distance_m"]);
      xs.push_back(s["final"][0]);
      ys.push_back(s["final"][1]);
      arrived += s["status"] == "arrived";
      restarts += s.value("restarts", 0);
      if (s.contains("recovered_s")) {
        ++kidnaps;
        if (!s["recovered_s"].is_null()) {
          ++recovered;
          rec.push_back(s["recovered_s"]);
          within_10s += s["recovered_s"].get<double>() <= 10.0;
        }
      }
    }
    double mx = 0, my = 0;
    for (size_t i = 0; i < xs.size(); ++i) mx += xs[i] / xs.size(), my += ys[i] / ys.size();
    double var = 0;
    for (size_t i = 0; i < xs.size(); ++i)
      var += (std::pow(xs[i] - mx, 2) + std::pow(ys[i] - my, 2)) / xs.size();
    out["summary"][m] = {
        {"trials", dist.size()},
        {"arrived", arrived},
        {"median_final_distance_m", Median(dist)},
        {"p95_final_distance_m", Percentile(dist, 95)},
        {"max_final_distance_m", dist.empty() ? 0.0 : *std::max_element(dist.begin(), dist.end())},
        {"mean_final", {mx, my}},
        {"bias_m", std::hypot(mx - c.x, my - c.y)},
        {"spread_rms_m", std::sqrt(var)}};
    if (kidnaps > 0) {
      // Kidnap recovery; recovery_s over the trials that recovered.
      out["summary"][m]["kidnap"] = {{"kidnappings", kidnaps},
                                     {"recovered", recovered},
                                     {"recovered_within_10s", within_10s},
                                     {"filter_restarts", restarts},
                                     {"recovery_s", Quantiles(rec)}};
    }
  }
  out["paper"] = {{"note", "not as accurate as traditional approaches; drift to the upper right"}};
  // Best's targets; recovery: every kidnapping back within 0.3 m in 10 s.
  out["goals"] = {
      {"median_final_distance_m", 0.10}, {"p95_final_distance_m", 0.25}, {"max_recovery_s", 10.0}};
  return out;
}

bool RenderEquirectangular(std::shared_ptr<const sim::World> world, double x, double y, double z,
                           double yaw_rad, int width, const std::string& png_path,
                           std::string* error) {
  const int height = width / 2;
  core::CameraIntrinsics cam;
  cam.width = cam.height = 512;
  cam.horizontal_fov_deg = 70.0;
  sim::Renderer renderer(world, cam);
  // 12 yaws x 5 tilts of perspective views; every equirectangular pixel samples the view whose
  // axis is nearest to its direction.
  struct View {
    Eigen::Matrix3d world_from_camera;
    sim::RgbImage rgb;
  };
  std::vector<View> views;
  Eigen::Matrix3d axes;
  axes << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  for (int ti = -2; ti <= 2; ++ti) {
    for (int yi = 0; yi < 12; ++yi) {
      View v;
      v.world_from_camera = sim::RotZ(yi * 30.0 * kDeg) * sim::RotY(-ti * 30.0 * kDeg) * axes;
      sim::CameraPose pose;
      pose.position = Eigen::Vector3d(x, y, z);
      pose.world_from_camera = v.world_from_camera;
      renderer.RenderRgb(pose, sim::RenderSettings{}, &v.rgb);
      views.push_back(std::move(v));
    }
  }
  const double f = cam.FocalPx();
  sim::RgbImage out(width, height);
  for (int row = 0; row < height; ++row) {
    const double el = (0.5 - (row + 0.5) / height) * std::numbers::pi;
    for (int col = 0; col < width; ++col) {
      // Centre column at yaw; columns to the right are clockwise (decreasing azimuth).
      const double az = yaw_rad - ((col + 0.5) / width - 0.5) * 2 * std::numbers::pi;
      const Eigen::Vector3d dir(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                                std::sin(el));
      const View* best = nullptr;
      double best_dot = -2;
      for (const View& v : views) {
        const double d = v.world_from_camera.col(2).dot(dir);
        if (d > best_dot) best_dot = d, best = &v;
      }
      const Eigen::Vector3d c = best->world_from_camera.transpose() * dir;
      const int u = std::clamp(static_cast<int>(cam.Cx() + f * c.x() / c.z()), 0, cam.width - 1);
      const int w = std::clamp(static_cast<int>(cam.Cy() + f * c.y() / c.z()), 0, cam.height - 1);
      std::copy_n(best->rgb.Pixel(u, w), 3, out.Pixel(col, row));
    }
  }
  return sim::SavePng(png_path, out, error);
}

struct HeadingSession::Impl {
  Setup setup;
  std::vector<std::unique_ptr<OrientationMethod>> methods;
  ExperimentConfig config;
};

HeadingSession::HeadingSession(std::shared_ptr<const sim::World> world,
                               const ExperimentConfig& config, sim::Pose2 learn_at,
                               const ProgressFn& progress)
    : impl_(std::make_unique<Impl>()) {
  CheckMethods(config.methods);
  impl_->config = config;
  impl_->setup = CalibrateAndLearn(std::move(world), config, learn_at, progress);
  impl_->methods = MakeAll(config, impl_->setup.spot);
}

HeadingSession::~HeadingSession() = default;

sim::FakeRobot& HeadingSession::robot() { return impl_->setup.runner->robot(); }

std::vector<json> HeadingSession::Query(sim::Pose2 pose) {
  const auto est =
      Observe(*impl_->setup.runner, pose, impl_->methods, 5, impl_->config.look_around_deg);
  const double truth = core::WrapDeg((pose.heading - impl_->setup.spot_frame_heading) / kDeg);
  std::vector<json> out;
  for (size_t m = 0; m < impl_->methods.size(); ++m) {
    out.push_back(HeadingSample(impl_->config.methods[m], est[m], truth));
  }
  return out;
}

}  // namespace panoloc::eval
