#include "daemon/server.h"

#include <google/protobuf/stubs/logging.h>

#include <algorithm>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/stream.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/detect_ssl.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <deque>
#include <iostream>
#include <mutex>
#include <sstream>
#include <tuple>

#include "daemon/access.h"

namespace panoloc::daemon {

namespace asio = boost::asio;
using asio::ip::tcp;
using boost::system::error_code;

namespace {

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
    case proto::Event::BODY_NOT_SET:
      break;
  }
  return proto::SubscribeRequest::TOPIC_UNSPECIFIED;
}

// State changes and goal results are never dropped: there are few of them and a client needs
// every one (exactly one result per goal).
bool IsDroppable(const proto::Event& event) {
  return event.body_case() != proto::Event::kState &&
         event.body_case() != proto::Event::kGoalResult;
}

// Requests the engine answers at once at a small, fixed cost: among sessions otherwise equal for
// a place at the engine (Server::Dispatch), those with one of these next go first.
bool IsCheap(const proto::Request& request) {
  switch (request.body_case()) {
    case proto::Request::kGetStatus:
    case proto::Request::kGetGoalResult:
    case proto::Request::kCancelGoal:
    case proto::Request::kSimTruePose:
      return true;
    default:
      return false;
  }
}

// Names the field numbers of a request body this daemon does not know.
std::string UnknownBodyDescription(const proto::Request& request) {
  const auto& unknown = request.GetReflection()->GetUnknownFields(request);
  std::ostringstream out;
  for (int i = 0; i < unknown.field_count(); ++i) {
    if (i) out << ", ";
    out << unknown.field(i).number();
  }
  return unknown.field_count() ? "field " + out.str() : "no body";
}

// At most kLogBurst protobuf lines per kLogWindow; the rest are counted and summarised.
constexpr int kLogBurst = 5;
constexpr auto kLogWindow = std::chrono::seconds(10);

void ProtobufLogHandler(google::protobuf::LogLevel level, const char* filename, int line,
                        const std::string& message) {
  static std::mutex mu;
  static std::chrono::steady_clock::time_point window_start;
  static int in_window = 0;
  static uint64_t suppressed = 0;
  std::lock_guard<std::mutex> lock(mu);
  const auto now = std::chrono::steady_clock::now();
  if (now - window_start >= kLogWindow) {
    if (suppressed > 0) {
      std::cerr << "panolocd: protobuf: " << suppressed << " more messages suppressed\n";
    }
    window_start = now;
    in_window = 0;
    suppressed = 0;
  }
  if (++in_window > kLogBurst) {
    ++suppressed;
    return;
  }
  static const char* const kLevels[] = {"info", "warning", "error", "fatal"};
  const int index = std::clamp(static_cast<int>(level), 0, 3);
  std::cerr << "panolocd: protobuf " << kLevels[index] << ": " << message << " (" << filename << ":"
            << line << ")\n";
}

}  // namespace

void InstallProtobufLogHandler() {
  static std::once_flag once;
  std::call_once(once, [] { google::protobuf::SetLogHandler(&ProtobufLogHandler); });
}

std::string ServerOptions::Validate() const {
  if (address.empty()) return "server.address must not be empty";
  if (max_frame_bytes < 64) return "server.max_frame_bytes must be >= 64";
  if (max_queued_events < 1) return "server.max_queued_events must be >= 1";
  if (max_queued_replies < 1) return "server.max_queued_replies must be >= 1";
  if (max_in_flight < 1) return "server.max_in_flight must be >= 1";
  // A MemorizeTarget and a SimAdvance each hold their place until they end (seconds).
  if (max_engine_in_flight < 4) return "server.max_engine_in_flight must be >= 4";
  if (max_sessions < 1) return "server.max_sessions must be >= 1";
  if (max_sessions_per_peer < 1) return "server.max_sessions_per_peer must be >= 1";
  if (max_pending < 1) return "server.max_pending must be >= 1";
  if (max_queued_bytes < 1) return "server.max_queued_bytes must be >= 1";
  if (max_hello_frame_bytes < 64) return "server.max_hello_frame_bytes must be >= 64";
  if (idle_timeout.count() <= 0) return "server.idle_timeout must be > 0";
  if (accept_backoff.count() < 0) return "server.accept_backoff must be >= 0";
  if (max_wrong_tokens < 1) return "server.max_wrong_tokens must be >= 1";
  if (handshake_timeout.count() <= 0) return "server.handshake_timeout must be > 0";
  if (require_token && token.empty()) return "server.require_token is set but the token is empty";
  if (!watch_token.empty() && watch_token == token) {
    return "server.watch_token must differ from the token";
  }
  return {};
}

// One client connection. Lives on the server's io thread only.
class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(Server* server, tcp::socket socket, uint64_t id, std::string peer)
      : server_(server),
        socket_(std::move(socket)),
        timer_(server->io_),
        decoder_(
            std::min(server->options_.max_hello_frame_bytes, server->options_.max_frame_bytes)),
        id_(id),
        peer_(std::move(peer)),
        last_activity_(std::chrono::steady_clock::now()) {}

  uint64_t id() const { return id_; }
  bool handshaken() const { return handshaken_; }
  bool closed() const { return closed_; }
  // Handshaken, and neither closing nor closed: counts against the session limits.
  bool active() const { return handshaken_ && !released_ && !closed_ && !closing_; }
  const std::string& peer() const { return peer_; }
  size_t in_flight() const { return in_flight_; }
  // Has a request at the service, or one waiting for a place there that it would get (not
  // held back by its own unread replies): such a session is not closed as idle.
  bool busy() const { return at_engine_ > 0 || (!waiting_.empty() && !RepliesFull()); }
  // Has a request waiting that may go to the service now.
  bool ready() const { return !waiting_.empty() && !closed_ && !closing_ && !RepliesFull(); }
  size_t at_engine() const { return at_engine_; }
  bool next_is_cheap() const { return !waiting_.empty() && IsCheap(waiting_.front()); }
  uint64_t last_dispatch() const { return last_dispatch_; }

  // Passes the oldest waiting request to the service.
  void DispatchOne() {
    proto::Request request = std::move(waiting_.front());
    waiting_.pop_front();
    server_->requests_waiting_--;
    ++at_engine_;
    server_->engine_in_flight_++;
    last_dispatch_ = ++server_->dispatch_ticket_;
    std::weak_ptr<Session> weak = weak_from_this();
    std::weak_ptr<int> alive = server_->alive_;
    Server* server = server_;
    asio::io_context* io = &server_->io_;
    server_->service_->Handle(id_, request, [weak, alive, server, io](proto::Reply reply) {
      asio::post(*io, [weak, alive, server, reply = std::move(reply)]() mutable {
        if (alive.expired()) return;
        server->engine_in_flight_--;
        if (auto self = weak.lock()) self->OnServiceReply(std::move(reply));
        server->Dispatch();
      });
    });
  }
  std::chrono::steady_clock::time_point last_activity() const { return last_activity_; }

  // Closes the session to make room for another, telling the client why.
  // With `now` it closes at once (the server needs the file descriptor back).
  void Evict(const std::string& why, bool now) {
    server_->sessions_evicted_++;
    if (handshaken_ && !released_) {
      released_ = true;  // its place is free now, while its last reply is written
      server_->handshaken_sessions_--;
    }
    if (now || writing_ || !queue_.empty() || closing_) {
      Close();  // it has not collected what it has; no point in queueing more
      return;
    }
    SendReply(MakeReply(0, proto::Status::RESOURCE_EXHAUSTED, why), /*close_after=*/true);
  }
  bool Wants(proto::SubscribeRequest::Topic topic) const {
    return std::find(topics_.begin(), topics_.end(), topic) != topics_.end();
  }

  void Start() {
    auto self = shared_from_this();
    timer_.expires_after(server_->options_.handshake_timeout);
    timer_.async_wait([self](const error_code& ec) {
      if (ec || self->handshaken_ || self->closed_) return;
      if (!self->transport_ready_) {  // still in the TLS handshake: nothing can be said
        self->Close();
        return;
      }
      self->SendReply(
          MakeReply(0, proto::Status::UNAUTHENTICATED, "no Hello within the handshake timeout"),
          /*close_after=*/true);
    });
    if (!server_->options_.tls) {
      transport_ready_ = true;
      DoRead();
      return;
    }
    boost::beast::async_detect_ssl(socket_, sniff_, [self](const error_code& ec, bool is_tls) {
      self->OnDetected(ec, is_tls);
    });
  }

  // Closes at once, dropping whatever is queued.
  void Close() {
    if (closed_) return;
    closed_ = true;
    if (!handshaken_) {
      server_->pending_sessions_--;
    } else if (!released_) {
      server_->handshaken_sessions_--;
    }
    AddQueuedBytes(-static_cast<int64_t>(queued_bytes_));
    server_->requests_waiting_ -= waiting_.size();
    waiting_.clear();
    error_code ec;
    timer_.cancel();
    sniff_.clear();
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    server_->RemoveSession(id_);
  }

  // Queues a reply. With close_after the session stops reading and closes once it is written.
  void SendReply(const proto::Reply& reply, bool close_after = false) {
    if (closed_ || closing_) return;
    proto::Envelope env;
    *env.mutable_reply() = reply;
    Outgoing out;
    out.bytes = wire::EncodeFrame(env);
    out.size = static_cast<int64_t>(out.bytes.size());
    AddQueuedBytes(out.size);
    queue_.push_back(std::move(out));
    if (close_after) closing_ = true;
    ++queued_replies_;
    DoWrite();
  }

  void SendEvent(const proto::Event& event, bool droppable) {
    if (closed_ || closing_ || !handshaken_) return;
    Outgoing out;
    out.is_event = true;
    out.droppable = droppable;
    out.event = event;
    out.event.set_sequence(++event_sequence_);
    out.size = static_cast<int64_t>(out.event.ByteSizeLong()) + 16;
    // Drop the oldest droppable events not being written while over the count or byte bound.
    while (droppable &&
           (queued_droppable_ >= server_->options_.max_queued_events ||
            queued_bytes_ + static_cast<size_t>(out.size) > server_->options_.max_queued_bytes)) {
      bool dropped = false;
      for (size_t i = writing_ ? batch_ : 0; i < queue_.size(); ++i) {
        if (queue_[i].is_event && queue_[i].droppable) {
          AddQueuedBytes(-queue_[i].size);
          queue_.erase(queue_.begin() + static_cast<std::ptrdiff_t>(i));
          --queued_droppable_;
          dropped = true;
          break;
        }
      }
      if (!dropped) break;
    }
    if (droppable &&
        queued_bytes_ + static_cast<size_t>(out.size) > server_->options_.max_queued_bytes) {
      return;  // replies fill the queue: this event is skipped (the next one's `dropped` says so)
    }
    if (droppable) ++queued_droppable_;
    AddQueuedBytes(out.size);
    queue_.push_back(std::move(out));
    DoWrite();
  }

 private:
  // Calls `f` with the stream the session speaks: the TLS stream, else the socket.
  template <typename F>
  void WithStream(F&& f) {
    if (tls_) {
      f(*tls_);
    } else {
      f(socket_);
    }
  }

  // The first bytes tell a TLS ClientHello from a plain frame.
  void OnDetected(const error_code& ec, bool is_tls) {
    if (closed_) return;
    if (ec) {
      Close();
      return;
    }
    if (is_tls) {
      tls_ = std::make_unique<asio::ssl::stream<tcp::socket&>>(socket_, *server_->options_.tls);
      auto self = shared_from_this();
      tls_->async_handshake(asio::ssl::stream_base::server, sniff_.data(),
                            [self](const error_code& ec, size_t) {
                              if (self->closed_) return;
                              if (ec) {  // not TLS 1.3, or not TLS at all
                                self->Close();
                                return;
                              }
                              self->sniff_.clear();
                              self->transport_ready_ = true;
                              self->DoRead();
                            });
      return;
    }
    transport_ready_ = true;
    if (!IsLoopbackPeer(peer_)) {
      SendReply(MakeReply(0, proto::Status::UNAUTHENTICATED,
                          "this daemon speaks TLS to clients beyond loopback: connect with "
                          "its certificate fingerprint (printed by `panolocd token`)"),
                /*close_after=*/true);
      return;
    }
    // A plain client on loopback: what was read is its first bytes.
    const size_t n = std::min(sniff_.size(), read_buffer_.size());
    asio::buffer_copy(asio::buffer(read_buffer_), sniff_.data(), n);
    sniff_.clear();
    input_pos_ = 0;
    input_len_ = n;
    ProcessInput();
  }

  // After the last reply of a refused connection: send FIN, then read and discard what the
  // client still sends (so that the kernel does not answer with a reset that could destroy the
  // reply before the client reads it), and close on EOF or after a short while.
  void Linger() {
    if (lingering_ || closed_) return;
    lingering_ = true;
    auto self = shared_from_this();
    timer_.expires_after(std::chrono::seconds(2));
    timer_.async_wait([self](const error_code& ec) {
      if (!ec) self->Close();
    });
    error_code ec;
    if (tls_) {
      // close_notify, then wait for the client's (or the timer). A read in flight is
      // canceled first (OnRead ignores it while lingering).
      if (reading_) socket_.cancel(ec);
      tls_->async_shutdown([self](const error_code&) { self->Close(); });
      return;
    }
    socket_.shutdown(tcp::socket::shutdown_send, ec);
    DiscardRead();
  }

  void DiscardRead() {
    auto self = shared_from_this();
    WithStream([&](auto& stream) {
      stream.async_read_some(asio::buffer(read_buffer_), [self](const error_code& ec, size_t) {
        if (self->closed_) return;
        if (ec) {
          self->Close();
          return;
        }
        self->DiscardRead();
      });
    });
  }

  struct Outgoing {
    std::string bytes;  // a framed reply
    bool is_event = false;
    bool droppable = false;
    proto::Event event;  // serialized when written, with the drop count filled in
    int64_t size = 0;    // bytes counted against max_queued_bytes (events: an estimate)
  };

  void AddQueuedBytes(int64_t n) {
    queued_bytes_ = static_cast<size_t>(static_cast<int64_t>(queued_bytes_) + n);
    server_->queued_bytes_ += n;
  }

  // Reading pauses while the client has this much to collect (it resumes as replies are
  // written), so that pipelined requests cannot make the queue grow without bound.
  bool Paused() const { return in_flight_ >= server_->options_.max_in_flight || RepliesFull(); }

  // The client has this much to collect: until it reads, its waiting requests stay waiting.
  bool RepliesFull() const {
    const ServerOptions& o = server_->options_;
    return queued_replies_ >= o.max_queued_replies || queued_bytes_ >= o.max_queued_bytes;
  }

  void MaybeResume() {
    if (!reading_ && !closed_ && !closing_ && !Paused()) ProcessInput();
  }

  // The idle timer of a handshaken session.
  void ArmIdleTimer(std::chrono::steady_clock::duration after) {
    auto self = shared_from_this();
    timer_.expires_after(after);
    timer_.async_wait([self](const error_code& ec) {
      if (ec || self->closed_ || self->closing_) return;
      const auto timeout = self->server_->options_.idle_timeout;
      const auto idle = std::chrono::steady_clock::now() - self->last_activity_;
      if (!self->topics_.empty() || self->busy() || idle < timeout) {
        self->ArmIdleTimer(idle < timeout ? timeout - idle : timeout);
        return;
      }
      self->SendReply(MakeReply(0, proto::Status::DEADLINE_EXCEEDED,
                                "idle for " + std::to_string(timeout.count()) +
                                    " ms without a request or subscription; closing"),
                      /*close_after=*/true);
    });
  }

  void DoRead() {
    if (closed_ || closing_ || reading_ || Paused()) return;
    reading_ = true;
    auto self = shared_from_this();
    WithStream([&](auto& stream) {
      stream.async_read_some(asio::buffer(read_buffer_),
                             [self](const error_code& ec, size_t n) { self->OnRead(ec, n); });
    });
  }

  void OnRead(const error_code& ec, size_t n) {
    reading_ = false;
    if (closed_ || lingering_) return;
    if (ec) {  // EOF or reset: the client went away
      Close();
      return;
    }
    input_pos_ = 0;
    input_len_ = n;
    ProcessInput();
  }

  // Decodes and handles what was read, up to where reading pauses; reads more once all of it
  // is used.
  void ProcessInput() {
    while (input_pos_ < input_len_ && !closing_ && !closed_ && !Paused()) {
      size_t used = 0;
      const auto result =
          decoder_.Feed(read_buffer_.data() + input_pos_, input_len_ - input_pos_, &used);
      input_pos_ += used;
      if (result == wire::FrameDecoder::Result::kFrame) {
        HandleFrame(decoder_.payload());
      } else if (result == wire::FrameDecoder::Result::kTooLarge) {
        std::ostringstream msg;
        msg << "frame of " << decoder_.announced() << " bytes exceeds the limit of "
            << decoder_.max_frame_bytes() << " bytes"
            << (handshaken_ ? "" : " before the handshake");
        SendReply(MakeReply(0, proto::Status::RESOURCE_EXHAUSTED, msg.str()), true);
        return;
      } else if (result == wire::FrameDecoder::Result::kBadPrefix) {
        SendReply(MakeReply(0, proto::Status::INVALID_ARGUMENT,
                            "bad length prefix (not a varint of at most 10 bytes)"),
                  true);
        return;
      }
    }
    if (input_pos_ >= input_len_) DoRead();
  }

  void HandleFrame(const std::string& payload) {
    proto::Envelope env;
    if (!env.ParseFromString(payload)) {
      SendReply(MakeReply(0, proto::Status::INVALID_ARGUMENT,
                          "could not parse a " + std::to_string(payload.size()) +
                              "-byte frame as an Envelope"),
                /*close_after=*/!handshaken_);
      return;
    }
    if (env.kind_case() != proto::Envelope::kRequest) {
      SendReply(MakeReply(0, proto::Status::INVALID_ARGUMENT,
                          "expected a Request envelope from the client"),
                !handshaken_);
      return;
    }
    HandleRequest(env.request());
  }

  void HandleRequest(const proto::Request& request) {
    const uint64_t rid = request.id();
    last_activity_ = std::chrono::steady_clock::now();
    if (!handshaken_) {
      if (request.body_case() != proto::Request::kHello) {
        SendReply(MakeReply(rid, proto::Status::UNAUTHENTICATED,
                            "handshake required: the first request must be Hello"),
                  true);
        return;
      }
      HandleHello(request);
      return;
    }
    if (std::string why = CheckAccess(access_, request); !why.empty()) {
      SendReply(MakeReply(rid, proto::Status::PERMISSION_DENIED, why));
      return;
    }
    switch (request.body_case()) {
      case proto::Request::kHello:
        SendReply(MakeReply(rid, proto::Status::FAILED_PRECONDITION, "already handshaken"));
        return;
      case proto::Request::kSubscribe: {
        std::vector<proto::SubscribeRequest::Topic> topics;
        for (int t : request.subscribe().topics()) {
          if (t <= proto::SubscribeRequest::TOPIC_UNSPECIFIED ||
              !proto::SubscribeRequest::Topic_IsValid(t)) {
            SendReply(MakeReply(rid, proto::Status::INVALID_ARGUMENT,
                                "unknown subscription topic " + std::to_string(t)));
            return;
          }
          topics.push_back(static_cast<proto::SubscribeRequest::Topic>(t));
        }
        topics_ = std::move(topics);
        SendReply(OkReply(rid));
        return;
      }
      case proto::Request::BODY_NOT_SET:
        SendReply(MakeReply(rid, proto::Status::UNIMPLEMENTED,
                            "unknown request type (" + UnknownBodyDescription(request) +
                                "); this daemon speaks API " + std::to_string(kApiMajor) + "." +
                                std::to_string(kApiMinor)));
        return;
      default:
        break;
    }
    if (in_flight_ >= server_->options_.max_in_flight) {
      SendReply(MakeReply(rid, proto::Status::RESOURCE_EXHAUSTED,
                          "too many requests in flight (limit " +
                              std::to_string(server_->options_.max_in_flight) + ")"));
      return;
    }
    ++in_flight_;
    waiting_.push_back(request);
    server_->requests_waiting_++;
    server_->Dispatch();
  }

  void HandleHello(const proto::Request& request) {
    const auto& hello = request.hello();
    const uint64_t rid = request.id();
    if (hello.api_major() != kApiMajor) {
      std::ostringstream msg;
      msg << "API version " << hello.api_major() << "." << hello.api_minor()
          << " is not supported; this daemon speaks " << kApiMajor << "." << kApiMinor
          << " (the major versions must match)";
      SendReply(MakeReply(rid, proto::Status::FAILED_PRECONDITION, msg.str()), true);
      return;
    }
    const std::string& expected = server_->options_.token;
    // The block stops guessing; a Hello without a token guesses nothing (on loopback it gets
    // in without one, elsewhere it is refused below), so that sending wrong tokens from
    // 127.0.0.1, the address every local client shares, does not lock the local clients out.
    if (const auto left = hello.token().empty() ? std::chrono::steady_clock::duration{}
                                                : server_->TokenBlockLeft(peer_);
        left.count() > 0) {
      const auto seconds = std::chrono::ceil<std::chrono::seconds>(left).count();
      SendReply(MakeReply(rid, proto::Status::UNAUTHENTICATED,
                          "too many wrong tokens from " + peer_ + "; try again in " +
                              std::to_string(seconds) + " s"),
                true);
      return;
    }
    switch (CheckToken(hello.token(), expected, server_->options_.watch_token,
                       server_->options_.require_token)) {
      case TokenCheck::kMissingToken:
        SendReply(MakeReply(rid, proto::Status::UNAUTHENTICATED,
                            "this daemon requires a token (see `panolocd token`)"),
                  true);
        return;
      case TokenCheck::kWrongToken:
        server_->NoteWrongToken(peer_);
        SendReply(MakeReply(rid, proto::Status::UNAUTHENTICATED, "wrong token"), true);
        return;
      case TokenCheck::kReadOnly:
        access_ = Access::kReadOnly;
        break;
      case TokenCheck::kFull:
        access_ = Access::kFull;
        break;
    }
    if (!server_->MakeRoomFor(peer_, /*close_now=*/false)) {
      SendReply(
          MakeReply(rid, proto::Status::RESOURCE_EXHAUSTED,
                    "too many sessions (limit " + std::to_string(server_->options_.max_sessions) +
                        ", every one with a request in flight)"),
          true);
      return;
    }
    handshaken_ = true;
    server_->handshaken_sessions_++;
    server_->pending_sessions_--;
    decoder_.set_max_frame_bytes(server_->options_.max_frame_bytes);
    ArmIdleTimer(server_->options_.idle_timeout);
    proto::Reply reply = OkReply(rid);
    auto* hr = reply.mutable_hello();
    hr->set_api_major(kApiMajor);
    hr->set_api_minor(kApiMinor);
    hr->set_daemon_version(kDaemonVersion);
    hr->set_session_id(id_);
    hr->set_max_frame_bytes(static_cast<uint32_t>(server_->options_.max_frame_bytes));
    hr->set_read_only(access_ == Access::kReadOnly);
    FillDaemonInstance(hr);
    SendReply(reply);
  }

  void OnServiceReply(proto::Reply reply) {
    --in_flight_;
    --at_engine_;
    if (reply.body_case() == proto::Reply::kGetStatus) {
      reply.mutable_get_status()->set_sessions(
          static_cast<uint32_t>(server_->handshaken_sessions_.load()));
    }
    SendReply(reply);
    MaybeResume();
  }

  void DoWrite() {
    if (writing_ || closed_) return;
    if (queue_.empty()) {
      if (closing_) Linger();
      return;
    }
    // Batch queued messages into one write of up to 64 KiB (at least one message).
    write_buffer_.clear();
    batch_ = 0;
    for (auto& out : queue_) {
      if (batch_ > 0 && write_buffer_.size() >= 64 * 1024) break;
      if (out.is_event) {
        out.event.set_dropped(out.event.sequence() - last_sent_sequence_ - 1);
        last_sent_sequence_ = out.event.sequence();
        proto::Envelope env;
        *env.mutable_event() = out.event;
        write_buffer_ += wire::EncodeFrame(env);
      } else {
        write_buffer_ += out.bytes;
      }
      ++batch_;
    }
    writing_ = true;
    auto self = shared_from_this();
    WithStream([&](auto& stream) {
      asio::async_write(stream, asio::buffer(write_buffer_),
                        [self](const error_code& ec, size_t) { self->OnWrite(ec); });
    });
  }

  void OnWrite(const error_code& ec) {
    writing_ = false;
    if (closed_) return;
    if (ec) {
      Close();
      return;
    }
    for (size_t i = 0; i < batch_ && !queue_.empty(); ++i) {
      const Outgoing& out = queue_.front();
      if (out.is_event && out.droppable) --queued_droppable_;
      if (!out.is_event) --queued_replies_;
      AddQueuedBytes(-out.size);
      queue_.pop_front();
    }
    batch_ = 0;
    DoWrite();
    MaybeResume();
    if (ready()) server_->Dispatch();  // written replies may have made room for its requests
  }

  Server* server_;
  Access access_ = Access::kFull;  // by the token of the Hello
  tcp::socket socket_;
  std::unique_ptr<asio::ssl::stream<tcp::socket&>> tls_;  // set once the client speaks TLS
  boost::beast::flat_buffer sniff_{4096};  // the first bytes, read to tell TLS from plain
  bool transport_ready_ = false;           // plain, or the TLS handshake is done
  asio::steady_timer timer_;
  wire::FrameDecoder decoder_;
  uint64_t id_;
  std::string peer_;                                     // the client's address
  std::chrono::steady_clock::time_point last_activity_;  // the last request (or the connect)
  std::array<uint8_t, 16 * 1024> read_buffer_;
  size_t input_pos_ = 0;  // read_buffer_[input_pos_, input_len_) is read but not decoded yet
  size_t input_len_ = 0;
  bool reading_ = false;
  size_t queued_bytes_ = 0;
  bool handshaken_ = false;
  bool released_ = false;  // evicted: no longer counted as a session
  bool closing_ = false;
  bool closed_ = false;
  bool lingering_ = false;
  std::vector<proto::SubscribeRequest::Topic> topics_;
  std::deque<Outgoing> queue_;
  // While writing_, the first batch_ entries of queue_ are being written; the drop logic leaves
  // them in place.
  std::string write_buffer_;
  size_t batch_ = 0;
  bool writing_ = false;
  size_t queued_droppable_ = 0;
  size_t queued_replies_ = 0;
  size_t in_flight_ = 0;  // read and not answered: waiting_ and at the service
  // Requests read, waiting for a place at the service (Server::Dispatch), oldest first.
  std::deque<proto::Request> waiting_;
  size_t at_engine_ = 0;        // passed to the service, not answered yet
  uint64_t last_dispatch_ = 0;  // the server's dispatch_ticket_ at this session's last request
  uint64_t event_sequence_ = 0;
  uint64_t last_sent_sequence_ = 0;
};

Server::Server(asio::io_context& io, ServerOptions options, Service* service)
    : io_(io), options_(std::move(options)), service_(service), acceptor_(io), accept_timer_(io) {}

Server::~Server() = default;

std::string Server::Start() {
  if (std::string err = options_.Validate(); !err.empty()) return err;
  InstallProtobufLogHandler();
  error_code ec;
  tcp::resolver resolver(io_);
  auto endpoints = resolver.resolve(options_.address, std::to_string(options_.port),
                                    tcp::resolver::numeric_service, ec);
  if (ec || endpoints.empty()) {
    return "cannot resolve listen address '" + options_.address + "': " + ec.message();
  }
  const tcp::endpoint endpoint = endpoints.begin()->endpoint();
  const std::string where = options_.address + ":" + std::to_string(options_.port);
  acceptor_.open(endpoint.protocol(), ec);
  if (!ec) acceptor_.set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) acceptor_.bind(endpoint, ec);
  if (!ec) acceptor_.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    error_code ignored;
    acceptor_.close(ignored);
    return "cannot listen on " + where + ": " + ec.message();
  }
  const tcp::endpoint local = acceptor_.local_endpoint(ec);
  port_ = local.port();
  bound_address_ = local.address().to_string();
  DoAccept();
  return {};
}

void Server::DoAccept() {
  acceptor_.async_accept([this](const error_code& ec, tcp::socket socket) {
    if (stopped_ || ec == asio::error::operation_aborted) return;
    if (ec) {
      // Out of file descriptors (or memory): free one by closing the oldest connection that
      // has not handshaken (else the session idle the longest), and retry after a pause rather
      // than at once, which would spin on the same error.
      const uint64_t n = ++accept_errors_;
      if (n <= 3 || n % 1000 == 0) {
        std::cerr << "panolocd: accept failed (" << ec.message() << "), " << n
                  << " times so far; retrying in " << options_.accept_backoff.count() << " ms\n";
      }
      if (!EvictOldestPending()) MakeRoomFor("", /*close_now=*/true);
      accept_timer_.expires_after(options_.accept_backoff);
      accept_timer_.async_wait([this](const error_code& ec) {
        if (!ec && !stopped_) DoAccept();
      });
      return;
    }
    error_code ignored;
    socket.set_option(tcp::no_delay(true), ignored);
    const tcp::endpoint remote = socket.remote_endpoint(ignored);
    std::string peer = ignored ? std::string("unknown") : remote.address().to_string();
    if (pending_sessions_.load() >= options_.max_pending) EvictOldestPending();
    const uint64_t id = next_session_id_++;
    auto session = std::make_shared<Session>(this, std::move(socket), id, std::move(peer));
    sessions_[id] = session;
    pending_sessions_++;
    session->Start();
    DoAccept();
  });
}

bool Server::EvictOldestPending() {
  for (auto& [id, session] : sessions_) {  // ordered by id: the oldest first
    if (!session->handshaken() && !session->closed()) {
      auto keep = session;
      keep->Close();
      sessions_evicted_++;
      return true;
    }
  }
  return false;
}

bool Server::MakeRoomFor(const std::string& peer, bool close_now) {
  size_t from_peer = 0;
  for (auto& [id, session] : sessions_) {
    if (session->active() && session->peer() == peer) ++from_peer;
  }
  const bool limited = !peer.empty() && (options_.limit_loopback_peers || !IsLoopbackPeer(peer));
  const bool peer_full = limited && from_peer >= options_.max_sessions_per_peer;
  const bool full = handshaken_sessions_.load() >= options_.max_sessions;
  if (!peer_full && !full && !peer.empty()) return true;
  // Close the session idle the longest: of this peer when it is at its own limit, else of all.
  std::shared_ptr<Session> victim;
  for (auto& [id, session] : sessions_) {
    if (!session->active() || session->busy()) continue;
    if (peer_full && session->peer() != peer) continue;
    if (!victim || session->last_activity() < victim->last_activity()) victim = session;
  }
  if (!victim) return false;
  const std::string limit =
      peer_full ? "the limit of " + std::to_string(options_.max_sessions_per_peer) +
                      " sessions from " + peer
                : "the limit of " + std::to_string(options_.max_sessions) + " sessions";
  victim->Evict("closed to make room for a new session: " + limit +
                    " was reached and this session was idle the longest",
                close_now);
  return true;
}

void Server::NoteWrongToken(const std::string& peer) {
  const auto now = std::chrono::steady_clock::now();
  if (wrong_tokens_.size() >= 4096 && !wrong_tokens_.count(peer)) {
    // Forget the addresses whose window is over; failing that, the whole table (an attacker
    // with that many addresses is not slowed by a table anyway).
    std::erase_if(wrong_tokens_,
                  [&](const auto& e) { return now - e.second.first >= options_.token_block; });
    if (wrong_tokens_.size() >= 4096) wrong_tokens_.clear();
  }
  WrongTokens& w = wrong_tokens_[peer];
  if (w.count == 0 || now - w.first >= options_.token_block) w = {0, now};
  if (++w.count == options_.max_wrong_tokens) {
    std::cerr << "panolocd: " << w.count << " wrong tokens from " << peer << "; refusing it for "
              << options_.token_block.count() / 1000 << " s\n";
  }
}

std::chrono::steady_clock::duration Server::TokenBlockLeft(const std::string& peer) {
  const auto it = wrong_tokens_.find(peer);
  if (it == wrong_tokens_.end() || it->second.count < options_.max_wrong_tokens) return {};
  const auto left = it->second.first + options_.token_block - std::chrono::steady_clock::now();
  if (left.count() <= 0) {
    wrong_tokens_.erase(it);
    return {};
  }
  return left;
}

void Server::Stop() {
  if (stopped_) return;
  stopped_ = true;
  error_code ec;
  acceptor_.close(ec);
  accept_timer_.cancel();
  auto sessions = sessions_;  // Close() removes from the map
  for (auto& [id, session] : sessions) session->Close();
  sessions_.clear();
  // The front ends' waiting requests get their one reply.
  auto front_end = std::move(front_end_);
  front_end_.clear();
  for (auto& [id, queue] : front_end) {
    for (auto& [request, reply] : queue.waiting) {
      requests_waiting_--;
      reply(MakeReply(request.id(), proto::Status::UNAVAILABLE, "the daemon is shutting down"));
    }
  }
}

void Server::RemoveSession(uint64_t id) { sessions_.erase(id); }

void Server::Dispatch() {
  if (dispatching_ || stopped_) return;
  dispatching_ = true;
  while (engine_in_flight_.load() < options_.max_engine_in_flight) {
    // The queue with the fewest requests at the service; among equals, the one served the
    // longest ago (a new one first); among those, one whose next request is cheap; then the
    // oldest. Never starves a queue: one served goes behind every other with as few at the
    // service. A scan: at most max_sessions + max_pending sessions, and the front ends' own.
    using Key = std::tuple<size_t, uint64_t, bool>;
    Session* next_session = nullptr;
    const uint64_t* next_front_end = nullptr;
    Key best{};
    const auto consider = [&](const Key& key) {
      const bool better = (!next_session && !next_front_end) || key < best;
      if (better) best = key;
      return better;
    };
    for (auto& [id, session] : sessions_) {
      if (!session->ready()) continue;
      if (consider({session->at_engine(), session->last_dispatch(), !session->next_is_cheap()})) {
        next_session = session.get();
        next_front_end = nullptr;
      }
    }
    for (auto& [id, queue] : front_end_) {
      if (queue.waiting.empty()) continue;
      if (consider({queue.at_engine, queue.last_dispatch, !IsCheap(queue.waiting.front().first)})) {
        next_session = nullptr;
        next_front_end = &id;
      }
    }
    if (next_session) {
      next_session->DispatchOne();
    } else if (next_front_end) {
      DispatchFrontEnd(*next_front_end);
    } else {
      break;
    }
  }
  dispatching_ = false;
}

void Server::HandleFrontEnd(uint64_t session_id, const proto::Request& request, ReplyFn reply) {
  if (stopped_) {  // nothing dispatches any more: the service answers (or refuses) at once
    service_->Handle(session_id, request, std::move(reply));
    return;
  }
  // A new front-end queue counts as served when it starts waiting: an HTTP request is a queue of
  // its own, and a stream of them must not go before every session.
  auto [it, created] = front_end_.try_emplace(session_id);
  if (created) it->second.last_dispatch = dispatch_ticket_;
  it->second.waiting.emplace_back(request, std::move(reply));
  requests_waiting_++;
  Dispatch();
}

void Server::DispatchFrontEnd(uint64_t session_id) {
  FrontEndQueue& queue = front_end_[session_id];
  auto [request, reply] = std::move(queue.waiting.front());
  queue.waiting.pop_front();
  requests_waiting_--;
  ++queue.at_engine;
  engine_in_flight_++;
  queue.last_dispatch = ++dispatch_ticket_;
  std::weak_ptr<int> alive = alive_;
  asio::io_context* io = &io_;
  service_->Handle(
      session_id, request, [this, io, alive, session_id, reply = std::move(reply)](proto::Reply r) {
        asio::post(*io, [this, io, alive, session_id, reply, r = std::move(r)]() {
          reply(r);  // the front end's own function, whether or not the server is still there
          if (alive.expired()) return;
          // The place is free once the front end has handled the reply (its function posts to
          // this thread, e.g. to encode it as JSON): so that the engine cannot run ahead of it.
          asio::post(*io, [this, alive, session_id] {
            if (alive.expired()) return;
            engine_in_flight_--;
            auto it = front_end_.find(session_id);
            if (it != front_end_.end() && --it->second.at_engine == 0 &&
                it->second.waiting.empty()) {
              front_end_.erase(it);
            }
            Dispatch();
          });
        });
      });
}

void Server::Publish(proto::Event event, uint64_t owner_session) {
  // Bound the backlog between the engine thread and the io thread: when the io thread falls
  // behind, droppable events are dropped here rather than piling up.
  constexpr int64_t kMaxPending = 4096;
  const bool droppable = IsDroppable(event);
  if (droppable && pending_events_.load() >= kMaxPending) {
    events_dropped_++;
    return;
  }
  pending_events_++;
  asio::post(io_, [this, event = std::move(event), owner_session]() {
    pending_events_--;
    Fanout(event, owner_session);
  });
}

void Server::Fanout(const proto::Event& event, uint64_t owner_session) {
  if (stopped_) return;
  const auto topic = TopicOf(event);
  const bool droppable = IsDroppable(event);
  for (auto& [id, session] : sessions_) {
    if (!session->handshaken()) continue;
    const bool own_goal = topic == proto::SubscribeRequest::GOALS && id == owner_session;
    if (own_goal || session->Wants(topic)) session->SendEvent(event, droppable);
  }
}

}  // namespace panoloc::daemon
