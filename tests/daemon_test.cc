// The real panolocd binary with the fake robot in the world "tiny", driven over loopback by the
// real client library and the real `panoloc` CLI: the demo sequence, restart, every refusal
// path, a client that disconnects mid-goal, two clients at once. Waits are on replies and
// events with timeouts, never sleeps.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

#include "client/client.h"
#include "client/daemon_process.h"
#include "proto/framing.h"
#include "tests/raw_connection.h"
#include "tests/test_support.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::DaemonProcess;
using client::SocketClient;
using tests::MakeTempDir;
using tests::NumberAfter;
using tests::ReadFile;
using tests::RunCommand;
using tests::RunResult;
namespace fs = std::filesystem;

// Fewer views and faster turns than the paper's defaults, so that a whole learn takes about a
// second of wall time in the small world. Most tests exercise the protocol and the state
// machine, not the position method, so this pins the paper's "multi_spot" (its MemorizeTarget
// stands for a second; the default "mcl" turns the robot once) and the plain learning scan (the
// drift smoother fits 60 deg/s scans worse, docs/daemon.md).
constexpr const char* kFastConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 }
go_to { timeout_s: 60 progress_window_s: 20 }
)";

std::string WriteConfig(const std::string& dir, const std::string& extra = "") {
  const std::string path = dir + "/fast.conf";
  std::ofstream(path) << kFastConfig << extra;
  return path;
}

class DaemonTest : public ::testing::Test {
 protected:
  // A data directory with a colour table and two spots ("a", "b"), made once for the suite.
  static void SetUpTestSuite() {
    template_dir_ = new std::string(MakeTempDir("template"));
    std::unique_ptr<DaemonProcess> d;
    ASSERT_TRUE(StartDaemon(*template_dir_, {}, &d).ok());
    std::unique_ptr<SocketClient> c;
    ASSERT_TRUE(ConnectTo(*d, "", &c).ok());
    uint64_t id = 0;
    proto::GoalInfo info;
    ASSERT_TRUE(c->StartCalibrate(&id).ok());
    ASSERT_TRUE(c->WaitGoal(id, 120s, nullptr, &info).ok());
    ASSERT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
    for (auto [name, x] : {std::pair{"a", -0.3}, std::pair{"b", 0.3}}) {
      ASSERT_TRUE(c->SimTeleport(1.0 + x, 1.0, 0.0).ok());
      if (std::string(name) == "a") {
        // The map frame is the odometry frame as spot a's learn starts (odometry is not told
        // of teleports): with no spot yet, the pose heading is the odometry heading, and the
        // true heading is 0, so a world heading H is the map heading H + this.
        proto::GetStatusReply status;
        ASSERT_TRUE(c->GetStatus(&status).ok());
        map_from_world_deg_ = status.pose().heading_deg();
      }
      ASSERT_TRUE(c->StartLearnSpot(name, std::make_pair(x, 0.0), &id).ok());
      ASSERT_TRUE(c->WaitGoal(id, 120s, nullptr, &info).ok());
      ASSERT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
    }
    c.reset();
    EXPECT_EQ(d->Stop(), 0);  // exit status 0 after SIGTERM
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*template_dir_, ec);
    delete template_dir_;
  }

  void TearDown() override {
    clients_.clear();
    daemons_.clear();
    std::error_code ec;
    for (const auto& d : dirs_) fs::remove_all(d, ec);
  }

  // `lockstep` false: the robot's time runs on between requests (for a CLI command that waits
  // for events, e.g. watch).
  static client::Status StartDaemon(const std::string& dir, std::vector<std::string> extra,
                                    std::unique_ptr<DaemonProcess>* out,
                                    const std::string& localization_extra = "",
                                    bool lockstep = true) {
    std::string config = WriteConfig(dir);
    if (!localization_extra.empty()) {
      // Into the fast configuration's localization block (a block may not be given twice).
      std::string text = kFastConfig;
      const std::string pinned = "position_method: \"multi_spot\" ";
      if (localization_extra.find("position_method") != std::string::npos) {
        text.erase(text.find(pinned), pinned.size());
      }
      const std::string key = "localization { ";
      text.insert(text.find(key) + key.size(), localization_extra + " ");
      config = dir + "/extra.conf";
      std::ofstream(config) << text;
    }
    // In lockstep: robot time passes only in goals and in Advance, so every test here gives
    // the same figures on an idle machine and on a loaded one.
    std::vector<std::string> args = {"--data-dir", dir,        "--listen", "127.0.0.1:0",
                                     "--robot",    "sim:tiny", "--config", config};
    if (lockstep) args.push_back("--lockstep");
    args.insert(args.end(), extra.begin(), extra.end());
    return DaemonProcess::Start(PANOLOCD_PATH, args, 30s, out, /*quiet=*/true,
                                dir + "/panolocd.log");
  }

  static client::Status ConnectTo(const DaemonProcess& d, const std::string& token,
                                  std::unique_ptr<SocketClient>* out) {
    client::ConnectOptions o;
    o.host = d.host();
    o.port = d.port();
    o.token = token;
    o.client_name = "daemon_test";
    return SocketClient::Connect(o, out);
  }

  // A fresh data directory: empty, or a copy of the calibrated template with spots a and b.
  std::string NewDir(bool from_template) {
    const std::string dir = MakeTempDir("case");
    dirs_.push_back(dir);
    if (from_template) {
      fs::copy(*template_dir_, dir,
               fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    }
    return dir;
  }

  DaemonProcess* Start(const std::string& dir, std::vector<std::string> extra = {},
                       const std::string& localization_extra = "", bool lockstep = true) {
    std::unique_ptr<DaemonProcess> d;
    auto s = StartDaemon(dir, std::move(extra), &d, localization_extra, lockstep);
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (!s.ok()) return nullptr;
    daemons_.push_back(std::move(d));
    return daemons_.back().get();
  }

  SocketClient* Connect(const DaemonProcess* d, const std::string& token = "") {
    std::unique_ptr<SocketClient> c;
    auto s = ConnectTo(*d, token, &c);
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (!s.ok()) return nullptr;
    clients_.push_back(std::move(c));
    return clients_.back().get();
  }

  // Lets `seconds` of robot time pass, the daemon localizing (its only frames between goals).
  static void Advance(SocketClient* c, double seconds) {
    client::Status s = c->SimAdvance(seconds, 120s);
    ASSERT_TRUE(s.ok()) << s.ToString();
  }

  // Waits until the daemon has a heading estimate against the spots it loaded: a learn before
  // that is refused. Subscribes `c` to POSE.
  // Until the heading filter has settled (15 frames with a filtered heading of at most 5
  // degrees std, the learning.reference_* defaults) the daemon refuses a learn: 30 pose events
  // in a row with such a heading leave a margin.
  static void WaitForHeading(SocketClient* c) {
    ASSERT_TRUE(c->Subscribe({proto::SubscribeRequest::POSE}).ok());
    Advance(c, 4.0);
    int settled = 0;
    ASSERT_TRUE(c->WaitForEvent(
        [&](const proto::Event& ev) {
          if (!ev.has_pose()) return false;
          const auto& p = ev.pose().pose();
          settled =
              p.filtered_heading_valid() && p.filtered_heading_std_deg() <= 5.0 ? settled + 1 : 0;
          return settled >= 30;
        },
        60s))
        << "no settled heading estimate within 60 s";
  }

  std::string Cli(const DaemonProcess* d) {
    return std::string(PANOLOC_PATH) + " --connect " + d->host() + ":" + std::to_string(d->port());
  }

  static std::string* template_dir_;
  static double map_from_world_deg_;  // the template's map heading of world heading 0
  std::vector<std::string> dirs_;
  std::vector<std::unique_ptr<DaemonProcess>> daemons_;  // destroyed after the clients
  std::vector<std::unique_ptr<SocketClient>> clients_;
};

std::string* DaemonTest::template_dir_ = nullptr;
double DaemonTest::map_from_world_deg_ = 0.0;

// Records a figure of the test in its XML report (--gtest_output=xml), at full precision: runs
// on an idle and on a loaded machine can be compared figure by figure.
void Figure(const std::string& key, double value) {
  std::ostringstream s;
  s << std::setprecision(17) << value;
  ::testing::Test::RecordProperty(key, s.str());
}

// a - b wrapped into (-180, 180], degrees.
double AngleDiffDeg(double a, double b) { return std::remainder(a - b, 360.0); }

bool IsState(const proto::Event& e, proto::EngineState s) {
  return e.has_state() && e.state().state() == s;
}

// ---- the whole story ----

struct DemoRun {
  RunResult run;
  double distance = 0.0;   // true final distance from the target, metres
  double kidnapped = 0.0;  // how far the kidnapping put the robot, metres
};

DemoRun RunDemo(const std::string& config, const std::string& extra_args = "") {
  DemoRun d;
  d.run = RunCommand(std::string(PANOLOC_PATH) + " --timeout 120 demo --world tiny --daemon " +
                     PANOLOCD_PATH + " --config " + config + extra_args);
  const std::string& out = d.run.output;
  d.distance = NumberAfter(out, "true distance from the target: ");
  d.kidnapped = NumberAfter(out, "(kidnapped ", out.find("true distance from the target: "));
  for (const char* phase :
       {"phase 1/6: calibrate", "phase 2/6", "phase 3/6", "phase 4/6", "phase 5/6", "phase 6/6"}) {
    EXPECT_NE(out.find(phase), std::string::npos) << phase << "\n" << out;
  }
  EXPECT_NE(out.find("calibrate: succeeded"), std::string::npos) << out;
  for (const char* spot : {"east", "north", "west", "south"}) {
    EXPECT_NE(out.find(std::string("learn-spot ") + spot + ": succeeded"), std::string::npos)
        << out;
  }
  EXPECT_NE(out.find("memorised 'centre'"), std::string::npos) << out;
  EXPECT_NE(out.find("kidnapping"), std::string::npos) << out;
  // One verdict line, and the exit code agrees with it.
  const bool success = out.find("demo: verdict: SUCCESS") != std::string::npos;
  const bool failure = out.find("demo: verdict: FAILURE") != std::string::npos;
  EXPECT_NE(success, failure) << out;
  EXPECT_EQ(d.run.exit_code, success ? 0 : 4) << out;
  return d;
}

// What a user gets with no configuration: the daemon's defaults (mcl, drift-corrected learning
// at 20 deg/s; about 20 s of wall time in "tiny"). Measured in "tiny": 0.067, 0.036 and 0.065 m
// from the target for the fake robot's seeds 1-3, every scan drift-corrected from
// 11-17 loop-closure frames.
TEST_F(DaemonTest, DemoWithTheShippedDefaults) {
  const std::string dir = NewDir(false);
  const std::string config = dir + "/empty.conf";
  std::ofstream(config) << "# every field at its default\n";
  const DemoRun d = RunDemo(config);
  const std::string& out = d.run.output;
  EXPECT_NE(out.find("position method 'mcl'"), std::string::npos) << out;
  for (const char* spot : {"east", "north", "west", "south"}) {
    const auto line = out.find(std::string("learn-spot ") + spot + ": succeeded");
    ASSERT_NE(line, std::string::npos) << out;
    // The learn's result line says its scan was drift-corrected.
    EXPECT_LT(out.find("odometry drift corrected by", line), out.find('\n', line)) << spot << out;
  }
  EXPECT_NE(out.find("demo: verdict: SUCCESS"), std::string::npos) << out;
  ASSERT_FALSE(std::isnan(d.distance)) << out;
  EXPECT_LT(d.distance, 0.15) << out;
  Figure("final_distance_m", d.distance);
}

// The paper's method (the fast config's): the imprinted-target rule walks the robot back toward
// the target. Its accuracy in "tiny" varies with the draw: 0.21, 0.26, 0.07, 0.17, 0.14 and
// 0.14 m for the fake robot's seeds 1-6 (kidnapped 0.36 m away), so the demo's SUCCESS (within
// half the kidnap distance) is not asserted here; the return experiment measures the method's
// accuracy over many trials (docs/results.md).
TEST_F(DaemonTest, DemoWithThePapersMultiSpotMethod) {
  const std::string dir = NewDir(false);
  // A --data-dir that does not exist yet: the demo creates it, keeps it, and the daemon's log is
  // in it.
  const std::string data = dir + "/new/data";
  const DemoRun d = RunDemo(WriteConfig(dir), " --data-dir " + data + " --keep");
  const std::string& out = d.run.output;
  EXPECT_TRUE(fs::exists(data + "/panolocd.log")) << out;
  EXPECT_TRUE(fs::exists(data + "/models.db")) << out;
  EXPECT_NE(out.find("position method 'multi_spot'"), std::string::npos) << out;
  EXPECT_NE(out.find("goto centre: succeeded"), std::string::npos) << out;
  ASSERT_FALSE(std::isnan(d.distance)) << out;
  EXPECT_LT(d.distance, 0.75 * d.kidnapped) << out;
  Figure("final_distance_m", d.distance);
}

TEST_F(DaemonTest, RestartKeepsSpotsColourTableAndTargets) {
  const std::string dir = NewDir(true);
  {
    DaemonProcess* d = Start(dir);
    ASSERT_TRUE(d);
    SocketClient* c = Connect(d);
    ASSERT_TRUE(c);
    ASSERT_TRUE(c->Subscribe({proto::SubscribeRequest::BEARING}).ok());
    // Localizing right away: bearings for both spots.
    Advance(c, 0.5);
    proto::Event e;
    ASSERT_TRUE(c->WaitForEvent([](const proto::Event& ev) { return ev.has_bearing(); }, 30s, &e));
    ASSERT_EQ(e.bearing().spots_size(), 2);
    proto::TargetInfo t;
    ASSERT_TRUE(c->MemorizeTarget("home", false, &t).ok());
    EXPECT_EQ(t.confidences_size(), 2);
    clients_.clear();
    EXPECT_EQ(daemons_.back()->Stop(), 0);
  }
  DaemonProcess* d = Start(dir);
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  proto::GetStatusReply s;
  ASSERT_TRUE(c->GetStatus(&s).ok());
  EXPECT_TRUE(s.calibrated());
  EXPECT_EQ(s.num_spots(), 2u);
  EXPECT_EQ(s.num_targets(), 1u);
  EXPECT_EQ(s.state(), proto::ENGINE_STATE_LOCALIZING);
  EXPECT_EQ(s.matching_policy(), "all");
  EXPECT_EQ(s.position_method(), "multi_spot");  // kFastConfig's
  std::vector<proto::SpotInfo> spots;
  ASSERT_TRUE(c->ListSpots(&spots).ok());
  ASSERT_EQ(spots.size(), 2u);
  EXPECT_EQ(spots[0].name(), "a");
  EXPECT_NEAR(spots[0].x_m(), -0.3, 1e-9);
  std::vector<proto::TargetInfo> targets;
  ASSERT_TRUE(c->ListTargets(&targets).ok());
  ASSERT_EQ(targets.size(), 1u);
  EXPECT_EQ(targets[0].name(), "home");
  // And it localizes against them.
  ASSERT_TRUE(c->Subscribe({proto::SubscribeRequest::POSE}).ok());
  Advance(c, 0.5);
  proto::Event e;
  ASSERT_TRUE(c->WaitForEvent(
      [](const proto::Event& ev) { return ev.has_pose() && ev.pose().pose().valid(); }, 30s, &e));
  // The pose stream carries the filter's covariance and says which method made it.
  const proto::PoseEstimate& pose = e.pose().pose();
  EXPECT_EQ(pose.method(), "multi_spot");
  EXPECT_TRUE(pose.heading_valid());
  EXPECT_GT(pose.x_std_m(), 0.0);
  EXPECT_GT(pose.y_std_m(), 0.0);
  // The spread of the spots' headings: 0 when all matched spots agree on the sector (the
  // drift-corrected models of a and b do on the first frames).
  EXPECT_GE(pose.heading_std_deg(), 0.0);
  EXPECT_TRUE(std::isfinite(pose.heading_std_deg()));
  EXPECT_NEAR(pose.position_std_m(), std::hypot(pose.x_std_m(), pose.y_std_m()), 1e-9);
  Figure("x_std_m", pose.x_std_m());
  Figure("heading_deg", pose.heading_deg());
  EXPECT_LE(std::abs(pose.xy_covariance_m2()), pose.x_std_m() * pose.y_std_m() + 1e-12);
  ASSERT_TRUE(c->GetStatus(&s).ok());
  EXPECT_GT(s.frames(), 0u);
  EXPECT_EQ(s.pose().method(), "multi_spot");
}

// ---- the heading filter and sub-sector bearings ----

// On spot a at a known heading, the heading filter (localization.heading_filter, on by default)
// settles within 2 degrees of the truth and every matched spot's refined bearing has a sigma;
// after a kidnapping to another heading that odometry does not see, the filter detects it
// (PredictiveRatio) and follows within a bounded number of frames.
TEST_F(DaemonTest, FilteredHeadingFollowsTruthAndAKidnapping) {
  const std::string dir = NewDir(true);
  DaemonProcess* d = Start(dir);
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  ASSERT_TRUE(c->Subscribe({proto::SubscribeRequest::BEARING, proto::SubscribeRequest::POSE}).ok());
  Advance(c, 1.0);
  ASSERT_TRUE(c->WaitForEvent([](const proto::Event& ev) { return ev.has_pose(); }, 30s));

  // Teleports the robot onto spot a (world 0.7, 1.0) facing `world_heading_deg` and returns the
  // robot time of the last frame before it: later events are of frames after the teleport.
  auto teleport = [&](double world_heading_deg) {
    EXPECT_TRUE(c->SimTeleport(0.7, 1.0, world_heading_deg).ok());
    proto::SimPose p;
    EXPECT_TRUE(c->SimTruePose(&p).ok());
    return p.time_s();
  };
  struct Frame {
    proto::PoseEstimate pose;
    proto::BearingEvent bearing;
  };
  // The next `n` frames after robot time `after` (bearing and pose of each).
  auto frames = [&](double after, int n) {
    Advance(c, n / 30.0 + 1.0);  // the fake robot's 30 frames a second, and a margin
    std::vector<Frame> out;
    Frame f;
    bool have_bearing = false;
    while (static_cast<int>(out.size()) < n) {
      proto::Event e;
      if (!c->NextEvent(&e, 10s)) {
        ADD_FAILURE() << "no event within 10 s after " << out.size() << " frames";
        break;
      }
      if (e.time_s() <= after) continue;
      if (e.has_bearing()) {
        f.bearing = e.bearing();
        have_bearing = true;
      } else if (e.has_pose() && have_bearing) {
        f.pose = e.pose().pose();
        out.push_back(f);
        have_bearing = false;
      }
    }
    return out;
  };

  // On the spot, facing world 30 degrees.
  constexpr double kFirst = 30.0;
  const auto settled = frames(teleport(kFirst), 45);
  ASSERT_EQ(settled.size(), 45u);
  const double truth1 = kFirst + map_from_world_deg_;
  const Frame& last = settled.back();
  ASSERT_TRUE(last.pose.filtered_heading_valid());
  const double err1 = AngleDiffDeg(last.pose.filtered_heading_deg(), truth1);
  Figure("filtered_heading_error_deg", err1);
  EXPECT_LT(std::abs(err1), 2.0) << "filtered " << last.pose.filtered_heading_deg() << " truth "
                                 << truth1;
  EXPECT_GT(last.pose.filtered_heading_std_deg(), 0.0);
  EXPECT_LT(last.pose.filtered_heading_std_deg(), 5.0);
  // The paper's method keeps its own heading fields.
  EXPECT_EQ(last.pose.method(), "multi_spot");
  EXPECT_TRUE(last.pose.heading_valid());
  int sigmas = 0;
  for (const auto& f : settled) {
    for (const auto& b : f.bearing.spots()) {
      if (!b.matched()) continue;
      EXPECT_GT(b.bearing_sigma_deg(), 0.0) << b.spot_name();
      EXPECT_LE(b.bearing_sigma_deg(), 90.0) << b.spot_name();
      // The refined bearing is the integer one moved by at most half a sector.
      EXPECT_LE(std::abs(AngleDiffDeg(b.refined_bearing_deg(), b.bearing_deg())), 2.25 + 1e-9)
          << b.spot_name();
      ++sigmas;
    }
  }
  EXPECT_GT(sigmas, 45);  // both spots matched on most frames
  // Spot a's axial-parallax fit (API 1.3) on its own spot follows the truth (measured, seed 1:
  // 1.9 degrees off, the filter 1.1; a's model is off by its learning turn's drift).
  auto fitted_a = [](const Frame& f) -> std::optional<double> {
    for (const auto& b : f.bearing.spots()) {
      if (b.spot_name() == "a" && b.matched() && b.fitted_bearing_valid()) {
        EXPECT_GT(b.fitted_bearing_std_deg(), 0.0);
        return b.fitted_bearing_deg();
      }
    }
    return std::nullopt;
  };
  const std::optional<double> fit1 = fitted_a(settled.back());
  ASSERT_TRUE(fit1.has_value());
  EXPECT_LT(std::abs(AngleDiffDeg(*fit1, truth1)), 2.5) << "fitted " << *fit1;
  const Frame* on_a = nullptr;
  for (const auto& b : last.bearing.spots()) {
    if (b.spot_name() == "a" && b.matched()) on_a = &last;
  }
  ASSERT_TRUE(on_a);
  const uint32_t restarts = last.pose.heading_filter_restarts();

  // Kidnapped: turned to world 150 degrees without the odometry knowing. Measured (seed 1):
  // after the kidnapping one restart, then 2.0-3.4 degrees off from the 4th frame on. The learned
  // model itself is off by a few degrees at some headings (odometry drift of the learning turn
  // without drift correction, as the fast config learns).
  constexpr double kSecond = 150.0;
  const double truth2 = kSecond + map_from_world_deg_;
  const auto after = frames(teleport(kSecond), 60);
  ASSERT_EQ(after.size(), 60u);
  // The first frame at which the filter is within 4 degrees and stays there (measured, seed 1:
  // from the 4th frame on it stays 2.0-3.4 degrees off, the learned model's own error at this
  // heading, against 120 degrees before the restart).
  constexpr double kFollowDeg = 4.0;
  int followed_at = -1;
  for (int i = static_cast<int>(after.size()) - 1; i >= 0; --i) {
    const auto& p = after[i].pose;
    if (!p.filtered_heading_valid() ||
        std::abs(AngleDiffDeg(p.filtered_heading_deg(), truth2)) >= kFollowDeg) {
      break;
    }
    followed_at = i;
  }
  std::ostringstream trace;
  for (const auto& f : after) trace << " " << f.pose.filtered_heading_deg();
  EXPECT_GE(followed_at, 0) << "truth " << truth2 << ", filtered:" << trace.str();
  EXPECT_LE(followed_at, 15) << "truth " << truth2 << ", filtered:" << trace.str();
  Figure("followed_at_frame", followed_at);
  Figure("after_kidnap_filtered_heading_deg", after.back().pose.filtered_heading_deg());
  EXPECT_GT(after.back().pose.heading_filter_restarts(), restarts);
  EXPECT_LT(std::abs(AngleDiffDeg(after.back().pose.filtered_heading_deg(), truth2)), kFollowDeg);
  // The fit's 40-frame window holds only frames after the kidnapping by then: the truth again
  // (measured: 1.0 degrees off), not the 120 degrees of the frames before.
  const std::optional<double> fit2 = fitted_a(after.back());
  ASSERT_TRUE(fit2.has_value());
  EXPECT_LT(std::abs(AngleDiffDeg(*fit2, truth2)), 2.5) << "fitted " << *fit2;
}

// Switched off (localization.heading_filter: false): no filtered heading, refined bearings
// still reported.
TEST_F(DaemonTest, HeadingFilterSwitchedOff) {
  const std::string dir = NewDir(true);
  DaemonProcess* d = Start(dir, {}, "heading_filter: false");
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  ASSERT_TRUE(c->Subscribe({proto::SubscribeRequest::BEARING, proto::SubscribeRequest::POSE}).ok());
  Advance(c, 2.0);
  proto::Event e;
  ASSERT_TRUE(c->WaitForEvent(
      [](const proto::Event& ev) { return ev.has_pose() && ev.pose().pose().heading_valid(); }, 30s,
      &e));
  EXPECT_FALSE(e.pose().pose().filtered_heading_valid());
  EXPECT_EQ(e.pose().pose().heading_filter_restarts(), 0u);
  ASSERT_TRUE(c->WaitForEvent(
      [](const proto::Event& ev) {
        return ev.has_bearing() && ev.bearing().spots_size() > 0 && ev.bearing().spots(0).matched();
      },
      30s, &e));
  EXPECT_GT(e.bearing().spots(0).bearing_sigma_deg(), 0.0);
  Figure("bearing_sigma_deg", e.bearing().spots(0).bearing_sigma_deg());
}

// ---- refusals ----

TEST_F(DaemonTest, LearnBeforeCalibrateIsRefused) {
  DaemonProcess* d = Start(NewDir(false));
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  uint64_t id = 0;
  auto s = c->StartLearnSpot("kitchen", std::nullopt, &id);
  EXPECT_EQ(s.code, proto::Status::FAILED_PRECONDITION) << s.ToString();
  EXPECT_NE(s.message.find("calibrate"), std::string::npos) << s.message;
  proto::GetStatusReply st;
  ASSERT_TRUE(c->GetStatus(&st).ok());
  EXPECT_EQ(st.state(), proto::ENGINE_STATE_IDLE);
  proto::TargetInfo t;
  EXPECT_EQ(c->MemorizeTarget("t", false, &t).code, proto::Status::FAILED_PRECONDITION);
}

TEST_F(DaemonTest, RequestRefusalsHaveClearCodes) {
  DaemonProcess* d = Start(NewDir(true));
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  uint64_t id = 0;
  EXPECT_EQ(c->StartGoto("nowhere", &id).code, proto::Status::NOT_FOUND);
  EXPECT_EQ(c->StartGoto("", &id).code, proto::Status::INVALID_ARGUMENT);
  EXPECT_EQ(c->StartLearnSpot("a", std::nullopt, &id).code, proto::Status::ALREADY_EXISTS);
  EXPECT_EQ(c->StartLearnSpot("", std::nullopt, &id).code, proto::Status::INVALID_ARGUMENT);
  EXPECT_EQ(c->StartLearnSpot("bad\nname", std::nullopt, &id).code,
            proto::Status::INVALID_ARGUMENT);
  EXPECT_EQ(c->CancelGoal(12345).code, proto::Status::NOT_FOUND);
  EXPECT_EQ(c->GetGoalResult(12345, nullptr).code, proto::Status::NOT_FOUND);
  EXPECT_EQ(c->ForgetSpot("nope").code, proto::Status::NOT_FOUND);
  EXPECT_EQ(c->RenameSpot("a", "b").code, proto::Status::ALREADY_EXISTS);
  EXPECT_EQ(c->ForgetTarget("nope").code, proto::Status::NOT_FOUND);
  EXPECT_EQ(c->ClearFault().code, proto::Status::FAILED_PRECONDITION);
  proto::SpotInfo info;
  auto s = c->ImportSpot("this is not a spot file", "", &info);
  EXPECT_TRUE(s.code == proto::Status::INVALID_ARGUMENT || s.code == proto::Status::DATA_LOSS)
      << s.ToString();
  // A goal while another runs.
  ASSERT_TRUE(c->StartCalibrate(&id).ok());
  uint64_t other = 0;
  s = c->StartLearnSpot("c", std::nullopt, &other);
  EXPECT_EQ(s.code, proto::Status::FAILED_PRECONDITION) << s.ToString();
  EXPECT_NE(s.message.find("busy"), std::string::npos);
  EXPECT_EQ(c->ForgetSpot("a").code, proto::Status::FAILED_PRECONDITION);
  ASSERT_TRUE(c->CancelGoal(id).ok());
  proto::GoalInfo result;
  ASSERT_TRUE(c->WaitGoal(id, 30s, nullptr, &result).ok());
  EXPECT_EQ(result.state(), proto::GoalInfo::CANCELED);
  // Exactly one result: asking again gives the same, canceling again is refused.
  proto::GoalInfo again;
  ASSERT_TRUE(c->GetGoalResult(id, &again).ok());
  EXPECT_EQ(again.state(), proto::GoalInfo::CANCELED);
  EXPECT_EQ(c->CancelGoal(id).code, proto::Status::FAILED_PRECONDITION);
  // The stored colour table survived the canceled calibration.
  proto::GetStatusReply st;
  ASSERT_TRUE(c->GetStatus(&st).ok());
  EXPECT_TRUE(st.calibrated());
  EXPECT_EQ(st.state(), proto::ENGINE_STATE_LOCALIZING);
}

TEST_F(DaemonTest, ProtocolRefusalsKeepTheDaemonUp) {
  DaemonProcess* d = Start(NewDir(false), {"--require-token"});
  ASSERT_TRUE(d);
  std::ifstream in(dirs_.back() + "/token");
  std::string token;
  std::getline(in, token);
  ASSERT_GE(token.size(), 32u);
  EXPECT_EQ(fs::status(dirs_.back() + "/token").permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write);
  // The `token` command shows the same token (alone with `token token`, for scripts).
  RunResult tr = RunCommand(std::string(PANOLOCD_PATH) + " token --data-dir " + dirs_.back());
  EXPECT_EQ(tr.exit_code, 0);
  EXPECT_EQ(tr.output.rfind("token        " + token + "\nfingerprint  ", 0), 0u) << tr.output;
  tr = RunCommand(std::string(PANOLOCD_PATH) + " token token --data-dir " + dirs_.back());
  EXPECT_EQ(tr.exit_code, 0);
  EXPECT_EQ(tr.output, token + "\n");

  std::unique_ptr<SocketClient> c;
  EXPECT_EQ(ConnectTo(*d, "", &c).code, proto::Status::UNAUTHENTICATED);
  EXPECT_EQ(ConnectTo(*d, "bad-token", &c).code, proto::Status::UNAUTHENTICATED);
  {
    testing::RawConnection raw(d->host(), d->port());
    auto reply = raw.Hello(2, 0, token);
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status().code(), proto::Status::FAILED_PRECONDITION);
    EXPECT_TRUE(raw.WaitClosed());
  }
  {
    testing::RawConnection raw(d->host(), d->port());
    auto reply = raw.Hello(1, 0, token);
    ASSERT_TRUE(reply);
    ASSERT_EQ(reply->status().code(), proto::Status::OK);
    // Garbage in a frame: INVALID_ARGUMENT, the session goes on.
    ASSERT_TRUE(raw.SendBytes(std::string("\x04\xde\xad\xbe\xef", 5)));
    reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status().code(), proto::Status::INVALID_ARGUMENT);
    // An unknown request type: UNIMPLEMENTED.
    ASSERT_TRUE(raw.SendBytes(std::string("\x07\x0a\x05\x08\x03\xba\x3e\x00", 8)));
    reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->id(), 3u);
    EXPECT_EQ(reply->status().code(), proto::Status::UNIMPLEMENTED);
    // An oversized frame: RESOURCE_EXHAUSTED, closed.
    std::string prefix;
    wire::AppendVarint(wire::kMaxFrameBytes + 1, &prefix);
    ASSERT_TRUE(raw.SendBytes(prefix + std::string(1000, 'x')));
    reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status().code(), proto::Status::RESOURCE_EXHAUSTED);
    EXPECT_TRUE(raw.WaitClosed());
  }
  // Still serving.
  SocketClient* ok = Connect(d, token);
  ASSERT_TRUE(ok);
  EXPECT_TRUE(ok->GetStatus(nullptr).ok());
}

// ---- goals and sessions ----

TEST_F(DaemonTest, ClientThatDisconnectsMidGoalCanFetchTheResultLater) {
  DaemonProcess* d = Start(NewDir(true));
  ASSERT_TRUE(d);
  uint64_t id = 0;
  {
    std::unique_ptr<SocketClient> a;
    ASSERT_TRUE(ConnectTo(*d, "", &a).ok());
    WaitForHeading(a.get());
    ASSERT_TRUE(a->StartLearnSpot("c", std::make_pair(0.0, 0.3), &id).ok());
    // Wait for the first progress event, then vanish.
    ASSERT_TRUE(a->WaitForEvent([](const proto::Event& e) { return e.has_goal_progress(); }, 30s));
  }
  SocketClient* b = Connect(d);
  ASSERT_TRUE(b);
  ASSERT_TRUE(b->Subscribe({proto::SubscribeRequest::GOALS}).ok());
  proto::GoalInfo info;
  ASSERT_TRUE(b->GetGoalResult(id, &info).ok());
  if (info.state() == proto::GoalInfo::EXECUTING) {
    proto::Event e;
    ASSERT_TRUE(b->WaitForEvent(
        [&](const proto::Event& ev) {
          return ev.has_goal_result() && ev.goal_result().goal_id() == id;
        },
        60s, &e));
    info = e.goal_result();
  }
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  EXPECT_EQ(info.spot().name(), "c");
  std::vector<proto::SpotInfo> spots;
  ASSERT_TRUE(b->ListSpots(&spots).ok());
  EXPECT_EQ(spots.size(), 3u);
}

TEST_F(DaemonTest, TwoClientsAtOnce) {
  DaemonProcess* d = Start(NewDir(true));
  ASSERT_TRUE(d);
  SocketClient* watcher = Connect(d);
  SocketClient* driver = Connect(d);
  ASSERT_TRUE(watcher && driver);
  ASSERT_TRUE(watcher
                  ->Subscribe({proto::SubscribeRequest::STATE, proto::SubscribeRequest::GOALS,
                               proto::SubscribeRequest::BEARING})
                  .ok());
  proto::GetStatusReply st;
  ASSERT_TRUE(watcher->GetStatus(&st).ok());
  EXPECT_EQ(st.sessions(), 2u);
  uint64_t id = 0;
  WaitForHeading(driver);
  ASSERT_TRUE(driver->StartLearnSpot("c", std::make_pair(0.0, -0.3), &id).ok());
  // The watcher cannot start another goal meanwhile, but sees this one's progress and states.
  uint64_t other = 0;
  EXPECT_EQ(watcher->StartCalibrate(&other).code, proto::Status::FAILED_PRECONDITION);
  ASSERT_TRUE(watcher->WaitForEvent(
      [](const proto::Event& e) { return IsState(e, proto::ENGINE_STATE_LEARNING); }, 30s));
  ASSERT_TRUE(watcher->WaitForEvent(
      [&](const proto::Event& e) {
        return e.has_goal_progress() && e.goal_progress().goal_id() == id;
      },
      30s));
  proto::GoalInfo info;
  ASSERT_TRUE(driver->WaitGoal(id, 60s, nullptr, &info).ok());
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  Advance(driver, 0.5);
  ASSERT_TRUE(watcher->WaitForEvent(
      [](const proto::Event& e) { return IsState(e, proto::ENGINE_STATE_LOCALIZING); }, 30s));
  proto::Event e;
  ASSERT_TRUE(
      watcher->WaitForEvent([](const proto::Event& ev) { return ev.has_bearing(); }, 30s, &e));
  EXPECT_EQ(e.bearing().spots_size(), 3);  // every spot matched every frame
  Figure("bearing_deg", e.bearing().spots(0).bearing_deg());
}

TEST_F(DaemonTest, GotoSpotMemorizedTargetExportImportRename) {
  DaemonProcess* d = Start(NewDir(true));
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  // Go to a spot, with progress.
  ASSERT_TRUE(c->SimTeleport(1.0, 1.0, 90.0).ok());
  uint64_t id = 0;
  ASSERT_TRUE(c->StartGoto("b", &id).ok());
  int progress = 0;
  proto::GoalInfo info;
  ASSERT_TRUE(c->WaitGoal(
                   id, 120s, [&](const proto::GoalProgress&) { ++progress; }, &info)
                  .ok());
  EXPECT_TRUE(info.state() == proto::GoalInfo::SUCCEEDED ||
              info.state() == proto::GoalInfo::ABORTED)
      << info.reason();
  EXPECT_FALSE(info.reason().empty());
  // The paper's method has no final approach (position_method "mcl" only).
  EXPECT_EQ(info.reason().find("final-approach"), std::string::npos) << info.reason();
  EXPECT_EQ(info.go_to().final_steps(), 0);
  EXPECT_GT(progress, 0);
  Figure("goto_progress_events", progress);
  Figure("goto_end_time_s", info.end_time_s());
  // Export, forget, import under another name.
  std::string file;
  ASSERT_TRUE(c->ExportSpot("a", &file).ok());
  EXPECT_EQ(file.substr(0, 8), "PANOSPOT");
  ASSERT_TRUE(c->ForgetSpot("a").ok());
  proto::SpotInfo spot;
  ASSERT_TRUE(c->ImportSpot(file, "a2", &spot).ok());
  EXPECT_EQ(spot.name(), "a2");
  EXPECT_NEAR(spot.x_m(), -0.3, 1e-9);
  EXPECT_EQ(c->ImportSpot(file, "a2", &spot).code, proto::Status::ALREADY_EXISTS);
  ASSERT_TRUE(c->RenameSpot("a2", "left").ok());
  std::vector<proto::SpotInfo> spots;
  ASSERT_TRUE(c->ListSpots(&spots).ok());
  ASSERT_EQ(spots.size(), 2u);
  EXPECT_EQ(spots[1].name(), "left");
  // Memorize, rename, and the target is a goto destination.
  proto::TargetInfo t;
  ASSERT_TRUE(c->MemorizeTarget("sofa", false, &t).ok());
  EXPECT_EQ(c->MemorizeTarget("sofa", false, &t).code, proto::Status::ALREADY_EXISTS);
  ASSERT_TRUE(c->MemorizeTarget("sofa", true, &t).ok());
  ASSERT_TRUE(c->RenameTarget("sofa", "couch").ok());
  ASSERT_TRUE(c->StartGoto("couch", &id).ok());
  ASSERT_TRUE(c->CancelGoal(id).ok());
  ASSERT_TRUE(c->WaitGoal(id, 30s, nullptr, &info).ok());
  EXPECT_TRUE(info.state() == proto::GoalInfo::CANCELED ||
              info.state() == proto::GoalInfo::SUCCEEDED);
  // True pose after a teleport.
  ASSERT_TRUE(c->SimTeleport(0.7, 1.2, -45.0).ok());
  proto::SimPose pose;
  ASSERT_TRUE(c->SimTruePose(&pose).ok());
  EXPECT_NEAR(pose.x_m(), 0.7, 1e-9);
  EXPECT_NEAR(pose.heading_deg(), -45.0, 1e-9);
}

// With mcl, MemorizeTarget turns the robot once in place and stores the position estimate per
// view direction; the target keeps them over a restart, and the paper's method memorises one
// position without turning.
TEST_F(DaemonTest, MemorizeWithMclTurnsOnceAndKeepsTheViewDirections) {
  const std::string dir = NewDir(true);
  {
    DaemonProcess* d = Start(dir, {}, "position_method: \"mcl\"");
    ASSERT_TRUE(d);
    SocketClient* c = Connect(d);
    ASSERT_TRUE(c);
    ASSERT_TRUE(c->SimTeleport(1.0, 1.0, 30.0).ok());
    proto::GetStatusReply before, after;
    ASSERT_TRUE(c->GetStatus(&before).ok());
    proto::TargetInfo t;
    ASSERT_TRUE(c->MemorizeTarget("here", false, &t).ok());
    ASSERT_TRUE(c->GetStatus(&after).ok());
    // A full turn at 20 degrees per second after the settling third of the 30 frames.
    EXPECT_GE(after.robot_time_s() - before.robot_time_s(), 18.0);
    proto::SimPose pose;
    ASSERT_TRUE(c->SimTruePose(&pose).ok());
    EXPECT_NEAR(AngleDiffDeg(pose.heading_deg(), 30.0), 0.0, 25.0);  // about once round
    ASSERT_TRUE(t.pose().valid());
    // 12 view directions times 2 head sweep directions; a full turn with the head sweeping
    // fills most of them.
    EXPECT_GE(t.num_views(), 16u);
    Figure("memorized_views", t.num_views());
    Figure("memorized_x_m", t.pose().x_m());
    EXPECT_LE(t.num_views(), 24u);
  }
  daemons_.clear();
  clients_.clear();
  DaemonProcess* d = Start(dir);  // multi_spot
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  std::vector<proto::TargetInfo> targets;
  ASSERT_TRUE(c->ListTargets(&targets).ok());
  ASSERT_EQ(targets.size(), 1u);
  EXPECT_GE(targets[0].num_views(), 16u);
  proto::GetStatusReply before, after;
  ASSERT_TRUE(c->GetStatus(&before).ok());
  proto::TargetInfo t;
  ASSERT_TRUE(c->MemorizeTarget("still", false, &t).ok());
  ASSERT_TRUE(c->GetStatus(&after).ok());
  EXPECT_LT(after.robot_time_s() - before.robot_time_s(), 5.0);
  EXPECT_EQ(t.num_views(), 0u);
}

// ---- the CLI ----

// A configuration the daemon refuses: the demo's message says what the daemon said (its
// messages go to the log file, not to the terminal), so the user sees the bad key at once.
TEST_F(DaemonTest, DemoWithABadConfigurationKeySaysWhichKey) {
  const std::string dir = NewDir(false);
  const std::string path = dir + "/bad.conf";
  std::ofstream(path) << "go_to { final_steps: 2 bogus_key: 3 }\n";
  const RunResult r =
      RunCommand(std::string(PANOLOC_PATH) + " demo --world tiny --daemon " + PANOLOCD_PATH +
                 " --config " + path + " --data-dir " + dir + "/data");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("did not come up: panolocd: " + path), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("bogus_key"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("see its messages above"), std::string::npos) << r.output;
}

TEST_F(DaemonTest, CliExitCodes) {
  const std::string cli = PANOLOC_PATH;
  EXPECT_EQ(RunCommand(cli + " --help").exit_code, 0);
  EXPECT_EQ(RunCommand(cli + " learn-spot --help").exit_code, 0);
  EXPECT_EQ(RunCommand(cli + " bogus").exit_code, 1);
  EXPECT_EQ(RunCommand(cli + " learn-spot").exit_code, 1);
  EXPECT_EQ(RunCommand(cli + " --connect 127.0.0.1:1 status").exit_code, 2);
  // Not in lockstep: `watch` waits for the events of frames the daemon takes on its own.
  DaemonProcess* d = Start(NewDir(true), {}, "", /*lockstep=*/false);
  ASSERT_TRUE(d);
  RunResult r = RunCommand(Cli(d) + " status");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("localizing"), std::string::npos) << r.output;
  r = RunCommand(Cli(d) + " spots");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("a "), std::string::npos) << r.output;
  EXPECT_EQ(RunCommand(Cli(d) + " goto nowhere").exit_code, 3);
  r = RunCommand(Cli(d) + " watch --json --count 3 --topics bearing,pose");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("\"sequence\""), std::string::npos) << r.output;
  r = RunCommand(Cli(d) + " sim teleport 1.2 0.9 30");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("x 1.200"), std::string::npos) << r.output;
  const std::string file = dirs_.back() + "/a.spot";
  EXPECT_EQ(RunCommand(Cli(d) + " export a " + file).exit_code, 0);
  EXPECT_EQ(RunCommand(Cli(d) + " import " + file).exit_code, 3);  // the name exists
  EXPECT_EQ(RunCommand(Cli(d) + " import " + file + " --name a3").exit_code, 0);
}

TEST_F(DaemonTest, DaemonRejectsBadFlagsAndConfig) {
  const std::string daemon = PANOLOCD_PATH;
  EXPECT_EQ(RunCommand(daemon + " --help").exit_code, 0);
  EXPECT_EQ(RunCommand(daemon + " --bogus").exit_code, 1);
  EXPECT_EQ(RunCommand(daemon + " --listen nonsense").exit_code, 1);
  EXPECT_EQ(RunCommand(daemon + " --robot marsrover").exit_code, 1);
  const std::string dir = NewDir(false);
  { std::ofstream(dir + "/bad.conf") << "learning { min_views_per_sektor: 3 }\n"; }
  RunResult r = RunCommand(daemon + " --data-dir " + dir + " --config " + dir + "/bad.conf");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("min_views_per_sektor"), std::string::npos) << r.output;
  { std::ofstream(dir + "/bad2.conf") << "go_to { arrival_radius_m: -1 }\n"; }
  r = RunCommand(daemon + " --data-dir " + dir + " --config " + dir + "/bad2.conf");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("arrival_radius_m"), std::string::npos) << r.output;
  { std::ofstream(dir + "/bad3.conf") << "localization { position_method: \"kalman\" }\n"; }
  r = RunCommand(daemon + " --data-dir " + dir + " --config " + dir + "/bad3.conf");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("localization.position_method"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"mcl\""), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"multi_spot\""), std::string::npos) << r.output;
  r = RunCommand(daemon + " --data-dir " + dir + " --robot sim:atlantis --listen 127.0.0.1:0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("atlantis"), std::string::npos) << r.output;
  // A robot over the link runs in its own time.
  r = RunCommand(daemon + " --data-dir " + dir + " --robot link:127.0.0.1:0 --lockstep");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("lockstep"), std::string::npos) << r.output;
}

// In lockstep the robot's time stands still between goals and passes only in goals and in
// SimAdvance: requests in between all land on the same frame.
TEST_F(DaemonTest, LockstepTimePassesOnlyInGoalsAndAdvance) {
  DaemonProcess* d = Start(NewDir(true));
  ASSERT_TRUE(d);
  SocketClient* c = Connect(d);
  ASSERT_TRUE(c);
  proto::GetStatusReply before, after;
  ASSERT_TRUE(c->GetStatus(&before).ok());
  for (int i = 0; i < 20; ++i) {
    std::vector<proto::SpotInfo> spots;
    ASSERT_TRUE(c->ListSpots(&spots).ok());
  }
  ASSERT_TRUE(c->GetStatus(&after).ok());
  EXPECT_EQ(after.frames(), before.frames());
  EXPECT_EQ(after.robot_time_s(), before.robot_time_s());
  // Two robot seconds: 60 frames of the fake robot, each localized.
  proto::SimPose pose;
  ASSERT_TRUE(c->SimAdvance(2.0, 120s, &pose).ok());
  ASSERT_TRUE(c->GetStatus(&after).ok());
  EXPECT_GE(after.robot_time_s() - before.robot_time_s(), 2.0);
  EXPECT_LT(after.robot_time_s() - before.robot_time_s(), 2.0 + 0.05);
  EXPECT_NEAR(pose.time_s(), after.robot_time_s(), 1e-9);
  EXPECT_GE(after.frames() - before.frames(), 60u);
  Figure("advance_frames", after.frames() - before.frames());
  Figure("advanced_x_m", after.pose().x_m());
  EXPECT_TRUE(after.pose().valid());
  // Refused: no time, or more than an hour.
  EXPECT_EQ(c->SimAdvance(0.0, 10s).code, proto::Status::INVALID_ARGUMENT);
  EXPECT_EQ(c->SimAdvance(4000.0, 10s).code, proto::Status::INVALID_ARGUMENT);
  // The CLI's form.
  const RunResult r = RunCommand(Cli(d) + " sim advance 0.5");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("true pose"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace panoloc
