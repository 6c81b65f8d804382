// The recording wrapper keeps the fake robot's simulator controls: the true pose, and the
// check the teleport guard asks before a teleport (a pose outside the room or in furniture).

#include "daemon/recorder.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

namespace panoloc::daemon {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

class RecorderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-recorder-test-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::unique_ptr<Robot> Recording() {
    SimRobotOptions sim;
    sim.world = "tiny";
    std::string error;
    auto robot = MakeSimRobot(sim, &error);
    EXPECT_NE(robot, nullptr) << error;
    if (!robot) return nullptr;
    RecordOptions record;
    record.path = dir_ + "/run.mcap";
    auto recording = MakeRecordingRobot(std::move(robot), record, &error);
    EXPECT_NE(recording, nullptr) << error;
    return recording;
  }
  std::string dir_;
};

TEST_F(RecorderTest, ForwardsWhyTheRobotCannotStandThere) {
  SimRobotOptions sim;
  sim.world = "tiny";
  std::string error;
  auto plain = MakeSimRobot(sim, &error);
  ASSERT_NE(plain, nullptr) << error;
  auto recording = Recording();
  ASSERT_NE(recording, nullptr);
  SimulatorControl* control = recording->simulator();
  ASSERT_NE(control, nullptr);

  const TruePose outside{50.0, 50.0, 0.0};
  const std::string why = control->WhyCannotStand(outside);
  EXPECT_THAT(why, HasSubstr("outside the room"));
  EXPECT_EQ(why, plain->simulator()->WhyCannotStand(outside));
  // Where the robot stands now is fine.
  EXPECT_EQ(control->WhyCannotStand(control->GetTruePose()), "");
}

}  // namespace
}  // namespace panoloc::daemon
