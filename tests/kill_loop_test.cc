// Crash safety of the real panolocd: imports, renames and forgets are sent while the daemon is
// killed with SIGKILL at seeded moments; after each restart every acknowledged change is there,
// an unacknowledged one is either all there or not at all, and the database passes SQLite's
// integrity_check. 50 kills by default; PANOLOC_KILLS=N for more (scripts/kill_loop.sh).

#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <thread>

#include "client/client.h"
#include "client/daemon_process.h"
#include "storage/spot_file.h"
#include "storage/testing/test_records.h"

namespace panoloc {
namespace {

using namespace std::chrono_literals;
using client::DaemonProcess;
using client::SocketClient;
namespace fs = std::filesystem;

std::string IntegrityCheck(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    sqlite3_close(db);
    return "cannot open";
  }
  std::string result;
  sqlite3_exec(
      db, "PRAGMA integrity_check",
      [](void* out, int, char** values, char**) {
        *static_cast<std::string*>(out) += values[0] ? values[0] : "";
        return 0;
      },
      &result, nullptr);
  sqlite3_close(db);
  return result;
}

std::string SpotName(int n) {
  std::string name = "s";
  name += std::to_string(n);
  return name;
}

std::set<std::string> ListNames(SocketClient* c) {
  std::vector<proto::SpotInfo> spots;
  EXPECT_TRUE(c->ListSpots(&spots).ok());
  std::set<std::string> names;
  for (const auto& s : spots) names.insert(s.name());
  return names;
}

TEST(KillLoopTest, NoAcknowledgedChangeIsLostAcrossSigkills) {
  const char* env = std::getenv("PANOLOC_KILLS");
  const int kills = env ? std::max(1, std::atoi(env)) : 50;
  std::string tmpl = (fs::temp_directory_path() / "panoloc-kill-XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const std::string dir = tmpl + "/data";
  const std::string db = dir + "/models.db";
  std::vector<std::string> files;  // spot files to import, made once
  for (int i = 0; i < 8; ++i) {
    files.push_back(storage::EncodeSpotFile(storage::testing::RandomSpot("f", i + 1)));
  }
  std::mt19937 rng(12345);
  std::set<std::string> expected;  // the names the store must hold
  int next_name = 0, acknowledged = 0, unacknowledged = 0, survived = 0;

  const std::vector<std::string> args = {"--data-dir",  dir,       "--listen",
                                         "127.0.0.1:0", "--robot", "sim:tiny"};
  std::unique_ptr<DaemonProcess> d;
  std::unique_ptr<SocketClient> c;
  // Starts the daemon and connects; the caller checks the store against `expected`.
  auto start = [&] {
    c.reset();
    d.reset();
    ASSERT_TRUE(
        DaemonProcess::Start(PANOLOCD_PATH, args, 30s, &d, /*quiet=*/true, tmpl + "/panolocd.log")
            .ok());
    client::ConnectOptions o;
    o.host = d->host();
    o.port = d->port();
    ASSERT_TRUE(SocketClient::Connect(o, &c).ok());
  };
  start();
  if (HasFatalFailure()) return;
  ASSERT_EQ(ListNames(c.get()), expected);

  for (int round = 0; round < kills; ++round) {
    // A burst of changes; the daemon is killed after a seeded number of them, while the next
    // one is in flight.
    const int ops_before_kill = static_cast<int>(rng() % 6);
    const auto kill_delay = std::chrono::microseconds(rng() % 3000);
    std::mutex mu;
    std::condition_variable cv;
    bool fire = false;
    auto fire_now = [&] {
      std::lock_guard<std::mutex> lock(mu);
      fire = true;
      cv.notify_all();
    };
    std::thread killer([&] {
      std::unique_lock<std::mutex> lock(mu);
      cv.wait(lock, [&] { return fire; });
      lock.unlock();
      std::this_thread::sleep_for(kill_delay);  // where in the change the kill lands
      d->Kill();
    });
    for (int op = 0;; ++op) {
      if (op == ops_before_kill) fire_now();
      // The change to make and its effect on `expected`.
      std::set<std::string> after = expected;
      client::Status s;
      const int kind = expected.size() < 3 ? 0 : static_cast<int>(rng() % 3);
      if (kind == 0) {
        const std::string name = SpotName(next_name++);
        proto::SpotInfo info;
        s = c->ImportSpot(files[rng() % files.size()], name, &info);
        after.insert(name);
      } else {
        auto it = expected.begin();
        std::advance(it, rng() % expected.size());
        const std::string name = *it;
        after.erase(name);
        if (kind == 1) {
          const std::string new_name = SpotName(next_name++);
          s = c->RenameSpot(name, new_name);
          after.insert(new_name);
        } else {
          s = c->ForgetSpot(name);
        }
      }
      if (s.ok()) {
        expected = after;
        ++acknowledged;
        continue;
      }
      // Killed: the change in flight may have been committed or not, but not half.
      ++unacknowledged;
      fire_now();
      killer.join();
      start();
      if (HasFatalFailure()) return;
      ++survived;
      const std::set<std::string> actual = ListNames(c.get());
      EXPECT_TRUE(actual == expected || actual == after) << "after kill " << round;
      expected = actual;
      if (round % 10 == 9) {
        EXPECT_EQ(IntegrityCheck(db), "ok") << "after kill " << round;
      }
      break;
    }
  }
  c.reset();
  EXPECT_EQ(d->Stop(), 0);
  EXPECT_EQ(IntegrityCheck(db), "ok");
  std::cout << "[ measure  ] " << kills << " SIGKILLs, " << survived << " restarts checked, "
            << acknowledged << " acknowledged changes kept, " << unacknowledged
            << " changes in flight at a kill\n";
  std::error_code ec;
  fs::remove_all(tmpl, ec);
}

}  // namespace
}  // namespace panoloc
