#include "daemon/log.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace panoloc::daemon {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// Answers every request at once: GetStatus OK, a learn accepted as goal 7, the rest NOT_FOUND.
class FakeService : public Service {
 public:
  void Handle(uint64_t, const proto::Request& request, ReplyFn reply) override {
    if (request.has_get_status()) return reply(OkReply(request.id()));
    if (request.has_start_goal()) {
      proto::Reply r = OkReply(request.id());
      r.mutable_start_goal()->set_goal_id(7);
      return reply(r);
    }
    reply(MakeReply(request.id(), proto::Status::NOT_FOUND, "no spot named 'x'"));
  }
};

class CountingSink : public EventSink {
 public:
  void Publish(proto::Event, uint64_t) override { ++events; }
  int events = 0;
};

class LogTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SetLogOutput([this](const std::string& line) { lines.push_back(line); });
    SetLogLevel(LogLevel::kInfo);
  }
  void TearDown() override {
    SetLogOutput({});
    SetLogLevel(LogLevel::kInfo);
  }
  std::vector<std::string> lines;
};

TEST_F(LogTest, ParsesTheLevelNames) {
  LogLevel level;
  EXPECT_TRUE(ParseLogLevel("debug", &level));
  EXPECT_EQ(level, LogLevel::kDebug);
  EXPECT_TRUE(ParseLogLevel("error", &level));
  EXPECT_EQ(level, LogLevel::kError);
  EXPECT_FALSE(ParseLogLevel("verbose", &level));
}

TEST_F(LogTest, OneLinePerRequestWithSessionKindAndStatus) {
  FakeService inner;
  LoggingService service(&inner);
  int replies = 0;
  proto::Request learn;
  learn.set_id(1);
  learn.mutable_start_goal()->mutable_learn_spot()->set_name("kitchen");
  service.Handle(3, learn, [&](proto::Reply r) {
    ++replies;
    EXPECT_EQ(r.start_goal().goal_id(), 7u);
  });
  proto::Request forget;
  forget.set_id(2);
  forget.mutable_forget_spot()->set_name("x");
  service.Handle(3, forget, [&](proto::Reply) { ++replies; });
  proto::Request status;
  status.set_id(3);
  status.mutable_get_status();
  service.Handle(4, status, [&](proto::Reply) { ++replies; });  // debug: not at info
  EXPECT_EQ(replies, 3);
  EXPECT_THAT(lines, ElementsAre("<6>panolocd: info: session 3: start_goal (learn spot "
                                 "'kitchen'): OK (goal 7 accepted)\n",
                                 "<4>panolocd: warning: session 3: forget_spot: NOT_FOUND: no "
                                 "spot named 'x'\n"));
  SetLogLevel(LogLevel::kDebug);
  service.Handle(4, status, [&](proto::Reply) {});
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[2], "<7>panolocd: debug: session 4: get_status: OK\n");
}

TEST_F(LogTest, StateChangesPhasesAndResults) {
  CountingSink inner;
  LoggingSink sink(&inner);
  proto::Event e;
  e.mutable_state()->set_state(proto::ENGINE_STATE_FAULT);
  e.mutable_state()->set_previous(proto::ENGINE_STATE_LOCALIZING);
  e.mutable_state()->set_reason("robot failed: link down");
  sink.Publish(e, 0);
  proto::Event p;
  p.mutable_goal_progress()->set_goal_id(5);
  p.mutable_goal_progress()->set_phase("scanning");
  p.mutable_goal_progress()->set_fraction(0.25);
  sink.Publish(p, 1);
  p.mutable_goal_progress()->set_fraction(0.5);
  sink.Publish(p, 1);  // same phase: no line
  proto::Event r;
  r.mutable_goal_result()->set_goal_id(5);
  r.mutable_goal_result()->set_state(proto::GoalInfo::ABORTED);
  r.mutable_goal_result()->set_reason("nothing stored");
  sink.Publish(r, 1);
  EXPECT_EQ(inner.events, 4);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0], "<3>panolocd: error: state localizing -> fault: robot failed: link down\n");
  EXPECT_EQ(lines[1], "<6>panolocd: info: goal 5: scanning (25%)\n");
  EXPECT_THAT(lines[2], HasSubstr("<4>panolocd: warning: goal 5 ABORTED: nothing stored"));
}

}  // namespace
}  // namespace panoloc::daemon
