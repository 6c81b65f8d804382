// Discovery against the real panolocd: with a running Avahi daemon, `panoloc discover` finds a
// daemon that listens on loopback, with its name, port, API version, web port and instance;
// without one, the daemon runs all the same and says in one log line that it is not announced,
// and `panoloc discover` says that the Avahi daemon is not running. Each test is skipped, with
// the reason, where the machine cannot show it.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "client/client.h"
#include "client/daemon_process.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::DaemonProcess;
using nlohmann::json;
namespace fs = std::filesystem;

struct CliRun {
  int exit_code = -1;
  std::string out;
  std::string err;
};

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class DiscoveryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-discovery-test-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    // Unique on the network: other machines' daemons may be announced there too.
    name_ = "panoloc-test-" + std::to_string(::getpid());
  }
  void TearDown() override {
    daemon_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  CliRun Panoloc(const std::string& args) {
    CliRun r;
    const std::string err_path = dir_ + "/stderr.txt";
    FILE* p = ::popen((std::string(PANOLOC_PATH) + " " + args + " 2>" + err_path).c_str(), "r");
    if (!p) return r;
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
    const int status = ::pclose(p);
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.err = ReadFile(err_path);
    return r;
  }

  // Whether `panoloc discover` can browse, and what it said when it cannot.
  bool AvahiRuns(std::string* why) {
    const CliRun r = Panoloc("discover --json --timeout 0");
    *why = r.err;
    return r.exit_code == 0;
  }

  void StartDaemon(const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"--data-dir", dir_ + "/data", "--listen",        "127.0.0.1:0",
                                     "--robot",    "sim:tiny",     "--announce-name", name_};
    args.insert(args.end(), extra.begin(), extra.end());
    auto s = DaemonProcess::Start(PANOLOCD_PATH, args, 30s, &daemon_, /*quiet=*/true,
                                  dir_ + "/panolocd.log");
    ASSERT_TRUE(s.ok()) << s.ToString();
  }

  client::Status Connect(std::unique_ptr<client::SocketClient>* out) {
    client::ConnectOptions o;
    o.host = daemon_->host();
    o.port = daemon_->port();
    return client::SocketClient::Connect(o, out);
  }

  std::string dir_;
  std::string name_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(DiscoveryTest, DiscoverFindsADaemonOnLoopback) {
  std::string why;
  if (!AvahiRuns(&why)) GTEST_SKIP() << "no running Avahi daemon here: " << why;
  ASSERT_NO_FATAL_FAILURE(StartDaemon({"--web-port", "0"}));
  // The announcement takes a moment to be established; each browse waits for Avahi's answers
  // (up to its --timeout), and the test browses again until the daemon shows or a minute passed.
  json found;
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (found.is_null() && std::chrono::steady_clock::now() < deadline) {
    const CliRun r = Panoloc("discover --json --timeout 5");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json list = json::parse(r.out);
    ASSERT_TRUE(list.is_array()) << r.out;
    for (const json& robot : list) {
      if (robot["name"] == name_ && robot["address"] == "127.0.0.1") found = robot;
    }
  }
  ASSERT_FALSE(found.is_null()) << "panoloc discover did not list '" << name_ << "'; daemon log:\n"
                                << ReadFile(dir_ + "/panolocd.log");
  EXPECT_EQ(found["port"], daemon_->port());
  EXPECT_EQ(found["connect"], "127.0.0.1:" + std::to_string(daemon_->port()));
  EXPECT_EQ(found["local"], true);
  EXPECT_EQ(found["interface"], "lo");  // a daemon on loopback is announced there only

  // The TXT record agrees with the daemon's handshake.
  std::unique_ptr<client::SocketClient> c;
  ASSERT_TRUE(Connect(&c).ok());
  EXPECT_EQ(found["daemon_instance_id"], c->hello().daemon_instance_id());
  EXPECT_EQ(found["api_major"], c->hello().api_major());
  EXPECT_EQ(found["api_minor"], c->hello().api_minor());
  EXPECT_TRUE(found["web_port"].is_number_unsigned());
  EXPECT_GT(found["web_port"].get<int>(), 0);
  std::string page_port = found["web_port"].dump();
  page_port.insert(0, 1, ':');
  page_port.push_back('/');
  EXPECT_NE(found["web_url"].get<std::string>().find(page_port), std::string::npos) << found.dump();

  // The human table names it too.
  const CliRun table = Panoloc("discover --timeout 5");
  EXPECT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find(name_), std::string::npos) << table.out;
}

TEST_F(DiscoveryTest, WithoutAvahiTheDaemonRunsAndDiscoverSaysWhy) {
  std::string why;
  if (AvahiRuns(&why)) GTEST_SKIP() << "the Avahi daemon runs here: nothing to show without it";
  EXPECT_NE(why.find("Avahi"), std::string::npos) << why;
  const CliRun r = Panoloc("discover --json --timeout 1");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(r.out, "") << "no list when discovery cannot run";

  ASSERT_NO_FATAL_FAILURE(StartDaemon({}));
  std::unique_ptr<client::SocketClient> c;
  ASSERT_TRUE(Connect(&c).ok());
  proto::GetStatusReply status;
  EXPECT_TRUE(c->GetStatus(&status).ok());
  // The log line is written before the daemon says it listens.
  const std::string log = ReadFile(dir_ + "/panolocd.log");
  EXPECT_NE(log.find("discovery: not announced"), std::string::npos) << log;
}

TEST_F(DiscoveryTest, NoAnnounceIsQuietAboutDiscovery) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon({"--no-announce"}));
  const std::string log = ReadFile(dir_ + "/panolocd.log");
  EXPECT_EQ(log.find("discovery:"), std::string::npos) << log;
}

TEST_F(DiscoveryTest, DiscoverRefusesABadTimeout) {
  const CliRun r = Panoloc("discover --timeout soon");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--timeout"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace panoloc
