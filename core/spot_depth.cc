#include "core/spot_depth.h"

#include <algorithm>
#include <cmath>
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

std::vector<SectorDepths> EstimateSectorDepths(std::span<const SpotView> spots,
                                               const SpotDepthOptions& options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("EstimateSectorDepths: " + e);
  }
  const int n = static_cast<int>(spots.size());
  std::vector<Tables> tables;
  tables.reserve(n);
  for (const SpotView& v : spots) {
    if (v.model == nullptr) throw std::invalid_argument("EstimateSectorDepths: null model");
    tables.push_back(MakeTables(*v.model, options.log_floor_probability));
  }
  // Candidate depths, even in 1 / r; the last is max_depth_m.
  std::vector<double> depths(options.num_depths);
  const double inv_near = 1.0 / options.min_depth_m, inv_far = 1.0 / options.max_depth_m;
  for (int i = 0; i < options.num_depths; ++i) {
    depths[i] = 1.0 / (inv_near + (inv_far - inv_near) * i / (options.num_depths - 1));
  }

  std::vector<SectorDepths> out(n);
  std::vector<double> sim(static_cast<size_t>(kNumSectors) * kNumSectors);
  std::vector<double> score(static_cast<size_t>(kNumSectors) * options.num_depths);
  for (int a = 0; a < n; ++a) {
    std::fill(score.begin(), score.end(), 0.0);
    std::array<int, kNumSectors> voters{};
    for (int b = 0; b < n; ++b) {
      if (b == a || (spots[b].position - spots[a].position).norm() < 1e-6) continue;
      // S_AB, each row relative to its best column.
      const Tables& ta = tables[a];
      const Tables& tb = tables[b];
      for (int i = 0; i < kNumSectors; ++i) {
        double best = -1e300;
        for (int j = 0; j < kNumSectors; ++j) {
          double s = 0.0;
          if (ta.seen[i] && tb.seen[j]) {
            const double* pa = &ta.p[static_cast<size_t>(i) * kRow];
            const double* lb = &tb.log_p[static_cast<size_t>(j) * kRow];
            for (int k = 0; k < kRow; ++k) s += pa[k] * lb[k];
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
      // Sweep.
      for (int i = 0; i < kNumSectors; ++i) {
        if (!ta.seen[i]) continue;
        ++voters[i];
        const double phi = spots[a].frame_rad + (i + 0.5) * kSectorRad;
        const Eigen::Vector2d u(std::cos(phi), std::sin(phi));
        const double* row = &sim[static_cast<size_t>(i) * kNumSectors];
        for (int d = 0; d < options.num_depths; ++d) {
          const Eigen::Vector2d l = spots[a].position + depths[d] * u - spots[b].position;
          const double c = SectorCoordinate(std::atan2(l.y(), l.x()) - spots[b].frame_rad);
          const int k = static_cast<int>(c);
          const double f = c - k;
          score[static_cast<size_t>(i) * options.num_depths + d] +=
              (1.0 - f) * row[k] + f * row[(k + 1) % kNumSectors];
        }
      }
    }
    SectorDepths& sd = out[a];
    sd.seen = tables[a].seen;
    std::vector<double> measured;
    for (int i = 0; i < kNumSectors; ++i) {
      const double* s = &score[static_cast<size_t>(i) * options.num_depths];
      const int best = static_cast<int>(std::max_element(s, s + options.num_depths) - s);
      const double margin = s[best] - s[options.num_depths - 1];
      sd.depth_m[i] = depths[best];
      sd.margin[i] = margin;
      sd.measured[i] = voters[i] > 0 && margin >= options.min_margin;
      if (sd.measured[i]) measured.push_back(depths[best]);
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

}  // namespace panoloc::core
