#include "tools/eval/experiments.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "daemon/config.h"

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
  EXPECT_EQ(KnownMethods(), (std::vector<std::string>{"paper", "best", "warp"}));
}

TEST(ExperimentsTest, ReturnRefusesTheHeadingOnlyMethod) {
  ExperimentConfig c;
  c.methods = {"warp"};
  c.quick = true;
  try {
    RunReturn(c, nullptr);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("warp"), std::string::npos) << e.what();
  }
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

// A quick return experiment (3 kidnappings) with method "best": the daemon's own engine in
// process, here in the small world "tiny" with a fast learning configuration (as
// tests/daemon_test.cc's) applied on top of the daemon's defaults. Every trial is a go-to goal of
// the engine; each reports its kidnap-recovery fields and the final approach's steps.
TEST(ExperimentsTest, QuickReturnDrivesTheDaemonsEngine) {
  ExperimentConfig c;
  c.quick = true;
  c.seed = 1;
  c.world = "tiny";
  c.spot_distance_m = 0.4;
  c.kidnap_radius_m = 0.4;
  c.methods = {"best"};
  daemon::DaemonSettings settings;
  ASSERT_EQ(daemon::ApplyConfigText("calibration { sweep_frames: 60 em_max_iterations: 40 }\n"
                                    "learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 "
                                    "self_check_frames: 15 drift_correction: false }\n",
                                    "fast.conf", &settings),
            "");
  c.engine = settings.engine;
  c.engine_config = "fast.conf";
  const nlohmann::json r = RunReturn(c, nullptr);
  ASSERT_EQ(r["experiment"], "return");
  EXPECT_EQ(r["config"]["daemon_config"], "fast.conf");
  const auto& target = r["config"]["target"];
  ASSERT_EQ(r["samples"].size(), 3u);
  for (const auto& s : r["samples"]) {
    EXPECT_EQ(s["method"], "best");
    ASSERT_TRUE(s.contains("final_steps")) << s.dump();
    EXPECT_LE(s["final_steps"].get<int>(), c.engine.go_to.final_approach.max_steps);
    ASSERT_TRUE(s.contains("first_within_s")) << s.dump();
    ASSERT_TRUE(s.contains("reason")) << s.dump();
    EXPECT_NEAR(s["final_distance_m"].get<double>(),
                std::hypot(s["final"][0].get<double>() - target[0].get<double>(),
                           s["final"][1].get<double>() - target[1].get<double>()),
                1e-9);
  }
  const auto& k = r["summary"]["best"]["kidnap"];
  EXPECT_EQ(k["kidnappings"].get<int>(), 3);
  EXPECT_GE(k["heading_filter_restarts"].get<int>(), 0);
}

// return runs each method through the daemon's engine with the daemon preset of that name.
TEST(ExperimentsTest, ReturnMethodsAreTheDaemonsPresets) {
  ExperimentConfig c;
  const daemon::EngineOptions paper = EngineOptionsFor(c, "paper");
  EXPECT_EQ(paper.localization.position_method, "multi_spot");
  EXPECT_FALSE(paper.localization.heading_filter);
  EXPECT_FALSE(paper.localization.localizer.match_all_spots);
  EXPECT_FALSE(paper.learning.drift_correction);
  const daemon::EngineOptions best = EngineOptionsFor(c, "best");
  EXPECT_EQ(best.localization.position_method,
            daemon::EngineOptions{}.localization.position_method);
  c.engine_by_method["paper"] = best;  // panoloc-eval's --config and flags land here
  EXPECT_EQ(EngineOptionsFor(c, "paper").localization.position_method, "mcl");
  EXPECT_THROW(EngineOptionsFor(c, "warp"), std::invalid_argument);
}

// The same seed gives the same samples: the engine is stepped frame by frame.
TEST(ExperimentsTest, QuickReturnWithTheEngineIsDeterministic) {
  ExperimentConfig c;
  c.quick = true;
  c.trials = 1;
  c.world = "tiny";
  c.spot_distance_m = 0.4;
  c.kidnap_radius_m = 0.4;
  c.methods = {"best"};
  daemon::DaemonSettings settings;
  ASSERT_EQ(daemon::ApplyConfigText("calibration { sweep_frames: 60 em_max_iterations: 40 }\n"
                                    "learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 "
                                    "self_check_frames: 15 drift_correction: false }\n"
                                    "go_to { timeout_s: 20 }\n",
                                    "fast.conf", &settings),
            "");
  c.engine = settings.engine;
  const nlohmann::json a = RunReturn(c, nullptr);
  const nlohmann::json b = RunReturn(c, nullptr);
  EXPECT_EQ(a["samples"], b["samples"]);
}

}  // namespace
}  // namespace panoloc::eval
