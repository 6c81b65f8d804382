#ifndef PANOLOC_DAEMON_SERVICE_H_
#define PANOLOC_DAEMON_SERVICE_H_

#include <cstdint>
#include <functional>
#include <string>

#include "proto/api.pb.h"

namespace panoloc::daemon {

// API version this daemon speaks (docs/protocol.md, "Versions").
inline constexpr uint32_t kApiMajor = 1;
inline constexpr uint32_t kApiMinor = 7;
inline constexpr const char* kDaemonVersion = "0.1.0";

// Called exactly once with the reply to one request, from any thread.
using ReplyFn = std::function<void(proto::Reply reply)>;

// What the server needs from the engine: requests in, events out. The server answers Hello and
// Subscribe itself and passes every other request here.
class Service {
 public:
  virtual ~Service() = default;
  // Handles `request` on behalf of session `session_id` (goal ownership). Must not block: the
  // reply comes through `reply` (with the request's id and a status), possibly later and from
  // another thread. Called on the server's thread.
  virtual void Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) = 0;
};

// Where the engine sends events. Thread-safe.
class EventSink {
 public:
  virtual ~EventSink() = default;
  // `owner_session`: the session that started the goal the event is about (goal progress and
  // results are always delivered to it), 0 for none.
  virtual void Publish(proto::Event event, uint64_t owner_session) = 0;
};

// Helpers for building replies.
proto::Reply MakeReply(uint64_t id, proto::Status::Code code, std::string message = {});
inline proto::Reply OkReply(uint64_t id) { return MakeReply(id, proto::Status::OK); }
const char* StatusCodeName(proto::Status::Code code);

// This daemon run's identity: a random id and the start time (HelloReply fields 6 and 7), fixed
// when the program starts.
const std::string& DaemonInstanceId();
int64_t DaemonStartTimeUs();
void FillDaemonInstance(proto::HelloReply* hello);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_SERVICE_H_
