#include <sys/socket.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <thread>

#include "client/client.h"
#include "proto/framing.h"

namespace panoloc::client {

namespace asio = boost::asio;
using asio::ip::tcp;
using boost::system::error_code;

struct SocketClient::Impl {
  asio::io_context io;
  tcp::socket socket{io};
  std::mutex write_mutex;
  std::thread reader;
  std::atomic<bool> connected{false};

  std::mutex mutex;
  std::condition_variable cv;
  struct Pending {
    bool done = false;
    proto::Reply reply;
  };
  std::map<uint64_t, Pending> pending;
  std::optional<Status> closed;  // why the connection ended
  std::string last_error;        // the last id-0 reply, e.g. a refusal before closing
};

SocketClient::SocketClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

SocketClient::~SocketClient() { Close(); }

Status SocketClient::Connect(const ConnectOptions& options, std::unique_ptr<SocketClient>* out) {
  auto impl = std::make_unique<Impl>();
  const std::string where = options.host + ":" + std::to_string(options.port);
  error_code ec;
  tcp::resolver resolver(impl->io);
  auto endpoints = resolver.resolve(options.host, std::to_string(options.port),
                                    tcp::resolver::numeric_service, ec);
  if (ec) return {proto::Status::UNAVAILABLE, "cannot resolve " + where + ": " + ec.message()};
  error_code connect_ec = asio::error::timed_out;
  asio::async_connect(impl->socket, endpoints,
                      [&](const error_code& e, const tcp::endpoint&) { connect_ec = e; });
  impl->io.run_for(options.timeout);
  if (connect_ec) {
    error_code ignored;
    impl->socket.close(ignored);
    return {proto::Status::UNAVAILABLE,
            "cannot connect to panolocd at " + where + ": " + connect_ec.message()};
  }
  impl->socket.set_option(tcp::no_delay(true), ec);
  impl->connected = true;
  std::unique_ptr<SocketClient> client(new SocketClient(std::move(impl)));
  client->impl_->reader = std::thread([c = client.get()] { c->ReaderLoop(); });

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
    return {s.code, "handshake with " + where + " refused: " + s.message};
  }
  client->hello_ = reply.hello();
  *out = std::move(client);
  return Status::Ok();
}

bool SocketClient::connected() const { return impl_ && impl_->connected.load(); }

void SocketClient::Close() {
  if (!impl_) return;
  if (impl_->socket.is_open()) {
    ::shutdown(impl_->socket.native_handle(), SHUT_RDWR);  // wakes the reader
  }
  if (impl_->reader.joinable()) impl_->reader.join();
  error_code ignored;
  impl_->socket.close(ignored);
  impl_->connected = false;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (!impl_->closed) impl_->closed = Status{proto::Status::UNAVAILABLE, "closed by the client"};
  }
  impl_->cv.notify_all();
  DeliverDisconnected(Status{proto::Status::UNAVAILABLE, "closed by the client"});
}

void SocketClient::ReaderLoop() {
  wire::FrameDecoder decoder;
  std::vector<uint8_t> buffer(64 * 1024);
  std::string why = "connection closed by the daemon";
  while (true) {
    error_code ec;
    const size_t n = impl_->socket.read_some(asio::buffer(buffer), ec);
    if (ec) {
      if (ec != asio::error::eof) why = "connection lost: " + ec.message();
      break;
    }
    const uint8_t* data = buffer.data();
    size_t left = n;
    bool bad = false;
    while (left > 0) {
      size_t used = 0;
      auto result = decoder.Feed(data, left, &used);
      data += used;
      left -= used;
      if (result == wire::FrameDecoder::Result::kNeedMore) break;
      if (result != wire::FrameDecoder::Result::kFrame) {
        why = "the daemon sent a malformed frame";
        bad = true;
        break;
      }
      proto::Envelope env;
      if (!env.ParseFromString(decoder.payload())) {
        why = "the daemon sent an unparseable envelope";
        bad = true;
        break;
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
    if (bad) break;
  }
  impl_->connected = false;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (!impl_->last_error.empty()) why += " (" + impl_->last_error + ")";
    if (!impl_->closed) impl_->closed = Status{proto::Status::UNAVAILABLE, why};
  }
  impl_->cv.notify_all();
  DeliverDisconnected(Status{proto::Status::UNAVAILABLE, why});
}

Status SocketClient::Call(proto::Request request, proto::Reply* reply, Duration timeout) {
  const uint64_t id = NextRequestId();
  request.set_id(id);
  proto::Envelope env;
  *env.mutable_request() = std::move(request);
  const std::string frame = wire::EncodeFrame(env);
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->closed) return *impl_->closed;
    impl_->pending[id];
  }
  {
    std::lock_guard<std::mutex> lock(impl_->write_mutex);
    error_code ec;
    asio::write(impl_->socket, asio::buffer(frame), ec);
    if (ec) {
      std::lock_guard<std::mutex> l(impl_->mutex);
      impl_->pending.erase(id);
      return {proto::Status::UNAVAILABLE, "cannot send: " + ec.message()};
    }
  }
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
