// The synchronous engine core in process, on the fake robot, with a robot wrapper the test
// controls (a camera that can be covered). The test steps robot time frame by frame: every
// request lands on a known frame, so the same seed gives the same result however loaded the
// machine. No thread, no clock, no waits.

#include "daemon/engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <future>
#include <mutex>
#include <numbers>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "daemon/config.h"
#include "daemon/engine_core.h"
#include "daemon/robot.h"
#include "storage/model_store.h"

namespace panoloc::daemon {
namespace {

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

// Keeps every event.
class RecordingSink : public EventSink {
 public:
  void Publish(proto::Event event, uint64_t) override { events_.push_back(std::move(event)); }
  const std::vector<proto::Event>& events() const { return events_; }
  size_t size() const { return events_.size(); }

 private:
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
    engine_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Loads an engine core on the store in dir_ and a fresh fake robot (a restart of the
  // daemon); returns the robot wrapper.
  CoverableRobot* StartEngine(bool covered) {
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
    engine_ = std::make_unique<EngineCore>(settings_.engine, std::move(robot),
                                           std::move(store).value(), sink_.get());
    EXPECT_EQ(engine_->Load(), "");
    return raw;
  }

  // Executes a request; the core answers it before returning (all requests used here do).
  proto::Reply Call(proto::Request request) {
    request.set_id(++next_id_);
    std::optional<proto::Reply> reply;
    engine_->Execute(1, request, [&](proto::Reply r) { reply = std::move(r); });
    EXPECT_TRUE(reply.has_value()) << "no reply to " << request.DebugString();
    return reply.value_or(proto::Reply{});
  }

  // Executes a request whose reply may come at a later frame (MemorizeTarget), stepping until it
  // does (at most 10 robot minutes).
  proto::Reply CallStepping(proto::Request request) {
    request.set_id(++next_id_);
    std::optional<proto::Reply> reply;
    engine_->Execute(1, request, [&](proto::Reply r) { reply = std::move(r); });
    for (int f = 0; !reply && f < 10 * 60 * 30 && engine_->Step(); ++f) {
    }
    EXPECT_TRUE(reply.has_value()) << "no reply to " << request.DebugString();
    return reply.value_or(proto::Reply{});
  }

  // Steps frames until an event from index `from` on satisfies `pred` (then returns it), at most
  // `max_frames` frames.
  std::optional<proto::Event> StepUntil(const std::function<bool(const proto::Event&)>& pred,
                                        size_t from, int max_frames) {
    size_t i = from;
    for (int f = 0;; ++f) {
      for (; i < sink_->size(); ++i) {
        if (pred(sink_->events()[i])) return sink_->events()[i];
      }
      if (f == max_frames || !engine_->Step()) return std::nullopt;
    }
  }

  void StepFrames(int n) {
    for (int i = 0; i < n; ++i) ASSERT_TRUE(engine_->Step());
  }

  // Starts a goal and steps until its result (at most 20 robot minutes).
  proto::GoalInfo RunGoal(const proto::StartGoalRequest& goal) {
    proto::Request r;
    *r.mutable_start_goal() = goal;
    const proto::Reply reply = Call(r);
    EXPECT_EQ(reply.status().code(), proto::Status::OK) << reply.status().message();
    if (reply.status().code() != proto::Status::OK) return {};
    const uint64_t id = reply.start_goal().goal_id();
    const auto e = StepUntil(
        [&](const proto::Event& e) {
          return e.has_goal_result() && e.goal_result().goal_id() == id;
        },
        sink_->size(), 30 * 60 * 20);
    EXPECT_TRUE(e) << "no result for goal " << id;
    return e ? e->goal_result() : proto::GoalInfo{};
  }

  // Starts a learn once the heading has settled: while the engine refuses it for want of a
  // settled heading, steps 10 frames and asks again (at most 30 robot seconds); then steps
  // until its result.
  proto::GoalInfo LearnWhenSettled(const std::string& name, double x, double y) {
    proto::Request r;
    *r.mutable_start_goal() = Learn(name, x, y);
    for (int f = 0; f < 30 * 30; f += 10) {
      r.set_id(++next_id_);
      std::optional<proto::Reply> reply;
      engine_->Execute(1, r, [&](proto::Reply x) { reply = std::move(x); });
      if (!reply) break;
      if (reply->status().code() == proto::Status::OK) {
        const uint64_t id = reply->start_goal().goal_id();
        const auto e = StepUntil(
            [&](const proto::Event& e) {
              return e.has_goal_result() && e.goal_result().goal_id() == id;
            },
            sink_->size(), 30 * 60 * 20);
        EXPECT_TRUE(e) << "no result for goal " << id;
        return e ? e->goal_result() : proto::GoalInfo{};
      }
      if (reply->status().message().find("no settled heading") == std::string::npos) {
        ADD_FAILURE() << reply->status().message();
        return {};
      }
      StepFrames(10);
    }
    ADD_FAILURE() << "the heading did not settle within 30 robot seconds";
    return {};
  }

  void Teleport(double x, double y, double heading_deg) {
    proto::Request r;
    r.mutable_sim_teleport()->set_x_m(x);
    r.mutable_sim_teleport()->set_y_m(y);
    r.mutable_sim_teleport()->set_heading_deg(heading_deg);
    ASSERT_EQ(Call(r).status().code(), proto::Status::OK);
  }

  proto::SimPose TruePose() {
    proto::Request r;
    r.mutable_sim_true_pose();
    return Call(r).sim_pose();
  }

  // Calibrates and learns spots "a" and "b" 0.6 m apart in "tiny" (as tests/daemon_test.cc's
  // template); returns the map heading of world heading 0.
  double CalibrateAndLearnAB() {
    proto::StartGoalRequest calibrate;
    calibrate.mutable_calibrate();
    EXPECT_EQ(RunGoal(calibrate).state(), proto::GoalInfo::SUCCEEDED);
    double map_from_world_deg = 0.0;
    for (auto [name, x] : {std::pair{"a", -0.3}, std::pair{"b", 0.3}}) {
      Teleport(1.0 + x, 1.0, 0.0);
      if (std::string(name) == "a") {
        proto::Request r;
        r.mutable_get_status();
        map_from_world_deg = Call(r).get_status().pose().heading_deg();
      }
      const proto::GoalInfo info = RunGoal(Learn(name, x, 0.0));
      EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
    }
    return map_from_world_deg;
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
  std::unique_ptr<EngineCore> engine_;
  uint64_t next_id_ = 0;
};

// After a restart the engine knows its heading against the stored spots only once frames have
// matched them and the heading filter has settled. A learn before that would build the new model
// in heading 0 of the new odometry frame (turned against the map), so it is refused up front,
// and nothing is stored; once the camera sees again and the heading settled, the same learn
// succeeds.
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
  StepFrames(30);
  int unmatched = 0;
  for (const auto& e : sink_->events()) unmatched += bearing(false)(e);
  EXPECT_GE(unmatched, 25);
  proto::Request learn;
  *learn.mutable_start_goal() = Learn("b", 0.3, 0.0);
  const proto::Reply refused = Call(learn);
  EXPECT_EQ(refused.status().code(), proto::Status::FAILED_PRECONDITION)
      << refused.status().message();
  EXPECT_NE(refused.status().message().find(
                "no settled heading estimate yet against the 1 spot learned before"),
            std::string::npos)
      << refused.status().message();
  EXPECT_EQ(SpotNames(), std::vector<std::string>{"a"});

  // Carried 0.3 m along the map's x axis (spot a's frame, the start pose), without a turn;
  // uncovered: ...
  const proto::SimPose start = TruePose();
  const double h = start.heading_deg() * std::numbers::pi / 180.0;
  Teleport(start.x_m() + 0.3 * std::cos(h), start.y_m() + 0.3 * std::sin(h), start.heading_deg());
  robot->set_covered(false);
  ASSERT_TRUE(StepUntil(bearing(true), sink_->size(), 300)) << "no frame matched";
  // ... once the heading settled, the learn goes ahead.
  const proto::GoalInfo b = LearnWhenSettled("b", 0.3, 0.0);
  EXPECT_EQ(b.state(), proto::GoalInfo::SUCCEEDED) << b.reason();
  EXPECT_EQ(SpotNames(), (std::vector<std::string>{"a", "b"}));
}

// calibration.illumination: the calibration stores the mode it was made with, and the table
// keeps being read through it after a restart, also when the configuration has changed since
// (a table built from normalised frames cannot read raw ones); the next calibration takes the
// configured mode. (In the simulated rooms normalisation does not help the bearing; on real
// photos it does: docs/real-photos.md.)
// The daemon's thread shell (Engine) keeps answering while the frames wait for the spot model:
// here the model job of the restart is held back by a test hook past its install frame.
TEST_F(EngineTest, TheThreadedEngineAnswersWhileTheFramesWaitForTheSpotModel) {
  settings_.engine.localization.position_method = "mcl";
  ASSERT_TRUE(StartEngine(false));
  CalibrateAndLearnAB();
  engine_.reset();

  struct Gate {
    std::mutex mutex;
    std::condition_variable cv;
    bool open = false;
  };
  auto gate = std::make_shared<Gate>();
  EngineOptions options = settings_.engine;
  options.localization.mcl.model_install_frames = 10;
  options.localization.mcl.before_model_job = [gate] {
    std::unique_lock<std::mutex> lock(gate->mutex);
    gate->cv.wait(lock, [&] { return gate->open; });
  };
  auto release = [gate] {
    {
      std::lock_guard<std::mutex> lock(gate->mutex);
      gate->open = true;
    }
    gate->cv.notify_all();
  };
  std::string error;
  auto robot = MakeSimRobot(settings_.sim, &error);
  ASSERT_TRUE(robot) << error;
  auto store = storage::ModelStore::Open(dir_ + "/models.db");
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  Engine engine(options, std::move(robot), std::move(store).value(), nullptr);
  ASSERT_EQ(engine.Start(), "");
  // A status request and its reply; the bound is only against a hang, not a timing assertion.
  auto status = [&engine, this] {
    auto promise = std::make_shared<std::promise<proto::Reply>>();
    std::future<proto::Reply> reply = promise->get_future();
    proto::Request r;
    r.set_id(++next_id_);
    r.mutable_get_status();
    engine.Handle(1, r, [promise](proto::Reply x) { promise->set_value(std::move(x)); });
    EXPECT_EQ(reply.wait_for(std::chrono::seconds(60)), std::future_status::ready);
    return reply.get().get_status();
  };
  const std::string kWaiting = "frames wait for the spot model";
  proto::GetStatusReply s = status();
  // Localizing, the engine reaches the model's install frame and holds there, answering. (The
  // deadline only guards against a hang.)
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(2);
  const uint64_t install = options.localization.mcl.model_install_frames;
  while (s.state_reason().find(kWaiting) == std::string::npos && s.frames() <= install &&
         std::chrono::steady_clock::now() < deadline) {
    EXPECT_EQ(s.num_spots(), 2u);
    s = status();
  }
  ASSERT_NE(s.state_reason().find(kWaiting), std::string::npos) << s.state_reason();
  const uint64_t held = s.frames();
  EXPECT_EQ(held, install);
  for (int i = 0; i < 5; ++i) {
    const proto::GetStatusReply again = status();
    EXPECT_EQ(again.frames(), held);
    EXPECT_NE(again.state_reason().find(kWaiting), std::string::npos);
  }
  release();
  // The job runs; the engine takes frames again.
  while (s.frames() == held && std::chrono::steady_clock::now() < deadline) s = status();
  EXPECT_GT(s.frames(), held);
  EXPECT_EQ(s.state_reason().find(kWaiting), std::string::npos) << s.state_reason();
  engine.Stop();
}

// The end of a learn's scan (heading fit, drift correction, model) is computed beside the
// engine thread, which answers requests meanwhile and takes no frame; held here by a test hook.
// The spots cannot change meanwhile, and a learn canceled then stores nothing.
TEST_F(EngineTest, RequestsAreAnsweredWhileTheEndOfALearnsScanIsComputed) {
  struct Gate {
    std::mutex mutex;
    std::condition_variable cv;
    bool closed = false;
    int entered = 0;   // scan ends that reached the hook
    int finished = 0;  // ready callbacks
  };
  auto gate = std::make_shared<Gate>();
  settings_.engine.learning.before_scan_end = [gate] {
    std::unique_lock<std::mutex> lock(gate->mutex);
    ++gate->entered;
    gate->cv.notify_all();
    gate->cv.wait(lock, [&] { return !gate->closed; });
  };
  auto set_closed = [gate](bool closed) {
    {
      std::lock_guard<std::mutex> lock(gate->mutex);
      gate->closed = closed;
    }
    gate->cv.notify_all();
  };
  ASSERT_TRUE(StartEngine(false));
  engine_->set_model_ready_callback([gate] {
    std::lock_guard<std::mutex> lock(gate->mutex);
    ++gate->finished;
    gate->cv.notify_all();
  });
  CalibrateAndLearnAB();
  ASSERT_EQ(gate->entered, 2);  // the two learns' scan ends, waited for in the step
  auto status = [&] {
    proto::Request r;
    r.mutable_get_status();
    return Call(r).get_status();
  };
  const std::string kScanEnd = "frames wait for the end of the learn's scan";

  // A learn between a and b; the engine no longer waits inside the step, as the daemon's.
  engine_->set_wait_for_model(false);
  set_closed(true);
  Teleport(1.0, 1.0, 0.0);
  proto::Request start;
  *start.mutable_start_goal() = Learn("c", 0.0, 0.0);
  const proto::Reply started = Call(start);
  ASSERT_EQ(started.status().code(), proto::Status::OK) << started.status().message();
  const uint64_t id = started.start_goal().goal_id();
  int frames = 0;
  while (engine_->Step() && frames < 30 * 60) ++frames;  // until the scan's end holds the frames
  ASSERT_LT(frames, 30 * 60) << "the scan did not end";
  EXPECT_TRUE(engine_->WaitingForModel());
  const proto::GetStatusReply held = status();
  EXPECT_NE(held.state_reason().find(kScanEnd), std::string::npos) << held.state_reason();
  for (int i = 0; i < 5; ++i) {
    EXPECT_FALSE(engine_->Step());
    EXPECT_EQ(status().frames(), held.frames());
  }
  // The spots cannot change meanwhile; a cancel takes effect at the next frame, after it.
  proto::Request forget;
  forget.mutable_forget_spot()->set_name("a");
  EXPECT_EQ(Call(forget).status().code(), proto::Status::FAILED_PRECONDITION);
  proto::Request cancel;
  cancel.mutable_cancel_goal()->set_goal_id(id);
  EXPECT_EQ(Call(cancel).status().code(), proto::Status::OK);
  proto::Request result;
  result.mutable_get_goal_result()->set_goal_id(id);
  EXPECT_EQ(Call(result).goal().state(), proto::GoalInfo::CANCELING);
  EXPECT_FALSE(engine_->Step());
  set_closed(false);
  engine_->set_wait_for_model(true);  // the next step waits for it
  EXPECT_TRUE(engine_->Step());
  EXPECT_EQ(status().state_reason().find(kScanEnd), std::string::npos);
  EXPECT_EQ(Call(result).goal().state(), proto::GoalInfo::CANCELED);
  EXPECT_EQ(SpotNames(), (std::vector<std::string>{"a", "b"}));

  // The same learn again, held until its scan has ended, then let go: the step after it is
  // done applies it, and the spot is stored.
  engine_->set_wait_for_model(false);
  set_closed(true);
  const int entered = gate->entered;
  const proto::Reply again = Call(start);
  ASSERT_EQ(again.status().code(), proto::Status::OK) << again.status().message();
  const uint64_t id2 = again.start_goal().goal_id();
  frames = 0;
  while (engine_->Step() && frames < 30 * 60) ++frames;
  ASSERT_LT(frames, 30 * 60) << "the scan did not end";
  {
    std::unique_lock<std::mutex> lock(gate->mutex);
    ASSERT_TRUE(
        gate->cv.wait_for(lock, std::chrono::minutes(2), [&] { return gate->entered > entered; }));
  }
  const int finished = gate->finished;
  set_closed(false);
  {
    std::unique_lock<std::mutex> lock(gate->mutex);
    ASSERT_TRUE(gate->cv.wait_for(lock, std::chrono::minutes(2),
                                  [&] { return gate->finished > finished; }));
  }
  EXPECT_TRUE(engine_->Step());  // done: applied without waiting
  engine_->set_wait_for_model(true);
  std::optional<proto::GoalInfo> info;
  for (int f = 0; f < 30 * 60 && !info; ++f) {
    ASSERT_TRUE(engine_->Step());
    for (const proto::Event& e : sink_->events()) {
      if (e.has_goal_result() && e.goal_result().goal_id() == id2) info = e.goal_result();
    }
  }
  ASSERT_TRUE(info) << "no result for the second learn";
  EXPECT_EQ(info->state(), proto::GoalInfo::SUCCEEDED) << info->reason();
  EXPECT_EQ(SpotNames(), (std::vector<std::string>{"a", "b", "c"}));
}

TEST_F(EngineTest, TheCalibrationKeepsTheIlluminationModeItWasMadeWith) {
  auto status_mode = [&] {
    proto::Request r;
    r.mutable_get_status();
    return Call(r).get_status().illumination();
  };
  ASSERT_TRUE(StartEngine(false));
  EXPECT_EQ(status_mode(), "");  // not calibrated
  ASSERT_EQ(ApplyConfigText("calibration { illumination: \"frame\" }", "light.conf", &settings_),
            "");
  ASSERT_TRUE(StartEngine(false));
  proto::StartGoalRequest calibrate;
  calibrate.mutable_calibrate();
  const proto::GoalInfo cal = RunGoal(calibrate);
  ASSERT_EQ(cal.state(), proto::GoalInfo::SUCCEEDED) << cal.reason();
  EXPECT_NE(cal.reason().find("frames normalised (illumination frame)"), std::string::npos)
      << cal.reason();
  EXPECT_EQ(status_mode(), "frame");
  ASSERT_EQ(RunGoal(Learn("a", 0.0, 0.0)).state(), proto::GoalInfo::SUCCEEDED);

  ASSERT_EQ(ApplyConfigText("calibration { illumination: \"off\" }", "light.conf", &settings_), "");
  ASSERT_TRUE(StartEngine(false));
  EXPECT_EQ(status_mode(), "frame");
  EXPECT_EQ(SpotNames(), std::vector<std::string>{"a"});
  const proto::GoalInfo again = RunGoal(calibrate);
  ASSERT_EQ(again.state(), proto::GoalInfo::SUCCEEDED) << again.reason();
  EXPECT_EQ(again.reason().find("normalised"), std::string::npos) << again.reason();
  EXPECT_EQ(status_mode(), "off");
}

// Forgetting every spot forgets the map: the next learn without a position is the first spot of
// a new map, at the origin, not placed by the odometry anchor of a spot that no longer exists.
// While one spot is left the anchor stays (the odometry still relates to the map).
TEST_F(EngineTest, ForgettingEverySpotStartsANewMap) {
  ASSERT_TRUE(StartEngine(false));
  proto::StartGoalRequest calibrate;
  calibrate.mutable_calibrate();
  ASSERT_EQ(RunGoal(calibrate).state(), proto::GoalInfo::SUCCEEDED);
  ASSERT_EQ(RunGoal(Learn("a", 0.5, 0.5)).state(), proto::GoalInfo::SUCCEEDED);
  proto::StartGoalRequest unplaced;
  unplaced.mutable_learn_spot()->set_name("b");
  // Without a position, on the same place: placed by the anchor, about where a is.
  ASSERT_EQ(RunGoal(unplaced).state(), proto::GoalInfo::SUCCEEDED);
  auto position_of = [&](const std::string& name) {
    proto::Request r;
    r.mutable_list_spots();
    const proto::Reply reply = Call(r);
    for (const auto& s : reply.spots().spots()) {
      if (s.name() == name) return Eigen::Vector2d(s.x_m(), s.y_m());
    }
    ADD_FAILURE() << "no spot " << name;
    return Eigen::Vector2d(NAN, NAN);
  };
  EXPECT_LT((position_of("b") - Eigen::Vector2d(0.5, 0.5)).norm(), 0.05);
  for (const char* name : {"a", "b"}) {
    proto::Request forget;
    forget.mutable_forget_spot()->set_name(name);
    ASSERT_EQ(Call(forget).status().code(), proto::Status::OK);
  }
  unplaced.mutable_learn_spot()->set_name("c");
  const proto::GoalInfo c = RunGoal(unplaced);
  ASSERT_EQ(c.state(), proto::GoalInfo::SUCCEEDED) << c.reason();
  EXPECT_LT(position_of("c").norm(), 1e-9);
}

// A learn whose scan contradicts its position: the robot still stands on spot b while the learn
// says it is 1.04 m away. Every scan frame matches b's model at rotation 0, as on b's own place,
// so the learn is refused naming the position and the spot, nothing is stored, and the same
// learn with the robot carried there succeeds.
TEST_F(EngineTest, LearnWhoseScanContradictsItsPositionIsRefused) {
  ASSERT_TRUE(StartEngine(false));
  CalibrateAndLearnAB();  // the robot stays on b, world (1.3, 1.0), map (0.3, 0)
  const proto::GoalInfo refused = RunGoal(Learn("c", -0.7, 0.3));
  RecordProperty("refused", refused.reason());
  EXPECT_EQ(refused.state(), proto::GoalInfo::ABORTED) << refused.reason();
  for (const char* part : {"learning spot 'c': the scan contradicts the position (-0.70, 0.30)",
                           "frame matches with spot 'b', 1.04 m from there, agree with its model "
                           "at rotation 0",
                           "stands at or near 'b' (0.30, 0.00)", "Nothing stored"}) {
    EXPECT_NE(refused.reason().find(part), std::string::npos) << refused.reason();
  }
  EXPECT_EQ(SpotNames(), (std::vector<std::string>{"a", "b"}));

  Teleport(0.3, 1.3, 0.0);  // map (-0.7, 0.3)
  const proto::GoalInfo learned = RunGoal(Learn("c", -0.7, 0.3));
  RecordProperty("learned", learned.reason());
  ASSERT_EQ(learned.state(), proto::GoalInfo::SUCCEEDED) << learned.reason();
  EXPECT_NEAR(learned.spot().x_m(), -0.7, 1e-9);
  EXPECT_NEAR(learned.spot().y_m(), 0.3, 1e-9);
  EXPECT_EQ(SpotNames().size(), 3u);
}

// A learn after the robot was carried and turned by 90 degrees on the way, which its odometry
// did not see, is refused with nothing stored; carried without the turn it is learned in the
// map's frame (its own bearing is the true heading). The first learn after the restart takes
// the settled filtered heading, not one frame's: in "tiny" one frame's heading swings between -3
// and +24 degrees at that place.
struct UnseenTurnOutcome {
  proto::GoalInfo first, turned, back;
  double own_bearing_error_deg = 0.0;
  size_t spots = 0;
};

class EngineUnseenTurnTest : public EngineTest {
 public:
  UnseenTurnOutcome Run() {
    UnseenTurnOutcome out;
    if (!StartEngine(false)) return out;
    const double map_from_world = CalibrateAndLearnAB();
    StartEngine(false);  // a restart: no odometry anchor in this run
    // Localized where it was started until the filtered heading held 30 frames at most
    // learning.reference_max_std_deg (as tests/daemon_test.cc's WaitForHeading).
    int settled = 0;
    EXPECT_TRUE(StepUntil(
        [&](const proto::Event& e) {
          if (!e.has_pose()) return false;
          const auto& p = e.pose().pose();
          settled =
              p.filtered_heading_valid() && p.filtered_heading_std_deg() <=
                                                settings_.engine.learning.reference_max_std_deg
                  ? settled + 1
                  : 0;
          return settled >= 30;
        },
        sink_->size(), 60 * 30))
        << "no settled heading within 60 robot seconds";
    const proto::SimPose start = TruePose();
    Teleport(1.3, 1.3, start.heading_deg());
    out.first = LearnWhenSettled("c", 0.3, 0.3);
    Teleport(0.7, 1.3, start.heading_deg() + 90.0);
    out.turned = RunGoal(Learn("d", -0.3, 0.3));
    out.spots = SpotNames().size();
    Teleport(0.7, 1.3, start.heading_deg());
    out.back = RunGoal(Learn("d", -0.3, 0.3));
    // d's median own bearing over 30 matched frames against the true map heading.
    const double truth = TruePose().heading_deg() + map_from_world;
    std::vector<double> own;
    size_t next = sink_->size();
    while (own.size() < 30) {
      const auto e = StepUntil([](const proto::Event& e) { return e.has_bearing(); }, next, 60);
      if (!e) break;
      next = sink_->size();
      for (const auto& b : e->bearing().spots()) {
        if (b.spot_name() == "d" && b.matched()) {
          own.push_back(std::remainder(b.refined_bearing_deg() - truth, 360.0));
        }
      }
    }
    EXPECT_EQ(own.size(), 30u) << "d matched on too few frames";
    if (own.empty()) return out;
    std::sort(own.begin(), own.end(), [](double x, double y) { return std::abs(x) < std::abs(y); });
    out.own_bearing_error_deg = own[own.size() / 2];
    return out;
  }
};

TEST_F(EngineUnseenTurnTest, LearnAfterAnUnseenTurnIsRefused) {
  const UnseenTurnOutcome o = Run();
  // In the test report (--gtest_output=xml): the same on every run, however loaded the machine.
  RecordProperty("first", o.first.reason());
  RecordProperty("turned", o.turned.reason());
  RecordProperty("back", o.back.reason());
  RecordProperty("own_bearing_error_deg", std::to_string(o.own_bearing_error_deg));
  ASSERT_EQ(o.first.state(), proto::GoalInfo::SUCCEEDED) << o.first.reason();
  EXPECT_NE(o.first.reason().find("agree with the odometry"), std::string::npos)
      << o.first.reason();
  EXPECT_EQ(o.turned.state(), proto::GoalInfo::ABORTED) << o.turned.reason();
  EXPECT_NE(o.turned.reason().find("learning spot 'd': the robot was turned by about"),
            std::string::npos)
      << o.turned.reason();
  EXPECT_NE(o.turned.reason().find("nothing stored"), std::string::npos) << o.turned.reason();
  const auto at = o.turned.reason().find("turned by about ");
  ASSERT_NE(at, std::string::npos);
  EXPECT_NEAR(std::stod(o.turned.reason().substr(at + 16)), 90.0, 30.0) << o.turned.reason();
  EXPECT_EQ(o.spots, 3u);  // a, b, c
  ASSERT_EQ(o.back.state(), proto::GoalInfo::SUCCEEDED) << o.back.reason();
  EXPECT_NE(o.back.reason().find("heading check: "), std::string::npos) << o.back.reason();
  EXPECT_LT(std::abs(o.own_bearing_error_deg), 5.0);
}

// The same seed gives the same result: the whole story again, frame for frame.
TEST_F(EngineUnseenTurnTest, SameSeedSameResult) {
  const UnseenTurnOutcome first = Run();
  TearDown();
  SetUp();
  const UnseenTurnOutcome second = Run();
  EXPECT_EQ(first.first.DebugString(), second.first.DebugString());
  EXPECT_EQ(first.turned.DebugString(), second.turned.DebugString());
  EXPECT_EQ(first.back.DebugString(), second.back.DebugString());
  EXPECT_EQ(first.own_bearing_error_deg, second.own_bearing_error_deg);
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
  auto teleport = [&](double x, double y, double heading_deg) { Teleport(x, y, heading_deg); };
  // A spot's own bearing where it was learned: the median refined bearing of 40 frames that
  // matched it, in the map frame.
  auto own_bearing = [&](const std::string& spot) {
    std::vector<double> own;
    size_t next = sink_->size();
    while (own.size() < 40) {
      const auto e = StepUntil([](const proto::Event& ev) { return ev.has_bearing(); }, next, 60);
      if (!e) {
        ADD_FAILURE() << "no bearing event within 60 frames";
        return std::nan("");
      }
      next = sink_->size();
      for (const auto& b : e->bearing().spots()) {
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
  // would be 40 degrees off without the correction; measured 9.5 degrees off, seed 1).
  const double truth = 40.0 + map_from_world;
  const double west_own = own_bearing("west");
  EXPECT_LT(std::abs(std::remainder(west_own - truth, 360.0)), 10.0)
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

// The demo's story in "tiny" (panoloc demo's layout): four spots 0.5 m around the start pose
// along its axes, the target memorised at the start, then the robot kidnapped 0.36 m away and
// turned by 120 degrees, and a go-to back. Each test applies its `extra` configuration (the
// go-to's) on top of the fast one with the default position method ("mcl").
struct GotoOutcome {
  proto::GoalInfo info;
  double true_distance_m = 0.0;
};

class EngineGotoTest : public EngineTest {
 protected:
  static constexpr double kSpotDistanceM = 0.5;

  // Calibrates and learns the four spots, each `kSpotDistanceM` from the start pose (the map's
  // origin), then carries the robot back to the start pose. Returns false on a setup failure.
  bool LearnTheDemoSpots(const std::string& go_to_extra) {
    settings_ = DaemonSettings{};
    settings_.sim.world = "tiny";
    const std::string config =
        std::string(kFastConfig) + "go_to { timeout_s: 60 " + go_to_extra + "}\n";
    EXPECT_EQ(ApplyConfigText(config, "demo.conf", &settings_), "");
    settings_.engine.localization.position_method = "mcl";
    if (!StartEngine(false)) return false;
    start_ = TruePose();
    proto::StartGoalRequest calibrate;
    calibrate.mutable_calibrate();
    EXPECT_EQ(RunGoal(calibrate).state(), proto::GoalInfo::SUCCEEDED);
    const double d = kSpotDistanceM;
    for (auto [name, x, y] : {std::tuple{"east", d, 0.0}, std::tuple{"north", 0.0, d},
                              std::tuple{"west", -d, 0.0}, std::tuple{"south", 0.0, -d}}) {
      CarryTo(x, y);
      const proto::GoalInfo info = RunGoal(Learn(name, x, y));
      EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << name << ": " << info.reason();
    }
    CarryTo(0.0, 0.0);
    return !::testing::Test::HasFailure();
  }

  // Puts the robot at (x, y) of the map (the start pose's frame), turned by `turn_deg`.
  void CarryTo(double x, double y, double turn_deg = 0.0) {
    const double h0 = start_.heading_deg() * std::numbers::pi / 180.0;
    Teleport(start_.x_m() + std::cos(h0) * x - std::sin(h0) * y,
             start_.y_m() + std::sin(h0) * x + std::cos(h0) * y,
             TruePose().heading_deg() + turn_deg);
  }

  proto::Reply MemorizeCentre() {
    proto::Request memorize;
    memorize.mutable_memorize_target()->set_name("centre");
    return CallStepping(memorize);
  }

  GotoOutcome RunDemo(const std::string& go_to_extra) {
    GotoOutcome out;
    if (!LearnTheDemoSpots(go_to_extra)) return out;
    const proto::SimPose centre = TruePose();
    EXPECT_EQ(MemorizeCentre().status().code(), proto::Status::OK);
    const double d = kSpotDistanceM;
    CarryTo(0.6 * d, -0.4 * d, 120.0);
    proto::StartGoalRequest go;
    go.mutable_go_to()->set_name("centre");
    out.info = RunGoal(go);
    const proto::SimPose end = TruePose();
    out.true_distance_m = std::hypot(end.x_m() - centre.x_m(), end.y_m() - centre.y_m());
    return out;
  }

  proto::SimPose start_;
};

// A robot carried to the target is not localized there yet: the particles are still where the
// last spot's learn left them. Memorize waits until the position estimate is sure
// (go_to.mcl_settle_std_m), at most go_to.settle_max_s, before it averages, so the stored target
// is where the robot stands, not a mean over the particles' way there. With a bound no estimate
// meets, the memorize takes settle_max_s longer than with one every estimate meets.
TEST_F(EngineGotoTest, MemorizeWaitsForASurePosition) {
  ASSERT_TRUE(LearnTheDemoSpots(""));
  // Restarts the daemon on the learned spots with `go_to` on top of the fast configuration (the
  // fake robot starts again at the map's origin) and memorizes there; returns the robot seconds
  // the memorize took.
  auto memorize_s = [&](const std::string& go_to) {
    EXPECT_EQ(ApplyConfigText("go_to { " + go_to + " }", "settle.conf", &settings_), "");
    if (!StartEngine(false)) return -1.0;
    const double t0 = engine_->robot_time_s();
    const proto::Reply reply = MemorizeCentre();
    EXPECT_EQ(reply.status().code(), proto::Status::OK) << reply.status().message();
    const proto::PoseEstimate& p = reply.target().pose();
    EXPECT_TRUE(p.valid());
    EXPECT_LT(std::hypot(p.x_m(), p.y_m()), 0.1)
        << "target memorized at (" << p.x_m() << ", " << p.y_m() << "), the robot at (0, 0)";
    proto::Request forget;
    forget.mutable_forget_target()->set_name("centre");
    EXPECT_EQ(Call(forget).status().code(), proto::Status::OK);
    return engine_->robot_time_s() - t0;
  };
  const double sure = memorize_s("mcl_settle_std_m: 100 settle_max_s: 8");
  const double never_sure = memorize_s("mcl_settle_std_m: 0.000001 settle_max_s: 8");
  ASSERT_GT(sure, 0.0);
  EXPECT_NEAR(never_sure - sure, 8.0, 0.5)
      << "memorize took " << sure << " s and " << never_sure << " s";
}

// With the default method the go-to finds the kidnapped robot again and ends near the target,
// after the final approach's dead-reckoned steps (at most go_to.final_steps).
TEST_F(EngineGotoTest, AKidnappedRobotWalksBackToTheTarget) {
  const GotoOutcome o = RunDemo("");
  ASSERT_EQ(o.info.state(), proto::GoalInfo::SUCCEEDED) << o.info.reason();
  EXPECT_LT(o.true_distance_m, 0.15) << o.info.reason();
  EXPECT_GE(o.info.go_to().final_steps(), 0);
  EXPECT_LE(o.info.go_to().final_steps(), settings_.engine.go_to.final_approach.max_steps);
  EXPECT_LT(o.info.go_to().distance_m(), 0.25) << o.info.reason();
}

// A walk that stops making progress near the target hands over to the final approach after
// go_to.final_handover_s, not after the controller's whole progress window: with an arrival
// radius no estimate meets and a window as long as the timeout, the walk could otherwise only
// end by the timeout.
TEST_F(EngineGotoTest, AWalkStalledNearTheTargetHandsOverToTheFinalApproach) {
  const GotoOutcome o =
      RunDemo("progress_window_s: 60 mcl_arrival_radius_m: 0.001 final_handover_s: 2 ");
  const std::string& reason = o.info.reason();
  const auto handed = reason.find("the walk handed over at ");
  ASSERT_NE(handed, std::string::npos) << reason;
  const double at_s = std::stod(reason.substr(handed + 24));
  const auto after = reason.find(" s after ", handed);
  ASSERT_NE(after, std::string::npos) << reason;
  const double stalled_s = std::stod(reason.substr(after + 9));
  const auto best = reason.find("(best ", handed);
  ASSERT_NE(best, std::string::npos) << reason;
  EXPECT_LT(at_s, 60.0) << reason;
  EXPECT_GE(stalled_s, 2.0) << reason;
  EXPECT_LT(stalled_s, 2.5) << reason;  // the first controller update past 2 s (0.2 s apart)
  EXPECT_LE(std::stod(reason.substr(best + 6)), 0.25) << reason;  // go_to.final_no_progress_m
  EXPECT_GE(o.info.go_to().final_steps(), 1) << reason;
}

// A final approach whose last average is still beyond go_to.final_no_progress_m aborts the goal
// rather than calling it arrived: with a tolerance and a limit of 0 no average can pass, so the
// one step allowed is walked and the goal ends "did not converge".
TEST_F(EngineGotoTest, FinalApproachThatDoesNotConvergeAbortsTheGoTo) {
  const GotoOutcome o = RunDemo("final_steps: 1 final_tolerance_m: 0 final_no_progress_m: 0 ");
  EXPECT_EQ(o.info.state(), proto::GoalInfo::ABORTED) << o.info.reason();
  EXPECT_NE(o.info.reason().find("final approach did not converge"), std::string::npos)
      << o.info.reason();
  EXPECT_EQ(o.info.go_to().final_steps(), 1) << o.info.reason();
}

}  // namespace
}  // namespace panoloc::daemon
