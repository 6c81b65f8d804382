#ifndef PANOLOC_DAEMON_ENGINE_H_
#define PANOLOC_DAEMON_ENGINE_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "daemon/engine_core.h"
#include "daemon/robot.h"
#include "daemon/service.h"
#include "storage/model_store.h"

namespace panoloc::daemon {

// The daemon's thread shell around EngineCore: requests arrive through Service::Handle from the
// server's threads and are queued; one engine thread executes them between frames and steps the
// core, pacing the frames to the wall clock (real time with --realtime, idle_time_factor while
// only localizing, unpaced while a goal or a memorize runs; in lockstep no frame while neither
// runs). Everything the engine decides is the core's; the shell holds the only thread, lock
// and clock.
class Engine : public Service {
 public:
  // `sink` receives the events (may be null); it must outlive the engine.
  Engine(const EngineOptions& options, std::unique_ptr<Robot> robot,
         std::unique_ptr<storage::ModelStore> store, EventSink* sink);
  ~Engine() override;
  Engine(const Engine&) = delete;
  Engine& operator=(const Engine&) = delete;

  // Loads the store (EngineCore::Load) and starts the engine thread. Returns an error message,
  // empty on success.
  std::string Start();
  // Aborts the running goal ("daemon shutting down"), answers queued requests UNAVAILABLE and
  // joins the thread. Idempotent.
  void Stop();

  void Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) override;

 private:
  struct Command {
    uint64_t session = 0;
    proto::Request request;
    ReplyFn reply;
  };
  void Run();
  // Records a frame-rate sample after a step (wall clock, for GetStatus only).
  void SampleRate();
  bool Rate(double* frames_per_second, double* time_factor) const;

  EngineOptions options_;
  EngineCore core_;

  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Command> commands_;
  bool stop_ = false;
  bool model_ready_ = false;  // a spot model job finished since the engine thread last looked
  std::thread thread_;

  // Engine-thread state: frame-rate statistics and pacing (wall clock).
  struct RateSample {
    std::chrono::steady_clock::time_point wall;
    uint64_t frames;
    double robot_time_s;
  };
  std::deque<RateSample> rate_samples_;
  std::optional<std::chrono::steady_clock::time_point> pace_wall_anchor_;
  double pace_robot_anchor_s_ = 0.0;
  double pace_factor_ = 0.0;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_ENGINE_H_
