#ifndef PANOLOC_DAEMON_TOKEN_H_
#define PANOLOC_DAEMON_TOKEN_H_

#include <string>

namespace panoloc::daemon {

// The data directory: $PANOLOC_DATA_DIR, else $HOME/.local/share/panoloc.
std::string DefaultDataDir();

// Creates `dir` (and parents) with owner-only permissions when missing. Error text or empty.
std::string EnsureDataDir(const std::string& dir);

// Reads the token from `data_dir`/token, creating it (64 hex digits from the system's random
// source, file mode 0600) when it does not exist. On failure returns empty and sets `*error`.
std::string LoadOrCreateToken(const std::string& data_dir, std::string* error);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_TOKEN_H_
