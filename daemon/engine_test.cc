// The engine in process, on the fake robot in "tiny", with a robot wrapper the test controls
// (a camera that can be covered), for the paths a separate daemon process cannot reach without
// racing it. Waits are on replies and events with timeouts, never sleeps.

#include "daemon/engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <future>
#include <mutex>
#include <numbers>
#include <string>
#include <vector>

#include "daemon/config.h"
#include "daemon/robot.h"
#include "storage/model_store.h"

namespace panoloc::daemon {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

// tests/daemon_test.cc's fast configuration: a learn takes about a second of wall time here.
constexpr const char* kFastConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 }
)";

// The fake robot, whose view the test can take away: then every frame reports the neck tilted
// 80 degrees down (its limit), so that no part of the image lies above the kinematic horizon,
// no sector is seen and no spot can match. (A flat grey image would not do: its sectors show
// one colour class and still align, weakly.)
class CoverableRobot : public Robot {
 public:
  explicit CoverableRobot(std::unique_ptr<Robot> robot) : robot_(std::move(robot)) {}
  void set_covered(bool covered) { covered_ = covered; }

  std::string Describe() const override { return robot_->Describe(); }
  core::CameraIntrinsics intrinsics() const override { return robot_->intrinsics(); }
  double readout_time_s() const override { return robot_->readout_time_s(); }
  double frame_period_s() const override { return robot_->frame_period_s(); }
  RobotFrame NextFrame() override {
    RobotFrame f = robot_->NextFrame();
    if (covered_) f.joints.neck_tilt = -80.0 * std::numbers::pi / 180.0;
    return f;
  }
  void SetHead(const HeadCommand& c) override { robot_->SetHead(c); }
  void SetBody(const BodyCommand& c) override { robot_->SetBody(c); }
  void SetCamera(const CameraSettings& s) override { robot_->SetCamera(s); }
  SimulatorControl* simulator() override { return robot_->simulator(); }

 private:
  std::unique_ptr<Robot> robot_;
  std::atomic<bool> covered_{false};
};

// Keeps every event; WaitFor blocks until one satisfies a predicate (or the timeout).
class RecordingSink : public EventSink {
 public:
  void Publish(proto::Event event, uint64_t) override {
    std::lock_guard<std::mutex> lock(mutex_);
    events_.push_back(std::move(event));
    cv_.notify_all();
  }
  // The first event from index `from` on that satisfies `pred`; false on timeout. `*next` is
  // the index after it.
  bool WaitFor(const std::function<bool(const proto::Event&)>& pred, size_t from, size_t* next,
               std::chrono::seconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    size_t i = from;
    return cv_.wait_for(lock, timeout, [&] {
      for (; i < events_.size(); ++i) {
        if (pred(events_[i])) {
          *next = i + 1;
          return true;
        }
      }
      return false;
    });
  }
  size_t size() {
    std::lock_guard<std::mutex> lock(mutex_);
    return events_.size();
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<proto::Event> events_;
};

class EngineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-engine-test-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    ASSERT_EQ(ApplyConfigText(kFastConfig, "fast.conf", &settings_), "");
    settings_.sim.world = "tiny";
  }
  void TearDown() override {
    if (engine_) engine_->Stop();
    engine_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Starts an engine on the store in dir_ and a fresh fake robot; returns the robot wrapper.
  CoverableRobot* StartEngine(bool covered) {
    if (engine_) engine_->Stop();
    engine_.reset();
    sink_ = std::make_unique<RecordingSink>();
    std::string error;
    auto sim = MakeSimRobot(settings_.sim, &error);
    EXPECT_TRUE(sim) << error;
    if (!sim) return nullptr;
    auto robot = std::make_unique<CoverableRobot>(std::move(sim));
    robot->set_covered(covered);
    CoverableRobot* raw = robot.get();
    auto store = storage::ModelStore::Open(dir_ + "/models.db");
    EXPECT_TRUE(store.ok()) << store.status().ToString();
    if (!store.ok()) return nullptr;
    engine_ = std::make_unique<Engine>(settings_.engine, std::move(robot), std::move(store).value(),
                                       sink_.get());
    EXPECT_EQ(engine_->Start(), "");
    return raw;
  }

  proto::Reply Call(proto::Request request) {
    request.set_id(++next_id_);
    auto promise = std::make_shared<std::promise<proto::Reply>>();
    auto reply = promise->get_future();
    engine_->Handle(1, request, [promise](proto::Reply r) { promise->set_value(std::move(r)); });
    if (reply.wait_for(30s) != std::future_status::ready) {
      ADD_FAILURE() << "no reply within 30 s to " << request.DebugString();
      return {};
    }
    return reply.get();
  }

  // Starts a goal and waits for its result event (a living-room learn takes over 120 s of wall
  // time under AddressSanitizer, about 5 s in Release).
  proto::GoalInfo RunGoal(const proto::StartGoalRequest& goal) {
    proto::Request r;
    *r.mutable_start_goal() = goal;
    const proto::Reply reply = Call(r);
    EXPECT_EQ(reply.status().code(), proto::Status::OK) << reply.status().message();
    const uint64_t id = reply.start_goal().goal_id();
    size_t next = 0;
    proto::GoalInfo info;
    const bool done = sink_->WaitFor(
        [&](const proto::Event& e) {
          if (!e.has_goal_result() || e.goal_result().goal_id() != id) return false;
          info = e.goal_result();
          return true;
        },
        0, &next, 600s);
    EXPECT_TRUE(done) << "no result for goal " << id << " within 600 s";
    return info;
  }

  static proto::StartGoalRequest Learn(const std::string& name, double x, double y) {
    proto::StartGoalRequest g;
    g.mutable_learn_spot()->set_name(name);
    g.mutable_learn_spot()->mutable_position()->set_x_m(x);
    g.mutable_learn_spot()->mutable_position()->set_y_m(y);
    return g;
  }

  std::vector<std::string> SpotNames() {
    proto::Request r;
    r.mutable_list_spots();
    const proto::Reply reply = Call(r);
    std::vector<std::string> names;
    for (const auto& s : reply.spots().spots()) names.push_back(s.name());
    return names;
  }

  std::string dir_;
  DaemonSettings settings_;
  std::unique_ptr<RecordingSink> sink_;
  std::unique_ptr<Engine> engine_;
  uint64_t next_id_ = 0;
};

// After a restart the engine knows its heading against the stored spots only once a frame has
// matched one. A learn before that would build the new model in heading 0 of the new odometry
// frame (turned against the map), so it is refused up front, and nothing is stored; once the
// camera sees again and a frame matched, the same learn succeeds.
TEST_F(EngineTest, LearnBeforeAnyHeadingAfterARestartIsRefused) {
  ASSERT_TRUE(StartEngine(false));
  proto::StartGoalRequest calibrate;
  calibrate.mutable_calibrate();
  ASSERT_EQ(RunGoal(calibrate).state(), proto::GoalInfo::SUCCEEDED);
  const proto::GoalInfo a = RunGoal(Learn("a", 0.0, 0.0));
  ASSERT_EQ(a.state(), proto::GoalInfo::SUCCEEDED) << a.reason();

  // Restarted with the camera covered: it localizes (bearing events) but nothing matches.
  CoverableRobot* robot = StartEngine(true);
  ASSERT_TRUE(robot);
  auto bearing = [](bool want_match) {
    return [want_match](const proto::Event& e) {
      if (!e.has_bearing()) return false;
      bool matched = false;
      for (const auto& s : e.bearing().spots()) matched = matched || s.matched();
      return matched == want_match;
    };
  };
  size_t next = 0;
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(sink_->WaitFor(bearing(false), next, &next, 30s)) << "no unmatched frame";
  }
  ASSERT_FALSE(sink_->WaitFor(bearing(true), 0, &next, 0s)) << "a covered frame matched";
  proto::Request learn;
  *learn.mutable_start_goal() = Learn("b", 0.3, 0.0);
  const proto::Reply refused = Call(learn);
  EXPECT_EQ(refused.status().code(), proto::Status::FAILED_PRECONDITION)
      << refused.status().message();
  EXPECT_NE(
      refused.status().message().find("no heading estimate yet against the 1 spot learned before"),
      std::string::npos)
      << refused.status().message();
  EXPECT_EQ(SpotNames(), std::vector<std::string>{"a"});

  // Carried 0.3 m along the map's x axis (spot a's frame, the start pose), without a turn;
  // uncovered: once a frame matched, the learn goes ahead.
  proto::Request pose;
  pose.mutable_sim_true_pose();
  const proto::SimPose start = Call(pose).sim_pose();
  proto::Request carry;
  const double h = start.heading_deg() * std::numbers::pi / 180.0;
  carry.mutable_sim_teleport()->set_x_m(start.x_m() + 0.3 * std::cos(h));
  carry.mutable_sim_teleport()->set_y_m(start.y_m() + 0.3 * std::sin(h));
  carry.mutable_sim_teleport()->set_heading_deg(start.heading_deg());
  ASSERT_EQ(Call(carry).status().code(), proto::Status::OK);
  robot->set_covered(false);
  const size_t from = sink_->size();
  ASSERT_TRUE(sink_->WaitFor(bearing(true), from, &next, 30s)) << "no frame matched";
  const proto::GoalInfo b = RunGoal(Learn("b", 0.3, 0.0));
  EXPECT_EQ(b.state(), proto::GoalInfo::SUCCEEDED) << b.reason();
  EXPECT_EQ(SpotNames(), (std::vector<std::string>{"a", "b"}));
}

// A spot learned after the robot was carried and turned on the way, which its odometry did not
// see, with two spots learned before (so the MCL has sector depths): the scan's heading fitted
// at the spot's position finds the turn, and the model is rebuilt at the fitted heading, so the
// spot's own bearing is the true heading; a spot learned without a turn is left as it was. The
// living room with the shipped defaults (mcl, drift-corrected scans at 20 deg/s), the spots of
// the README's demo: in "tiny", a bare 2 m box, the fit does not lead by enough to count (0.5
// nats a frame) and the check falls back to the frames' votes.
TEST_F(EngineTest, LearnAfterAnUnseenTurnIsCorrected) {
  settings_ = DaemonSettings{};
  settings_.sim.world = "living_room";
  ASSERT_TRUE(StartEngine(false));
  proto::StartGoalRequest calibrate;
  calibrate.mutable_calibrate();
  ASSERT_EQ(RunGoal(calibrate).state(), proto::GoalInfo::SUCCEEDED);
  auto teleport = [&](double x, double y, double heading_deg) {
    proto::Request r;
    r.mutable_sim_teleport()->set_x_m(x);
    r.mutable_sim_teleport()->set_y_m(y);
    r.mutable_sim_teleport()->set_heading_deg(heading_deg);
    ASSERT_EQ(Call(r).status().code(), proto::Status::OK);
  };
  // A spot's own bearing where it was learned: the median refined bearing of 40 frames that
  // matched it, in the map frame.
  auto own_bearing = [&](const std::string& spot) {
    size_t next = sink_->size();
    std::vector<double> own;
    while (own.size() < 40) {
      proto::Event e;
      if (!sink_->WaitFor(
              [&](const proto::Event& ev) {
                if (!ev.has_bearing()) return false;
                e = ev;
                return true;
              },
              next, &next, 30s)) {
        ADD_FAILURE() << "no bearing event within 30 s";
        return std::nan("");
      }
      for (const auto& b : e.bearing().spots()) {
        if (b.spot_name() == spot && b.matched()) own.push_back(b.refined_bearing_deg());
      }
    }
    std::sort(own.begin(), own.end());  // all within a few degrees of each other
    return own[own.size() / 2];
  };
  // The map frame is east's (its model's, after the drift correction): a world heading H is the
  // map heading H + map_from_world, where east's own bearing on its spot tells map_from_world.
  teleport(4.5, 2.2, 0.0);
  ASSERT_EQ(RunGoal(Learn("east", 1.0, 0.0)).state(), proto::GoalInfo::SUCCEEDED);
  const double map_from_world = own_bearing("east");
  teleport(3.5, 3.2, 0.0);
  ASSERT_EQ(RunGoal(Learn("north", 0.0, 1.0)).state(), proto::GoalInfo::SUCCEEDED);

  // Carried to the west spot and turned by 40 degrees on the way.
  teleport(2.5, 2.2, 40.0);
  const proto::GoalInfo west = RunGoal(Learn("west", -1.0, 0.0));
  ASSERT_EQ(west.state(), proto::GoalInfo::SUCCEEDED) << west.reason();
  const auto at = west.reason().find("heading corrected by ");
  ASSERT_NE(at, std::string::npos) << west.reason();
  const double corrected = std::stod(west.reason().substr(at + 21));
  EXPECT_NEAR(corrected, 40.0, 8.0) << west.reason();

  // Still facing world heading 40 on the spot, west's own bearing is the true map heading (it
  // would be 40 degrees off without the correction).
  const double truth = 40.0 + map_from_world;
  const double west_own = own_bearing("west");
  EXPECT_LT(std::abs(std::remainder(west_own - truth, 360.0)), 6.0)
      << "west's own bearing " << west_own << ", truth " << truth;

  // Carried on to the south spot without a turn: the fit agrees with the odometry (the
  // corrected heading) and nothing is corrected.
  teleport(3.5, 1.2, 40.0);
  const proto::GoalInfo south = RunGoal(Learn("south", 0.0, -1.0));
  ASSERT_EQ(south.state(), proto::GoalInfo::SUCCEEDED) << south.reason();
  EXPECT_EQ(south.reason().find("heading corrected"), std::string::npos) << south.reason();
  EXPECT_NE(south.reason().find("heading check: the heading fit at (0.00, -1.00)"),
            std::string::npos)
      << south.reason();
}

}  // namespace
}  // namespace panoloc::daemon
