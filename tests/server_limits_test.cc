// The daemon's TCP front under hostile clients (docs/protocol.md, "Limits"), with a scripted
// Service in place of the engine: idle sessions, watchers, connections that never handshake,
// pipelining without reading, running out of file descriptors, log flooding. After each attack
// a legitimate client asks for the status; the test prints how long that took (the figure is
// measured, not asserted beyond a generous liveness bound: the client's timeout). The fair bound
// on requests at the engine is asserted by count, with an engine the test answers by hand.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <future>
#include <iostream>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include "client/client.h"
#include "daemon/server.h"
#include "proto/framing.h"
#include "tests/raw_connection.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::SocketClient;
using Clock = std::chrono::steady_clock;

constexpr size_t kExportBytes = 256 * 1024;

// Answers GetStatus; ExportSpot with a 256 KiB file (counting the calls); everything else OK.
class FakeService : public daemon::Service {
 public:
  void Handle(uint64_t, const proto::Request& request, daemon::ReplyFn reply) override {
    proto::Reply r = daemon::OkReply(request.id());
    if (request.has_get_status()) {
      r.mutable_get_status()->set_state(proto::ENGINE_STATE_IDLE);
    } else if (request.has_export_spot()) {
      r.mutable_export_spot()->set_file(std::string(kExportBytes, 'x'));
      std::lock_guard<std::mutex> lock(mu);
      ++exports;
      cv.notify_all();
    }
    reply(std::move(r));
  }
  std::mutex mu;
  std::condition_variable cv;
  int exports = 0;
};

// A scripted engine that holds every request until the test answers it, oldest first (the
// engine answers in order, too). Records which session sent each request it was given.
class HeldService : public daemon::Service {
 public:
  struct Held {
    uint64_t session;
    proto::Request request;
    daemon::ReplyFn reply;
  };
  void Handle(uint64_t session, const proto::Request& request, daemon::ReplyFn reply) override {
    std::lock_guard<std::mutex> lock(mu_);
    held_.push_back({session, request, std::move(reply)});
    given_.push_back(session);
    cv_.notify_all();
  }
  // Waits until `n` requests are held; false on timeout.
  bool WaitHeld(size_t n) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, 10s, [&] { return held_.size() == n; });
  }
  size_t held() {
    std::lock_guard<std::mutex> lock(mu_);
    return held_.size();
  }
  // Answers the oldest held request (OK; a status body for GetStatus) and returns it.
  proto::Request AnswerOldest() {
    Held h;
    {
      std::lock_guard<std::mutex> lock(mu_);
      h = std::move(held_.front());
      held_.pop_front();
    }
    proto::Reply r = daemon::OkReply(h.request.id());
    if (h.request.has_get_status()) r.mutable_get_status()->set_state(proto::ENGINE_STATE_IDLE);
    h.reply(std::move(r));
    return h.request;
  }
  // The session of every request given so far, in the order given.
  std::vector<uint64_t> given() {
    std::lock_guard<std::mutex> lock(mu_);
    return given_;
  }
  // Answers what is still held (the server must see one reply per request it passed on).
  void AnswerAll() {
    while (held() > 0) AnswerOldest();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Held> held_;
  std::vector<uint64_t> given_;
};

// A connection through the socket API alone (one file descriptor, no io_context).
class FdConnection {
 public:
  explicit FdConnection(uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) return;
    timeval tv{5, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  }
  ~FdConnection() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool connected() const { return connected_; }
  bool Send(const std::string& bytes) {
    return ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL) ==
           static_cast<ssize_t>(bytes.size());
  }
  std::optional<proto::Reply> ReadReply() {
    while (true) {
      if (pos_ < buffer_.size()) {
        size_t used = 0;
        auto r = decoder_.Feed(reinterpret_cast<const uint8_t*>(buffer_.data() + pos_),
                               buffer_.size() - pos_, &used);
        pos_ += used;
        if (r == wire::FrameDecoder::Result::kFrame) {
          proto::Envelope env;
          if (env.ParseFromString(decoder_.payload()) && env.has_reply()) return env.reply();
          continue;
        }
        if (r != wire::FrameDecoder::Result::kNeedMore) return std::nullopt;
      }
      char chunk[4096];
      const ssize_t n = ::recv(fd_, chunk, sizeof(chunk), 0);
      if (n <= 0) return std::nullopt;
      buffer_.assign(chunk, static_cast<size_t>(n));
      pos_ = 0;
    }
  }

 private:
  int fd_ = -1;
  bool connected_ = false;
  wire::FrameDecoder decoder_;
  std::string buffer_;
  size_t pos_ = 0;
};

std::string Frame(const proto::Request& r) {
  proto::Envelope env;
  *env.mutable_request() = r;
  return wire::EncodeFrame(env);
}

proto::Request HelloRequest(uint64_t id = 1) {
  proto::Request r;
  r.set_id(id);
  r.mutable_hello()->set_api_major(daemon::kApiMajor);
  return r;
}

proto::Request StatusRequest(uint64_t id) {
  proto::Request r;
  r.set_id(id);
  r.mutable_get_status();
  return r;
}

long RssKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

class ServerLimitsTest : public ::testing::Test {
 protected:
  void StartServer(daemon::ServerOptions options = {}, daemon::Service* service = nullptr) {
    options.address = "127.0.0.1";
    options.port = 0;
    options.token = "0123456789abcdef0123456789abcdef";
    server_ = std::make_unique<daemon::Server>(io_, options, service ? service : &service_);
    ASSERT_EQ(server_->Start(), "");
    port_ = server_->port();
    thread_ = std::thread([this] { io_.run(); });
  }
  // Keeps the io thread running once the server has stopped and has no work left.
  void KeepIoRunning() { work_.emplace(io_.get_executor()); }
  void TearDown() override {
    if (server_) boost::asio::post(io_, [this] { server_->Stop(); });
    io_.stop();
    if (thread_.joinable()) thread_.join();
  }
  // Waits until the io thread has run everything posted before this call.
  void SyncWithServer() {
    std::promise<void> done;
    boost::asio::post(io_, [&] { done.set_value(); });
    ASSERT_EQ(done.get_future().wait_for(10s), std::future_status::ready);
  }
  // Waits until the io thread has handled what it has read and `done` holds; false after 10 s.
  template <typename F>
  bool WaitForServer(F done) {
    const auto deadline = Clock::now() + 10s;
    while (Clock::now() < deadline) {
      SyncWithServer();
      if (done()) return true;
    }
    return false;
  }
  // The legitimate client: connect, handshake, status. Returns the milliseconds it took and
  // prints them; fails the test when the status does not come within the client's timeout.
  double LegitimateStatus(const std::string& attack) {
    const auto start = Clock::now();
    client::ConnectOptions o;
    o.port = port_;
    o.timeout = 5s;
    std::unique_ptr<SocketClient> c;
    auto s = SocketClient::Connect(o, &c);
    EXPECT_TRUE(s.ok()) << attack << ": " << s.ToString();
    if (!s.ok()) return -1;
    proto::GetStatusReply status;
    s = c->GetStatus(&status);
    EXPECT_TRUE(s.ok()) << attack << ": " << s.ToString();
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    std::cout << "[ measure  ] status latency under " << attack << ": " << ms << " ms\n";
    return ms;
  }

  boost::asio::io_context io_;
  std::optional<boost::asio::executor_work_guard<boost::asio::io_context::executor_type>> work_;
  FakeService service_;
  HeldService held_;
  std::unique_ptr<daemon::Server> server_;
  std::thread thread_;
  uint16_t port_ = 0;
};

TEST_F(ServerLimitsTest, IdleSessionsDoNotLockOthersOut) {
  daemon::ServerOptions options;
  options.max_sessions = 32;
  StartServer(options);
  std::vector<std::unique_ptr<FdConnection>> idle;
  for (int i = 0; i < 40; ++i) {  // more idle handshaken sessions than the limit
    idle.push_back(std::make_unique<FdConnection>(port_));
    ASSERT_TRUE(idle.back()->Send(Frame(HelloRequest())));
    auto reply = idle.back()->ReadReply();
    ASSERT_TRUE(reply.has_value());
    ASSERT_EQ(reply->status().code(), proto::Status::OK) << reply->status().message();
  }
  LegitimateStatus("40 idle sessions (limit 32)");
  EXPECT_GE(server_->sessions_evicted(), 9u);
  // The first one was idle the longest: it was told why before being closed.
  auto last = idle.front()->ReadReply();
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->status().code(), proto::Status::RESOURCE_EXHAUSTED);
  EXPECT_NE(last->status().message().find("idle the longest"), std::string::npos);
}

TEST_F(ServerLimitsTest, FiftyWatchersAndFiftyStatusRequestsAtOnceAllGetAnswers) {
  StartServer();
  std::vector<std::unique_ptr<SocketClient>> watchers;
  client::ConnectOptions o;
  o.port = port_;
  o.timeout = 5s;
  for (int i = 0; i < 50; ++i) {
    std::unique_ptr<SocketClient> c;
    if (!SocketClient::Connect(o, &c).ok()) continue;  // an earlier watcher may be evicted later
    if (c->Subscribe({proto::SubscribeRequest::POSE}).ok()) watchers.push_back(std::move(c));
  }
  std::atomic<int> ok{0};
  std::vector<std::thread> threads;
  const auto start = Clock::now();
  for (int i = 0; i < 50; ++i) {
    threads.emplace_back([&] {
      std::unique_ptr<SocketClient> c;
      if (!SocketClient::Connect(o, &c).ok()) return;
      proto::GetStatusReply status;
      if (c->GetStatus(&status).ok()) ++ok;
    });
  }
  for (auto& t : threads) t.join();
  std::cout << "[ measure  ] 50 status clients beside 50 watchers: " << ok.load() << " answered in "
            << std::chrono::duration<double, std::milli>(Clock::now() - start).count() << " ms\n";
  EXPECT_EQ(ok.load(), 50);
  LegitimateStatus("50 watchers and 50 status clients");
}

TEST_F(ServerLimitsTest, ConnectionsThatNeverHandshakeAreBounded) {
  StartServer();
  const long rss_before = RssKb();
  std::vector<std::unique_ptr<FdConnection>> flood;
  std::string announce;
  wire::AppendVarint(4000, &announce);  // under the pre-handshake cap, never completed
  announce += std::string(100, 'z');
  for (int i = 0; i < 300; ++i) {
    flood.push_back(std::make_unique<FdConnection>(port_));
    ASSERT_TRUE(flood.back()->connected());
    flood.back()->Send(announce);
  }
  LegitimateStatus("300 connections that never handshake");
  // The legitimate connection came after the flood, so all of the flood was accepted by now.
  SyncWithServer();
  EXPECT_LE(server_->pending_count(), 64u);
  EXPECT_GE(server_->sessions_evicted(), 300u - 64u);
  std::cout << "[ measure  ] RSS " << rss_before << " kB before, " << RssKb() << " kB after\n";
}

TEST_F(ServerLimitsTest, LargeFrameBeforeTheHandshakeIsRefused) {
  StartServer();
  FdConnection c(port_);
  std::string announce;
  wire::AppendVarint(1 << 20, &announce);  // the post-handshake cap, announced before Hello
  ASSERT_TRUE(c.Send(announce));
  auto reply = c.ReadReply();
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(reply->status().code(), proto::Status::RESOURCE_EXHAUSTED);
  EXPECT_NE(reply->status().message().find("before the handshake"), std::string::npos)
      << reply->status().message();
  LegitimateStatus("a 1 MiB frame announced before Hello");
}

TEST_F(ServerLimitsTest, PipelinedRequestsAreAllAnsweredNotDisconnected) {
  StartServer();
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  ASSERT_TRUE(c.ReadReply().has_value());
  constexpr int kRequests = 3000;  // more than max_queued_replies and max_in_flight
  std::string bytes;
  for (int i = 0; i < kRequests; ++i) bytes += Frame(StatusRequest(100 + i));
  ASSERT_TRUE(c.Send(bytes));
  for (int i = 0; i < kRequests; ++i) {
    auto reply = c.ReadReply();
    ASSERT_TRUE(reply.has_value()) << "reply " << i;
    ASSERT_EQ(reply->id(), static_cast<uint64_t>(100 + i));
    ASSERT_EQ(reply->status().code(), proto::Status::OK);
  }
}

TEST_F(ServerLimitsTest, ClientThatDoesNotReadStopsBeingServed) {
  StartServer();
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  ASSERT_TRUE(c.ReadReply().has_value());
  constexpr int kRequests = 500;  // 125 MiB of replies, never read
  std::string bytes;
  for (int i = 0; i < kRequests; ++i) {
    proto::Request r;
    r.set_id(10 + i);
    r.mutable_export_spot()->set_name("a");
    bytes += Frame(r);
  }
  ASSERT_TRUE(c.Send(bytes));
  {
    std::unique_lock<std::mutex> lock(service_.mu);
    ASSERT_TRUE(service_.cv.wait_for(lock, 10s, [&] { return service_.exports > 0; }));
  }
  SyncWithServer();  // the read that held the first export request is handled by now
  LegitimateStatus("a session pipelining 500 ExportSpot without reading");
  SyncWithServer();
  int exports;
  {
    std::lock_guard<std::mutex> lock(service_.mu);
    exports = service_.exports;
  }
  std::cout << "[ measure  ] " << exports << " of " << kRequests << " requests served, "
            << server_->queued_bytes() / 1024 << " KiB queued\n";
  EXPECT_LT(exports, kRequests / 2);
}

proto::Request ExportRequest(uint64_t id) {
  proto::Request r;
  r.set_id(id);
  r.mutable_export_spot()->set_name("a");
  return r;
}

// Sessions that pipeline slow requests: a new session's status is passed to the engine at the
// next free place and answered after at most max_engine_in_flight other requests, however many
// requests the others have queued; the places go round the sessions.
TEST_F(ServerLimitsTest, StatusWaitsBehindABoundedNumberOfRequestsWhileSessionsPipeline) {
  constexpr size_t kSessions = 8;
  constexpr size_t kAtEngine = 4;
  daemon::ServerOptions options;
  options.max_engine_in_flight = kAtEngine;
  StartServer(options, &held_);
  std::vector<std::unique_ptr<FdConnection>> pipeliners;
  std::string bytes;
  for (int i = 0; i < 100; ++i) bytes += Frame(ExportRequest(10 + i));  // > max_in_flight
  for (size_t i = 0; i < kSessions; ++i) {
    pipeliners.push_back(std::make_unique<FdConnection>(port_));
    ASSERT_TRUE(pipeliners.back()->Send(Frame(HelloRequest())));
    ASSERT_TRUE(pipeliners.back()->ReadReply().has_value());
    ASSERT_TRUE(pipeliners.back()->Send(bytes));
  }
  // Each session is read up to its 64 requests in flight; the engine holds kAtEngine of them.
  const size_t queued = kSessions * options.max_in_flight - kAtEngine;
  ASSERT_TRUE(WaitForServer([&] { return server_->requests_waiting() == queued; }))
      << server_->requests_waiting() << " requests waiting";
  ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  EXPECT_EQ(server_->engine_in_flight(), kAtEngine);

  FdConnection legit(port_);
  ASSERT_TRUE(legit.Send(Frame(HelloRequest())));
  ASSERT_TRUE(legit.ReadReply().has_value());  // the server answers Hello itself
  ASSERT_TRUE(legit.Send(Frame(StatusRequest(2))));
  ASSERT_TRUE(WaitForServer([&] { return server_->requests_waiting() == queued + 1; }));

  // The engine answers in order, one at a time; each answer frees a place for another request.
  size_t answered_before = 0;
  while (true) {
    const proto::Request r = held_.AnswerOldest();
    if (r.has_get_status()) break;
    ++answered_before;
    ASSERT_LE(answered_before, kSessions * options.max_in_flight) << "the status never came";
    ASSERT_TRUE(held_.WaitHeld(kAtEngine));  // the freed place is taken again
  }
  auto status = legit.ReadReply();
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(status->id(), 2u);
  EXPECT_EQ(status->status().code(), proto::Status::OK);
  std::cout << "[ measure  ] status answered after " << answered_before << " of the "
            << kSessions * options.max_in_flight << " pipelined requests\n";
  EXPECT_LE(answered_before, kAtEngine);

  // An export of the new session waits its turn: behind what the engine holds, and at most one
  // request of each other session.
  ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  ASSERT_TRUE(legit.Send(Frame(ExportRequest(3))));
  ASSERT_TRUE(WaitForServer([&] { return server_->requests_waiting() == queued + 1; }));
  answered_before = 0;
  while (true) {
    const proto::Request r = held_.AnswerOldest();
    if (r.id() == 3) break;
    ++answered_before;
    ASSERT_LE(answered_before, kSessions * options.max_in_flight) << "the export never came";
    ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  }
  auto exported = legit.ReadReply();
  ASSERT_TRUE(exported.has_value());
  EXPECT_EQ(exported->id(), 3u);
  std::cout << "[ measure  ] export answered after " << answered_before << " others\n";
  EXPECT_LE(answered_before, kAtEngine + kSessions);

  // Round the sessions: over the next rounds every pipelining session got its share.
  ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  const size_t start = held_.given().size();
  for (size_t i = 0; i < 5 * kSessions; ++i) {
    held_.AnswerOldest();
    ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  }
  const std::vector<uint64_t> given = held_.given();
  std::map<uint64_t, int> per_session;
  for (size_t i = start; i < given.size(); ++i) ++per_session[given[i]];
  EXPECT_EQ(per_session.size(), kSessions);
  std::cout << "[ measure  ] places over " << given.size() - start << " answers:";
  for (const auto& [session, n] : per_session) std::cout << " " << n;
  std::cout << "\n";
  for (const auto& [session, n] : per_session) {
    EXPECT_GE(n, 4) << "session " << session;
    EXPECT_LE(n, 6) << "session " << session;
  }
  held_.AnswerAll();
}

// Sessions that flood the engine with cheap requests do not starve a session whose requests are
// not cheap: the places go round the sessions.
TEST_F(ServerLimitsTest, CheapRequestsDoNotStarveOthers) {
  constexpr size_t kFlooders = 8;
  constexpr size_t kAtEngine = 4;
  daemon::ServerOptions options;
  options.max_engine_in_flight = kAtEngine;
  StartServer(options, &held_);
  std::string statuses;
  for (int i = 0; i < 100; ++i) statuses += Frame(StatusRequest(10 + i));
  std::vector<std::unique_ptr<FdConnection>> flooders;
  for (size_t i = 0; i < kFlooders; ++i) {
    flooders.push_back(std::make_unique<FdConnection>(port_));
    ASSERT_TRUE(flooders.back()->Send(Frame(HelloRequest())));
    ASSERT_TRUE(flooders.back()->ReadReply().has_value());
    ASSERT_TRUE(flooders.back()->Send(statuses));
  }
  FdConnection exporter(port_);
  ASSERT_TRUE(exporter.Send(Frame(HelloRequest())));
  ASSERT_TRUE(exporter.ReadReply().has_value());
  std::string exports;
  for (int i = 0; i < 100; ++i) exports += Frame(ExportRequest(10 + i));
  ASSERT_TRUE(exporter.Send(exports));
  const size_t queued = (kFlooders + 1) * options.max_in_flight - kAtEngine;
  ASSERT_TRUE(WaitForServer([&] { return server_->requests_waiting() == queued; }))
      << server_->requests_waiting() << " requests waiting";
  ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  int exports_given = 0;
  for (size_t i = 0; i < 5 * (kFlooders + 1); ++i) {
    if (held_.AnswerOldest().has_export_spot()) ++exports_given;
    ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  }
  std::cout << "[ measure  ] " << exports_given << " of " << 5 * (kFlooders + 1)
            << " places to the exporting session beside " << kFlooders << " flooding GetStatus\n";
  EXPECT_GE(exports_given, 4);
  held_.AnswerAll();
}

// Requests of the other front ends (the web gateway) go through the same bound at the engine,
// one queue per front-end session: they get their share, do not delay a status more, and each
// gets exactly one reply, also when the server stops with some still waiting.
TEST_F(ServerLimitsTest, FrontEndRequestsShareTheBoundAtTheEngine) {
  constexpr size_t kSessions = 4;
  constexpr size_t kFrontEnds = 4;
  constexpr int kFrontEndRequests = 50;
  constexpr size_t kAtEngine = 4;
  daemon::ServerOptions options;
  options.max_engine_in_flight = kAtEngine;
  StartServer(options, &held_);
  KeepIoRunning();
  std::vector<std::unique_ptr<FdConnection>> pipeliners;
  std::string bytes;
  for (int i = 0; i < 100; ++i) bytes += Frame(ExportRequest(10 + i));
  for (size_t i = 0; i < kSessions; ++i) {
    pipeliners.push_back(std::make_unique<FdConnection>(port_));
    ASSERT_TRUE(pipeliners.back()->Send(Frame(HelloRequest())));
    ASSERT_TRUE(pipeliners.back()->ReadReply().has_value());
    ASSERT_TRUE(pipeliners.back()->Send(bytes));
  }
  std::mutex mu;
  std::map<proto::Status::Code, int> front_end_replies;  // touched on the io thread only
  boost::asio::post(io_, [&] {
    for (size_t f = 0; f < kFrontEnds; ++f) {
      for (int k = 0; k < kFrontEndRequests; ++k) {
        server_->front_end_service()->Handle(1000 + f, ExportRequest(k + 1), [&](proto::Reply r) {
          std::lock_guard<std::mutex> lock(mu);
          ++front_end_replies[r.status().code()];
        });
      }
    }
  });
  const size_t queued =
      kSessions * options.max_in_flight + kFrontEnds * kFrontEndRequests - kAtEngine;
  ASSERT_TRUE(WaitForServer([&] { return server_->requests_waiting() == queued; }))
      << server_->requests_waiting() << " requests waiting";
  ASSERT_TRUE(held_.WaitHeld(kAtEngine));

  FdConnection legit(port_);
  ASSERT_TRUE(legit.Send(Frame(HelloRequest())));
  ASSERT_TRUE(legit.ReadReply().has_value());
  ASSERT_TRUE(legit.Send(Frame(StatusRequest(2))));
  ASSERT_TRUE(WaitForServer([&] { return server_->requests_waiting() == queued + 1; }));
  size_t answered_before = 0;
  while (!held_.AnswerOldest().has_get_status()) {
    ++answered_before;
    ASSERT_LE(answered_before, queued) << "the status never came";
    ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  }
  EXPECT_LE(answered_before, kAtEngine);
  auto status = legit.ReadReply();
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(status->id(), 2u);

  ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  const size_t start = held_.given().size();
  constexpr size_t kQueues = kSessions + kFrontEnds;
  for (size_t i = 0; i < 5 * kQueues; ++i) {
    held_.AnswerOldest();
    ASSERT_TRUE(held_.WaitHeld(kAtEngine));
  }
  const std::vector<uint64_t> given = held_.given();
  std::map<uint64_t, int> per_queue;
  for (size_t i = start; i < given.size(); ++i) ++per_queue[given[i]];
  EXPECT_EQ(per_queue.size(), kQueues);
  for (const auto& [session, n] : per_queue) EXPECT_EQ(n, 5) << "session " << session;

  // Stop: the front ends' waiting requests are refused; those at the engine are answered.
  int given_to_front_ends = 0;
  for (uint64_t session : given) given_to_front_ends += session >= 1000 ? 1 : 0;
  boost::asio::post(io_, [this] { server_->Stop(); });
  held_.AnswerAll();
  SyncWithServer();
  SyncWithServer();  // the answers posted by AnswerAll, then the front ends' replies they post
  std::lock_guard<std::mutex> lock(mu);
  EXPECT_EQ(front_end_replies[proto::Status::OK], given_to_front_ends);
  EXPECT_EQ(front_end_replies[proto::Status::UNAVAILABLE],
            static_cast<int>(kFrontEnds * kFrontEndRequests) - given_to_front_ends);
}

// A session whose replies are not read gets no place at the engine once its queued replies are
// at their bound: its requests wait at the server, it is not disconnected, and once it reads
// it gets every reply, in order.
TEST_F(ServerLimitsTest, SessionThatDoesNotReadIsThrottledNotDisconnected) {
  StartServer();
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  ASSERT_TRUE(c.ReadReply().has_value());
  constexpr int kRequests = 100;  // 25 MiB of replies: more than the socket buffers take
  std::string bytes;
  for (int i = 0; i < kRequests; ++i) bytes += Frame(ExportRequest(10 + i));
  ASSERT_TRUE(c.Send(bytes));
  // Held back: requests wait while nothing of it is at the engine.
  ASSERT_TRUE(WaitForServer([&] {
    return server_->requests_waiting() > 0 && server_->engine_in_flight() == 0;
  })) << server_->requests_waiting()
      << " waiting, " << server_->engine_in_flight() << " at the engine";
  EXPECT_GE(static_cast<size_t>(server_->queued_bytes()), daemon::ServerOptions{}.max_queued_bytes);
  int served;
  {
    std::lock_guard<std::mutex> lock(service_.mu);
    served = service_.exports;
  }
  std::cout << "[ measure  ] " << served << " of " << kRequests
            << " requests served while the client did not read\n";
  EXPECT_LT(served, kRequests);
  LegitimateStatus("a session held back by its unread replies");
  for (int i = 0; i < kRequests; ++i) {
    auto r = c.ReadReply();
    ASSERT_TRUE(r.has_value()) << "reply " << i;
    ASSERT_EQ(r->id(), static_cast<uint64_t>(10 + i));
    ASSERT_EQ(r->status().code(), proto::Status::OK);
  }
}

// A session whose requests wait only because its client does not read its replies counts as
// idle: it can be closed to make room for a new session.
TEST_F(ServerLimitsTest, SessionHeldBackByItsUnreadRepliesCanBeClosedToMakeRoom) {
  daemon::ServerOptions options;
  options.max_sessions = 1;
  StartServer(options);
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  ASSERT_TRUE(c.ReadReply().has_value());
  std::string bytes;
  for (int i = 0; i < 100; ++i) bytes += Frame(ExportRequest(10 + i));
  ASSERT_TRUE(c.Send(bytes));
  ASSERT_TRUE(WaitForServer(
      [&] { return server_->requests_waiting() > 0 && server_->engine_in_flight() == 0; }));
  LegitimateStatus("the only session place held by a client that does not read");
  EXPECT_EQ(server_->sessions_evicted(), 1u);
}

TEST_F(ServerLimitsTest, AcceptBacksOffAndFreesADescriptorWhenOutOfThem) {
  StartServer();
  std::vector<std::unique_ptr<FdConnection>> idle;
  for (int i = 0; i < 10; ++i) {
    idle.push_back(std::make_unique<FdConnection>(port_));
    ASSERT_TRUE(idle.back()->Send(Frame(HelloRequest())));
    ASSERT_TRUE(idle.back()->ReadReply().has_value());
  }
  // A small descriptor table, filled up to the last entry.
  rlimit saved{};
  ASSERT_EQ(::getrlimit(RLIMIT_NOFILE, &saved), 0);
  size_t open_fds = 0;
  for (auto& e : std::filesystem::directory_iterator("/proc/self/fd")) {
    (void)e;
    ++open_fds;
  }
  rlimit small = saved;
  small.rlim_cur = std::min<rlim_t>(saved.rlim_cur, open_fds + 32);
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &small), 0);
  std::vector<int> fillers;
  for (int i = 0; i < 100; ++i) {
    const int fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
    if (fd < 0) break;
    fillers.push_back(fd);
  }
  ASSERT_FALSE(fillers.empty());
  ::close(fillers.back());  // one left: the legitimate client's socket
  fillers.pop_back();
  const auto start = Clock::now();
  FdConnection legit(port_);
  ASSERT_TRUE(legit.connected());
  ASSERT_TRUE(legit.Send(Frame(HelloRequest()) + Frame(StatusRequest(2))));
  auto hello = legit.ReadReply();
  auto status = legit.ReadReply();
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  for (int fd : fillers) ::close(fd);
  ::setrlimit(RLIMIT_NOFILE, &saved);
  ASSERT_TRUE(hello.has_value());
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(status->status().code(), proto::Status::OK);
  std::cout << "[ measure  ] status latency out of file descriptors: " << ms << " ms, "
            << server_->accept_errors() << " failed accepts\n";
  EXPECT_GE(server_->accept_errors(), 1u);
  EXPECT_LE(server_->accept_errors(), 20u);  // backed off, not spinning
}

TEST_F(ServerLimitsTest, IdleSessionIsClosedAfterTheIdleTimeout) {
  daemon::ServerOptions options;
  options.idle_timeout = 200ms;
  StartServer(options);
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  ASSERT_TRUE(c.ReadReply().has_value());
  auto last = c.ReadReply();  // comes when the timeout closes the session
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->status().code(), proto::Status::DEADLINE_EXCEEDED);
  EXPECT_NE(last->status().message().find("idle"), std::string::npos);
  EXPECT_FALSE(c.ReadReply().has_value());  // closed
}

TEST_F(ServerLimitsTest, OnePeerAtItsLimitClosesItsOwnIdleSession) {
  daemon::ServerOptions options;
  options.max_sessions_per_peer = 2;
  options.limit_loopback_peers = true;
  StartServer(options);
  FdConnection a(port_), b(port_), c(port_);
  for (FdConnection* x : {&a, &b, &c}) {
    ASSERT_TRUE(x->Send(Frame(HelloRequest())));
    auto r = x->ReadReply();
    ASSERT_TRUE(r.has_value());
    EXPECT_EQ(r->status().code(), proto::Status::OK);
  }
  auto last = a.ReadReply();
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->status().code(), proto::Status::RESOURCE_EXHAUSTED);
  EXPECT_NE(last->status().message().find("sessions from 127.0.0.1"), std::string::npos)
      << last->status().message();
  EXPECT_EQ(server_->session_count(), 2u);
}

TEST_F(ServerLimitsTest, WrongTokensFromOneAddressAreRateLimited) {
  StartServer();
  for (int i = 0; i < 5; ++i) {
    FdConnection c(port_);
    proto::Request hello = HelloRequest();
    hello.mutable_hello()->set_token("wrong-token-wrong-token");
    ASSERT_TRUE(c.Send(Frame(hello)));
    auto r = c.ReadReply();
    ASSERT_TRUE(r.has_value());
    EXPECT_EQ(r->status().message(), "wrong token");
  }
  // Now even the right token is refused for a while, so guessing is slow.
  FdConnection c(port_);
  proto::Request hello = HelloRequest();
  hello.mutable_hello()->set_token("0123456789abcdef0123456789abcdef");
  ASSERT_TRUE(c.Send(Frame(hello)));
  auto r = c.ReadReply();
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status().code(), proto::Status::UNAUTHENTICATED);
  EXPECT_NE(r->status().message().find("too many wrong tokens from 127.0.0.1"), std::string::npos)
      << r->status().message();
}

TEST_F(ServerLimitsTest, WrongTokensDoNotLockOutAClientThatSendsNoToken) {
  // Every local client shares 127.0.0.1: a local process that sends wrong tokens must not lock
  // out the clients that use the loopback access without a token.
  StartServer();
  for (int i = 0; i < 6; ++i) {
    FdConnection c(port_);
    proto::Request hello = HelloRequest();
    hello.mutable_hello()->set_token("wrong-token-wrong-token");
    ASSERT_TRUE(c.Send(Frame(hello)));
    ASSERT_TRUE(c.ReadReply().has_value());
  }
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  auto r = c.ReadReply();
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status().code(), proto::Status::OK) << r->status().message();
  LegitimateStatus("6 wrong tokens from the same address");
}

TEST_F(ServerLimitsTest, ProtobufLogLinesAreRateLimited) {
  StartServer();
  FdConnection c(port_);
  ASSERT_TRUE(c.Send(Frame(HelloRequest())));
  ASSERT_TRUE(c.ReadReply().has_value());
  // Request{id: 1, rename_spot {name: "\xff\xfe"}}: a proto3 string that is not UTF-8.
  const std::string request("\x08\x01\x8a\x01\x04\x0a\x02\xff\xfe", 9);
  std::string envelope = "\x0a";
  wire::AppendVarint(request.size(), &envelope);
  envelope += request;
  std::string frame;
  wire::AppendVarint(envelope.size(), &frame);
  frame += envelope;
  constexpr int kFrames = 300;
  std::string bytes;
  for (int i = 0; i < kFrames; ++i) bytes += frame;
  ::testing::internal::CaptureStderr();
  ASSERT_TRUE(c.Send(bytes + Frame(StatusRequest(2))));
  int refused = 0;
  while (auto r = c.ReadReply()) {
    if (r->id() == 2) break;
    if (r->status().code() == proto::Status::INVALID_ARGUMENT) ++refused;
  }
  const std::string log = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(refused, kFrames);
  int lines = 0;
  std::istringstream in(log);
  for (std::string line; std::getline(in, line);) {
    if (line.find("protobuf") != std::string::npos) ++lines;
  }
  std::cout << "[ measure  ] " << kFrames << " frames with bad UTF-8: " << lines
            << " protobuf log lines\n";
  EXPECT_LE(lines, 10);
  LegitimateStatus("300 frames with strings that are not UTF-8");
}

}  // namespace
}  // namespace panoloc
