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

// Exit codes of `panoloc` (docs/clients.md, "Exit codes"; the help prints them).
inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 1;  // bad command line, or a FILE that cannot be read/written
inline constexpr int kExitConnection = 2;  // cannot connect, handshake refused, connection lost
inline constexpr int kExitRefused = 3;     // the daemon answered a request with an error
inline constexpr int kExitAborted = 4;     // a goal ended ABORTED (the demo: verdict FAILURE)
inline constexpr int kExitCanceled = 5;    // a goal ended CANCELED
inline constexpr int kExitTimeout = 6;     // --timeout ran out, or no reply in time
inline constexpr int kExitRestarted = 7;   // --instance names an earlier daemon run
inline constexpr int kExitGoalFailed = kExitAborted;

// The exit code for a goal's state: 0 succeeded (or still running), 4 aborted, 5 canceled.
int ExitCodeForGoal(proto::GoalInfo::State state);

struct GlobalOptions {
  std::string host = "127.0.0.1";
  uint16_t port = client::kDefaultPort;
  std::string token;           // empty: client::DefaultToken()
  std::string fingerprint;     // empty: client::DefaultFingerprint()
  bool insecure = false;       // plain TCP beyond loopback
  double timeout_s = 3600.0;   // waiting for a goal
  bool timeout_given = false;  // --timeout was on the command line (watch then stops after it)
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
// Ctrl-C. Returns the exit code: 0 succeeded, 4 aborted, 5 canceled, 6 timed out, 2 connection
// lost. With `json` the final GoalInfo goes to stdout as one JSON document (progress to `out`).
int WaitGoalAndReport(client::Client* c, uint64_t goal_id, const std::string& label,
                      double timeout_s, std::ostream& out, proto::GoalInfo* result = nullptr,
                      bool json = false);

// Prints a refused request ("panoloc: learn-spot: FAILED_PRECONDITION: ...") and returns 3
// (2 for a connection problem, 6 for no reply in time). `hint`, when not empty, is printed on
// a line of its own after it.
int Refused(const std::string& command, const client::Status& status, const std::string& hint = "");

// `panoloc demo` (client/demo.cc).
int RunDemo(const std::vector<std::string>& argv, const GlobalOptions& g);
extern const char* const kDemoUsage;

std::string FormatDeg(double deg);

}  // namespace panoloc::cli

#endif  // PANOLOC_CLIENT_CLI_H_
