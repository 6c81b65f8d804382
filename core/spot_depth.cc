#include "core/spot_depth.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kSectorRad = kTwoPi / kNumSectors;
constexpr int kRow = kNumPairs * kNumBins;

// P and log max(P, floor) of every sector, [sector][pair][bin]; seen[s] false for a sector the
// model never saw.
struct Tables {
  std::vector<double> p, log_p;
  std::array<bool, kNumSectors> seen{};
};

Tables MakeTables(const PanoramaModel& m, double floor) {
  Tables t;
  t.p.assign(static_cast<size_t>(kNumSectors) * kRow, 0.0);
  t.log_p.assign(t.p.size(), std::log(floor));
  for (int s = 0; s < kNumSectors; ++s) {
    t.seen[s] = m.times_seen(s) > 0;
    for (int q = 0; q < kNumPairs; ++q) {
      uint32_t total = 0;
      for (int b = 0; b < kNumBins; ++b) total += m.count(s, q, b);
      if (total == 0) continue;
      for (int b = 0; b < kNumBins; ++b) {
        const double prob = static_cast<double>(m.count(s, q, b)) / total;
        const size_t i = static_cast<size_t>(s) * kRow + q * kNumBins + b;
        t.p[i] = prob;
        if (prob > floor) t.log_p[i] = std::log(prob);
      }
    }
  }
  return t;
}

// Fractional sector index of a spot-frame azimuth, in [0, kNumSectors): sector k's centre is at
// k + 0.5 sectors.
double SectorCoordinate(double azimuth_rad) {
  double u = azimuth_rad / kSectorRad - 0.5;
  u -= kNumSectors * std::floor(u / kNumSectors);
  return u >= kNumSectors ? 0.0 : u;
}

}  // namespace

std::string SpotDepthOptions::Validate() const {
  std::ostringstream err;
  if (!(min_depth_m > 0.0 && std::isfinite(min_depth_m))) {
    err << "spot_depth.min_depth_m must be > 0, got " << min_depth_m;
  } else if (!(max_depth_m > min_depth_m && std::isfinite(max_depth_m))) {
    err << "spot_depth.max_depth_m must be > min_depth_m = " << min_depth_m << ", got "
        << max_depth_m;
  } else if (num_depths < 2) {
    err << "spot_depth.num_depths must be >= 2, got " << num_depths;
  } else if (!(min_margin >= 0.0 && std::isfinite(min_margin))) {
    err << "spot_depth.min_margin must be >= 0, got " << min_margin;
  } else if (!(default_depth_m >= min_depth_m && default_depth_m <= max_depth_m)) {
    err << "spot_depth.default_depth_m must be in [min_depth_m, max_depth_m], got "
        << default_depth_m;
  } else if (median_window < 1 || median_window % 2 == 0) {
    err << "spot_depth.median_window must be odd and >= 1, got " << median_window;
  } else if (!(log_floor_probability > 0.0 && log_floor_probability < 1.0)) {
    err << "spot_depth.log_floor_probability must be in (0, 1), got " << log_floor_probability;
  }
  return err.str();
}

namespace {

// The similarity matrices S_AB of every ordered pair of spots at distinct positions (they do
// not depend on the spots' frames), and the candidate depths: what every sweep reuses.
struct SweepInputs {
  int n = 0;
  std::vector<Tables> tables;
  std::vector<double> depths;
  // sim[a * n + b]: kNumSectors x kNumSectors, empty for a == b or coincident spots.
  std::vector<std::vector<double>> sim;
};

// With `stop` given and returning true between two pairs, returns early (in.n = -1).
SweepInputs PrepareSweep(std::span<const SpotView> spots, const SpotDepthOptions& options,
                         const char* caller, const std::function<bool()>& stop = nullptr) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument(std::string(caller) + ": " + e);
  }
  SweepInputs in;
  in.n = static_cast<int>(spots.size());
  in.tables.reserve(in.n);
  for (const SpotView& v : spots) {
    if (v.model == nullptr) throw std::invalid_argument(std::string(caller) + ": null model");
    in.tables.push_back(MakeTables(*v.model, options.log_floor_probability));
  }
  // Candidate depths, even in 1 / r; the last is max_depth_m.
  in.depths.resize(options.num_depths);
  const double inv_near = 1.0 / options.min_depth_m, inv_far = 1.0 / options.max_depth_m;
  for (int i = 0; i < options.num_depths; ++i) {
    in.depths[i] = 1.0 / (inv_near + (inv_far - inv_near) * i / (options.num_depths - 1));
  }
  in.sim.resize(static_cast<size_t>(in.n) * in.n);
  // Each sector's non-zero probabilities (most bins are empty): the dot products below skip
  // the zero terms, which add exactly nothing, in the same order.
  std::vector<int> nz_index;
  std::vector<double> nz_value;
  std::vector<size_t> nz_begin(kNumSectors + 1);
  for (int a = 0; a < in.n; ++a) {
    nz_index.clear();
    nz_value.clear();
    for (int i = 0; i < kNumSectors; ++i) {
      nz_begin[i] = nz_index.size();
      const double* pa = &in.tables[a].p[static_cast<size_t>(i) * kRow];
      for (int k = 0; k < kRow; ++k) {
        if (pa[k] != 0.0) nz_index.push_back(k), nz_value.push_back(pa[k]);
      }
    }
    nz_begin[kNumSectors] = nz_index.size();
    for (int b = 0; b < in.n; ++b) {
      if (b == a || (spots[b].position - spots[a].position).norm() < 1e-6) continue;
      if (stop && stop()) {
        in.n = -1;
        return in;
      }
      std::vector<double>& sim = in.sim[static_cast<size_t>(a) * in.n + b];
      sim.resize(static_cast<size_t>(kNumSectors) * kNumSectors);
      // S_AB, each row relative to its best column.
      const Tables& ta = in.tables[a];
      const Tables& tb = in.tables[b];
      for (int i = 0; i < kNumSectors; ++i) {
        double best = -1e300;
        for (int j = 0; j < kNumSectors; ++j) {
          double s = 0.0;
          if (ta.seen[i] && tb.seen[j]) {
            const double* lb = &tb.log_p[static_cast<size_t>(j) * kRow];
            for (size_t z = nz_begin[i]; z < nz_begin[i + 1]; ++z) {
              s += nz_value[z] * lb[nz_index[z]];
            }
          } else {
            s = -1e300;
          }
          sim[static_cast<size_t>(i) * kNumSectors + j] = s;
          best = std::max(best, s);
        }
        // Relative to the row's best; a sector B never saw is neutral (the row's mean over the
        // seen ones), not a perfect match.
        double mean = 0.0;
        int seen = 0;
        for (int j = 0; j < kNumSectors; ++j) {
          const double v = sim[static_cast<size_t>(i) * kNumSectors + j];
          if (v > -1e299) mean += v - best, ++seen;
        }
        mean = seen > 0 ? mean / seen : 0.0;
        for (int j = 0; j < kNumSectors; ++j) {
          double& s = sim[static_cast<size_t>(i) * kNumSectors + j];
          s = (s <= -1e299 || best <= -1e299) ? mean : s - best;
        }
      }
    }
  }
  return in;
}

// Spot b's contribution to the sweep of spot a with the given frames: out[i * num_depths + d]
// is S_AB of a's sector i at candidate depth d (0 for sectors a never saw). `out` must hold
// kNumSectors * num_depths values; nothing is written when the pair has no similarity matrix.
void PairSweep(const SweepInputs& in, std::span<const SpotView> spots,
               std::span<const double> frames, int a, int b, double* out) {
  const int nd = static_cast<int>(in.depths.size());
  std::fill(out, out + static_cast<size_t>(kNumSectors) * nd, 0.0);
  const std::vector<double>& sim = in.sim[static_cast<size_t>(a) * in.n + b];
  if (sim.empty()) return;
  const Tables& ta = in.tables[a];
  for (int i = 0; i < kNumSectors; ++i) {
    if (!ta.seen[i]) continue;
    const double phi = frames[a] + (i + 0.5) * kSectorRad;
    const Eigen::Vector2d u(std::cos(phi), std::sin(phi));
    const double* row = &sim[static_cast<size_t>(i) * kNumSectors];
    double* o = out + static_cast<size_t>(i) * nd;
    for (int d = 0; d < nd; ++d) {
      const Eigen::Vector2d l = spots[a].position + in.depths[d] * u - spots[b].position;
      const double c = SectorCoordinate(std::atan2(l.y(), l.x()) - frames[b]);
      const int k = static_cast<int>(c);
      const double f = c - k;
      o[d] = (1.0 - f) * row[k] + f * row[(k + 1) % kNumSectors];
    }
  }
}

// How many other spots vote for each of spot a's sectors (frames do not matter).
std::array<int, kNumSectors> Voters(const SweepInputs& in, int a) {
  std::array<int, kNumSectors> voters{};
  for (int b = 0; b < in.n; ++b) {
    if (in.sim[static_cast<size_t>(a) * in.n + b].empty()) continue;
    for (int i = 0; i < kNumSectors; ++i) voters[i] += in.tables[a].seen[i] ? 1 : 0;
  }
  return voters;
}

// The sweep of spot a with the given frames: score[i * num_depths + d] summed over the other
// spots.
void SweepSpot(const SweepInputs& in, std::span<const SpotView> spots,
               std::span<const double> frames, int a, std::vector<double>* score) {
  const size_t block = static_cast<size_t>(kNumSectors) * in.depths.size();
  score->assign(block, 0.0);
  std::vector<double> pair(block);
  for (int b = 0; b < in.n; ++b) {
    if (in.sim[static_cast<size_t>(a) * in.n + b].empty()) continue;
    PairSweep(in, spots, frames, a, b, pair.data());
    for (size_t j = 0; j < block; ++j) (*score)[j] += pair[j];
  }
}

// One spot's part of the models' agreement: the sum over its voted sectors of the best depth's
// score.
double SpotAgreement(const double* score, int nd, const std::array<int, kNumSectors>& voters) {
  double total = 0.0;
  for (int i = 0; i < kNumSectors; ++i) {
    if (voters[i] == 0) continue;
    const double* s = score + static_cast<size_t>(i) * nd;
    total += *std::max_element(s, s + nd);
  }
  return total;
}

}  // namespace

namespace {

// Every spot's sector depths from prepared sweep inputs, with the spots' frames `frames`.
std::vector<SectorDepths> DepthsFromSweep(const SweepInputs& in, std::span<const SpotView> spots,
                                          std::span<const double> frames,
                                          const SpotDepthOptions& options) {
  const int n = in.n;
  const int nd = options.num_depths;
  std::vector<SectorDepths> out(n);
  std::vector<double> score;
  for (int a = 0; a < n; ++a) {
    SweepSpot(in, spots, frames, a, &score);
    const std::array<int, kNumSectors> voters = Voters(in, a);
    SectorDepths& sd = out[a];
    sd.seen = in.tables[a].seen;
    std::vector<double> measured;
    for (int i = 0; i < kNumSectors; ++i) {
      const double* s = &score[static_cast<size_t>(i) * nd];
      const int best = static_cast<int>(std::max_element(s, s + nd) - s);
      const double margin = s[best] - s[nd - 1];
      sd.depth_m[i] = in.depths[best];
      sd.margin[i] = margin;
      sd.measured[i] = voters[i] > 0 && margin >= options.min_margin;
      if (sd.measured[i]) measured.push_back(in.depths[best]);
    }
    sd.num_measured = static_cast<int>(measured.size());
    if (options.median_window > 1) {
      // Median over the measured sectors within the window (scene surfaces are continuous; a
      // single sector's sweep can lock onto a wrong match).
      std::array<double, kNumSectors> smoothed = sd.depth_m;
      const int h = options.median_window / 2;
      std::vector<double> w;
      for (int i = 0; i < kNumSectors; ++i) {
        if (!sd.measured[i]) continue;
        w.clear();
        for (int d = -h; d <= h; ++d) {
          const int j = (i + d + kNumSectors) % kNumSectors;
          if (sd.measured[j]) w.push_back(sd.depth_m[j]);
        }
        std::nth_element(w.begin(), w.begin() + w.size() / 2, w.end());
        smoothed[i] = w[w.size() / 2];
      }
      sd.depth_m = smoothed;
    }
    double fill = options.default_depth_m;
    if (!measured.empty()) {
      std::nth_element(measured.begin(), measured.begin() + measured.size() / 2, measured.end());
      fill = measured[measured.size() / 2];
    }
    for (int i = 0; i < kNumSectors; ++i) {
      if (!sd.measured[i]) {
        sd.depth_m[i] = fill;
        sd.margin[i] = 0.0;
      }
    }
  }
  return out;
}

}  // namespace

std::vector<SectorDepths> EstimateSectorDepths(std::span<const SpotView> spots,
                                               const SpotDepthOptions& options) {
  const SweepInputs in = PrepareSweep(spots, options, "EstimateSectorDepths");
  std::vector<double> frames(in.n);
  for (int a = 0; a < in.n; ++a) frames[a] = spots[a].frame_rad;
  return DepthsFromSweep(in, spots, frames, options);
}

std::string SpotFrameOptions::Validate() const {
  std::ostringstream err;
  if (!(max_correction_deg > 0.0 && max_correction_deg <= 45.0)) {
    err << "spot_frames.max_correction_deg must be in (0, 45], got " << max_correction_deg;
  } else if (!(step_deg > 0.0 && step_deg <= max_correction_deg)) {
    err << "spot_frames.step_deg must be in (0, max_correction_deg], got " << step_deg;
  } else if (rounds < 1) {
    err << "spot_frames.rounds must be >= 1, got " << rounds;
  }
  return err.str();
}

SpotFrameResult RefineSpotFrames(std::span<const SpotView> spots, const SpotFrameOptions& options,
                                 const SpotDepthOptions& depth_options,
                                 const std::function<bool()>& stop) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("RefineSpotFrames: " + e);
  }
  SpotFrameResult r;
  const int n = static_cast<int>(spots.size());
  r.frame_rad.resize(n);
  for (int a = 0; a < n; ++a) r.frame_rad[a] = spots[a].frame_rad;
  r.correction_rad.assign(n, 0.0);
  const SweepInputs in = PrepareSweep(spots, depth_options, "RefineSpotFrames", stop);
  if (in.n < 0) {
    r.stopped = true;
    return r;
  }
  const int nd = static_cast<int>(in.depths.size());
  const size_t block = static_cast<size_t>(kNumSectors) * nd;
  // The spots whose frames are searched: those not held, or all but the first when none is.
  std::vector<int> free;
  const bool any_held =
      std::any_of(spots.begin(), spots.end(), [](const SpotView& v) { return v.hold_frame; });
  for (int a = 0; a < n; ++a) {
    if (any_held ? !spots[a].hold_frame : a > 0) free.push_back(a);
  }
  // Every pair's sweep contribution and every spot's sum of them: changing one spot's frame
  // changes only the pairs it is in, 2 (n - 1) of the n (n - 1).
  std::vector<std::array<int, kNumSectors>> voters(n);
  std::vector<double> pair(static_cast<size_t>(n) * n * block, 0.0);
  std::vector<double> total(static_cast<size_t>(n) * block, 0.0);
  auto pair_at = [&](int a, int b) { return &pair[(static_cast<size_t>(a) * n + b) * block]; };
  auto total_at = [&](int a) { return &total[static_cast<size_t>(a) * block]; };
  for (int a = 0; a < n; ++a) {
    voters[a] = Voters(in, a);
    for (int b = 0; b < n; ++b) {
      PairSweep(in, spots, r.frame_rad, a, b, pair_at(a, b));
      for (size_t j = 0; j < block; ++j) total_at(a)[j] += pair_at(a, b)[j];
    }
  }
  double agreement = 0.0;
  for (int a = 0; a < n; ++a) agreement += SpotAgreement(total_at(a), nd, voters[a]);
  r.initial_consistency = r.consistency = agreement;
  if (n < 3) {  // one other spot: a rotation trades against the depths freely
    r.depths = DepthsFromSweep(in, spots, r.frame_rad, depth_options);
    return r;
  }
  constexpr double kDeg = std::numbers::pi / 180.0;
  const int steps = static_cast<int>(std::floor(options.max_correction_deg / options.step_deg));
  // Scratch for one candidate frame of spot k: its pairs as the sweeping spot (k, b) and as the
  // swept one (c, k), and one spot's summed score.
  std::vector<double> as_a(static_cast<size_t>(n) * block), as_b(static_cast<size_t>(n) * block);
  std::vector<double> sum(block);
  auto candidate = [&](int k) {
    for (int b = 0; b < n; ++b) {
      PairSweep(in, spots, r.frame_rad, k, b, &as_a[b * block]);
      PairSweep(in, spots, r.frame_rad, b, k, &as_b[b * block]);
    }
    double v = 0.0;
    std::fill(sum.begin(), sum.end(), 0.0);
    for (int b = 0; b < n; ++b) {
      for (size_t j = 0; j < block; ++j) sum[j] += as_a[b * block + j];
    }
    v += SpotAgreement(sum.data(), nd, voters[k]);
    for (int c = 0; c < n; ++c) {
      if (c == k) continue;
      const double* t = total_at(c);
      const double* old = pair_at(c, k);
      for (size_t j = 0; j < block; ++j) sum[j] = t[j] - old[j] + as_b[c * block + j];
      v += SpotAgreement(sum.data(), nd, voters[c]);
    }
    return v;
  };
  // Coordinate ascent over the free spots, each round over the whole range around the original
  // frame.
  for (int round = 0; round < options.rounds && !free.empty(); ++round) {
    bool changed = false;
    for (const int a : free) {
      const double original = spots[a].frame_rad;
      int best_k = static_cast<int>(std::lround(r.correction_rad[a] / (options.step_deg * kDeg)));
      double best = r.consistency;
      auto try_step = [&](int k) {
        if (k < -steps || k > steps || k == best_k || r.stopped) return;
        if (stop && stop()) {
          r.stopped = true;
          return;
        }
        r.frame_rad[a] = original + k * options.step_deg * kDeg;
        const double v = candidate(a);
        if (v > best) best = v, best_k = k;
      };
      // Coarse to fine: every 4th step over the range, then the steps around the best.
      for (int k = -steps; k <= steps; k += 4) try_step(k);
      const int coarse = best_k;
      for (int k = coarse - 3; k <= coarse + 3; ++k) try_step(k);
      if (r.stopped) return r;
      const double best_c = best_k * options.step_deg * kDeg;
      r.frame_rad[a] = original + best_c;
      if (best_c != r.correction_rad[a]) changed = true;
      r.correction_rad[a] = best_c;
      // Commit: spot a's pairs at the chosen frame, and the sums they are in.
      for (int b = 0; b < n; ++b) {
        PairSweep(in, spots, r.frame_rad, a, b, pair_at(a, b));
        if (b == a) continue;
        double* t = total_at(b);
        double* p = pair_at(b, a);
        for (size_t j = 0; j < block; ++j) t[j] -= p[j];
        PairSweep(in, spots, r.frame_rad, b, a, p);
        for (size_t j = 0; j < block; ++j) t[j] += p[j];
      }
      std::fill(total_at(a), total_at(a) + block, 0.0);
      for (int b = 0; b < n; ++b) {
        for (size_t j = 0; j < block; ++j) total_at(a)[j] += pair_at(a, b)[j];
      }
      r.consistency = best;
    }
    ++r.rounds;
    if (!changed) break;
  }
  // The sweeps again from scratch (cheap next to PrepareSweep), as EstimateSectorDepths would.
  r.depths = DepthsFromSweep(in, spots, r.frame_rad, depth_options);
  return r;
}

}  // namespace panoloc::core
