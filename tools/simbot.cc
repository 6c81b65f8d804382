// panoloc-simbot: the fake robot (sim::FakeRobot) in its own process, speaking the robot link
// (proto/link.proto, docs/robots.md) to a panolocd started with --robot link:ADDR:PORT.

#include <openssl/ssl.h>
#include <openssl/x509.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/stream.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/write.hpp>
#include <boost/program_options.hpp>
#include <csignal>
#include <cstdlib>
#include <deque>
#include <iostream>
#include <memory>
#include <string>

#include "client/fingerprint.h"
#include "daemon/config.h"
#include "daemon/link_codec.h"
#include "daemon/robot.h"
#include "proto/framing.h"
#include "proto/link.pb.h"
#include "sim/fake_robot.h"

namespace po = boost::program_options;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using namespace panoloc;

namespace {

constexpr int kExitOk = 0;
constexpr int kExitUsage = 1;
constexpr int kExitRefused = 2;  // the daemon refused the robot (the reason is printed)
constexpr int kExitLost = 3;     // with --once: the connection failed or dropped

const char* kUsage =
    "Usage: panoloc-simbot WORLD --connect HOST:PORT [OPTIONS]\n"
    "\n"
    "The fake robot of the simulator in WORLD (a built-in world or a world file), as a separate\n"
    "process that connects to panolocd's robot link (panolocd --robot link:ADDR:PORT) and\n"
    "speaks the link protocol (docs/robots.md). It connects again whenever the link drops, and\n"
    "stops walking while it is down.\n"
    "\n";

struct Settings {
  daemon::SimRobotOptions sim;
  std::string host;
  uint16_t port = 0;
  std::string name = "simbot";
  std::string token;
  std::string fingerprint;  // 64 hex digits when the link is TLS with a pinned certificate
  bool insecure = false;    // plain TCP to a link beyond loopback
  link::PixelFormat format = link::PIXEL_FORMAT_YCBCR444;
  int jpeg_quality = 90;
  bool free_run = false;
  bool once = false;
  bool log_commands = false;
  int64_t stall_after = -1;      // stop sending frames after this many (tests)
  int64_t bad_frame_after = -1;  // send one truncated frame after this many (tests)
};

class SimBot {
 public:
  SimBot(asio::io_context& io, Settings settings, std::unique_ptr<daemon::Robot> robot)
      : io_(io),
        s_(std::move(settings)),
        robot_(std::move(robot)),
        socket_(io),
        retry_(io),
        frame_timer_(io),
        tls_context_(asio::ssl::context::tls_client) {
    SSL_CTX_set_min_proto_version(tls_context_.native_handle(), TLS1_3_VERSION);
    // The daemon's certificate is self-signed: it is checked against the pinned fingerprint.
    tls_context_.set_verify_mode(asio::ssl::verify_none);
  }

  int exit_code() const { return exit_code_; }

  void Connect() {
    tcp::resolver resolver(io_);
    boost::system::error_code ec;
    auto endpoints = resolver.resolve(s_.host, std::to_string(s_.port), ec);
    if (ec) return Lost("cannot resolve " + s_.host + ": " + ec.message());
    asio::async_connect(
        socket_, endpoints, [this](const boost::system::error_code& cec, const tcp::endpoint&) {
          if (cec) return Lost("cannot connect: " + cec.message());
          boost::system::error_code ignored;
          socket_.set_option(tcp::no_delay(true), ignored);
          decoder_ = wire::FrameDecoder();
          // The last connection's TLS stream, kept until its aborted
          // operations have completed.
          retired_tls_ = std::move(tls_);
          const auto remote = socket_.remote_endpoint(ignored);
          const auto a = remote.address();
          const bool loopback =
              !ignored && (a.is_loopback() || (a.is_v6() && a.to_v6().is_v4_mapped() &&
                                               a.to_v6().to_v4().is_loopback()));
          if (s_.fingerprint.empty() && (loopback || s_.insecure)) {
            SendHello();
            Read();
            return;
          }
          if (s_.fingerprint.empty()) {
            std::cerr << "panoloc-simbot: " << s_.host << ":" << s_.port
                      << " is beyond loopback, where the link speaks TLS: give "
                         "--fingerprint (`panolocd token` on the daemon's "
                         "machine prints it), or --insecure for a daemon started "
                         "with --insecure\n";
            exit_code_ = kExitUsage;
            return Shutdown();
          }
          Handshake();
        });
  }

  void Shutdown() {
    stopping_ = true;
    robot_->SetBody({});
    boost::system::error_code ignored;
    retry_.cancel();
    frame_timer_.cancel();
    socket_.close(ignored);
    io_.stop();
  }

 private:
  template <typename F>
  void WithStream(F&& f) {
    if (tls_) {
      f(*tls_);
    } else {
      f(socket_);
    }
  }

  void Handshake() {
    tls_ = std::make_unique<asio::ssl::stream<tcp::socket&>>(socket_, tls_context_);
    tls_->async_handshake(
        asio::ssl::stream_base::client, [this](const boost::system::error_code& ec) {
          if (ec) return Lost("TLS handshake failed: " + ec.message());
          std::string got;
          if (X509* cert = SSL_get1_peer_certificate(tls_->native_handle())) {
            unsigned char* der = nullptr;
            const int n = i2d_X509(cert, &der);
            if (n > 0) got = client::FingerprintOfDer(der, static_cast<size_t>(n));
            OPENSSL_free(der);
            X509_free(cert);
          }
          if (got != s_.fingerprint) {
            std::cerr << "panoloc-simbot: the certificate of " << s_.host << ":" << s_.port
                      << " has SHA-256 fingerprint " << (got.empty() ? "(none)" : got)
                      << ", expected " << s_.fingerprint
                      << ": not the daemon that was pinned, or its key was replaced; not "
                         "connecting\n";
            exit_code_ = kExitRefused;
            return Shutdown();
          }
          SendHello();
          Read();
        });
  }

  void Lost(const std::string& why) {
    if (stopping_) return;
    boost::system::error_code ignored;
    socket_.close(ignored);
    frame_timer_.cancel();
    out_.clear();
    writing_ = false;
    // The safety rule of the link: no walking without the daemon.
    robot_->SetBody({});
    if (welcomed_ || !said_waiting_) std::cerr << "panoloc-simbot: " << why << "\n";
    if (s_.once) {
      exit_code_ = kExitLost;
      return Shutdown();
    }
    if (!welcomed_ && !said_waiting_) {
      std::cerr << "panoloc-simbot: waiting for panolocd at " << s_.host << ":" << s_.port << "\n";
      said_waiting_ = true;
    }
    welcomed_ = false;
    retry_.expires_after(std::chrono::milliseconds(200));
    retry_.async_wait([this](const boost::system::error_code& ec) {
      if (!ec && !stopping_) Connect();
    });
  }

  void SendHello() {
    const sim::FakeRobotOptions defaults;
    link::RobotMessage m;
    auto* h = m.mutable_hello();
    h->set_link_version(link::kLinkVersion);
    h->set_robot_name(s_.name);
    h->set_token(s_.token);
    auto* c = h->mutable_camera();
    const auto in = robot_->intrinsics();
    c->set_width(in.width);
    c->set_height(in.height);
    c->set_horizontal_fov_deg(in.horizontal_fov_deg);
    c->set_pixel_format(s_.format);
    c->set_frame_period_s(robot_->frame_period_s());
    c->set_readout_time_s(robot_->readout_time_s());
    c->set_gain_levels(3);
    c->set_shutter_levels(3);
    const auto& lim = defaults.joint_limits;
    auto joint = [&](const char* name, double lo, double hi, double speed) {
      auto* j = h->add_joints();
      j->set_name(name);
      j->set_min_rad(lo);
      j->set_max_rad(hi);
      j->set_max_speed_rad_s(speed);
    };
    joint("head_pan", lim.pan_min, lim.pan_max, lim.pan_speed);
    joint("head_tilt", lim.head_tilt_min, lim.head_tilt_max, lim.tilt_speed);
    joint("neck_tilt", lim.neck_tilt_min, lim.neck_tilt_max, lim.tilt_speed);
    const auto& g = defaults.geometry.head;
    auto* mount = h->mutable_mount();
    mount->mutable_neck_pivot()->set_x(g.neck_pivot.x());
    mount->mutable_neck_pivot()->set_y(g.neck_pivot.y());
    mount->mutable_neck_pivot()->set_z(g.neck_pivot.z());
    mount->set_neck_length_m(g.neck_length_m);
    mount->mutable_camera_in_head()->set_x(g.camera_in_head.x());
    mount->mutable_camera_in_head()->set_y(g.camera_in_head.y());
    mount->mutable_camera_in_head()->set_z(g.camera_in_head.z());
    h->set_frames_on_request(!s_.free_run);
    h->set_simulated(true);
    const daemon::TruePose p = robot_->simulator()->GetTruePose();
    h->mutable_true_pose()->set_x_m(p.x);
    h->mutable_true_pose()->set_y_m(p.y);
    h->mutable_true_pose()->set_heading_rad(p.heading);
    Send(m);
  }

  void Send(const link::RobotMessage& m) {
    out_.push_back(wire::EncodeFrame(m));
    if (!writing_) WriteNext();
  }

  void WriteNext() {
    if (out_.empty()) {
      writing_ = false;
      return;
    }
    writing_ = true;
    WithStream([this](auto& stream) {
      asio::async_write(stream, asio::buffer(out_.front()),
                        [this](const boost::system::error_code& ec, size_t) {
                          if (ec) return Lost("link lost while sending: " + ec.message());
                          out_.pop_front();
                          WriteNext();
                        });
    });
  }

  void Read() {
    WithStream([this](auto& stream) { ReadFrom(stream); });
  }

  template <typename Stream>
  void ReadFrom(Stream& stream) {
    stream.async_read_some(
        asio::buffer(buffer_), [this](const boost::system::error_code& ec, size_t n) {
          if (ec) {
            return Lost(ec == asio::error::eof || ec == asio::ssl::error::stream_truncated
                            ? "panolocd closed the link"
                            : "link lost: " + ec.message());
          }
          size_t offset = 0;
          while (offset < n) {
            size_t used = 0;
            const auto r = decoder_.Feed(buffer_.data() + offset, n - offset, &used);
            offset += used;
            if (r == wire::FrameDecoder::Result::kNeedMore) break;
            if (r != wire::FrameDecoder::Result::kFrame)
              return Lost("malformed message from panolocd");
            link::DaemonMessage m;
            if (!m.ParseFromString(decoder_.payload()))
              return Lost("malformed message from panolocd");
            if (!Handle(m)) return;
          }
          Read();
        });
  }

  // False when the connection is done.
  bool Handle(const link::DaemonMessage& m) {
    switch (m.message_case()) {
      case link::DaemonMessage::kWelcome:
        welcomed_ = true;
        said_waiting_ = false;
        std::cerr << "panoloc-simbot: connected to " << m.welcome().daemon_version() << " at "
                  << s_.host << ":" << s_.port << "\n";
        if (s_.free_run) ScheduleFrame();
        return true;
      case link::DaemonMessage::kRefused:
        std::cerr << "panoloc-simbot: refused: " << m.refused().reason() << "\n";
        exit_code_ = kExitRefused;
        Shutdown();
        return false;
      case link::DaemonMessage::kHead:
        Log("head", m.head().head_pan(), m.head().head_tilt(), m.head().neck_tilt());
        robot_->SetHead({m.head().head_pan(), m.head().head_tilt(), m.head().neck_tilt()});
        return true;
      case link::DaemonMessage::kBody:
        Log("body", m.body().forward_m_s(), m.body().turn_rate_rad_s());
        robot_->SetBody({m.body().forward_m_s(), m.body().turn_rate_rad_s()});
        return true;
      case link::DaemonMessage::kCamera:
        Log("camera", m.camera().gain(), m.camera().shutter());
        robot_->SetCamera(
            {static_cast<int>(m.camera().gain()), static_cast<int>(m.camera().shutter())});
        return true;
      case link::DaemonMessage::kFrameRequest:
        SendFrame();
        return true;
      case link::DaemonMessage::kSimTeleport: {
        const auto& p = m.sim_teleport().pose();
        Log("teleport", p.x_m(), p.y_m(), p.heading_rad());
        robot_->simulator()->Teleport({p.x_m(), p.y_m(), p.heading_rad()});
        return true;
      }
      default:
        std::cerr << "panoloc-simbot: ignoring a message of unknown type\n";
        return true;
    }
  }

  template <typename... T>
  void Log(const char* what, T... values) {
    if (!s_.log_commands) return;
    std::cout << what;
    ((std::cout << ' ' << values), ...);
    std::cout << std::endl;
  }

  void ScheduleFrame() {
    frame_timer_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(robot_->frame_period_s())));
    frame_timer_.async_wait([this](const boost::system::error_code& ec) {
      if (ec || !welcomed_) return;
      SendFrame();
      ScheduleFrame();
    });
  }

  void SendFrame() {
    if (s_.stall_after >= 0 && sent_ >= s_.stall_after) return;
    daemon::RobotFrame f = robot_->NextFrame();
    link::RobotMessage m;
    auto* lf = m.mutable_frame();
    lf->set_sequence(++sequence_);
    lf->set_capture_time_s(f.time_s);
    lf->set_width(static_cast<uint32_t>(f.image.width));
    lf->set_height(static_cast<uint32_t>(f.image.height));
    lf->set_pixel_format(s_.format);
    if (std::string e = link::EncodeImage(f.image, s_.format, s_.jpeg_quality, lf->mutable_data());
        !e.empty()) {
      std::cerr << "panoloc-simbot: " << e << "\n";
    }
    if (s_.bad_frame_after >= 0 && sent_ == s_.bad_frame_after) lf->mutable_data()->resize(100);
    *lf->mutable_joints() = link::ToLink(f.joints, f.time_s);
    auto* o = lf->mutable_odometry();
    o->set_time_s(f.time_s);
    o->set_x_m(f.odometry.x);
    o->set_y_m(f.odometry.y);
    o->set_heading_rad(f.odometry.heading);
    const daemon::TruePose p = robot_->simulator()->GetTruePose();
    lf->mutable_true_pose()->set_x_m(p.x);
    lf->mutable_true_pose()->set_y_m(p.y);
    lf->mutable_true_pose()->set_heading_rad(p.heading);
    ++sent_;
    Send(m);
  }

  asio::io_context& io_;
  Settings s_;
  std::unique_ptr<daemon::Robot> robot_;
  tcp::socket socket_;
  asio::steady_timer retry_;
  asio::steady_timer frame_timer_;
  asio::ssl::context tls_context_;
  std::unique_ptr<asio::ssl::stream<tcp::socket&>> tls_;
  std::unique_ptr<asio::ssl::stream<tcp::socket&>> retired_tls_;
  wire::FrameDecoder decoder_;
  std::array<uint8_t, 16 * 1024> buffer_;
  std::deque<std::string> out_;
  bool writing_ = false;
  bool welcomed_ = false;
  bool said_waiting_ = false;
  bool stopping_ = false;
  uint64_t sequence_ = 0;
  int64_t sent_ = 0;
  int exit_code_ = kExitOk;
};

int Usage(const std::string& error) {
  std::cerr << "panoloc-simbot: " << error << "\nTry 'panoloc-simbot --help'.\n";
  return kExitUsage;
}

}  // namespace

int main(int argc, char** argv) {
  po::options_description opts("Options");
  opts.add_options()("help,h", "show this help and exit")(
      "connect", po::value<std::string>(), "HOST:PORT of panolocd's robot link (required)")(
      "seed", po::value<uint32_t>(), "seed of the fake robot's noise (default 1)")(
      "start", po::value<std::vector<double>>()->multitoken(),
      "start pose X Y HEADING_DEG in the world (default: the world's pose 'start')")(
      "format", po::value<std::string>(), "pixel format: yuv444 (default), yuv422 or jpeg")(
      "jpeg-quality", po::value<int>(), "JPEG quality 1..100 (default 90)")(
      "free-run",
      "stream frames in real time like a camera (default: one frame per request, in lockstep "
      "with the daemon)")("name", po::value<std::string>(), "robot name (default simbot)")(
      "token", po::value<std::string>(),
      "API token, needed when the link listens on a non-loopback address")(
      "fingerprint", po::value<std::string>(),
      "SHA-256 fingerprint of the daemon's certificate (`panolocd token`; default "
      "$PANOLOC_FINGERPRINT): the link is TLS and another certificate is refused. Needed for a "
      "link beyond loopback")(
      "insecure", "plain TCP to a link beyond loopback (a daemon started with --insecure)")(
      "once", "exit when the connection fails or drops instead of connecting again")(
      "log-commands", "print each command received on stdout, one line each")(
      "stall-after", po::value<int64_t>(),
      "stop sending frames after N (to test a stalled camera)")(
      "bad-frame-after", po::value<int64_t>(),
      "send a truncated frame after N good ones (to test a malformed frame)");
  po::options_description hidden;
  hidden.add_options()("world", po::value<std::string>(), "world");
  po::options_description all;
  all.add(opts).add(hidden);
  po::positional_options_description positional;
  positional.add("world", 1);
  po::variables_map vm;
  try {
    po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
    po::notify(vm);
  } catch (const std::exception& e) {
    return Usage(e.what());
  }
  if (vm.count("help")) {
    std::cout << kUsage << opts
              << "\nExit codes: 0 stopped by a signal, 1 usage error, 2 refused by panolocd, "
                 "3 link lost (with --once).\n";
    return kExitOk;
  }
  if (!vm.count("world")) return Usage("the world is missing (e.g. living_room)");
  if (!vm.count("connect")) return Usage("--connect HOST:PORT is required");
  Settings s;
  s.sim.world = vm["world"].as<std::string>();
  if (auto e = daemon::ParseListenAddress(vm["connect"].as<std::string>(), &s.host, &s.port);
      !e.empty()) {
    return Usage("--connect: " + e);
  }
  if (s.port == 0) return Usage("--connect needs a port other than 0");
  if (vm.count("seed")) s.sim.seed = vm["seed"].as<uint32_t>();
  if (vm.count("start")) {
    const auto& v = vm["start"].as<std::vector<double>>();
    if (v.size() != 3) return Usage("--start takes X Y HEADING_DEG");
    s.sim.has_start = true;
    s.sim.start_x = v[0];
    s.sim.start_y = v[1];
    s.sim.start_heading_deg = v[2];
  }
  if (vm.count("format")) {
    const std::string f = vm["format"].as<std::string>();
    if (f == "yuv444") {
      s.format = link::PIXEL_FORMAT_YCBCR444;
    } else if (f == "yuv422") {
      s.format = link::PIXEL_FORMAT_YCBCR422;
    } else if (f == "jpeg") {
      s.format = link::PIXEL_FORMAT_JPEG;
    } else {
      return Usage("--format must be yuv444, yuv422 or jpeg, got '" + f + "'");
    }
  }
  if (vm.count("jpeg-quality")) s.jpeg_quality = vm["jpeg-quality"].as<int>();
  if (s.jpeg_quality < 1 || s.jpeg_quality > 100) return Usage("--jpeg-quality must be 1..100");
  s.free_run = vm.count("free-run") > 0;
  s.once = vm.count("once") > 0;
  s.log_commands = vm.count("log-commands") > 0;
  if (vm.count("name")) s.name = vm["name"].as<std::string>();
  if (vm.count("token")) s.token = vm["token"].as<std::string>();
  {
    const char* env = std::getenv("PANOLOC_FINGERPRINT");
    const std::string text =
        vm.count("fingerprint") ? vm["fingerprint"].as<std::string>() : (env ? env : "");
    if (!text.empty()) {
      s.fingerprint = client::NormalizeFingerprint(text);
      if (s.fingerprint.empty()) {
        return Usage("--fingerprint '" + text + "' is not a SHA-256 fingerprint (64 hex digits)");
      }
    }
  }
  s.insecure = vm.count("insecure") > 0;
  if (vm.count("stall-after")) s.stall_after = vm["stall-after"].as<int64_t>();
  if (vm.count("bad-frame-after")) s.bad_frame_after = vm["bad-frame-after"].as<int64_t>();

  std::string error;
  auto robot = daemon::MakeSimRobot(s.sim, &error);
  if (!robot) {
    std::cerr << "panoloc-simbot: " << error << "\n";
    return kExitUsage;
  }
  std::signal(SIGPIPE, SIG_IGN);
  asio::io_context io;
  SimBot bot(io, std::move(s), std::move(robot));
  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) bot.Shutdown();
  });
  bot.Connect();
  io.run();
  return bot.exit_code();
}
