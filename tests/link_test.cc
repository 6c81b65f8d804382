// The robot link end to end: the real panolocd with `--robot link:...` and the fake robot in a
// separate process (panoloc-simbot), driven by the real client and CLI. The demo over the link,
// a robot killed mid-goal, a stalled camera, a malformed frame, a refused hello. Waits are on
// replies, events and the simbot's output lines with timeouts, never sleeps.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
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
using tests::MakeTempDir;
using tests::NumberAfter;
using tests::ReadFile;
using tests::RunCommand;
using tests::RunResult;
namespace fs = std::filesystem;

// As tests/daemon_test.cc's fast configuration: a whole learn in about a second of wall time.
constexpr const char* kFastConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 }
go_to { timeout_s: 60 progress_window_s: 20 }
)";

// panoloc-simbot as a child process; its stderr (status lines) comes through a pipe that the
// test reads with a timeout, its stdout (--log-commands) goes to a file.
class Simbot {
 public:
  Simbot(const std::vector<std::string>& args, const std::string& stdout_path) {
    int fds[2];
    EXPECT_EQ(::pipe(fds), 0);
    std::vector<std::string> all = {SIMBOT_PATH};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    EXPECT_EQ(posix_spawn(&pid_, SIMBOT_PATH, &actions, nullptr, argv.data(), environ), 0);
    posix_spawn_file_actions_destroy(&actions);
    ::close(fds[1]);
    err_ = fds[0];
  }
  ~Simbot() {
    Kill();
    if (err_ >= 0) ::close(err_);
  }
  // Reads stderr until a line contains `text` (true) or `timeout` passes / the pipe closes.
  bool WaitForLine(const std::string& text, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (true) {
      for (size_t nl; (nl = buffer_.find('\n')) != std::string::npos;) {
        const std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        lines_ += line + "\n";
        if (line.find(text) != std::string::npos) return true;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return false;
      pollfd p{err_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) return false;
      char buf[1024];
      const ssize_t n = ::read(err_, buf, sizeof(buf));
      if (n <= 0) return false;
      buffer_.append(buf, static_cast<size_t>(n));
    }
  }
  const std::string& lines() const { return lines_; }
  void Kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    Wait();
  }
  int Wait() {
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  pid_t pid_ = -1;
  int err_ = -1;
  std::string buffer_;
  std::string lines_;
};

class LinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-link-test-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    config_ = dir_ + "/fast.conf";
    std::ofstream(config_) << kFastConfig;
  }
  void TearDown() override {
    client_.reset();
    daemon_.reset();
    std::error_code ec;
    if (!HasFailure()) fs::remove_all(dir_, ec);
  }

  // Starts panolocd with the robot link on a port it picks, connects the client, and returns
  // the link's port as the status reports it.
  std::string StartDaemon(const std::string& link_options = "",
                          const std::string& link_host = "127.0.0.1") {
    const std::vector<std::string> args = {"--data-dir", dir_,
                                           "--listen",   "127.0.0.1:0",
                                           "--robot",    "link:" + link_host + ":0" + link_options,
                                           "--config",   config_};
    auto s = DaemonProcess::Start(PANOLOCD_PATH, args, 30s, &daemon_, /*quiet=*/true,
                                  dir_ + "/panolocd.log");
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (!s.ok()) return {};
    client::ConnectOptions o;
    o.host = daemon_->host();
    o.port = daemon_->port();
    o.client_name = "link_test";
    s = SocketClient::Connect(o, &client_);
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (!s.ok()) return {};
    client_->set_default_timeout(60s);
    proto::GetStatusReply status;
    EXPECT_TRUE(client_->GetStatus(&status).ok());
    const std::string& robot = status.robot();
    EXPECT_NE(robot.find("(waiting for a robot)"), std::string::npos) << robot;
    const auto space = robot.find(' ');
    const auto colon = robot.rfind(':', space);
    return "127.0.0.1:" + robot.substr(colon + 1, space - colon - 1);
  }

  std::unique_ptr<Simbot> StartSimbot(const std::string& link, std::vector<std::string> extra,
                                      const std::string& stdout_name) {
    std::vector<std::string> args = {"tiny", "--connect", link};
    args.insert(args.end(), extra.begin(), extra.end());
    auto bot = std::make_unique<Simbot>(args, dir_ + "/" + stdout_name);
    EXPECT_TRUE(bot->WaitForLine("connected to", 30s)) << bot->lines();
    return bot;
  }

  // `id` is read after `started` was evaluated (the goal id it filled in).
  proto::GoalInfo RunGoal(client::Status started, const uint64_t& id) {
    proto::GoalInfo info;
    EXPECT_TRUE(started.ok()) << started.ToString();
    if (!started.ok()) return info;
    auto s = client_->WaitGoal(id, 180s, nullptr, &info);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return info;
  }

  std::string dir_;
  std::string config_;
  std::unique_ptr<DaemonProcess> daemon_;
  std::unique_ptr<SocketClient> client_;
};

// A link beyond loopback (0.0.0.0, reached through 127.0.0.1 with the pin) speaks TLS: the
// robot pins the daemon's certificate and refuses another.
TEST_F(LinkTest, LinkBeyondLoopbackSpeaksTlsWithThePinnedCertificate) {
  const std::string link = StartDaemon("", "0.0.0.0");
  ASSERT_FALSE(link.empty());
  std::string token = ReadFile(dir_ + "/token");
  token = token.substr(0, token.find('\n'));
  std::string error;
  const std::string fingerprint = client::FingerprintOfPem(ReadFile(dir_ + "/tls.crt"), &error);
  ASSERT_EQ(fingerprint.size(), 64u) << error;

  const std::string wrong(64, 'd');
  Simbot refused({"tiny", "--connect", link, "--token", token, "--fingerprint", wrong, "--once"},
                 dir_ + "/refused.txt");
  EXPECT_TRUE(
      refused.WaitForLine("has SHA-256 fingerprint " + fingerprint + ", expected " + wrong, 30s))
      << refused.lines();
  EXPECT_EQ(refused.Wait(), 2);

  auto bot = StartSimbot(link, {"--token", token, "--fingerprint", fingerprint}, "bot.txt");
  uint64_t id = 0;
  const proto::GoalInfo info = RunGoal(client_->StartCalibrate(&id), id);
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  proto::GetStatusReply status;
  ASSERT_TRUE(client_->GetStatus(&status).ok());
  EXPECT_NE(status.robot().find("robot 'simbot'"), std::string::npos) << status.robot();
}

// The README demo with the fake robot in its own process: calibrate, learn four spots, memorise
// a target, kidnap, walk back, all over the link. (Its final distance equals the in-process
// run's on a quiet machine; under load a command can land one frame later over the link, so
// the outcome is not compared here.)
TEST_F(LinkTest, DemoRunsOverTheLink) {
  const std::string demo = std::string(PANOLOC_PATH) +
                           " --timeout 120 demo --world tiny --daemon " + PANOLOCD_PATH +
                           " --config " + config_;
  const RunResult link = RunCommand(demo + " --robot-link");
  EXPECT_NE(link.output.find("on the robot link at 127.0.0.1:"), std::string::npos) << link.output;
  EXPECT_NE(link.output.find("(robot 'simbot' from 127.0.0.1:"), std::string::npos) << link.output;
  EXPECT_NE(link.output.find("calibrate: succeeded"), std::string::npos) << link.output;
  for (const char* spot : {"east", "north", "west", "south"}) {
    EXPECT_NE(link.output.find(std::string("learn-spot ") + spot + ": succeeded"),
              std::string::npos)
        << link.output;
  }
  EXPECT_NE(link.output.find("goto centre: succeeded"), std::string::npos) << link.output;
  const bool success = link.output.find("demo: verdict: SUCCESS") != std::string::npos;
  EXPECT_EQ(link.exit_code, success ? 0 : 4) << link.output;
  const double d_link = NumberAfter(link.output, "true distance from the target: ");
  const double kidnapped = NumberAfter(link.output, "(kidnapped ");
  ASSERT_FALSE(std::isnan(d_link)) << link.output;
  EXPECT_LT(d_link, 0.75 * kidnapped) << link.output;
}

// Killing the robot process mid-goal: the goal aborts with a fault naming the lost link, the
// stored spots are untouched, the robot that comes back is first told to keep its body
// stopped, and after ClearFault a learn runs to success with the restarted robot.
TEST_F(LinkTest, RobotKilledMidGoalFaultsStopsTheBodyAndRecovers) {
  const std::string link = StartDaemon(",timeout_s=30");
  ASSERT_FALSE(link.empty());
  auto bot = StartSimbot(link, {"--log-commands"}, "simbot1.out");
  uint64_t id = 0;
  EXPECT_EQ(RunGoal(client_->StartCalibrate(&id), id).state(), proto::GoalInfo::SUCCEEDED);
  proto::SimPose start;
  ASSERT_TRUE(client_->SimTruePose(&start).ok());
  for (auto [name, x] : {std::pair{"a", 0.0}, std::pair{"b", 0.4}}) {
    ASSERT_TRUE(client_->SimTeleport(start.x_m() + x, start.y_m(), start.heading_deg()).ok());
    const proto::GoalInfo info =
        RunGoal(client_->StartLearnSpot(name, std::make_pair(x, 0.0), &id), id);
    ASSERT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  }
  // Now at b: walk to a, and kill the robot once it walks.
  ASSERT_TRUE(client_->StartGoto("a", &id).ok());
  bool killed = false;
  proto::GoalInfo info;
  ASSERT_TRUE(client_
                  ->WaitGoal(
                      id, 180s,
                      [&](const proto::GoalProgress& p) {
                        if (!killed && p.phase() == "walking") {
                          bot->Kill();
                          killed = true;
                        }
                      },
                      &info)
                  .ok());
  ASSERT_TRUE(killed) << "the goal ended before it walked: " << info.reason();
  EXPECT_EQ(info.state(), proto::GoalInfo::ABORTED);
  EXPECT_NE(info.reason().find("robot link lost"), std::string::npos) << info.reason();
  proto::GetStatusReply status;
  ASSERT_TRUE(client_->GetStatus(&status).ok());
  EXPECT_EQ(status.state(), proto::ENGINE_STATE_FAULT);
  EXPECT_NE(status.state_reason().find("robot link lost"), std::string::npos)
      << status.state_reason();
  EXPECT_EQ(status.num_spots(), 2u);
  EXPECT_NE(status.robot().find("(waiting for a robot)"), std::string::npos) << status.robot();
  EXPECT_NE(ReadFile(dir_ + "/panolocd.log").find("robot link lost"), std::string::npos);

  // The robot restarts where it stood.
  proto::SimPose where;
  ASSERT_TRUE(client_->SimTruePose(&where).ok());
  auto again = StartSimbot(link,
                           {"--log-commands", "--start", std::to_string(where.x_m()),
                            std::to_string(where.y_m()), std::to_string(where.heading_deg())},
                           "simbot2.out");
  ASSERT_TRUE(client_->ClearFault().ok());
  // The daemon works with the robot that came back: a new spot learned where it stands.
  info = RunGoal(client_->StartLearnSpot("c", std::nullopt, &id), id);
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  ASSERT_TRUE(client_->GetStatus(&status).ok());
  EXPECT_EQ(status.num_spots(), 3u);
  EXPECT_NE(status.robot().find("(robot 'simbot' from 127.0.0.1:"), std::string::npos);
  again.reset();
  // The first body command the restarted robot heard: stop.
  const std::string commands = ReadFile(dir_ + "/simbot2.out");
  const auto body = commands.find("body ");
  ASSERT_NE(body, std::string::npos) << commands;
  EXPECT_EQ(commands.substr(body, commands.find('\n', body) - body), "body 0 0") << commands;
}

// A camera that stops sending is a fault naming the stall; a frame whose pixels do not match
// its format is one naming the frame, and the robot is told why it was dropped. The daemon
// stays up and takes the next robot.
TEST_F(LinkTest, StalledCameraAndMalformedFrameAreFaultsWithTheReason) {
  const std::string link = StartDaemon(",timeout_s=1");
  ASSERT_FALSE(link.empty());
  {
    auto bot = StartSimbot(link, {"--stall-after", "3"}, "stall.out");
    uint64_t id = 0;
    const proto::GoalInfo info = RunGoal(client_->StartCalibrate(&id), id);
    EXPECT_EQ(info.state(), proto::GoalInfo::ABORTED);
    EXPECT_NE(info.reason().find("camera stalled: no frame from robot 'simbot' within 1 s"),
              std::string::npos)
        << info.reason();
  }
  auto bot = StartSimbot(link, {"--bad-frame-after", "2"}, "bad.out");
  ASSERT_TRUE(client_->ClearFault().ok());
  uint64_t id = 0;
  const proto::GoalInfo info = RunGoal(client_->StartCalibrate(&id), id);
  EXPECT_EQ(info.state(), proto::GoalInfo::ABORTED);
  EXPECT_NE(info.reason().find("malformed frame 3 from robot 'simbot': YCbCr 4:4:4 frame of "
                               "416x320 has 100 bytes, expected 399360"),
            std::string::npos)
      << info.reason();
  EXPECT_TRUE(bot->WaitForLine("refused: malformed frame 3", 30s)) << bot->lines();
  EXPECT_EQ(bot->Wait(), 2);
  proto::GetStatusReply status;
  ASSERT_TRUE(client_->GetStatus(&status).ok());
  EXPECT_EQ(status.state(), proto::ENGINE_STATE_FAULT);
}

// A robot that streams JPEG at its own rate, like a camera: the daemon takes the newest frame
// each time and calibrates on them.
TEST_F(LinkTest, StreamingJpegRobotCalibrates) {
  const std::string link = StartDaemon();
  ASSERT_FALSE(link.empty());
  auto bot = StartSimbot(link, {"--free-run", "--format", "jpeg"}, "stream.out");
  uint64_t id = 0;
  const proto::GoalInfo info = RunGoal(client_->StartCalibrate(&id), id);
  EXPECT_EQ(info.state(), proto::GoalInfo::SUCCEEDED) << info.reason();
  EXPECT_NE(ReadFile(dir_ + "/panolocd.log").find("(416x320 JPEG, every 0.0333333 s, simulated)"),
            std::string::npos);
}

// A robot whose camera is not the daemon's is refused with the reason and the option to use.
TEST_F(LinkTest, HelloWithAnotherCameraIsRefusedNamingTheOption) {
  const std::string link = StartDaemon(",width=640,height=480,hfov_deg=60");
  ASSERT_FALSE(link.empty());
  Simbot bot({"tiny", "--connect", link}, dir_ + "/refused.out");
  EXPECT_TRUE(bot.WaitForLine("refused: hello refused: the robot's camera is 416x320", 30s))
      << bot.lines();
  EXPECT_NE(bot.lines().find(",width=416,height=320,hfov_deg=56.9)"), std::string::npos)
      << bot.lines();
  EXPECT_EQ(bot.Wait(), 2);
}

// A recording of a short run replays to the same bearings: the daemon localizing with the
// fake robot records into an MCAP file, and a daemon started on the same stored model with
// --robot replay:FILE reports, for every frame time both saw, the same bearing to the spot.
TEST_F(LinkTest, RecordingReplaysToTheSameBearings) {
  // A model: calibrated, one spot learned where the robot starts.
  {
    const std::vector<std::string> args = {"--data-dir", dir_,       "--listen", "127.0.0.1:0",
                                           "--robot",    "sim:tiny", "--config", config_};
    ASSERT_TRUE(
        DaemonProcess::Start(PANOLOCD_PATH, args, 30s, &daemon_, true, dir_ + "/panolocd.log")
            .ok());
    client::ConnectOptions o;
    o.host = daemon_->host();
    o.port = daemon_->port();
    ASSERT_TRUE(SocketClient::Connect(o, &client_).ok());
    client_->set_default_timeout(60s);
    uint64_t id = 0;
    ASSERT_EQ(RunGoal(client_->StartCalibrate(&id), id).state(), proto::GoalInfo::SUCCEEDED);
    ASSERT_EQ(RunGoal(client_->StartLearnSpot("a", std::make_pair(0.0, 0.0), &id), id).state(),
              proto::GoalInfo::SUCCEEDED);
    client_.reset();
    EXPECT_EQ(daemon_->Stop(), 0);
  }
  const std::string recording = dir_ + "/run.mcap";
  // Bearings to spot a by frame time, over `frames` bearing events.
  auto bearings = [&](const fs::path& data, std::vector<std::string> robot_args, size_t frames) {
    // The stored model (models.db and its companions, the token), not the logs.
    for (const auto& e : fs::directory_iterator(dir_)) {
      const std::string ext = e.path().extension().string();
      if (e.is_regular_file() && ext != ".log" && ext != ".mcap" && ext != ".conf") {
        fs::copy(e.path(), data / e.path().filename());
      }
    }
    std::vector<std::string> args = {"--data-dir",  data.string(), "--listen",
                                     "127.0.0.1:0", "--config",    config_};
    args.insert(args.end(), robot_args.begin(), robot_args.end());
    std::map<double, double> out;
    std::unique_ptr<DaemonProcess> d;
    auto s =
        DaemonProcess::Start(PANOLOCD_PATH, args, 30s, &d, true, (data / "panolocd.log").string());
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (!s.ok()) return out;
    client::ConnectOptions o;
    o.host = d->host();
    o.port = d->port();
    std::unique_ptr<SocketClient> c;
    EXPECT_TRUE(SocketClient::Connect(o, &c).ok());
    EXPECT_TRUE(c->Subscribe({proto::SubscribeRequest::BEARING}).ok());
    proto::Event ev;
    while (out.size() < frames &&
           c->WaitForEvent([](const proto::Event& e) { return e.has_bearing(); }, 30s, &ev)) {
      for (const auto& b : ev.bearing().spots()) {
        if (b.spot_name() == "a" && b.matched()) out[ev.time_s()] = b.refined_bearing_deg();
      }
    }
    c.reset();
    d->Stop();
    return out;
  };
  fs::create_directories(dir_ + "/live");
  fs::create_directories(dir_ + "/replay");
  const auto live = bearings(dir_ + "/live", {"--robot", "sim:tiny", "--record", recording}, 60);
  ASSERT_GE(live.size(), 40u);
  ASSERT_GT(fs::file_size(recording), 40u * 416 * 320 * 3);
  const auto replayed = bearings(dir_ + "/replay", {"--robot", "replay:" + recording}, 50);
  size_t same_time = 0;
  for (const auto& [t, bearing] : replayed) {
    const auto it = live.find(t);
    if (it == live.end()) continue;
    ++same_time;
    EXPECT_EQ(bearing, it->second) << "at robot time " << t;
  }
  EXPECT_GE(same_time, 30u);
}

// A file that is not a recording is refused at startup, naming the file.
TEST_F(LinkTest, ReplayOfANonRecordingIsRefused) {
  const std::string bogus = dir_ + "/bogus.mcap";
  std::ofstream(bogus) << "not an mcap file";
  const RunResult r = RunCommand(std::string(PANOLOCD_PATH) + " --data-dir " + dir_ +
                                 " --listen 127.0.0.1:0 --robot replay:" + bogus);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(bogus + " is not an MCAP file (bad magic)"), std::string::npos)
      << r.output;
}

}  // namespace
}  // namespace panoloc
