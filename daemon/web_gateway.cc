#include "daemon/web_gateway.h"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/core/detect_ssl.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <deque>
#include <iostream>
#include <type_traits>

#include "client/json.h"
#include "daemon/access.h"
#include "daemon/spot_picture.h"
#include "daemon/web_assets.h"

namespace panoloc::daemon {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using asio::ip::tcp;
using boost::system::error_code;
using PlainStream = beast::tcp_stream;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

namespace {

bool IsDroppable(const proto::Event& event) {
  return event.body_case() != proto::Event::kState &&
         event.body_case() != proto::Event::kGoalResult;
}

proto::SubscribeRequest::Topic TopicOf(const proto::Event& event) {
  switch (event.body_case()) {
    case proto::Event::kBearing:
      return proto::SubscribeRequest::BEARING;
    case proto::Event::kPose:
      return proto::SubscribeRequest::POSE;
    case proto::Event::kState:
      return proto::SubscribeRequest::STATE;
    case proto::Event::kGoalProgress:
    case proto::Event::kGoalResult:
      return proto::SubscribeRequest::GOALS;
    case proto::Event::kParticles:
      return proto::SubscribeRequest::PARTICLES;
    default:
      return proto::SubscribeRequest::TOPIC_UNSPECIFIED;
  }
}

std::string EnvelopeJson(const proto::Reply& reply) {
  proto::Envelope env;
  *env.mutable_reply() = reply;
  return client::ToJsonText(env);
}

std::string EnvelopeJson(const proto::Event& event) {
  proto::Envelope env;
  *env.mutable_event() = event;
  return client::ToJsonText(env);
}

// The value of `key` in the query of `target` ("/ws?token=abc"), empty when absent.
std::string QueryValue(std::string_view target, const std::string& key) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const auto amp = query.find('&');
    std::string_view pair = query.substr(0, amp);
    if (pair.substr(0, key.size() + 1) == key + "=")
      return std::string(pair.substr(key.size() + 1));
    if (amp == std::string_view::npos) break;
    query = query.substr(amp + 1);
  }
  return {};
}

// Parses a Request from its JSON mapping. Empty on success, else what is wrong.
std::string ParseRequest(const std::string& text, proto::Request* request) {
  google::protobuf::util::JsonParseOptions o;
  o.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(text, request, o);
  if (!status.ok())
    return "not a Request in the JSON mapping of proto/api.proto: " + std::string(status.message());
  return {};
}

}  // namespace

// What the gateway needs of a WebSocket session, whatever its stream.
class WebSessionBase {
 public:
  virtual ~WebSessionBase() = default;
  virtual bool Wants(proto::SubscribeRequest::Topic topic) const = 0;
  virtual void SendEvent(const proto::Event& event) = 0;
  virtual void Close() = 0;
};

// One WebSocket client: requests in, replies and events out, a bounded queue like a TCP
// session's.
template <typename Stream>
class WebSession : public WebSessionBase, public std::enable_shared_from_this<WebSession<Stream>> {
 public:
  WebSession(WebGateway* gateway, Stream stream, uint64_t id, Access access)
      : gateway_(gateway), ws_(std::move(stream)), id_(id), access_(access) {}
  using std::enable_shared_from_this<WebSession<Stream>>::shared_from_this;
  using std::enable_shared_from_this<WebSession<Stream>>::weak_from_this;

  void Accept(http::request<http::string_body> request) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(gateway_->options_.max_message_bytes);
    ws_.text(true);
    upgrade_ = std::move(request);
    auto self = shared_from_this();
    ws_.async_accept(upgrade_, [self](const error_code& ec) {
      if (ec) return;
      self->gateway_->sessions_[self->id_] = self;
      self->DoRead();
    });
  }

  bool Wants(proto::SubscribeRequest::Topic topic) const override {
    return std::find(topics_.begin(), topics_.end(), topic) != topics_.end();
  }

  void SendEvent(const proto::Event& event) override {
    const bool droppable = IsDroppable(event);
    if (droppable && queued_droppable_ >= gateway_->options_.max_queued_events) {
      // Drop the oldest queued droppable event that is not being written.
      for (auto it = queue_.begin() + (writing_ ? 1 : 0); it != queue_.end(); ++it) {
        if (it->droppable) {
          queued_bytes_ -= it->text.size();
          queue_.erase(it);
          --queued_droppable_;
          break;
        }
      }
    }
    proto::Event e = event;
    e.set_sequence(++sequence_);
    if (droppable) ++queued_droppable_;
    Queue(EnvelopeJson(e), droppable);
  }

  void Close() override {
    if (closed_) return;
    closed_ = true;
    error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  struct Out {
    std::string text;
    bool droppable = false;
  };

  void DoRead() {
    auto self = shared_from_this();
    ws_.async_read(buffer_, [self](const error_code& ec, size_t) {
      if (ec) {
        self->closed_ = true;
        self->gateway_->sessions_.erase(self->id_);
        return;
      }
      const std::string text = beast::buffers_to_string(self->buffer_.data());
      self->buffer_.consume(self->buffer_.size());
      self->OnMessage(text);
      self->ReadOrPause();
    });
  }

  // The client has this much to collect: reading its requests waits until it has read some.
  bool Full() const {
    const WebGatewayOptions& o = gateway_->options_;
    return queue_.size() >= o.max_queued_replies || queued_bytes_ >= o.max_queued_bytes;
  }

  void ReadOrPause() {
    if (closed_) return;
    if (Full()) {
      if (!paused_) ++gateway_->reads_paused_;
      paused_ = true;
      return;
    }
    paused_ = false;
    DoRead();
  }

  void OnMessage(const std::string& text) {
    proto::Request request;
    if (std::string err = ParseRequest(text, &request); !err.empty()) {
      return Reply(MakeReply(0, proto::Status::INVALID_ARGUMENT, err));
    }
    const uint64_t rid = request.id();
    if (std::string why = CheckAccess(access_, request); !why.empty()) {
      return Reply(MakeReply(rid, proto::Status::PERMISSION_DENIED, why));
    }
    switch (request.body_case()) {
      case proto::Request::kHello: {
        // The WebSocket was authorised when it opened; a Hello just says who the daemon is.
        proto::Reply reply = OkReply(rid);
        auto* hr = reply.mutable_hello();
        hr->set_api_major(kApiMajor);
        hr->set_api_minor(kApiMinor);
        hr->set_daemon_version(kDaemonVersion);
        hr->set_session_id(id_);
        hr->set_max_frame_bytes(static_cast<uint32_t>(gateway_->options_.max_message_bytes));
        hr->set_read_only(access_ == Access::kReadOnly);
        FillDaemonInstance(hr);
        return Reply(reply);
      }
      case proto::Request::kSubscribe: {
        std::vector<proto::SubscribeRequest::Topic> topics;
        for (int t : request.subscribe().topics()) {
          if (t <= proto::SubscribeRequest::TOPIC_UNSPECIFIED ||
              !proto::SubscribeRequest::Topic_IsValid(t)) {
            return Reply(MakeReply(rid, proto::Status::INVALID_ARGUMENT,
                                   "unknown subscription topic " + std::to_string(t)));
          }
          topics.push_back(static_cast<proto::SubscribeRequest::Topic>(t));
        }
        topics_ = std::move(topics);
        return Reply(OkReply(rid));
      }
      case proto::Request::BODY_NOT_SET:
        return Reply(MakeReply(rid, proto::Status::UNIMPLEMENTED, "a request needs a body"));
      default:
        break;
    }
    if (in_flight_ >= gateway_->options_.max_in_flight) {
      return Reply(MakeReply(rid, proto::Status::RESOURCE_EXHAUSTED,
                             "too many requests in flight (limit " +
                                 std::to_string(gateway_->options_.max_in_flight) + ")"));
    }
    ++in_flight_;
    std::weak_ptr<WebSession> weak = weak_from_this();
    asio::io_context* io = &gateway_->io_;
    gateway_->service_->Handle(id_, request, [weak, io](proto::Reply reply) {
      asio::post(*io, [weak, reply = std::move(reply)]() mutable {
        if (auto self = weak.lock()) {
          --self->in_flight_;
          self->Reply(reply);
        }
      });
    });
  }

  void Reply(const proto::Reply& reply) { Queue(EnvelopeJson(reply), false); }

  void Queue(std::string text, bool droppable) {
    if (closed_) return;
    queued_bytes_ += text.size();
    queue_.push_back({std::move(text), droppable});
    DoWrite();
  }

  void DoWrite() {
    if (writing_ || queue_.empty() || closed_) return;
    writing_ = true;
    auto self = shared_from_this();
    ws_.async_write(asio::buffer(queue_.front().text), [self](const error_code& ec, size_t) {
      self->writing_ = false;
      if (self->queue_.front().droppable) --self->queued_droppable_;
      self->queued_bytes_ -= self->queue_.front().text.size();
      self->queue_.pop_front();
      if (ec) {
        self->Close();
        return;
      }
      self->DoWrite();
      if (self->paused_) self->ReadOrPause();  // room again: read the next request
    });
  }

  WebGateway* gateway_;
  websocket::stream<Stream> ws_;
  http::request<http::string_body> upgrade_;
  uint64_t id_;
  Access access_;  // by the token the WebSocket opened with
  beast::flat_buffer buffer_;
  std::deque<Out> queue_;
  size_t queued_droppable_ = 0;
  size_t queued_bytes_ = 0;  // of queue_'s texts
  bool paused_ = false;      // not reading: the client has too much to collect (Full)
  bool writing_ = false;
  bool closed_ = false;
  size_t in_flight_ = 0;
  uint64_t sequence_ = 0;
  std::vector<proto::SubscribeRequest::Topic> topics_;
};

// One HTTP connection: the page's files, /api/info, POST /api/request, or the upgrade to a
// WebSocket at /ws. `buffer` holds bytes already read (while telling TLS from plain).
template <typename Stream>
class HttpConnection : public std::enable_shared_from_this<HttpConnection<Stream>> {
 public:
  HttpConnection(WebGateway* gateway, Stream stream, beast::flat_buffer buffer)
      : gateway_(gateway), stream_(std::move(stream)), buffer_(std::move(buffer)) {
    error_code ec;
    const auto peer = beast::get_lowest_layer(stream_).socket().remote_endpoint(ec).address();
    peer_loopback_ = !ec && IsLoopbackPeer(peer);
  }
  using std::enable_shared_from_this<HttpConnection<Stream>>::shared_from_this;

  // For a plain request where TLS is required: answers every request by saying so.
  void set_refuse_plain() { refuse_plain_ = true; }

  void Start() {
    if constexpr (std::is_same_v<Stream, TlsStream>) {
      beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(30));
      auto self = shared_from_this();
      stream_.async_handshake(asio::ssl::stream_base::server, buffer_.data(),
                              [self](const error_code& ec, size_t used) {
                                if (ec) return;  // not TLS 1.3: the connection closes
                                self->buffer_.consume(used);
                                self->DoRead();
                              });
    } else {
      DoRead();
    }
  }

 private:
  void ShutdownSocket(tcp::socket::shutdown_type how) {
    error_code ignored;
    beast::get_lowest_layer(stream_).socket().shutdown(how, ignored);
  }

  void DoRead() {
    request_ = {};
    beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(30));
    auto self = shared_from_this();
    http::async_read(stream_, buffer_, request_, [self](const error_code& ec, size_t) {
      if (ec) {
        self->ShutdownSocket(tcp::socket::shutdown_both);
        return;
      }
      self->OnRequest();
    });
  }

  // Empty when the request may use the API, else why not. `*access`: what its token allows.
  std::string Authorize(Access* access = nullptr) const {
    if (access) *access = Access::kFull;
    std::string token =
        QueryValue(std::string_view(request_.target().data(), request_.target().size()), "token");
    const auto auth = request_[http::field::authorization];
    if (token.empty() && auth.substr(0, 7) == "Bearer ") token = std::string(auth.substr(7));
    const WebGatewayOptions& o = gateway_->options_;
    switch (CheckToken(token, o.token, o.watch_token, o.require_token || !peer_loopback_)) {
      case TokenCheck::kWrongToken:
        return "wrong token";
      case TokenCheck::kMissingToken:
        return "this daemon requires a token (see `panolocd token`; open the page as "
               "http://HOST:PORT/#token=TOKEN)";
      case TokenCheck::kReadOnly:
        if (access) *access = Access::kReadOnly;
        return {};
      case TokenCheck::kFull:
        if (!token.empty()) return {};
        break;
    }
    // The free access on loopback is not for pages of other sites the browser has open, nor
    // for a name that resolves to loopback only for a while (DNS rebinding).
    const std::string host(request_[http::field::host].data(), request_[http::field::host].size());
    const std::string name = host.rfind(']') != std::string::npos
                                 ? host.substr(0, host.rfind(']') + 1)
                                 : host.substr(0, host.find(':'));
    if (name != "localhost" && name != "[::1]" && name.rfind("127.", 0) != 0) {
      return "the page was opened as " + host +
             ": without the token only 127.0.0.1, [::1] or localhost are served";
    }
    const auto origin = request_[http::field::origin];
    if (!origin.empty() && origin != "http://" + std::string(request_[http::field::host])) {
      return "a page from " + std::string(origin) + " must send the token";
    }
    return {};
  }

  void OnRequest() {
    const std::string target(request_.target().data(), request_.target().size());
    const std::string path = target.substr(0, target.find('?'));
    if (refuse_plain_) {
      const std::string host(request_[http::field::host].data(),
                             request_[http::field::host].size());
      request_.keep_alive(false);
      return Respond(http::status::bad_request, "text/plain",
                     "this daemon serves HTTPS to clients beyond loopback: open https://" +
                         (host.empty() ? std::string("HOST:PORT") : host) +
                         "/ and check that the certificate's SHA-256 fingerprint is the one "
                         "`panolocd token` prints\n");
    }
    if (websocket::is_upgrade(request_)) {
      if (path != "/ws")
        return Respond(http::status::not_found, "application/json",
                       R"({"error":"the WebSocket is at /ws"})");
      Access access = Access::kFull;
      if (std::string why = Authorize(&access); !why.empty()) {
        return Respond(http::status::unauthorized, "application/json",
                       nlohmann::json{{"error", why}}.dump());
      }
      if (gateway_->sessions_.size() >= gateway_->options_.max_sessions) {
        return Respond(http::status::service_unavailable, "application/json",
                       R"({"error":"too many WebSocket sessions"})");
      }
      const uint64_t id = gateway_->next_session_id_++;
      beast::get_lowest_layer(stream_).expires_never();
      auto session = std::make_shared<WebSession<Stream>>(gateway_, std::move(stream_), id, access);
      session->Accept(std::move(request_));
      return;
    }
    if (path == "/api/info" && request_.method() == http::verb::get) {
      nlohmann::json info = {{"api_major", kApiMajor},
                             {"api_minor", kApiMinor},
                             {"daemon_version", kDaemonVersion},
                             {"daemon_instance_id", DaemonInstanceId()},
                             {"daemon_start_time_us", DaemonStartTimeUs()},
                             {"token_required", !Authorize().empty()}};
      return Respond(http::status::ok, "application/json", info.dump());
    }
    if (path == "/api/spot.png" &&
        (request_.method() == http::verb::get || request_.method() == http::verb::head)) {
      if (std::string why = Authorize(); !why.empty()) {
        return Respond(http::status::unauthorized, "application/json",
                       nlohmann::json{{"error", why}}.dump());
      }
      asio::io_context* io = &gateway_->io_;
      auto self = shared_from_this();  // kept until the picture is written
      HandleSpotPictureRequest(
          gateway_->service_, gateway_->next_session_id_++,
          DecodeQueryValue(QueryValue(target, "name")),
          [self, io](int status, std::string type, std::string body) {
            asio::post(*io, [self, status, type = std::move(type), body = std::move(body)]() {
              self->Respond(static_cast<http::status>(status), type, body);
            });
          });
      return;
    }
    if (path == "/api/request") {
      if (request_.method() != http::verb::post) {
        return Respond(http::status::method_not_allowed, "application/json",
                       R"({"error":"POST a Request as JSON"})");
      }
      Access access = Access::kFull;
      if (std::string why = Authorize(&access); !why.empty()) {
        return Respond(http::status::unauthorized, "application/json",
                       nlohmann::json{{"error", why}}.dump());
      }
      proto::Request request;
      if (std::string err = ParseRequest(request_.body(), &request); !err.empty()) {
        return Respond(http::status::bad_request, "application/json",
                       EnvelopeJson(MakeReply(0, proto::Status::INVALID_ARGUMENT, err)));
      }
      if (std::string why = CheckAccess(access, request); !why.empty()) {
        return Respond(
            http::status::forbidden, "application/json",
            EnvelopeJson(MakeReply(request.id(), proto::Status::PERMISSION_DENIED, why)));
      }
      if (request.has_subscribe() || request.has_hello() ||
          request.body_case() == proto::Request::BODY_NOT_SET) {
        return Respond(http::status::bad_request, "application/json",
                       EnvelopeJson(MakeReply(request.id(), proto::Status::INVALID_ARGUMENT,
                                              "Hello and Subscribe are for the WebSocket (/ws)")));
      }
      asio::io_context* io = &gateway_->io_;
      auto self = shared_from_this();  // kept until the reply is written
      gateway_->service_->Handle(
          gateway_->next_session_id_++, request, [self, io](proto::Reply reply) {
            asio::post(*io, [self, reply = std::move(reply)]() {
              self->Respond(http::status::ok, "application/json", EnvelopeJson(reply));
            });
          });
      return;
    }
    if (request_.method() != http::verb::get && request_.method() != http::verb::head) {
      return Respond(http::status::method_not_allowed, "text/plain", "GET only\n");
    }
    const WebAsset* asset = FindWebAsset(path == "/" ? "index.html" : path.substr(1));
    if (!asset) return Respond(http::status::not_found, "text/plain", "not found: " + path + "\n");
    Respond(http::status::ok, asset->content_type, std::string(asset->content));
  }

  void Respond(http::status status, const std::string& type, std::string body) {
    auto res = std::make_shared<http::response<http::string_body>>(status, request_.version());
    res->set(http::field::server, std::string("panolocd/") + kDaemonVersion);
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-store");
    res->keep_alive(request_.keep_alive());
    res->body() = std::move(body);
    res->prepare_payload();
    auto self = shared_from_this();
    http::async_write(stream_, *res, [self, res](const error_code& ec, size_t) {
      if (ec || !res->keep_alive()) {
        self->ShutdownSocket(tcp::socket::shutdown_send);
        return;
      }
      self->DoRead();
    });
  }

  WebGateway* gateway_;
  Stream stream_;
  beast::flat_buffer buffer_;
  http::request<http::string_body> request_;
  bool peer_loopback_ = false;
  bool refuse_plain_ = false;
};

// Reads a connection's first bytes on a TLS gateway and hands it on: TLS, plain from loopback,
// or plain from beyond loopback (told to use https://).
void DetectAndServe(WebGateway* gateway, tcp::socket socket, asio::ssl::context* ctx) {
  struct Detect {
    PlainStream stream;
    beast::flat_buffer buffer;
  };
  auto d = std::make_shared<Detect>(Detect{PlainStream(std::move(socket)), {}});
  d->stream.expires_after(std::chrono::seconds(30));
  beast::async_detect_ssl(d->stream, d->buffer, [gateway, ctx, d](const error_code& ec, bool tls) {
    if (ec) return;
    if (tls) {
      std::make_shared<HttpConnection<TlsStream>>(gateway, TlsStream(std::move(d->stream), *ctx),
                                                  std::move(d->buffer))
          ->Start();
      return;
    }
    error_code peer_ec;
    const auto peer = d->stream.socket().remote_endpoint(peer_ec).address();
    auto conn = std::make_shared<HttpConnection<PlainStream>>(gateway, std::move(d->stream),
                                                              std::move(d->buffer));
    if (peer_ec || !IsLoopbackPeer(peer)) conn->set_refuse_plain();
    conn->Start();
  });
}

WebGateway::WebGateway(asio::io_context& io, WebGatewayOptions options, Service* service)
    : io_(io), options_(std::move(options)), service_(service), acceptor_(io) {}

WebGateway::~WebGateway() = default;

std::string WebGateway::Start() {
  error_code ec;
  tcp::resolver resolver(io_);
  auto endpoints = resolver.resolve(options_.address, std::to_string(options_.port),
                                    tcp::resolver::numeric_service, ec);
  if (ec || endpoints.empty()) {
    return "web: cannot resolve '" + options_.address + "': " + ec.message();
  }
  const tcp::endpoint endpoint = endpoints.begin()->endpoint();
  acceptor_.open(endpoint.protocol(), ec);
  if (!ec) acceptor_.set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) acceptor_.bind(endpoint, ec);
  if (!ec) acceptor_.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    error_code ignored;
    acceptor_.close(ignored);
    return "web: cannot listen on " + options_.address + ":" + std::to_string(options_.port) +
           ": " + ec.message();
  }
  const tcp::endpoint local = acceptor_.local_endpoint(ec);
  port_ = local.port();
  bound_address_ = local.address().to_string();
  DoAccept();
  return {};
}

void WebGateway::DoAccept() {
  acceptor_.async_accept([this](const error_code& ec, tcp::socket socket) {
    if (stopped_ || ec == asio::error::operation_aborted) return;
    if (!ec && options_.tls) {
      DetectAndServe(this, std::move(socket), options_.tls.get());
    } else if (!ec) {
      std::make_shared<HttpConnection<PlainStream>>(this, PlainStream(std::move(socket)),
                                                    beast::flat_buffer())
          ->Start();
    }
    DoAccept();
  });
}

void WebGateway::Stop() {
  if (stopped_) return;
  stopped_ = true;
  error_code ec;
  acceptor_.close(ec);
  auto sessions = sessions_;
  for (auto& [id, weak] : sessions) {
    if (auto s = weak.lock()) s->Close();
  }
  sessions_.clear();
}

void WebGateway::Publish(proto::Event event, uint64_t owner_session) {
  constexpr int64_t kMaxPending = 4096;
  if (IsDroppable(event) && pending_events_.load() >= kMaxPending) return;
  pending_events_++;
  asio::post(io_, [this, event = std::move(event), owner_session]() {
    pending_events_--;
    Fanout(event, owner_session);
  });
}

void WebGateway::Fanout(const proto::Event& event, uint64_t owner_session) {
  if (stopped_) return;
  const auto topic = TopicOf(event);
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    auto session = it->second.lock();
    if (!session) {
      it = sessions_.erase(it);
      continue;
    }
    const bool own_goal = topic == proto::SubscribeRequest::GOALS && it->first == owner_session;
    if (own_goal || session->Wants(topic)) session->SendEvent(event);
    ++it;
  }
}

}  // namespace panoloc::daemon
