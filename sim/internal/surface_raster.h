#ifndef PANOLOC_SIM_INTERNAL_SURFACE_RASTER_H_
#define PANOLOC_SIM_INTERNAL_SURFACE_RASTER_H_

// Turns a proto Surface (procedural texture or image, with decals) into texels.

#include <map>
#include <memory>
#include <string>

#include "proto/world.pb.h"
#include "sim/image_io.h"

namespace panoloc::sim::internal {

// The images a world refers to, each decoded once. Paths are relative to `base_dir`.
class ImageCache {
 public:
  explicit ImageCache(std::string base_dir) : base_dir_(std::move(base_dir)) {}
  // The resolved path of `path` (absolute paths are kept).
  std::string Resolve(const std::string& path) const;
  // The decoded image, or nullptr with a message in `error`.
  std::shared_ptr<const RgbImage> Get(const std::string& path, std::string* error);

 private:
  std::string base_dir_;
  std::map<std::string, std::shared_ptr<const RgbImage>> images_;
};

// An 8-bit sRGB colour from the proto (hex wins over r, g, b). Precondition: validated.
void ColorOf(const proto::SurfaceColor& c, float rgb[3]);

// Rasterizes `surface` over [0, width_m] x [0, height_m] of its own coordinates, shifted by
// (u_offset_m, v_offset_m) (the coordinates of the raster's corner, for floors in world metres),
// at `texel_size_m`. Row 0 of the result is at v = 0. Preconditions: the surface is validated and
// its images are in `images`.
RgbImage RasterizeSurface(const proto::Surface& surface, double width_m, double height_m,
                          double texel_size_m, double u_offset_m, double v_offset_m,
                          ImageCache& images);

}  // namespace panoloc::sim::internal

#endif  // PANOLOC_SIM_INTERNAL_SURFACE_RASTER_H_
