#include <openssl/ssl.h>
#include <openssl/x509.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/stream.hpp>
#include <boost/asio/write.hpp>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <sstream>
#include <thread>

#include "client/client.h"
#include "client/fingerprint.h"
#include "proto/framing.h"

namespace panoloc::client {

namespace asio = boost::asio;
using asio::ip::tcp;
using boost::system::error_code;

namespace {

std::string DefaultDataDir() {
  if (const char* env = std::getenv("PANOLOC_DATA_DIR"); env && *env) return env;
  if (const char* home = std::getenv("HOME"); home && *home) {
    return std::string(home) + "/.local/share/panoloc";
  }
  return {};
}

bool IsLoopback(const asio::ip::address& a) {
  return a.is_loopback() ||
         (a.is_v6() && a.to_v6().is_v4_mapped() && a.to_v6().to_v4().is_loopback());
}

// The fingerprint of the certificate the TLS peer presented; empty when there is none.
std::string PeerFingerprint(SSL* ssl) {
  X509* cert = SSL_get1_peer_certificate(ssl);
  if (!cert) return {};
  unsigned char* der = nullptr;
  const int n = i2d_X509(cert, &der);
  std::string fp = n > 0 ? FingerprintOfDer(der, static_cast<size_t>(n)) : std::string();
  OPENSSL_free(der);
  X509_free(cert);
  return fp;
}

}  // namespace

std::string DefaultFingerprint() {
  const char* env = std::getenv("PANOLOC_FINGERPRINT");
  return env ? env : "";
}

std::string LocalFingerprint(std::string* path) {
  const std::string dir = DefaultDataDir();
  if (dir.empty()) return {};
  const std::string file = dir + "/tls.crt";
  std::ifstream in(file);
  if (!in) return {};
  std::string pem(16 * 1024, '\0');
  in.read(pem.data(), static_cast<std::streamsize>(pem.size()));
  pem.resize(static_cast<size_t>(in.gcount()));
  std::string error;
  std::string fp = FingerprintOfPem(pem, &error);
  if (!fp.empty() && path) *path = file;
  return fp;
}

struct SocketClient::Impl {
  asio::io_context io;
  tcp::socket socket{io};
  std::unique_ptr<asio::ssl::context> tls_context;
  std::unique_ptr<asio::ssl::stream<tcp::socket&>> tls;
  std::thread thread;  // runs `io`: reads, writes, and delivers replies and events
  std::atomic<bool> connected{false};

  // On the io thread only.
  std::deque<std::string> outbox;
  bool writing = false;
  std::vector<uint8_t> buffer = std::vector<uint8_t>(64 * 1024);
  wire::FrameDecoder decoder;

  std::mutex mutex;
  std::condition_variable cv;
  struct Pending {
    bool done = false;
    proto::Reply reply;
  };
  std::map<uint64_t, Pending> pending;
  std::optional<Status> closed;  // why the connection ended
  std::string last_error;        // the last id-0 reply, e.g. a refusal before closing

  template <typename F>
  void WithStream(F&& f) {
    if (tls) {
      f(*tls);
    } else {
      f(socket);
    }
  }
};

SocketClient::SocketClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

SocketClient::~SocketClient() { Close(); }

Status SocketClient::Connect(const ConnectOptions& options, std::unique_ptr<SocketClient>* out) {
  auto impl = std::make_unique<Impl>();
  const std::string where = options.host + ":" + std::to_string(options.port);
  std::string pin;
  if (!options.fingerprint.empty()) {
    pin = NormalizeFingerprint(options.fingerprint);
    if (pin.empty()) {
      return {proto::Status::INVALID_ARGUMENT,
              "bad certificate fingerprint '" + options.fingerprint +
                  "': expected 64 hex digits (as `panolocd token` prints them)"};
    }
  }
  const auto deadline = std::chrono::steady_clock::now() + options.timeout;
  auto left = [&] {
    return std::max(std::chrono::milliseconds(1),
                    std::chrono::duration_cast<std::chrono::milliseconds>(
                        deadline - std::chrono::steady_clock::now()));
  };
  error_code ec;
  tcp::resolver resolver(impl->io);
  auto endpoints = resolver.resolve(options.host, std::to_string(options.port),
                                    tcp::resolver::numeric_service, ec);
  if (ec) return {proto::Status::UNAVAILABLE, "cannot resolve " + where + ": " + ec.message()};
  error_code connect_ec = asio::error::timed_out;
  asio::async_connect(impl->socket, endpoints,
                      [&](const error_code& e, const tcp::endpoint&) { connect_ec = e; });
  impl->io.run_for(left());
  if (connect_ec) {
    error_code ignored;
    impl->socket.close(ignored);
    return {proto::Status::UNAVAILABLE,
            "cannot connect to panolocd at " + where + ": " + connect_ec.message()};
  }
  impl->socket.set_option(tcp::no_delay(true), ec);
  const auto remote = impl->socket.remote_endpoint(ec);
  const bool loopback = !ec && IsLoopback(remote.address());

  // TLS when a fingerprint is given, and beyond loopback unless told otherwise.
  if (!pin.empty() || (!loopback && !options.insecure)) {
    std::string pin_source = "given";
    if (pin.empty()) {
      std::string path;
      pin = LocalFingerprint(&path);
      pin_source = "from " + path;
      if (pin.empty()) {
        error_code ignored;
        impl->socket.close(ignored);
        return {proto::Status::UNAUTHENTICATED,
                where +
                    " is beyond loopback, where panolocd speaks TLS: give the fingerprint of "
                    "its certificate (--fingerprint or $PANOLOC_FINGERPRINT; `panolocd token` "
                    "on the robot prints it), or --insecure for a daemon started with "
                    "--insecure"};
      }
    }
    impl->tls_context = std::make_unique<asio::ssl::context>(asio::ssl::context::tls_client);
    SSL_CTX_set_min_proto_version(impl->tls_context->native_handle(), TLS1_3_VERSION);
    // The certificate is self-signed: it is checked against the pinned fingerprint below.
    impl->tls_context->set_verify_mode(asio::ssl::verify_none);
    impl->tls = std::make_unique<asio::ssl::stream<tcp::socket&>>(impl->socket, *impl->tls_context);
    error_code handshake_ec = asio::error::timed_out;
    impl->io.restart();
    impl->tls->async_handshake(asio::ssl::stream_base::client,
                               [&](const error_code& e) { handshake_ec = e; });
    impl->io.run_for(left());
    if (handshake_ec) {
      error_code ignored;
      impl->socket.close(ignored);
      return {proto::Status::UNAVAILABLE,
              "TLS handshake with " + where + " failed: " + handshake_ec.message() +
                  " (a daemon listening on loopback, or started with --insecure, speaks plain "
                  "TCP: leave out the fingerprint)"};
    }
    const std::string got = PeerFingerprint(impl->tls->native_handle());
    if (got != pin) {
      error_code ignored;
      impl->socket.close(ignored);
      return {proto::Status::UNAUTHENTICATED,
              "the certificate of " + where + " has SHA-256 fingerprint " +
                  (got.empty() ? std::string("(none)") : got) + ", expected " + pin + " (" +
                  pin_source +
                  "): not the daemon that was pinned, or its key was replaced; not connecting "
                  "(`panolocd token` on the robot prints its fingerprint)"};
    }
  }
  impl->connected = true;
  impl->io.restart();
  std::unique_ptr<SocketClient> client(new SocketClient(std::move(impl)));
  client->StartRead();
  client->impl_->thread = std::thread([c = client.get()] { c->impl_->io.run(); });

  proto::Request request;
  auto* hello = request.mutable_hello();
  hello->set_api_major(options.api_major);
  hello->set_api_minor(options.api_minor);
  hello->set_token(options.token);
  hello->set_client_name(options.client_name);
  proto::Reply reply;
  Status s = client->Call(std::move(request), &reply, options.timeout);
  if (!s.ok()) {
    client->Close();
    std::string hint;
    if (s.code == proto::Status::UNAVAILABLE && !client->impl_->tls) {
      hint =
          " (a daemon listening beyond loopback speaks TLS: give its certificate "
          "fingerprint)";
    }
    return {s.code, "handshake with " + where + " refused: " + s.message + hint};
  }
  client->hello_ = reply.hello();
  *out = std::move(client);
  return Status::Ok();
}

bool SocketClient::connected() const { return impl_ && impl_->connected.load(); }

void SocketClient::Close() {
  if (!impl_) return;
  if (impl_->thread.joinable()) {
    asio::post(impl_->io, [this] { Finish("closed by the client"); });
    impl_->thread.join();
  }
  error_code ignored;
  impl_->socket.close(ignored);
  Finish("closed by the client");
}

bool SocketClient::is_tls() const { return impl_ && impl_->tls != nullptr; }

void SocketClient::Finish(const std::string& why) {
  impl_->connected = false;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->closed) return;
    std::string text = why;
    if (!impl_->last_error.empty()) text += " (" + impl_->last_error + ")";
    impl_->closed = Status{proto::Status::UNAVAILABLE, text};
  }
  error_code ignored;
  impl_->socket.shutdown(tcp::socket::shutdown_both, ignored);
  impl_->socket.close(ignored);
  impl_->cv.notify_all();
  DeliverDisconnected(*impl_->closed);
}

void SocketClient::StartRead() {
  impl_->WithStream([this](auto& stream) {
    stream.async_read_some(asio::buffer(impl_->buffer),
                           [this](const error_code& ec, size_t n) { OnRead(ec, n); });
  });
}

void SocketClient::OnRead(const error_code& ec, size_t n) {
  if (ec) {
    const bool eof = ec == asio::error::eof || ec == asio::ssl::error::stream_truncated;
    Finish(eof ? "connection closed by the daemon" : "connection lost: " + ec.message());
    return;
  }
  const uint8_t* data = impl_->buffer.data();
  size_t left = n;
  while (left > 0) {
    size_t used = 0;
    auto result = impl_->decoder.Feed(data, left, &used);
    data += used;
    left -= used;
    if (result == wire::FrameDecoder::Result::kNeedMore) break;
    if (result != wire::FrameDecoder::Result::kFrame) {
      Finish("the daemon sent a malformed frame");
      return;
    }
    proto::Envelope env;
    if (!env.ParseFromString(impl_->decoder.payload())) {
      Finish("the daemon sent an unparseable envelope");
      return;
    }
    if (env.has_reply()) {
      std::lock_guard<std::mutex> lock(impl_->mutex);
      auto it = impl_->pending.find(env.reply().id());
      if (env.reply().id() != 0 && it != impl_->pending.end()) {
        it->second.done = true;
        it->second.reply = env.reply();
      } else {
        impl_->last_error = Status::FromProto(env.reply().status()).ToString();
      }
      impl_->cv.notify_all();
    } else if (env.has_event()) {
      DeliverEvent(env.event());
    }
  }
  StartRead();
}

void SocketClient::DoWrite() {
  if (impl_->writing || impl_->outbox.empty() || !impl_->connected) return;
  impl_->writing = true;
  impl_->WithStream([this](auto& stream) {
    asio::async_write(stream, asio::buffer(impl_->outbox.front()),
                      [this](const error_code& ec, size_t) {
                        impl_->writing = false;
                        impl_->outbox.pop_front();
                        if (ec) {
                          Finish("cannot send: " + ec.message());
                          return;
                        }
                        DoWrite();
                      });
  });
}

Status SocketClient::Call(proto::Request request, proto::Reply* reply, Duration timeout) {
  const uint64_t id = NextRequestId();
  request.set_id(id);
  proto::Envelope env;
  *env.mutable_request() = std::move(request);
  std::string frame = wire::EncodeFrame(env);
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->closed) return *impl_->closed;
    impl_->pending[id];
  }
  asio::post(impl_->io, [this, frame = std::move(frame)]() mutable {
    impl_->outbox.push_back(std::move(frame));
    DoWrite();
  });
  std::unique_lock<std::mutex> lock(impl_->mutex);
  const bool got = impl_->cv.wait_for(
      lock, timeout, [&] { return impl_->pending[id].done || impl_->closed.has_value(); });
  Impl::Pending p = std::move(impl_->pending[id]);
  impl_->pending.erase(id);
  if (!p.done) {
    if (got && impl_->closed) return *impl_->closed;
    return {proto::Status::DEADLINE_EXCEEDED,
            "no reply within " + std::to_string(timeout.count()) + " ms"};
  }
  Status s = Status::FromProto(p.reply.status());
  if (reply) *reply = std::move(p.reply);
  return s;
}

}  // namespace panoloc::client
