#ifndef PANOLOC_DAEMON_SERVER_H_
#define PANOLOC_DAEMON_SERVER_H_

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "daemon/service.h"
#include "proto/api.pb.h"
#include "proto/framing.h"

namespace panoloc::daemon {

// Limits of the TCP server (docs/protocol.md, "Limits").
struct ServerOptions {
  std::string address = "127.0.0.1";  // numeric address or host name to bind
  uint16_t port = 7878;               // 0: an ephemeral port (see Server::port())
  std::string token;                  // the daemon's token; checked whenever a client sends one
  bool require_token = false;         // refuse a Hello without the right token
  size_t max_frame_bytes = wire::kMaxFrameBytes;
  size_t max_queued_events = 256;    // per session; beyond, the oldest droppable event goes
  size_t max_queued_replies = 1024;  // per session; beyond, the session is closed
  size_t max_in_flight = 64;         // requests per session awaiting a reply
  size_t max_sessions = 32;
  std::chrono::milliseconds handshake_timeout{10000};
  // Empty when valid, otherwise a message naming the field.
  std::string Validate() const;
};

class Session;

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

  // Handshaken sessions (thread-safe).
  size_t session_count() const { return handshaken_sessions_.load(); }
  // Events not delivered because the server's own backlog was full (thread-safe).
  uint64_t events_dropped() const { return events_dropped_.load(); }

 private:
  friend class Session;
  void DoAccept();
  void Fanout(const proto::Event& event, uint64_t owner_session);
  void RemoveSession(uint64_t id);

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
  bool stopped_ = false;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_SERVER_H_
