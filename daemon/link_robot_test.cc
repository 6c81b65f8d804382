// LinkRobot against a scripted robot on loopback: what the daemon does with frames out of
// order, oversized messages, a replacing connection, and how time and odometry continue when a
// robot comes back. Waits are on replies with timeouts (NextFrame's own), never sleeps.

#include "daemon/link_robot.h"

#include <gtest/gtest.h>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>

#include "daemon/link_codec.h"
#include "proto/framing.h"
#include "proto/link.pb.h"

namespace panoloc::daemon {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;

uint16_t PortOf(const Robot& robot) {
  const std::string d = robot.Describe();  // "link:127.0.0.1:PORT (...)"
  const auto colon = d.rfind(':', d.find(' '));
  return static_cast<uint16_t>(std::stoi(d.substr(colon + 1)));
}

// A robot that streams (not on request), written message by message by the test.
class ScriptedRobot {
 public:
  explicit ScriptedRobot(uint16_t port) : socket_(io_) {
    socket_.connect({asio::ip::make_address("127.0.0.1"), port});
  }
  void Hello(uint32_t width = 416) {
    link::RobotMessage m;
    auto* h = m.mutable_hello();
    h->set_link_version(link::kLinkVersion);
    h->set_robot_name("scripted");
    h->mutable_camera()->set_width(width);
    h->mutable_camera()->set_height(320);
    h->mutable_camera()->set_horizontal_fov_deg(56.9);
    h->mutable_camera()->set_pixel_format(link::PIXEL_FORMAT_YCBCR422);
    h->mutable_camera()->set_frame_period_s(0.1);
    Send(m);
  }
  void Frame(uint64_t sequence, double time_s, double odometry_x) {
    link::RobotMessage m;
    auto* f = m.mutable_frame();
    f->set_sequence(sequence);
    f->set_capture_time_s(time_s);
    f->set_width(416);
    f->set_height(320);
    f->set_pixel_format(link::PIXEL_FORMAT_YCBCR422);
    link::EncodeImage(core::YCbCrImage(416, 320), link::PIXEL_FORMAT_YCBCR422, 0,
                      f->mutable_data());
    f->mutable_odometry()->set_x_m(odometry_x);
    Send(m);
  }
  void Send(const link::RobotMessage& m) { SendRaw(wire::EncodeFrame(m)); }
  void SendRaw(const std::string& bytes) { asio::write(socket_, asio::buffer(bytes)); }
  // The next message from the daemon that is not a command (Welcome or Refused).
  link::DaemonMessage NextReply() {
    while (true) {
      uint8_t byte = 0;
      size_t used = 0;
      boost::system::error_code ec;
      while (asio::read(socket_, asio::buffer(&byte, 1), ec) == 1) {
        if (decoder_.Feed(&byte, 1, &used) == wire::FrameDecoder::Result::kFrame) break;
      }
      link::DaemonMessage m;
      if (ec) return m;
      m.ParseFromString(decoder_.payload());
      if (m.has_welcome() || m.has_refused()) return m;
    }
  }

 private:
  asio::io_context io_;
  tcp::socket socket_;
  wire::FrameDecoder decoder_;
};

std::unique_ptr<Robot> Make(double timeout_s = 10) {
  LinkRobotOptions o;
  o.port = 0;
  o.timeout_s = timeout_s;
  std::string error;
  auto robot = MakeLinkRobot(o, &error);
  EXPECT_NE(robot, nullptr) << error;
  return robot;
}

std::string FaultOf(Robot& robot) {
  try {
    robot.NextFrame();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no fault)";
}

TEST(LinkRobotTest, FramesArriveWithTheirOdometry) {
  auto robot = Make();
  ScriptedRobot r(PortOf(*robot));
  r.Hello();
  EXPECT_TRUE(r.NextReply().has_welcome());
  r.Frame(1, 5.0, 0.25);
  const RobotFrame f = robot->NextFrame();
  EXPECT_EQ(f.time_s, 5.0);
  EXPECT_EQ(f.odometry.x, 0.25);
  EXPECT_EQ(f.image.width, 416);
  EXPECT_EQ(f.image.At(3, 3), (core::YCbCr{0, 128, 128}));
  EXPECT_NE(robot->Describe().find("(robot 'scripted' from 127.0.0.1:"), std::string::npos);
  EXPECT_EQ(robot->frame_period_s(), 0.1);
  EXPECT_EQ(robot->simulator(), nullptr);
}

TEST(LinkRobotTest, AFrameOutOfOrderIsAFaultAndTheRobotIsToldWhy) {
  auto robot = Make();
  ScriptedRobot r(PortOf(*robot));
  r.Hello();
  EXPECT_TRUE(r.NextReply().has_welcome());
  r.Frame(3, 1.0, 0.0);
  robot->NextFrame();
  r.Frame(2, 1.1, 0.0);
  const auto refused = r.NextReply();
  EXPECT_EQ(refused.refused().reason(), "frame out of order: sequence 2 after 3");
  EXPECT_NE(FaultOf(*robot).find("robot link lost: robot 'scripted' (127.0.0.1:"),
            std::string::npos);
}

TEST(LinkRobotTest, AnOversizedMessageIsRefusedBeforeItIsRead) {
  auto robot = Make();
  ScriptedRobot r(PortOf(*robot));
  r.Hello();
  EXPECT_TRUE(r.NextReply().has_welcome());
  std::string prefix;
  wire::AppendVarint(2u << 20, &prefix);
  r.SendRaw(prefix);
  EXPECT_EQ(r.NextReply().refused().reason(),
            "a message of 2097152 bytes exceeds the link's limit of 1048576 bytes");
  EXPECT_NE(FaultOf(*robot).find("exceeds the link's limit"), std::string::npos);
}

TEST(LinkRobotTest, AnotherCameraIsRefusedNamingTheOptions) {
  auto robot = Make();
  ScriptedRobot r(PortOf(*robot));
  r.Hello(640);
  const std::string reason = r.NextReply().refused().reason();
  EXPECT_NE(reason.find("hello refused: the robot's camera is 640x320"), std::string::npos)
      << reason;
  EXPECT_NE(reason.find(",width=640,height=320,hfov_deg=56.9)"), std::string::npos) << reason;
}

// A robot that restarts starts its clock and odometry at zero again; the engine sees both
// continue from where they were.
TEST(LinkRobotTest, ARobotThatComesBackContinuesTimeAndOdometry) {
  auto robot = Make();
  {
    ScriptedRobot r(PortOf(*robot));
    r.Hello();
    EXPECT_TRUE(r.NextReply().has_welcome());
    r.Frame(1, 10.0, 1.5);
    EXPECT_EQ(robot->NextFrame().time_s, 10.0);
  }
  EXPECT_NE(FaultOf(*robot).find("robot link lost"), std::string::npos);
  ScriptedRobot again(PortOf(*robot));
  again.Hello();
  EXPECT_TRUE(again.NextReply().has_welcome());
  again.Frame(1, 0.0, 0.0);
  RobotFrame f = robot->NextFrame();
  EXPECT_DOUBLE_EQ(f.time_s, 10.1);  // one frame period after the last
  EXPECT_DOUBLE_EQ(f.odometry.x, 1.5);
  again.Frame(2, 0.1, 0.5);
  f = robot->NextFrame();
  EXPECT_DOUBLE_EQ(f.time_s, 10.2);
  EXPECT_DOUBLE_EQ(f.odometry.x, 2.0);
}

TEST(LinkRobotTest, NoRobotWithinTheTimeoutIsAFaultNamingTheAddress) {
  auto robot = Make(0.2);
  EXPECT_NE(FaultOf(*robot).find("no robot connected to the link at 127.0.0.1:"),
            std::string::npos);
}

TEST(LinkRobotTest, SpecOptionsAreParsedAndBadOnesNamed) {
  LinkRobotOptions o;
  EXPECT_EQ(
      ParseLinkRobotSpec("link:0.0.0.0:7879,width=640,height=480,hfov_deg=60,timeout_s=2", &o), "");
  EXPECT_EQ(o.address, "0.0.0.0");
  EXPECT_EQ(o.port, 7879);
  EXPECT_EQ(o.camera.width, 640);
  EXPECT_EQ(o.camera.horizontal_fov_deg, 60);
  EXPECT_EQ(o.timeout_s, 2);
  EXPECT_NE(ParseLinkRobotSpec("link:127.0.0.1:7879,fps=3", &o).find("unknown option 'fps'"),
            std::string::npos);
  EXPECT_NE(ParseLinkRobotSpec("link:", &o).find("needs the address"), std::string::npos);
  EXPECT_NE(ParseLinkRobotSpec("link:127.0.0.1:7879,width=-1", &o).find("positive number"),
            std::string::npos);
}

}  // namespace
}  // namespace panoloc::daemon
