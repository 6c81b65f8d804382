#ifndef PANOLOC_DAEMON_SYSTEMD_NOTIFY_H_
#define PANOLOC_DAEMON_SYSTEMD_NOTIFY_H_

// systemd service notification (sd_notify(3), the datagram protocol of systemd's "Notify
// socket"): readiness, a status line, the watchdog and shutdown. Without $NOTIFY_SOCKET (not
// started by systemd with Type=notify) everything here does nothing.

#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <memory>
#include <optional>
#include <string>

#include "daemon/service.h"

namespace panoloc::daemon {

// One datagram socket to systemd's notification socket. A path starting with '@' is in the
// abstract namespace, as systemd documents.
class NotifySocket {
 public:
  // $NOTIFY_SOCKET; disabled when it is unset or empty.
  static NotifySocket FromEnvironment();
  // `path` empty: disabled.
  explicit NotifySocket(std::string path);
  ~NotifySocket();
  NotifySocket(NotifySocket&& other) noexcept;
  NotifySocket& operator=(NotifySocket&&) = delete;
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;

  bool enabled() const { return !path_.empty(); }
  const std::string& path() const { return path_; }
  // Sends `message` (newline-separated VARIABLE=value lines) as one datagram. Returns an error
  // naming the socket, or "" (also when disabled).
  std::string Send(const std::string& message);

 private:
  std::string path_;
  int fd_ = -1;
};

// The watchdog interval systemd asks for ($WATCHDOG_USEC, when $WATCHDOG_PID is unset or this
// process), or nothing.
std::optional<std::chrono::microseconds> WatchdogIntervalFromEnvironment();

// The status line of an engine state, e.g. "localizing (3 spots)", "fault: the robot ...".
std::string StatusLine(const proto::GetStatusReply& status);

// Tells systemd that panolocd is ready, what the engine is doing, that it is alive, and that it
// is stopping. Liveness is proven, not assumed: every check sends a GetStatus request through
// the engine's Service::Handle (executed on the engine's own thread, between frames) and only a
// reply within the deadline sends WATCHDOG=1 (with STATUS= from the reply). An engine that does
// not answer gets no WATCHDOG=1, so systemd restarts the daemon after WatchdogSec=.
// All methods are called on the io_context's thread.
class SystemdNotifier {
 public:
  struct Options {
    // Time between two checks; with a watchdog at most a third of its interval.
    std::chrono::milliseconds check_interval{2000};
    // A check without a reply within this is a failed check; with a watchdog at most a third
    // of its interval.
    std::chrono::milliseconds reply_deadline{2000};
    // From $WATCHDOG_USEC (nothing: no WATCHDOG=1 is sent).
    std::optional<std::chrono::microseconds> watchdog;
  };

  // Options and socket from the environment.
  SystemdNotifier(boost::asio::io_context& io, Service* service);
  SystemdNotifier(boost::asio::io_context& io, Service* service, NotifySocket socket,
                  Options options);
  ~SystemdNotifier();

  bool enabled() const;
  // READY=1 with `listening` (e.g. "listening on 127.0.0.1:7878") in the status line, then the
  // checks start.
  void Ready(const std::string& listening);
  // STOPPING=1; the checks end.
  void Stopping();

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_SYSTEMD_NOTIFY_H_
