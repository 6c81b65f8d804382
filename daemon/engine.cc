#include "daemon/engine.h"

#include <utility>

namespace panoloc::daemon {

namespace {

int64_t SystemUnixMicros() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

Engine::Engine(const EngineOptions& options, std::unique_ptr<Robot> robot,
               std::unique_ptr<storage::ModelStore> store, EventSink* sink)
    : options_(options),
      core_(options, std::move(robot), std::move(store), sink, SystemUnixMicros) {
  core_.set_rate_source([this](double* fps, double* factor) { return Rate(fps, factor); });
  // Frames wait for a late spot model here, where requests are still answered; in lockstep
  // inside the step, so that every request still lands on the frame its predecessors leave.
  core_.set_wait_for_model(options.lockstep);
  core_.set_model_ready_callback([this] {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      model_ready_ = true;
    }
    cv_.notify_all();
  });
}

Engine::~Engine() {
  Stop();
  core_.set_model_ready_callback(nullptr);  // the job's thread no longer touches mutex_, cv_
}

std::string Engine::Start() {
  if (std::string err = core_.Load(); !err.empty()) return err;
  thread_ = std::thread([this] { Run(); });
  return {};
}

void Engine::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return;
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  // Whatever is still queued gets its one reply.
  std::deque<Command> left;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    left.swap(commands_);
  }
  for (auto& c : left) {
    c.reply(MakeReply(c.request.id(), proto::Status::UNAVAILABLE, "the daemon is shutting down"));
  }
}

void Engine::Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!stop_) {
      commands_.push_back({session_id, request, std::move(reply)});
      cv_.notify_all();
      return;
    }
  }
  reply(MakeReply(request.id(), proto::Status::UNAVAILABLE, "the daemon is shutting down"));
}

void Engine::Run() {
  using Clock = std::chrono::steady_clock;
  bool after_commands = false;  // requests ran since the last step
  while (true) {
    std::deque<Command> batch;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      auto ready = [&] { return stop_ || !commands_.empty(); };
      if (!ready()) {
        if (core_.WaitingForModel() && !after_commands) {
          // The frame waits for the spot model: until a request comes or the job is done (its
          // callback). The timeout only bounds a lost wake-up; the robot time stands still.
          pace_wall_anchor_.reset();
          cv_.wait_for(lock, std::chrono::seconds(1), [&] { return ready() || model_ready_; });
          model_ready_ = false;
        } else if (!core_.WantsFrames() || (options_.lockstep && !core_.Busy())) {
          pace_wall_anchor_.reset();
          cv_.wait(lock, ready);
        } else {
          // Pacing: real time with --realtime, idle_time_factor while only localizing.
          const double factor =
              options_.realtime ? 1.0 : (core_.Busy() ? 0.0 : options_.idle_time_factor);
          if (factor > 0) {
            const auto now = Clock::now();
            const double t = core_.robot_time_s();
            const double period = core_.frame_period_s();
            if (!pace_wall_anchor_ || factor != pace_factor_) {
              pace_wall_anchor_ = now;
              pace_robot_anchor_s_ = t;
              pace_factor_ = factor;
            }
            const double ahead_s = (t + period - pace_robot_anchor_s_) / factor;
            auto deadline = *pace_wall_anchor_ + std::chrono::duration_cast<Clock::duration>(
                                                     std::chrono::duration<double>(ahead_s));
            if (now - deadline > std::chrono::milliseconds(500)) {  // fell behind: re-anchor
              pace_wall_anchor_ = now;
              pace_robot_anchor_s_ = t + period;
              deadline = now;
            }
            cv_.wait_until(lock, deadline, ready);
            if (!ready() && Clock::now() < deadline) continue;
          } else {
            pace_wall_anchor_.reset();
          }
        }
      }
      if (stop_) break;
      batch.swap(commands_);
    }
    if (!batch.empty()) {
      for (auto& c : batch) core_.Execute(c.session, c.request, std::move(c.reply));
      after_commands = true;
      continue;  // a request may have changed what to do
    }
    after_commands = false;
    if (core_.Step()) SampleRate();
  }
  core_.Shutdown("the daemon is shutting down");
}

void Engine::SampleRate() {
  const auto now = std::chrono::steady_clock::now();
  if (rate_samples_.empty() || now - rate_samples_.back().wall > std::chrono::milliseconds(250)) {
    rate_samples_.push_back({now, core_.frames(), core_.robot_time_s()});
    while (rate_samples_.size() > 2 && now - rate_samples_.front().wall > std::chrono::seconds(3)) {
      rate_samples_.pop_front();
    }
  }
}

bool Engine::Rate(double* frames_per_second, double* time_factor) const {
  if (rate_samples_.size() < 2 ||
      std::chrono::steady_clock::now() - rate_samples_.back().wall >= std::chrono::seconds(1)) {
    return false;
  }
  const auto& a = rate_samples_.front();
  const auto& b = rate_samples_.back();
  const double wall = std::chrono::duration<double>(b.wall - a.wall).count();
  if (!(wall > 0)) return false;
  *frames_per_second = (b.frames - a.frames) / wall;
  *time_factor = (b.robot_time_s - a.robot_time_s) / wall;
  return true;
}

}  // namespace panoloc::daemon
