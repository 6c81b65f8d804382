#ifndef PANOLOC_CLIENT_DAEMON_PROCESS_H_
#define PANOLOC_CLIENT_DAEMON_PROCESS_H_

// Starts panolocd as a child process and reads the port it listens on (its first stdout line,
// "listening on ADDR:PORT"). Used by `panoloc demo` and the integration tests.

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "client/client.h"

namespace panoloc::client {

class DaemonProcess {
 public:
  ~DaemonProcess();  // stops the daemon (SIGTERM, then SIGKILL after a grace period)
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;

  // Runs `binary` with `args` and waits up to `timeout` for its "listening on" line. The
  // daemon's stderr goes to this process's stderr unless `quiet`, then to `stderr_path` when
  // set, else /dev/null. UNAVAILABLE with the reason when it does not come up.
  static Status Start(const std::string& binary, const std::vector<std::string>& args,
                      std::chrono::milliseconds timeout, std::unique_ptr<DaemonProcess>* out,
                      bool quiet = false, const std::string& stderr_path = "");

  const std::string& host() const { return host_; }
  uint16_t port() const { return port_; }
  pid_t pid() const { return pid_; }

  // Sends SIGTERM and waits up to `grace` for the exit, then SIGKILL. Returns the exit status
  // as waitpid reports it (-1 when it had to be killed). Idempotent.
  int Stop(std::chrono::milliseconds grace = std::chrono::seconds(10));
  // Kills at once (SIGKILL), like a crash.
  void Kill();

 private:
  DaemonProcess() = default;
  pid_t pid_ = -1;
  int exit_status_ = -1;
  std::string host_;
  uint16_t port_ = 0;
};

// The panolocd binary that belongs with the running program: next to it, or in ../daemon/
// (the build tree), else "panolocd" (looked up in PATH).
std::string FindDaemonBinary();

}  // namespace panoloc::client

#endif  // PANOLOC_CLIENT_DAEMON_PROCESS_H_
