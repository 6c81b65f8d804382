#include "storage/internal/file_util.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <vector>

namespace panoloc::storage::internal {
namespace {

std::string Errno(int err) { return std::strerror(err); }

// Closes a file descriptor on scope exit unless released.
class FdCloser {
 public:
  explicit FdCloser(int fd) : fd_(fd) {}
  ~FdCloser() {
    if (fd_ >= 0) ::close(fd_);
  }
  int release() {
    const int fd = fd_;
    fd_ = -1;
    return fd;
  }

 private:
  int fd_;
};

Status WriteAll(int fd, std::string_view data, const std::string& path) {
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return InternalError("writing '" + path + "': " + Errno(errno));
    }
    done += static_cast<size_t>(n);
  }
  return OkStatus();
}

}  // namespace

Status WriteFileAtomically(const std::string& path, std::string_view data,
                           const std::function<Status()>& before_rename) {
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  std::string tmp = path + ".tmp.XXXXXX";
  std::vector<char> tmpl(tmp.begin(), tmp.end());
  tmpl.push_back('\0');
  const int fd = ::mkostemp(tmpl.data(), O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    Status s = InternalError("creating a temporary file for '" + path + "': " + Errno(err));
    if (err == ENOENT || err == ENOTDIR) s.code = StatusCode::kNotFound;
    if (err == EACCES || err == EROFS) s.code = StatusCode::kFailedPrecondition;
    return s;
  }
  tmp.assign(tmpl.data());
  FdCloser closer(fd);
  const auto fail = [&](Status s) {
    ::close(closer.release());
    ::unlink(tmp.c_str());
    return s;
  };
  if (Status s = WriteAll(fd, data, tmp); !s.ok()) return fail(s);
  if (::fchmod(fd, 0644) != 0) {
    return fail(InternalError("setting the mode of '" + tmp + "': " + Errno(errno)));
  }
  if (::fsync(fd) != 0) return fail(InternalError("syncing '" + tmp + "': " + Errno(errno)));
  if (before_rename) {
    if (Status s = before_rename(); !s.ok()) return fail(s);
  }
  if (::close(closer.release()) != 0) {
    ::unlink(tmp.c_str());
    return InternalError("closing '" + tmp + "': " + Errno(errno));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    return InternalError("renaming '" + tmp + "' to '" + path + "': " + Errno(err));
  }
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    // Makes the rename durable. Some file systems refuse fsync on a directory; the file itself
    // is complete either way, so that is not an error.
    (void)::fsync(dir_fd);
    ::close(dir_fd);
  }
  return OkStatus();
}

StatusOr<std::string> ReadFileToString(const std::string& path, size_t max_bytes) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (err == ENOENT) return NotFoundError("no file '" + path + "'");
    return FailedPreconditionError("cannot open '" + path + "': " + Errno(err));
  }
  FdCloser closer(fd);
  struct stat st {};
  if (::fstat(fd, &st) != 0) return InternalError("stat of '" + path + "': " + Errno(errno));
  if (!S_ISREG(st.st_mode)) return FailedPreconditionError("'" + path + "' is not a regular file");
  if (static_cast<uint64_t>(st.st_size) > max_bytes) {
    return FailedPreconditionError("'" + path + "' is " + std::to_string(st.st_size) +
                                   " bytes; at most " + std::to_string(max_bytes) +
                                   " are accepted");
  }
  std::string data;
  data.resize(static_cast<size_t>(st.st_size));
  size_t done = 0;
  for (;;) {
    if (done == data.size()) {
      // The file may have grown since fstat; read what is there, up to the limit.
      if (data.size() >= max_bytes + 1) break;
      data.resize(std::min(max_bytes + 1, data.size() + 4096));
    }
    const ssize_t n = ::read(fd, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return InternalError("reading '" + path + "': " + Errno(errno));
    }
    if (n == 0) break;
    done += static_cast<size_t>(n);
  }
  data.resize(done);
  if (data.size() > max_bytes) {
    return FailedPreconditionError("'" + path + "' is larger than " + std::to_string(max_bytes) +
                                   " bytes");
  }
  return data;
}

}  // namespace panoloc::storage::internal
