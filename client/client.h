#ifndef PANOLOC_CLIENT_CLIENT_H_
#define PANOLOC_CLIENT_CLIENT_H_

// The C++ client of panolocd: one interface (Client) that the CLI and the tests use, with a
// socket implementation (SocketClient). docs/protocol.md describes what goes over the wire.

#include <atomic>
#include <boost/system/error_code.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "proto/api.pb.h"

namespace panoloc::client {

// API version this client speaks.
inline constexpr uint32_t kApiMajor = 1;
inline constexpr uint32_t kApiMinor = 7;
inline constexpr uint16_t kDefaultPort = 7878;

using Duration = std::chrono::milliseconds;
using Code = proto::Status::Code;

// Result of a call. Codes are the daemon's (gRPC numbering); two are produced by the client
// itself: DEADLINE_EXCEEDED (no reply in time) and UNAVAILABLE (not connected / connection lost).
struct Status {
  Code code = proto::Status::OK;
  std::string message;

  bool ok() const { return code == proto::Status::OK; }
  // "NOT_FOUND: no spot named 'x'" (just "OK" when ok).
  std::string ToString() const;
  static Status Ok() { return {}; }
  static Status FromProto(const proto::Status& status);
};

const char* CodeName(Code code);

// Called with each progress event of a goal being waited for, on the waiting thread.
using ProgressFn = std::function<void(const proto::GoalProgress& progress)>;

// The client interface. Implementations provide the transport (Call and the event feed);
// everything else is built on it. Thread-safe: calls may come from several threads.
class Client {
 public:
  Client() = default;
  virtual ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // ---- transport ----
  // Sends `request` (its id is assigned here) and waits up to `timeout` for the reply. The
  // returned status is the reply's status, or a client-side DEADLINE_EXCEEDED / UNAVAILABLE.
  // `reply` (may be null) receives the whole reply.
  virtual Status Call(proto::Request request, proto::Reply* reply, Duration timeout) = 0;
  virtual bool connected() const = 0;
  // Closes the connection; pending and later calls fail with UNAVAILABLE.
  virtual void Close() = 0;

  // ---- requests (timeouts default to default_timeout()) ----
  Status GetStatus(proto::GetStatusReply* out);
  // Replaces this session's subscriptions.
  Status Subscribe(const std::vector<proto::SubscribeRequest::Topic>& topics);

  // Goals: on success `*goal_id` is the accepted goal's id.
  Status StartCalibrate(uint64_t* goal_id);
  Status StartLearnSpot(const std::string& name, std::optional<std::pair<double, double>> at,
                        uint64_t* goal_id);
  Status StartGoto(const std::string& name, uint64_t* goal_id);
  Status CancelGoal(uint64_t goal_id);
  Status GetGoalResult(uint64_t goal_id, proto::GoalInfo* out);
  // Waits for the final result of `goal_id` (delivered as an event to the session that started
  // it), calling `on_progress` for each progress event. The returned status is about waiting
  // (DEADLINE_EXCEEDED, UNAVAILABLE); the outcome is in `result->state()`.
  Status WaitGoal(uint64_t goal_id, Duration timeout, const ProgressFn& on_progress,
                  proto::GoalInfo* result);

  Status ListSpots(std::vector<proto::SpotInfo>* out);
  Status RenameSpot(const std::string& name, const std::string& new_name);
  Status ForgetSpot(const std::string& name);
  Status ListTargets(std::vector<proto::TargetInfo>* out);
  Status RenameTarget(const std::string& name, const std::string& new_name);
  Status ForgetTarget(const std::string& name);
  Status MemorizeTarget(const std::string& name, bool overwrite, proto::TargetInfo* out);
  Status ExportSpot(const std::string& name, std::string* file);
  Status ImportSpot(const std::string& file, const std::string& name, proto::SpotInfo* out);
  Status SimTeleport(double x_m, double y_m, double heading_deg);
  Status SimTruePose(proto::SimPose* out);
  // Lets `seconds` of robot time pass (SimAdvanceRequest); waits for it at most `timeout`.
  Status SimAdvance(double seconds, Duration timeout, proto::SimPose* out = nullptr);
  Status ClearFault();

  // ---- events ----
  // Pops the next event (all kinds, in arrival order). False on timeout or when disconnected
  // and nothing is left. The queue keeps at most max_queued_events(); older ones are dropped.
  bool NextEvent(proto::Event* event, Duration timeout);
  // Pops events until one satisfies `pred` (the others are discarded). False on timeout.
  bool WaitForEvent(const std::function<bool(const proto::Event&)>& pred, Duration timeout,
                    proto::Event* event = nullptr);
  // Events dropped by this client's own queue because nobody popped them.
  uint64_t events_dropped_locally() const;

  Duration default_timeout() const { return default_timeout_; }
  void set_default_timeout(Duration timeout) { default_timeout_ = timeout; }
  static constexpr size_t max_queued_events() { return 4096; }

 protected:
  // For implementations: hand over an event from the daemon (any thread).
  void DeliverEvent(const proto::Event& event);
  // For implementations: the connection is gone; wakes every waiter.
  void DeliverDisconnected(const Status& why);
  uint64_t NextRequestId() { return next_request_id_.fetch_add(1); }

 private:
  struct GoalTrack {
    std::deque<proto::GoalProgress> progress;  // not yet handed to a waiter (bounded)
    std::optional<proto::GoalInfo> result;
  };
  GoalTrack& Track(uint64_t goal_id);  // mutex_ held

  Duration default_timeout_{10000};
  std::atomic<uint64_t> next_request_id_{1};
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<proto::Event> events_;
  uint64_t local_drops_ = 0;
  std::map<uint64_t, GoalTrack> goals_;
  std::optional<Status> disconnected_;
};

struct ConnectOptions {
  std::string host = "127.0.0.1";
  uint16_t port = kDefaultPort;
  // Sent in Hello. Empty: none (fine for a daemon on loopback without --require-token).
  std::string token;
  // SHA-256 fingerprint of the daemon's TLS certificate (`panolocd token` prints it; the forms
  // of client/fingerprint.h). When given, the connection is TLS and a daemon presenting another
  // certificate is refused. When empty, a daemon beyond loopback is reached over TLS pinned to
  // the certificate in the local data directory (LocalFingerprint), one on loopback over plain
  // TCP.
  std::string fingerprint;
  // Plain TCP to a daemon beyond loopback (one started with --insecure).
  bool insecure = false;
  std::string client_name = "panoloc-client";
  Duration timeout{5000};  // connect + handshake
  // API version to announce; only tests change these.
  uint32_t api_major = kApiMajor;
  uint32_t api_minor = kApiMinor;
};

// The token a local client should send when none is given: $PANOLOC_TOKEN, else the contents of
// the token file in the default data directory ($PANOLOC_DATA_DIR or ~/.local/share/panoloc)
// when readable, else empty.
std::string DefaultToken();

// The fingerprint a client should pin when none is given: $PANOLOC_FINGERPRINT, else empty.
std::string DefaultFingerprint();
// The fingerprint of the certificate in the default data directory (DATA_DIR/tls.crt) when
// readable, else empty; `path` (may be null) receives the file's path.
std::string LocalFingerprint(std::string* path = nullptr);

// A client over TCP, or TLS (ConnectOptions::fingerprint). Connect() performs the handshake; a
// refused handshake returns its status (UNAUTHENTICATED, FAILED_PRECONDITION, ...). A thread of its
// own reads, writes and delivers replies and events.
class SocketClient : public Client {
 public:
  ~SocketClient() override;

  static Status Connect(const ConnectOptions& options, std::unique_ptr<SocketClient>* out);

  Status Call(proto::Request request, proto::Reply* reply, Duration timeout) override;
  bool connected() const override;
  void Close() override;

  const proto::HelloReply& hello() const { return hello_; }
  // The connection is TLS (with the pinned certificate).
  bool is_tls() const;

 private:
  struct Impl;
  explicit SocketClient(std::unique_ptr<Impl> impl);
  // On the io thread.
  void StartRead();
  void OnRead(const boost::system::error_code& ec, size_t n);
  void DoWrite();
  // The connection has ended (for `why`): wakes every waiter. Idempotent.
  void Finish(const std::string& why);

  std::unique_ptr<Impl> impl_;
  proto::HelloReply hello_;
};

}  // namespace panoloc::client

#endif  // PANOLOC_CLIENT_CLIENT_H_
