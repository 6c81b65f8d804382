#include "daemon/token.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>

namespace panoloc::daemon {

std::string DefaultDataDir() {
  if (const char* env = std::getenv("PANOLOC_DATA_DIR"); env && *env) return env;
  const char* home = std::getenv("HOME");
  return std::string(home && *home ? home : ".") + "/.local/share/panoloc";
}

std::string EnsureDataDir(const std::string& dir) {
  std::error_code ec;
  if (std::filesystem::is_directory(dir, ec)) return {};
  std::filesystem::create_directories(dir, ec);
  if (ec) return "cannot create data directory '" + dir + "': " + ec.message();
  std::filesystem::permissions(dir, std::filesystem::perms::owner_all,
                               std::filesystem::perm_options::replace, ec);
  return {};
}

std::string LoadOrCreateToken(const std::string& data_dir, std::string* error) {
  if (std::string err = EnsureDataDir(data_dir); !err.empty()) {
    *error = err;
    return {};
  }
  const std::string path = data_dir + "/token";
  for (int attempt = 0; attempt < 2; ++attempt) {
    std::ifstream in(path);
    if (in) {
      std::string token;
      std::getline(in, token);
      if (token.size() < 16) {
        *error = "token file '" + path + "' is too short or empty; delete it to regenerate";
        return {};
      }
      struct stat st {};
      if (::stat(path.c_str(), &st) == 0 && (st.st_mode & 077) != 0) {
        std::cerr << "panolocd: warning: " << path
                  << " is readable by others; run chmod 600 on it\n";
      }
      return token;
    }
    // Create it exclusively, owner-only, so that two daemons starting at once agree.
    std::random_device rd;
    std::ostringstream hex;
    for (int i = 0; i < 8; ++i) {
      char buf[9];
      std::snprintf(buf, sizeof(buf), "%08x", static_cast<unsigned>(rd()));
      hex << buf;
    }
    const std::string token = hex.str();
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
    if (fd < 0) {
      if (errno == EEXIST) continue;  // someone else created it: read theirs
      *error = "cannot create token file '" + path + "': " + std::strerror(errno);
      return {};
    }
    const std::string line = token + "\n";
    const bool ok = ::write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size());
    ::fsync(fd);
    ::close(fd);
    if (!ok) {
      *error = "cannot write token file '" + path + "'";
      ::unlink(path.c_str());
      return {};
    }
    return token;
  }
  *error = "cannot read token file '" + path + "'";
  return {};
}

}  // namespace panoloc::daemon
