#include "tools/eval/experiments.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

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
    EXPECT_NE(std::string(e.what()).find("best"), std::string::npos);
  }
  EXPECT_NO_THROW(CheckMethods({"paper", "best"}));
  EXPECT_EQ(KnownMethods(), (std::vector<std::string>{"paper", "best"}));
}

TEST(ExperimentsTest, UnknownMethodIsRefusedByTheExperimentsToo) {
  ExperimentConfig c;
  c.world = "tiny";
  c.quick = true;
  c.methods = {"bset"};
  try {
    RunRotation(c, nullptr);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bset"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("paper, best"), std::string::npos);
  }
}

// Both methods on the same seed and world in one run; "best" must not be worse than the paper's
// method on the largest error, and every sample must name its method.
TEST(ExperimentsTest, BestBeatsOrEqualsPaperOnAQuickRotationOnTinyWorld) {
  ExperimentConfig c;
  c.world = "tiny";
  c.quick = true;
  c.seed = 3;
  c.methods = {"paper", "best"};
  const nlohmann::json r = RunRotation(c, nullptr);
  ASSERT_EQ(r["methods"], nlohmann::json({"paper", "best"}));
  int paper = 0, best = 0;
  for (const auto& s : r["samples"]) {
    ASSERT_TRUE(s["valid"].get<bool>()) << s.dump();
    paper += s["method"] == "paper";
    best += s["method"] == "best";
    if (s["method"] == "best") {
      EXPECT_GT(s["sigma_deg"].get<double>(), 0.0);
      EXPECT_NEAR(s["error_deg"].get<double>(),
                  core::WrapDeg(s["estimated_deg"].get<double>() - s["true_deg"].get<double>()),
                  1e-9);
    }
  }
  EXPECT_EQ(paper, best);
  EXPECT_GE(paper, 7);
  const double paper_max = r["summary"]["paper"]["max_abs_error_deg"];
  const double best_max = r["summary"]["best"]["max_abs_error_deg"];
  EXPECT_LE(best_max, paper_max) << r["summary"].dump();
  EXPECT_LE(r["summary"]["best"]["median_abs_error_deg"].get<double>(),
            r["summary"]["paper"]["median_abs_error_deg"].get<double>())
      << r["summary"].dump();
}

}  // namespace
}  // namespace panoloc::eval
