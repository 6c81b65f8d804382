// The watch token (docs/security.md, "The watch token"): a session that authenticates with it
// may use only the requests that change nothing, on the TCP API and on the web gateway (HTTP and
// WebSocket); the classification of every request type; the token file.

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "client/client.h"
#include "client/daemon_process.h"
#include "daemon/access.h"
#include "daemon/server.h"
#include "daemon/token.h"
#include "daemon/web_gateway.h"
#include "tests/raw_connection.h"
#include "tests/test_support.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using asio::ip::tcp;

constexpr char kToken[] = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";
constexpr char kWatchToken[] = "fedcba9876543210fedcba9876543210fedcba9876543210fedcba9876543210";

// Answers every request OK (GetStatus with a state) and counts the requests that reach it.
class CountingService : public daemon::Service {
 public:
  void Handle(uint64_t, const proto::Request& request, daemon::ReplyFn reply) override {
    ++handled_;
    proto::Reply r = daemon::OkReply(request.id());
    if (request.has_get_status()) r.mutable_get_status()->set_state(proto::ENGINE_STATE_IDLE);
    reply(std::move(r));
  }
  std::atomic<int> handled_{0};
};

proto::Request Forget(uint64_t id) {
  proto::Request r;
  r.set_id(id);
  r.mutable_forget_spot()->set_name("sofa");
  return r;
}

proto::Request Learn(uint64_t id) {
  proto::Request r;
  r.set_id(id);
  r.mutable_start_goal()->mutable_learn_spot()->set_name("sofa");
  return r;
}

proto::Request Import(uint64_t id) {
  proto::Request r;
  r.set_id(id);
  r.mutable_import_spot()->set_name("sofa");
  r.mutable_import_spot()->set_file("not a spot file");
  return r;
}

proto::Request Status(uint64_t id) {
  proto::Request r;
  r.set_id(id);
  r.mutable_get_status();
  return r;
}

TEST(RequestClassTest, EveryRequestTypeHasAClass) {
  const auto* oneof = proto::Request::descriptor()->FindOneofByName("body");
  ASSERT_NE(oneof, nullptr);
  for (int i = 0; i < oneof->field_count(); ++i) {
    const auto body = static_cast<proto::Request::BodyCase>(oneof->field(i)->number());
    EXPECT_NE(daemon::ClassOf(body), daemon::RequestClass::kUnclassified)
        << oneof->field(i)->name() << " has no class in daemon/access.cc";
    EXPECT_EQ(daemon::RequestName(body), oneof->field(i)->name());
  }
  EXPECT_EQ(daemon::ClassOf(proto::Request::BODY_NOT_SET), daemon::RequestClass::kUnclassified);
}

TEST(RequestClassTest, WhatAWatcherNeedsIsReadOnlyAndChangesAreNot) {
  using R = proto::Request;
  for (auto body : {R::kGetStatus, R::kSubscribe, R::kGetGoalResult, R::kListSpots, R::kListTargets,
                    R::kExportSpot}) {
    EXPECT_EQ(daemon::ClassOf(body), daemon::RequestClass::kReadOnly) << daemon::RequestName(body);
  }
  for (auto body :
       {R::kStartGoal, R::kCancelGoal, R::kRenameSpot, R::kForgetSpot, R::kRenameTarget,
        R::kForgetTarget, R::kMemorizeTarget, R::kImportSpot, R::kSimTeleport, R::kClearFault}) {
    EXPECT_EQ(daemon::ClassOf(body), daemon::RequestClass::kMutating) << daemon::RequestName(body);
  }
}

TEST(WatchTokenFileTest, IsCreatedOwnerOnlyKeptAndDiffersFromTheToken) {
  const std::string dir = tests::MakeTempDir("watch_token");
  std::string error;
  const std::string token = daemon::LoadOrCreateToken(dir, &error);
  const std::string watch = daemon::LoadOrCreateWatchToken(dir, &error);
  ASSERT_EQ(watch.size(), 64u) << error;
  EXPECT_EQ(watch.find_first_not_of("0123456789abcdef"), std::string::npos) << watch;
  EXPECT_NE(watch, token);
  struct stat st {};
  ASSERT_EQ(::stat((dir + "/watch.token").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(daemon::LoadOrCreateWatchToken(dir, &error), watch);  // kept across starts
  EXPECT_EQ(tests::ReadFile(dir + "/watch.token"), watch + "\n");
  std::filesystem::remove_all(dir);
}

TEST(WatchTokenFileTest, PanolocdTokenPrintsBothTokensAndTheFingerprint) {
  const std::string dir = tests::MakeTempDir("watch_token_cmd");
  const std::string cmd = std::string(PANOLOCD_PATH) + " token";
  tests::RunResult all = tests::RunCommand(cmd + " --data-dir " + dir);
  ASSERT_EQ(all.exit_code, 0) << all.output;
  const std::string token = tests::ReadFile(dir + "/token");
  const std::string watch = tests::ReadFile(dir + "/watch.token");
  ASSERT_FALSE(watch.empty());
  EXPECT_EQ(all.output.rfind("token        " + token.substr(0, 64) + "\nfingerprint  ", 0), 0u)
      << all.output;
  EXPECT_NE(all.output.find("\nwatch-token  " + watch), std::string::npos) << all.output;
  tests::RunResult one = tests::RunCommand(cmd + " watch-token --data-dir " + dir);
  EXPECT_EQ(one.exit_code, 0);
  EXPECT_EQ(one.output, watch);
  one = tests::RunCommand(cmd + " token --data-dir " + dir);
  EXPECT_EQ(one.output, token);
  tests::RunResult bad = tests::RunCommand(cmd + " watch --data-dir " + dir);
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("watch-token"), std::string::npos) << bad.output;
  std::filesystem::remove_all(dir);
}

// The real daemon hands the watch token of its data directory to its TCP server and its web
// gateway.
TEST(WatchTokenDaemonTest, TheDaemonTakesTheWatchTokenOfItsDataDirectory) {
  const std::string dir = tests::MakeTempDir("watch_token_daemon");
  uint16_t web_port = 0;
  {
    asio::io_context io;
    tcp::acceptor a(io, tcp::endpoint(asio::ip::make_address("127.0.0.1"), 0));
    web_port = a.local_endpoint().port();
  }
  std::unique_ptr<client::DaemonProcess> d;
  const client::Status started =
      client::DaemonProcess::Start(PANOLOCD_PATH,
                                   {"--data-dir", dir + "/data", "--listen", "127.0.0.1:0",
                                    "--robot", "sim:tiny", "--web-port", std::to_string(web_port)},
                                   30s, &d, /*quiet=*/true, dir + "/panolocd.log");
  ASSERT_TRUE(started.ok()) << started.ToString() << tests::ReadFile(dir + "/panolocd.log");
  std::string watch = tests::ReadFile(dir + "/data/watch.token");
  ASSERT_EQ(watch.size(), 65u);
  watch.pop_back();
  client::ConnectOptions o;
  o.host = "127.0.0.1";
  o.port = d->port();
  o.timeout = 10s;
  o.token = watch;
  std::unique_ptr<client::SocketClient> c;
  ASSERT_TRUE(client::SocketClient::Connect(o, &c).ok());
  EXPECT_TRUE(c->hello().read_only());
  proto::GetStatusReply status;
  EXPECT_TRUE(c->GetStatus(&status).ok());
  client::Status forget = c->ForgetSpot("sofa");
  EXPECT_EQ(forget.code, proto::Status::PERMISSION_DENIED) << forget.ToString();
  o.token.clear();  // loopback without a token: full access, the engine answers
  ASSERT_TRUE(client::SocketClient::Connect(o, &c).ok());
  EXPECT_FALSE(c->hello().read_only());
  forget = c->ForgetSpot("sofa");
  EXPECT_EQ(forget.code, proto::Status::NOT_FOUND) << forget.ToString();

  asio::io_context io;
  beast::tcp_stream stream(io);
  stream.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), web_port));
  http::request<http::string_body> req(http::verb::post, "/api/request", 11);
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::authorization, "Bearer " + watch);
  req.body() = R"({"id": 1, "forget_spot": {"name": "sofa"}})";
  req.prepare_payload();
  http::write(stream, req);
  beast::flat_buffer buffer;
  http::response<http::string_body> res;
  http::read(stream, buffer, res);
  EXPECT_EQ(res.result_int(), 403u) << res.body();
  EXPECT_NE(res.body().find("PERMISSION_DENIED"), std::string::npos) << res.body();
  d.reset();
  std::filesystem::remove_all(dir);
}

class WatchTokenServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon::ServerOptions options;
    options.address = "127.0.0.1";
    options.port = 0;
    options.token = kToken;
    options.watch_token = kWatchToken;
    server_ = std::make_unique<daemon::Server>(io_, options, &service_);
    ASSERT_EQ(server_->Start(), "");
    daemon::WebGatewayOptions wo;
    wo.token = kToken;
    wo.watch_token = kWatchToken;
    web_ = std::make_unique<daemon::WebGateway>(io_, wo, &service_);
    ASSERT_EQ(web_->Start(), "");
    thread_ = std::thread([this] { io_.run(); });
  }
  void TearDown() override {
    asio::post(io_, [this] {
      server_->Stop();
      web_->Stop();
    });
    io_.stop();
    if (thread_.joinable()) thread_.join();
  }

  // One POST /api/request with `token` as a bearer token: status code and body.
  std::pair<int, nlohmann::json> Post(const proto::Request& request, const std::string& token) {
    asio::io_context io;
    beast::tcp_stream stream(io);
    stream.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), web_->port()));
    std::string body;
    EXPECT_TRUE(google::protobuf::util::MessageToJsonString(request, &body).ok());
    http::request<http::string_body> req(http::verb::post, "/api/request", 11);
    req.set(http::field::host, "127.0.0.1");
    req.set(http::field::authorization, "Bearer " + token);
    req.set(http::field::content_type, "application/json");
    req.body() = body;
    req.prepare_payload();
    http::write(stream, req);
    beast::flat_buffer buffer;
    http::response<http::string_body> res;
    http::read(stream, buffer, res);
    return {static_cast<int>(res.result_int()), nlohmann::json::parse(res.body())};
  }

  asio::io_context io_;
  CountingService service_;
  std::unique_ptr<daemon::Server> server_;
  std::unique_ptr<daemon::WebGateway> web_;
  std::thread thread_;
};

TEST_F(WatchTokenServerTest, TcpSessionWithTheWatchTokenMayWatchButNotChange) {
  client::ConnectOptions o;
  o.port = server_->port();
  o.timeout = 5s;
  o.token = kWatchToken;
  std::unique_ptr<client::SocketClient> c;
  ASSERT_TRUE(client::SocketClient::Connect(o, &c).ok());
  EXPECT_TRUE(c->hello().read_only());
  proto::GetStatusReply status;
  EXPECT_TRUE(c->GetStatus(&status).ok());
  EXPECT_EQ(status.state(), proto::ENGINE_STATE_IDLE);

  testing::RawConnection raw("127.0.0.1", server_->port());
  auto hello = raw.Hello(daemon::kApiMajor, 0, kWatchToken);
  ASSERT_TRUE(hello);
  ASSERT_EQ(hello->status().code(), proto::Status::OK);
  proto::Request watch;
  watch.set_id(2);
  watch.mutable_subscribe()->add_topics(proto::SubscribeRequest::BEARING);
  ASSERT_TRUE(raw.SendRequest(watch));
  auto reply = raw.ReadReply();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->status().code(), proto::Status::OK);
  const int before = service_.handled_;
  for (const auto& [request, name] :
       {std::pair{Learn(3), "start_goal"}, std::pair{Forget(4), "forget_spot"},
        std::pair{Import(5), "import_spot"}}) {
    ASSERT_TRUE(raw.SendRequest(request));
    reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->id(), request.id());
    EXPECT_EQ(reply->status().code(), proto::Status::PERMISSION_DENIED) << name;
    EXPECT_NE(reply->status().message().find(name), std::string::npos) << reply->status().message();
  }
  EXPECT_EQ(service_.handled_, before);     // none of them reached the engine
  ASSERT_TRUE(raw.SendRequest(Status(6)));  // the session stays open
  reply = raw.ReadReply();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->status().code(), proto::Status::OK);
}

TEST_F(WatchTokenServerTest, TcpSessionWithTheTokenOrNoneOnLoopbackMayChange) {
  for (const std::string& token : {std::string(kToken), std::string()}) {
    testing::RawConnection raw("127.0.0.1", server_->port());
    auto hello = raw.Hello(daemon::kApiMajor, 0, token);
    ASSERT_TRUE(hello);
    ASSERT_EQ(hello->status().code(), proto::Status::OK);
    EXPECT_FALSE(hello->hello().read_only());
    ASSERT_TRUE(raw.SendRequest(Forget(2)));
    auto reply = raw.ReadReply();
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status().code(), proto::Status::OK) << reply->status().message();
  }
  testing::RawConnection raw("127.0.0.1", server_->port());
  auto hello = raw.Hello(daemon::kApiMajor, 0, std::string(kWatchToken).substr(0, 63) + "1");
  ASSERT_TRUE(hello);
  EXPECT_EQ(hello->status().code(), proto::Status::UNAUTHENTICATED);
}

TEST_F(WatchTokenServerTest, HttpRequestWithTheWatchTokenMayReadButNotChange) {
  auto [code, body] = Post(Status(1), kWatchToken);
  EXPECT_EQ(code, 200) << body.dump();
  EXPECT_EQ(body["reply"]["get_status"]["state"], "ENGINE_STATE_IDLE") << body.dump();
  const int before = service_.handled_;
  for (const auto& [request, name] :
       {std::pair{Learn(3), "start_goal"}, std::pair{Forget(4), "forget_spot"},
        std::pair{Import(5), "import_spot"}}) {
    std::tie(code, body) = Post(request, kWatchToken);
    EXPECT_EQ(code, 403) << body.dump();
    EXPECT_EQ(body["reply"]["status"]["code"], "PERMISSION_DENIED") << body.dump();
    EXPECT_NE(body["reply"]["status"]["message"].get<std::string>().find(name), std::string::npos)
        << body.dump();
  }
  EXPECT_EQ(service_.handled_, before);
  std::tie(code, body) = Post(Forget(6), kToken);
  EXPECT_EQ(code, 200) << body.dump();
  EXPECT_EQ(service_.handled_, before + 1);
  std::tie(code, body) = Post(Forget(7), "wrong");
  EXPECT_EQ(code, 401) << body.dump();
}

TEST_F(WatchTokenServerTest, WebSocketWithTheWatchTokenMayWatchButNotChange) {
  asio::io_context io;
  websocket::stream<beast::tcp_stream> ws(io);
  beast::get_lowest_layer(ws).connect(
      tcp::endpoint(asio::ip::make_address("127.0.0.1"), web_->port()));
  ws.handshake("127.0.0.1", std::string("/ws?token=") + kWatchToken);
  auto exchange = [&](const proto::Request& request) {
    std::string text;
    EXPECT_TRUE(google::protobuf::util::MessageToJsonString(request, &text).ok());
    ws.write(asio::buffer(text));
    beast::flat_buffer buffer;
    ws.read(buffer);
    return nlohmann::json::parse(beast::buffers_to_string(buffer.data()))["reply"];
  };
  proto::Request hello;
  hello.set_id(1);
  hello.mutable_hello()->set_api_major(daemon::kApiMajor);
  nlohmann::json reply = exchange(hello);
  EXPECT_EQ(reply["hello"]["read_only"], true) << reply.dump();
  proto::Request watch;
  watch.set_id(2);
  watch.mutable_subscribe()->add_topics(proto::SubscribeRequest::BEARING);
  reply = exchange(watch);
  EXPECT_EQ(reply["status"]["code"], "OK") << reply.dump();
  reply = exchange(Status(3));
  EXPECT_EQ(reply["get_status"]["state"], "ENGINE_STATE_IDLE") << reply.dump();
  const int before = service_.handled_;
  for (const auto& [request, name] :
       {std::pair{Learn(4), "start_goal"}, std::pair{Forget(5), "forget_spot"},
        std::pair{Import(6), "import_spot"}}) {
    reply = exchange(request);
    EXPECT_EQ(reply["status"]["code"], "PERMISSION_DENIED") << reply.dump();
    EXPECT_NE(reply["status"]["message"].get<std::string>().find(name), std::string::npos)
        << reply.dump();
  }
  EXPECT_EQ(service_.handled_, before);
  ws.close(websocket::close_code::normal);
}

}  // namespace
}  // namespace panoloc
