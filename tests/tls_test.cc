// Transport security of the real panolocd: TLS beyond loopback with a pinned certificate, the
// key and certificate kept across restarts, a damaged key refused, plain TCP beyond loopback only
// with --insecure, and the web gateway over HTTPS (the robot link: tests/link_test.cc). "Beyond
// loopback" is a listener on 0.0.0.0, reached through 127.0.0.1 (the fingerprint forces TLS there).

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/stream.hpp>
#include <boost/asio/write.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

#include "client/client.h"
#include "client/daemon_process.h"
#include "client/fingerprint.h"
#include "tests/test_support.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::DaemonProcess;
using client::SocketClient;
namespace fs = std::filesystem;
namespace asio = boost::asio;
using asio::ip::tcp;

constexpr const char* kFastConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" }
)";

using tests::ReadFile;
using tests::RunCommand;
using tests::RunResult;

mode_t ModeOf(const std::string& path) {
  struct stat st {};
  EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
  return st.st_mode & 0777;
}

// One HTTP/1.1 GET over TLS (when `tls`) or plain TCP; the whole response.
std::string HttpGet(uint16_t port, const std::string& target, bool tls) {
  asio::io_context io;
  tcp::socket socket(io);
  boost::system::error_code ec;
  socket.connect({asio::ip::make_address("127.0.0.1"), port}, ec);
  if (ec) return "connect: " + ec.message();
  const std::string request =
      "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
  std::string response;
  char buf[4096];
  if (tls) {
    asio::ssl::context ctx(asio::ssl::context::tls_client);
    ctx.set_verify_mode(asio::ssl::verify_none);
    asio::ssl::stream<tcp::socket&> stream(socket, ctx);
    stream.handshake(asio::ssl::stream_base::client, ec);
    if (ec) return "handshake: " + ec.message();
    asio::write(stream, asio::buffer(request), ec);
    while (!ec) {
      const size_t n = stream.read_some(asio::buffer(buf), ec);
      response.append(buf, n);
    }
  } else {
    asio::write(socket, asio::buffer(request), ec);
    while (!ec) {
      const size_t n = socket.read_some(asio::buffer(buf), ec);
      response.append(buf, n);
    }
  }
  return response;
}

// A port nobody listens on now (the kernel's choice of an ephemeral port).
uint16_t FreePort() {
  asio::io_context io;
  tcp::acceptor acceptor(io, tcp::endpoint(asio::ip::make_address("127.0.0.1"), 0));
  return acceptor.local_endpoint().port();
}

class TlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-tls-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    dir_ = root_ + "/data";
    log_ = root_ + "/panolocd.log";
    config_ = root_ + "/fast.conf";
    std::ofstream(config_) << kFastConfig;
  }
  void TearDown() override {
    daemon_.reset();
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  client::Status Start(const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"--data-dir", dir_,       "--listen", "0.0.0.0:0",
                                     "--robot",    "sim:tiny", "--config", config_};
    args.insert(args.end(), extra.begin(), extra.end());
    daemon_.reset();
    return DaemonProcess::Start(PANOLOCD_PATH, args, 30s, &daemon_, /*quiet=*/true, log_);
  }
  // `panolocd token`: the token and the fingerprint it prints.
  void TokenAndFingerprint(std::string* token, std::string* fingerprint) {
    const RunResult r = RunCommand(std::string(PANOLOCD_PATH) + " token --data-dir " + dir_);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    std::istringstream in(r.output);
    std::string label;
    in >> label >> *token;
    ASSERT_EQ(label, "token") << r.output;
    in >> label >> *fingerprint;
    ASSERT_EQ(label, "fingerprint") << r.output;
  }
  client::Status Connect(const std::string& token, const std::string& fingerprint,
                         std::unique_ptr<SocketClient>* out) {
    client::ConnectOptions o;
    o.host = "127.0.0.1";
    o.port = daemon_->port();
    o.token = token;
    o.fingerprint = fingerprint;
    return SocketClient::Connect(o, out);
  }

  std::string root_, dir_, log_, config_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(TlsTest, PinnedSessionAnswersStatusAndLearnsASpot) {
  ASSERT_TRUE(Start().ok()) << ReadFile(log_);
  EXPECT_EQ(daemon_->host(), "0.0.0.0");
  std::string token, fingerprint;
  TokenAndFingerprint(&token, &fingerprint);
  EXPECT_EQ(fingerprint.size(), 64u);
  EXPECT_NE(ReadFile(log_).find("TLS, certificate fingerprint " + fingerprint), std::string::npos)
      << ReadFile(log_);

  std::unique_ptr<SocketClient> c;
  const auto t0 = std::chrono::steady_clock::now();
  const client::Status s = Connect(token, fingerprint, &c);
  const auto t1 = std::chrono::steady_clock::now();
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(c->is_tls());
  std::cout << "TLS connect + handshake + Hello: "
            << std::chrono::duration<double, std::milli>(t1 - t0).count() << " ms\n";
  proto::GetStatusReply status;
  ASSERT_TRUE(c->GetStatus(&status).ok());

  uint64_t id = 0;
  proto::GoalInfo info;
  ASSERT_TRUE(c->StartCalibrate(&id).ok());
  ASSERT_TRUE(c->WaitGoal(id, 120s, nullptr, &info).ok());
  ASSERT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  ASSERT_TRUE(c->StartLearnSpot("sofa", std::make_pair(0.0, 0.0), &id).ok());
  ASSERT_TRUE(c->WaitGoal(id, 120s, nullptr, &info).ok());
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  ASSERT_TRUE(c->GetStatus(&status).ok());
  EXPECT_EQ(status.num_spots(), 1u);

  // The fingerprint in the forms openssl prints it is the same pin.
  std::string colons;
  for (size_t i = 0; i < fingerprint.size(); i += 2) {
    colons += (i ? ":" : "") + fingerprint.substr(i, 2);
  }
  std::unique_ptr<SocketClient> c2;
  EXPECT_TRUE(Connect(token, "SHA256 Fingerprint=" + colons, &c2).ok());
}

TEST_F(TlsTest, CliTakesTheFingerprintAndRefusesAnother) {
  ASSERT_TRUE(Start().ok()) << ReadFile(log_);
  std::string token, fingerprint;
  TokenAndFingerprint(&token, &fingerprint);
  const std::string cli = std::string(PANOLOC_PATH) +
                          " --connect 127.0.0.1:" + std::to_string(daemon_->port()) + " --token " +
                          token;
  RunResult r = RunCommand(cli + " --fingerprint " + fingerprint + " status --json");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = RunCommand("PANOLOC_FINGERPRINT=" + fingerprint + " " + cli + " spots");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = RunCommand(cli + " --fingerprint " + std::string(64, 'b') + " status");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("has SHA-256 fingerprint " + fingerprint + ", expected " +
                          std::string(64, 'b')),
            std::string::npos)
      << r.output;
  EXPECT_EQ(r.output.find("is panolocd running"), std::string::npos) << r.output;
}

TEST_F(TlsTest, WrongPinIsRefusedNamingExpectedAndGot) {
  ASSERT_TRUE(Start().ok()) << ReadFile(log_);
  std::string token, fingerprint;
  TokenAndFingerprint(&token, &fingerprint);
  const std::string wrong(64, 'a');
  std::unique_ptr<SocketClient> c;
  const client::Status s = Connect(token, wrong, &c);
  EXPECT_EQ(s.code, proto::Status::UNAUTHENTICATED) << s.ToString();
  EXPECT_NE(s.message.find("has SHA-256 fingerprint " + fingerprint), std::string::npos)
      << s.message;
  EXPECT_NE(s.message.find("expected " + wrong), std::string::npos) << s.message;
  EXPECT_FALSE(c);
  EXPECT_EQ(Connect(token, "12:34", &c).code, proto::Status::INVALID_ARGUMENT);
  // The refused client sent nothing: a pinned client still gets in.
  EXPECT_TRUE(Connect(token, fingerprint, &c).ok());
}

TEST_F(TlsTest, PlainClientOnLoopbackStillWorksOnATlsListener) {
  ASSERT_TRUE(Start().ok()) << ReadFile(log_);
  std::string token, fingerprint;
  TokenAndFingerprint(&token, &fingerprint);
  std::unique_ptr<SocketClient> c;
  ASSERT_TRUE(Connect(token, "", &c).ok());
  EXPECT_FALSE(c->is_tls());
  proto::GetStatusReply status;
  EXPECT_TRUE(c->GetStatus(&status).ok());
}

TEST_F(TlsTest, KeyAndCertificateSurviveARestart) {
  ASSERT_TRUE(Start().ok()) << ReadFile(log_);
  std::string token, first, second;
  TokenAndFingerprint(&token, &first);
  EXPECT_EQ(ModeOf(dir_ + "/tls.key"), 0600u);
  EXPECT_EQ(ModeOf(dir_ + "/tls.crt"), 0600u);
  const std::string key = ReadFile(dir_ + "/tls.key");
  EXPECT_EQ(daemon_->Stop(), 0);
  ASSERT_TRUE(Start().ok()) << ReadFile(log_);
  TokenAndFingerprint(&token, &second);
  EXPECT_EQ(first, second);
  EXPECT_EQ(ReadFile(dir_ + "/tls.key"), key);
  std::unique_ptr<SocketClient> c;
  EXPECT_TRUE(Connect(token, first, &c).ok());
  std::string error;
  EXPECT_EQ(client::FingerprintOfPem(ReadFile(dir_ + "/tls.crt"), &error), first) << error;
}

TEST_F(TlsTest, DamagedKeyFileIsAClearErrorAndIsKept) {
  std::string token, fingerprint;
  TokenAndFingerprint(&token, &fingerprint);  // creates the key and certificate
  const std::string key = ReadFile(dir_ + "/tls.key");
  const std::string truncated = key.substr(0, key.size() / 2);
  std::ofstream(dir_ + "/tls.key", std::ios::trunc) << truncated;
  const std::string command =
      std::string(PANOLOCD_PATH) + " --data-dir " + dir_ + " --listen 0.0.0.0:0 --robot sim:tiny";
  const RunResult r = RunCommand(command);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("TLS key file '" + dir_ + "/tls.key' is damaged"), std::string::npos)
      << r.output;
  EXPECT_EQ(ReadFile(dir_ + "/tls.key"), truncated);          // not replaced
  std::ofstream(dir_ + "/tls.key", std::ios::trunc).close();  // an empty one too
  const RunResult empty = RunCommand(command);
  EXPECT_EQ(empty.exit_code, 2) << empty.output;
  EXPECT_NE(empty.output.find("is damaged"), std::string::npos) << empty.output;
  fs::remove(dir_ + "/tls.crt");  // a key without its certificate
  std::ofstream(dir_ + "/tls.key", std::ios::trunc) << key;
  const RunResult lone = RunCommand(command);
  EXPECT_EQ(lone.exit_code, 2) << lone.output;
  EXPECT_NE(lone.output.find("has no certificate"), std::string::npos) << lone.output;
}

TEST_F(TlsTest, InsecureKeepsPlainTcpBeyondLoopbackWithAWarning) {
  // --insecure: the API beyond loopback speaks plain TCP, with a warning.
  ASSERT_TRUE(Start({"--insecure"}).ok()) << ReadFile(log_);
  EXPECT_NE(ReadFile(log_).find("warning: --insecure"), std::string::npos) << ReadFile(log_);
  std::string token, fingerprint;
  TokenAndFingerprint(&token, &fingerprint);
  std::unique_ptr<SocketClient> c;
  const client::Status pinned = Connect(token, fingerprint, &c);
  EXPECT_EQ(pinned.code, proto::Status::UNAVAILABLE) << pinned.ToString();
  EXPECT_NE(pinned.message.find("TLS handshake with"), std::string::npos) << pinned.message;
  ASSERT_TRUE(Connect(token, "", &c).ok());
  EXPECT_FALSE(c->is_tls());
}

TEST_F(TlsTest, WebGatewayServesHttpsBeyondLoopback) {
  const uint16_t web_port = FreePort();
  ASSERT_NE(web_port, 0);
  ASSERT_TRUE(Start({"--web-port", std::to_string(web_port)}).ok()) << ReadFile(log_);
  const std::string https = HttpGet(web_port, "/api/info", /*tls=*/true);
  EXPECT_NE(https.find("200 OK"), std::string::npos) << https;
  EXPECT_NE(https.find("\"token_required\":true"), std::string::npos) << https;
  // From loopback the page is also served over plain HTTP.
  const std::string plain = HttpGet(web_port, "/api/info", /*tls=*/false);
  EXPECT_NE(plain.find("200 OK"), std::string::npos) << plain;
}

}  // namespace
}  // namespace panoloc
