#include "tools/eval/experiments.h"

#include <cmath>

#include <gtest/gtest.h>

namespace panoloc::eval {
namespace {

TEST(ExperimentsTest, QuickRotationOnTinyWorldFindsTheRotationWithinOneSector) {
  ExperimentConfig c;
  c.world = "tiny";
  c.quick = true;
  c.seed = 3;
  const nlohmann::json r = RunRotation(c, nullptr);
  ASSERT_EQ(r["experiment"], "rotation");
  ASSERT_GE(r["samples"].size(), 7u);  // 0, 15, ..., 90 degrees
  for (const auto& s : r["samples"]) {
    ASSERT_TRUE(s["valid"].get<bool>());
    EXPECT_LE(std::abs(s["error_deg"].get<double>()), 4.5) << s.dump();
    EXPECT_NEAR(s["error_deg"].get<double>(),
                core::WrapDeg(s["estimated_deg"].get<double>() - s["true_deg"].get<double>()),
                1e-9);
  }
  EXPECT_LE(r["summary"]["paper"]["max_abs_error_deg"].get<double>(), 4.5);
}

TEST(ExperimentsTest, UnknownMethodIsRefusedWithTheKnownOnes) {
  try {
    CheckMethods({"paper", "magic"});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("magic"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("paper"), std::string::npos);
  }
}

}  // namespace
}  // namespace panoloc::eval
