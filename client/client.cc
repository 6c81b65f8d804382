#include "client/client.h"

#include <cstdlib>
#include <fstream>

namespace panoloc::client {

std::string Status::ToString() const {
  if (ok()) return "OK";
  return std::string(CodeName(code)) + (message.empty() ? "" : ": " + message);
}

Status Status::FromProto(const proto::Status& status) {
  return Status{status.code(), status.message()};
}

const char* CodeName(Code code) {
  const std::string& name = proto::Status::Code_Name(code);
  return name.empty() ? "UNKNOWN_CODE" : name.c_str();
}

std::string DefaultToken() {
  if (const char* env = std::getenv("PANOLOC_TOKEN"); env && *env) return env;
  std::string dir;
  if (const char* env = std::getenv("PANOLOC_DATA_DIR"); env && *env) {
    dir = env;
  } else if (const char* home = std::getenv("HOME"); home && *home) {
    dir = std::string(home) + "/.local/share/panoloc";
  } else {
    return {};
  }
  std::ifstream in(dir + "/token");
  std::string token(256, '\0');  // a token is 64 characters: read no more than a line of it
  in.read(token.data(), static_cast<std::streamsize>(token.size()));
  token.resize(static_cast<size_t>(in.gcount()));
  token = token.substr(0, token.find_first_of("\r\n"));
  return token;
}

Client::~Client() = default;

namespace {
proto::Request WithBody(const std::function<void(proto::Request*)>& fill) {
  proto::Request r;
  fill(&r);
  return r;
}
}  // namespace

Status Client::GetStatus(proto::GetStatusReply* out) {
  proto::Reply reply;
  Status s =
      Call(WithBody([](proto::Request* r) { r->mutable_get_status(); }), &reply, default_timeout_);
  if (s.ok() && out) *out = reply.get_status();
  return s;
}

Status Client::Subscribe(const std::vector<proto::SubscribeRequest::Topic>& topics) {
  return Call(WithBody([&](proto::Request* r) {
                auto* sub = r->mutable_subscribe();
                for (auto t : topics) sub->add_topics(t);
              }),
              nullptr, default_timeout_);
}

namespace {
Status StartGoal(Client* c, const std::function<void(proto::StartGoalRequest*)>& fill,
                 uint64_t* goal_id, Duration timeout) {
  proto::Request r;
  fill(r.mutable_start_goal());
  proto::Reply reply;
  Status s = c->Call(std::move(r), &reply, timeout);
  if (s.ok() && goal_id) *goal_id = reply.start_goal().goal_id();
  return s;
}
}  // namespace

Status Client::StartCalibrate(uint64_t* goal_id) {
  return StartGoal(
      this, [](proto::StartGoalRequest* g) { g->mutable_calibrate(); }, goal_id, default_timeout_);
}

Status Client::StartLearnSpot(const std::string& name, std::optional<std::pair<double, double>> at,
                              uint64_t* goal_id) {
  return StartGoal(
      this,
      [&](proto::StartGoalRequest* g) {
        auto* l = g->mutable_learn_spot();
        l->set_name(name);
        if (at) {
          l->mutable_position()->set_x_m(at->first);
          l->mutable_position()->set_y_m(at->second);
        }
      },
      goal_id, default_timeout_);
}

Status Client::StartGoto(const std::string& name, uint64_t* goal_id) {
  return StartGoal(
      this, [&](proto::StartGoalRequest* g) { g->mutable_go_to()->set_name(name); }, goal_id,
      default_timeout_);
}

Status Client::CancelGoal(uint64_t goal_id) {
  return Call(WithBody([&](proto::Request* r) { r->mutable_cancel_goal()->set_goal_id(goal_id); }),
              nullptr, default_timeout_);
}

Status Client::GetGoalResult(uint64_t goal_id, proto::GoalInfo* out) {
  proto::Reply reply;
  Status s =
      Call(WithBody([&](proto::Request* r) { r->mutable_get_goal_result()->set_goal_id(goal_id); }),
           &reply, default_timeout_);
  if (s.ok() && out) *out = reply.goal();
  return s;
}

Status Client::ListSpots(std::vector<proto::SpotInfo>* out) {
  proto::Reply reply;
  Status s =
      Call(WithBody([](proto::Request* r) { r->mutable_list_spots(); }), &reply, default_timeout_);
  if (s.ok() && out) out->assign(reply.spots().spots().begin(), reply.spots().spots().end());
  return s;
}

Status Client::RenameSpot(const std::string& name, const std::string& new_name) {
  return Call(WithBody([&](proto::Request* r) {
                r->mutable_rename_spot()->set_name(name);
                r->mutable_rename_spot()->set_new_name(new_name);
              }),
              nullptr, default_timeout_);
}

Status Client::ForgetSpot(const std::string& name) {
  return Call(WithBody([&](proto::Request* r) { r->mutable_forget_spot()->set_name(name); }),
              nullptr, default_timeout_);
}

Status Client::ListTargets(std::vector<proto::TargetInfo>* out) {
  proto::Reply reply;
  Status s = Call(WithBody([](proto::Request* r) { r->mutable_list_targets(); }), &reply,
                  default_timeout_);
  if (s.ok() && out) {
    out->assign(reply.targets().targets().begin(), reply.targets().targets().end());
  }
  return s;
}

Status Client::RenameTarget(const std::string& name, const std::string& new_name) {
  return Call(WithBody([&](proto::Request* r) {
                r->mutable_rename_target()->set_name(name);
                r->mutable_rename_target()->set_new_name(new_name);
              }),
              nullptr, default_timeout_);
}

Status Client::ForgetTarget(const std::string& name) {
  return Call(WithBody([&](proto::Request* r) { r->mutable_forget_target()->set_name(name); }),
              nullptr, default_timeout_);
}

Status Client::MemorizeTarget(const std::string& name, bool overwrite, proto::TargetInfo* out) {
  proto::Reply reply;
  Status s = Call(WithBody([&](proto::Request* r) {
                    r->mutable_memorize_target()->set_name(name);
                    r->mutable_memorize_target()->set_overwrite(overwrite);
                  }),
                  &reply, default_timeout_ * 6);
  if (s.ok() && out) *out = reply.target();
  return s;
}

Status Client::ExportSpot(const std::string& name, std::string* file) {
  proto::Reply reply;
  Status s = Call(WithBody([&](proto::Request* r) { r->mutable_export_spot()->set_name(name); }),
                  &reply, default_timeout_);
  if (s.ok() && file) *file = reply.export_spot().file();
  return s;
}

Status Client::ImportSpot(const std::string& file, const std::string& name, proto::SpotInfo* out) {
  proto::Reply reply;
  Status s = Call(WithBody([&](proto::Request* r) {
                    r->mutable_import_spot()->set_file(file);
                    r->mutable_import_spot()->set_name(name);
                  }),
                  &reply, default_timeout_);
  if (s.ok() && out) *out = reply.spot();
  return s;
}

Status Client::SimTeleport(double x_m, double y_m, double heading_deg) {
  return Call(WithBody([&](proto::Request* r) {
                auto* t = r->mutable_sim_teleport();
                t->set_x_m(x_m);
                t->set_y_m(y_m);
                t->set_heading_deg(heading_deg);
              }),
              nullptr, default_timeout_);
}

Status Client::SimTruePose(proto::SimPose* out) {
  proto::Reply reply;
  Status s = Call(WithBody([](proto::Request* r) { r->mutable_sim_true_pose(); }), &reply,
                  default_timeout_);
  if (s.ok() && out) *out = reply.sim_pose();
  return s;
}

Status Client::SimAdvance(double seconds, Duration timeout, proto::SimPose* out) {
  proto::Reply reply;
  Status s =
      Call(WithBody([&](proto::Request* r) { r->mutable_sim_advance()->set_seconds(seconds); }),
           &reply, timeout);
  if (s.ok() && out) *out = reply.sim_pose();
  return s;
}

Status Client::ClearFault() {
  return Call(WithBody([](proto::Request* r) { r->mutable_clear_fault(); }), nullptr,
              default_timeout_);
}

// ---- events ----

Client::GoalTrack& Client::Track(uint64_t goal_id) {
  // Keep the most recent 128 goals only.
  while (goals_.size() >= 128 && goals_.find(goal_id) == goals_.end()) goals_.erase(goals_.begin());
  return goals_[goal_id];
}

void Client::DeliverEvent(const proto::Event& event) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (event.has_goal_progress()) {
      auto& track = Track(event.goal_progress().goal_id());
      if (track.progress.size() >= 256) track.progress.pop_front();
      track.progress.push_back(event.goal_progress());
    } else if (event.has_goal_result()) {
      Track(event.goal_result().goal_id()).result = event.goal_result();
    }
    if (events_.size() >= max_queued_events()) {
      events_.pop_front();
      ++local_drops_;
    }
    events_.push_back(event);
  }
  cv_.notify_all();
}

void Client::DeliverDisconnected(const Status& why) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!disconnected_) disconnected_ = why;
  }
  cv_.notify_all();
}

bool Client::NextEvent(proto::Event* event, Duration timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return !events_.empty() || disconnected_.has_value(); });
  if (events_.empty()) return false;
  if (event) *event = std::move(events_.front());
  events_.pop_front();
  return true;
}

bool Client::WaitForEvent(const std::function<bool(const proto::Event&)>& pred, Duration timeout,
                          proto::Event* event) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    while (!events_.empty()) {
      proto::Event e = std::move(events_.front());
      events_.pop_front();
      if (pred(e)) {
        if (event) *event = std::move(e);
        return true;
      }
    }
    if (disconnected_) return false;
    if (cv_.wait_until(lock, deadline) == std::cv_status::timeout && events_.empty()) return false;
  }
}

uint64_t Client::events_dropped_locally() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return local_drops_;
}

Status Client::WaitGoal(uint64_t goal_id, Duration timeout, const ProgressFn& on_progress,
                        proto::GoalInfo* result) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    auto& track = Track(goal_id);
    while (!track.progress.empty()) {
      proto::GoalProgress p = std::move(track.progress.front());
      track.progress.pop_front();
      if (on_progress) {
        lock.unlock();
        on_progress(p);
        lock.lock();
      }
    }
    auto& again = Track(goal_id);  // the map may have changed while unlocked
    if (again.progress.empty() && again.result) {
      if (result) *result = *again.result;
      return Status::Ok();
    }
    if (disconnected_) {
      return Status{proto::Status::UNAVAILABLE, "connection lost while waiting for goal " +
                                                    std::to_string(goal_id) + ": " +
                                                    disconnected_->message};
    }
    if (!again.progress.empty()) continue;
    if (cv_.wait_until(lock, deadline) == std::cv_status::timeout) {
      auto& t = Track(goal_id);
      if (t.progress.empty() && !t.result) {
        return Status{proto::Status::DEADLINE_EXCEEDED,
                      "goal " + std::to_string(goal_id) + " did not finish in time"};
      }
    }
  }
}

}  // namespace panoloc::client
