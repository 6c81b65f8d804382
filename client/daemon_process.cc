#include "client/daemon_process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

namespace panoloc::client {

namespace {

// What a file holds from byte `from` on, at most its last `max_chars`, without the trailing
// newlines; "" when it cannot be read.
std::string FileTail(const std::string& path, std::uintmax_t from, std::size_t max_chars) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "";
  in.seekg(static_cast<std::streamoff>(from));
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  if (text.size() > max_chars) text = "..." + text.substr(text.size() - max_chars);
  return text;
}

}  // namespace

std::string FindDaemonBinary() {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    for (const auto& candidate :
         {self.parent_path() / "panolocd", self.parent_path().parent_path() / "daemon" / "panolocd",
          self.parent_path().parent_path() / "bin" / "panolocd"}) {
      if (std::filesystem::is_regular_file(candidate, ec)) return candidate.string();
    }
  }
  return "panolocd";
}

DaemonProcess::~DaemonProcess() { Stop(); }

Status DaemonProcess::Start(const std::string& binary, const std::vector<std::string>& args,
                            std::chrono::milliseconds timeout, std::unique_ptr<DaemonProcess>* out,
                            bool quiet, const std::string& stderr_path) {
  // Where the daemon's messages of this start begin in stderr_path (it is appended to).
  std::uintmax_t log_start = 0;
  if (quiet && !stderr_path.empty()) {
    std::error_code ec;
    log_start = std::filesystem::file_size(stderr_path, ec);
    if (ec) log_start = 0;
  }
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0) {
    return {proto::Status::INTERNAL, std::string("pipe: ") + std::strerror(errno)};
  }
  std::vector<std::string> argv_strings = {binary};
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : argv_strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(pipe_fds[0]);
    ::close(pipe_fds[1]);
    return {proto::Status::INTERNAL, std::string("fork: ") + std::strerror(errno)};
  }
  if (pid == 0) {
    ::dup2(pipe_fds[1], STDOUT_FILENO);
    if (quiet) {
      const int err = ::open(stderr_path.empty() ? "/dev/null" : stderr_path.c_str(),
                             O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (err >= 0) ::dup2(err, STDERR_FILENO);
    }
    ::execvp(argv[0], argv.data());
    const std::string msg = "cannot run " + binary + ": " + std::strerror(errno) + "\n";
    (void)!::write(STDERR_FILENO, msg.data(), msg.size());
    ::_exit(127);
  }
  ::close(pipe_fds[1]);
  std::unique_ptr<DaemonProcess> proc(new DaemonProcess());
  proc->pid_ = pid;

  // Read the first line.
  std::string line;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  bool done = false;
  while (!done) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{pipe_fds[0], POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char c;
    const ssize_t n = ::read(pipe_fds[0], &c, 1);
    if (n <= 0) break;  // EOF: it exited
    if (c == '\n') {
      done = true;
    } else {
      line.push_back(c);
    }
  }
  // Keep draining stdout in the background would need a thread; the daemon writes only this one
  // line, so the pipe can be closed (later writes get EPIPE, which the daemon ignores).
  ::close(pipe_fds[0]);
  const std::string prefix = "listening on ";
  if (!done || line.rfind(prefix, 0) != 0) {
    proc->Stop(std::chrono::milliseconds(2000));
    std::string why = line.empty() ? "" : ": '" + line + "'";
    if (!quiet) {
      if (line.empty()) why = " (see its messages above)";
    } else if (stderr_path.empty()) {
      why += " (its messages were discarded)";
    } else if (const std::string said = FileTail(stderr_path, log_start, 2000); !said.empty()) {
      // Its messages went to the log: say what it said (e.g. the bad configuration key).
      why += ": " + said;
    } else {
      why += " (nothing in " + stderr_path + ")";
    }
    return {proto::Status::UNAVAILABLE, "panolocd (" + binary + ") did not come up" + why};
  }
  const std::string endpoint = line.substr(prefix.size());
  const auto colon = endpoint.rfind(':');
  proc->host_ = endpoint.substr(0, colon);
  if (!proc->host_.empty() && proc->host_.front() == '[') {
    proc->host_ = proc->host_.substr(1, proc->host_.size() - 2);
  }
  proc->port_ = static_cast<uint16_t>(std::stoul(endpoint.substr(colon + 1)));
  *out = std::move(proc);
  return Status::Ok();
}

int DaemonProcess::Stop(std::chrono::milliseconds grace) {
  if (pid_ <= 0) return exit_status_;
  ::kill(pid_, SIGTERM);
  // Wait for the exit on a pidfd (readable when the child terminates), at most `grace`.
  const int pidfd = static_cast<int>(::syscall(SYS_pidfd_open, pid_, 0));
  if (pidfd >= 0) {
    pollfd p{pidfd, POLLIN, 0};
    ::poll(&p, 1, static_cast<int>(grace.count()));
    ::close(pidfd);
  }
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, pidfd >= 0 ? WNOHANG : 0);
  if (r == pid_) {
    exit_status_ = status;
  } else {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, &status, 0);
    exit_status_ = -1;
  }
  pid_ = -1;
  return exit_status_;
}

void DaemonProcess::Kill() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  int status = 0;
  ::waitpid(pid_, &status, 0);
  pid_ = -1;
  exit_status_ = -1;
}

}  // namespace panoloc::client
