// The engine's per-frame heading measurement on the fake robot (PoseEstimate.measured_heading_*,
// BearingEvent's frame_sigma_deg, ambiguous, likely_flip), with either per-spot bearing method
// (localization.bearing "rigid" or "warp"): near a spot its sigma covers the true error at
// 3 sigma, and a room that looks the same both ways flags its frames as ambiguous, likely
// flips, instead of giving a confident heading. The synchronous engine core is stepped frame by
// frame: the same seed gives the same result however loaded the machine.
//
// PANOLOC_HEADING_AWAY=1 (or rigid, or warp) also runs HeadingsAwayFromTheSpot's living-room
// measurement (one spot at the room's centre, queries 1-1.5 m from it) and prints its figures
// per method.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "daemon/config.h"
#include "daemon/engine_core.h"
#include "daemon/robot.h"
#include "storage/model_store.h"

namespace panoloc::daemon {
namespace {

namespace fs = std::filesystem;

// daemon/engine_test.cc's fast configuration, with the bearing method in place of %s.
constexpr const char* kFastConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 bearing: "%s" }
)";

// A 2 x 2 m box whose opposite walls carry the same surface, so that it looks the same turned by
// 180 degrees about its centre (tiny's south and east walls, repeated).
constexpr const char* kSymmetricWorld = R"(
format_version: 1
name: "symmetric"
description: "A 2 x 2 m box that looks the same turned by 180 degrees."
texel_size_m: 0.01
pose { name: "start" x_m: 1.0 y_m: 1.0 heading_deg: 0 }
room {
  outline { x_m: 0 y_m: 0 }
  outline { x_m: 2 y_m: 0 }
  outline { x_m: 2 y_m: 2 }
  outline { x_m: 0 y_m: 2 }
  wall_height_m: 1.6
  floor { tiles { colors { hex: "#6b6b6b" } colors { hex: "#7d7d7d" } tile_size_m: 0.25 } }
  ceiling { paint { color { hex: "#f2f2f2" } } }
  wall { index: 0 surface {
    stripes { horizontal: true width_m: 0.12 width_jitter: 0.4
              colors { hex: "#c0392b" } colors { hex: "#f1c40f" } colors { hex: "#ecf0f1" } }
    seed: 11
    decal { u_m: 0.6 v_m: 0.3 width_m: 0.5 height_m: 0.7
            surface { painting { style: RECTANGLES shapes: 14 } seed: 3 } } } }
  wall { index: 1 surface {
    paint { color { hex: "#2e86c1" } noise: 3 }
    decal { u_m: 0.2 v_m: 0.0 width_m: 1.2 height_m: 1.4
            surface { bookshelf { shelf_spacing_m: 0.28 } seed: 5 } } } }
  wall { index: 2 surface {
    stripes { horizontal: true width_m: 0.12 width_jitter: 0.4
              colors { hex: "#c0392b" } colors { hex: "#f1c40f" } colors { hex: "#ecf0f1" } }
    seed: 11
    decal { u_m: 0.6 v_m: 0.3 width_m: 0.5 height_m: 0.7
            surface { painting { style: RECTANGLES shapes: 14 } seed: 3 } } } }
  wall { index: 3 surface {
    paint { color { hex: "#2e86c1" } noise: 3 }
    decal { u_m: 0.2 v_m: 0.0 width_m: 1.2 height_m: 1.4
            surface { bookshelf { shelf_spacing_m: 0.28 } seed: 5 } } } }
}
)";

class RecordingSink : public EventSink {
 public:
  void Publish(proto::Event event, uint64_t) override { events_.push_back(std::move(event)); }
  const std::vector<proto::Event>& events() const { return events_; }
  size_t size() const { return events_.size(); }

 private:
  std::vector<proto::Event> events_;
};

double AngleDiffDeg(double a, double b) { return std::remainder(a - b, 360.0); }

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// One frame's measurement against the truth.
struct HeadingSample {
  double error_deg = 0.0;  // measured - true, (-180, 180]
  double sigma_deg = 0.0;
  bool ambiguous = false;
  bool likely_flip = false;
};

struct HeadingFigures {
  std::vector<HeadingSample> samples;
  std::vector<double> filtered_errors_deg;  // the heading filter's, at the end of each query
  int frames_without_measurement = 0;

  double Coverage(double k) const {
    if (samples.empty()) return 0.0;
    int n = 0;
    for (const auto& s : samples) n += std::abs(s.error_deg) <= k * s.sigma_deg;
    return static_cast<double>(n) / samples.size();
  }
  double FlaggedFraction(bool HeadingSample::*flag) const {
    if (samples.empty()) return 0.0;
    int n = 0;
    for (const auto& s : samples) n += s.*flag;
    return static_cast<double>(n) / samples.size();
  }
  std::string Summary() const {
    std::vector<double> err, sig;
    for (const auto& s : samples) {
      err.push_back(std::abs(s.error_deg));
      sig.push_back(s.sigma_deg);
    }
    std::vector<double> ferr;
    for (double e : filtered_errors_deg) ferr.push_back(std::abs(e));
    std::ostringstream o;
    o << samples.size() << " frames: |error| median " << Median(err) << " p90 "
      << (err.empty() ? 0.0 : [&] {
           std::sort(err.begin(), err.end());
           return err[err.size() * 9 / 10];
         }())
      << " max " << (err.empty() ? 0.0 : *std::max_element(err.begin(), err.end()))
      << " deg; sigma median " << Median(sig) << " deg; 3 sigma covers " << 100 * Coverage(3)
      << " %; ambiguous " << 100 * FlaggedFraction(&HeadingSample::ambiguous) << " %; flip "
      << 100 * FlaggedFraction(&HeadingSample::likely_flip) << " %; filtered |error| median "
      << Median(ferr) << " max "
      << (ferr.empty() ? 0.0 : *std::max_element(ferr.begin(), ferr.end())) << " deg";
    return o.str();
  }
};

struct Place {
  double x = 0.0, y = 0.0;  // world frame, metres
};

class EngineHeadingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-heading-test-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    engine_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  void Start(const std::string& world, const std::string& bearing) {
    settings_ = DaemonSettings{};
    std::string config = kFastConfig;
    config.replace(config.find("%s"), 2, bearing);
    ASSERT_EQ(ApplyConfigText(config, "fast.conf", &settings_), "");
    settings_.sim.world = world;
    sink_ = std::make_unique<RecordingSink>();
    std::string error;
    auto sim = MakeSimRobot(settings_.sim, &error);
    ASSERT_TRUE(sim) << error;
    auto store = storage::ModelStore::Open(dir_ + "/models-" + bearing + ".db");
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    engine_ = std::make_unique<EngineCore>(settings_.engine, std::move(sim),
                                           std::move(store).value(), sink_.get());
    ASSERT_EQ(engine_->Load(), "");
  }

  proto::Reply Call(proto::Request request) {
    request.set_id(++next_id_);
    std::optional<proto::Reply> reply;
    engine_->Execute(1, request, [&](proto::Reply r) { reply = std::move(r); });
    EXPECT_TRUE(reply.has_value()) << "no reply to " << request.DebugString();
    return reply.value_or(proto::Reply{});
  }

  proto::GoalInfo RunGoal(const proto::StartGoalRequest& goal) {
    proto::Request r;
    *r.mutable_start_goal() = goal;
    const proto::Reply reply = Call(r);
    EXPECT_EQ(reply.status().code(), proto::Status::OK) << reply.status().message();
    if (reply.status().code() != proto::Status::OK) return {};
    const uint64_t id = reply.start_goal().goal_id();
    for (size_t i = sink_->size(), f = 0; f < 30 * 60 * 20; ++f) {
      for (; i < sink_->size(); ++i) {
        const auto& e = sink_->events()[i];
        if (e.has_goal_result() && e.goal_result().goal_id() == id) return e.goal_result();
      }
      if (!engine_->Step()) break;
    }
    ADD_FAILURE() << "no result for goal " << id;
    return {};
  }

  bool Teleport(double x, double y, double heading_deg) {
    proto::Request r;
    r.mutable_sim_teleport()->set_x_m(x);
    r.mutable_sim_teleport()->set_y_m(y);
    r.mutable_sim_teleport()->set_heading_deg(heading_deg);
    return Call(r).status().code() == proto::Status::OK;
  }

  // Calibrates and learns `spots` (world positions; the map frame is the world's shifted to the
  // first spot and turned by the odometry's heading there). Returns the map heading of world
  // heading 0.
  double CalibrateAndLearn(const std::vector<Place>& spots) {
    proto::StartGoalRequest calibrate;
    calibrate.mutable_calibrate();
    EXPECT_EQ(RunGoal(calibrate).state(), proto::GoalInfo::SUCCEEDED);
    double map_from_world_deg = 0.0;
    for (size_t i = 0; i < spots.size(); ++i) {
      EXPECT_TRUE(Teleport(spots[i].x, spots[i].y, 0.0));
      if (i == 0) {
        // No spot yet: the pose's heading is the odometry's, and the first spot is learned in
        // the odometry frame.
        proto::Request r;
        r.mutable_get_status();
        map_from_world_deg = Call(r).get_status().pose().heading_deg();
      }
      proto::StartGoalRequest g;
      g.mutable_learn_spot()->set_name("spot" + std::to_string(i));
      g.mutable_learn_spot()->mutable_position()->set_x_m(spots[i].x - spots[0].x);
      g.mutable_learn_spot()->mutable_position()->set_y_m(spots[i].y - spots[0].y);
      const proto::GoalInfo info = RunGoal(g);
      EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
    }
    return map_from_world_deg;
  }

  // At each place and world heading: carried there, `frames` frames localized with the head
  // sweeping; the frames after the first `skip` are scored (the carry is one the odometry does
  // not see, and the warp's pool keeps a sector seen before it for up to 40 frames).
  HeadingFigures Measure(double map_from_world_deg, const std::vector<Place>& places,
                         const std::vector<double>& headings_deg, int frames, int skip) {
    HeadingFigures fig;
    for (const Place& p : places) {
      for (const double h : headings_deg) {
        if (!Teleport(p.x, p.y, h)) {
          ADD_FAILURE() << "cannot put the robot at (" << p.x << ", " << p.y << ")";
          continue;
        }
        const double truth = h + map_from_world_deg;
        std::optional<proto::PoseEstimate> last;
        for (int f = 0; f < frames; ++f) {
          const size_t from = sink_->size();
          EXPECT_TRUE(engine_->Step());
          for (size_t i = from; i < sink_->size(); ++i) {
            const auto& e = sink_->events()[i];
            if (!e.has_pose()) continue;
            last = e.pose().pose();
            if (f < skip) continue;
            if (!last->measured_heading_valid()) {
              ++fig.frames_without_measurement;
              continue;
            }
            fig.samples.push_back({AngleDiffDeg(last->measured_heading_deg(), truth),
                                   last->measured_heading_sigma_deg(),
                                   last->measured_heading_ambiguous(),
                                   last->measured_heading_likely_flip()});
          }
        }
        if (std::getenv("PANOLOC_HEADING_DEBUG") && last) {
          std::cout << "at " << p.x << " " << p.y << " " << h << ": filtered "
                    << last->filtered_heading_valid() << " "
                    << AngleDiffDeg(last->filtered_heading_deg(), truth) << " std "
                    << last->filtered_heading_std_deg() << " restarts "
                    << last->heading_filter_restarts() << "\n";
        }
        if (last && last->filtered_heading_valid()) {
          fig.filtered_errors_deg.push_back(AngleDiffDeg(last->filtered_heading_deg(), truth));
        }
      }
    }
    return fig;
  }

  std::string dir_;
  DaemonSettings settings_;
  std::unique_ptr<RecordingSink> sink_;
  std::unique_ptr<EngineCore> engine_;
  uint64_t next_id_ = 0;
};

class EngineHeadingMethodTest : public EngineHeadingTest,
                                public ::testing::WithParamInterface<std::string> {};

// Near a spot (on it and up to 0.3 m away, in "tiny" with two spots 0.6 m apart), the reported
// sigma covers the true error of the frame's heading at 3 sigma in at least 90 % of the frames,
// and the stream says which method measured it.
TEST_P(EngineHeadingMethodTest, SigmaCoversTheErrorNearASpot) {
  ASSERT_NO_FATAL_FAILURE(Start("tiny", GetParam()));
  const double map_from_world = CalibrateAndLearn({{0.7, 1.0}, {1.3, 1.0}});
  const HeadingFigures fig =
      Measure(map_from_world, {{0.7, 1.0}, {0.85, 1.1}, {0.6, 0.8}, {1.3, 1.0}, {1.2, 1.25}},
              {0.0, 120.0, 240.0}, 70, 40);
  std::cout << "[ figures  ] " << GetParam() << ": " << fig.Summary() << "\n";
  ASSERT_GE(fig.samples.size(), 300u);
  EXPECT_GE(fig.Coverage(3.0), 0.9) << fig.Summary();
  EXPECT_LE(fig.frames_without_measurement, static_cast<int>(fig.samples.size() / 10));
  proto::Request r;
  r.mutable_get_status();
  EXPECT_EQ(Call(r).get_status().pose().bearing_method(), GetParam());
}

// In a room that looks the same turned by 180 degrees, learned at its centre, the frames at the
// centre see two peaks half a turn apart, nearly equal: the frame's measurement and the spot's
// bearing say so (ambiguous, a likely flip, the other peak about 180 degrees away) with a sigma
// that spans both, instead of a confident heading. (The camera's noise and the learn's
// odometry make the two peaks unequal on about half of the rigid frames; those frames are
// right. The warp's pooled view of about 240 degrees picks the right peak on every frame, with a
// wide sigma.)
TEST_P(EngineHeadingMethodTest, ASymmetricRoomFlagsTheFlip) {
  const std::string world = dir_ + "/symmetric.textproto";
  {
    std::ofstream out(world);
    out << kSymmetricWorld;
  }
  ASSERT_NO_FATAL_FAILURE(Start(world, GetParam()));
  const double map_from_world = CalibrateAndLearn({{1.0, 1.0}});
  const size_t from = sink_->size();
  const HeadingFigures fig = Measure(map_from_world, {{1.0, 1.0}}, {30.0}, 120, 40);
  std::cout << "[ figures  ] " << GetParam() << ": " << fig.Summary() << "\n";
  ASSERT_GE(fig.samples.size(), 70u);
  // Either the frames say they may be flipped, or the method tells the two ways apart and is
  // right on every frame.
  const bool flags = fig.FlaggedFraction(&HeadingSample::likely_flip) >= 0.3;
  double worst = 0.0;
  for (const HeadingSample& s : fig.samples) worst = std::max(worst, std::abs(s.error_deg));
  EXPECT_TRUE(flags || worst < 10.0) << fig.Summary();
  if (GetParam() == "rigid") {
    EXPECT_TRUE(flags) << fig.Summary();
  }
  for (const HeadingSample& s : fig.samples) {
    if (s.ambiguous) {
      EXPECT_GT(s.sigma_deg, 30.0);
    }
    // No confident flip: a frame half a turn off says it may be, or its sigma covers it.
    if (std::abs(s.error_deg) > 90.0) {
      EXPECT_TRUE(s.likely_flip || 3 * s.sigma_deg >= std::abs(s.error_deg))
          << "error " << s.error_deg << " sigma " << s.sigma_deg;
    }
  }
  EXPECT_GE(fig.Coverage(3.0), 0.9) << fig.Summary();
  int flagged = 0, bearings = 0;
  for (size_t i = from; i < sink_->size(); ++i) {
    const auto& e = sink_->events()[i];
    if (!e.has_bearing()) continue;
    for (const auto& b : e.bearing().spots()) {
      if (!b.matched()) continue;
      ++bearings;
      if (b.ambiguous() && b.likely_flip() &&
          std::abs(std::abs(AngleDiffDeg(b.alternative_bearing_deg(), b.bearing_deg())) - 180.0) <
              30.0) {
        ++flagged;
      }
    }
  }
  if (flags) {
    EXPECT_GE(flagged, bearings * 3 / 10) << flagged << " of " << bearings;
  }
}

INSTANTIATE_TEST_SUITE_P(Bearing, EngineHeadingMethodTest, ::testing::Values("rigid", "warp"),
                         [](const auto& info) { return info.param; });

// The living room with one spot at its centre (the demo's target), queried 1-2 m from it: a
// measurement, run with PANOLOC_HEADING_AWAY=1 (about 10 minutes for both methods).
TEST_F(EngineHeadingTest, HeadingsAwayFromTheSpot) {
  const char* env = std::getenv("PANOLOC_HEADING_AWAY");
  const std::string which = env ? env : "";
  if (which != "1" && which != "rigid" && which != "warp") {
    GTEST_SKIP() << "set PANOLOC_HEADING_AWAY=1 (both methods), rigid or warp to run";
  }
  for (const std::string method : {"rigid", "warp"}) {
    if (which != "1" && which != method) continue;
    ASSERT_NO_FATAL_FAILURE(Start("living_room", method));
    const double map_from_world = CalibrateAndLearn({{3.5, 2.2}});
    const std::vector<Place> near = {{3.5, 2.2}, {3.8, 2.2}, {3.5, 2.5}, {3.2, 2.0}};
    const std::vector<Place> away = {{2.5, 2.2}, {4.5, 2.2}, {3.5, 1.2}, {3.5, 3.2},
                                     {2.8, 1.5}, {4.2, 2.9}, {2.8, 2.9}, {4.2, 1.5},
                                     {2.0, 2.2}, {2.3, 3.1}, {4.7, 1.3}};
    const std::vector<double> headings = {0.0, 90.0, 180.0, 270.0};
    const HeadingFigures n = Measure(map_from_world, near, headings, 70, 40);
    std::cout << "[ figures  ] " << method << ", within 0.3 m: " << n.Summary() << "\n";
    const HeadingFigures a = Measure(map_from_world, away, headings, 70, 40);
    std::cout << "[ figures  ] " << method << ", 1-1.5 m: " << a.Summary() << "\n";
    engine_.reset();
  }
}

}  // namespace
}  // namespace panoloc::daemon
