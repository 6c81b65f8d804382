// systemd notification: the datagrams panolocd sends to $NOTIFY_SOCKET (a socket the test binds
// in systemd's place), from the notifier with a fake engine and from the real panolocd. Waits are
// on the datagrams with timeouts, never sleeps.

#include "daemon/systemd_notify.h"

#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/post.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <future>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace panoloc::daemon {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

std::string MakeTempDir() {
  std::string tmpl = (fs::temp_directory_path() / "panoloc-notify-test-XXXXXX").string();
  EXPECT_NE(::mkdtemp(tmpl.data()), nullptr);
  return tmpl;
}

// systemd's side: a bound unix datagram socket that collects what is sent to it.
class FakeSystemd {
 public:
  // `path` starting with '@': abstract namespace.
  explicit FakeSystemd(std::string path) : path_(std::move(path)) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    EXPECT_GE(fd_, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::memcpy(addr.sun_path, path_.data(), path_.size());
    if (path_[0] == '@') addr.sun_path[0] = '\0';
    const socklen_t len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + path_.size());
    EXPECT_EQ(::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), len), 0)
        << std::strerror(errno);
  }
  ~FakeSystemd() {
    ::close(fd_);
    if (path_[0] != '@') ::unlink(path_.c_str());
  }
  const std::string& path() const { return path_; }

  // Receives datagrams until one contains `text`, at most `timeout`. Every datagram received is
  // kept in messages().
  bool WaitFor(const std::string& text, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          end - std::chrono::steady_clock::now());
      if (left.count() <= 0) return false;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char buf[4096];
      const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
      if (n < 0) continue;
      messages_.emplace_back(buf, static_cast<size_t>(n));
      if (messages_.back().find(text) != std::string::npos) return true;
    }
  }
  const std::vector<std::string>& messages() const { return messages_; }
  bool AnyContains(const std::string& text) const {
    for (const auto& m : messages_) {
      if (m.find(text) != std::string::npos) return true;
    }
    return false;
  }
  std::string All() const {
    std::string all;
    for (const auto& m : messages_) all += "[" + m + "]";
    return all;
  }

 private:
  std::string path_;
  int fd_ = -1;
  std::vector<std::string> messages_;
};

// An engine that answers GetStatus at once, or holds the replies until told.
class FakeEngine : public Service {
 public:
  explicit FakeEngine(bool answers) : answers_(answers) {}
  void Handle(uint64_t, const proto::Request& request, ReplyFn reply) override {
    std::unique_lock<std::mutex> lock(mutex_);
    ++calls_;
    cv_.notify_all();
    if (!answers_) {
      held_.push_back({request.id(), std::move(reply)});
      return;
    }
    lock.unlock();
    reply(Answer(request.id()));
  }
  proto::Reply Answer(uint64_t id) {
    proto::Reply reply = OkReply(id);
    reply.mutable_get_status()->set_state(proto::ENGINE_STATE_LOCALIZING);
    reply.mutable_get_status()->set_num_spots(2);
    return reply;
  }
  // Waits until Handle was called `n` times; then answers every held request and from then on
  // every request at once.
  bool StartAnswering(int n, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return calls_ >= n; })) return false;
    answers_ = true;
    auto held = std::move(held_);
    lock.unlock();
    for (auto& [id, reply] : held) reply(Answer(id));
    return true;
  }
  int calls() {
    std::lock_guard<std::mutex> lock(mutex_);
    return calls_;
  }

 private:
  bool answers_;
  std::mutex mutex_;
  std::condition_variable cv_;
  int calls_ = 0;
  std::vector<std::pair<uint64_t, ReplyFn>> held_;
};

// An io_context running on its own thread, as panolocd's.
class IoThread {
 public:
  IoThread() : guard_(io_.get_executor()), thread_([this] { io_.run(); }) {}
  ~IoThread() {
    guard_.reset();  // run() returns once the notifier's timers are cancelled
    thread_.join();
  }
  boost::asio::io_context& io() { return io_; }
  // Runs `f` on the io thread and waits for it.
  template <typename F>
  void Run(F f) {
    std::promise<void> done;
    boost::asio::post(io_, [&] {
      f();
      done.set_value();
    });
    ASSERT_EQ(done.get_future().wait_for(std::chrono::seconds(30)), std::future_status::ready);
  }

 private:
  boost::asio::io_context io_;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> guard_;
  std::thread thread_;
};

TEST(NotifySocketTest, DisabledWithoutPathSendsNothing) {
  NotifySocket socket("");
  EXPECT_FALSE(socket.enabled());
  EXPECT_EQ(socket.Send("READY=1"), "");
}

TEST(NotifySocketTest, NamesTheSocketWhenNobodyListens) {
  const std::string dir = MakeTempDir();
  NotifySocket socket(dir + "/nobody");
  const std::string error = socket.Send("READY=1");
  EXPECT_NE(error.find(dir + "/nobody"), std::string::npos) << error;
  fs::remove_all(dir);
}

TEST(NotifySocketTest, SendsToAnAbstractSocket) {
  FakeSystemd systemd("@panoloc-notify-test-" + std::to_string(::getpid()));
  NotifySocket socket(systemd.path());
  EXPECT_EQ(socket.Send("READY=1"), "");
  ASSERT_TRUE(systemd.WaitFor("READY=1", 10s)) << systemd.All();
}

TEST(WatchdogIntervalTest, FromTheEnvironment) {
  ::unsetenv("WATCHDOG_PID");
  ::unsetenv("WATCHDOG_USEC");
  EXPECT_FALSE(WatchdogIntervalFromEnvironment());
  ::setenv("WATCHDOG_USEC", "30000000", 1);
  ASSERT_TRUE(WatchdogIntervalFromEnvironment());
  EXPECT_EQ(WatchdogIntervalFromEnvironment()->count(), 30000000);
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  EXPECT_TRUE(WatchdogIntervalFromEnvironment());
  ::setenv("WATCHDOG_PID", std::to_string(::getpid() + 1).c_str(), 1);
  EXPECT_FALSE(WatchdogIntervalFromEnvironment());  // meant for another process
  ::unsetenv("WATCHDOG_PID");
  ::setenv("WATCHDOG_USEC", "soon", 1);
  EXPECT_FALSE(WatchdogIntervalFromEnvironment());
  ::unsetenv("WATCHDOG_USEC");
}

TEST(StatusLineTest, NamesTheStateAndAFaultsCause) {
  proto::GetStatusReply status;
  status.set_state(proto::ENGINE_STATE_GOING_TO_TARGET);
  status.set_num_spots(3);
  status.set_sessions(1);
  EXPECT_EQ(StatusLine(status), "going to target (3 spots, 1 client)");
  status.set_state(proto::ENGINE_STATE_FAULT);
  status.set_state_reason("the robot stopped\nsending frames");
  EXPECT_EQ(StatusLine(status), "fault: the robot stopped sending frames (3 spots, 1 client)");
  status.set_state(proto::ENGINE_STATE_IDLE);
  EXPECT_EQ(StatusLine(status).rfind("idle (", 0), 0u);
}

SystemdNotifier::Options FastOptions() {
  SystemdNotifier::Options o;
  o.check_interval = 10ms;
  o.reply_deadline = 100ms;
  o.watchdog = 30s;
  return o;
}

TEST(SystemdNotifierTest, DoesNothingWithoutNotifySocket) {
  FakeEngine engine(true);
  IoThread io;
  auto notifier =
      std::make_unique<SystemdNotifier>(io.io(), &engine, NotifySocket(""), FastOptions());
  EXPECT_FALSE(notifier->enabled());
  io.Run([&] {
    notifier->Ready("listening on 127.0.0.1:1");
    notifier->Stopping();
  });
  EXPECT_EQ(engine.calls(), 0);  // not even a status request
  io.Run([&] { notifier.reset(); });
}

TEST(SystemdNotifierTest, ReadyStatusWatchdogStopping) {
  const std::string dir = MakeTempDir();
  FakeSystemd systemd(dir + "/notify");
  FakeEngine engine(true);
  IoThread io;
  auto notifier = std::make_unique<SystemdNotifier>(io.io(), &engine, NotifySocket(systemd.path()),
                                                    FastOptions());
  io.Run([&] { notifier->Ready("listening on 127.0.0.1:7878"); });
  ASSERT_TRUE(systemd.WaitFor("READY=1", 10s)) << systemd.All();
  ASSERT_TRUE(systemd.WaitFor("WATCHDOG=1", 10s)) << systemd.All();
  EXPECT_TRUE(
      systemd.AnyContains("STATUS=localizing (2 spots, 0 clients), listening on 127.0.0.1:7878"))
      << systemd.All();
  io.Run([&] { notifier->Stopping(); });
  ASSERT_TRUE(systemd.WaitFor("STOPPING=1", 10s)) << systemd.All();
  io.Run([&] { notifier.reset(); });
  fs::remove_all(dir);
}

TEST(SystemdNotifierTest, NoWatchdogWhileTheEngineDoesNotAnswer) {
  const std::string dir = MakeTempDir();
  FakeSystemd systemd(dir + "/notify");
  FakeEngine engine(false);
  IoThread io;
  auto notifier = std::make_unique<SystemdNotifier>(io.io(), &engine, NotifySocket(systemd.path()),
                                                    FastOptions());
  io.Run([&] { notifier->Ready("listening on 127.0.0.1:7878"); });
  ASSERT_TRUE(systemd.WaitFor("STATUS=engine not answering", 10s)) << systemd.All();
  EXPECT_FALSE(systemd.AnyContains("WATCHDOG=1")) << systemd.All();
  // A later check that is answered pets the watchdog again.
  ASSERT_TRUE(engine.StartAnswering(2, 10s));
  ASSERT_TRUE(systemd.WaitFor("WATCHDOG=1", 10s)) << systemd.All();
  EXPECT_TRUE(systemd.AnyContains("STATUS=localizing")) << systemd.All();
  io.Run([&] { notifier.reset(); });
  fs::remove_all(dir);
}

// The real panolocd started as systemd would start it with Type=notify and WatchdogSec=3.
TEST(SystemdNotifierTest, RealDaemonNotifiesReadyStatusWatchdogAndStopping) {
  const std::string dir = MakeTempDir();
  FakeSystemd systemd(dir + "/notify");
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::setenv("NOTIFY_SOCKET", systemd.path().c_str(), 1);
    ::setenv("WATCHDOG_USEC", "3000000", 1);
    ::unsetenv("WATCHDOG_PID");
    const std::string data = dir + "/data";
    std::vector<std::string> args = {PANOLOCD_PATH, "--listen",   "127.0.0.1:0", "--robot",
                                     "sim:tiny",    "--data-dir", data};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(PANOLOCD_PATH, argv.data());
    ::_exit(127);
  }
  ASSERT_TRUE(systemd.WaitFor("READY=1", 60s)) << systemd.All();
  EXPECT_TRUE(systemd.AnyContains("STATUS=starting, listening on 127.0.0.1:")) << systemd.All();
  ASSERT_TRUE(systemd.WaitFor("WATCHDOG=1", 60s)) << systemd.All();
  EXPECT_TRUE(systemd.AnyContains("STATUS=idle (0 spots, 0 clients), listening on 127.0.0.1:"))
      << systemd.All();
  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  EXPECT_TRUE(systemd.WaitFor("STOPPING=1", 60s)) << systemd.All();
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panoloc::daemon
