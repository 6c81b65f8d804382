#include "daemon/token.h"

#include <fcntl.h>
#include <sys/file.h>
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

namespace {

// Reads the token of `name` in `data_dir`, creating it when missing (see LoadOrCreateToken).
std::string LoadOrCreateTokenFile(const std::string& data_dir, const std::string& name,
                                  std::string* error) {
  if (std::string err = EnsureDataDir(data_dir); !err.empty()) {
    *error = err;
    return {};
  }
  const std::string path = data_dir + "/" + name;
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

}  // namespace

std::string LoadOrCreateToken(const std::string& data_dir, std::string* error) {
  return LoadOrCreateTokenFile(data_dir, "token", error);
}

std::string LoadOrCreateWatchToken(const std::string& data_dir, std::string* error) {
  return LoadOrCreateTokenFile(data_dir, "watch.token", error);
}

namespace {

std::string OctalMode(mode_t mode) {
  char buf[8];
  std::snprintf(buf, sizeof(buf), "%04o", static_cast<unsigned>(mode & 07777));
  return buf;
}

// Sets `path` to `wanted` when it grants more than that. Error text or empty.
std::string Tighten(const std::string& path, const struct stat& st, mode_t wanted) {
  if ((st.st_mode & 07777 & ~wanted) == 0) return {};
  if (st.st_uid != ::geteuid()) {
    return "'" + path + "' has mode " + OctalMode(st.st_mode) +
           " and belongs to another user; make it private to the daemon's user (chmod " +
           OctalMode(wanted) + ")";
  }
  if (::chmod(path.c_str(), wanted) != 0) {
    return "cannot chmod " + OctalMode(wanted) + " '" + path + "': " + std::strerror(errno);
  }
  std::cerr << "panolocd: " << path << " had mode " << OctalMode(st.st_mode) << "; set it to "
            << OctalMode(wanted) << "\n";
  return {};
}

}  // namespace

std::string SecureDataDir(const std::string& dir) {
  if (std::string err = EnsureDataDir(dir); !err.empty()) return err;
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) {
    return "cannot stat data directory '" + dir + "': " + std::strerror(errno);
  }
  if (std::string err = Tighten(dir, st, 0700); !err.empty()) return err;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string path = entry.path().string();
    if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) continue;
    if (std::string err = Tighten(path, st, 0600); !err.empty()) return err;
  }
  if (ec) return "cannot list data directory '" + dir + "': " + ec.message();
  return {};
}

std::unique_ptr<DataDirLock> DataDirLock::Acquire(const std::string& dir, std::string* error) {
  const std::string path = dir + "/lock";
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) {
    *error = "cannot open lock file '" + path + "': " + std::strerror(errno);
    return nullptr;
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    char buf[32] = {};
    const ssize_t n = ::pread(fd, buf, sizeof(buf) - 1, 0);
    ::close(fd);
    std::string holder = n > 0 ? std::string(buf, static_cast<size_t>(n)) : "unknown";
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    if (err == EWOULDBLOCK) {
      *error = "data directory '" + dir + "' is in use by another panolocd (pid " + holder +
               "); stop it or give this one another --data-dir";
    } else {
      *error = "cannot lock '" + path + "': " + std::strerror(err);
    }
    return nullptr;
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) != 0 ||
      ::pwrite(fd, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    std::cerr << "panolocd: warning: cannot write the pid to " << path << "\n";
  }
  return std::unique_ptr<DataDirLock>(new DataDirLock(fd));
}

DataDirLock::~DataDirLock() { ::close(fd_); }

}  // namespace panoloc::daemon
