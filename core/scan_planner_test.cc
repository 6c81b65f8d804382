#include "core/scan_planner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(ScanPlannerTest, SweepsTheHeadBetweenTheLimitsWhileTheBodyTurns) {
  ScanOptions o;
  ScanPlanner planner(o);
  std::array<uint16_t, kNumSectors> seen{};
  ScanCommand c = planner.Next(seen, 0.0, 0.0, 0.0);
  EXPECT_FALSE(c.done);
  EXPECT_NEAR(c.head_pan_target_rad, 75 * kDeg, 1e-12);
  EXPECT_NEAR(c.body_turn_rate_rad_s, 20 * kDeg, 1e-12);
  c = planner.Next(seen, 74 * kDeg, 0.1, 1.0);  // reached the left limit: sweep back
  EXPECT_NEAR(c.head_pan_target_rad, -75 * kDeg, 1e-12);
  c = planner.Next(seen, 10 * kDeg, 0.2, 1.5);  // on the way: keep going
  EXPECT_NEAR(c.head_pan_target_rad, -75 * kDeg, 1e-12);
}

TEST(ScanPlannerTest, DoneWhenEverySectorSeenEnoughAndTheBodyTurnedOnce) {
  ScanOptions o;
  o.min_views_per_sector = 5;
  ScanPlanner planner(o);
  std::array<uint16_t, kNumSectors> seen{};
  seen.fill(5);
  seen[17] = 4;
  ScanCommand c = planner.Next(seen, 0.0, 2 * std::numbers::pi, 10.0);
  EXPECT_FALSE(c.done);
  EXPECT_NEAR(c.coverage, 79.0 / 80.0, 1e-12);
  seen[17] = 5;
  c = planner.Next(seen, 0.0, 6.0, 10.0);  // covered, but the body has not turned 360 degrees
  EXPECT_FALSE(c.done);
  c = planner.Next(seen, 0.0, 2 * std::numbers::pi, 10.0);
  EXPECT_TRUE(c.done);
  EXPECT_TRUE(c.complete);
  EXPECT_DOUBLE_EQ(c.coverage, 1.0);
}

TEST(ScanPlannerTest, GivesUpAfterMaxDuration) {
  ScanOptions o;
  o.max_duration_s = 30;
  ScanPlanner planner(o);
  std::array<uint16_t, kNumSectors> seen{};
  const ScanCommand c = planner.Next(seen, 0.0, 10.0, 30.0);
  EXPECT_TRUE(c.done);
  EXPECT_FALSE(c.complete);
  o.min_views_per_sector = 0;
  EXPECT_NE(o.Validate().find("min_views_per_sector"), std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
