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
#include "core/parallax_bearing.h"
#include "core/spot_depth.h"
#include "core/view_target.h"
#include "daemon/presets.h"
#include "sim/image_io.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "tools/eval/engine_return.h"

namespace panoloc::eval {
namespace {

using nlohmann::json;
constexpr double kDeg = std::numbers::pi / 180.0;

using core::WrapRad;  // (-pi, pi]

// return, method "best": the position estimate counts as recovered once it is within this
// distance of the truth and stays there for kRecoveredHoldFrames frames (1 s), or until the
// trial ends.
constexpr double kRecoveredWithinM = 0.30;
constexpr int kRecoveredHoldFrames = 30;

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

// Min-warping (core/parallax_bearing.h): the sectors of the last frames pooled in the odometry
// frame, each allowed the shift of one step direction and its own depth; the bearing of the best
// step direction and rotation, with a sigma that counts the parallax model's disagreement with
// the rigid alignment.
class WarpOrientation : public OrientationMethod {
 public:
  explicit WarpOrientation(const core::PanoramaModel& model)
      : model_(model, core::AlignmentOptions{}), tracker_(core::ParallaxBearingOptions{}) {}
  Estimate Update(const core::FrameFeatures& features, double odom_heading_rad) override {
    const core::ParallaxBearing p = tracker_.Update(features, model_);
    Estimate e;
    if (!p.valid) return e;
    e.valid = true;
    e.heading_deg = core::WrapDeg(p.rotation_deg + odom_heading_rad / kDeg);
    e.sigma_deg = p.parallax_sigma_deg;
    e.frame = p.uncertainty;
    return e;
  }

 private:
  core::MatchModel model_;
  core::ParallaxBearingTracker tracker_;
};

// The paper's method uses the spot as the paper learned it; "best" the drift-corrected model of
// the same scan.
std::unique_ptr<OrientationMethod> MakeOrientation(const std::string& method,
                                                   const LearnedSpot& spot, int axial_window) {
  if (method == "paper") return std::make_unique<PaperOrientation>(spot.model);
  if (method == "best") {
    return std::make_unique<BestOrientation>(spot.corrected_model, axial_window);
  }
  if (method == "warp") return std::make_unique<WarpOrientation>(spot.corrected_model);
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
  static const std::vector<std::string> known = {"paper", "best", "warp"};
  return known;
}

daemon::EngineOptions EngineOptionsFor(const ExperimentConfig& config, const std::string& method) {
  if (auto it = config.engine_by_method.find(method); it != config.engine_by_method.end()) {
    return it->second;
  }
  if (method == "best") return config.engine;
  daemon::DaemonSettings settings;
  if (std::string e = daemon::ApplyPreset(method, &settings); !e.empty()) {
    throw std::invalid_argument(e);
  }
  return settings.engine;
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

json Quantiles(std::vector<double> v) {
  return {{"median", Median(v)},
          {"p95", Percentile(v, 95)},
          {"max", v.empty() ? 0.0 : *std::max_element(v.begin(), v.end())}};
}

}  // namespace

json RunReturn(const ExperimentConfig& config, const ProgressFn& progress) {
  CheckMethods(config.methods);
  for (const auto& m : config.methods) {
    if (m == "warp") {
      throw std::invalid_argument("return: method 'warp' is a heading method (use paper, best)");
    }
  }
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
  const double trial_s = config.quick ? 40.0 : 90.0;
  out["config"] = {
      {"trials", trials},
      {"spot_distance_m", r},
      {"kidnap_radius_m", config.kidnap_radius_m},
      {"target", {c.x, c.y}},
      {"trial_s", trial_s},
      {"recovered_within_m", kRecoveredWithinM},
      {"recovered_hold_frames", kRecoveredHoldFrames},
      {"daemon_config", config.engine_config.empty() ? json(nullptr) : json(config.engine_config)}};
  // The kidnappings, the same for every method.
  std::vector<std::array<double, 3>> starts;
  {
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
      starts.push_back({start.x, start.y, start.heading});
    }
  }
  out["samples"] = json::array();
  for (const std::string& method : config.methods) {
    // A daemon preset: the daemon's own engine, stepped in process.
    EngineReturnSetup setup;
    setup.method = method;
    setup.options = EngineOptionsFor(config, method);
    setup.world = config.world.empty() ? "robocup_field" : config.world;
    setup.seed = config.seed;
    setup.spots = spots;
    setup.target = {c.x, c.y};
    setup.starts = starts;
    setup.trial_s = trial_s;
    setup.recovered_within_m = kRecoveredWithinM;
    setup.recovered_hold_frames = kRecoveredHoldFrames;
    RunReturnWithEngine(setup, progress, &out["samples"]);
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
      restarts += s.value("heading_filter_restarts", 0);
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
                                     {"heading_filter_restarts", restarts},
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

// best with one frame only: the refined peak of its alignment curve and that peak's width.
Estimate SingleFrameBest(const core::FrameFeatures& features, const core::PanoramaModel& model) {
  const core::MatchModel match(model, core::AlignmentOptions{});
  const core::AlignmentResult a =
      core::Align(features, match, core::AlignmentOptions{}, /*keep_matrix=*/false);
  Estimate e;
  if (!a.valid) return e;
  const core::RefinedBearing rb = core::RefineBearing(a, BestOrientation::FilterOptions().bearing);
  if (!rb.valid) return e;
  e.valid = true;
  e.heading_deg = core::WrapDeg(rb.rotation_deg);
  e.sigma_deg = rb.sigma_deg;
  e.frame_sigma_deg = rb.sigma_deg;
  e.snr = a.snr;
  e.confidence = core::ConfidenceFromSnr(a.snr);
  e.frame = core::MeasureBearingUncertainty(a, core::BearingUncertaintyOptions{});
  return e;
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

std::vector<json> HeadingSession::QueryPhoto(const sim::RgbImage& photo,
                                             const core::CameraIntrinsics& intrinsics,
                                             double pitch_rad, double heading_rad) {
  if (photo.width != intrinsics.width || photo.height != intrinsics.height ||
      photo.data.size() != static_cast<size_t>(photo.width) * photo.height * 3) {
    throw std::invalid_argument("QueryPhoto: the photo's size does not match its intrinsics");
  }
  if (const std::string err = intrinsics.Validate(); !err.empty()) {
    throw std::invalid_argument("QueryPhoto: " + err);
  }
  core::YCbCrImage image(photo.width, photo.height);
  for (size_t i = 0; i < photo.data.size(); i += 3) {
    const core::YCbCr c = core::RgbToYCbCr(photo.data[i], photo.data[i + 1], photo.data[i + 2]);
    image.data[i] = c.y;
    image.data[i + 1] = c.cb;
    image.data[i + 2] = c.cr;
  }
  core::IlluminationNormalizer normalizer(impl_->setup.runner->options().illumination);
  normalizer.Normalize(&image);
  core::JointState joints;
  joints.head_tilt = pitch_rad;
  const core::ViewGeometry geometry =
      core::ViewGeometry::FromJoints(intrinsics, joints, /*body_heading_rad=*/0.0);
  const core::FrameFeatures features = core::ExtractSectorFeatures(
      image, impl_->setup.runner->table(), geometry, impl_->setup.runner->options().features);
  const double truth = core::WrapDeg((heading_rad - impl_->setup.spot_frame_heading) / kDeg);
  const LearnedSpot& spot = impl_->setup.spot;
  std::vector<json> out;
  for (const std::string& m : impl_->config.methods) {
    Estimate e;
    if (m == "best") {
      e = SingleFrameBest(features, spot.corrected_model);
    } else {
      e = MakeOrientation(m, spot, /*axial_window=*/0)->Update(features, 0.0);
    }
    json j = HeadingSample(m, e, truth);
    j["sectors"] = features.sectors.size();
    out.push_back(std::move(j));
  }
  return out;
}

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
