#include "core/unseen_turn.h"

#include <cmath>
#include <sstream>

namespace panoloc::core {
namespace {

int WrapSector(int k) { return ((k % kNumSectors) + kNumSectors) % kNumSectors; }

}  // namespace

std::string UnseenTurnOptions::Validate() const {
  std::ostringstream err;
  if (!(window_deg > 0.0 && window_deg <= 45.0)) {
    err << "unseen_turn.window_deg must be in (0, 45], got " << window_deg;
  } else if (!(min_turn_deg > 2.0 * window_deg && min_turn_deg <= 180.0)) {
    err << "unseen_turn.min_turn_deg must be in (2 * window_deg, 180] = (" << 2.0 * window_deg
        << ", 180], got " << min_turn_deg;
  } else if (!(min_agreement > 0.0 && min_agreement <= 1.0)) {
    err << "unseen_turn.min_agreement must be in (0, 1], got " << min_agreement;
  } else if (!(min_ratio_to_odometry >= 1.0 && std::isfinite(min_ratio_to_odometry))) {
    err << "unseen_turn.min_ratio_to_odometry must be >= 1, got " << min_ratio_to_odometry;
  } else if (min_votes < 1) {
    err << "unseen_turn.min_votes must be >= 1, got " << min_votes;
  } else if (!(min_snr >= 0.0 && std::isfinite(min_snr))) {
    err << "unseen_turn.min_snr must be >= 0, got " << min_snr;
  }
  return err.str();
}

void UnseenTurnCheck::Add(const AlignmentResult& alignment, const UnseenTurnOptions& options) {
  if (!alignment.valid || !(alignment.snr >= options.min_snr)) return;
  ++histogram_[WrapSector(alignment.offset_sectors)];
  ++votes_;
}

UnseenTurnVerdict UnseenTurnCheck::Decide(const UnseenTurnOptions& options) const {
  UnseenTurnVerdict v;
  v.votes = votes_;
  const int w = static_cast<int>(std::floor(options.window_deg / kSectorWidthDeg + 1e-9));
  // Votes within w sectors of each offset, circularly.
  auto within = [&](int centre) {
    int n = 0;
    for (int d = -w; d <= w; ++d) {
      n += histogram_[WrapSector(centre + d)];
    }
    return n;
  };
  v.agree_with_odometry = within(0);
  int best = 0, best_votes = -1;
  for (int c = 0; c < kNumSectors; ++c) {
    const int n = within(c);
    if (n > best_votes) best = c, best_votes = n;
  }
  v.agree_with_turn = best_votes;
  // The mean rotation of the agreeing votes, around the window's centre (no wrap inside it).
  double sum = 0.0;
  for (int d = -w; d <= w; ++d) {
    sum += histogram_[WrapSector(best + d)] * (best + d) * kSectorWidthDeg;
  }
  v.turn_deg = best_votes > 0 ? WrapDeg(sum / best_votes) : 0.0;
  v.turned = votes_ >= options.min_votes && std::abs(v.turn_deg) >= options.min_turn_deg &&
             best_votes >= options.min_agreement * votes_ &&
             best_votes >= options.min_ratio_to_odometry * v.agree_with_odometry;
  return v;
}

std::string ScanPlaceOptions::Validate() const {
  std::ostringstream err;
  if (!(min_distance_m > 0.0 && std::isfinite(min_distance_m))) {
    err << "place_check_min_distance_m must be > 0, got " << min_distance_m;
  } else if (!(min_agreement > 0.0 && min_agreement <= 1.0)) {
    err << "place_check_min_agreement must be in (0, 1], got " << min_agreement;
  }
  return err.str();
}

void ScanPlaceCheck::Add(size_t spot, const AlignmentResult& alignment,
                         const UnseenTurnOptions& turn) {
  if (spot < checks_.size()) checks_[spot].Add(alignment, turn);
}

ScanPlaceVerdict ScanPlaceCheck::Decide(const UnseenTurnOptions& turn,
                                        const ScanPlaceOptions& place) const {
  ScanPlaceVerdict strongest, contradiction;
  double strongest_fraction = -1.0, contradiction_fraction = -1.0;
  for (size_t j = 0; j < checks_.size(); ++j) {
    const UnseenTurnVerdict v = checks_[j].Decide(turn);
    if (v.votes < turn.min_votes) continue;
    const double fraction = static_cast<double>(v.agree_with_odometry) / v.votes;
    const ScanPlaceVerdict here{static_cast<int>(j), v.votes, v.agree_with_odometry,
                                distances_m_[j], false};
    if (fraction > strongest_fraction) strongest_fraction = fraction, strongest = here;
    if (distances_m_[j] >= place.min_distance_m && fraction >= place.min_agreement &&
        fraction > contradiction_fraction) {
      contradiction_fraction = fraction, contradiction = here;
      contradiction.contradicts = true;
    }
  }
  return contradiction.contradicts ? contradiction : strongest;
}

}  // namespace panoloc::core
