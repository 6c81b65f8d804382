#include "tools/eval/experiments.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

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

// Best's translation goal (largest error <= 6 degrees over the child's room's 1.5 m line), on
// the quick run's 7 positions: met by best with the axial-parallax fit (measured, seed 1: 5.79
// degrees; the paper's method 7.89) and missed by the heading filter alone (8.13), the same
// frames in both runs.
TEST(ExperimentsTest, QuickTranslationInTheChildsRoomMeetsTheGoalWithTheAxialParallaxFit) {
  ExperimentConfig c;
  c.world = "childs_room";
  c.quick = true;
  c.seed = 1;
  c.methods = {"paper", "best"};
  const nlohmann::json fit = RunTranslation(c, nullptr);
  c.axial_window_frames = 0;
  const nlohmann::json filter = RunTranslation(c, nullptr);
  EXPECT_EQ(fit["axial_window_frames"], 40);
  EXPECT_EQ(filter["axial_window_frames"], 0);
  ASSERT_EQ(fit["samples"].size(), filter["samples"].size());
  EXPECT_GE(fit["samples"].size(), 14u);  // 7 positions, 2 methods
  const double fit_max = fit["summary"]["best"]["max_abs_error_deg"];
  const double filter_max = filter["summary"]["best"]["max_abs_error_deg"];
  const double paper_max = fit["summary"]["paper"]["max_abs_error_deg"];
  EXPECT_LE(fit_max, 6.0) << fit["summary"].dump();
  EXPECT_LT(fit_max, paper_max);
  EXPECT_GT(filter_max, 6.0) << filter["summary"].dump();
  // The paper's method does not use the fit: the same figures in both runs.
  EXPECT_EQ(filter["summary"]["paper"], fit["summary"]["paper"]);
}

// A quick return experiment (3 kidnappings) with method "best": the target it imprints per view
// direction lies near the true centre, every trial reports its kidnap-recovery fields, and the
// filter finds the robot again after most kidnappings. Measured (seed 1): target 0.06 m
// off; the estimate came within 0.3 m of the truth 0.7, 0.5 and 1.3 s after the three
// kidnappings (with alpha_fast 0.1: 0.03 m; 2.9, 0.2 and 4.4 s).
TEST(ExperimentsTest, QuickReturnImprintsTheTargetNearTheCentreAndRecoversFromKidnappings) {
  ExperimentConfig c;
  c.quick = true;
  c.seed = 1;
  c.methods = {"best"};
  const nlohmann::json r = RunReturn(c, nullptr);
  ASSERT_EQ(r["experiment"], "return");
  EXPECT_EQ(r["config"]["alpha_fast"].get<double>(), core::MclOptions{}.alpha_fast);
  const auto& target = r["config"]["target"];
  const auto& imprinted = r["best_target_estimate"];
  EXPECT_LT(std::hypot(imprinted[0].get<double>() - target[0].get<double>(),
                       imprinted[1].get<double>() - target[1].get<double>()),
            0.3)
      << imprinted.dump();
  // The spots' frames were refined; the first fixes the map frame, the rest stay in range.
  const auto& corrections = r["spot_frame_corrections_deg"];
  ASSERT_EQ(corrections.size(), 4u);
  EXPECT_EQ(corrections[0].get<double>(), 0.0);
  for (const auto& c : corrections) EXPECT_LE(std::abs(c.get<double>()), 8.0);
  ASSERT_EQ(r["samples"].size(), 3u);
  int found = 0;
  for (const auto& s : r["samples"]) {
    ASSERT_TRUE(s.contains("restarts")) << s.dump();
    EXPECT_GE(s["restarts"].get<int>(), 0);
    // The final approach runs only after an arrival, at most 3 times.
    ASSERT_TRUE(s.contains("final_steps")) << s.dump();
    EXPECT_LE(s["final_steps"].get<int>(), 3);
    if (s["status"] != "arrived") {
      EXPECT_EQ(s["final_steps"].get<int>(), 0) << s.dump();
    }
    ASSERT_TRUE(s.contains("first_within_s")) << s.dump();
    found += !s["first_within_s"].is_null() && s["first_within_s"].get<double>() <= 10.0;
    EXPECT_NEAR(s["final_distance_m"].get<double>(),
                std::hypot(s["final"][0].get<double>() - target[0].get<double>(),
                           s["final"][1].get<double>() - target[1].get<double>()),
                1e-9);
  }
  EXPECT_GE(found, 2);
  const auto& k = r["summary"]["best"]["kidnap"];
  EXPECT_EQ(k["kidnappings"].get<int>(), 3);
  EXPECT_GE(k["filter_restarts"].get<int>(), 0);
}

}  // namespace
}  // namespace panoloc::eval
