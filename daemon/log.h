#ifndef PANOLOC_DAEMON_LOG_H_
#define PANOLOC_DAEMON_LOG_H_

// panolocd's log: one line per request, per goal (accepted, phase changes, result), per state
// change and fault, to stderr with the syslog level prefix ("<6>") that the journal reads.

#include <functional>
#include <map>
#include <mutex>
#include <string>

#include "daemon/service.h"

namespace panoloc::daemon {

// Syslog numbering, as the journal reads it from the "<N>" prefix.
enum class LogLevel { kError = 3, kWarning = 4, kInfo = 6, kDebug = 7 };

// "error", "warning", "info", "debug"; false for anything else.
bool ParseLogLevel(const std::string& text, LogLevel* level);
// Lines above this level are not written (default info).
void SetLogLevel(LogLevel level);
bool LogEnabled(LogLevel level);
// Writes "<N>panolocd: LEVEL: message" as one line when the level is enabled. Thread-safe.
void Log(LogLevel level, const std::string& message);
// Where lines go (default stderr); for tests. Empty function: back to stderr.
void SetLogOutput(std::function<void(const std::string& line)> output);

// In front of a Service: logs each request with its session, kind and reply status (GetStatus
// and GetGoalResult at debug, the rest at info; refusals at warning), and each accepted goal.
class LoggingService : public Service {
 public:
  explicit LoggingService(Service* inner) : inner_(inner) {}
  void Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) override;

 private:
  Service* inner_;
};

// In front of an EventSink: logs state changes (a fault at error), goal phase changes and
// results (aborted at warning), and passes every event on.
class LoggingSink : public EventSink {
 public:
  explicit LoggingSink(EventSink* inner) : inner_(inner) {}
  void Publish(proto::Event event, uint64_t owner_session) override;

 private:
  EventSink* inner_;
  std::mutex mutex_;
  std::map<uint64_t, std::string> phases_;  // goal id -> last phase logged
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_LOG_H_
