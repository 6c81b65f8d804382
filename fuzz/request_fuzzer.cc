// Fuzz target: the requests of one client session, handled by the daemon's real request
// handling in process. The input's first byte picks the session: 0 (mod 3) as the TCP server
// runs it (the first request must be Hello; its token is checked by the same rule,
// daemon/access.h; bit 2 set: a token is required, as beyond loopback), 1 already handshaken
// with the token, 2 already handshaken with the watch token. The rest is the bytes the client
// sends: frames cut by the server's decoder (the pre-handshake cap until the Hello), Envelopes
// parsed, each request classed and refused as the server does (CheckAccess, Subscribe's
// topics, unknown bodies), and every other request handed to the chain panolocd runs
// (CheckedService -> TeleportGuard -> the engine core) on the fake robot in the world "tiny"
// and a store in a temporary directory (in /dev/shm where it exists) that holds a colour
// table, the spot "home" and the target "desk". After each request the engine takes frames:
// up to kFramesPerRequest while a goal or a memorize runs, at most kFramesPerInput in all, of
// which at most kLocalizingFramesPerInput of plain localizing. At the end of the input the
// engine shuts down, which aborts what is still running.
//
// Every input starts from the same state: the store is a copy of the one made at the first
// input (calibrating, learning and memorizing on the fake robot, about a second), and the
// robot and the engine are made anew. Checked after each input, aborting on failure: every
// request got exactly one reply, with its id; the store passes SQLite's integrity_check and
// lists every record intact; and when no request that changes the library succeeded, the
// database file is byte for byte what it was.
//
// PANOLOC_REQUEST_FUZZER_TRACE=1 prints each request and its reply. With
// PANOLOC_REQUEST_CORPUS=DIR in the environment, the first input also writes the seed
// corpus (fuzz/corpus/request) into DIR.

#include <google/protobuf/stubs/logging.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "daemon/access.h"
#include "daemon/config.h"
#include "daemon/engine_core.h"
#include "daemon/request_checks.h"
#include "daemon/robot.h"
#include "daemon/service.h"
#include "daemon/teleport_guard.h"
#include "proto/api.pb.h"
#include "proto/framing.h"
#include "sim/fake_robot.h"
#include "sim/world.h"
#include "storage/model_store.h"

namespace {

namespace fs = std::filesystem;
using panoloc::daemon::Access;
using panoloc::daemon::EngineCore;
using panoloc::daemon::ReplyFn;
using panoloc::proto::Request;
using panoloc::proto::Status;

// The daemon's defaults (position method "mcl"), with the short calibration and learning of the
// daemon tests so that making the store takes about a second, and a learn's reference heading
// taken after 2 localized frames, so that an input can start one within its frames.
constexpr const char* kConfig = R"(
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false
           reference_min_updates: 2 reference_max_std_deg: 180 }
localization { memorize_frames: 30 memorize_turn_rate_deg_s: 0 }
)";
constexpr int kFramesPerRequest = 2;
constexpr int kFramesPerInput = 8;
constexpr int kLocalizingFramesPerInput = 2;
constexpr int kRequestsPerInput = 64;
const std::string kToken(64, 'a');
const std::string kWatchToken(64, 'b');

// PANOLOC_REQUEST_FUZZER_TRACE=1: each request and its reply on stderr (to follow an input).
bool Trace() {
  static const bool trace = std::getenv("PANOLOC_REQUEST_FUZZER_TRACE") != nullptr;
  return trace;
}

[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "request_fuzzer: %s\n", what.c_str());
  std::abort();
}

// sim::FakeRobot behind the robot seam, as panolocd's fake-robot backend (daemon/sim_robot.cc).
class FuzzRobot : public panoloc::daemon::Robot, public panoloc::daemon::SimulatorControl {
 public:
  FuzzRobot(std::shared_ptr<const panoloc::sim::World> world, panoloc::sim::Pose2 start)
      : robot_(std::move(world), panoloc::sim::FakeRobotOptions{}, start) {}
  std::string Describe() const override { return "sim:tiny"; }
  panoloc::core::CameraIntrinsics intrinsics() const override {
    return robot_.options().intrinsics;
  }
  panoloc::core::HeadGeometry head_geometry() const override {
    return robot_.options().geometry.head;
  }
  double readout_time_s() const override { return robot_.options().readout_time_s; }
  double frame_period_s() const override { return 1.0 / robot_.options().frame_rate_hz; }
  panoloc::daemon::RobotFrame NextFrame() override {
    panoloc::sim::SimFrame f = robot_.Step();
    panoloc::daemon::RobotFrame out;
    out.time_s = f.time_s;
    out.image = std::move(f.image);
    out.joints = f.joints;
    out.odometry = {f.odometry.x, f.odometry.y, f.odometry.heading};
    return out;
  }
  void SetHead(const panoloc::daemon::HeadCommand& c) override {
    robot_.SetHeadTarget(c.pan, c.tilt, c.neck_tilt);
  }
  void SetBody(const panoloc::daemon::BodyCommand& c) override {
    robot_.SetWalk(c.forward_m_s, c.turn_rate_rad_s);
  }
  void SetCamera(const panoloc::daemon::CameraSettings& s) override {
    robot_.SetCameraSetting({s.gain, s.shutter});
  }
  SimulatorControl* simulator() override { return this; }
  panoloc::daemon::TruePose GetTruePose() const override {
    const panoloc::sim::Pose2 p = robot_.true_pose();
    return {p.x, p.y, p.heading};
  }
  void Teleport(const panoloc::daemon::TruePose& pose) override {
    robot_.Teleport({pose.x, pose.y, pose.heading});
  }
  std::string WhyCannotStand(const panoloc::daemon::TruePose& pose) const override {
    return robot_.WhyCannotStand({pose.x, pose.y, pose.heading});
  }

 private:
  panoloc::sim::FakeRobot robot_;
};

// The engine core as the innermost Service (the daemon's thread shell, daemon/engine.h, queues
// the same calls onto its thread).
class CoreService : public panoloc::daemon::Service {
 public:
  explicit CoreService(EngineCore* core) : core_(core) {}
  void Handle(uint64_t session_id, const Request& request, ReplyFn reply) override {
    core_->Execute(session_id, request, std::move(reply));
  }

 private:
  EngineCore* core_;
};

// Encodes every event as the server would send it, and drops it.
class EncodingSink : public panoloc::daemon::EventSink {
 public:
  void Publish(panoloc::proto::Event event, uint64_t) override {
    panoloc::proto::Envelope env;
    *env.mutable_event() = std::move(event);
    (void)panoloc::wire::EncodeFrame(env);
  }
};

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void WriteBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
  if (!out.flush()) Fail("cannot write " + path.string());
}

// One engine on a store, the robot and the request chain of panolocd.
struct Engine {
  Engine(const panoloc::daemon::EngineOptions& options,
         std::shared_ptr<const panoloc::sim::World> world, panoloc::sim::Pose2 start,
         const std::string& db_path, const std::string& data_dir) {
    auto robot_owned = std::make_unique<FuzzRobot>(std::move(world), start);
    robot = robot_owned.get();
    panoloc::storage::ModelStore::Options store_options;
    store_options.reserve_bytes = 0;
    auto store = panoloc::storage::ModelStore::Open(db_path, store_options);
    if (!store.ok()) Fail("cannot open the store: " + store.status().ToString());
    core = std::make_unique<EngineCore>(options, std::move(robot_owned), std::move(store).value(),
                                        &sink, [] { return int64_t{1700000000000000}; });
    if (std::string error = core->Load(); !error.empty()) Fail("cannot load the engine: " + error);
    service = std::make_unique<CoreService>(core.get());
    guard = std::make_unique<panoloc::daemon::TeleportGuard>(service.get(), robot);
    checked = std::make_unique<panoloc::daemon::CheckedService>(guard.get(), data_dir);
  }
  // Runs `request` through the chain; the reply, when it came before returning.
  std::optional<panoloc::proto::Reply> Call(const Request& request) {
    std::optional<panoloc::proto::Reply> reply;
    checked->Handle(1, request, [&](panoloc::proto::Reply r) { reply = std::move(r); });
    return reply;
  }
  // Steps until nothing is running (at most `max_frames`).
  void RunWhileBusy(int max_frames) {
    for (int i = 0; i < max_frames && core->Busy(); ++i) core->Step();
  }

  EncodingSink sink;
  FuzzRobot* robot = nullptr;
  std::unique_ptr<EngineCore> core;
  std::unique_ptr<CoreService> service;
  std::unique_ptr<panoloc::daemon::TeleportGuard> guard;
  std::unique_ptr<panoloc::daemon::CheckedService> checked;
};

void WriteSeedCorpus(const fs::path& dir, const std::string& spot_file);

struct Fixture {
  fs::path dir;
  std::string db_path;
  std::string pristine;  // the database file every input starts from
  panoloc::daemon::EngineOptions options;
  std::shared_ptr<const panoloc::sim::World> world;
  panoloc::sim::Pose2 start;

  Fixture() {
    // In memory where there is a tmpfs: the store syncs every commit (synchronous = FULL).
    std::error_code ec;
    const fs::path base =
        fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    std::string tmpl = (base / "panoloc-request-fuzzer-XXXXXX").string();
    if (::mkdtemp(tmpl.data()) == nullptr) Fail("cannot make a temporary directory");
    dir = tmpl;
    db_path = (dir / "models.db").string();
    panoloc::daemon::DaemonSettings settings;
    if (std::string e = panoloc::daemon::ApplyConfigText(kConfig, "request_fuzzer", &settings);
        !e.empty()) {
      Fail(e);
    }
    options = settings.engine;
    world = panoloc::sim::BuiltinWorld("tiny");
    if (auto pose = world->FindPose("start")) {
      start = {pose->x_m, pose->y_m, pose->heading_rad};
    } else {
      const Eigen::Vector2d c = 0.5 * (world->min_corner() + world->max_corner());
      start = {c.x(), c.y(), 0.0};
    }
    std::string spot_file;
    {
      Engine engine(options, world, start, db_path, dir.string());
      Request r;
      r.set_id(1);
      r.mutable_start_goal()->mutable_calibrate();
      Expect(engine, r, "calibrate");
      engine.RunWhileBusy(20000);
      r.Clear();
      r.set_id(2);
      r.mutable_start_goal()->mutable_learn_spot()->set_name("home");
      Expect(engine, r, "learn_spot");
      engine.RunWhileBusy(20000);
      r.Clear();
      r.set_id(3);
      r.mutable_memorize_target()->set_name("desk");
      std::optional<panoloc::proto::Reply> memorized;
      engine.checked->Handle(1, r, [&](panoloc::proto::Reply reply) { memorized = reply; });
      engine.RunWhileBusy(20000);
      if (!memorized || memorized->status().code() != Status::OK) {
        Fail("memorize_target failed: " + (memorized ? memorized->DebugString() : "no reply"));
      }
      r.Clear();
      r.set_id(4);
      r.mutable_export_spot()->set_name("home");
      spot_file = Expect(engine, r, "export_spot").export_spot().file();
      engine.core->Shutdown("store made");
    }
    pristine = ReadBytes(db_path);
    if (pristine.empty()) Fail("the store is empty");
    if (const char* out = std::getenv("PANOLOC_REQUEST_CORPUS")) WriteSeedCorpus(out, spot_file);
  }
  ~Fixture() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }

  static panoloc::proto::Reply Expect(Engine& engine, const Request& r, const char* what) {
    auto reply = engine.Call(r);
    if (!reply || reply->status().code() != Status::OK) {
      Fail(std::string(what) + " failed: " + (reply ? reply->DebugString() : "no reply"));
    }
    return *reply;
  }

  void ResetStore() const {
    std::error_code ec;
    fs::remove(db_path + "-wal", ec);
    fs::remove(db_path + "-shm", ec);
    WriteBytes(db_path, pristine);
  }

  // SQLite's own check of the file, and every record reads back.
  void CheckStore() const {
    sqlite3* db = nullptr;
    if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      Fail("the store does not open: " + std::string(sqlite3_errmsg(db)));
    }
    sqlite3_stmt* stmt = nullptr;
    std::string result;
    if (sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &stmt, nullptr) == SQLITE_OK &&
        sqlite3_step(stmt) == SQLITE_ROW) {
      result = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
    }
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    if (result != "ok") Fail("integrity_check: " + result);
    panoloc::storage::ModelStore::Options store_options;
    store_options.reserve_bytes = 0;
    auto store = panoloc::storage::ModelStore::Open(db_path, store_options);
    if (!store.ok()) Fail("the store does not reopen: " + store.status().ToString());
    auto spots = (*store)->ListSpots();
    auto targets = (*store)->ListTargets();
    if (!spots.ok() || !spots->corrupt.empty() || !targets.ok() || !targets->corrupt.empty()) {
      Fail("the store lists a corrupt record");
    }
  }
};

// The server's handling of one session (daemon/server.cc, Session::HandleRequest) in front of
// the service chain.
class Session {
 public:
  Session(Engine* engine, uint8_t mode) : engine_(engine) {
    switch (mode % 3) {
      case 0:
        handshaken_ = false;
        require_token_ = (mode & 4) != 0;
        break;
      case 1:
        break;
      case 2:
        access_ = Access::kReadOnly;
        break;
    }
  }
  bool handshaken() const { return handshaken_; }
  bool closed() const { return closed_; }
  bool changed_library() const { return changed_library_; }
  int pending() const { return pending_; }

  void Handle(const Request& request) {
    if (Trace()) {
      std::fprintf(stderr, "request_fuzzer: request %llu %s\n",
                   static_cast<unsigned long long>(request.id()),
                   panoloc::daemon::RequestName(request.body_case()).c_str());
    }
    if (!handshaken_) {
      if (request.body_case() != Request::kHello) {
        Local("UNAUTHENTICATED, closed (no Hello)");
        closed_ = true;
        return;
      }
      if (request.hello().api_major() != panoloc::daemon::kApiMajor) {
        Local("FAILED_PRECONDITION, closed (API version)");
        closed_ = true;
        return;
      }
      switch (panoloc::daemon::CheckToken(request.hello().token(), kToken, kWatchToken,
                                          require_token_)) {
        case panoloc::daemon::TokenCheck::kMissingToken:
        case panoloc::daemon::TokenCheck::kWrongToken:
          Local("UNAUTHENTICATED, closed (token)");
          closed_ = true;
          return;
        case panoloc::daemon::TokenCheck::kReadOnly:
          access_ = Access::kReadOnly;
          break;
        case panoloc::daemon::TokenCheck::kFull:
          break;
      }
      handshaken_ = true;
      Local(access_ == Access::kReadOnly ? "OK (read-only)" : "OK");
      return;
    }
    if (!panoloc::daemon::CheckAccess(access_, request).empty()) {
      Local("PERMISSION_DENIED");
      return;
    }
    switch (request.body_case()) {
      case Request::kHello:
      case Request::kSubscribe:  // answered by the server (topics checked, nothing else)
      case Request::BODY_NOT_SET:
        Local("answered by the server");
        return;
      default:
        break;
    }
    const bool mutating =
        panoloc::daemon::ClassOf(request.body_case()) == panoloc::daemon::RequestClass::kMutating;
    ++pending_;
    auto answered = std::make_shared<bool>(false);
    const uint64_t id = request.id();
    engine_->checked->Handle(1, request, [this, answered, id, mutating](panoloc::proto::Reply r) {
      if (*answered) Fail("a request was answered twice: " + r.DebugString());
      *answered = true;
      --pending_;
      if (r.id() != id || !r.has_status()) Fail("a reply without its id: " + r.DebugString());
      if (mutating && r.status().code() == Status::OK) changed_library_ = true;
      if (Trace()) {
        std::fprintf(
            stderr, "request_fuzzer: reply %llu %s %s\n", static_cast<unsigned long long>(id),
            panoloc::daemon::StatusCodeName(r.status().code()), r.status().message().c_str());
      }
      panoloc::proto::Envelope env;
      *env.mutable_reply() = std::move(r);
      (void)panoloc::wire::EncodeFrame(env);
    });
  }

 private:
  // A reply the server gives itself.
  static void Local(const char* what) {
    if (Trace()) std::fprintf(stderr, "request_fuzzer: reply %s\n", what);
  }

  Engine* engine_;
  bool handshaken_ = true;
  bool require_token_ = false;
  bool closed_ = false;
  Access access_ = Access::kFull;
  bool changed_library_ = false;
  int pending_ = 0;
};

// --- The seed corpus.

std::string Frame(Request request, uint64_t id) {
  request.set_id(id);
  panoloc::proto::Envelope env;
  *env.mutable_request() = std::move(request);
  return panoloc::wire::EncodeFrame(env);
}

void WriteSeedCorpus(const fs::path& dir, const std::string& spot_file) {
  fs::create_directories(dir);
  auto hello = [](const std::string& token) {
    Request r;
    r.mutable_hello()->set_api_major(panoloc::daemon::kApiMajor);
    r.mutable_hello()->set_api_minor(panoloc::daemon::kApiMinor);
    r.mutable_hello()->set_client_name("fuzz");
    if (!token.empty()) r.mutable_hello()->set_token(token);
    return r;
  };
  auto status = [] {
    Request r;
    r.mutable_get_status();
    return r;
  };
  auto make = [](auto fill) {
    Request r;
    fill(r);
    return r;
  };
  auto write = [&](const std::string& name, uint8_t mode, const std::vector<Request>& requests) {
    std::string bytes(1, static_cast<char>(mode));
    uint64_t id = 1;
    for (const Request& r : requests) bytes += Frame(r, id++);
    WriteBytes(dir / name, bytes);
  };
  const Request subscribe = make([](Request& r) {
    for (int t = 1; t <= 5; ++t)
      r.mutable_subscribe()->add_topics(static_cast<panoloc::proto::SubscribeRequest::Topic>(t));
  });
  write("hello_status", 0,
        {hello(""), status(), subscribe, make([](Request& r) { r.mutable_list_spots(); }),
         make([](Request& r) { r.mutable_list_targets(); }),
         make([](Request& r) { r.mutable_get_goal_result()->set_goal_id(1); })});
  write("hello_token_required", 4, {hello(kToken), status()});
  write("hello_watch_token_forget", 0,
        {hello(kWatchToken), make([](Request& r) { r.mutable_forget_spot()->set_name("home"); }),
         status()});
  write("hello_wrong_token", 4, {hello(std::string(64, 'c')), make([](Request& r) {
                                   r.mutable_forget_spot()->set_name("home");
                                 })});
  write("no_hello", 0, {make([](Request& r) { r.mutable_forget_spot()->set_name("home"); })});
  write("go_to_target", 1,
        {make([](Request& r) { r.mutable_start_goal()->mutable_go_to()->set_name("desk"); }),
         status(), make([](Request& r) { r.mutable_cancel_goal()->set_goal_id(1); })});
  write("go_to_spot", 1,
        {make([](Request& r) { r.mutable_start_goal()->mutable_go_to()->set_name("home"); })});
  // Two requests first: the learn needs localized frames for its reference heading.
  write("learn_spot", 1, {status(), status(), make([](Request& r) {
                            auto* learn = r.mutable_start_goal()->mutable_learn_spot();
                            learn->set_name("door");
                            learn->mutable_position()->set_x_m(0.4);
                            learn->mutable_position()->set_y_m(-0.3);
                          })});
  write("calibrate", 1, {make([](Request& r) { r.mutable_start_goal()->mutable_calibrate(); })});
  write("rename_forget", 1,
        {make([](Request& r) {
           r.mutable_rename_spot()->set_name("home");
           r.mutable_rename_spot()->set_new_name("hall");
         }),
         make([](Request& r) {
           r.mutable_rename_target()->set_name("desk");
           r.mutable_rename_target()->set_new_name("table");
         }),
         make([](Request& r) { r.mutable_forget_target()->set_name("table"); }),
         make([](Request& r) { r.mutable_forget_spot()->set_name("hall"); }), status()});
  write("export_import", 1,
        {make([](Request& r) { r.mutable_export_spot()->set_name("home"); }), make([&](Request& r) {
           r.mutable_import_spot()->set_file(spot_file);
           r.mutable_import_spot()->set_name("copy");
         }),
         make([](Request& r) { r.mutable_list_spots(); })});
  write("memorize", 1, {make([](Request& r) {
          r.mutable_memorize_target()->set_name("desk");
          r.mutable_memorize_target()->set_overwrite(true);
        })});
  write("teleport", 1,
        {make([](Request& r) {
           r.mutable_sim_teleport()->set_x_m(0.3);
           r.mutable_sim_teleport()->set_y_m(0.2);
           r.mutable_sim_teleport()->set_heading_deg(90);
         }),
         make([](Request& r) { r.mutable_sim_true_pose(); }),
         make([](Request& r) { r.mutable_clear_fault(); }), status()});
  write("sim_advance", 1,
        {make([](Request& r) { r.mutable_sim_advance()->set_seconds(0.05); }),
         make([](Request& r) { r.mutable_sim_advance()->set_seconds(10); })});
  write("watch_token_session", 2,
        {status(), make([](Request& r) { r.mutable_export_spot()->set_name("home"); }),
         make([](Request& r) { r.mutable_start_goal()->mutable_calibrate(); }),
         make([](Request& r) { r.mutable_list_targets(); })});
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // protobuf's line about every string that is not UTF-8 (the daemon rate-limits them).
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);
  (void)quiet;
  static Fixture* fixture = new Fixture();  // kept to the end: its directory is removed at exit
  static const int cleanup = std::atexit([] { delete fixture; });
  (void)cleanup;
  if (size == 0) return 0;

  fixture->ResetStore();
  bool changed = false;
  {
    Engine engine(fixture->options, fixture->world, fixture->start, fixture->db_path,
                  fixture->dir.string());
    Session session(&engine, data[0]);
    panoloc::wire::FrameDecoder decoder(session.handshaken() ? panoloc::wire::kMaxFrameBytes
                                                             : 4096);
    int frames = 0;
    int localizing_frames = 0;
    int requests = 0;
    size_t pos = 1;
    while (pos < size && !session.closed() && requests < kRequestsPerInput) {
      size_t used = 0;
      const auto result = decoder.Feed(data + pos, size - pos, &used);
      pos += used;
      if (result != panoloc::wire::FrameDecoder::Result::kFrame) break;  // the server closes
      panoloc::proto::Envelope env;
      if (!env.ParseFromString(decoder.payload())) {
        if (!session.handshaken()) break;  // a bad first frame closes the session
        continue;
      }
      if (!env.has_request()) {
        if (!session.handshaken()) break;
        continue;
      }
      ++requests;
      const bool was_handshaken = session.handshaken();
      session.Handle(env.request());
      if (!was_handshaken && session.handshaken()) {
        decoder.set_max_frame_bytes(panoloc::wire::kMaxFrameBytes);
      }
      // A running goal or memorize gets kFramesPerRequest frames; plain localizing (which only
      // the learn's reference heading needs from an input) kLocalizingFramesPerInput in all.
      for (int i = 0; i < kFramesPerRequest && frames < kFramesPerInput; ++i) {
        if (!engine.core->Busy() &&
            (localizing_frames >= kLocalizingFramesPerInput || !engine.core->WantsFrames())) {
          break;
        }
        if (!engine.core->Busy()) ++localizing_frames;
        engine.core->Step();
        ++frames;
      }
    }
    engine.core->Shutdown("end of the fuzz input");
    if (session.pending() != 0) Fail("a request was never answered");
    changed = session.changed_library();
  }
  if (!changed) {
    if (ReadBytes(fixture->db_path) != fixture->pristine) {
      Fail("the store changed, though no request that changes it succeeded");
    }
  } else {
    fixture->CheckStore();
  }
  return 0;
}
