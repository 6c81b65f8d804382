#ifndef PANOLOC_SIM_WORLD_H_
#define PANOLOC_SIM_WORLD_H_

// The simulated world: a room of vertical extrusions (walls, furniture) between a floor and a
// ceiling, or a panorama backdrop of 360-degree photos. Loaded from protobuf text format
// (proto/world.proto, docs/worlds.md); immutable once loaded and safe to share between threads.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "sim/image_io.h"

namespace panoloc::sim {

// A bad world file, manifest or image: the message names the file, the line and column where
// known, and the field.
class WorldError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A rasterized surface with its mip levels. Texture coordinates (u, v) are metres from the
// surface's bottom-left corner; texel row 0 is at v = 0.
class Texture {
 public:
  Texture() = default;
  // `base` is the full-resolution level, row 0 at v = 0; `texel_size_m` its metres per texel.
  Texture(RgbImage base, double texel_size_m);

  int levels() const { return static_cast<int>(levels_.size()); }
  double texel_size_m() const { return texel_size_m_; }
  float inv_texel_size() const { return inv_texel_size_; }  // texels per metre, level 0
  const RgbImage& level(int i) const { return levels_[i]; }

  // Nearest texel of mip level `level` (clamped to the valid range) at (u, v) metres, clamped
  // to the surface. Returns a pointer to 3 bytes (R, G, B).
  const uint8_t* Texel(float u_m, float v_m, int level) const {
    level = level < 0 ? 0 : (level >= levels() ? levels() - 1 : level);
    const Level& l = info_[level];
    int x = static_cast<int>(u_m * l.inv_u);
    int y = static_cast<int>(v_m * l.inv_v);
    x = x < 0 ? 0 : (x > l.max_x ? l.max_x : x);
    y = y < 0 ? 0 : (y > l.max_y ? l.max_y : y);
    return levels_[level].data.data() + (static_cast<size_t>(y) * (l.max_x + 1) + x) * 3;
  }
  // The mip level whose texel is closest to (not larger than) `footprint_m` metres.
  int LevelFor(double footprint_m) const;

 private:
  struct Level {
    float inv_u, inv_v;  // texels per metre
    int max_x, max_y;
  };
  std::vector<RgbImage> levels_;
  std::vector<Level> info_;
  double texel_size_m_ = 0.01;
  float inv_texel_size_ = 100.0f;
};

// A vertical rectangular face: a wall or the side of a piece of furniture, from its 2D end `a`
// to `b` (world metres) and from z_min to z_max. Texture u runs from a (u = 0) to b; v = z - z_min.
struct Face {
  Eigen::Vector2d a = Eigen::Vector2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  double z_min = 0.0;
  double z_max = 0.0;
  int texture = -1;    // index into World::textures
  int solid = -1;      // index into World::solids; -1 for a wall
  float shade = 1.0f;  // lighting multiplier
};

// A piece of furniture as an extruded polygon (counter-clockwise), with its caps.
struct Solid {
  std::string name;
  std::vector<Eigen::Vector2d> polygon;  // counter-clockwise, world metres
  double z_min = 0.0;
  double z_max = 0.0;
  int top_texture = -1;     // -1 when the top is not visible (at or above the ceiling)
  int bottom_texture = -1;  // -1 when the bottom is on the floor
  float top_shade = 1.0f;
  float bottom_shade = 1.0f;
  // Cap texture coordinates of a world point p: u = (p - cap_origin) . cap_u, v = ... . cap_v.
  Eigen::Vector2d cap_origin = Eigen::Vector2d::Zero();
  Eigen::Vector2d cap_u = Eigen::Vector2d::UnitX();
  Eigen::Vector2d cap_v = Eigen::Vector2d::UnitY();

  bool Contains(const Eigen::Vector2d& p) const;
};

// One 360-degree photo of a panorama world (see proto PanoramaCapture).
struct PanoramaCapture {
  std::string image_path;
  double x_m = 0.0;
  double y_m = 0.0;
  double yaw_rad = 0.0;                   // world heading of the centre column, CCW
  std::shared_ptr<const RgbImage> image;  // row 0 at the top
};

// A named change of the light (see proto LightingChange; sim::LightChange applies it).
struct WorldLightingChange {
  std::string name;
  double gain = 1.0;
  double gamma = 1.0;
  std::array<double, 3> channel_gain = {1, 1, 1};  // R, G, B
};

// A named pose from the world file (experiments' spots and lines).
struct WorldPose {
  std::string name;
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
};

class World {
 public:
  enum class Kind { kRoom, kPanorama };

  Kind kind = Kind::kRoom;
  std::string name;
  std::string description;
  std::vector<WorldPose> poses;
  std::vector<WorldLightingChange> lighting_changes;

  // Room worlds.
  std::vector<Eigen::Vector2d> outline;  // counter-clockwise, world metres
  double wall_height_m = 2.5;
  std::vector<Face> faces;  // walls first, then furniture sides
  int num_walls = 0;        // faces[0 .. num_walls) are walls
  std::vector<Solid> solids;
  std::vector<Texture> textures;
  int floor_texture = -1;  // texture coordinates: world (x, y) - floor_origin
  int ceiling_texture = -1;
  Eigen::Vector2d floor_origin = Eigen::Vector2d::Zero();
  float floor_shade = 1.0f;
  float ceiling_shade = 0.85f;
  double light_level = 1.0;

  // Panorama worlds.
  std::vector<PanoramaCapture> captures;

  // The pose of that name, or empty.
  std::optional<WorldPose> FindPose(const std::string& pose_name) const;
  // Inside the floor outline (always true for a panorama world).
  bool InsideRoom(const Eigen::Vector2d& p) const;
  // True when a vertical cylinder of `radius` (metres) at p, from the floor up to `height`
  // (metres), overlaps a wall, leaves the room, or overlaps furniture whose bottom is below
  // `height`. Always false for a panorama world.
  bool Collides(const Eigen::Vector2d& p, double radius, double height) const;
  // The capture nearest to p. Precondition: a panorama world.
  const PanoramaCapture& NearestCapture(const Eigen::Vector2d& p) const;
  // Axis-aligned bounds of the outline (room) or of the capture points (panorama).
  Eigen::Vector2d min_corner() const;
  Eigen::Vector2d max_corner() const;
};

// Loads a world from a text-format file (image paths relative to its folder). Throws WorldError.
std::shared_ptr<const World> LoadWorldFile(const std::string& path);

// Parses a world from text. `filename_for_errors` names it in messages; relative image paths
// are resolved against `base_dir` (default: the folder of `filename_for_errors`).
// Throws WorldError with "file:line:column: field: problem" messages, one per line.
std::shared_ptr<const World> ParseWorldText(const std::string& text,
                                            const std::string& filename_for_errors,
                                            const std::string& base_dir = "");

// The built-in worlds, compiled into the binary (sim/worlds/*.textproto): "living_room",
// "childs_room", "office", "robocup_field", "tiny". Loaded once and cached. Throws WorldError
// for an unknown name (the message lists the known ones).
std::shared_ptr<const World> BuiltinWorld(const std::string& name);
std::vector<std::string> BuiltinWorldNames();
// The text of a built-in world; empty for an unknown name.
std::string BuiltinWorldText(const std::string& name);

// Loads a panorama set from its CSV manifest "image,x_m,y_m,yaw_deg" (a header line, then one
// capture per line; image paths relative to the manifest's folder). Throws WorldError naming
// the file and line.
std::shared_ptr<const World> LoadPanoramaSet(const std::string& manifest_path);

}  // namespace panoloc::sim

#endif  // PANOLOC_SIM_WORLD_H_
