// The `panoloc` CLI as a script uses it, against the real panolocd with the fake robot in the
// world "tiny": lists as one JSON document, numbers as numbers, --json on the commands that print
// data, one exit code per outcome, wait and clear-fault, messages that name the file, the flag
// and the hint, the daemon instance across a restart, impossible teleports refused, and the demo's
// FAILURE verdict when its layout does not fit the room. Assertions are on exit codes and parsed
// JSON; the few on messages check that the named thing (a file, a flag) is in them.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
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

// As tests/daemon_test.cc: a whole learn takes about a second of wall time in "tiny".
constexpr const char* kFastConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 }
go_to { timeout_s: 60 progress_window_s: 20 }
)";

// Exit codes of the CLI (client/cli.h; its help prints them).
constexpr int kOk = 0, kUsage = 1, kConnection = 2, kRefused = 3, kAborted = 4, kCanceled = 5,
              kTimeout = 6, kRestarted = 7;

struct CliRun {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
  json Json() const {
    try {
      return json::parse(out);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "stdout is not one JSON document (" << e.what() << "):\n"
                    << out << "\nstderr:\n"
                    << err;
      return json();
    }
  }
};

class CliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-cli-test-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = new std::string(tmpl);
    std::ofstream(*dir_ + "/fast.conf") << kFastConfig;
    StartDaemon();
  }
  static void TearDownTestSuite() {
    daemon_.reset();
    std::error_code ec;
    fs::remove_all(*dir_, ec);
    delete dir_;
  }

  static void StartDaemon() {
    daemon_.reset();
    auto s = DaemonProcess::Start(PANOLOCD_PATH,
                                  {"--data-dir", *dir_, "--listen", "127.0.0.1:0", "--robot",
                                   "sim:tiny", "--config", *dir_ + "/fast.conf"},
                                  30s, &daemon_, /*quiet=*/true, *dir_ + "/panolocd.log");
    ASSERT_TRUE(s.ok()) << s.ToString();
  }

  // Runs `panoloc --connect DAEMON ARGS`, stdout and stderr apart.
  static CliRun Cli(const std::string& args, bool connect = true) {
    CliRun r;
    const std::string err_path = *dir_ + "/stderr.txt";
    std::string command = std::string(PANOLOC_PATH);
    if (connect) {
      command += " --connect " + daemon_->host() + ":" + std::to_string(daemon_->port());
    }
    command += " " + args + " 2>" + err_path;
    FILE* p = ::popen(command.c_str(), "r");
    if (!p) return r;
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
    const int status = ::pclose(p);
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::ifstream in(err_path);
    std::ostringstream s;
    s << in.rdbuf();
    r.err = s.str();
    return r;
  }

  static std::string* dir_;
  static std::unique_ptr<DaemonProcess> daemon_;
};

std::string* CliTest::dir_ = nullptr;
std::unique_ptr<DaemonProcess> CliTest::daemon_;

#define EXPECT_EXIT_CODE(run, code) \
  EXPECT_EQ((run).exit_code, code) << "stdout:\n" << (run).out << "\nstderr:\n" << (run).err

// One test walks the story, so that the robot calibrates and learns once.
TEST_F(CliTest, AScriptDrivesTheDaemon) {
  // Empty lists are one JSON document: [].
  CliRun r = Cli("spots --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_EQ(r.Json(), json::array());
  r = Cli("targets --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_EQ(r.Json(), json::array());

  // status --json: numbers as numbers, uint64 included.
  r = Cli("status --json");
  EXPECT_EXIT_CODE(r, kOk);
  json status = r.Json();
  EXPECT_TRUE(status["frames"].is_number_unsigned()) << status.dump();
  EXPECT_EQ(status["state"], "ENGINE_STATE_IDLE");
  // The pose carries the frame's heading measurement with its sigma and flags.
  EXPECT_EQ(status["pose"]["bearing_method"], "rigid") << status.dump();
  EXPECT_TRUE(status["pose"]["measured_heading_sigma_deg"].is_number()) << status.dump();
  EXPECT_EQ(status["pose"]["measured_heading_ambiguous"], false) << status.dump();

  // A goal with --json: the result as one document.
  r = Cli("calibrate --json");
  EXPECT_EXIT_CODE(r, kOk);
  json result = r.Json();
  EXPECT_EQ(result["state"], "SUCCEEDED");
  EXPECT_TRUE(result["goal_id"].is_number_unsigned());
  EXPECT_TRUE(result["calibrate"]["samples"].is_number());

  // learn-spot --no-wait --json: the goal id and the daemon run; wait GOAL_ID then waits.
  r = Cli("learn-spot a --at 0 0 --no-wait --json");
  EXPECT_EXIT_CODE(r, kOk);
  const json started = r.Json();
  ASSERT_TRUE(started["goal_id"].is_number_unsigned()) << r.out;
  const uint64_t learn_id = started["goal_id"];
  const std::string instance = started["daemon_instance_id"];
  EXPECT_EQ(instance.size(), 16u);
  r = Cli("wait " + std::to_string(learn_id) + " --json --instance " + instance);
  EXPECT_EXIT_CODE(r, kOk);
  result = r.Json();
  EXPECT_EQ(result["state"], "SUCCEEDED");
  EXPECT_EQ(result["spot"]["name"], "a");
  EXPECT_TRUE(result["spot"]["created_time_us"].is_number_integer());
  // wait on a finished goal answers at once, result too.
  EXPECT_EXIT_CODE(Cli("wait " + std::to_string(learn_id)), kOk);
  r = Cli("result " + std::to_string(learn_id) + " --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_EQ(r.Json()["state"], "SUCCEEDED");

  r = Cli("spots --json");
  EXPECT_EXIT_CODE(r, kOk);
  json spots = r.Json();
  ASSERT_TRUE(spots.is_array());
  ASSERT_EQ(spots.size(), 1u);
  EXPECT_EQ(spots[0]["name"], "a");
  EXPECT_TRUE(spots[0]["x_m"].is_number());

  // sim pose --json; a teleport outside the room is refused and says so.
  r = Cli("sim pose --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_NEAR(r.Json()["x_m"].get<double>(), 1.0, 1e-6);
  r = Cli("sim teleport 50 50 0");
  EXPECT_EXIT_CODE(r, kRefused);
  EXPECT_NE(r.err.find("outside the room"), std::string::npos) << r.err;
  r = Cli("sim pose --json");
  EXPECT_NEAR(r.Json()["x_m"].get<double>(), 1.0, 1e-6) << "the refused teleport moved the robot";
  r = Cli("sim teleport 1.2 1.0 0 --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_NEAR(r.Json()["x_m"].get<double>(), 1.2, 1e-9);

  // A target; memorising it again without --overwrite names the flag; forget NAME of a target
  // hints at --target.
  r = Cli("memorize-target t --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_EQ(r.Json()["name"], "t");
  r = Cli("memorize-target t");
  EXPECT_EXIT_CODE(r, kRefused);
  EXPECT_NE(r.err.find("--overwrite"), std::string::npos) << r.err;
  r = Cli("targets --json");
  ASSERT_EQ(r.Json().size(), 1u);
  r = Cli("forget t");
  EXPECT_EXIT_CODE(r, kRefused);
  EXPECT_NE(r.err.find("forget t --target"), std::string::npos) << r.err;
  r = Cli("forget a --target");
  EXPECT_EXIT_CODE(r, kRefused);
  EXPECT_NE(r.err.find("leave out --target"), std::string::npos) << r.err;

  // Canceled: exit 5 from the wait and from result.
  EXPECT_EXIT_CODE(Cli("sim teleport 1.0 1.0 0"), kOk);
  r = Cli("goto t --no-wait");
  EXPECT_EXIT_CODE(r, kOk);
  const std::string goto_id = r.out.substr(0, r.out.find('\n'));
  EXPECT_EXIT_CODE(Cli("cancel " + goto_id), kOk);
  r = Cli("wait " + goto_id + " --json");
  const std::string state = r.Json()["state"];
  EXPECT_EQ(r.exit_code, state == "CANCELED" ? kCanceled : kOk) << r.out << r.err;
  EXPECT_EXIT_CODE(Cli("result " + goto_id), r.exit_code);

  // Timed out: --timeout runs out while the goal runs on (exit 6); then it is canceled.
  r = Cli("--timeout 0.001 goto t");
  EXPECT_EXIT_CODE(r, kTimeout);
  r = Cli("status --json");
  const uint64_t running = r.Json()["active_goal_id"];
  if (running != 0) {
    Cli("cancel " + std::to_string(running));
    EXPECT_NE(Cli("wait " + std::to_string(running)).exit_code, kTimeout);
  }

  // Aborted: carried and turned by 90 degrees without the odometry seeing it, a learn is
  // refused with nothing stored (exit 4).
  const double heading = Cli("sim pose --json").Json()["heading_deg"];
  EXPECT_EXIT_CODE(Cli("sim teleport 1.3 1.3 " + std::to_string(heading + 90.0)), kOk);
  r = Cli("learn-spot b --at 0.3 0.3 --json");
  EXPECT_EXIT_CODE(r, kAborted);
  EXPECT_EQ(r.Json()["state"], "ABORTED");
  EXPECT_EQ(Cli("spots --json").Json().size(), 1u);

  // Export and import: the file is named in messages, with errno's words.
  const std::string file = *dir_ + "/a.spot";
  r = Cli("export a " + file + " --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_GT(r.Json()["bytes"].get<uint64_t>(), 1000u);
  r = Cli("import " + file);
  EXPECT_EXIT_CODE(r, kRefused);  // the name exists
  EXPECT_NE(r.err.find(file), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--name"), std::string::npos) << r.err;
  r = Cli("import " + file + " --name a2 --json");
  EXPECT_EXIT_CODE(r, kOk);
  EXPECT_EQ(r.Json()["name"], "a2");
  r = Cli("import /nonexistent/spot.file");
  EXPECT_EXIT_CODE(r, kUsage);
  EXPECT_NE(r.err.find("/nonexistent/spot.file"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("No such file or directory"), std::string::npos) << r.err;
  r = Cli("export a /nonexistent/dir/a.spot");
  EXPECT_EXIT_CODE(r, kUsage);
  EXPECT_NE(r.err.find("/nonexistent/dir/a.spot"), std::string::npos) << r.err;

  // clear-fault when there is no fault: refused.
  EXPECT_EXIT_CODE(Cli("clear-fault"), kRefused);
  // No such goal.
  EXPECT_EXIT_CODE(Cli("result 98765"), kRefused);

  // The daemon restarts: goal ids start again, and --instance tells.
  StartDaemon();
  r = Cli("result " + std::to_string(learn_id) + " --instance " + instance);
  EXPECT_EXIT_CODE(r, kRestarted);
  r = Cli("wait " + std::to_string(learn_id) + " --instance " + instance);
  EXPECT_EXIT_CODE(r, kRestarted);
  r = Cli("result 98765");
  EXPECT_EXIT_CODE(r, kRefused);
  EXPECT_NE(r.err.find("started"), std::string::npos) << r.err;
  EXPECT_EQ(Cli("spots --json").Json().size(), 2u);  // a and a2 are stored
}

TEST_F(CliTest, ExitCodesWithoutADaemon) {
  EXPECT_EXIT_CODE(Cli("--connect 127.0.0.1:1 status", false), kConnection);
  EXPECT_EXIT_CODE(Cli("bogus", false), kUsage);
  EXPECT_EXIT_CODE(Cli("wait", false), kUsage);
  // A file too large to be a spot file is refused before connecting, naming it, however large
  // (a device without end included).
  CliRun r = Cli("--connect 127.0.0.1:1 import /dev/zero", false);
  EXPECT_EXIT_CODE(r, kUsage);
  EXPECT_NE(r.err.find("/dev/zero is larger than 1048576 bytes"), std::string::npos) << r.err;
  r = Cli("--connect 127.0.0.1:1 import " + *dir_, false);
  EXPECT_EXIT_CODE(r, kUsage);
  EXPECT_NE(r.err.find("it is a directory"), std::string::npos) << r.err;
  r = Cli("--fingerprint 12:34 status", false);
  EXPECT_EXIT_CODE(r, kUsage);
  EXPECT_NE(r.err.find("--fingerprint"), std::string::npos) << r.err;
  const CliRun help = Cli("--help", false);
  EXPECT_EXIT_CODE(help, kOk);
  // The help names every exit code.
  for (const char* code : {"  3  ", "  4  ", "  5  ", "  6  ", "  7  "}) {
    EXPECT_NE(help.out.find(code), std::string::npos) << help.out;
  }
}

// Monte Carlo localization's particles in `watch`: a daemon of its own with position method
// "mcl" learns two spots, then `watch --topics particles --json --count 3` prints three
// ParticlesEvents as JSON (numbers as numbers) and the human form one summary line each. The
// global --timeout bounds the wait for them (exit 6 when they do not come).
constexpr const char* kMclConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "mcl" memorize_frames: 30 }
)";

TEST_F(CliTest, WatchPrintsTheParticles) {
  const std::string dir = *dir_ + "/mcl";
  fs::create_directories(dir);
  std::ofstream(dir + "/mcl.conf") << kMclConfig;
  std::unique_ptr<DaemonProcess> mcl;
  auto s = DaemonProcess::Start(PANOLOCD_PATH,
                                {"--data-dir", dir, "--listen", "127.0.0.1:0", "--robot",
                                 "sim:tiny", "--config", dir + "/mcl.conf"},
                                30s, &mcl, /*quiet=*/true, dir + "/panolocd.log");
  ASSERT_TRUE(s.ok()) << s.ToString();
  const std::string connect = "--connect " + mcl->host() + ":" + std::to_string(mcl->port());
  auto cli = [&](const std::string& args) { return Cli(connect + " " + args, false); };

  // No spots, no particles: --timeout ends the wait for them (exit 6).
  CliRun r = cli("--timeout 1 watch --topics particles --count 1");
  EXPECT_EXIT_CODE(r, kTimeout);
  EXPECT_NE(r.err.find("0 of 1 events"), std::string::npos) << r.err;

  ASSERT_EQ(cli("calibrate").exit_code, kOk);
  EXPECT_EXIT_CODE(cli("sim teleport 0.7 1.0 0"), kOk);
  EXPECT_EXIT_CODE(cli("learn-spot west --at -0.3 0"), kOk);
  EXPECT_EXIT_CODE(cli("sim teleport 1.3 1.0 0"), kOk);
  EXPECT_EXIT_CODE(cli("learn-spot east --at 0.3 0"), kOk);
  r = cli("status --json");
  EXPECT_EQ(r.Json()["position_method"], "mcl");

  r = cli("--timeout 120 watch --topics particles --json --count 3");
  ASSERT_EQ(r.exit_code, kOk) << r.err;
  std::istringstream lines(r.out);
  int events = 0;
  for (std::string line; std::getline(lines, line);) {
    const json e = json::parse(line);
    ++events;
    EXPECT_TRUE(e["sequence"].is_number_unsigned()) << line;
    EXPECT_TRUE(e["time_s"].is_number()) << line;
    ASSERT_TRUE(e.contains("particles")) << line;
    const json& p = e["particles"];
    ASSERT_TRUE(p["total"].is_number_unsigned()) << line;
    ASSERT_TRUE(p["particles"].is_array()) << line;
    const size_t n = p["particles"].size();
    EXPECT_GT(n, 0u);
    EXPECT_LE(n, 200u);
    EXPECT_LE(n, p["total"].get<size_t>());
    double weights = 0.0;
    for (const json& q : p["particles"]) {
      ASSERT_TRUE(q["x_m"].is_number() && q["y_m"].is_number() && q["heading_deg"].is_number() &&
                  q["weight"].is_number())
          << q.dump();
      EXPECT_GE(q["weight"].get<double>(), 0.0);
      EXPECT_LE(std::abs(q["heading_deg"].get<double>()), 180.0);
      weights += q["weight"].get<double>();
    }
    EXPECT_LE(weights, 1.0 + 1e-9);  // a sample of a set whose weights sum to 1
  }
  EXPECT_EQ(events, 3);

  // The human form: one line per event, the sample's size of the whole set's, the weighted mean
  // and the spread.
  r = cli("--timeout 120 watch --topics particles --count 2");
  ASSERT_EQ(r.exit_code, kOk) << r.err;
  std::istringstream human(r.out);
  int summaries = 0;
  for (std::string line; std::getline(human, line); ++summaries) {
    EXPECT_NE(line.find(" particles: "), std::string::npos) << line;
    EXPECT_NE(line.find(" of "), std::string::npos) << line;
    EXPECT_NE(line.find("weighted mean x "), std::string::npos) << line;
    EXPECT_NE(line.find("spread "), std::string::npos) << line;
  }
  EXPECT_EQ(summaries, 2);

  EXPECT_EXIT_CODE(cli("watch --topics bogus"), kUsage);
}

// A layout that does not fit the room: FAILURE with the reason, exit 4.
TEST_F(CliTest, DemoFailsWhenTheLayoutDoesNotFitTheRoom) {
  const CliRun r = Cli("--timeout 120 demo --world tiny --spacing 3 --daemon " +
                           std::string(PANOLOCD_PATH) + " --config " + *dir_ + "/fast.conf",
                       false);
  EXPECT_EXIT_CODE(r, kAborted);
  EXPECT_NE(r.out.find("demo: verdict: FAILURE: the layout does not fit the room"),
            std::string::npos)
      << r.out;
}

}  // namespace
}  // namespace panoloc
