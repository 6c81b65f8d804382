// panoloc: the command-line client of panolocd (docs/daemon.md, "CLI").

#include "client/cli.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <numbers>
#include <sstream>

#include "client/discover.h"
#include "client/fingerprint.h"
#include "client/json.h"
#include "proto/engine_state.h"

namespace panoloc::cli {

using namespace std::chrono_literals;

std::atomic<bool> g_interrupted{false};

namespace {
extern "C" void OnSigint(int) { g_interrupted = true; }
}  // namespace

void InstallInterruptHandler() { std::signal(SIGINT, OnSigint); }

Args::Args(const std::vector<std::string>& argv, const std::map<std::string, int>& flags) {
  for (size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (a.size() > 2 && a.rfind("--", 0) == 0) {
      const std::string name = a.substr(2);
      auto it = flags.find(name);
      if (it == flags.end()) throw UsageError{"unknown option '" + a + "'"};
      std::vector<std::string> vals;
      for (int k = 0; k < it->second; ++k) {
        if (i + 1 >= argv.size()) {
          throw UsageError{"option '" + a + "' needs " + std::to_string(it->second) + " value(s)"};
        }
        vals.push_back(argv[++i]);
      }
      values_[name] = vals;
    } else if (a == "--") {
      positional_.insert(positional_.end(), argv.begin() + static_cast<std::ptrdiff_t>(i) + 1,
                         argv.end());
      break;
    } else {
      positional_.push_back(a);
    }
  }
}

void Args::ExpectPositional(size_t min, size_t max) const {
  if (positional_.size() < min) throw UsageError{"missing argument(s)"};
  if (positional_.size() > max) {
    throw UsageError{"unexpected argument '" + positional_[max] + "'"};
  }
}

double ParseDouble(const std::string& text, const std::string& what) {
  try {
    size_t used = 0;
    const double v = std::stod(text, &used);
    if (used == text.size() && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  throw UsageError{what + " must be a number, got '" + text + "'"};
}

uint64_t ParseUint(const std::string& text, const std::string& what) {
  if (!text.empty() && text.find_first_not_of("0123456789") == std::string::npos &&
      text.size() < 20) {
    return std::stoull(text);
  }
  throw UsageError{what + " must be a non-negative integer, got '" + text + "'"};
}

void ParseEndpoint(const std::string& text, std::string* host, uint16_t* port) {
  std::string h, p;
  if (!text.empty() && text[0] == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      throw UsageError{"bad address '" + text + "': expected [IPV6]:PORT"};
    }
    h = text.substr(1, close - 1);
    p = text.substr(close + 2);
  } else {
    const auto colon = text.rfind(':');
    if (colon == std::string::npos)
      throw UsageError{"bad address '" + text + "': expected HOST:PORT"};
    h = text.substr(0, colon);
    p = text.substr(colon + 1);
  }
  const uint64_t n = ParseUint(p, "the port");
  if (h.empty() || n == 0 || n > 65535) throw UsageError{"bad address '" + text + "'"};
  *host = h;
  *port = static_cast<uint16_t>(n);
}

std::string FormatDeg(double deg) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << deg << " deg";
  return s.str();
}

std::unique_ptr<client::SocketClient> ConnectOrReport(const GlobalOptions& g,
                                                      const std::string& host, uint16_t port,
                                                      const std::string& token) {
  client::ConnectOptions o;
  o.host = host;
  o.port = port;
  o.token = token.empty() ? client::DefaultToken() : token;
  o.fingerprint = g.fingerprint.empty() ? client::DefaultFingerprint() : g.fingerprint;
  o.insecure = g.insecure;
  o.client_name = "panoloc-cli";
  std::unique_ptr<client::SocketClient> c;
  client::Status s = client::SocketClient::Connect(o, &c);
  if (!s.ok()) {
    std::cerr << "panoloc: " << s.ToString() << "\n";
    if (s.code == proto::Status::UNAVAILABLE && s.message.rfind("cannot ", 0) == 0) {
      std::cerr << "panoloc: is panolocd running? (start it with `panolocd`, or use "
                   "--connect HOST:PORT)\n";
    }
    return nullptr;
  }
  return c;
}

namespace {
// The daemon's messages speak of the API; a few phrases read better in the CLI's own words.
std::string InCliWords(std::string message) {
  const std::pair<const char*, const char*> phrases[] = {
      {"memorize with overwrite",
       "memorize it again with `panoloc memorize-target NAME --overwrite`"},
  };
  for (const auto& [api, cli] : phrases) {
    for (auto at = message.find(api); at != std::string::npos; at = message.find(api, at)) {
      message.replace(at, std::strlen(api), cli);
      at += std::strlen(cli);
    }
  }
  return message;
}
}  // namespace

int ExitCodeForGoal(proto::GoalInfo::State state) {
  switch (state) {
    case proto::GoalInfo::ABORTED:
      return kExitAborted;
    case proto::GoalInfo::CANCELED:
      return kExitCanceled;
    default:
      return kExitOk;
  }
}

int Refused(const std::string& command, const client::Status& status, const std::string& hint) {
  client::Status shown = status;
  shown.message = InCliWords(status.message);
  std::cerr << "panoloc: " << command << ": " << shown.ToString() << "\n";
  if (!hint.empty()) std::cerr << "panoloc: " << hint << "\n";
  if (status.code == proto::Status::UNAVAILABLE) return kExitConnection;
  if (status.code == proto::Status::DEADLINE_EXCEEDED) return kExitTimeout;
  return kExitRefused;
}

int WaitGoalAndReport(client::Client* c, uint64_t goal_id, const std::string& label,
                      double timeout_s, std::ostream& out, proto::GoalInfo* result, bool json) {
  out << label << ": goal " << goal_id << " accepted" << std::endl;
  std::string last_phase;
  double last_fraction = -1.0;
  double last_elapsed = -1e9;
  bool cancel_sent = false;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  proto::GoalInfo info;
  auto on_progress = [&](const proto::GoalProgress& p) {
    const bool walking = p.kind() == proto::GoalInfo::GO_TO;
    const bool print = p.phase() != last_phase || p.fraction() >= last_fraction + 0.1 ||
                       (walking && p.elapsed_s() >= last_elapsed + 2.0);
    if (!print) return;
    last_phase = p.phase();
    last_fraction = p.fraction();
    last_elapsed = p.elapsed_s();
    out << "  " << std::left << std::setw(18) << p.phase() << std::right << std::setw(4)
        << static_cast<int>(100 * p.fraction() + 0.5) << "%  t+" << std::fixed
        << std::setprecision(1) << p.elapsed_s() << " s";
    if (p.kind() == proto::GoalInfo::LEARN_SPOT) {
      out << "  coverage " << static_cast<int>(100 * p.coverage() + 0.5) << "%";
    }
    if (walking && p.phase() == "final approach") {
      // The displacement averaged so far while standing (0 before the first estimate).
      out << "  average distance " << std::setprecision(2) << p.distance_m() << " m, bearing "
          << FormatDeg(p.bearing_to_target_deg());
    } else if (walking) {
      out << "  distance " << std::setprecision(2) << p.distance_m() << " m, bearing "
          << FormatDeg(p.bearing_to_target_deg()) << ", confidence " << std::setprecision(2)
          << p.confidence();
    }
    out << std::endl;
  };
  while (true) {
    if (g_interrupted && !cancel_sent) {
      cancel_sent = true;
      out << label << ": canceling goal " << goal_id << std::endl;
      client::Status s = c->CancelGoal(goal_id);
      if (!s.ok()) out << label << ": cancel: " << s.ToString() << std::endl;
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    client::Status s = c->WaitGoal(
        goal_id, std::clamp(left, std::chrono::milliseconds(1), std::chrono::milliseconds(250)),
        on_progress, &info);
    if (s.ok()) break;
    if (s.code != proto::Status::DEADLINE_EXCEEDED) {
      std::cerr << "panoloc: " << label << ": " << s.ToString() << "\n";
      return kExitConnection;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      std::cerr << "panoloc: " << label << ": goal " << goal_id << " did not finish within "
                << timeout_s << " s (--timeout; it keeps running: `panoloc wait " << goal_id
                << "` waits again, `panoloc cancel " << goal_id << "` stops it)\n";
      return kExitTimeout;
    }
  }
  if (result) *result = info;
  const std::string state = proto::GoalInfo::State_Name(info.state());
  std::string lower = state;
  for (auto& ch : lower) ch = static_cast<char>(std::tolower(ch));
  out << label << ": " << lower << (info.reason().empty() ? "" : ": " + info.reason()) << std::endl;
  if (json) std::cout << client::ToJsonText(info) << std::endl;
  return ExitCodeForGoal(info.state());
}

namespace {

struct Command {
  const char* name;
  const char* usage;  // after "panoloc NAME"
  const char* help;
  std::map<std::string, int> flags;
  size_t min_positional;
  size_t max_positional;
  std::function<int(client::Client*, const Args&, const GlobalOptions&)> run;
  // Checks before connecting (e.g. that a FILE argument can be read); an exit code, or 0.
  std::function<int(const Args&)> before_connect = nullptr;
};

std::string Json(const google::protobuf::Message& m) { return client::ToJsonText(m); }

// A list of messages as one JSON array ("[]" when empty).
template <typename T>
std::string JsonList(const std::vector<T>& items) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& item : items) list.push_back(client::ToJson(item));
  return list.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string FormatTimeUs(int64_t us) {
  const std::time_t t = static_cast<std::time_t>(us / 1000000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof(buf), "%Y-%m-%d %H:%M:%S UTC", &tm);
  return buf;
}

// What the handshake says about the daemon run, for messages about goals of earlier runs.
std::string DescribeRun(const client::Client* c) {
  const auto* sc = dynamic_cast<const client::SocketClient*>(c);
  if (!sc || sc->hello().daemon_instance_id().empty()) return "";
  return "this daemon run (instance " + sc->hello().daemon_instance_id() + ") started " +
         FormatTimeUs(sc->hello().daemon_start_time_us());
}

// For --instance ID: exits 7 when the daemon is another run than the one that gave out the id.
std::optional<int> CheckInstance(const client::Client* c, const Args& a, uint64_t goal_id,
                                 const std::string& command) {
  if (!a.has("instance")) return std::nullopt;
  const auto* sc = dynamic_cast<const client::SocketClient*>(c);
  const std::string now = sc ? sc->hello().daemon_instance_id() : "";
  if (now == a.values("instance")[0]) return std::nullopt;
  std::cerr << "panoloc: " << command << ": the daemon restarted since goal " << goal_id
            << " was started (by instance " << a.values("instance")[0] << "); " << DescribeRun(c)
            << ", and that goal is gone\n";
  return kExitRestarted;
}

// Goal started with --no-wait: its id, for a script (the instance tells a restart apart).
int PrintStarted(const client::Client* c, uint64_t id, bool json) {
  if (!json) {
    std::cout << id << "\n";
    return kExitOk;
  }
  const auto* sc = dynamic_cast<const client::SocketClient*>(c);
  nlohmann::json j = {{"goal_id", id}};
  if (sc) {
    j["daemon_instance_id"] = sc->hello().daemon_instance_id();
    j["daemon_start_time_us"] = sc->hello().daemon_start_time_us();
  }
  std::cout << j.dump() << "\n";
  return kExitOk;
}

// The largest spot file a request can carry (the daemon's frame limit).
constexpr size_t kMaxSpotFileBytes = size_t{1} << 20;

// Reads a whole file of at most `max_bytes` (whatever it is: a device such as /dev/zero is read
// only that far); on failure `*error` says why, with the errno text or the limit.
bool ReadFileOrSay(const std::string& path, size_t max_bytes, std::string* out,
                   std::string* error) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    *error = "cannot read " + path + ": it is a directory";
    return false;
  }
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) {
    *error = "cannot read " + path + ": " + std::strerror(errno);
    return false;
  }
  out->clear();
  char buf[65536];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0) {
    if (out->size() + n > max_bytes) {
      std::fclose(f);
      out->clear();
      *error = path + " is larger than " + std::to_string(max_bytes) +
               " bytes, the most a spot file can be: not a spot file from `panoloc export`";
      return false;
    }
    out->append(buf, n);
  }
  const bool failed = std::ferror(f);
  const int err = errno;
  std::fclose(f);
  if (failed) {
    *error = "cannot read " + path + ": " + std::strerror(err);
    return false;
  }
  return true;
}

std::string FormatPose(const proto::PoseEstimate& p) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(2);
  if (!p.valid()) {
    s << "no position estimate";
  } else {
    s << "x " << p.x_m() << " m, y " << p.y_m() << " m (+-" << p.position_std_m() << " m)";
  }
  s << ", heading " << FormatDeg(p.heading_deg());
  if (p.heading_valid()) {
    s << " (+-" << FormatDeg(p.heading_std_deg()) << ")";
  } else {
    s << " (odometry only)";
  }
  if (p.filtered_heading_valid()) {
    s << ", filtered heading " << FormatDeg(p.filtered_heading_deg()) << " (+-"
      << FormatDeg(p.filtered_heading_std_deg()) << ")";
  }
  return s.str();
}

// A ParticlesEvent in one line: how many, their weighted mean pose and its spread (the weights
// renormalised over the sample; equal weights when they sum to 0).
std::string FormatParticles(const proto::ParticlesEvent& p) {
  std::ostringstream s;
  s << p.particles_size() << " of " << p.total();
  if (p.particles_size() == 0) return s.str();
  double sum = 0.0;
  for (const auto& q : p.particles()) sum += std::max(0.0, q.weight());
  const bool equal = !(sum > 0.0);
  auto weight = [&](const proto::ParticlesEvent::Particle& q) {
    return equal ? 1.0 / p.particles_size() : std::max(0.0, q.weight()) / sum;
  };
  double x = 0.0, y = 0.0, c = 0.0, sn = 0.0;
  for (const auto& q : p.particles()) {
    const double w = weight(q);
    x += w * q.x_m();
    y += w * q.y_m();
    c += w * std::cos(q.heading_deg() * std::numbers::pi / 180.0);
    sn += w * std::sin(q.heading_deg() * std::numbers::pi / 180.0);
  }
  double var = 0.0;
  for (const auto& q : p.particles()) {
    var += weight(q) * ((q.x_m() - x) * (q.x_m() - x) + (q.y_m() - y) * (q.y_m() - y));
  }
  // Circular spread: sqrt(-2 ln R) of the weighted mean resultant length R.
  const double r = std::clamp(std::hypot(c, sn), 1e-12, 1.0);
  const double heading_std_deg = std::sqrt(-2.0 * std::log(r)) * 180.0 / std::numbers::pi;
  s << std::fixed << std::setprecision(2) << ", weighted mean x " << x << " m, y " << y
    << " m, heading " << FormatDeg(std::atan2(sn, c) * 180.0 / std::numbers::pi) << "; spread "
    << std::sqrt(var) << " m, " << FormatDeg(heading_std_deg);
  return s.str();
}

std::string FormatEvent(const proto::Event& e) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(2) << "t=" << e.time_s() << " ";
  if (e.dropped()) s << "(" << e.dropped() << " dropped) ";
  switch (e.body_case()) {
    case proto::Event::kBearing: {
      s << "bearing:";
      for (const auto& b : e.bearing().spots()) {
        s << " " << b.spot_name();
        if (b.matched()) {
          s << " " << FormatDeg(b.bearing_deg());
          if (b.bearing_sigma_deg() > 0) {
            s << " (refined " << FormatDeg(b.refined_bearing_deg()) << " +-"
              << FormatDeg(b.bearing_sigma_deg());
            if (b.fitted_bearing_valid()) s << ", fitted " << FormatDeg(b.fitted_bearing_deg());
            s << ")";
          }
          s << " snr " << b.snr() << " conf " << b.confidence() << " avg "
            << b.average_confidence();
        } else {
          s << " unmatched";
        }
        s << ";";
      }
      break;
    }
    case proto::Event::kPose:
      s << "pose: " << FormatPose(e.pose().pose());
      break;
    case proto::Event::kState:
      s << "state: " << proto::EngineStateName(e.state().state()) << " (was "
        << proto::EngineStateName(e.state().previous()) << ")"
        << (e.state().reason().empty() ? "" : ": " + e.state().reason());
      break;
    case proto::Event::kGoalProgress: {
      const auto& p = e.goal_progress();
      s << "goal " << p.goal_id() << ": " << p.phase() << " "
        << static_cast<int>(100 * p.fraction() + 0.5) << "%";
      if (p.kind() == proto::GoalInfo::GO_TO) {
        s << " distance " << p.distance_m() << " m bearing "
          << FormatDeg(p.bearing_to_target_deg());
      }
      break;
    }
    case proto::Event::kGoalResult:
      s << "goal " << e.goal_result().goal_id() << " "
        << proto::GoalInfo::State_Name(e.goal_result().state()) << ": " << e.goal_result().reason();
      break;
    case proto::Event::kParticles:
      s << "particles: " << FormatParticles(e.particles());
      break;
    default:
      s << "(unknown event)";
      break;
  }
  return s.str();
}

// Writes through a temporary file next to `path`; on failure `*error` names the file and why.
bool WriteFileAtomically(const std::string& path, const std::string& bytes, std::string* error) {
  const std::string tmp = path + ".tmp";
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) {
    *error = "cannot write " + path + ": " + std::strerror(errno);
    return false;
  }
  const bool written = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const int err = errno;
  if (std::fclose(f) != 0 || !written) {
    *error = "cannot write " + path + ": " + std::strerror(written ? errno : err);
    std::remove(tmp.c_str());
    return false;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    *error = "cannot write " + path + ": " + ec.message();
    std::remove(tmp.c_str());
    return false;
  }
  return true;
}

// When a spot request found no spot of that name but a target of that name exists (or the
// other way round), a hint at --target.
std::string TargetHint(client::Client* c, const std::string& name, const std::string& command,
                       bool asked_for_target, const client::Status& status) {
  if (status.code != proto::Status::NOT_FOUND) return "";
  if (!asked_for_target) {
    std::vector<proto::TargetInfo> targets;
    if (!c->ListTargets(&targets).ok()) return "";
    for (const auto& t : targets) {
      if (t.name() == name) {
        return "'" + name + "' is a target, not a spot: `panoloc " + command + " --target`";
      }
    }
  } else {
    std::vector<proto::SpotInfo> spots;
    if (!c->ListSpots(&spots).ok()) return "";
    for (const auto& sp : spots) {
      if (sp.name() == name) {
        return "'" + name + "' is a spot, not a target: leave out --target";
      }
    }
  }
  return "";
}

void PrintSpot(std::ostream& out, const proto::SpotInfo& s) {
  out << std::left << std::setw(20) << s.name() << std::right << std::fixed << std::setprecision(2)
      << " at (" << s.x_m() << ", " << s.y_m() << ") m, self confidence " << std::setprecision(3)
      << s.self_confidence() << "\n";
}

std::vector<Command> Commands() {
  std::vector<Command> cmds;
  cmds.push_back(
      {"status",
       "[--json]",
       "Show what the daemon is doing.",
       {{"json", 0}},
       0,
       0,
       [](client::Client* c, const Args& a, const GlobalOptions&) {
         proto::GetStatusReply s;
         auto st = c->GetStatus(&s);
         if (!st.ok()) return Refused("status", st);
         if (a.has("json")) {
           std::cout << Json(s) << "\n";
           return kExitOk;
         }
         std::cout << std::fixed << std::setprecision(2)
                   << "state:       " << proto::EngineStateName(s.state())
                   << (s.state_reason().empty() ? "" : " (" + s.state_reason() + ")")
                   << "\nrobot:       " << s.robot() << (s.realtime() ? ", real time" : "")
                   << "\ncalibrated:  " << (s.calibrated() ? "yes" : "no") << " (camera gain "
                   << s.camera().gain() << ", shutter " << s.camera().shutter() << ")"
                   << "\nspots:       " << s.num_spots() << " (matching: " << s.matching_policy()
                   << "; last frame matched " << s.matched_spots_size() << ")"
                   << "\ntargets:     " << s.num_targets()
                   << "\npose:        " << FormatPose(s.pose()) << " [" << s.position_method()
                   << "]"
                   << "\nframes:      " << s.frames() << ", robot time " << s.robot_time_s()
                   << " s, " << std::setprecision(1) << s.frames_per_second() << " fps ("
                   << s.time_factor() << "x real time)"
                   << "\ngoal:        "
                   << (s.active_goal_id() ? std::to_string(s.active_goal_id())
                                          : std::string("none"))
                   << "\nsessions:    " << s.sessions() << "\ndaemon:      " << s.daemon_version()
                   << "\n";
         return kExitOk;
       }});
  cmds.push_back({"calibrate",
                  "[--no-wait] [--json]",
                  "Auto-shutter, collect pixels while turning the head, cluster colours (EM), "
                  "build and store the lookup table. --no-wait prints the goal id (with --json: "
                  "the id and the daemon instance) and returns; --json prints the result as "
                  "JSON (progress goes to stderr).",
                  {{"no-wait", 0}, {"json", 0}},
                  0,
                  0,
                  [](client::Client* c, const Args& a, const GlobalOptions& g) {
                    uint64_t id = 0;
                    auto s = c->StartCalibrate(&id);
                    if (!s.ok()) return Refused("calibrate", s);
                    if (a.has("no-wait")) return PrintStarted(c, id, a.has("json"));
                    return WaitGoalAndReport(c, id, "calibrate", g.timeout_s,
                                             a.has("json") ? std::cerr : std::cout, nullptr,
                                             a.has("json"));
                  }});
  cmds.push_back(
      {"learn-spot",
       "NAME [--at X Y] [--no-wait] [--json]",
       "Scan on the spot until every sector is covered and store its model. --at "
       "gives its position in metres (map frame); without it the position comes "
       "from odometry. --no-wait and --json as for calibrate.",
       {{"at", 2}, {"no-wait", 0}, {"json", 0}},
       1,
       1,
       [](client::Client* c, const Args& a, const GlobalOptions& g) {
         a.ExpectPositional(1, 1);
         std::optional<std::pair<double, double>> at;
         if (a.has("at")) {
           at = {ParseDouble(a.values("at")[0], "X"), ParseDouble(a.values("at")[1], "Y")};
         }
         uint64_t id = 0;
         auto s = c->StartLearnSpot(a.positional()[0], at, &id);
         if (!s.ok()) return Refused("learn-spot", s);
         if (a.has("no-wait")) return PrintStarted(c, id, a.has("json"));
         return WaitGoalAndReport(c, id, "learn-spot " + a.positional()[0], g.timeout_s,
                                  a.has("json") ? std::cerr : std::cout, nullptr, a.has("json"));
       }});
  cmds.push_back({"spots",
                  "[--json]",
                  "List the learned spots (--json: one JSON array, [] when empty).",
                  {{"json", 0}},
                  0,
                  0,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    std::vector<proto::SpotInfo> spots;
                    auto s = c->ListSpots(&spots);
                    if (!s.ok()) return Refused("spots", s);
                    if (a.has("json")) {
                      std::cout << JsonList(spots) << "\n";
                      return kExitOk;
                    }
                    for (const auto& sp : spots) PrintSpot(std::cout, sp);
                    if (spots.empty()) std::cout << "no spots learned\n";
                    return kExitOk;
                  }});
  cmds.push_back({"targets",
                  "[--json]",
                  "List the memorised targets (--json: one JSON array, [] when empty).",
                  {{"json", 0}},
                  0,
                  0,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    std::vector<proto::TargetInfo> targets;
                    auto s = c->ListTargets(&targets);
                    if (!s.ok()) return Refused("targets", s);
                    if (a.has("json")) {
                      std::cout << JsonList(targets) << "\n";
                      return kExitOk;
                    }
                    for (const auto& t : targets) {
                      std::cout << std::left << std::setw(20) << t.name() << std::right << " "
                                << FormatPose(t.pose());
                      if (t.num_views() > 0)
                        std::cout << " (" << t.num_views() << " view directions)";
                      std::cout << "\n   confidences:";
                      for (const auto& sc : t.confidences()) {
                        std::cout << " " << sc.spot_name() << " " << std::setprecision(3)
                                  << sc.confidence();
                      }
                      std::cout << "\n";
                    }
                    if (targets.empty()) std::cout << "no targets memorised\n";
                    return kExitOk;
                  }});
  cmds.push_back({"forget",
                  "NAME [--target]",
                  "Forget a spot (or, with --target, a target).",
                  {{"target", 0}},
                  1,
                  1,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    a.ExpectPositional(1, 1);
                    const std::string& name = a.positional()[0];
                    auto s = a.has("target") ? c->ForgetTarget(name) : c->ForgetSpot(name);
                    if (!s.ok()) {
                      return Refused("forget", s,
                                     TargetHint(c, name, "forget " + name, a.has("target"), s));
                    }
                    std::cout << "forgot " << (a.has("target") ? "target" : "spot") << " '"
                              << a.positional()[0] << "'\n";
                    return kExitOk;
                  }});
  cmds.push_back(
      {"rename",
       "NAME NEW_NAME [--target]",
       "Rename a spot (or, with --target, a target).",
       {{"target", 0}},
       2,
       2,
       [](client::Client* c, const Args& a, const GlobalOptions&) {
         a.ExpectPositional(2, 2);
         const auto& p = a.positional();
         auto s = a.has("target") ? c->RenameTarget(p[0], p[1]) : c->RenameSpot(p[0], p[1]);
         if (!s.ok()) {
           return Refused("rename", s,
                          TargetHint(c, p[0], "rename " + p[0] + " " + p[1], a.has("target"), s));
         }
         std::cout << "renamed '" << p[0] << "' to '" << p[1] << "'\n";
         return kExitOk;
       }});
  cmds.push_back(
      {"memorize-target",
       "NAME [--overwrite] [--json]",
       "Memorise the spot confidences seen here (and the pose estimate) as a target.\n"
       "With position_method \"mcl\" the robot turns once in place to keep the estimate\n"
       "per view direction. --overwrite replaces a target of that name.",
       {{"overwrite", 0}, {"json", 0}},
       1,
       1,
       [](client::Client* c, const Args& a, const GlobalOptions&) {
         a.ExpectPositional(1, 1);
         proto::TargetInfo t;
         auto s = c->MemorizeTarget(a.positional()[0], a.has("overwrite"), &t);
         if (!s.ok()) return Refused("memorize-target", s);
         if (a.has("json")) {
           std::cout << Json(t) << "\n";
           return kExitOk;
         }
         std::cout << "memorised target '" << t.name() << "': " << FormatPose(t.pose());
         if (t.num_views() > 0) std::cout << " (" << t.num_views() << " view directions)";
         std::cout << "\n";
         return kExitOk;
       }});
  cmds.push_back({"goto",
                  "NAME [--no-wait] [--json]",
                  "Walk to a memorised target or a learned spot until arrival. --no-wait and "
                  "--json as for calibrate.",
                  {{"no-wait", 0}, {"json", 0}},
                  1,
                  1,
                  [](client::Client* c, const Args& a, const GlobalOptions& g) {
                    a.ExpectPositional(1, 1);
                    uint64_t id = 0;
                    auto s = c->StartGoto(a.positional()[0], &id);
                    if (!s.ok()) return Refused("goto", s);
                    if (a.has("no-wait")) return PrintStarted(c, id, a.has("json"));
                    return WaitGoalAndReport(c, id, "goto " + a.positional()[0], g.timeout_s,
                                             a.has("json") ? std::cerr : std::cout, nullptr,
                                             a.has("json"));
                  }});
  cmds.push_back({"cancel",
                  "GOAL_ID",
                  "Cancel a running goal.",
                  {},
                  1,
                  1,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    a.ExpectPositional(1, 1);
                    const uint64_t id = ParseUint(a.positional()[0], "GOAL_ID");
                    auto s = c->CancelGoal(id);
                    if (!s.ok()) return Refused("cancel", s);
                    std::cout << "cancel requested for goal " << id << "\n";
                    return kExitOk;
                  }});
  cmds.push_back(
      {"result",
       "GOAL_ID [--json] [--instance ID]",
       "Show the state or result of one of the daemon's last 64 goals. The exit code is the "
       "goal's: 0 succeeded or still running, 4 aborted, 5 canceled. --instance ID (from "
       "`--no-wait --json`) exits 7 when the daemon has restarted since.",
       {{"json", 0}, {"instance", 1}},
       1,
       1,
       [](client::Client* c, const Args& a, const GlobalOptions&) {
         a.ExpectPositional(1, 1);
         const uint64_t id = ParseUint(a.positional()[0], "GOAL_ID");
         if (auto r = CheckInstance(c, a, id, "result")) return *r;
         proto::GoalInfo info;
         auto s = c->GetGoalResult(id, &info);
         if (s.code == proto::Status::NOT_FOUND) {
           const std::string run = DescribeRun(c);
           return Refused("result", s,
                          run.empty() ? "" : run + "; a goal of an earlier run is gone");
         }
         if (!s.ok()) return Refused("result", s);
         if (a.has("json")) {
           std::cout << Json(info) << "\n";
         } else {
           std::cout << "goal " << info.goal_id() << " (" << proto::GoalInfo::Kind_Name(info.kind())
                     << (info.name().empty() ? "" : " '" + info.name() + "'")
                     << "): " << proto::GoalInfo::State_Name(info.state())
                     << (info.reason().empty() ? "" : ": " + info.reason()) << "\n";
         }
         return ExitCodeForGoal(info.state());
       }});
  cmds.push_back(
      {"wait",
       "GOAL_ID [--json] [--instance ID]",
       "Wait for a goal (e.g. one started with --no-wait) to finish, printing its progress; "
       "exit code and --json as for calibrate, --instance as for result. Ctrl-C cancels it.",
       {{"json", 0}, {"instance", 1}},
       1,
       1,
       [](client::Client* c, const Args& a, const GlobalOptions& g) {
         a.ExpectPositional(1, 1);
         const uint64_t id = ParseUint(a.positional()[0], "GOAL_ID");
         if (auto r = CheckInstance(c, a, id, "wait")) return *r;
         // Subscribe first: then either the goal has finished when asked, or its result
         // event comes.
         auto s = c->Subscribe({proto::SubscribeRequest::GOALS});
         if (!s.ok()) return Refused("wait", s);
         proto::GoalInfo info;
         s = c->GetGoalResult(id, &info);
         if (s.code == proto::Status::NOT_FOUND) {
           const std::string run = DescribeRun(c);
           return Refused("wait", s, run.empty() ? "" : run + "; a goal of an earlier run is gone");
         }
         if (!s.ok()) return Refused("wait", s);
         std::ostream& out = a.has("json") ? std::cerr : std::cout;
         const std::string label = "goal " + std::to_string(id);
         if (info.state() == proto::GoalInfo::SUCCEEDED ||
             info.state() == proto::GoalInfo::CANCELED ||
             info.state() == proto::GoalInfo::ABORTED) {
           std::string lower = proto::GoalInfo::State_Name(info.state());
           for (auto& ch : lower) ch = static_cast<char>(std::tolower(ch));
           out << label << ": " << lower << (info.reason().empty() ? "" : ": " + info.reason())
               << std::endl;
           if (a.has("json")) std::cout << Json(info) << std::endl;
           return ExitCodeForGoal(info.state());
         }
         return WaitGoalAndReport(c, id, label, g.timeout_s, out, nullptr, a.has("json"));
       }});
  cmds.push_back({"clear-fault",
                  "",
                  "Leave the fault state (after the robot is back, e.g. reconnected to the "
                  "robot link) and return to work.",
                  {},
                  0,
                  0,
                  [](client::Client* c, const Args&, const GlobalOptions&) {
                    auto s = c->ClearFault();
                    if (!s.ok()) return Refused("clear-fault", s);
                    std::cout << "fault cleared\n";
                    return kExitOk;
                  }});
  cmds.push_back(
      {"watch",
       "[--json] [--count N] [--topics LIST]",
       "Print live events: bearing (refined +- sigma), SNR and confidence per spot, the pose "
       "with the filtered heading, state changes, goals, and Monte Carlo localization's "
       "particles (a sample of at most 200 after every 5th pose while the position method is "
       "mcl: how many, their weighted mean pose and its spread). LIST is a comma-separated "
       "subset of bearing,pose,state,goals,particles (default all). --json: one JSON document "
       "per event and line, numbers as numbers (a particles event lists every sampled "
       "particle). --count N stops after N events. Ctrl-C stops; so does the global --timeout "
       "SECONDS: exit 0, or 6 when --count N events did not come within it.",
       {{"json", 0}, {"count", 1}, {"topics", 1}},
       0,
       0,
       [](client::Client* c, const Args& a, const GlobalOptions& g) {
         std::vector<proto::SubscribeRequest::Topic> topics;
         std::string list =
             a.has("topics") ? a.values("topics")[0] : "bearing,pose,state,goals,particles";
         std::stringstream ss(list);
         for (std::string t; std::getline(ss, t, ',');) {
           if (t == "bearing")
             topics.push_back(proto::SubscribeRequest::BEARING);
           else if (t == "pose")
             topics.push_back(proto::SubscribeRequest::POSE);
           else if (t == "state")
             topics.push_back(proto::SubscribeRequest::STATE);
           else if (t == "goals")
             topics.push_back(proto::SubscribeRequest::GOALS);
           else if (t == "particles")
             topics.push_back(proto::SubscribeRequest::PARTICLES);
           else
             throw UsageError{"unknown topic '" + t +
                              "' (topics: bearing, pose, state, goals, particles)"};
         }
         const uint64_t count = a.has("count") ? ParseUint(a.values("count")[0], "N") : 0;
         auto s = c->Subscribe(topics);
         if (!s.ok()) return Refused("watch", s);
         const auto deadline = std::chrono::steady_clock::now() +
                               std::chrono::milliseconds(static_cast<int64_t>(g.timeout_s * 1000));
         uint64_t n = 0;
         while (!g_interrupted && (count == 0 || n < count)) {
           if (g.timeout_given && std::chrono::steady_clock::now() >= deadline) {
             if (count == 0) return kExitOk;
             std::cerr << "panoloc: watch: " << n << " of " << count << " events within "
                       << g.timeout_s << " s (--timeout)\n";
             return kExitTimeout;
           }
           proto::Event e;
           if (!c->NextEvent(&e, 250ms)) {
             if (!c->connected()) {
               std::cerr << "panoloc: watch: connection lost\n";
               return kExitConnection;
             }
             continue;
           }
           // A stream: with --json one JSON document per line (JSON Lines).
           std::cout << (a.has("json") ? Json(e) : FormatEvent(e)) << std::endl;
           ++n;
         }
         return kExitOk;
       }});
  cmds.push_back({"export",
                  "NAME FILE [--json]",
                  "Write a spot's model to FILE (a spot file).",
                  {{"json", 0}},
                  2,
                  2,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    a.ExpectPositional(2, 2);
                    std::string bytes;
                    auto s = c->ExportSpot(a.positional()[0], &bytes);
                    if (!s.ok()) return Refused("export", s);
                    std::string error;
                    if (!WriteFileAtomically(a.positional()[1], bytes, &error)) {
                      std::cerr << "panoloc: export: " << error << "\n";
                      return kExitUsage;
                    }
                    if (a.has("json")) {
                      std::cout << nlohmann::json{{"name", a.positional()[0]},
                                                  {"file", a.positional()[1]},
                                                  {"bytes", bytes.size()}}
                                       .dump()
                                << "\n";
                      return kExitOk;
                    }
                    std::cout << "exported spot '" << a.positional()[0] << "' to "
                              << a.positional()[1] << " (" << bytes.size() << " bytes)\n";
                    return kExitOk;
                  }});
  cmds.push_back({"import",
                  "FILE [--name NAME] [--json]",
                  "Store the spot in FILE (from export), under its own name or NAME.",
                  {{"name", 1}, {"json", 0}},
                  1,
                  1,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    a.ExpectPositional(1, 1);
                    std::string bytes;
                    std::string error;
                    const std::string& path = a.positional()[0];
                    if (!ReadFileOrSay(path, kMaxSpotFileBytes, &bytes, &error)) {
                      std::cerr << "panoloc: import: " << error << "\n";
                      return kExitUsage;
                    }
                    proto::SpotInfo info;
                    auto s = c->ImportSpot(bytes, a.has("name") ? a.values("name")[0] : "", &info);
                    if (!s.ok()) {
                      // The daemon does not know the file's name; say it.
                      for (std::string api : {"'uploaded spot file'", "uploaded spot file"}) {
                        for (auto at = s.message.find(api); at != std::string::npos;
                             at = s.message.find(api, at + path.size())) {
                          s.message.replace(at, api.size(), path);
                        }
                      }
                      std::string hint;
                      if (s.code == proto::Status::ALREADY_EXISTS) {
                        hint = "store it under another name with --name NAME";
                      }
                      return Refused("import " + path, s, hint);
                    }
                    if (a.has("json")) {
                      std::cout << Json(info) << "\n";
                      return kExitOk;
                    }
                    std::cout << "imported ";
                    PrintSpot(std::cout, info);
                    return kExitOk;
                  },
                  [](const Args& a) {
                    std::string bytes, error;
                    if (!ReadFileOrSay(a.positional()[0], kMaxSpotFileBytes, &bytes, &error)) {
                      std::cerr << "panoloc: import: " << error << "\n";
                      return kExitUsage;
                    }
                    return kExitOk;
                  }});
  cmds.push_back({"sim",
                  "teleport X Y HEADING_DEG | advance SECONDS | pose  [--json]",
                  "Fake robot only: move the robot without telling its odometry (the paper's "
                  "kidnapping), let SECONDS of robot time pass (the daemon localizing as "
                  "usual; with panolocd --lockstep the only way time passes between goals), "
                  "or print its true pose (world frame). A pose outside the room or inside "
                  "furniture is refused.",
                  {{"json", 0}},
                  1,
                  4,
                  [](client::Client* c, const Args& a, const GlobalOptions&) {
                    a.ExpectPositional(1, 4);
                    const auto& p = a.positional();
                    if (p[0] == "teleport") {
                      a.ExpectPositional(4, 4);
                      auto s = c->SimTeleport(ParseDouble(p[1], "X"), ParseDouble(p[2], "Y"),
                                              ParseDouble(p[3], "HEADING_DEG"));
                      if (!s.ok()) return Refused("sim teleport", s);
                    } else if (p[0] == "advance") {
                      a.ExpectPositional(2, 2);
                      const double seconds = ParseDouble(p[1], "SECONDS");
                      if (!(seconds > 0 && seconds <= 3600)) {
                        throw UsageError{"SECONDS must be in (0, 3600]"};
                      }
                      // At least the robot's real time, with room for a slow machine.
                      const auto wait =
                          std::max(c->default_timeout(),
                                   client::Duration(static_cast<int64_t>(seconds * 10000) + 10000));
                      auto s = c->SimAdvance(seconds, wait);
                      if (!s.ok()) return Refused("sim advance", s);
                    } else if (p[0] != "pose") {
                      throw UsageError{"unknown sim command '" + p[0] + "'"};
                    } else {
                      a.ExpectPositional(1, 1);
                    }
                    proto::SimPose pose;
                    auto s = c->SimTruePose(&pose);
                    if (!s.ok()) return Refused("sim pose", s);
                    if (a.has("json")) {
                      std::cout << Json(pose) << "\n";
                      return kExitOk;
                    }
                    std::cout << std::fixed << std::setprecision(3) << "true pose: x " << pose.x_m()
                              << " m, y " << pose.y_m() << " m, heading "
                              << FormatDeg(pose.heading_deg()) << " (t=" << std::setprecision(2)
                              << pose.time_s() << " s)\n";
                    return kExitOk;
                  }});
  return cmds;
}

const char* kMainUsage =
    "Usage: panoloc [--connect HOST:PORT] [--token TOKEN] [--fingerprint SHA256] [--insecure]\n"
    "               [--timeout SECONDS] COMMAND [ARGS]\n"
    "\n"
    "The command-line client of panolocd.\n"
    "\n"
    "Options:\n"
    "  --connect HOST:PORT  the daemon (default $PANOLOC_CONNECT, else 127.0.0.1:7878)\n"
    "  --token TOKEN        the daemon's token (default $PANOLOC_TOKEN, else the token file in\n"
    "                       $PANOLOC_DATA_DIR or ~/.local/share/panoloc when readable)\n"
    "  --fingerprint SHA256 connect over TLS and accept only the daemon whose certificate has\n"
    "                       this SHA-256 fingerprint (`panolocd token` prints it; default\n"
    "                       $PANOLOC_FINGERPRINT, else, for a daemon beyond loopback, the\n"
    "                       certificate in the data directory when readable)\n"
    "  --insecure           plain TCP to a daemon beyond loopback started with --insecure\n"
    "  --timeout SECONDS    how long to wait for a goal (default 3600); for watch, how long\n"
    "                       to watch (default: until Ctrl-C or --count)\n"
    "  --help               this help; `panoloc COMMAND --help` for a command's\n"
    "\n"
    "Commands:\n";

const char* kExitCodes =
    "\nExit codes:\n"
    "  0  ok (result: the goal succeeded or still runs)\n"
    "  1  usage error, or a FILE that cannot be read or written\n"
    "  2  connection failed, handshake refused or connection lost\n"
    "  3  the daemon refused the request\n"
    "  4  the goal was aborted (demo: verdict FAILURE)\n"
    "  5  the goal was canceled\n"
    "  6  timed out: --timeout ran out waiting for a goal or for watch's --count events, or\n"
    "     no reply in time\n"
    "  7  --instance names an earlier daemon run: the daemon restarted\n";

void PrintMainUsage(std::ostream& out, const std::vector<Command>& cmds) {
  out << kMainUsage;
  for (const auto& c : cmds) {
    out << "  " << std::left << std::setw(16) << c.name << " " << c.usage << "\n";
  }
  out << "  " << std::left << std::setw(16) << "demo"
      << " [--connect HOST:PORT] [--world NAME] ...\n";
  out << "  " << std::left << std::setw(16) << "discover"
      << " [--timeout SECONDS] [--json]  (daemons on the network)\n";
  out << kExitCodes;
}

}  // namespace

}  // namespace panoloc::cli

int main(int argc, char** argv) {
  using namespace panoloc::cli;
  std::signal(SIGPIPE, SIG_IGN);
  const auto cmds = Commands();
  std::vector<std::string> args(argv + 1, argv + argc);
  GlobalOptions g;
  if (const char* env = std::getenv("PANOLOC_CONNECT"); env && *env) {
    try {
      ParseEndpoint(env, &g.host, &g.port);
    } catch (const UsageError& e) {
      std::cerr << "panoloc: PANOLOC_CONNECT: " << e.message << "\n";
      return kExitUsage;
    }
  }
  bool connect_given = false;
  size_t i = 0;
  try {
    for (; i < args.size(); ++i) {
      const std::string& a = args[i];
      if (a == "--help" || a == "-h") {
        PrintMainUsage(std::cout, cmds);
        return kExitOk;
      }
      if (a == "--insecure") {
        g.insecure = true;
        continue;
      }
      if (a == "--connect" || a == "--token" || a == "--timeout" || a == "--fingerprint") {
        if (i + 1 >= args.size()) throw UsageError{"option '" + a + "' needs a value"};
        const std::string& v = args[++i];
        if (a == "--connect") {
          ParseEndpoint(v, &g.host, &g.port);
          connect_given = true;
        } else if (a == "--token") {
          g.token = v;
        } else if (a == "--fingerprint") {
          if (panoloc::client::NormalizeFingerprint(v).empty()) {
            throw UsageError{"--fingerprint '" + v +
                             "' is not a SHA-256 fingerprint: expected 64 hex digits, as "
                             "`panolocd token` prints them"};
          }
          g.fingerprint = v;
        } else {
          g.timeout_s = ParseDouble(v, "--timeout");
          g.timeout_given = true;
        }
        continue;
      }
      if (a.rfind("-", 0) == 0) throw UsageError{"unknown option '" + a + "'"};
      break;
    }
  } catch (const UsageError& e) {
    std::cerr << "panoloc: " << e.message << "\nTry 'panoloc --help'.\n";
    return kExitUsage;
  }
  if (i >= args.size()) {
    PrintMainUsage(std::cerr, cmds);
    return kExitUsage;
  }
  const std::string name = args[i];
  std::vector<std::string> rest(args.begin() + static_cast<std::ptrdiff_t>(i) + 1, args.end());
  const bool wants_help = std::find(rest.begin(), rest.end(), "--help") != rest.end() ||
                          std::find(rest.begin(), rest.end(), "-h") != rest.end();
  InstallInterruptHandler();
  if (name == "demo") {
    if (wants_help) {
      std::cout << kDemoUsage << kExitCodes;
      return kExitOk;
    }
    if (connect_given)
      rest.insert(rest.begin(), {"--connect", g.host + ":" + std::to_string(g.port)});
    return RunDemo(rest, g);
  }
  if (name == "discover")
    return panoloc::client::RunDiscover(rest);  // needs no daemon to connect to
  const Command* cmd = nullptr;
  for (const auto& c : cmds) {
    if (name == c.name) cmd = &c;
  }
  if (!cmd) {
    std::cerr << "panoloc: unknown command '" << name << "'\nTry 'panoloc --help'.\n";
    return kExitUsage;
  }
  if (wants_help) {
    std::cout << "Usage: panoloc " << cmd->name << " " << cmd->usage << "\n\n"
              << cmd->help << "\n"
              << kExitCodes;
    return kExitOk;
  }
  try {
    Args parsed(rest, cmd->flags);
    // Check the command line before connecting (a usage error needs no daemon).
    parsed.ExpectPositional(cmd->min_positional, cmd->max_positional);
    if (cmd->before_connect) {
      if (const int code = cmd->before_connect(parsed); code != kExitOk) return code;
    }
    auto c = ConnectOrReport(g, g.host, g.port, g.token);
    if (!c) return kExitConnection;
    return cmd->run(c.get(), parsed, g);
  } catch (const UsageError& e) {
    std::cerr << "panoloc " << cmd->name << ": " << e.message << "\nUsage: panoloc " << cmd->name
              << " " << cmd->usage << "\n";
    return kExitUsage;
  }
}
