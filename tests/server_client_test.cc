// The daemon's TCP front (daemon/server.h) with the real client (client/client.h) over loopback,
// with a scripted Service in place of the engine: framing, handshake, every refusal path,
// subscriptions, goal event routing and slow clients.

#include <gtest/gtest.h>

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <future>
#include <thread>

#include "client/client.h"
#include "daemon/server.h"
#include "proto/framing.h"
#include "tests/raw_connection.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::SocketClient;

// Answers GetStatus OK, StartGoal with goal ids (and remembers the owner), everything else
// UNIMPLEMENTED. Thread-safe.
class FakeService : public daemon::Service {
 public:
  void Handle(uint64_t session_id, const proto::Request& request, daemon::ReplyFn reply) override {
    if (request.has_get_status()) {
      proto::Reply r = daemon::OkReply(request.id());
      r.mutable_get_status()->set_state(proto::ENGINE_STATE_IDLE);
      reply(std::move(r));
    } else if (request.has_start_goal()) {
      proto::Reply r = daemon::OkReply(request.id());
      r.mutable_start_goal()->set_goal_id(next_goal_++);
      last_owner_ = session_id;
      reply(std::move(r));
    } else if (request.has_list_spots() && hold_) {
      std::lock_guard<std::mutex> lock(mutex_);
      held_.push_back([reply, id = request.id()] { reply(daemon::OkReply(id)); });
    } else {
      reply(daemon::MakeReply(request.id(), proto::Status::UNIMPLEMENTED, "fake"));
    }
  }
  std::atomic<uint64_t> next_goal_{1};
  std::atomic<uint64_t> last_owner_{0};
  std::atomic<bool> hold_{false};
  std::mutex mutex_;
  std::vector<std::function<void()>> held_;
};

class ServerClientTest : public ::testing::Test {
 protected:
  void StartServer(daemon::ServerOptions options = {}) {
    options.address = "127.0.0.1";
    options.port = 0;
    if (options.token.empty()) options.token = "0123456789abcdef0123456789abcdef";
    server_ = std::make_unique<daemon::Server>(io_, options, &service_);
    ASSERT_EQ(server_->Start(), "");
    port_ = server_->port();
    thread_ = std::thread([this] { io_.run(); });
  }
  void TearDown() override {
    if (server_) {
      boost::asio::post(io_, [this] { server_->Stop(); });
    }
    io_.stop();
    if (thread_.joinable()) thread_.join();
  }
  client::ConnectOptions Options() {
    client::ConnectOptions o;
    o.port = port_;
    o.timeout = 5s;
    return o;
  }
  std::unique_ptr<SocketClient> Connect() {
    std::unique_ptr<SocketClient> c;
    auto s = SocketClient::Connect(Options(), &c);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return c;
  }
  proto::Event BearingEvent(double bearing) {
    proto::Event ev;
    ev.mutable_bearing()->add_spots()->set_bearing_deg(bearing);
    return ev;
  }

  boost::asio::io_context io_;
  FakeService service_;
  std::unique_ptr<daemon::Server> server_;
  std::thread thread_;
  uint16_t port_ = 0;
};

TEST_F(ServerClientTest, HandshakeAndRequest) {
  StartServer();
  auto c = Connect();
  ASSERT_TRUE(c);
  EXPECT_EQ(c->hello().api_major(), daemon::kApiMajor);
  EXPECT_EQ(c->hello().max_frame_bytes(), wire::kMaxFrameBytes);
  proto::GetStatusReply status;
  ASSERT_TRUE(c->GetStatus(&status).ok());
  EXPECT_EQ(status.state(), proto::ENGINE_STATE_IDLE);
  EXPECT_EQ(status.sessions(), 1u);  // filled in by the server
}

TEST_F(ServerClientTest, RefusesMajorVersionMismatchAndCloses) {
  StartServer();
  auto o = Options();
  o.api_major = daemon::kApiMajor + 1;
  std::unique_ptr<SocketClient> c;
  auto s = SocketClient::Connect(o, &c);
  EXPECT_EQ(s.code, proto::Status::FAILED_PRECONDITION) << s.ToString();
  EXPECT_NE(s.message.find("not supported"), std::string::npos) << s.message;

  testing::RawConnection raw("127.0.0.1", port_);
  auto reply = raw.Hello(daemon::kApiMajor + 1, 0, "");
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->status().code(), proto::Status::FAILED_PRECONDITION);
  EXPECT_TRUE(raw.WaitClosed());
}

TEST_F(ServerClientTest, AcceptsAnyMinorVersion) {
  StartServer();
  auto o = Options();
  o.api_minor = 99;
  std::unique_ptr<SocketClient> c;
  EXPECT_TRUE(SocketClient::Connect(o, &c).ok());
}

TEST_F(ServerClientTest, RefusesWrongTokenAndCloses) {
  StartServer();
  auto o = Options();
  o.token = "wrong";
  std::unique_ptr<SocketClient> c;
  auto s = SocketClient::Connect(o, &c);
  EXPECT_EQ(s.code, proto::Status::UNAUTHENTICATED) << s.ToString();

  testing::RawConnection raw("127.0.0.1", port_);
  auto reply = raw.Hello(daemon::kApiMajor, 0, "wrong");
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->status().code(), proto::Status::UNAUTHENTICATED);
  EXPECT_TRUE(raw.WaitClosed());
}

TEST_F(ServerClientTest, RequiredTokenMissingIsRefusedRightOneAccepted) {
  daemon::ServerOptions options;
  options.require_token = true;
  options.token = "fedcba9876543210fedcba9876543210";
  StartServer(options);
  std::unique_ptr<SocketClient> c;
  auto s = SocketClient::Connect(Options(), &c);
  EXPECT_EQ(s.code, proto::Status::UNAUTHENTICATED) << s.ToString();
  auto o = Options();
  o.token = options.token;
  EXPECT_TRUE(SocketClient::Connect(o, &c).ok());
}

TEST_F(ServerClientTest, RequestBeforeHelloIsRefusedAndClosed) {
  StartServer();
  testing::RawConnection raw("127.0.0.1", port_);
  proto::Request r;
  r.set_id(7);
  r.mutable_get_status();
  ASSERT_TRUE(raw.SendRequest(r));
  auto reply = raw.ReadReply();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->id(), 7u);
  EXPECT_EQ(reply->status().code(), proto::Status::UNAUTHENTICATED);
  EXPECT_TRUE(raw.WaitClosed());
}

TEST_F(ServerClientTest, OversizedFrameIsRefusedBeforeAllocation) {
  StartServer();
  testing::RawConnection raw("127.0.0.1", port_);
  ASSERT_TRUE(raw.Hello(daemon::kApiMajor, 0, ""));
  std::string prefix;
  wire::AppendVarint(uint64_t{1} << 40, &prefix);  // a terabyte: never allocated
  ASSERT_TRUE(raw.SendBytes(prefix + "some bytes"));
  auto reply = raw.ReadReply();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->status().code(), proto::Status::RESOURCE_EXHAUSTED);
  EXPECT_NE(reply->status().message().find("exceeds the limit"), std::string::npos);
  EXPECT_TRUE(raw.WaitClosed());
  // The server is still up.
  EXPECT_TRUE(Connect());
}

TEST_F(ServerClientTest, GarbageBytesGetInvalidArgumentAndServerStaysUp) {
  StartServer();
  {
    testing::RawConnection raw("127.0.0.1", port_);
    ASSERT_TRUE(raw.Hello(daemon::kApiMajor, 0, ""));
    // A well-framed payload that is not an Envelope: the session stays open.
    std::string frame;
    const std::string junk = "\xff\xff\xff\xff\x0f garbage";
    wire::AppendVarint(junk.size(), &frame);
    ASSERT_TRUE(raw.SendBytes(frame + junk));
    auto reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status().code(), proto::Status::INVALID_ARGUMENT);
    proto::Request r;
    r.set_id(9);
    r.mutable_get_status();
    ASSERT_TRUE(raw.SendRequest(r));
    reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->id(), 9u);
    EXPECT_EQ(reply->status().code(), proto::Status::OK);
  }
  {
    // A broken length prefix: refused and closed.
    testing::RawConnection raw("127.0.0.1", port_);
    ASSERT_TRUE(raw.SendBytes(std::string(12, '\xff')));
    auto reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status().code(), proto::Status::INVALID_ARGUMENT);
    EXPECT_TRUE(raw.WaitClosed());
  }
  {
    // Garbage before the handshake: refused and closed.
    testing::RawConnection raw("127.0.0.1", port_);
    ASSERT_TRUE(raw.SendBytes(std::string("\x05hello", 6)));
    auto reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_NE(reply->status().code(), proto::Status::OK);
    EXPECT_TRUE(raw.WaitClosed());
  }
  EXPECT_TRUE(Connect());
}

TEST_F(ServerClientTest, UnknownRequestTypeIsUnimplementedAndNamesTheField) {
  StartServer();
  testing::RawConnection raw("127.0.0.1", port_);
  ASSERT_TRUE(raw.Hello(daemon::kApiMajor, 0, ""));
  // A Request with id 5 and a body field 999 this daemon does not know (a newer client).
  proto::Request r;
  r.set_id(5);
  std::string body = r.SerializeAsString();
  body += std::string("\xba\x3e\x00", 3);  // field 999, length-delimited, empty
  proto::Envelope env;
  std::string env_bytes;
  env_bytes.push_back(0x0a);  // Envelope.request, length-delimited
  wire::AppendVarint(body.size(), &env_bytes);
  env_bytes += body;
  std::string frame;
  wire::AppendVarint(env_bytes.size(), &frame);
  ASSERT_TRUE(raw.SendBytes(frame + env_bytes));
  auto reply = raw.ReadReply();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->id(), 5u);
  EXPECT_EQ(reply->status().code(), proto::Status::UNIMPLEMENTED);
  EXPECT_NE(reply->status().message().find("999"), std::string::npos) << reply->status().message();
}

TEST_F(ServerClientTest, UnknownSubscriptionTopicIsInvalidArgument) {
  StartServer();
  auto c = Connect();
  proto::Request r;
  r.mutable_subscribe()->add_topics(static_cast<proto::SubscribeRequest::Topic>(42));
  EXPECT_EQ(c->Call(r, nullptr, 5s).code, proto::Status::INVALID_ARGUMENT);
}

TEST_F(ServerClientTest, EventsGoToSubscribersOnlyAndGoalEventsToTheOwner) {
  StartServer();
  auto a = Connect();
  auto b = Connect();
  ASSERT_TRUE(a->Subscribe({proto::SubscribeRequest::BEARING}).ok());
  uint64_t goal = 0;
  ASSERT_TRUE(b->StartCalibrate(&goal).ok());
  const uint64_t owner = service_.last_owner_;
  server_->Publish(BearingEvent(12.5), 0);
  proto::Event progress;
  progress.mutable_goal_progress()->set_goal_id(goal);
  progress.mutable_goal_progress()->set_fraction(0.5);
  server_->Publish(progress, owner);
  proto::Event result;
  result.mutable_goal_result()->set_goal_id(goal);
  result.mutable_goal_result()->set_state(proto::GoalInfo::SUCCEEDED);
  server_->Publish(result, owner);

  proto::Event ev;
  ASSERT_TRUE(a->NextEvent(&ev, 5s));
  EXPECT_TRUE(ev.has_bearing());
  EXPECT_DOUBLE_EQ(ev.bearing().spots(0).bearing_deg(), 12.5);
  std::vector<double> fractions;
  proto::GoalInfo info;
  ASSERT_TRUE(b->WaitGoal(
                   goal, 5s,
                   [&](const proto::GoalProgress& p) { fractions.push_back(p.fraction()); }, &info)
                  .ok());
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED);
  ASSERT_EQ(fractions.size(), 1u);
  EXPECT_DOUBLE_EQ(fractions[0], 0.5);
  // b never subscribed to bearings; a does not own the goal.
  proto::Event other;
  EXPECT_FALSE(a->NextEvent(&other, 200ms));
  while (b->NextEvent(&other, 100ms)) EXPECT_FALSE(other.has_bearing());
}

TEST_F(ServerClientTest, SlowClientSkipsEventsWithoutUnboundedQueue) {
  daemon::ServerOptions options;
  options.max_queued_events = 8;
  StartServer(options);
  // A raw subscriber that does not read while many events are published.
  testing::RawConnection raw("127.0.0.1", port_);
  ASSERT_TRUE(raw.Hello(daemon::kApiMajor, 0, ""));
  proto::Request sub;
  sub.set_id(2);
  sub.mutable_subscribe()->add_topics(proto::SubscribeRequest::BEARING);
  sub.mutable_subscribe()->add_topics(proto::SubscribeRequest::STATE);
  ASSERT_TRUE(raw.SendRequest(sub));
  ASSERT_TRUE(raw.ReadReply());
  constexpr int kEvents = 20000;
  proto::Event big = BearingEvent(1.0);
  for (int i = 0; i < 40; ++i)
    big.mutable_bearing()->add_spots()->set_spot_name(std::string(64, 'x'));
  for (int i = 0; i < kEvents; ++i) server_->Publish(big, 0);
  proto::Event state;
  state.mutable_state()->set_state(proto::ENGINE_STATE_LOCALIZING);
  server_->Publish(state, 0);  // never dropped
  // Now read everything: the sequence numbers show the gaps, the state event arrives.
  uint64_t received = 0, last_seq = 0, dropped = 0;
  bool saw_state = false;
  while (auto env = raw.Read()) {
    if (!env->has_event()) continue;
    const auto& e = env->event();
    EXPECT_EQ(e.sequence(), last_seq + 1 + e.dropped());
    last_seq = e.sequence();
    dropped += e.dropped();
    ++received;
    if (e.has_state()) {
      saw_state = true;
      break;
    }
  }
  EXPECT_TRUE(saw_state);
  EXPECT_EQ(last_seq, static_cast<uint64_t>(kEvents + 1) - server_->events_dropped());
  EXPECT_GT(dropped + server_->events_dropped(), 0u);
  EXPECT_LT(received, static_cast<uint64_t>(kEvents));
}

TEST_F(ServerClientTest, ClientSeesDisconnectWhenServerStops) {
  StartServer();
  auto c = Connect();
  boost::asio::post(io_, [this] { server_->Stop(); });
  proto::GoalInfo info;
  auto s = c->WaitGoal(1, 5s, nullptr, &info);
  EXPECT_EQ(s.code, proto::Status::UNAVAILABLE) << s.ToString();
  EXPECT_EQ(c->GetStatus(nullptr).code, proto::Status::UNAVAILABLE);
}

TEST_F(ServerClientTest, CallTimesOutWhenNoReplyComes) {
  StartServer();
  service_.hold_ = true;
  auto c = Connect();
  proto::Request r;
  r.mutable_list_spots();
  EXPECT_EQ(c->Call(r, nullptr, 100ms).code, proto::Status::DEADLINE_EXCEEDED);
  std::lock_guard<std::mutex> lock(service_.mutex_);
  for (auto& f : service_.held_) f();  // the late reply is ignored
}

TEST_F(ServerClientTest, ManyClientsAtOnce) {
  StartServer();
  std::vector<std::future<bool>> results;
  for (int i = 0; i < 8; ++i) {
    results.push_back(std::async(std::launch::async, [this] {
      auto c = Connect();
      if (!c) return false;
      for (int k = 0; k < 50; ++k) {
        if (!c->GetStatus(nullptr).ok()) return false;
      }
      return true;
    }));
  }
  for (auto& r : results) EXPECT_TRUE(r.get());
}

}  // namespace
}  // namespace panoloc
