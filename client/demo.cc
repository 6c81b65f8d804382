// `panoloc demo`: the whole story of the paper on the fake robot, end to end through the API.

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <numbers>
#include <optional>
#include <sstream>

#include "client/cli.h"
#include "client/daemon_process.h"

namespace panoloc::cli {

const char* const kDemoUsage =
    "Usage: panoloc demo [--connect HOST:PORT] [--world NAME] [--config FILE] [--daemon PATH]\n"
    "                    [--data-dir DIR] [--spacing M] [--kidnap DX DY DHEADING_DEG] [--keep]\n"
    "\n"
    "Runs the paper's experiment on the fake robot: starts panolocd (found next to panoloc)\n"
    "with the fake robot in a built-in world and a fresh data directory, or connects to a\n"
    "running daemon (--connect); calibrates; learns four spots SPACING metres (default 1, 0.5\n"
    "in the world 'tiny') from the start position along the axes; memorises a target at the\n"
    "start position; kidnaps the robot (teleport by DX DY metres and DHEADING degrees, default\n"
    "0.6*SPACING -0.4*SPACING 120); walks back to the target and prints how far from it the\n"
    "robot stopped, as the fake robot's true pose tells. The daemon it starts runs in\n"
    "lockstep (panolocd --lockstep): the same world, configuration and seed give the same\n"
    "demo on any machine load.\n"
    "\n"
    "The verdict is FAILURE (exit 4) when the walk back fails or ends more than half the kidnap\n"
    "distance from the target, when the layout does not fit the room (a spot, the centre or\n"
    "the kidnap pose outside the room or in furniture: try a smaller --spacing), or when a spot\n"
    "is learned with a self confidence below 0.05 (its model does not recognise its own place).\n"
    "\n"
    "Options:\n"
    "  --world NAME     built-in world for the daemon it starts (default living_room)\n"
    "  --config FILE    panolocd configuration file passed to the daemon it starts\n"
    "  --daemon PATH    the panolocd binary (default: next to panoloc)\n"
    "  --data-dir DIR   data directory for the daemon it starts (default: a new temporary one,\n"
    "                   removed afterwards unless --keep)\n"
    "  --keep           keep the temporary data directory (it holds panolocd.log)\n"
    "  --robot-link     run the fake robot as a separate process (panoloc-simbot, next to\n"
    "                   panolocd) that the daemon reaches over the robot link\n";

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Point {
  double x, y;
};

// The fake robot in its own process (--robot-link): started after the daemon, stopped first.
class SimbotProcess {
 public:
  ~SimbotProcess() { Stop(); }
  bool Start(const std::string& binary, const std::vector<std::string>& args,
             const std::string& log) {
    std::vector<std::string> all = {binary};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> c_args;
    for (auto& a : all) c_args.push_back(a.data());
    c_args.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    const int rc = posix_spawn(&pid_, binary.c_str(), &actions, nullptr, c_args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) pid_ = -1;
    return rc == 0;
  }
  void Stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
};

// Below this self confidence a spot's model does not recognise its own place (in a room the
// demo's spots have 0.3 to 0.5).
constexpr double kMinSelfConfidence = 0.05;

}  // namespace

int RunDemo(const std::vector<std::string>& argv, const GlobalOptions& g) {
  std::string host = g.host, world = "living_room", config, daemon_path, data_dir;
  uint16_t port = g.port;
  bool connect = false, keep = false, robot_link = false;
  std::optional<double> spacing;
  std::optional<std::array<double, 3>> kidnap;
  try {
    Args a(argv, {{"connect", 1},
                  {"world", 1},
                  {"config", 1},
                  {"daemon", 1},
                  {"data-dir", 1},
                  {"spacing", 1},
                  {"kidnap", 3},
                  {"keep", 0},
                  {"robot-link", 0}});
    a.ExpectPositional(0, 0);
    if (a.has("connect")) {
      ParseEndpoint(a.values("connect")[0], &host, &port);
      connect = true;
    }
    if (a.has("world")) world = a.values("world")[0];
    if (a.has("config")) config = a.values("config")[0];
    if (a.has("daemon")) daemon_path = a.values("daemon")[0];
    if (a.has("data-dir")) data_dir = a.values("data-dir")[0];
    if (a.has("spacing")) spacing = ParseDouble(a.values("spacing")[0], "--spacing");
    if (a.has("kidnap")) {
      const auto& k = a.values("kidnap");
      kidnap = {ParseDouble(k[0], "DX"), ParseDouble(k[1], "DY"),
                ParseDouble(k[2], "DHEADING_DEG")};
    }
    keep = a.has("keep");
    robot_link = a.has("robot-link");
    if (robot_link && connect) throw UsageError{"--robot-link starts its own daemon: no --connect"};
    if (spacing && !(*spacing > 0)) throw UsageError{"--spacing must be > 0"};
  } catch (const UsageError& e) {
    std::cerr << "panoloc demo: " << e.message << "\n" << kDemoUsage;
    return kExitUsage;
  }
  if (!spacing) spacing = world == "tiny" ? 0.5 : 1.0;
  if (!kidnap) kidnap = std::array<double, 3>{0.6 * *spacing, -0.4 * *spacing, 120.0};

  auto& out = std::cout;
  out << std::fixed << std::setprecision(2);
  std::unique_ptr<client::DaemonProcess> daemon;
  bool made_temp = false;
  if (!connect) {
    if (data_dir.empty()) {
      char tmpl[] = "/tmp/panoloc-demo-XXXXXX";
      if (!::mkdtemp(tmpl)) {
        std::cerr << "panoloc demo: cannot create a temporary directory\n";
        return kExitConnection;
      }
      data_dir = tmpl;
      made_temp = true;
    } else {
      // The daemon's log goes into the data directory, which must exist before it starts (the
      // daemon would create it, but only after its stderr was opened).
      std::error_code ec;
      std::filesystem::create_directories(data_dir, ec);
      if (ec) {
        std::cerr << "panoloc demo: cannot create the data directory " << data_dir << ": "
                  << ec.message() << "\n";
        return kExitConnection;
      }
    }
    if (daemon_path.empty()) daemon_path = client::FindDaemonBinary();
    std::vector<std::string> args = {"--data-dir",  data_dir,  "--listen",
                                     "127.0.0.1:0", "--robot", "sim:" + world};
    // Over the link the daemon picks a free port for the robot, and reports it in the status.
    if (robot_link) args.back() = "link:127.0.0.1:0";
    if (!config.empty()) args.insert(args.end(), {"--config", config});
    args.push_back("--no-announce");  // the demo's own daemon is not for the network
    // The fake robot in process advances only while a goal runs: the same world, config and
    // seed give the same demo however loaded the machine is.
    if (!robot_link) args.push_back("--lockstep");
    out << "demo: starting " << daemon_path << " (world '" << world << "', data " << data_dir << ")"
        << std::endl;
    const std::string log = data_dir + "/panolocd.log";
    client::Status s = client::DaemonProcess::Start(daemon_path, args, std::chrono::seconds(30),
                                                    &daemon, /*quiet=*/true, log);
    if (!s.ok()) {
      std::cerr << "panoloc demo: " << s.ToString() << " (log: " << log << ")\n";
      return kExitConnection;
    }
    host = daemon->host();
    port = daemon->port();
    out << "demo: panolocd listens on " << host << ":" << port << std::endl;
  }
  SimbotProcess simbot;
  auto cleanup = [&](int code) {
    simbot.Stop();
    if (daemon) daemon->Stop();
    if (made_temp && !keep) {
      std::error_code ec;
      std::filesystem::remove_all(data_dir, ec);
    } else if (made_temp) {
      out << "demo: kept " << data_dir << std::endl;
    }
    return code;
  };

  auto c = ConnectOrReport(g, host, port, g.token);
  if (!c) return cleanup(kExitConnection);
  c->set_default_timeout(std::chrono::seconds(60));
  if (robot_link) {
    proto::GetStatusReply status;
    if (auto s = c->GetStatus(&status); !s.ok()) return cleanup(Refused("demo: status", s));
    // "link:127.0.0.1:PORT (waiting for a robot)"
    const std::string& robot = status.robot();
    const auto colon = robot.rfind(':', robot.find(' '));
    const std::string link_port = robot.substr(colon + 1, robot.find(' ') - colon - 1);
    const std::string simbot_path =
        (std::filesystem::path(daemon_path).parent_path() / "panoloc-simbot").string();
    const std::string log = data_dir + "/simbot.log";
    out << "demo: starting " << simbot_path << " (world '" << world
        << "') on the robot link at 127.0.0.1:" << link_port << std::endl;
    if (!simbot.Start(simbot_path, {world, "--connect", "127.0.0.1:" + link_port}, log)) {
      std::cerr << "panoloc demo: cannot start " << simbot_path << "\n";
      return cleanup(kExitConnection);
    }
    // Until the robot's hello the daemon does not know it is a simulator.
    for (int i = 0;; ++i) {
      if (auto s = c->GetStatus(&status); !s.ok()) return cleanup(Refused("demo: status", s));
      if (status.robot().find("(robot '") != std::string::npos) break;
      if (i == 600) {
        std::cerr << "panoloc demo: the fake robot did not connect within 30 s (log: " << log
                  << ")\n";
        return cleanup(kExitConnection);
      }
      ::usleep(50 * 1000);
    }
    out << "demo: robot " << status.robot() << std::endl;
  }

  proto::SimPose start;
  if (auto s = c->SimTruePose(&start); !s.ok()) return cleanup(Refused("demo: sim pose", s));
  const double h0 = start.heading_deg() * kDeg;
  // Map coordinates are those of the robot's start pose (where its odometry began).
  auto to_world = [&](Point p) {
    return Point{start.x_m() + std::cos(h0) * p.x - std::sin(h0) * p.y,
                 start.y_m() + std::sin(h0) * p.x + std::cos(h0) * p.y};
  };
  // Moves the robot to `p` (map coordinates) keeping its heading: as if carried there.
  auto carry_to = [&](Point p) -> client::Status {
    proto::SimPose now;
    if (auto s = c->SimTruePose(&now); !s.ok()) return s;
    const Point w = to_world(p);
    return c->SimTeleport(w.x, w.y, now.heading_deg());
  };
  out << "demo: robot starts at (" << start.x_m() << ", " << start.y_m() << ") heading "
      << FormatDeg(start.heading_deg()) << " in the world; map frame = its start pose" << std::endl;

  proto::GetStatusReply before;
  if (auto s = c->GetStatus(&before); !s.ok()) return cleanup(Refused("demo: status", s));
  const std::string method = before.position_method().empty() ? "?" : before.position_method();
  out << "demo: position method '" << method << "'" << std::endl;
  // The verdict FAILURE without the walk back: the demo cannot be run as laid out.
  auto fail = [&](const std::string& why) {
    out << "demo: verdict: FAILURE: " << why << std::endl;
    return cleanup(kExitAborted);
  };
  // A refused teleport means the layout does not fit the room.
  auto carry_or_fail = [&](const std::string& what, Point p) -> std::optional<int> {
    client::Status s = carry_to(p);
    if (s.ok()) return std::nullopt;
    if (s.code != proto::Status::INVALID_ARGUMENT) return cleanup(Refused("demo: sim teleport", s));
    std::ostringstream why;
    why << std::fixed << std::setprecision(2) << "the layout does not fit the room: " << what
        << " at (" << p.x << ", " << p.y << ") m: " << s.message << " (try a smaller --spacing)";
    return fail(why.str());
  };
  auto phase = [&](int n, const std::string& what) {
    out << "demo: phase " << n << "/6: " << what << std::endl;
  };

  // 1. Calibrate.
  phase(1, "calibrate");
  {
    uint64_t id = 0;
    if (auto s = c->StartCalibrate(&id); !s.ok()) return cleanup(Refused("demo: calibrate", s));
    if (int r = WaitGoalAndReport(c.get(), id, "calibrate", g.timeout_s, out); r != kExitOk) {
      return cleanup(r);
    }
  }
  // 2. Learn four spots along the axes.
  const double d = *spacing;
  const std::vector<std::pair<std::string, Point>> spots = {
      {"east", {d, 0}}, {"north", {0, d}}, {"west", {-d, 0}}, {"south", {0, -d}}};
  phase(2, "learn four spots");
  for (const auto& [name, p] : spots) {
    out << "demo: carrying the robot to spot '" << name << "' at (" << p.x << ", " << p.y << ")"
        << std::endl;
    if (auto r = carry_or_fail("spot '" + name + "'", p)) return *r;
    uint64_t id = 0;
    if (auto s = c->StartLearnSpot(name, std::make_pair(p.x, p.y), &id); !s.ok()) {
      return cleanup(Refused("demo: learn-spot", s));
    }
    proto::GoalInfo learned;
    if (int r = WaitGoalAndReport(c.get(), id, "learn-spot " + name, g.timeout_s, out, &learned);
        r != kExitOk) {
      return cleanup(r);
    }
    if (learned.spot().self_confidence() < kMinSelfConfidence) {
      std::ostringstream why;
      why << "spot '" << name << "' was learned with self confidence " << std::setprecision(3)
          << learned.spot().self_confidence() << " (below " << kMinSelfConfidence
          << "): its model does not recognise its own place";
      return fail(why.str());
    }
  }
  // 3. Memorise the centre.
  phase(3, "memorise the target");
  out << "demo: carrying the robot to the centre (0, 0) and memorising target 'centre'"
      << std::endl;
  if (auto r = carry_or_fail("the centre", {0, 0})) return *r;
  proto::SimPose centre;
  if (auto s = c->SimTruePose(&centre); !s.ok()) return cleanup(Refused("demo: sim pose", s));
  {
    proto::TargetInfo t;
    if (auto s = c->MemorizeTarget("centre", true, &t); !s.ok()) {
      return cleanup(Refused("demo: memorize-target", s));
    }
    out << "demo: memorised 'centre':";
    for (const auto& sc : t.confidences()) out << " " << sc.spot_name() << " " << sc.confidence();
    out << std::endl;
  }
  // 4. Kidnap.
  phase(4, "kidnap");
  const Point kw = to_world({(*kidnap)[0], (*kidnap)[1]});
  const double kh = centre.heading_deg() + (*kidnap)[2];
  out << "demo: kidnapping the robot to (" << (*kidnap)[0] << ", " << (*kidnap)[1]
      << "), turned by " << FormatDeg((*kidnap)[2]) << " ("
      << std::hypot((*kidnap)[0], (*kidnap)[1]) << " m from the target)" << std::endl;
  if (auto s = c->SimTeleport(kw.x, kw.y, kh); !s.ok()) {
    if (s.code != proto::Status::INVALID_ARGUMENT) return cleanup(Refused("demo: sim teleport", s));
    return fail("the layout does not fit the room: the kidnap pose: " + s.message +
                " (try a smaller --kidnap)");
  }
  // 5. Walk back.
  phase(5, "walk back to the target");
  int goto_result = kExitOk;
  {
    uint64_t id = 0;
    if (auto s = c->StartGoto("centre", &id); !s.ok()) return cleanup(Refused("demo: goto", s));
    goto_result = WaitGoalAndReport(c.get(), id, "goto centre", g.timeout_s, out);
    if (goto_result == kExitConnection) return cleanup(goto_result);
  }
  // 6. How far from the target, really?
  phase(6, "measure");
  proto::SimPose end;
  if (auto s = c->SimTruePose(&end); !s.ok()) return cleanup(Refused("demo: sim pose", s));
  proto::GetStatusReply status;
  (void)c->GetStatus(&status);
  const double error = std::hypot(end.x_m() - centre.x_m(), end.y_m() - centre.y_m());
  out << "demo: the robot stopped at (" << end.x_m() << ", " << end.y_m() << ") in the world; "
      << "the target was at (" << centre.x_m() << ", " << centre.y_m() << ")" << std::endl;
  if (status.pose().valid()) {
    out << "demo: its own estimate: (" << status.pose().x_m() << ", " << status.pose().y_m()
        << ") in the map, heading " << FormatDeg(status.pose().heading_deg()) << std::endl;
  }
  const double kidnapped = std::hypot((*kidnap)[0], (*kidnap)[1]);
  out << "demo: true distance from the target: " << std::setprecision(3) << error << " m"
      << " (kidnapped " << kidnapped << " m away)" << std::endl;
  // The verdict: the walk back succeeded and ended at most half as far from the target as the
  // kidnapping had put the robot.
  const bool walked_back = error < 0.5 * kidnapped;
  const bool ok = goto_result == kExitOk && walked_back;
  out << "demo: verdict: " << (ok ? "SUCCESS" : "FAILURE") << ": method " << method
      << ", true final distance " << error << " m from the target, kidnapped " << kidnapped
      << " m away; "
      << (goto_result != kExitOk ? "the walk back did not succeed"
          : walked_back          ? "the robot walked back"
                                 : "the robot stopped more than half the kidnap distance away")
      << std::endl;
  return cleanup(ok ? kExitOk : kExitGoalFailed);
}

}  // namespace panoloc::cli
