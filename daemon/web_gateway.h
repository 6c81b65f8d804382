#ifndef PANOLOC_DAEMON_WEB_GATEWAY_H_
#define PANOLOC_DAEMON_WEB_GATEWAY_H_

// The web companion's gateway (docs/web.md): HTTP and WebSocket on their own port, in process,
// as one more client of the Service. Serves the page (web/, built into the binary), answers
// requests as JSON (the protobuf JSON mapping of proto/api.proto's Request and Reply, numbers as
// numbers) and forwards events to subscribed WebSocket sessions. Same token rule as the TCP API:
// a sent token is always checked; it is required when the gateway listens beyond loopback, with
// --require-token, and for a page from another origin. With TLS options (beyond loopback) it
// serves HTTPS and WSS; a browser on loopback may still use plain HTTP.

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "daemon/service.h"

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace panoloc::daemon {

struct WebGatewayOptions {
  std::string address = "127.0.0.1";
  uint16_t port = 0;  // 0: an ephemeral port (see WebGateway::port())
  std::string token;
  // The watch token: allows only the requests that change nothing (daemon/access.h); the others
  // get PERMISSION_DENIED (HTTP 403 on /api/request). Empty: none.
  std::string watch_token;
  bool require_token = false;
  // When set: HTTPS (and WSS) with this context; a plain request from beyond loopback gets a
  // page saying to use https://.
  std::shared_ptr<boost::asio::ssl::context> tls;
  size_t max_message_bytes = 1 << 20;
  size_t max_queued_events = 256;  // per WebSocket; beyond, the oldest droppable event goes
  size_t max_in_flight = 64;       // requests per WebSocket awaiting a reply
  // Per WebSocket: while this many replies and events, or this many bytes of them, wait for the
  // client to read, no more of its requests are read (they wait in the socket).
  size_t max_queued_replies = 1024;
  size_t max_queued_bytes = 1 << 20;
  size_t max_sessions = 32;
};

class WebSessionBase;
template <typename Stream>
class WebSession;
template <typename Stream>
class HttpConnection;

class WebGateway : public EventSink {
 public:
  // Runs on `io`'s thread; `service` is not owned.
  WebGateway(boost::asio::io_context& io, WebGatewayOptions options, Service* service);
  ~WebGateway() override;
  WebGateway(const WebGateway&) = delete;
  WebGateway& operator=(const WebGateway&) = delete;

  // When the service is built after the gateway. Call before Start().
  void set_service(Service* service) { service_ = service; }
  // Binds and starts accepting; an error message, empty on success.
  std::string Start();
  void Stop();
  uint16_t port() const { return port_; }
  const std::string& bound_address() const { return bound_address_; }

  // Thread-safe.
  void Publish(proto::Event event, uint64_t owner_session) override;
  // How often a WebSocket stopped reading because its client did not read (thread-safe).
  uint64_t reads_paused() const { return reads_paused_.load(); }

 private:
  template <typename Stream>
  friend class WebSession;
  template <typename Stream>
  friend class HttpConnection;
  void DoAccept();
  void Fanout(const proto::Event& event, uint64_t owner_session);

  boost::asio::io_context& io_;
  WebGatewayOptions options_;
  Service* service_;
  boost::asio::ip::tcp::acceptor acceptor_;
  uint16_t port_ = 0;
  std::string bound_address_;
  // Session ids of the gateway, far from the TCP server's (which count from 1), so that goal
  // ownership never mixes them up.
  uint64_t next_session_id_ = uint64_t{1} << 48;
  std::map<uint64_t, std::weak_ptr<WebSessionBase>> sessions_;
  std::atomic<int64_t> pending_events_{0};
  std::atomic<uint64_t> reads_paused_{0};
  bool stopped_ = false;
};

// Publishes every event to two sinks (the TCP server and the web gateway).
class EventTee : public EventSink {
 public:
  EventTee(EventSink* a, EventSink* b) : a_(a), b_(b) {}
  void Publish(proto::Event event, uint64_t owner_session) override {
    if (b_) b_->Publish(event, owner_session);
    a_->Publish(std::move(event), owner_session);
  }

 private:
  EventSink* a_;
  EventSink* b_;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_WEB_GATEWAY_H_
