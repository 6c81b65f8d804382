#include "daemon/config.h"

#include <gtest/gtest.h>

namespace panoloc::daemon {
namespace {

TEST(ConfigTest, DefaultsAreValid) {
  DaemonSettings s;
  EXPECT_EQ(s.engine.Validate(), "");
  EXPECT_EQ(ApplyConfigText("", "empty.conf", &s), "");
}

TEST(ConfigTest, AppliesFieldsAndKeepsTheOthers) {
  DaemonSettings s;
  const double turn = s.engine.learning.scan.body_turn_rate_deg_s;
  ASSERT_EQ(ApplyConfigText(R"(
      listen: "0.0.0.0:9000"
      learning { min_views_per_sector: 3 }
      localization { normalization: "by_self" smoothing: 0.1 }
      go_to { arrival_radius_m: 0.2 }
      sim { start_x_m: 1 start_y_m: 2 }
    )",
                            "a.conf", &s),
            "");
  EXPECT_EQ(s.server.address, "0.0.0.0");
  EXPECT_EQ(s.server.port, 9000);
  EXPECT_EQ(s.engine.learning.scan.min_views_per_sector, 3);
  EXPECT_EQ(s.engine.learning.scan.body_turn_rate_deg_s, turn);
  EXPECT_EQ(s.engine.localization.localizer.multi_spot.normalization,
            core::ConfidenceNormalization::kBySelf);
  EXPECT_DOUBLE_EQ(s.engine.localization.localizer.multi_spot.smoothing, 0.1);
  EXPECT_DOUBLE_EQ(s.engine.go_to.controller.arrival_radius_m, 0.2);
  EXPECT_TRUE(s.sim.has_start);
  EXPECT_DOUBLE_EQ(s.sim.start_y, 2.0);
}

TEST(ConfigTest, UnknownFieldIsAnErrorNamingFileLineAndField) {
  DaemonSettings s;
  const std::string err = ApplyConfigText("\nlearning { min_views: 3 }\n", "b.conf", &s);
  EXPECT_NE(err.find("b.conf:2"), std::string::npos) << err;
  EXPECT_NE(err.find("min_views"), std::string::npos) << err;
}

TEST(ConfigTest, BadValuesNameTheField) {
  DaemonSettings s;
  std::string err = ApplyConfigText("go_to { arrival_radius_m: -1 }", "c.conf", &s);
  EXPECT_NE(err.find("arrival_radius_m"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("localization { normalization: \"sideways\" }", "c.conf", &s);
  EXPECT_NE(err.find("normalization"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("localization { position_method: \"magic\" }", "c.conf", &s);
  EXPECT_NE(err.find("position_method"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("listen: \"nowhere\"", "c.conf", &s);
  EXPECT_NE(err.find("listen"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("calibration { sweep_frames: 0 }", "c.conf", &s);
  EXPECT_NE(err.find("sweep_frames"), std::string::npos) << err;
}

TEST(ConfigTest, ListenAddresses) {
  std::string a;
  uint16_t p = 0;
  EXPECT_EQ(ParseListenAddress("127.0.0.1:0", &a, &p), "");
  EXPECT_EQ(p, 0);
  EXPECT_EQ(ParseListenAddress("[::1]:7878", &a, &p), "");
  EXPECT_EQ(a, "::1");
  EXPECT_EQ(p, 7878);
  EXPECT_NE(ParseListenAddress("127.0.0.1", &a, &p), "");
  EXPECT_NE(ParseListenAddress("127.0.0.1:70000", &a, &p), "");
  EXPECT_NE(ParseListenAddress(":80", &a, &p), "");
  EXPECT_NE(ParseListenAddress("host:8x", &a, &p), "");
  EXPECT_TRUE(IsLoopbackAddress("127.0.0.1"));
  EXPECT_TRUE(IsLoopbackAddress("127.1.2.3"));
  EXPECT_TRUE(IsLoopbackAddress("::1"));
  EXPECT_TRUE(IsLoopbackAddress("localhost"));
  EXPECT_FALSE(IsLoopbackAddress("0.0.0.0"));
  EXPECT_FALSE(IsLoopbackAddress("192.168.1.5"));
}

TEST(ConfigTest, RobotSpecs) {
  SimRobotOptions o;
  EXPECT_EQ(ParseRobotSpec("sim", &o), "");
  EXPECT_EQ(ParseRobotSpec("sim:tiny", &o), "");
  EXPECT_EQ(o.world, "tiny");
  EXPECT_NE(ParseRobotSpec("sim:", &o), "");
  EXPECT_NE(ParseRobotSpec("aibo:10.0.0.2", &o), "");
}

}  // namespace
}  // namespace panoloc::daemon
