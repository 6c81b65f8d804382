// The engine's longest answer time while the spot set changes: the daemon's threaded engine
// (daemon::Engine) with the fake robot, spots learned on a grid around the start, and a client
// thread that sends GetStatus in a loop, each request as soon as the last is answered. The
// answer times are reported for a learn and a forget of the 9th and of the 20th spot (each
// window runs from the request to 5 s after its reply or goal result, so that it covers the spot
// model's job and its install), and over the whole run.
//
//   build/daemon/panoloc_stall_benchmark [--world NAME] [--seed N] [--data-dir DIR]
//
// With --data-dir the calibration and the spots learned before are kept there and reused by the
// next run (which then skips learning them); without, a temporary directory is used.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <future>
#include <iomanip>
#include <iostream>
#include <map>
#include <mutex>
#include <numbers>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "daemon/config.h"
#include "daemon/engine.h"
#include "storage/model_store.h"

namespace panoloc::daemon {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Learning as in the test suite's fast configuration (a quicker turn), the rest the defaults.
constexpr const char* kConfig = R"(
learning { body_turn_rate_deg_s: 60 }
)";

// Goal results, as the engine publishes them.
class ResultSink : public EventSink {
 public:
  void Publish(proto::Event event, uint64_t) override {
    if (!event.has_goal_result()) return;
    std::lock_guard<std::mutex> lock(mutex_);
    results_[event.goal_result().goal_id()] = event.goal_result();
    cv_.notify_all();
  }
  proto::GoalInfo Wait(uint64_t id) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait(lock, [&] { return results_.count(id) > 0; });
    return results_[id];
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<uint64_t, proto::GoalInfo> results_;
};

// Sends GetStatus in a loop and keeps every answer time with the window it fell in.
class StatusLoop {
 public:
  explicit StatusLoop(Engine* engine) : engine_(engine), thread_([this] { Run(); }) {}
  ~StatusLoop() { Stop(); }
  void Stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  // Answer times from now on go to window `name` ("" : none but the whole run's).
  void SetWindow(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex_);
    window_ = name;
    if (!name.empty()) order_.push_back(name);
  }
  void Report() {
    std::lock_guard<std::mutex> lock(mutex_);
    std::cout << std::left << std::setw(26) << "window" << std::right << std::setw(10) << "requests"
              << std::setw(14) << "median ms" << std::setw(14) << "longest ms"
              << "\n";
    auto line = [](const std::string& name, std::vector<double> v) {
      if (v.empty()) return;
      std::sort(v.begin(), v.end());
      std::cout << std::left << std::setw(26) << name << std::right << std::setw(10) << v.size()
                << std::fixed << std::setprecision(2) << std::setw(14) << v[v.size() / 2]
                << std::setw(14) << v.back() << "\n";
    };
    for (const auto& name : order_) line(name, times_[name]);
    line("whole run", all_);
  }

 private:
  void Run() {
    uint64_t id = 1u << 30;
    while (!stop_) {
      auto promise = std::make_shared<std::promise<void>>();
      std::future<void> done = promise->get_future();
      proto::Request r;
      r.set_id(++id);
      r.mutable_get_status();
      const auto t0 = Clock::now();
      engine_->Handle(1, r, [promise](proto::Reply) { promise->set_value(); });
      done.wait();
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      std::lock_guard<std::mutex> lock(mutex_);
      all_.push_back(ms);
      if (!window_.empty()) times_[window_].push_back(ms);
    }
  }

  Engine* engine_;
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  std::string window_;
  std::vector<std::string> order_;
  std::map<std::string, std::vector<double>> times_;
  std::vector<double> all_;
  std::thread thread_;
};

class Bench {
 public:
  Bench(Engine* engine, ResultSink* sink) : engine_(engine), sink_(sink) {}

  proto::Reply Call(proto::Request r) {
    r.set_id(++next_id_);
    auto promise = std::make_shared<std::promise<proto::Reply>>();
    std::future<proto::Reply> reply = promise->get_future();
    engine_->Handle(2, r, [promise](proto::Reply x) { promise->set_value(std::move(x)); });
    return reply.get();
  }

  // Starts a goal and waits for its result; exits with a message when it does not succeed. A
  // learn refused because the heading has not settled yet (after a start on kept spots, whose
  // model job runs first) is asked again after each second of localization, for up to 2 minutes.
  void RunGoal(const proto::StartGoalRequest& goal, const std::string& what) {
    proto::Request r;
    *r.mutable_start_goal() = goal;
    proto::Reply reply = Call(r);
    for (int tries = 0;
         tries < 120 && reply.status().code() == proto::Status::FAILED_PRECONDITION &&
         reply.status().message().find("no settled heading") != std::string::npos;
         ++tries) {
      Localize(1.0);
      reply = Call(r);
    }
    if (reply.status().code() != proto::Status::OK) Fail(what, reply.status().message());
    const proto::GoalInfo info = sink_->Wait(reply.start_goal().goal_id());
    if (info.state() != proto::GoalInfo::SUCCEEDED) Fail(what, info.reason());
  }

  void Calibrate() {
    proto::StartGoalRequest g;
    g.mutable_calibrate();
    RunGoal(g, "calibrate");
  }

  // Carries the robot to (x, y) of the map (the start pose's frame, heading kept) and learns.
  void Learn(const std::string& name, double x, double y) {
    const double h0 = start_.heading_deg() * std::numbers::pi / 180.0;
    proto::Request t;
    t.mutable_sim_teleport()->set_x_m(start_.x_m() + std::cos(h0) * x - std::sin(h0) * y);
    t.mutable_sim_teleport()->set_y_m(start_.y_m() + std::sin(h0) * x + std::cos(h0) * y);
    t.mutable_sim_teleport()->set_heading_deg(TruePose().heading_deg());
    Call(t);
    proto::StartGoalRequest g;
    g.mutable_learn_spot()->set_name(name);
    g.mutable_learn_spot()->mutable_position()->set_x_m(x);
    g.mutable_learn_spot()->mutable_position()->set_y_m(y);
    RunGoal(g, "learn " + name);
  }

  void Forget(const std::string& name) {
    proto::Request r;
    r.mutable_forget_spot()->set_name(name);
    const proto::Reply reply = Call(r);
    if (reply.status().code() != proto::Status::OK)
      Fail("forget " + name, reply.status().message());
  }

  proto::SimPose TruePose() {
    proto::Request r;
    r.mutable_sim_true_pose();
    return Call(r).sim_pose();
  }

  proto::GetStatusReply Status() {
    proto::Request r;
    r.mutable_get_status();
    return Call(r).get_status();
  }

  std::vector<std::string> SpotNames() {
    proto::Request r;
    r.mutable_list_spots();
    const proto::Reply reply = Call(r);  // kept: the loop below reads into it
    std::vector<std::string> names;
    for (const auto& s : reply.spots().spots()) names.push_back(s.name());
    return names;
  }

  void set_start(const proto::SimPose& p) { start_ = p; }

  // Lets the engine localize for `seconds` of wall time (waiting on a condition that never
  // comes true, with a deadline).
  static void Localize(double seconds) {
    std::mutex m;
    std::condition_variable cv;
    std::unique_lock<std::mutex> lock(m);
    cv.wait_for(lock, std::chrono::duration<double>(seconds), [] { return false; });
  }

  [[noreturn]] static void Fail(const std::string& what, const std::string& why) {
    std::cerr << "panoloc_stall_benchmark: " << what << " failed: " << why << "\n";
    std::exit(1);
  }

 private:
  Engine* engine_;
  ResultSink* sink_;
  proto::SimPose start_;
  uint64_t next_id_ = 0;
};

int Main(int argc, char** argv) {
  std::string world = "living_room", data_dir;
  uint32_t seed = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Bench::Fail("the command line", a + " needs a value");
      return argv[++i];
    };
    if (a == "--world") {
      world = value();
    } else if (a == "--seed") {
      seed = static_cast<uint32_t>(std::stoul(value()));
    } else if (a == "--data-dir") {
      data_dir = value();
    } else if (a == "--help" || a == "-h") {
      std::cout << "usage: panoloc_stall_benchmark [--world NAME] [--seed N] [--data-dir DIR]\n"
                   "The threaded engine with the fake robot; GetStatus in a loop through a learn\n"
                   "and a forget of the 9th and the 20th spot; prints the median and longest\n"
                   "answer times. --data-dir keeps the calibration and spots for the next run.\n";
      return 0;
    } else {
      Bench::Fail("the command line", "unknown option " + a + " (see --help)");
    }
  }
  std::optional<fs::path> temp;
  if (data_dir.empty()) {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-stall-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) Bench::Fail("setup", "cannot create a temporary directory");
    temp = data_dir = tmpl;
  }
  fs::create_directories(data_dir);
  DaemonSettings settings;
  if (std::string e = ApplyConfigText(kConfig, "stall_benchmark", &settings); !e.empty()) {
    Bench::Fail("the configuration", e);
  }
  settings.sim.world = world;
  settings.sim.seed = seed;
  std::string error;
  auto robot = MakeSimRobot(settings.sim, &error);
  if (!robot) Bench::Fail("the fake robot", error);
  auto store = storage::ModelStore::Open(data_dir + "/models.db");
  if (!store.ok()) Bench::Fail("the store", store.status().ToString());
  ResultSink sink;
  {
    Engine engine(settings.engine, std::move(robot), std::move(store).value(), &sink);
    if (std::string e = engine.Start(); !e.empty()) Bench::Fail("the engine", e);
    Bench bench(&engine, &sink);
    bench.set_start(bench.TruePose());
    StatusLoop loop(&engine);
    // Spots on a 5 x 4 grid 0.4 m apart around the start, learned in this order.
    std::vector<std::pair<double, double>> grid;
    for (int j = 0; j < 4; ++j) {
      for (int i = 0; i < 5; ++i) grid.emplace_back(-0.8 + 0.4 * i, -0.6 + 0.4 * j);
    }
    auto name = [](int k) {
      std::string n = "s";
      if (k < 10) n += "0";
      return n + std::to_string(k);
    };
    if (!bench.Status().calibrated()) {
      std::cout << "calibrating\n" << std::flush;
      bench.Calibrate();
    }
    const std::vector<std::string> stored = bench.SpotNames();
    auto learn = [&](int k) {
      if (std::find(stored.begin(), stored.end(), name(k)) != stored.end()) return;
      std::cout << "learning spot " << k << " of 20\n" << std::flush;
      bench.Learn(name(k), grid[k - 1].first, grid[k - 1].second);
    };
    // A measured learn and forget of spot k (learned after all the others).
    auto measure = [&](int k) {
      if (std::find(stored.begin(), stored.end(), name(k)) != stored.end()) bench.Forget(name(k));
      Bench::Localize(5.0);
      std::cout << "learning and forgetting spot " << k << " (measured)\n" << std::flush;
      loop.SetWindow("learn spot " + std::to_string(k));
      bench.Learn(name(k), grid[k - 1].first, grid[k - 1].second);
      Bench::Localize(5.0);
      loop.SetWindow("forget spot " + std::to_string(k));
      bench.Forget(name(k));
      Bench::Localize(5.0);
      loop.SetWindow("");
    };
    for (int k = 1; k <= 8; ++k) learn(k);
    measure(9);
    for (int k = 9; k <= 19; ++k) learn(k);
    measure(20);
    loop.Stop();
    engine.Stop();
    loop.Report();
  }
  if (temp) {
    std::error_code ec;
    fs::remove_all(*temp, ec);
  }
  return 0;
}

}  // namespace
}  // namespace panoloc::daemon

int main(int argc, char** argv) { return panoloc::daemon::Main(argc, argv); }
