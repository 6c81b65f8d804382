// The link backend: panolocd listens on the link address, one robot at a time connects and
// streams frames; commands go back on the same connection. One io thread owns the sockets; the
// engine's thread meets it in NextFrame through a mutex and a condition variable.

#include "daemon/link_robot.h"

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/stream.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/detect_ssl.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <iostream>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "daemon/access.h"
#include "daemon/config.h"
#include "daemon/link_codec.h"
#include "daemon/recorder.h"
#include "daemon/service.h"
#include "proto/framing.h"
#include "proto/link.pb.h"

namespace panoloc::daemon {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

std::string Seconds(double s) {
  std::ostringstream out;
  out << s << " s";
  return out.str();
}

Odometry Compose(const Odometry& a, const Odometry& b) {
  const double c = std::cos(a.heading), s = std::sin(a.heading);
  return {a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, a.heading + b.heading};
}

Odometry Inverse(const Odometry& a) {
  const double c = std::cos(a.heading), s = std::sin(a.heading);
  return {-c * a.x - s * a.y, s * a.x - c * a.y, -a.heading};
}

struct Session {
  Session(tcp::socket s, uint64_t session_id)
      : socket(std::move(s)), hello_timer(socket.get_executor()), id(session_id) {}
  tcp::socket socket;
  std::unique_ptr<asio::ssl::stream<tcp::socket&>> tls;  // set once the robot speaks TLS
  boost::beast::flat_buffer sniff{4096};  // the first bytes, read to tell TLS from plain
  asio::steady_timer hello_timer;
  wire::FrameDecoder decoder;
  std::array<uint8_t, 64 * 1024> buffer;
  std::deque<std::string> out;
  bool writing = false;
  bool closed = false;
  bool close_after_write = false;
  bool welcomed = false;
  bool ready = false;  // plain, or the TLS handshake is done
  uint64_t id;
  std::string peer;
  std::string name;
  link::Hello hello;
  bool have_sequence = false;
  uint64_t last_sequence = 0;
  double last_time_s = 0.0;

  // Calls `f` with the stream the session speaks: the TLS stream, else the socket.
  template <typename F>
  void WithStream(F&& f) {
    if (tls) {
      f(*tls);
    } else {
      f(socket);
    }
  }
};

class LinkRobot : public Robot, public SimulatorControl {
 public:
  explicit LinkRobot(const LinkRobotOptions& options)
      : options_(options), acceptor_(io_), give_up_(io_) {}

  ~LinkRobot() override {
    if (!thread_.joinable()) return;
    asio::post(io_, [this] {
      shutting_down_ = true;
      boost::system::error_code ignored;
      acceptor_.close(ignored);
      for (auto s : std::vector(pending_hello_)) Close(s);
      if (current_ && current_->writing) {
        // Let the last commands (the engine's final stop) go out; a robot that does not read
        // cannot hold the daemon's exit.
        current_->close_after_write = true;
        give_up_.expires_after(std::chrono::seconds(1));
        give_up_.async_wait([this](const boost::system::error_code&) { io_.stop(); });
      } else {
        if (current_) Close(current_);
        io_.stop();
      }
    });
    thread_.join();
  }

  std::string Listen() {
    boost::system::error_code ec;
    const auto addr = asio::ip::make_address(options_.address, ec);
    if (ec) return "bad link address '" + options_.address + "': " + ec.message();
    tcp::endpoint ep(addr, options_.port);
    acceptor_.open(ep.protocol(), ec);
    if (!ec) acceptor_.set_option(tcp::acceptor::reuse_address(true), ec);
    if (!ec) acceptor_.bind(ep, ec);
    if (!ec) acceptor_.listen(asio::socket_base::max_listen_connections, ec);
    if (ec) return "cannot listen for the robot on " + Endpoint() + ": " + ec.message();
    bound_port_ = acceptor_.local_endpoint().port();
    Accept();
    thread_ = std::thread([this] { io_.run(); });
    return {};
  }

  // Robot ------------------------------------------------------------------------------------

  std::string Describe() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    std::string d = "link:" + Endpoint();
    if (connected_) return d + " (robot '" + hello_.robot_name() + "' from " + peer_ + ")";
    return d + " (waiting for a robot)";
  }
  core::CameraIntrinsics intrinsics() const override { return options_.camera; }
  double readout_time_s() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return have_hello_ ? hello_.camera().readout_time_s() : 0.0;
  }
  double frame_period_s() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return have_hello_ ? hello_.camera().frame_period_s() : 1.0 / 30.0;
  }

  RobotFrame NextFrame() override {
    std::unique_lock<std::mutex> lock(mutex_);
    in_next_frame_ = true;
    // Every failure leaves through here, with the lock held.
    auto fail = [&](std::string reason) {
      in_next_frame_ = false;
      streaming_ = false;
      error_.clear();
      throw std::runtime_error(std::move(reason));
    };
    if (!error_.empty()) fail(error_);
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(options_.timeout_s));
    if (!connected_) {
      cv_.wait_until(lock, deadline, [&] { return connected_ || !error_.empty(); });
      if (!error_.empty()) fail(error_);
      if (!connected_) {
        fail("no robot connected to the link at " + Endpoint() + " within " +
             Seconds(options_.timeout_s));
      }
    }
    const uint64_t conn = connection_;
    if (hello_.frames_on_request() && !pending_ && !request_outstanding_) {
      request_outstanding_ = true;
      link::DaemonMessage m;
      m.mutable_frame_request();
      PostSend(conn, m);
    }
    cv_.wait_until(lock, deadline,
                   [&] { return pending_ || !error_.empty() || connection_ != conn; });
    if (!error_.empty()) fail(error_);
    if (!pending_) {
      request_outstanding_ = false;  // ask again after the fault is cleared
      if (connection_ != conn || !connected_) fail("robot link lost");
      fail("camera stalled: no frame from robot '" + hello_.robot_name() + "' within " +
           Seconds(options_.timeout_s));
    }
    link::Frame f = std::move(*pending_);
    pending_.reset();
    const std::string name = hello_.robot_name();
    const core::JointState latest_joints =
        latest_joints_ ? link::FromLink(*latest_joints_) : core::JointState{};
    const Odometry latest_odometry = latest_odometry_;
    const double period = hello_.camera().frame_period_s();
    lock.unlock();

    RobotFrame out;
    if (std::string err = link::DecodeImage(f.pixel_format(), static_cast<int>(f.width()),
                                            static_cast<int>(f.height()), f.data(), &out.image);
        !err.empty()) {
      const std::string reason =
          "malformed frame " + std::to_string(f.sequence()) + " from robot '" + name + "': " + err;
      asio::post(io_, [this, conn, reason] {
        if (current_ && current_->id == conn) Drop(current_, reason, /*tell=*/true, false);
      });
      lock.lock();
      fail(reason);
    }
    out.joints = f.has_joints() ? link::FromLink(f.joints()) : latest_joints;
    Odometry odometry = latest_odometry;
    if (f.has_odometry()) {
      odometry = {f.odometry().x_m(), f.odometry().y_m(), f.odometry().heading_rad()};
    }
    // Robot clock and odometry continue across reconnections: the engine never sees time run
    // backwards or the odometry jump when a robot restarts.
    if (conn != out_connection_) {
      if (have_out_) {
        time_offset_ = last_time_out_ + period - f.capture_time_s();
        odometry_base_ = last_odometry_out_;
        odometry_origin_ = odometry;
        rebased_ = true;
      }
      out_connection_ = conn;
    }
    out.time_s = f.capture_time_s() + time_offset_;
    out.odometry =
        rebased_ ? Compose(odometry_base_, Compose(Inverse(odometry_origin_), odometry)) : odometry;
    have_out_ = true;
    last_time_out_ = out.time_s;
    last_odometry_out_ = out.odometry;
    lock.lock();
    in_next_frame_ = false;
    streaming_ = true;
    last_frame_returned_ = Clock::now();
    return out;
  }

  void SetHead(const HeadCommand& c) override {
    link::DaemonMessage m;
    auto* h = m.mutable_head();
    h->set_head_pan(c.pan);
    h->set_head_tilt(c.tilt);
    h->set_neck_tilt(c.neck_tilt);
    std::lock_guard<std::mutex> lock(mutex_);
    head_ = m;
    PostSend(0, m);
  }
  void SetBody(const BodyCommand& c) override {
    link::DaemonMessage m;
    m.mutable_body()->set_forward_m_s(c.forward_m_s);
    m.mutable_body()->set_turn_rate_rad_s(c.turn_rate_rad_s);
    std::lock_guard<std::mutex> lock(mutex_);
    body_ = m;
    PostSend(0, m);
  }
  void SetCamera(const CameraSettings& s) override {
    link::DaemonMessage m;
    m.mutable_camera()->set_gain(static_cast<uint32_t>(std::max(0, s.gain)));
    m.mutable_camera()->set_shutter(static_cast<uint32_t>(std::max(0, s.shutter)));
    std::lock_guard<std::mutex> lock(mutex_);
    camera_ = m;
    PostSend(0, m);
  }
  SimulatorControl* simulator() override {
    std::lock_guard<std::mutex> lock(mutex_);
    return have_hello_ && hello_.simulated() ? this : nullptr;
  }

  // SimulatorControl -------------------------------------------------------------------------

  TruePose GetTruePose() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return true_pose_;
  }
  void Teleport(const TruePose& pose) override {
    link::DaemonMessage m;
    auto* p = m.mutable_sim_teleport()->mutable_pose();
    p->set_x_m(pose.x);
    p->set_y_m(pose.y);
    p->set_heading_rad(pose.heading);
    std::lock_guard<std::mutex> lock(mutex_);
    true_pose_ = pose;
    PostSend(0, m);
  }

 private:
  Clock::duration Timeout() const {
    return std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(options_.timeout_s));
  }
  std::string Endpoint() const {
    return FormatAddress(options_.address) + ":" +
           std::to_string(bound_port_ ? bound_port_ : options_.port);
  }
  static std::string FormatAddress(const std::string& a) {
    return a.find(':') != std::string::npos ? "[" + a + "]" : a;
  }

  // Sends to connection `conn` (0: whichever robot is connected). Any thread.
  void PostSend(uint64_t conn, const link::DaemonMessage& m) {
    asio::post(io_, [this, conn, bytes = wire::EncodeFrame(m)]() mutable {
      if (current_ && (conn == 0 || current_->id == conn)) Send(current_, std::move(bytes));
    });
  }

  // io thread from here on --------------------------------------------------------------------

  void Accept() {
    acceptor_.async_accept([this](const boost::system::error_code& ec, tcp::socket socket) {
      if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
      if (!ec) {
        auto s = std::make_shared<Session>(std::move(socket), ++next_session_);
        boost::system::error_code e2;
        const auto remote = s->socket.remote_endpoint(e2);
        s->peer =
            e2 ? "?"
               : FormatAddress(remote.address().to_string()) + ":" + std::to_string(remote.port());
        s->socket.set_option(tcp::no_delay(true), e2);
        pending_hello_.push_back(s);
        s->hello_timer.expires_after(std::chrono::duration_cast<Clock::duration>(
            std::chrono::duration<double>(options_.timeout_s)));
        s->hello_timer.async_wait([this, s](const boost::system::error_code& tec) {
          if (!tec && !s->welcomed)
            Drop(s, "no hello from " + s->peer + " within " + Seconds(options_.timeout_s),
                 /*tell=*/s->ready);
        });
        if (options_.tls) {
          const bool loopback = !e2 && IsLoopbackPeer(remote.address());
          Detect(s, loopback);
        } else {
          s->ready = true;
          Read(s);
        }
      } else {
        std::cerr << "panolocd: link: accept failed: " << ec.message() << "\n";
      }
      Accept();
    });
  }

  // Beyond loopback the link speaks TLS: the first bytes tell a ClientHello from a frame (a
  // robot on loopback may speak plain).
  void Detect(const std::shared_ptr<Session>& s, bool loopback) {
    boost::beast::async_detect_ssl(
        s->socket, s->sniff, [this, s, loopback](const boost::system::error_code& ec, bool tls) {
          if (s->closed) return;
          if (ec) return Drop(s, "connection error: " + ec.message(), false);
          if (tls) {
            s->tls = std::make_unique<asio::ssl::stream<tcp::socket&>>(s->socket, *options_.tls);
            s->tls->async_handshake(asio::ssl::stream_base::server, s->sniff.data(),
                                    [this, s](const boost::system::error_code& hec, size_t) {
                                      if (s->closed) return;
                                      if (hec) {
                                        return Drop(s, "TLS handshake failed: " + hec.message(),
                                                    false);
                                      }
                                      s->sniff.clear();
                                      s->ready = true;
                                      Read(s);
                                    });
            return;
          }
          s->ready = true;
          if (!loopback) {
            return Drop(s,
                        "this link speaks TLS to robots beyond loopback: connect with the "
                        "daemon's certificate fingerprint (printed by `panolocd token`)",
                        true);
          }
          const size_t n = std::min(s->sniff.size(), s->buffer.size());
          asio::buffer_copy(asio::buffer(s->buffer), s->sniff.data(), n);
          s->sniff.clear();
          if (Process(s, n)) Read(s);
        });
  }

  void Read(const std::shared_ptr<Session>& s) {
    s->WithStream([&](auto& stream) {
      stream.async_read_some(
          asio::buffer(s->buffer), [this, s](const boost::system::error_code& ec, size_t n) {
            if (s->closed || s->close_after_write) return;
            if (ec) {
              Drop(s,
                   ec == asio::error::eof || ec == asio::ssl::error::stream_truncated
                       ? "the robot closed the connection"
                       : "connection error: " + ec.message(),
                   false);
              return;
            }
            if (Process(s, n)) Read(s);
          });
    });
  }

  // Handles the first `n` bytes of the session's buffer; false when the session is done.
  bool Process(const std::shared_ptr<Session>& s, size_t n) {
    size_t offset = 0;
    while (offset < n && !s->closed) {
      size_t used = 0;
      const auto r = s->decoder.Feed(s->buffer.data() + offset, n - offset, &used);
      offset += used;
      if (r == wire::FrameDecoder::Result::kNeedMore) break;
      if (r == wire::FrameDecoder::Result::kTooLarge) {
        Drop(s,
             "a message of " + std::to_string(s->decoder.announced()) +
                 " bytes exceeds the link's limit of " + std::to_string(wire::kMaxFrameBytes) +
                 " bytes",
             true);
        return false;
      }
      if (r == wire::FrameDecoder::Result::kBadPrefix) {
        Drop(s, "malformed length prefix", true);
        return false;
      }
      link::RobotMessage m;
      if (!m.ParseFromString(s->decoder.payload())) {
        Drop(s, "malformed message (not a link RobotMessage)", true);
        return false;
      }
      Handle(s, m);
    }
    return !s->closed;
  }

  void Send(const std::shared_ptr<Session>& s, std::string bytes) {
    if (s->closed) return;
    s->out.push_back(std::move(bytes));
    if (!s->writing) WriteNext(s);
  }

  void WriteNext(const std::shared_ptr<Session>& s) {
    if (s->out.empty()) {
      s->writing = false;
      if (s->close_after_write) {
        Close(s);
        if (shutting_down_) io_.stop();
      }
      return;
    }
    s->writing = true;
    s->WithStream([&](auto& stream) {
      asio::async_write(stream, asio::buffer(s->out.front()),
                        [this, s](const boost::system::error_code& ec, size_t) {
                          if (s->closed) return;
                          s->out.pop_front();
                          if (ec) {
                            return Drop(s, "cannot send to the robot: " + ec.message(), false);
                          }
                          WriteNext(s);
                        });
    });
  }

  void Close(const std::shared_ptr<Session>& s) {
    if (s->closed) return;
    s->closed = true;
    boost::system::error_code ignored;
    s->hello_timer.cancel();
    s->socket.shutdown(tcp::socket::shutdown_both, ignored);
    s->socket.close(ignored);
    std::erase(pending_hello_, s);
  }

  // Ends a session. `tell`: the robot did something wrong; say why (Refused) before closing.
  // `report`: the engine is told on its next frame (false when it already knows the reason).
  void Drop(const std::shared_ptr<Session>& s, const std::string& reason, bool tell,
            bool report = true) {
    if (s->closed) return;
    const bool was_current = current_ == s;
    const std::string who = s->welcomed ? "robot '" + s->name + "' (" + s->peer + ")" : s->peer;
    std::cerr << "panolocd: link: " << who << ": " << reason << "\n";
    if (tell && !s->close_after_write) {
      link::DaemonMessage m;
      m.mutable_refused()->set_reason(reason);
      Send(s, wire::EncodeFrame(m));
      s->close_after_write = true;
      s->hello_timer.cancel();
      std::erase(pending_hello_, s);
      // Reads stop; the socket closes once the refusal is written.
      boost::system::error_code ignored;
      s->socket.shutdown(tcp::socket::shutdown_receive, ignored);
      if (!s->writing) Close(s);
    } else {
      Close(s);
    }
    if (!was_current) return;
    current_.reset();
    std::lock_guard<std::mutex> lock(mutex_);
    connected_ = false;
    pending_.reset();
    request_outstanding_ = false;
    if (report) error_ = "robot link lost: " + who + ": " + reason;
    // A robot stops its body when the link drops (docs/robots.md); when it comes back it is
    // told to stay stopped until the engine commands otherwise.
    body_.mutable_body()->Clear();
    cv_.notify_all();
  }

  std::string CheckHello(const link::Hello& h) const {
    std::ostringstream msg;
    if (h.link_version() != link::kLinkVersion) {
      msg << "link version " << h.link_version() << " is not supported (this daemon speaks "
          << link::kLinkVersion << ")";
      return msg.str();
    }
    if (!options_.token.empty() && h.token() != options_.token) {
      return h.token().empty() ? "the hello carries no token (see `panolocd token`)"
                               : "wrong token";
    }
    const auto& c = h.camera();
    const auto& want = options_.camera;
    if (c.width() != static_cast<uint32_t>(want.width) ||
        c.height() != static_cast<uint32_t>(want.height) ||
        !(std::abs(c.horizontal_fov_deg() - want.horizontal_fov_deg) <= 0.05)) {
      msg << "the robot's camera is " << c.width() << "x" << c.height() << " with a "
          << c.horizontal_fov_deg() << " deg horizontal field of view; this daemon localizes with "
          << want.width << "x" << want.height << ", " << want.horizontal_fov_deg
          << " deg (start it with --robot link:" << Endpoint() << ",width=" << c.width()
          << ",height=" << c.height() << ",hfov_deg=" << c.horizontal_fov_deg() << ")";
      return msg.str();
    }
    const auto format = c.pixel_format();
    if (format != link::PIXEL_FORMAT_YCBCR444 && format != link::PIXEL_FORMAT_YCBCR422 &&
        format != link::PIXEL_FORMAT_JPEG) {
      msg << "unknown pixel format " << static_cast<int>(format);
      return msg.str();
    }
    const size_t pixels = static_cast<size_t>(c.width()) * c.height();
    const size_t raw = format == link::PIXEL_FORMAT_YCBCR444 ? 3 * pixels : 2 * pixels;
    if (format != link::PIXEL_FORMAT_JPEG && raw + 4096 > wire::kMaxFrameBytes) {
      msg << link::PixelFormatName(format) << " frames of " << c.width() << "x" << c.height()
          << " do not fit the link's message limit of " << wire::kMaxFrameBytes
          << " bytes; send JPEG";
      return msg.str();
    }
    if (format == link::PIXEL_FORMAT_YCBCR422 && c.width() % 2 != 0) {
      return "YCbCr 4:2:2 needs an even width";
    }
    if (!(c.frame_period_s() > 0) || !std::isfinite(c.frame_period_s())) {
      return "camera.frame_period_s must be > 0";
    }
    if (!(c.readout_time_s() >= 0) || !std::isfinite(c.readout_time_s())) {
      return "camera.readout_time_s must be >= 0";
    }
    return {};
  }

  void Handle(const std::shared_ptr<Session>& s, const link::RobotMessage& m) {
    if (!s->welcomed) {
      if (!m.has_hello()) return Drop(s, "the first message must be a Hello", true);
      if (std::string err = CheckHello(m.hello()); !err.empty()) {
        return Drop(s, "hello refused: " + err, true);
      }
      return Welcome(s, m.hello());
    }
    switch (m.message_case()) {
      case link::RobotMessage::kHello:
        return Drop(s, "a second Hello on the same connection", true);
      case link::RobotMessage::kFrame:
        return OnFrame(s, m.frame());
      case link::RobotMessage::kJoints: {
        std::lock_guard<std::mutex> lock(mutex_);
        if (current_ == s) latest_joints_ = m.joints();
        return;
      }
      case link::RobotMessage::kOdometry: {
        std::lock_guard<std::mutex> lock(mutex_);
        if (current_ == s) {
          latest_odometry_ = {m.odometry().x_m(), m.odometry().y_m(), m.odometry().heading_rad()};
        }
        return;
      }
      default:
        return Drop(s, "a message of unknown type (newer protocol?)", true);
    }
  }

  void Welcome(const std::shared_ptr<Session>& s, const link::Hello& hello) {
    s->welcomed = true;
    s->hello = hello;
    s->name = hello.robot_name().empty() ? "unnamed" : hello.robot_name();
    s->hello_timer.cancel();
    std::erase(pending_hello_, s);
    if (current_) Drop(current_, "replaced by a new robot connection from " + s->peer, false);
    current_ = s;
    std::cerr << "panolocd: link: robot '" << s->name << "' connected from " << s->peer << " ("
              << hello.camera().width() << "x" << hello.camera().height() << " "
              << link::PixelFormatName(hello.camera().pixel_format()) << ", every "
              << hello.camera().frame_period_s() << " s"
              << (hello.frames_on_request() ? ", frames on request" : "")
              << (hello.simulated() ? ", simulated" : "") << ")\n";
    link::DaemonMessage welcome;
    welcome.mutable_welcome()->set_daemon_version(std::string("panolocd ") + kDaemonVersion);
    Send(s, wire::EncodeFrame(welcome));
    std::lock_guard<std::mutex> lock(mutex_);
    // A loss the engine was not streaming through (it was in fault, or idle for longer than the
    // timeout) concerns no job: the engine takes the new robot without a second fault.
    if (!error_.empty() && !in_next_frame_ &&
        (!streaming_ || Clock::now() - last_frame_returned_ > Timeout())) {
      std::cerr << "panolocd: link: not reported (no job was running): " << error_ << "\n";
      error_.clear();
    }
    hello_ = hello;
    hello_.mutable_robot_name()->assign(s->name);
    hello_.clear_token();
    have_hello_ = true;
    connected_ = true;
    connection_ = s->id;
    peer_ = s->peer;
    pending_.reset();
    request_outstanding_ = false;
    latest_joints_.reset();
    latest_odometry_ = {};
    if (hello.has_true_pose()) {
      true_pose_ = {hello.true_pose().x_m(), hello.true_pose().y_m(),
                    hello.true_pose().heading_rad()};
    }
    // The robot learns the current commands at once: head, body (stopped after a fault), camera.
    if (head_.has_head()) Send(s, wire::EncodeFrame(head_));
    if (!body_.has_body()) body_.mutable_body();
    Send(s, wire::EncodeFrame(body_));
    if (camera_.has_camera()) Send(s, wire::EncodeFrame(camera_));
    cv_.notify_all();
  }

  void OnFrame(const std::shared_ptr<Session>& s, const link::Frame& f) {
    const auto& cam = s->hello.camera();
    std::ostringstream msg;
    if (s->have_sequence && f.sequence() <= s->last_sequence) {
      msg << "frame out of order: sequence " << f.sequence() << " after " << s->last_sequence;
    } else if (s->have_sequence && !(f.capture_time_s() >= s->last_time_s)) {
      msg << "frame out of order: capture time " << f.capture_time_s() << " s after "
          << s->last_time_s << " s";
    } else if (!std::isfinite(f.capture_time_s())) {
      msg << "frame " << f.sequence() << " has no finite capture time";
    } else if (f.width() != cam.width() || f.height() != cam.height() ||
               f.pixel_format() != cam.pixel_format()) {
      msg << "frame " << f.sequence() << " is " << f.width() << "x" << f.height() << " "
          << link::PixelFormatName(f.pixel_format()) << ", the hello announced " << cam.width()
          << "x" << cam.height() << " " << link::PixelFormatName(cam.pixel_format());
    }
    if (!msg.str().empty()) return Drop(s, msg.str(), true);
    s->have_sequence = true;
    s->last_sequence = f.sequence();
    s->last_time_s = f.capture_time_s();
    std::lock_guard<std::mutex> lock(mutex_);
    if (current_ != s) return;
    if (pending_) ++dropped_;
    pending_ = f;
    request_outstanding_ = false;
    if (f.has_true_pose()) {
      true_pose_ = {f.true_pose().x_m(), f.true_pose().y_m(), f.true_pose().heading_rad()};
    }
    cv_.notify_all();
  }

  const LinkRobotOptions options_;
  asio::io_context io_;
  tcp::acceptor acceptor_;
  asio::steady_timer give_up_;
  bool shutting_down_ = false;  // io thread
  std::thread thread_;
  uint16_t bound_port_ = 0;
  // io thread only.
  std::shared_ptr<Session> current_;
  std::vector<std::shared_ptr<Session>> pending_hello_;
  uint64_t next_session_ = 0;

  // Shared between the io thread and the engine's thread.
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool connected_ = false;
  bool have_hello_ = false;
  uint64_t connection_ = 0;
  link::Hello hello_;
  std::string peer_;
  std::optional<link::Frame> pending_;
  bool request_outstanding_ = false;
  uint64_t dropped_ = 0;
  std::optional<link::JointStates> latest_joints_;
  Odometry latest_odometry_;
  std::string error_;
  bool in_next_frame_ = false;
  bool streaming_ = false;  // the last NextFrame returned a frame
  Clock::time_point last_frame_returned_;
  link::DaemonMessage head_, body_, camera_;
  TruePose true_pose_;

  // The engine's thread only: continuity of time and odometry across connections.
  uint64_t out_connection_ = 0;
  bool have_out_ = false;
  double time_offset_ = 0.0;
  double last_time_out_ = 0.0;
  Odometry last_odometry_out_;
  Odometry odometry_base_;
  Odometry odometry_origin_;
  bool rebased_ = false;  // a later connection: odometry continues from the last one
};

bool ParsePositive(const std::string& text, double* out) {
  try {
    size_t used = 0;
    const double v = std::stod(text, &used);
    if (used != text.size() || !(v > 0) || !std::isfinite(v)) return false;
    *out = v;
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace

bool IsExternalRobotSpec(const std::string& spec) {
  return spec.rfind("link:", 0) == 0 || spec.rfind("replay:", 0) == 0;
}

std::string ParseLinkRobotSpec(const std::string& spec, LinkRobotOptions* options) {
  if (spec.rfind("link:", 0) != 0) return "not a link robot: '" + spec + "'";
  std::string rest = spec.substr(5);
  std::vector<std::string> parts;
  for (size_t start = 0;;) {
    const size_t comma = rest.find(',', start);
    parts.push_back(rest.substr(start, comma == std::string::npos ? comma : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  if (parts[0].empty()) return "--robot link:ADDR:PORT needs the address to listen on";
  if (std::string e = ParseListenAddress(parts[0], &options->address, &options->port); !e.empty()) {
    return "--robot link:ADDR:PORT: " + e;
  }
  for (size_t i = 1; i < parts.size(); ++i) {
    const size_t eq = parts[i].find('=');
    const std::string key = parts[i].substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : parts[i].substr(eq + 1);
    double v = 0;
    if (!ParsePositive(value, &v)) {
      return "--robot link: option '" + parts[i] + "' needs a positive number (KEY=VALUE)";
    }
    if (key == "width") {
      options->camera.width = static_cast<int>(v);
    } else if (key == "height") {
      options->camera.height = static_cast<int>(v);
    } else if (key == "hfov_deg") {
      options->camera.horizontal_fov_deg = v;
    } else if (key == "timeout_s") {
      options->timeout_s = v;
    } else {
      return "--robot link: unknown option '" + key +
             "' (known: width, height, hfov_deg, timeout_s)";
    }
  }
  if (std::string e = options->camera.Validate(); !e.empty()) return "--robot link: " + e;
  return {};
}

std::unique_ptr<Robot> MakeLinkRobot(const LinkRobotOptions& options, std::string* error) {
  auto robot = std::make_unique<LinkRobot>(options);
  if (std::string e = robot->Listen(); !e.empty()) {
    *error = e;
    return nullptr;
  }
  return robot;
}

std::unique_ptr<Robot> MakeExternalRobot(const std::string& spec, const std::string& token,
                                         std::string* error,
                                         std::shared_ptr<boost::asio::ssl::context> tls) {
  if (spec.rfind("replay:", 0) == 0) {
    if (spec.size() == 7) {
      *error = "--robot replay:FILE needs the recording's path";
      return nullptr;
    }
    return MakeReplayRobot(spec.substr(7), error);
  }
  LinkRobotOptions options;
  if (std::string e = ParseLinkRobotSpec(spec, &options); !e.empty()) {
    *error = e;
    return nullptr;
  }
  if (!IsLoopbackAddress(options.address)) {
    options.token = token;
    options.tls = std::move(tls);
  }
  return MakeLinkRobot(options, error);
}

}  // namespace panoloc::daemon
