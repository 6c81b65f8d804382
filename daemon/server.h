#ifndef PANOLOC_DAEMON_SERVER_H_
#define PANOLOC_DAEMON_SERVER_H_

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include "daemon/service.h"
#include "proto/api.pb.h"
#include "proto/framing.h"

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace panoloc::daemon {

// Limits of the TCP server (docs/protocol.md, "Limits").
struct ServerOptions {
  std::string address = "127.0.0.1";  // numeric address or host name to bind
  uint16_t port = 7878;               // 0: an ephemeral port (see Server::port())
  std::string token;                  // the daemon's token; checked whenever a client sends one
  // The watch token: a session that sends it may use only the requests that change nothing
  // (daemon/access.h); the others are refused with PERMISSION_DENIED. Empty: none.
  std::string watch_token;
  bool require_token = false;  // refuse a Hello without the right token
  // TLS (docs/security.md, "Transport security"). When set, every connection from beyond
  // loopback must speak TLS (a plain one gets a refusal saying so); one from a loopback address
  // may speak TLS or plain, told apart by its first bytes.
  std::shared_ptr<boost::asio::ssl::context> tls;
  size_t max_frame_bytes = wire::kMaxFrameBytes;
  // Frames before the handshake (a Hello is a few dozen bytes).
  size_t max_hello_frame_bytes = 4096;
  size_t max_queued_events = 256;  // per session; beyond, the oldest droppable event goes
  // Per session: at this many queued replies, or queued reply bytes, or requests in flight, the
  // server stops reading the session's requests until its replies are written.
  size_t max_queued_replies = 1024;
  size_t max_queued_bytes = 1 << 20;
  size_t max_in_flight = 64;  // requests per session awaiting a reply
  // Requests passed to the service (the engine) and not answered yet, over all sessions. The
  // others wait at the server, one queue per session, in order; each free place goes to the
  // session with the fewest requests at the engine; among equals, to the one served the longest
  // ago (a new session first), and among those to one whose next request is cheap (GetStatus,
  // GetGoalResult, CancelGoal, SimTruePose). So a new session's status waits behind at most
  // this many other requests, however many sessions pipeline. A session whose queued replies
  // are at their bound gets no place until its client reads.
  size_t max_engine_in_flight = 16;
  // Handshaken sessions. When full, a new Hello closes the session idle the longest (that has no
  // request in flight, not counting requests held back because its client does not read its
  // replies); a peer address at its own limit closes its own longest idle instead.
  size_t max_sessions = 64;
  size_t max_sessions_per_peer = 16;  // addresses beyond loopback (see limit_loopback_peers)
  bool limit_loopback_peers = false;  // also apply max_sessions_per_peer to loopback clients
  // Connections not handshaken yet; beyond, the oldest of them is closed.
  size_t max_pending = 64;
  std::chrono::milliseconds handshake_timeout{10000};
  // A handshaken session without subscriptions or requests in flight that sends nothing for this
  // long is closed.
  std::chrono::milliseconds idle_timeout{600000};
  // After this many wrong tokens from one address within token_block, every Hello with a token
  // from it is refused for token_block (one without a token guesses nothing and is not).
  int max_wrong_tokens = 5;
  std::chrono::milliseconds token_block{60000};
  // Pause of the accept loop after a failed accept (e.g. out of file descriptors).
  std::chrono::milliseconds accept_backoff{100};
  // Empty when valid, otherwise a message naming the field.
  std::string Validate() const;
};

class Session;

// Routes protobuf's own log lines (e.g. about a string that is not UTF-8 in a peer's frame) to
// stderr with a "panolocd: protobuf" prefix, at most a few per 10 s with a count of the rest, so
// that a hostile peer cannot flood the journal. Idempotent; Server::Start calls it.
void InstallProtobufLogHandler();

// The TCP front of panolocd: accepts connections, runs the handshake, frames messages, routes
// requests to a Service and events to subscribed sessions. Runs on one io_context thread;
// Publish() may be called from any thread.
class Server : public EventSink {
 public:
  Server(boost::asio::io_context& io, ServerOptions options, Service* service);
  ~Server() override;
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Sets the service when it could not be passed to the constructor (it is built after the
  // server). Call before Start().
  void set_service(Service* service) { service_ = service; }
  // Binds and starts accepting. Returns an error message, empty on success.
  std::string Start();
  // The bound port (after a successful Start).
  uint16_t port() const { return port_; }
  // The bound address as text, e.g. "127.0.0.1".
  const std::string& bound_address() const { return bound_address_; }
  // Stops accepting and closes every session. Call on the io thread (or before it runs).
  void Stop();

  void Publish(proto::Event event, uint64_t owner_session) override;

  // A Service for the daemon's other front ends (the web gateway): their requests reach the
  // service set above through the same bound at the engine as the sessions' requests, each
  // front-end session id with its own queue, in order. Its Handle must be called on the io
  // thread; the reply comes from the io thread.
  Service* front_end_service() { return &front_end_service_; }

  // Handshaken sessions (thread-safe).
  size_t session_count() const { return handshaken_sessions_.load(); }
  // Events not delivered because the server's own backlog was full (thread-safe).
  uint64_t events_dropped() const { return events_dropped_.load(); }
  // Connections not handshaken yet, failed accepts, sessions closed to make room, bytes queued
  // for writing over all sessions (thread-safe).
  size_t pending_count() const { return pending_sessions_.load(); }
  uint64_t accept_errors() const { return accept_errors_.load(); }
  uint64_t sessions_evicted() const { return sessions_evicted_.load(); }
  int64_t queued_bytes() const { return queued_bytes_.load(); }
  // Requests at the service not answered yet, and requests read but waiting at the server for a
  // place there, over all sessions (thread-safe).
  size_t engine_in_flight() const { return engine_in_flight_.load(); }
  size_t requests_waiting() const { return requests_waiting_.load(); }

 private:
  friend class Session;
  void DoAccept();
  void Fanout(const proto::Event& event, uint64_t owner_session);
  void RemoveSession(uint64_t id);
  // Passes waiting requests to the service while it has fewer than max_engine_in_flight.
  void Dispatch();
  void HandleFrontEnd(uint64_t session_id, const proto::Request& request, ReplyFn reply);
  void DispatchFrontEnd(uint64_t session_id);
  class FrontEndService : public Service {
   public:
    explicit FrontEndService(Server* server) : server_(server) {}
    void Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) override {
      server_->HandleFrontEnd(session_id, request, std::move(reply));
    }

   private:
    Server* server_;
  };
  // A front-end session's requests waiting for a place at the service, its count there and the
  // dispatch_ticket_ of its last request there (or of its first request's arrival).
  struct FrontEndQueue {
    std::deque<std::pair<proto::Request, ReplyFn>> waiting;
    size_t at_engine = 0;
    uint64_t last_dispatch = 0;
  };
  FrontEndService front_end_service_{this};
  std::map<uint64_t, FrontEndQueue>
      front_end_;  // entries with nothing waiting or at the service go
  // Closes the oldest connection not handshaken yet; false when there is none.
  bool EvictOldestPending();
  // Makes room for a new session of `peer`: true when there is room (possibly after closing
  // the longest idle session), false when every session is busy. An empty `peer` closes the
  // longest idle session whatever the count; `close_now` closes it without a last reply.
  bool MakeRoomFor(const std::string& peer, bool close_now);
  // Wrong tokens per peer address: counts one; says whether (and how long) `peer` is refused.
  void NoteWrongToken(const std::string& peer);
  std::chrono::steady_clock::duration TokenBlockLeft(const std::string& peer);
  struct WrongTokens {
    int count = 0;
    std::chrono::steady_clock::time_point first;
  };
  std::map<std::string, WrongTokens> wrong_tokens_;

  boost::asio::io_context& io_;
  ServerOptions options_;
  Service* service_;
  boost::asio::ip::tcp::acceptor acceptor_;
  uint16_t port_ = 0;
  std::string bound_address_;
  uint64_t next_session_id_ = 1;
  std::map<uint64_t, std::shared_ptr<Session>> sessions_;
  std::atomic<size_t> handshaken_sessions_{0};
  std::atomic<int64_t> pending_events_{0};
  std::atomic<uint64_t> events_dropped_{0};
  std::atomic<size_t> pending_sessions_{0};
  std::atomic<uint64_t> accept_errors_{0};
  std::atomic<uint64_t> sessions_evicted_{0};
  std::atomic<int64_t> queued_bytes_{0};
  std::atomic<size_t> engine_in_flight_{0};
  std::atomic<size_t> requests_waiting_{0};
  uint64_t dispatch_ticket_ = 0;  // counts the requests passed to the service
  bool dispatching_ = false;
  // Replies posted to the io thread check it, so that one arriving after the server is gone
  // does nothing.
  std::shared_ptr<int> alive_ = std::make_shared<int>(0);
  boost::asio::steady_timer accept_timer_;
  bool stopped_ = false;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_SERVER_H_
