// panolocd: the panoloc daemon (docs/daemon.md).

#include <malloc.h>
#include <sys/stat.h>

#include <algorithm>
#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/program_options.hpp>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

#include "daemon/config.h"
#include "daemon/discovery.h"
#include "daemon/engine.h"
#include "daemon/link_robot.h"
#include "daemon/log.h"
#include "daemon/particle_tap.h"
#include "daemon/presets.h"
#include "daemon/recorder.h"
#include "daemon/request_checks.h"
#include "daemon/server.h"
#include "daemon/systemd_notify.h"
#include "daemon/teleport_guard.h"
#include "daemon/tls.h"
#include "daemon/token.h"
#include "daemon/web_gateway.h"
#include "storage/model_store.h"

namespace po = boost::program_options;
using namespace panoloc;

namespace {

// Exit codes (docs/daemon.md).
constexpr int kExitOk = 0;
constexpr int kExitUsage = 1;    // bad flags or configuration
constexpr int kExitStartup = 2;  // data directory, store, robot or listening failed

const char* kUsage =
    "Usage: panolocd [OPTIONS]\n"
    "       panolocd token [token|fingerprint|watch-token] [--data-dir DIR]\n"
    "       panolocd preset NAME\n"
    "\n"
    "The panoloc daemon: localizes the robot from the colour transitions of the room and serves\n"
    "the panoloc API (docs/protocol.md) over TCP.\n"
    "\n"
    "Commands:\n"
    "  token                  print the API token, the SHA-256 fingerprint of the TLS\n"
    "                         certificate that clients pin and the watch token (read-only\n"
    "                         requests only), all created on first use, then exit;\n"
    "                         `token token`, `token fingerprint` or `token watch-token`\n"
    "                         prints one alone\n"
    "  preset NAME            print a named configuration (best, paper) as --preset applies it\n"
    "\n";

int Usage(const std::string& error) {
  std::cerr << "panolocd: " << error << "\nTry 'panolocd --help'.\n";
  return kExitUsage;
}

std::string FormatEndpoint(const std::string& address, uint16_t port) {
  if (address.find(':') != std::string::npos) return "[" + address + "]:" + std::to_string(port);
  return address + ":" + std::to_string(port);
}

}  // namespace

// The allocator's settings for a long-running daemon whose frames and learn scans allocate
// buffers of 100 KB and more. glibc raises its mmap threshold to the largest block freed, after
// which such buffers come from the heap and their pages stay resident once freed; and it keeps
// one heap (arena) per thread that has allocated, each holding its own freed pages. A fixed
// threshold of 128 KB returns those buffers to the system when they are freed, and one arena
// keeps the engine's, the spot model job's and the server's freed memory in one place.
// Measured with scripts/daemon_memory.py (docs/performance.md, "Memory").
namespace {
void ConfigureAllocator() {
#ifdef __GLIBC__
  mallopt(M_MMAP_THRESHOLD, 128 * 1024);
  mallopt(M_ARENA_MAX, 1);
#endif
}
}  // namespace

int main(int argc, char** argv) {
  ConfigureAllocator();
  po::options_description opts("Options");
  opts.add_options()("help,h", "show this help and exit")("version", "print the version and exit")(
      "data-dir", po::value<std::string>(),
      "where models, colour table, targets and the token live (default $PANOLOC_DATA_DIR, "
      "else ~/.local/share/panoloc)")(
      "listen", po::value<std::string>(),
      "ADDR:PORT to listen on (default 127.0.0.1:7878; port 0 picks a free port). A "
      "non-loopback address requires clients to send the token")(
      "robot", po::value<std::string>(),
      "robot backend: sim or sim:WORLD, a built-in world or a world file (default "
      "sim:living_room); link:ADDR:PORT[,width=W,height=H,hfov_deg=F,timeout_s=T] listens "
      "there for a robot-side process speaking the robot link; replay:FILE plays a recording "
      "back open loop (docs/robots.md)")(
      "realtime",
      "pace the fake robot to real time (default: as fast as possible while a goal "
      "runs, real time while only localizing)")(
      "lockstep",
      "advance the fake robot's time only while a goal or a memorize runs: a scripted "
      "session gives the same result however loaded the machine is (no localization "
      "between goals; not with a robot over the link)")(
      "require-token", "refuse clients without the token even on loopback")(
      "insecure",
      "allow plain TCP (no TLS) beyond loopback, for the API, the web page and the robot "
      "link: the token and all traffic cross the network in clear")(
      "record", po::value<std::string>(),
      "record every frame, joint state, odometry and command into FILE (MCAP with protobuf "
      "schemas; replay with --robot replay:FILE; docs/robots.md)")(
      "record-jpeg-quality", po::value<int>(),
      "store recorded frames as JPEG of this quality 1..100 (default: lossless YCbCr 4:4:4)")(
      "config", po::value<std::string>(),
      "configuration file, protobuf text format (proto/config.proto); flags override it")(
      "preset", po::value<std::string>(),
      "a named configuration applied before --config: best (the defaults) or paper (the "
      "method as published: equation (6), one spot per frame, no filters); panolocd "
      "preset NAME prints it")("seed", po::value<int64_t>(),
                               "seed of the fake robot's noise, 0..4294967295")(
      "web-port", po::value<uint16_t>(),
      "serve the web companion page and its HTTP/WebSocket API on this port of the listen "
      "address (0 picks a free port; docs/web.md)")(
      "log-level", po::value<std::string>(),
      "error, warning, info (default: requests, goals, state changes) or debug (also status "
      "polls)")("no-announce",
                "do not announce the daemon on the network (mDNS/DNS-SD _panoloc._tcp through "
                "Avahi, which `panoloc discover` finds; docs/clients.md)")(
      "announce-name", po::value<std::string>(),
      "the robot's name in the announcement (default: the host name)");
  po::options_description hidden;
  hidden.add_options()("command", po::value<std::vector<std::string>>(), "command");
  po::options_description all;
  all.add(opts).add(hidden);
  po::positional_options_description positional;
  positional.add("command", -1);

  po::variables_map vm;
  try {
    po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
    po::notify(vm);
  } catch (const std::exception& e) {
    return Usage(e.what());
  }
  if (vm.count("help")) {
    std::cout << kUsage << opts
              << "\nOutput: one line 'listening on ADDR:PORT' on stdout once "
                 "ready.\nExit codes: 0 ok, 1 usage or configuration error, "
                 "2 startup failure.\n";
    return kExitOk;
  }
  if (vm.count("version")) {
    std::cout << "panolocd " << daemon::kDaemonVersion << " (API " << daemon::kApiMajor << "."
              << daemon::kApiMinor << ")\n";
    return kExitOk;
  }

  daemon::DaemonSettings settings;
  settings.data_dir =
      vm.count("data-dir") ? vm["data-dir"].as<std::string>() : daemon::DefaultDataDir();
  std::vector<std::string> commands;
  if (vm.count("command")) commands = vm["command"].as<std::vector<std::string>>();
  if (!commands.empty() && commands[0] == "preset") {
    if (commands.size() != 2) return Usage("preset takes one name: " + daemon::PresetNames());
    const daemon::Preset* p = daemon::FindPreset(commands[1]);
    if (!p) return Usage("unknown preset '" + commands[1] + "' (" + daemon::PresetNames() + ")");
    std::cout << "# preset " << p->name << ": " << p->summary << "\n" << p->config_text;
    if (p->config_text.empty()) std::cout << "# (the defaults: deploy/panolocd.conf)\n";
    return kExitOk;
  }
  if (!commands.empty()) {
    if (commands[0] != "token") return Usage("unknown command '" + commands[0] + "'");
    if (commands.size() > 2 || (commands.size() == 2 && commands[1] != "token" &&
                                commands[1] != "fingerprint" && commands[1] != "watch-token")) {
      return Usage("token takes no argument, or one of: token, fingerprint, watch-token");
    }
    ::umask(077);
    std::string error;
    const std::string token = daemon::LoadOrCreateToken(settings.data_dir, &error);
    if (token.empty()) {
      std::cerr << "panolocd: " << error << "\n";
      return kExitStartup;
    }
    const std::string watch_token = daemon::LoadOrCreateWatchToken(settings.data_dir, &error);
    if (watch_token.empty()) {
      std::cerr << "panolocd: " << error << "\n";
      return kExitStartup;
    }
    daemon::TlsIdentity identity;
    if (!daemon::LoadOrCreateTlsIdentity(settings.data_dir, &identity, &error)) {
      std::cerr << "panolocd: " << error << "\n";
      return kExitStartup;
    }
    if (commands.size() == 2) {
      std::cout << (commands[1] == "token"         ? token
                    : commands[1] == "watch-token" ? watch_token
                                                   : identity.fingerprint)
                << "\n";
    } else {
      std::cout << "token        " << token << "\nfingerprint  " << identity.fingerprint
                << "\nwatch-token  " << watch_token << "\n";
    }
    return kExitOk;
  }

  if (vm.count("preset")) {
    if (auto e = daemon::ApplyPreset(vm["preset"].as<std::string>(), &settings); !e.empty()) {
      std::cerr << "panolocd: " << e << "\n";
      return kExitUsage;
    }
  }
  if (vm.count("config")) {
    if (auto e = daemon::LoadConfigFile(vm["config"].as<std::string>(), &settings); !e.empty()) {
      std::cerr << "panolocd: " << e << "\n";
      return kExitUsage;
    }
  }
  if (vm.count("listen")) {
    if (auto e = daemon::ParseListenAddress(vm["listen"].as<std::string>(),
                                            &settings.server.address, &settings.server.port);
        !e.empty()) {
      return Usage(e);
    }
  }
  if (vm.count("robot")) settings.robot = vm["robot"].as<std::string>();
  if (vm.count("realtime")) settings.engine.realtime = true;
  if (vm.count("lockstep")) settings.engine.lockstep = true;
  if (vm.count("require-token")) settings.server.require_token = true;
  if (vm.count("seed")) {
    const int64_t seed = vm["seed"].as<int64_t>();
    if (seed < 0 || seed > 0xFFFFFFFFll) {
      return Usage("--seed " + std::to_string(seed) + " is out of range 0..4294967295");
    }
    settings.sim.seed = static_cast<uint32_t>(seed);
  }
  const bool external_robot = daemon::IsExternalRobotSpec(settings.robot);
  if (!external_robot) {
    if (auto e = daemon::ParseRobotSpec(settings.robot, &settings.sim); !e.empty()) return Usage(e);
  }
  // The robot link listens beyond loopback: TLS as for the API (or plain with --insecure).
  bool link_beyond_loopback = false;
  if (external_robot && settings.robot.rfind("link:", 0) == 0 && settings.engine.lockstep) {
    return Usage("lockstep needs the fake robot or a replay: a robot over the link (" +
                 settings.robot + ") runs in its own time");
  }
  if (external_robot && settings.robot.rfind("link:", 0) == 0) {
    daemon::LinkRobotOptions link;
    if (auto e = daemon::ParseLinkRobotSpec(settings.robot, &link); !e.empty()) return Usage(e);
    link_beyond_loopback = !daemon::IsLoopbackAddress(link.address);
    if (link_beyond_loopback && vm.count("insecure")) {
      std::cerr << "panolocd: warning: --insecure: the robot link on " << link.address
                << " without TLS; its token and frames cross the network in clear\n";
    }
  }
  if (vm.count("log-level")) {
    daemon::LogLevel level;
    if (!daemon::ParseLogLevel(vm["log-level"].as<std::string>(), &level)) {
      return Usage("--log-level must be error, warning, info or debug, got '" +
                   vm["log-level"].as<std::string>() + "'");
    }
    daemon::SetLogLevel(level);
  }
  if (vm.count("announce-name")) {
    const std::string& name = vm["announce-name"].as<std::string>();
    const bool control = std::any_of(name.begin(), name.end(),
                                     [](char c) { return static_cast<unsigned char>(c) < 0x20; });
    if (name.empty() || name.size() > 63 || control) {
      return Usage("--announce-name must be 1..63 bytes without control characters, got '" + name +
                   "'");
    }
  }
  const bool beyond_loopback = !daemon::IsLoopbackAddress(settings.server.address);
  if (beyond_loopback) settings.server.require_token = true;

  // Data directory (private, one daemon at a time), token, store.
  ::umask(077);  // the store, its journal and the token: owner only
  std::string error;
  if (auto e = daemon::SecureDataDir(settings.data_dir); !e.empty()) {
    std::cerr << "panolocd: " << e << "\n";
    return kExitStartup;
  }
  auto data_dir_lock = daemon::DataDirLock::Acquire(settings.data_dir, &error);
  if (!data_dir_lock) {
    std::cerr << "panolocd: " << error << "\n";
    return kExitStartup;
  }
  settings.server.token = daemon::LoadOrCreateToken(settings.data_dir, &error);
  if (settings.server.token.empty()) {
    std::cerr << "panolocd: " << error << "\n";
    return kExitStartup;
  }
  settings.server.watch_token = daemon::LoadOrCreateWatchToken(settings.data_dir, &error);
  if (settings.server.watch_token.empty()) {
    std::cerr << "panolocd: " << error << "\n";
    return kExitStartup;
  }
  // The TLS key and certificate, made at the first start whatever the listen address, so that
  // the fingerprint stays the same when the daemon later listens beyond loopback.
  daemon::TlsIdentity tls_identity;
  if (!daemon::LoadOrCreateTlsIdentity(settings.data_dir, &tls_identity, &error)) {
    std::cerr << "panolocd: " << error << "\n";
    return kExitStartup;
  }
  std::shared_ptr<boost::asio::ssl::context> tls_context;
  if ((beyond_loopback || link_beyond_loopback) && !vm.count("insecure")) {
    tls_context = daemon::MakeTlsServerContext(tls_identity, &error);
    if (!tls_context) {
      std::cerr << "panolocd: " << error << "\n";
      return kExitStartup;
    }
  }
  if (beyond_loopback && vm.count("insecure")) {
    std::cerr << "panolocd: warning: --insecure: listening on " << settings.server.address
              << " without TLS; the token and all traffic cross the network in clear\n";
  } else if (beyond_loopback) {
    settings.server.tls = tls_context;
  }
  const std::string db_path = settings.data_dir + "/models.db";
  auto store = storage::ModelStore::Open(db_path);
  if (!store.ok()) {
    std::cerr << "panolocd: cannot open the model store " << db_path << ": "
              << store.status().ToString() << "\n";
    return kExitStartup;
  }
  auto robot = external_robot ? daemon::MakeExternalRobot(settings.robot, settings.server.token,
                                                          &error, tls_context)
                              : daemon::MakeSimRobot(settings.sim, &error);
  if (robot && vm.count("record")) {
    daemon::RecordOptions record;
    record.path = vm["record"].as<std::string>();
    if (vm.count("record-jpeg-quality")) record.jpeg_quality = vm["record-jpeg-quality"].as<int>();
    robot = daemon::MakeRecordingRobot(std::move(robot), record, &error);
  }
  if (!robot) {
    std::cerr << "panolocd: " << error << "\n";
    return kExitStartup;
  }

  boost::asio::io_context io;
  daemon::Server server(io, settings.server, nullptr);
  std::unique_ptr<daemon::WebGateway> web;
  if (vm.count("web-port")) {
    daemon::WebGatewayOptions wo;
    wo.address = settings.server.address;
    wo.port = vm["web-port"].as<uint16_t>();
    wo.token = settings.server.token;
    wo.watch_token = settings.server.watch_token;
    wo.require_token = settings.server.require_token;
    wo.tls = settings.server.tls;
    web = std::make_unique<daemon::WebGateway>(io, wo, nullptr);
  }
  daemon::EventTee events(&server, web.get());
  daemon::LoggingSink logged_events(&events);
  // Monte Carlo localization's particles for the PARTICLES topic (daemon/particle_tap.h).
  auto particle_tap = std::make_shared<daemon::ParticleTap>();
  settings.engine.localization.mcl.particle_tap = particle_tap;
  daemon::ParticleEventSink particle_events(&logged_events, particle_tap.get());
  const daemon::SimulatorControl* sim_control = robot->simulator();
  daemon::Engine engine(settings.engine, std::move(robot), std::move(store).value(),
                        &particle_events);
  // Requests reach the engine through the log, the range checks and the guard, which refuses
  // impossible teleports.
  daemon::TeleportGuard guard(&engine, sim_control);
  daemon::CheckedService checked(&guard, settings.data_dir);
  daemon::LoggingService logged(&checked);
  server.set_service(&logged);
  // The web gateway's requests share the server's bound at the engine (docs/protocol.md,
  // "Limits"), so that WebSockets cannot queue more there than the sessions can.
  if (web) web->set_service(server.front_end_service());
  if (auto e = engine.Start(); !e.empty()) {
    std::cerr << "panolocd: " << e << "\n";
    return kExitStartup;
  }
  if (auto e = server.Start(); !e.empty()) {
    std::cerr << "panolocd: " << e << "\n";
    engine.Stop();
    return kExitStartup;
  }
  if (web) {
    if (auto e = web->Start(); !e.empty()) {
      std::cerr << "panolocd: " << e << "\n";
      engine.Stop();
      return kExitStartup;
    }
  }

  // systemd (Type=notify): READY=1, STATUS=, WATCHDOG=1 while the engine answers, STOPPING=1.
  daemon::SystemdNotifier notifier(io, &engine);
  boost::asio::signal_set signals(io, SIGINT, SIGTERM);
  boost::asio::steady_timer flush_timer(io);
  signals.async_wait([&](const boost::system::error_code& ec, int signo) {
    if (ec) return;
    std::cerr << "panolocd: signal " << signo << ", shutting down\n";
    notifier.Stopping();
    // Abort the running goal and answer what is queued, then give the io thread a moment to
    // deliver those last results before the sessions close.
    engine.Stop();
    flush_timer.expires_after(std::chrono::milliseconds(200));
    flush_timer.async_wait([&](const boost::system::error_code&) {
      server.Stop();
      if (web) web->Stop();
      io.stop();
    });
  });
  std::signal(SIGPIPE, SIG_IGN);

  // The announcement on the network, when the Avahi daemon runs (daemon/discovery.h).
  std::unique_ptr<daemon::Announcer> announcer;
  if (!vm.count("no-announce")) {
    daemon::AnnounceOptions ao;
    ao.txt.name = vm.count("announce-name") ? vm["announce-name"].as<std::string>()
                                            : daemon::DefaultAnnounceName();
    ao.txt.api_major = daemon::kApiMajor;
    ao.txt.api_minor = daemon::kApiMinor;
    ao.txt.web_port = web ? web->port() : 0;
    ao.txt.instance_id = daemon::DaemonInstanceId();
    ao.port = server.port();
    ao.loopback_only = daemon::IsLoopbackAddress(server.bound_address());
    std::string why;
    announcer = daemon::StartAnnouncer(ao, &why);
    if (!announcer) daemon::Log(daemon::LogLevel::kInfo, "discovery: not announced: " + why);
  }
  std::cout << "listening on " << FormatEndpoint(server.bound_address(), server.port())
            << std::endl;
  if (web) {
    std::cout << "web page on " << (settings.server.tls ? "https://" : "http://")
              << FormatEndpoint(web->bound_address(), web->port()) << "/" << std::endl;
  }
  std::cerr << "panolocd " << daemon::kDaemonVersion << ": robot " << settings.robot << ", data "
            << settings.data_dir << (settings.server.require_token ? ", token required" : "")
            << (tls_context ? ", TLS, certificate fingerprint " + tls_identity.fingerprint
                            : std::string())
            << "\n";
  notifier.Ready("listening on " + FormatEndpoint(server.bound_address(), server.port()));
  io.run();
  engine.Stop();
  return kExitOk;
}
