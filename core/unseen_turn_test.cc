#include "core/unseen_turn.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

// A frame's alignment that put the rotation at `offset` sectors.
AlignmentResult Vote(int offset, double snr = 2.0) {
  AlignmentResult a;
  a.valid = true;
  a.offset_sectors = ((offset % kNumSectors) + kNumSectors) % kNumSectors;
  a.rotation_deg = WrapDeg(a.offset_sectors * kSectorWidthDeg);
  a.snr = snr;
  return a;
}

// `agreeing` votes spread over offset +-1 sector around `offset`, and `random` votes anywhere.
UnseenTurnCheck Votes(int offset, int agreeing, int random, uint32_t seed = 7) {
  const UnseenTurnOptions o;
  UnseenTurnCheck check;
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> spread(-1, 1), anywhere(0, kNumSectors - 1);
  for (int i = 0; i < agreeing; ++i) check.Add(Vote(offset + spread(rng)), o);
  for (int i = 0; i < random; ++i) check.Add(Vote(anywhere(rng)), o);
  return check;
}

TEST(UnseenTurnTest, VotesNearZeroAreTheOdometrysOwnError) {
  const UnseenTurnOptions o;
  const UnseenTurnVerdict v = Votes(1, 300, 100).Decide(o);
  EXPECT_FALSE(v.turned);
  EXPECT_EQ(v.votes, 400);
  EXPECT_GE(v.agree_with_odometry, 300);
  EXPECT_NEAR(v.turn_deg, 4.5, 1.5);
}

TEST(UnseenTurnTest, AMajorityFarFromZeroIsATurn) {
  const UnseenTurnOptions o;
  const UnseenTurnVerdict v = Votes(20, 300, 100).Decide(o);  // 90 degrees
  EXPECT_TRUE(v.turned);
  EXPECT_NEAR(v.turn_deg, 90.0, 1.5);
  EXPECT_GE(v.agree_with_turn, 300);
  EXPECT_LT(v.agree_with_odometry, 40);
  // Turned the other way.
  const UnseenTurnVerdict back = Votes(-20, 300, 100).Decide(o);
  EXPECT_TRUE(back.turned);
  EXPECT_NEAR(back.turn_deg, -90.0, 1.5);
}

TEST(UnseenTurnTest, AHalfTurnAveragesAcrossTheWrap) {
  const UnseenTurnOptions o;
  UnseenTurnCheck check;
  for (int i = 0; i < 40; ++i) check.Add(Vote(39), o);  // 175.5
  for (int i = 0; i < 40; ++i) check.Add(Vote(41), o);  // -175.5
  const UnseenTurnVerdict v = check.Decide(o);
  EXPECT_TRUE(v.turned);
  EXPECT_NEAR(std::abs(v.turn_deg), 180.0, 1e-9);
}

TEST(UnseenTurnTest, WeakOrSplitVotesOrTooFewDecideNothing) {
  const UnseenTurnOptions o;
  // A quarter of the votes at 90 degrees, the rest at random: too few agree.
  const UnseenTurnVerdict weak = Votes(20, 100, 300).Decide(o);
  EXPECT_FALSE(weak.turned);
  EXPECT_NEAR(weak.turn_deg, 90.0, 3.0);
  // As many at 90 degrees as at 0: the odometry is not outvoted.
  UnseenTurnCheck split = Votes(20, 150, 50);
  for (int i = 0; i < 100; ++i) split.Add(Vote(0), o);
  const UnseenTurnVerdict s = split.Decide(o);
  EXPECT_FALSE(s.turned);
  EXPECT_GE(s.agree_with_odometry, 100);
  // A clear turn, but fewer votes than min_votes.
  const UnseenTurnVerdict few = Votes(20, o.min_votes - 1, 0).Decide(o);
  EXPECT_EQ(few.votes, o.min_votes - 1);
  EXPECT_FALSE(few.turned);
  // Rotations nearer than min_turn_deg are the parallax's: 22.5 and 54 degrees.
  EXPECT_FALSE(Votes(5, 300, 0).Decide(o).turned);
  EXPECT_FALSE(Votes(12, 300, 0).Decide(o).turned);
  EXPECT_TRUE(Votes(14, 300, 0).Decide(o).turned);  // 63 degrees
}

TEST(UnseenTurnTest, LowSnrAndInvalidAlignmentsDoNotVote) {
  const UnseenTurnOptions o;
  UnseenTurnCheck check;
  for (int i = 0; i < 100; ++i) check.Add(Vote(20, o.min_snr - 0.01), o);
  AlignmentResult invalid = Vote(20);
  invalid.valid = false;
  check.Add(invalid, o);
  EXPECT_EQ(check.votes(), 0);
  EXPECT_FALSE(check.Decide(o).turned);
}

TEST(UnseenTurnTest, OptionsAreValidated) {
  EXPECT_EQ(UnseenTurnOptions{}.Validate(), "");
  UnseenTurnOptions o;
  o.min_turn_deg = 25.0;  // not beyond two windows: the two candidates would overlap
  EXPECT_NE(o.Validate().find("min_turn_deg"), std::string::npos) << o.Validate();
  o = {};
  o.min_agreement = 0.0;
  EXPECT_NE(o.Validate().find("min_agreement"), std::string::npos) << o.Validate();
  o = {};
  o.min_ratio_to_odometry = 0.5;
  EXPECT_NE(o.Validate().find("min_ratio_to_odometry"), std::string::npos) << o.Validate();
  o = {};
  o.window_deg = 0.0;
  EXPECT_NE(o.Validate().find("window_deg"), std::string::npos) << o.Validate();
  o = {};
  o.min_votes = 0;
  EXPECT_NE(o.Validate().find("min_votes"), std::string::npos) << o.Validate();
}

// The engine's convention end to end: frames extracted in a heading `turn` short of the truth
// align against the map-frame model at +turn, and the check finds that turn. (ViewSmall
// extracts in the body frame, reference 0: a robot facing `turn` whose odometry says 0.)
TEST(UnseenTurnTest, FramesOfATurnedRobotFindTheTurn) {
  const testing::SyntheticPanorama scene(11);
  const AlignmentOptions ao;
  const MatchModel map_match(testing::LearnSmall(scene), ao);
  const UnseenTurnOptions o;
  for (double turn : {-100.0, 0.0, 90.0}) {
    SCOPED_TRACE(::testing::Message() << "turn " << turn);
    UnseenTurnCheck check;
    for (double pan : {-50.0, 0.0, 50.0}) {
      for (int k = 0; k < 12; ++k) {
        check.Add(Align(testing::ViewSmall(scene, turn + k * 0.3, pan), map_match, ao,
                        /*keep_matrix=*/false),
                  o);
      }
    }
    const UnseenTurnVerdict v = check.Decide(o);
    EXPECT_EQ(v.turned, turn != 0.0);
    EXPECT_NEAR(v.turn_deg, turn, 2.25);
    EXPECT_EQ(v.votes, 36);
  }
}

// Spot 0 seen as from its own place (every vote within a sector of 0), spot 1 from elsewhere
// (half the votes spread by parallax), both `distance_m` from the new spot's position.
ScanPlaceCheck Place(double distance_m, int votes = 200) {
  const UnseenTurnOptions o;
  ScanPlaceCheck check({distance_m, distance_m});
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> on_spot(-1, 1), parallax(-10, 10);
  for (int i = 0; i < votes; ++i) {
    check.Add(0, Vote(on_spot(rng)), o);
    check.Add(1, Vote(i % 2 ? on_spot(rng) : parallax(rng) + (parallax(rng) < 0 ? -8 : 8)), o);
  }
  check.Add(2, Vote(0), o);  // no such spot: ignored
  return check;
}

TEST(ScanPlaceTest, AScanOnAnotherSpotsPlaceContradictsAFarPosition) {
  const ScanPlaceVerdict v = Place(1.4).Decide(UnseenTurnOptions{}, ScanPlaceOptions{});
  ASSERT_TRUE(v.contradicts);
  EXPECT_EQ(v.spot, 0);
  EXPECT_EQ(v.votes, 200);
  EXPECT_EQ(v.agree_with_odometry, 200);
  EXPECT_DOUBLE_EQ(v.distance_m, 1.4);
}

TEST(ScanPlaceTest, ParallaxOrANearSpotOrTooFewVotesDoNot) {
  const UnseenTurnOptions turn;
  const ScanPlaceOptions place;
  // Nearer than min_distance_m the parallax may be too small to tell; the verdict still names the
  // spot whose votes agree most.
  const ScanPlaceVerdict near = Place(0.9).Decide(turn, place);
  EXPECT_FALSE(near.contradicts);
  EXPECT_EQ(near.spot, 0);
  EXPECT_EQ(near.agree_with_odometry, 200);
  // Fewer votes than min_votes decide nothing.
  const ScanPlaceVerdict few = Place(1.4, turn.min_votes - 1).Decide(turn, place);
  EXPECT_FALSE(few.contradicts);
  EXPECT_EQ(few.spot, -1);
  // Only spot 1 (its votes spread by parallax) checked: no contradiction.
  ScanPlaceOptions loose = place;
  loose.min_agreement = 0.8;
  ScanPlaceCheck only_parallax({0.0, 1.4});
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> spread(-12, 12);
  for (int i = 0; i < 200; ++i) only_parallax.Add(1, Vote(spread(rng)), turn);
  EXPECT_FALSE(only_parallax.Decide(turn, loose).contradicts);
  EXPECT_TRUE(only_parallax.Decide(turn, ScanPlaceOptions{1.0, 0.1}).contradicts);
  // Votes below the SNR floor are not counted.
  ScanPlaceCheck weak({1.4});
  for (int i = 0; i < 200; ++i) weak.Add(0, Vote(0, 1.0), turn);
  EXPECT_FALSE(weak.Decide(turn, place).contradicts);
}

TEST(ScanPlaceTest, OptionsAreValidated) {
  EXPECT_EQ(ScanPlaceOptions{}.Validate(), "");
  EXPECT_NE(ScanPlaceOptions({0.0, 0.9}).Validate().find("place_check_min_distance_m"),
            std::string::npos);
  EXPECT_NE(ScanPlaceOptions({1.0, 1.5}).Validate().find("place_check_min_agreement"),
            std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
