// The web gateway's bound on what a WebSocket's client has not collected yet (docs/protocol.md,
// "Limits"): a client that sends requests and reads no replies stops being read once its
// queued replies reach max_queued_bytes; it is throttled, not disconnected, and gets every
// reply in order once it reads.

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "daemon/web_gateway.h"

namespace panoloc {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using asio::ip::tcp;

constexpr char kToken[] = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";
constexpr size_t kReplyBytes = 64 * 1024;  // each reply's ExportSpot payload

// Answers every request at once with a large ExportSpot reply, counting them.
class LargeReplyService : public daemon::Service {
 public:
  void Handle(uint64_t, const proto::Request& request, daemon::ReplyFn reply) override {
    proto::Reply r = daemon::OkReply(request.id());
    r.mutable_export_spot()->set_file(std::string(kReplyBytes, 'x'));
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++handled_;
    }
    cv_.notify_all();
    reply(std::move(r));
  }
  int handled() {
    std::lock_guard<std::mutex> lock(mutex_);
    return handled_;
  }
  // Waits until `n` requests were handled, at most `timeout`.
  bool WaitHandled(int n, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return handled_ >= n; });
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  int handled_ = 0;
};

TEST(WebLimitsTest, AWebSocketThatDoesNotReadIsThrottledAndThenGetsEveryReply) {
  asio::io_context io;
  LargeReplyService service;
  daemon::WebGatewayOptions options;
  options.token = kToken;
  options.max_queued_bytes = 1 << 20;
  daemon::WebGateway web(io, options, &service);
  ASSERT_EQ(web.Start(), "");
  std::thread thread([&] { io.run(); });

  asio::io_context client_io;
  websocket::stream<beast::tcp_stream> ws(client_io);
  beast::get_lowest_layer(ws).connect(
      tcp::endpoint(asio::ip::make_address("127.0.0.1"), web.port()));
  ws.handshake("127.0.0.1", std::string("/ws?token=") + kToken);
  ws.text(true);
  // The client writes its requests on a thread of its own (its writes block once the gateway
  // stops reading) and reads nothing until the gateway has paused.
  constexpr int kRequests = 400;
  std::atomic<int> written{0};
  std::thread writer([&] {
    for (int i = 1; i <= kRequests; ++i) {
      proto::Request r;
      r.set_id(i);
      r.mutable_export_spot()->set_name("sofa");
      std::string text;
      if (!google::protobuf::util::MessageToJsonString(r, &text).ok()) return;
      beast::error_code ec;
      ws.write(asio::buffer(text), ec);
      if (ec) return;
      ++written;
    }
  });
  // The gateway stops reading the WebSocket once a megabyte of replies waits for the client
  // (plus what the sockets' buffers took): far fewer than the 400 requests are handled.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(1);
  while (web.reads_paused() == 0 && std::chrono::steady_clock::now() < deadline) {
    service.WaitHandled(service.handled() + 1, std::chrono::milliseconds(50));
  }
  EXPECT_GE(web.reads_paused(), 1u);
  const int handled_when_paused = service.handled();
  EXPECT_LT(handled_when_paused, kRequests);
  RecordProperty("handled_when_paused", handled_when_paused);
  // Each reply is about 64 KiB of JSON: the queue holds about 16 of them, and at most
  // max_in_flight more were at the service when reading stopped.
  EXPECT_LE(handled_when_paused, static_cast<int>(options.max_queued_bytes / kReplyBytes) +
                                     static_cast<int>(options.max_in_flight) + 8);
  // Now the client reads: every reply comes, in order, and the session stays open.
  for (int i = 1; i <= kRequests; ++i) {
    beast::flat_buffer buffer;
    beast::error_code ec;
    ws.read(buffer, ec);
    if (ec) {
      ADD_FAILURE() << "reply " << i << ": " << ec.message();
      break;
    }
    const nlohmann::json j = nlohmann::json::parse(beast::buffers_to_string(buffer.data()));
    const nlohmann::json& id = j["reply"]["id"];  // a JSON number or, as proto3 JSON, a string
    const uint64_t got = id.is_string() ? std::stoull(id.get<std::string>()) : id.get<uint64_t>();
    if (got != static_cast<uint64_t>(i)) {
      ADD_FAILURE() << "reply " << i << " is the reply to " << got;
      break;
    }
  }
  if (written.load() < kRequests) beast::get_lowest_layer(ws).close();  // unblocks the writer
  writer.join();
  EXPECT_EQ(written.load(), kRequests);
  EXPECT_EQ(service.handled(), kRequests);
  beast::error_code ec;
  ws.close(websocket::close_code::normal, ec);
  asio::post(io, [&] { web.Stop(); });
  io.stop();
  thread.join();
}

}  // namespace
}  // namespace panoloc
