#ifndef PANOLOC_CLIENT_CLI_H_
#define PANOLOC_CLIENT_CLI_H_

// Pieces of the `panoloc` command-line tool shared by its commands and the demo.

#include <atomic>
#include <iosfwd>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/client.h"

namespace panoloc::cli {

// Exit codes of `panoloc` (docs/daemon.md, "CLI").
inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 1;       // bad command line
inline constexpr int kExitConnection = 2;  // cannot connect, handshake refused, connection lost
inline constexpr int kExitRefused = 3;     // the daemon answered a request with an error
inline constexpr int kExitGoalFailed = 4;  // a goal ended aborted or canceled

struct GlobalOptions {
  std::string host = "127.0.0.1";
  uint16_t port = client::kDefaultPort;
  std::string token;          // empty: client::DefaultToken()
  double timeout_s = 3600.0;  // waiting for a goal
};

// Thrown for a bad command line; main prints it with the command's usage and exits 1.
struct UsageError {
  std::string message;
};

// A parsed command line of one command: positionals and flags (--name [values...]).
class Args {
 public:
  // `flags`: flag name (without --) -> number of values it takes.
  Args(const std::vector<std::string>& argv, const std::map<std::string, int>& flags);
  bool has(const std::string& flag) const { return values_.count(flag) > 0; }
  const std::vector<std::string>& values(const std::string& flag) const { return values_.at(flag); }
  const std::vector<std::string>& positional() const { return positional_; }
  void ExpectPositional(size_t min, size_t max) const;

 private:
  std::vector<std::string> positional_;
  std::map<std::string, std::vector<std::string>> values_;
};

double ParseDouble(const std::string& text, const std::string& what);
uint64_t ParseUint(const std::string& text, const std::string& what);
// "HOST:PORT" or "[V6]:PORT".
void ParseEndpoint(const std::string& text, std::string* host, uint16_t* port);

// Connects with the global options; on failure prints the reason and returns null.
std::unique_ptr<client::SocketClient> ConnectOrReport(const GlobalOptions& g,
                                                      const std::string& host, uint16_t port,
                                                      const std::string& token);

// Set by SIGINT while waiting for a goal: the wait then cancels the goal.
extern std::atomic<bool> g_interrupted;
void InstallInterruptHandler();

// Waits for a goal, printing progress lines to `out` with `label` ("calibrate"), canceling it on
// Ctrl-C. Returns the exit code: 0 succeeded, 4 aborted/canceled, 2 connection lost.
int WaitGoalAndReport(client::Client* c, uint64_t goal_id, const std::string& label,
                      double timeout_s, std::ostream& out, proto::GoalInfo* result = nullptr);

// Prints a refused request ("panoloc: learn-spot: FAILED_PRECONDITION: ...") and returns 3
// (or 2 for a connection problem).
int Refused(const std::string& command, const client::Status& status);

// `panoloc demo` (client/demo.cc).
int RunDemo(const std::vector<std::string>& argv, const GlobalOptions& g);
extern const char* const kDemoUsage;

std::string FormatDeg(double deg);

}  // namespace panoloc::cli

#endif  // PANOLOC_CLIENT_CLI_H_
