#include "tools/eval/engine_return.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <numbers>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "daemon/robot.h"
#include "storage/model_store.h"

namespace panoloc::eval {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
constexpr double kDeg = std::numbers::pi / 180.0;

// Hands every event to a callback as it is published.
class CallbackSink : public daemon::EventSink {
 public:
  std::function<void(const proto::Event&)> on_event;
  void Publish(proto::Event event, uint64_t) override {
    if (on_event) on_event(event);
  }
};

// A temporary model store directory, removed at the end.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-eval-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) throw std::runtime_error("cannot create a temporary directory");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

class Driver {
 public:
  // The fake robot in `world` starts on the first spot, facing world heading 0.
  Driver(const daemon::EngineOptions& options, const std::string& world, uint32_t seed,
         const Eigen::Vector2d& start, daemon::EventSink* sink) {
    daemon::SimRobotOptions so;
    so.world = world;
    so.seed = seed;
    so.has_start = true;
    so.start_x = start.x();
    so.start_y = start.y();
    std::string error;
    auto robot = daemon::MakeSimRobot(so, &error);
    if (!robot) throw std::runtime_error(error);
    sim_ = robot->simulator();
    auto store = storage::ModelStore::Open(dir_.path() + "/models.db");
    if (!store.ok()) throw std::runtime_error(store.status().ToString());
    core_ = std::make_unique<daemon::EngineCore>(options, std::move(robot),
                                                 std::move(store).value(), sink);
    if (std::string e = core_->Load(); !e.empty()) throw std::runtime_error(e);
  }

  daemon::EngineCore& core() { return *core_; }

  proto::Reply Call(proto::Request r) {
    r.set_id(++next_id_);
    std::optional<proto::Reply> reply;
    core_->Execute(1, r, [&](proto::Reply x) { reply = std::move(x); });
    // MemorizeTarget answers at the frame that ends it.
    while (!reply && core_->Step()) {
    }
    if (!reply) throw std::runtime_error("the engine did not answer " + r.ShortDebugString());
    return *reply;
  }

  void Teleport(double x, double y, double heading_rad) {
    proto::Request r;
    r.mutable_sim_teleport()->set_x_m(x);
    r.mutable_sim_teleport()->set_y_m(y);
    r.mutable_sim_teleport()->set_heading_deg(heading_rad / kDeg);
    Check(Call(r), "teleport");
  }

  // The fake robot's true pose (scoring only; also from inside an event callback).
  daemon::TruePose TruePose() const { return sim_->GetTruePose(); }

  // Starts a goal; returns its id.
  uint64_t Start(const proto::StartGoalRequest& goal, const std::string& what) {
    proto::Request r;
    *r.mutable_start_goal() = goal;
    const proto::Reply reply = Call(r);
    Check(reply, what);
    return reply.start_goal().goal_id();
  }

  void Cancel(uint64_t id) {
    proto::Request r;
    r.mutable_cancel_goal()->set_goal_id(id);
    Call(r);
  }

  static void Check(const proto::Reply& reply, const std::string& what) {
    if (reply.status().code() != proto::Status::OK) {
      throw std::runtime_error(what + ": " + reply.status().message());
    }
  }

 private:
  TempDir dir_;
  daemon::SimulatorControl* sim_ = nullptr;
  std::unique_ptr<daemon::EngineCore> core_;
  uint64_t next_id_ = 0;
};

}  // namespace

void RunReturnWithEngine(const EngineReturnSetup& s, const ProgressFn& progress, json* samples) {
  CallbackSink sink;
  std::optional<proto::GoalInfo> result;
  uint64_t waiting_for = 0;
  std::function<void(const proto::PoseEstimate&, double)> on_pose;
  sink.on_event = [&](const proto::Event& e) {
    if (e.has_goal_result() && e.goal_result().goal_id() == waiting_for) result = e.goal_result();
    if (e.has_pose() && on_pose) on_pose(e.pose().pose(), e.time_s());
  };
  Driver d(s.options, s.world, s.seed, s.spots.at(0), &sink);
  // Steps until the goal's result.
  auto run_goal = [&](const proto::StartGoalRequest& goal, const std::string& what,
                      double max_s) -> proto::GoalInfo {
    result.reset();
    waiting_for = d.Start(goal, what);
    const double t0 = d.core().robot_time_s();
    bool canceled = false;
    while (!result) {
      if (!canceled && d.core().robot_time_s() - t0 > max_s) {
        d.Cancel(waiting_for);
        canceled = true;
      }
      if (!d.core().Step()) break;
    }
    if (!result) throw std::runtime_error(what + ": no result");
    return *result;
  };
  auto expect_success = [&](const proto::GoalInfo& info, const std::string& what) {
    if (info.state() != proto::GoalInfo::SUCCEEDED) {
      throw std::runtime_error(what + " did not succeed: " + info.reason());
    }
    if (progress) progress(s.method + ": " + what + ": " + info.reason());
  };

  proto::StartGoalRequest calibrate;
  calibrate.mutable_calibrate();
  expect_success(run_goal(calibrate, "calibrate", 1e9), "calibrate");
  for (size_t i = 0; i < s.spots.size(); ++i) {
    d.Teleport(s.spots[i].x(), s.spots[i].y(), d.TruePose().heading);
    proto::StartGoalRequest learn;
    auto* l = learn.mutable_learn_spot();
    l->set_name("spot" + std::to_string(i));
    l->mutable_position()->set_x_m(s.spots[i].x());
    l->mutable_position()->set_y_m(s.spots[i].y());
    const std::string what =
        "learn spot " + std::to_string(i + 1) + "/" + std::to_string(s.spots.size());
    expect_success(run_goal(learn, what, 1e9), what);
  }
  d.Teleport(s.target.x(), s.target.y(), d.TruePose().heading);
  {
    proto::Request m;
    m.mutable_memorize_target()->set_name("target");
    const proto::Reply reply = d.Call(m);
    Driver::Check(reply, "memorize target");
    if (progress) {
      std::ostringstream line;
      const proto::PoseEstimate& p = reply.target().pose();
      line << s.method << ": memorised the target";
      if (p.valid()) {
        line << " at the estimate (" << p.x_m() << ", " << p.y_m() << ") over "
             << reply.target().num_views() << " view directions (truth (" << s.target.x() << ", "
             << s.target.y() << "))";
      }
      progress(line.str());
    }
  }

  for (size_t t = 0; t < s.starts.size(); ++t) {
    const auto& start = s.starts[t];
    d.Teleport(start[0], start[1], start[2]);
    const double t0 = d.core().robot_time_s();
    std::optional<double> recovered_s, first_within_s, run_start_s;
    int run_frames = 0;
    double last_err = 0.0;
    uint32_t restarts0 = 0;
    bool first_pose = true;
    uint32_t restarts = 0;
    // Scoring only: how far the estimate is from the truth, and when it came back.
    on_pose = [&](const proto::PoseEstimate& p, double time_s) {
      if (first_pose) restarts0 = p.heading_filter_restarts(), first_pose = false;
      restarts = p.heading_filter_restarts() - restarts0;
      if (!p.valid()) return;
      const daemon::TruePose truth = d.TruePose();
      const double err = std::hypot(p.x_m() - truth.x, p.y_m() - truth.y);
      last_err = err;
      if (err <= s.recovered_within_m) {
        if (!first_within_s) first_within_s = time_s - t0;
        if (run_frames++ == 0) run_start_s = time_s - t0;
        if (!recovered_s && run_frames >= s.recovered_hold_frames) recovered_s = run_start_s;
      } else {
        run_frames = 0;
      }
    };
    proto::StartGoalRequest go;
    go.mutable_go_to()->set_name("target");
    const proto::GoalInfo info = run_goal(go, "go to the target", s.trial_s);
    on_pose = nullptr;
    const daemon::TruePose end = d.TruePose();
    json sample;
    sample["method"] = s.method;
    sample["trial"] = t;
    sample["start"] = {start[0], start[1], start[2] / kDeg};
    sample["final"] = {end.x, end.y};
    sample["final_distance_m"] = std::hypot(end.x - s.target.x(), end.y - s.target.y());
    sample["start_distance_m"] = std::hypot(start[0] - s.target.x(), start[1] - s.target.y());
    sample["status"] = info.state() == proto::GoalInfo::SUCCEEDED  ? "arrived"
                       : info.state() == proto::GoalInfo::CANCELED ? "timeout"
                                                                   : "aborted";
    sample["reason"] = info.reason();
    sample["seconds"] = d.core().robot_time_s() - t0;
    if (!recovered_s && run_frames > 0) recovered_s = run_start_s;
    sample["recovered_s"] = recovered_s ? json(*recovered_s) : json(nullptr);
    sample["first_within_s"] = first_within_s ? json(*first_within_s) : json(nullptr);
    sample["final_pose_error_m"] = last_err;
    sample["heading_filter_restarts"] = restarts;
    sample["final_steps"] = info.go_to().final_steps();
    samples->push_back(sample);
    if (progress) {
      std::ostringstream m;
      m << s.method << ": trial " << t + 1 << "/" << s.starts.size() << " "
        << sample["status"].get<std::string>() << ", stopped "
        << sample["final_distance_m"].get<double>() << " m from the target, recovered "
        << sample["recovered_s"].dump() << " s";
      progress(m.str());
    }
  }
}

void RunPositionsWithEngine(const EnginePositionSetup& s, const ProgressFn& progress,
                            json* samples) {
  if (s.spots.empty()) throw std::invalid_argument("no spots to learn");
  CallbackSink sink;
  std::optional<proto::GoalInfo> result;
  uint64_t waiting_for = 0;
  sink.on_event = [&](const proto::Event& e) {
    if (e.has_goal_result() && e.goal_result().goal_id() == waiting_for) result = e.goal_result();
  };
  Driver d(s.options, s.world, s.seed, s.spots[0], &sink);
  auto run_goal = [&](const proto::StartGoalRequest& goal, const std::string& what) {
    result.reset();
    waiting_for = d.Start(goal, what);
    while (!result && d.core().Step()) {
    }
    if (!result) throw std::runtime_error(what + ": no result");
    if (result->state() != proto::GoalInfo::SUCCEEDED) {
      throw std::runtime_error(what + " did not succeed: " + result->reason());
    }
    if (progress) progress("positions: " + what + ": " + result->reason());
  };
  proto::StartGoalRequest calibrate;
  calibrate.mutable_calibrate();
  run_goal(calibrate, "calibrate");
  for (size_t i = 0; i < s.spots.size(); ++i) {
    d.Teleport(s.spots[i].x(), s.spots[i].y(), d.TruePose().heading);
    proto::StartGoalRequest learn;
    auto* l = learn.mutable_learn_spot();
    l->set_name("spot" + std::to_string(i));
    l->mutable_position()->set_x_m(s.spots[i].x());
    l->mutable_position()->set_y_m(s.spots[i].y());
    run_goal(learn, "learn spot " + std::to_string(i + 1) + "/" + std::to_string(s.spots.size()));
  }
  for (size_t q = 0; q < s.queries.size(); ++q) {
    const auto& at = s.queries[q];
    d.Teleport(at[0], at[1], at[2]);
    proto::Request advance;
    advance.mutable_sim_advance()->set_seconds(s.localize_s);
    Driver::Check(d.Call(advance), "let the robot localize");
    proto::Request status;
    status.mutable_get_status();
    const proto::Reply reply = d.Call(status);
    Driver::Check(reply, "status");
    const proto::PoseEstimate& p = reply.get_status().pose();
    const daemon::TruePose truth = d.TruePose();
    json sample;
    sample["query"] = q;
    sample["true"] = {{"x_m", truth.x}, {"y_m", truth.y}, {"heading_deg", truth.heading / kDeg}};
    sample["valid"] = p.valid();
    if (p.valid()) {
      sample["x_m"] = p.x_m();
      sample["y_m"] = p.y_m();
      sample["position_std_m"] = p.position_std_m();
      sample["position_error_m"] = std::hypot(p.x_m() - truth.x, p.y_m() - truth.y);
    }
    if (p.heading_valid()) {
      sample["heading_deg"] = p.heading_deg();
      sample["heading_std_deg"] = p.heading_std_deg();
      sample["heading_error_deg"] = std::remainder(p.heading_deg() - truth.heading / kDeg, 360.0);
    }
    samples->push_back(sample);
    if (progress) {
      std::ostringstream m;
      m << "positions: query " << q + 1 << "/" << s.queries.size();
      if (p.valid()) {
        m << ": " << sample["position_error_m"].get<double>() << " m off (std "
          << p.position_std_m() << " m)";
      } else {
        m << ": no position estimate";
      }
      progress(m.str());
    }
  }
}

}  // namespace panoloc::eval
