#include "core/testing/textured_room.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>

namespace panoloc::core::testing {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kSectorRad = kTwoPi / kNumSectors;

// Wraps into (-pi, pi].
double Wrap(double a) {
  a = std::fmod(a, kTwoPi);
  if (a <= -std::numbers::pi) a += kTwoPi;
  if (a > std::numbers::pi) a -= kTwoPi;
  return a;
}

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

}  // namespace

TexturedRoom::TexturedRoom(std::vector<Eigen::Vector2d> corners, double patch_m, uint32_t seed,
                           int changed_pairs)
    : corners_(std::move(corners)) {
  if (corners_.size() < 3 || !(patch_m > 0.0) || changed_pairs < 1 || changed_pairs > kNumPairs) {
    throw std::invalid_argument(
        "TexturedRoom: needs >= 3 corners, patch_m > 0 and changed_pairs in [1, 100]");
  }
  int patches = 0;
  for (size_t e = 0; e < corners_.size(); ++e) {
    const double len = (corners_[(e + 1) % corners_.size()] - corners_[e]).norm();
    const int n = std::max(1, static_cast<int>(std::ceil(len / patch_m)));
    first_patch_.push_back(patches);
    edge_patches_.push_back(n);
    patches += n;
  }
  // Half the colour pairs absent (bin 0), the others in bins 1..4: two patches share about a
  // third of their bins.
  std::mt19937 rng(seed);
  auto draw = [&rng] { return (rng() % 2 == 0) ? 0 : static_cast<uint8_t>(1 + rng() % 4); };
  signatures_.resize(patches);
  for (uint8_t& b : signatures_[0]) b = draw();
  std::array<int, kNumPairs> order;
  for (int q = 0; q < kNumPairs; ++q) order[q] = q;
  for (int p = 1; p < patches; ++p) {
    signatures_[p] = signatures_[p - 1];
    // changed_pairs distinct pairs (a partial Fisher-Yates shuffle).
    for (int i = 0; i < changed_pairs; ++i) {
      std::swap(order[i], order[i + rng() % (kNumPairs - i)]);
      signatures_[p][order[i]] = draw();
    }
  }
}

TexturedRoom TexturedRoom::Irregular(uint32_t seed, int changed_pairs) {
  return TexturedRoom({{-3.0, -2.5}, {3.5, -2.0}, {3.0, 2.8}, {-1.0, 3.5}, {-3.2, 1.5}}, 0.2, seed,
                      changed_pairs);
}

TexturedRoom::Hit TexturedRoom::Cast(const Eigen::Vector2d& p, double azimuth_rad) const {
  const Eigen::Vector2d u(std::cos(azimuth_rad), std::sin(azimuth_rad));
  Hit best;
  for (size_t e = 0; e < corners_.size(); ++e) {
    const Eigen::Vector2d a = corners_[e];
    const Eigen::Vector2d d = corners_[(e + 1) % corners_.size()] - a;
    const double den = Cross(u, d);
    if (std::abs(den) < 1e-12) continue;
    const Eigen::Vector2d q = a - p;
    const double t = Cross(q, d) / den;  // along the ray
    const double s = Cross(q, u) / den;  // along the edge, in [0, 1]
    if (t <= 1e-9 || s < 0.0 || s > 1.0) continue;
    if (best.patch >= 0 && t >= best.depth_m) continue;
    best.depth_m = t;
    const int k = std::min(static_cast<int>(s * edge_patches_[e]), edge_patches_[e] - 1);
    best.patch = first_patch_[e] + k;
  }
  return best;
}

PanoramaModel TexturedRoom::LearnSpot(const Eigen::Vector2d& spot, double frame_rad,
                                      int rays_per_sector) const {
  std::array<bool, kNumSectors> all;
  all.fill(true);
  return LearnSpot(spot, frame_rad, rays_per_sector, all);
}

PanoramaModel TexturedRoom::LearnSpot(const Eigen::Vector2d& spot, double frame_rad,
                                      int rays_per_sector,
                                      const std::array<bool, kNumSectors>& learn_sector) const {
  PanoramaModel model;
  for (int k = 0; k < kNumSectors; ++k) {
    if (!learn_sector[k]) continue;
    for (int r = 0; r < rays_per_sector; ++r) {
      const double az = frame_rad + (k + (r + 0.5) / rays_per_sector) * kSectorRad;
      const Hit h = Cast(spot, az);
      if (h.patch < 0) continue;
      SectorObservation obs;
      obs.sector = k;
      obs.bins = signatures_[h.patch];
      model.AddSector(obs);
    }
  }
  return model;
}

double TexturedRoom::SectorDepth(const Eigen::Vector2d& spot, double frame_rad, int sector) const {
  return Cast(spot, frame_rad + (sector + 0.5) * kSectorRad).depth_m;
}

FrameFeatures TexturedRoom::View(const Eigen::Vector3d& pose, double odom_heading_rad,
                                 double fov_rad, int rays_per_sector) const {
  FrameFeatures f;
  std::vector<int> hits;
  for (int s = 0; s < kNumSectors; ++s) {
    // The sector's centre relative to the body, then in the map.
    const double c = Wrap((s + 0.5) * kSectorRad - odom_heading_rad);
    if (std::abs(c) > 0.5 * fov_rad) continue;
    hits.clear();
    for (int r = 0; r < rays_per_sector; ++r) {
      const double offset = ((r + 0.5) / rays_per_sector - 0.5) * kSectorRad;
      const Hit h = Cast(pose.head<2>(), pose.z() + c + offset);
      if (h.patch >= 0) hits.push_back(h.patch);
    }
    if (hits.empty()) continue;
    int best = hits[0], best_count = 0;
    for (int p : hits) {
      const int n = static_cast<int>(std::count(hits.begin(), hits.end(), p));
      if (n > best_count) best = p, best_count = n;
    }
    SectorObservation obs;
    obs.sector = s;
    obs.bins = signatures_[best];
    f.sectors.push_back(obs);
  }
  return f;
}

}  // namespace panoloc::core::testing
