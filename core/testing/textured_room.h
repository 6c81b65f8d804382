#ifndef PANOLOC_CORE_TESTING_TEXTURED_ROOM_H_
#define PANOLOC_CORE_TESTING_TEXTURED_ROOM_H_

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "core/panorama_model.h"
#include "core/sector_features.h"

namespace panoloc::core::testing {

// A closed polygonal room seen from the inside, for tests of geometry (sector depths, parallax):
// its walls are cut into patches of patch_m along their length, and every patch carries a seeded
// random SectorSignature, so a sector's signature tells where on the wall it looks. Walking
// along the walls, each patch redraws changed_pairs of its predecessor's 100 bins (kNumPairs:
// independent patches; fewer: the texture changes gradually, and the correlation of two patches
// falls off with their distance, as in real rooms). Azimuths are CCW in the map frame; sector k
// of a frame rotated by frame_rad spans map azimuths frame_rad + [k, k + 1) * 4.5 degrees.
class TexturedRoom {
 public:
  // `corners`: a simple polygon, any orientation.
  TexturedRoom(std::vector<Eigen::Vector2d> corners, double patch_m, uint32_t seed,
               int changed_pairs = kNumPairs);
  // An irregular pentagon of about 6.5 x 6 m around the origin, 0.2 m patches; depths from
  // points near the origin range from about 1.5 to 4.5 m.
  static TexturedRoom Irregular(uint32_t seed = 5, int changed_pairs = kNumPairs);

  struct Hit {
    double depth_m = 0.0;  // distance to the wall along the ray; 0 when there is none
    int patch = -1;
  };
  // The first wall the ray from p along map azimuth `azimuth_rad` meets.
  Hit Cast(const Eigen::Vector2d& p, double azimuth_rad) const;
  const SectorSignature& Signature(int patch) const { return signatures_[patch]; }
  int num_patches() const { return static_cast<int>(signatures_.size()); }

  // One spot's learned model, in a frame rotated by frame_rad: every sector k with
  // learn_sector[k] gets rays_per_sector observations, of the patches that rays evenly spread
  // over the sector hit (as a head sweep blurs a sector over its width).
  PanoramaModel LearnSpot(const Eigen::Vector2d& spot, double frame_rad = 0.0,
                          int rays_per_sector = 5) const;
  PanoramaModel LearnSpot(const Eigen::Vector2d& spot, double frame_rad, int rays_per_sector,
                          const std::array<bool, kNumSectors>& learn_sector) const;
  // The true depth of sector k of a spot whose frame is rotated by frame_rad (along the
  // sector's centre ray).
  double SectorDepth(const Eigen::Vector2d& spot, double frame_rad, int sector) const;

  // The frame a robot at pose (x, y, map heading) sees with a horizontal field of view of
  // fov_rad centred on its heading; the sectors are in the odometry frame (the body's heading
  // there is odom_heading_rad), one observation per sector whose centre lies in the field of
  // view: of the patch its centre ray hits (rays_per_sector 1), or of the patch most of
  // rays_per_sector rays spread over the sector hit (the first of a tie).
  FrameFeatures View(const Eigen::Vector3d& pose, double odom_heading_rad, double fov_rad,
                     int rays_per_sector = 1) const;

 private:
  std::vector<Eigen::Vector2d> corners_;
  std::vector<int> first_patch_;  // per edge
  std::vector<int> edge_patches_;
  std::vector<SectorSignature> signatures_;
};

}  // namespace panoloc::core::testing

#endif  // PANOLOC_CORE_TESTING_TEXTURED_ROOM_H_
