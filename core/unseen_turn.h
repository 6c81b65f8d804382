#ifndef PANOLOC_CORE_UNSEEN_TURN_H_
#define PANOLOC_CORE_UNSEEN_TURN_H_

// A turn the odometry did not see, found while a spot is learned (beyond the paper).
//
// A spot learned after another one builds its model in the heading the odometry carried over
// from the last spot (dead reckoning). When the robot was carried to the new spot and turned
// on the way, as people carry a robot, the odometry did not see the turn and the new model is
// rotated against the map by that much: every later bearing from it is off by the same angle.
// The scan's frames tell: aligned (Align) against the spots learned before, whose models are in
// the map frame, they put the rotation near 0 when the carried heading is right. Parallax moves
// single frames by a sector or two (nearer walls seen from elsewhere), and a frame that sees
// little of what a spot saw votes at random, so the check counts votes: each frame's best
// offset against each earlier spot is one vote, and a turn is reported only when many votes
// agree on a rotation far from 0 and few on 0. Parallax between spots can gather the votes
// 20-25 degrees off the truth (measured), so only a turn beyond min_turn_deg is found, and the
// votes' rotation is too rough to turn the model by: the daemon refuses such a learn.

#include <array>
#include <string>
#include <vector>

#include "core/alignment.h"
#include "core/sector_features.h"

namespace panoloc::core {

struct UnseenTurnOptions {
  // A rotation nearer 0 than this is the dead reckoning's own error and parallax, degrees;
  // (2 * window_deg, 180]. In the living room the votes of frames on a spot 1.4 m from the
  // spots learned before gathered 21-25 degrees from the true rotation (`panoloc demo`).
  double min_turn_deg = 60.0;
  // Votes within this many degrees of a rotation agree with it, (0, 45].
  double window_deg = 13.5;
  // A turn needs this fraction of all the votes within window_deg of it, (0, 1] ...
  double min_agreement = 0.35;
  // ... and this many times the votes within window_deg of 0, >= 1.
  double min_ratio_to_odometry = 3.0;
  // Fewer votes than this decide nothing, >= 1.
  int min_votes = 30;
  // Votes of frames with a lower SNR (equation 5) are not counted, >= 0.
  double min_snr = 1.2;
  std::string Validate() const;
};

struct UnseenTurnVerdict {
  int votes = 0;                // frame-spot alignments counted
  int agree_with_odometry = 0;  // votes within window_deg of 0
  int agree_with_turn = 0;      // votes within window_deg of turn_deg
  double turn_deg = 0.0;        // the rotation with the most votes within window_deg, (-180, 180]
  bool turned = false;          // a turn the odometry did not see
};

class UnseenTurnCheck {
 public:
  // One frame's alignment against one spot learned before (the frame's features extracted in
  // the dead-reckoned map heading). Invalid alignments and those below min_snr are ignored.
  void Add(const AlignmentResult& alignment, const UnseenTurnOptions& options);
  UnseenTurnVerdict Decide(const UnseenTurnOptions& options) const;
  int votes() const { return votes_; }

 private:
  std::array<int, kNumSectors> histogram_{};  // votes per offset sector
  int votes_ = 0;
};

// The robot standing on a spot learned before while the learn places the new spot elsewhere (a
// wrong position given, or the robot not carried where it was meant to be): the new model would
// be that spot's place stored under another position, and every later position estimate near
// either would be pulled towards the wrong one.
//
// The scan tells: seen from its own place, a spot's model agrees with every frame at rotation 0
// (within UnseenTurnOptions::window_deg), whatever way the frame looks; seen from elsewhere, the
// parallax of what is near shifts the frames' rotations by an amount that depends on the view
// direction, and many fall outside that window. Measured (docs/daemon.md, "A scan that
// contradicts its position"): on the spot, 100 % of the votes agree with rotation 0; 1-2 m
// away, legitimately, at most 81 % (living room, 1 m). Nearer a spot the parallax can be small
// (95 % agreed at 0.7 m in the living room), so only spots at least min_distance_m from the
// new position count.
struct ScanPlaceOptions {
  // Spots learned before nearer the new spot's position than this are not checked, metres, > 0.
  double min_distance_m = 1.0;
  // A spot whose votes agree with rotation 0 in at least this fraction is where the robot
  // stands, (0, 1].
  double min_agreement = 0.95;
  std::string Validate() const;
};

struct ScanPlaceVerdict {
  // The spot (index as given to ScanPlaceCheck) the scan stands on, when it contradicts the
  // position; else the spot whose votes agree with rotation 0 in the largest fraction, at any
  // distance; -1 when no spot has min_votes votes.
  int spot = -1;
  int votes = 0;                // its frame matches counted
  int agree_with_odometry = 0;  // its votes within window_deg of 0
  double distance_m = 0.0;      // its distance from the new spot's position
  bool contradicts = false;
};

// One UnseenTurnCheck per spot learned before, with each spot's distance from the new spot's
// position.
class ScanPlaceCheck {
 public:
  ScanPlaceCheck() = default;
  explicit ScanPlaceCheck(std::vector<double> distances_m)
      : distances_m_(std::move(distances_m)), checks_(distances_m_.size()) {}
  // One frame's alignment against spot `spot` (ignored out of range).
  void Add(size_t spot, const AlignmentResult& alignment, const UnseenTurnOptions& turn);
  // A contradiction: the spot min_distance_m or farther (with min_votes votes or more) with the
  // largest fraction of votes at rotation 0, when that fraction reaches min_agreement.
  ScanPlaceVerdict Decide(const UnseenTurnOptions& turn, const ScanPlaceOptions& place) const;

 private:
  std::vector<double> distances_m_;
  std::vector<UnseenTurnCheck> checks_;
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_UNSEEN_TURN_H_
