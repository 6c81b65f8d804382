#ifndef PANOLOC_DAEMON_TOKEN_H_
#define PANOLOC_DAEMON_TOKEN_H_

#include <memory>
#include <string>

namespace panoloc::daemon {

// The data directory: $PANOLOC_DATA_DIR, else $HOME/.local/share/panoloc.
std::string DefaultDataDir();

// Creates `dir` (and parents) with owner-only permissions when missing. Error text or empty.
std::string EnsureDataDir(const std::string& dir);

// Reads the token from `data_dir`/token, creating it (64 hex digits from the system's random
// source, file mode 0600) when it does not exist. On failure returns empty and sets `*error`.
std::string LoadOrCreateToken(const std::string& data_dir, std::string* error);

// The same for the watch token, `data_dir`/watch.token: a second token that allows only the
// requests that change nothing (daemon/access.h).
std::string LoadOrCreateWatchToken(const std::string& data_dir, std::string* error);

// Makes the data directory private: creates it when missing, sets the directory to 0700 and
// every file in it to 0600 when they are more open (saying so on stderr). Error text (e.g. the
// directory belongs to another user) or empty.
std::string SecureDataDir(const std::string& dir);

// An exclusive lock on a data directory (flock on `dir`/lock, which holds the owner's pid), so
// that one daemon at a time uses its store. Released when destroyed or the process ends.
class DataDirLock {
 public:
  // Null and `*error` set when another process holds the lock; the message names the directory
  // and the holder's pid.
  static std::unique_ptr<DataDirLock> Acquire(const std::string& dir, std::string* error);
  ~DataDirLock();
  DataDirLock(const DataDirLock&) = delete;
  DataDirLock& operator=(const DataDirLock&) = delete;

 private:
  explicit DataDirLock(int fd) : fd_(fd) {}
  int fd_;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_TOKEN_H_
