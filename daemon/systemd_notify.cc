#include "daemon/systemd_notify.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/post.hpp>
#include <cerrno>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <iostream>

namespace panoloc::daemon {

NotifySocket NotifySocket::FromEnvironment() {
  const char* path = std::getenv("NOTIFY_SOCKET");
  return NotifySocket(path ? path : "");
}

NotifySocket::NotifySocket(std::string path) : path_(std::move(path)) {
  if (path_.empty()) return;
  fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
}

NotifySocket::~NotifySocket() {
  if (fd_ >= 0) ::close(fd_);
}

NotifySocket::NotifySocket(NotifySocket&& other) noexcept
    : path_(std::move(other.path_)), fd_(other.fd_) {
  other.path_.clear();
  other.fd_ = -1;
}

std::string NotifySocket::Send(const std::string& message) {
  if (path_.empty()) return "";
  if (fd_ < 0) return "cannot create a socket for NOTIFY_SOCKET " + path_;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path_.size() >= sizeof(addr.sun_path)) {
    return "NOTIFY_SOCKET " + path_ + " is longer than a socket path may be";
  }
  std::memcpy(addr.sun_path, path_.data(), path_.size());
  if (path_[0] == '@') addr.sun_path[0] = '\0';  // abstract namespace
  const socklen_t len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + path_.size());
  if (::sendto(fd_, message.data(), message.size(), MSG_NOSIGNAL,
               reinterpret_cast<const sockaddr*>(&addr), len) < 0) {
    return "cannot notify systemd at NOTIFY_SOCKET " + path_ + ": " + std::strerror(errno);
  }
  return "";
}

std::optional<std::chrono::microseconds> WatchdogIntervalFromEnvironment() {
  const char* usec = std::getenv("WATCHDOG_USEC");
  if (!usec || !*usec) return std::nullopt;
  if (const char* pid = std::getenv("WATCHDOG_PID"); pid && *pid) {
    if (std::strtol(pid, nullptr, 10) != static_cast<long>(::getpid())) return std::nullopt;
  }
  char* end = nullptr;
  const unsigned long long value = std::strtoull(usec, &end, 10);
  if (end == usec || *end != '\0' || value == 0) return std::nullopt;
  return std::chrono::microseconds(value);
}

std::string StatusLine(const proto::GetStatusReply& status) {
  std::string line;
  switch (status.state()) {
    case proto::ENGINE_STATE_IDLE:
      line = "idle";
      break;
    case proto::ENGINE_STATE_CALIBRATING:
      line = "calibrating";
      break;
    case proto::ENGINE_STATE_LEARNING:
      line = "learning";
      break;
    case proto::ENGINE_STATE_LOCALIZING:
      line = "localizing";
      break;
    case proto::ENGINE_STATE_GOING_TO_TARGET:
      line = "going to target";
      break;
    case proto::ENGINE_STATE_FAULT:
      line = "fault";
      break;
    default:
      line = "unknown state";
      break;
  }
  if (status.state() == proto::ENGINE_STATE_FAULT && !status.state_reason().empty()) {
    line += ": " + status.state_reason();
  }
  line += " (" + std::to_string(status.num_spots()) +
          (status.num_spots() == 1 ? " spot, " : " spots, ") + std::to_string(status.sessions()) +
          (status.sessions() == 1 ? " client)" : " clients)");
  // One line: the protocol separates variables by newlines.
  for (char& c : line) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return line;
}

struct SystemdNotifier::State : std::enable_shared_from_this<SystemdNotifier::State> {
  State(boost::asio::io_context& io, Service* service, NotifySocket socket, Options options)
      : io(io),
        service(service),
        socket(std::move(socket)),
        options(options),
        check_timer(io),
        deadline_timer(io) {}

  boost::asio::io_context& io;
  Service* service;
  NotifySocket socket;
  Options options;
  boost::asio::steady_timer check_timer;
  boost::asio::steady_timer deadline_timer;
  std::string listening;
  std::string last_status;
  bool stopped = false;
  bool engine_answering = true;  // for the log: say it once when it changes
  uint64_t next_id = 0;
  uint64_t check_id = 0;  // the check awaiting its reply, 0 for none
  bool send_error_logged = false;

  void Send(const std::string& message) {
    if (auto e = socket.Send(message); !e.empty() && !send_error_logged) {
      std::cerr << "panolocd: " << e << "\n";
      send_error_logged = true;
    }
  }

  void ScheduleCheck(std::chrono::milliseconds after) {
    check_timer.expires_after(after);
    check_timer.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
      if (!ec) self->Check();
    });
  }

  void Check() {
    if (stopped) return;
    const uint64_t id = ++next_id;
    check_id = id;
    proto::Request request;
    request.set_id(id);
    request.mutable_get_status();
    deadline_timer.expires_after(options.reply_deadline);
    deadline_timer.async_wait([self = shared_from_this(), id](const boost::system::error_code& ec) {
      if (!ec) self->Missed(id);
    });
    // The reply comes on the engine's thread (or at once when it is stopping): back to ours.
    std::weak_ptr<State> weak = shared_from_this();
    service->Handle(0, request, [weak, id, &io = io](proto::Reply reply) {
      boost::asio::post(io, [weak, id, reply = std::move(reply)] {
        if (auto self = weak.lock()) self->Answered(id, reply);
      });
    });
  }

  void Answered(uint64_t id, const proto::Reply& reply) {
    if (stopped || id != check_id) return;  // late: that check already failed
    check_id = 0;
    deadline_timer.cancel();
    std::string message;
    if (reply.status().code() == proto::Status::OK && reply.has_get_status()) {
      if (!engine_answering) std::cerr << "panolocd: the engine answers again\n";
      engine_answering = true;
      if (options.watchdog) message = "WATCHDOG=1\n";
      message += StatusLineMessage(StatusLine(reply.get_status()));
    } else {
      message = StatusLineMessage("engine refused its status: " + reply.status().message());
    }
    if (!message.empty()) Send(message);
    ScheduleCheck(options.check_interval);
  }

  void Missed(uint64_t id) {
    if (stopped || id != check_id) return;
    check_id = 0;
    const std::string what = "engine not answering (no status within " +
                             std::to_string(options.reply_deadline.count()) + " ms)";
    if (engine_answering) std::cerr << "panolocd: " << what << "\n";
    engine_answering = false;
    if (auto m = StatusLineMessage(what); !m.empty()) Send(m);
    ScheduleCheck(options.check_interval);
  }

  // "STATUS=...\n" when the line changed, else "".
  std::string StatusLineMessage(const std::string& state) {
    std::string line = state;
    if (!listening.empty()) line += ", " + listening;
    if (line == last_status) return "";
    last_status = line;
    return "STATUS=" + line + "\n";
  }
};

SystemdNotifier::SystemdNotifier(boost::asio::io_context& io, Service* service)
    : SystemdNotifier(io, service, NotifySocket::FromEnvironment(), [] {
        Options o;
        o.watchdog = WatchdogIntervalFromEnvironment();
        if (o.watchdog) {
          const auto third = std::chrono::duration_cast<std::chrono::milliseconds>(*o.watchdog / 3);
          o.check_interval = std::max(std::chrono::milliseconds(1), third);
          o.reply_deadline = o.check_interval;
        }
        return o;
      }()) {}

SystemdNotifier::SystemdNotifier(boost::asio::io_context& io, Service* service, NotifySocket socket,
                                 Options options)
    : state_(std::make_shared<State>(io, service, std::move(socket), options)) {}

SystemdNotifier::~SystemdNotifier() {
  state_->stopped = true;
  state_->check_timer.cancel();
  state_->deadline_timer.cancel();
}

bool SystemdNotifier::enabled() const { return state_->socket.enabled(); }

void SystemdNotifier::Ready(const std::string& listening) {
  if (!enabled()) return;
  state_->listening = listening;
  state_->last_status = "starting, " + listening;
  state_->Send("READY=1\nSTATUS=" + state_->last_status + "\n");
  state_->Check();
}

void SystemdNotifier::Stopping() {
  if (!enabled() || state_->stopped) return;
  state_->stopped = true;
  state_->check_timer.cancel();
  state_->deadline_timer.cancel();
  state_->Send("STOPPING=1\nSTATUS=stopping\n");
}

}  // namespace panoloc::daemon
