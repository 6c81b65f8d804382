// The real panolocd binary against hostile input and a hostile or damaged data directory: a
// learn far outside any room, a stored spot out of range (which used to crash every start), a
// second daemon on the same data directory, an empty models.db, a data directory open to others.

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "client/client.h"
#include "client/daemon_process.h"
#include "storage/model_store.h"
#include "storage/testing/test_records.h"
#include "tests/test_support.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::DaemonProcess;
using client::SocketClient;
using tests::MakeTempDir;
using tests::NumberAfter;
using tests::ReadFile;
using tests::RunCommand;
using tests::RunResult;
namespace fs = std::filesystem;

mode_t ModeOf(const std::string& path) {
  struct stat st {};
  EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
  return st.st_mode & 0777;
}

class DaemonSecurityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-security-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    dir_ = root_ + "/data";
    log_ = root_ + "/panolocd.log";
  }
  void TearDown() override {
    daemon_.reset();
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  client::Status Start(std::unique_ptr<DaemonProcess>* out) {
    return DaemonProcess::Start(
        PANOLOCD_PATH, {"--data-dir", dir_, "--listen", "127.0.0.1:0", "--robot", "sim:tiny"}, 30s,
        out, /*quiet=*/true, log_);
  }
  std::unique_ptr<SocketClient> Connect(const DaemonProcess& d) {
    client::ConnectOptions o;
    o.host = d.host();
    o.port = d.port();
    std::unique_ptr<SocketClient> c;
    EXPECT_TRUE(SocketClient::Connect(o, &c).ok());
    return c;
  }
  std::string DaemonCommand() const {
    return std::string(PANOLOCD_PATH) + " --data-dir " + dir_ +
           " --listen 127.0.0.1:0 --robot sim:tiny";
  }

  std::string root_, dir_, log_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(DaemonSecurityTest, LearnFarOutsideAnyRoomIsRefusedNamingTheField) {
  ASSERT_TRUE(Start(&daemon_).ok()) << ReadFile(log_);
  auto c = Connect(*daemon_);
  ASSERT_TRUE(c);
  uint64_t id = 0;
  const client::Status s = c->StartLearnSpot("zz", std::make_pair(1e308, -1e308), &id);
  EXPECT_EQ(s.code, proto::Status::INVALID_ARGUMENT);
  EXPECT_NE(s.message.find("learn_spot.position.x_m"), std::string::npos) << s.message;
  EXPECT_EQ(c->StartLearnSpot("zz", std::make_pair(1e6, 0.0), &id).code,
            proto::Status::INVALID_ARGUMENT);
  EXPECT_EQ(c->SimTeleport(1.0, 1.0, 1e300).code, proto::Status::INVALID_ARGUMENT);
  proto::GetStatusReply status;
  EXPECT_TRUE(c->GetStatus(&status).ok());
  EXPECT_EQ(status.num_spots(), 0u);
}

TEST_F(DaemonSecurityTest, StoredSpotOutOfRangeIsSkippedAndTheDaemonStarts) {
  fs::create_directories(dir_);
  {
    auto store = storage::ModelStore::Open(dir_ + "/models.db");
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->PutSpot(storage::testing::RandomSpot("zz", 5)).ok());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir_ + "/models.db").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(
      sqlite3_exec(db, "UPDATE spots SET x_m = 1e308, y_m = -1e308", nullptr, nullptr, nullptr),
      SQLITE_OK);
  sqlite3_close(db);
  for (int start = 0; start < 2; ++start) {  // and again: no crash loop
    ASSERT_TRUE(Start(&daemon_).ok()) << ReadFile(log_);
    auto c = Connect(*daemon_);
    ASSERT_TRUE(c);
    proto::GetStatusReply status;
    ASSERT_TRUE(c->GetStatus(&status).ok());
    EXPECT_EQ(status.num_spots(), 0u);
    c.reset();
    EXPECT_EQ(daemon_->Stop(), 0);
    daemon_.reset();
  }
  const std::string log = ReadFile(log_);
  EXPECT_NE(log.find("spot 'zz'"), std::string::npos) << log;
  EXPECT_NE(log.find("DATA_LOSS"), std::string::npos) << log;
}

TEST_F(DaemonSecurityTest, SecondDaemonOnTheSameDataDirectoryExits2NamingTheHolder) {
  ASSERT_TRUE(Start(&daemon_).ok()) << ReadFile(log_);
  const RunResult second = RunCommand(DaemonCommand());
  EXPECT_EQ(second.exit_code, 2) << second.output;
  EXPECT_NE(second.output.find(dir_), std::string::npos) << second.output;
  EXPECT_NE(second.output.find("pid " + std::to_string(daemon_->pid())), std::string::npos)
      << second.output;
  // The first one is unaffected.
  auto c = Connect(*daemon_);
  ASSERT_TRUE(c);
  proto::GetStatusReply status;
  EXPECT_TRUE(c->GetStatus(&status).ok());
}

TEST_F(DaemonSecurityTest, NegativeSeedIsAUsageError) {
  const RunResult r = RunCommand(DaemonCommand() + " --seed -1");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("--seed -1 is out of range"), std::string::npos) << r.output;
}

TEST_F(DaemonSecurityTest, StatusSaysHowFullTheDiskIs) {
  ASSERT_TRUE(Start(&daemon_).ok()) << ReadFile(log_);
  auto c = Connect(*daemon_);
  ASSERT_TRUE(c);
  proto::GetStatusReply status;
  ASSERT_TRUE(c->GetStatus(&status).ok());
  EXPECT_GT(status.disk_free_bytes(), 0u);
  EXPECT_GT(status.disk_used_fraction(), 0.0);
  EXPECT_LE(status.disk_used_fraction(), 1.0);
}

TEST_F(DaemonSecurityTest, EmptyModelsDbIsRefusedNotReinitialised) {
  fs::create_directories(dir_);
  std::ofstream(dir_ + "/models.db").close();
  const RunResult r = RunCommand(DaemonCommand());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("empty (0 bytes)"), std::string::npos) << r.output;
  EXPECT_EQ(fs::file_size(dir_ + "/models.db"), 0u);
  std::ofstream(dir_ + "/models.db") << "not a database, just some text that is long enough";
  const RunResult text = RunCommand(DaemonCommand());
  EXPECT_EQ(text.exit_code, 2) << text.output;
  EXPECT_NE(text.output.find("not a panoloc database"), std::string::npos) << text.output;
}

TEST_F(DaemonSecurityTest, DataDirectoryOpenToOthersIsMadePrivate) {
  fs::create_directories(dir_);
  ::chmod(dir_.c_str(), 0755);
  {
    auto store = storage::ModelStore::Open(dir_ + "/models.db");
    ASSERT_TRUE(store.ok());
  }
  ::chmod((dir_ + "/models.db").c_str(), 0644);
  ASSERT_TRUE(Start(&daemon_).ok()) << ReadFile(log_);
  EXPECT_EQ(ModeOf(dir_), 0700u);
  for (const auto& entry : fs::directory_iterator(dir_)) {
    if (entry.is_regular_file()) {
      EXPECT_EQ(ModeOf(entry.path().string()) & 077, 0u) << entry.path();
    }
  }
  EXPECT_NE(ReadFile(log_).find("had mode 0644"), std::string::npos) << ReadFile(log_);
}

}  // namespace
}  // namespace panoloc
