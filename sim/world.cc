#include "sim/world.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <numbers>
#include <set>
#include <sstream>
#include <tuple>

#include "proto/world.pb.h"
#include "sim/internal/builtin_worlds.h"
#include "sim/internal/surface_raster.h"

namespace panoloc::sim {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;
using google::protobuf::TextFormat;

constexpr uint32_t kFormatVersion = 1;
constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kDefaultWallHeight = 2.5;
constexpr double kDefaultTexel = 0.01;
constexpr int64_t kMaxTexelsPerSurface = 24'000'000;

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

double SignedArea(const std::vector<Eigen::Vector2d>& p) {
  double a = 0.0;
  for (size_t i = 0; i < p.size(); ++i) a += Cross(p[i], p[(i + 1) % p.size()]);
  return 0.5 * a;
}

bool SegmentsCross(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                   const Eigen::Vector2d& d) {
  const double d1 = Cross(b - a, c - a), d2 = Cross(b - a, d - a);
  const double d3 = Cross(d - c, a - c), d4 = Cross(d - c, b - c);
  return ((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0)) && d1 != 0 && d2 != 0 && d3 != 0 &&
         d4 != 0;
}

// Empty when the polygon is simple with a non-zero area, otherwise what is wrong.
std::string PolygonProblem(const std::vector<Eigen::Vector2d>& p) {
  if (p.size() < 3) {
    return "needs at least 3 points, has " + std::to_string(p.size());
  }
  const size_t n = p.size();
  for (size_t i = 0; i < n; ++i) {
    if ((p[i] - p[(i + 1) % n]).norm() < 1e-9) {
      return "points " + std::to_string(i) + " and " + std::to_string((i + 1) % n) + " coincide";
    }
    for (size_t j = i + 1; j < n; ++j) {
      if (j == i || (j + 1) % n == i || (i + 1) % n == j) continue;
      if (SegmentsCross(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n])) {
        return "edges " + std::to_string(i) + " and " + std::to_string(j) +
               " cross (not a simple polygon)";
      }
    }
  }
  if (std::abs(SignedArea(p)) < 1e-6) return "has no area";
  return "";
}

double PointSegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                            const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

bool PointInPolygon(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& p) {
  bool inside = false;
  for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const auto& a = poly[i];
    const auto& b = poly[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) &&
        p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x()) {
      inside = !inside;
    }
  }
  return inside;
}

// ---------------------------------------------------------------------------------------------
// Errors with locations

// Collects the text parser's errors as "file:line:column: message (in: <the line>)"; the
// line's text shows the field when the parser's message does not name it.
class Collector : public google::protobuf::io::ErrorCollector {
 public:
  Collector(std::string file, const std::string& text, std::vector<std::string>* errors)
      : file_(std::move(file)), errors_(errors) {
    std::stringstream ss(text);
    std::string line;
    while (std::getline(ss, line)) lines_.push_back(line);
  }
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    std::ostringstream s;
    s << file_ << ":" << line + 1 << ":" << column + 1 << ": " << message;
    if (line >= 0 && line < static_cast<int>(lines_.size())) {
      std::string t = lines_[line];
      const auto b = t.find_first_not_of(" \t\r");
      t = b == std::string::npos ? "" : t.substr(b);
      while (!t.empty() && (t.back() == '\r' || t.back() == ' ')) t.pop_back();
      if (t.size() > 120) t = t.substr(0, 117) + "...";
      if (!t.empty()) s << " (in: " << t << ")";
    }
    errors_->push_back(s.str());
  }

 private:
  std::string file_;
  std::vector<std::string>* errors_;
  std::vector<std::string> lines_;
};

// A field's place in the file and its path from the root ("room.furniture[2].box").
class Loc {
 public:
  Loc(const std::string* file, const TextFormat::ParseInfoTree* tree) : file_(file), tree_(tree) {}

  // The field `name` of `msg` (this location's message); `index` for repeated fields.
  Loc Field(const Message& msg, const char* name, int index = -1) const {
    const FieldDescriptor* fd = msg.GetDescriptor()->FindFieldByName(name);
    if (fd == nullptr) std::abort();  // a typo in this file: a bug
    Loc child = *this;
    child.path_ = path_.empty() ? name : path_ + "." + name;
    if (index >= 0) child.path_ += "[" + std::to_string(index) + "]";
    child.tree_ = nullptr;
    if (tree_ != nullptr && fd->is_repeated() && index < 0) {
      // The whole repeated field: point at its first element, if any.
      const auto loc = tree_->GetLocation(fd, 0);
      if (loc.line >= 0) {
        child.line_ = loc.line;
        child.column_ = loc.column;
      }
    } else if (tree_ != nullptr && (fd->is_repeated() == (index >= 0))) {
      const auto loc = tree_->GetLocation(fd, index);
      if (loc.line >= 0) {
        child.line_ = loc.line;
        child.column_ = loc.column;
      }
      if (fd->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
        child.tree_ = tree_->GetTreeForNested(fd, index);
      }
    }
    return child;
  }
  Loc Field(const Message& msg, const FieldDescriptor* fd, int index) const {
    return Field(msg, fd->name().c_str(), index);
  }

  std::string Prefix() const {
    std::ostringstream s;
    s << *file_;
    if (line_ >= 0) s << ":" << line_ + 1 << ":" << column_ + 1;
    s << ": " << (path_.empty() ? "world" : path_) << ": ";
    return s.str();
  }

 private:
  const std::string* file_;
  const TextFormat::ParseInfoTree* tree_;
  std::string path_;
  int line_ = -1;
  int column_ = -1;
};

class Errors {
 public:
  void Add(const Loc& loc, const std::string& problem) { list_.push_back(loc.Prefix() + problem); }
  void AddRaw(std::string message) { list_.push_back(std::move(message)); }
  bool empty() const { return list_.empty(); }
  [[noreturn]] void Throw() const {
    std::string all;
    for (const auto& e : list_) {
      if (!all.empty()) all += "\n";
      all += e;
    }
    throw WorldError(all);
  }
  void ThrowIfAny() const {
    if (!list_.empty()) Throw();
  }

 private:
  std::vector<std::string> list_;
};

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// ---------------------------------------------------------------------------------------------
// Validation

const std::set<std::string>& NonNegativeFields() {
  static const std::set<std::string> names = {"width_m",
                                              "height_m",
                                              "size_x_m",
                                              "size_y_m",
                                              "tile_size_m",
                                              "grout_width_m",
                                              "plank_width_m",
                                              "plank_length_m",
                                              "frame_width_m",
                                              "shelf_spacing_m",
                                              "board_thickness_m",
                                              "book_width_min_m",
                                              "book_width_max_m",
                                              "blotch_size_m",
                                              "wall_height_m",
                                              "z_min_m",
                                              "texel_size_m",
                                              "noise",
                                              "blotch",
                                              "grain",
                                              "width_jitter",
                                              "fill",
                                              "book_height_min",
                                              "horizon_fraction",
                                              "curtain_fraction",
                                              "level",
                                              "wall_shading",
                                              "ceiling_level",
                                              "underside_level"};
  return names;
}

// Every double must be finite; sizes and amounts must not be negative.
void CheckNumbers(const Message& msg, const Loc& loc, Errors& errors) {
  const Reflection* r = msg.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  r->ListFields(msg, &fields);
  for (const FieldDescriptor* fd : fields) {
    if (fd->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE && !fd->is_repeated()) {
      const double v = r->GetDouble(msg, fd);
      const Loc f = loc.Field(msg, fd, -1);
      if (!std::isfinite(v)) {
        errors.Add(f, "must be a finite number, got " + Num(v));
      } else if (v < 0 && NonNegativeFields().count(fd->name())) {
        errors.Add(f, "must not be negative, got " + Num(v));
      }
    } else if (fd->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      if (fd->is_repeated()) {
        for (int i = 0; i < r->FieldSize(msg, fd); ++i) {
          CheckNumbers(r->GetRepeatedMessage(msg, fd, i), loc.Field(msg, fd, i), errors);
        }
      } else {
        CheckNumbers(r->GetMessage(msg, fd), loc.Field(msg, fd, -1), errors);
      }
    }
  }
}

void CheckColor(const proto::SurfaceColor& c, const Loc& loc, Errors& errors) {
  if (!c.hex().empty()) {
    const std::string& h = c.hex();
    const bool ok = h.size() == 7 && h[0] == '#' &&
                    std::all_of(h.begin() + 1, h.end(), [](char ch) { return std::isxdigit(ch); });
    if (!ok) errors.Add(loc.Field(c, "hex"), "must be \"#rrggbb\", got \"" + h + "\"");
    if (c.r() || c.g() || c.b()) errors.Add(loc, "set either hex or r, g, b, not both");
  }
  if (c.r() > 255) errors.Add(loc.Field(c, "r"), "must be in 0..255, got " + Num(c.r()));
  if (c.g() > 255) errors.Add(loc.Field(c, "g"), "must be in 0..255, got " + Num(c.g()));
  if (c.b() > 255) errors.Add(loc.Field(c, "b"), "must be in 0..255, got " + Num(c.b()));
}

// Checks all colours anywhere below `msg`.
void CheckColors(const Message& msg, const Loc& loc, Errors& errors) {
  if (msg.GetDescriptor() == proto::SurfaceColor::descriptor()) {
    CheckColor(static_cast<const proto::SurfaceColor&>(msg), loc, errors);
    return;
  }
  const Reflection* r = msg.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  r->ListFields(msg, &fields);
  for (const FieldDescriptor* fd : fields) {
    if (fd->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) continue;
    if (fd->is_repeated()) {
      for (int i = 0; i < r->FieldSize(msg, fd); ++i) {
        CheckColors(r->GetRepeatedMessage(msg, fd, i), loc.Field(msg, fd, i), errors);
      }
    } else {
      CheckColors(r->GetMessage(msg, fd), loc.Field(msg, fd, -1), errors);
    }
  }
}

void CheckFraction(const Message& msg, const char* field, double v, double hi, const Loc& loc,
                   Errors& errors) {
  if (v > hi) errors.Add(loc.Field(msg, field), "must be in 0.." + Num(hi) + ", got " + Num(v));
}

void CheckSurface(const proto::Surface& s, const Loc& loc, internal::ImageCache& images,
                  Errors& errors, int depth = 0) {
  if (depth > 8) {
    errors.Add(loc, "decals nested more than 8 deep");
    return;
  }
  switch (s.texture_case()) {
    case proto::Surface::kStripes: {
      const Loc l = loc.Field(s, "stripes");
      if (s.stripes().colors_size() == 0) {
        errors.Add(l.Field(s.stripes(), "colors"), "needs at least one colour");
      }
      CheckFraction(s.stripes(), "width_jitter", s.stripes().width_jitter(), 1.0, l, errors);
      break;
    }
    case proto::Surface::kBookshelf: {
      const auto& b = s.bookshelf();
      const Loc l = loc.Field(s, "bookshelf");
      CheckFraction(b, "fill", b.fill(), 1.0, l, errors);
      CheckFraction(b, "book_height_min", b.book_height_min(), 1.0, l, errors);
      if (b.book_width_max_m() > 0 && b.book_width_min_m() > b.book_width_max_m()) {
        errors.Add(l.Field(b, "book_width_min_m"), "is larger than book_width_max_m");
      }
      if (b.shelf_spacing_m() > 0 && b.board_thickness_m() >= b.shelf_spacing_m()) {
        errors.Add(l.Field(b, "board_thickness_m"), "must be smaller than shelf_spacing_m");
      }
      break;
    }
    case proto::Surface::kWindow: {
      const Loc l = loc.Field(s, "window");
      CheckFraction(s.window(), "horizon_fraction", s.window().horizon_fraction(), 1.0, l, errors);
      CheckFraction(s.window(), "curtain_fraction", s.window().curtain_fraction(), 0.5, l, errors);
      break;
    }
    case proto::Surface::kTiles:
      if (s.tiles().tile_size_m() > 0 && s.tiles().grout_width_m() >= s.tiles().tile_size_m()) {
        errors.Add(loc.Field(s, "tiles").Field(s.tiles(), "grout_width_m"),
                   "must be smaller than tile_size_m");
      }
      break;
    case proto::Surface::kImage: {
      const Loc l = loc.Field(s, "image");
      const auto& im = s.image();
      if (im.path().empty()) {
        errors.Add(l.Field(im, "path"), "is empty");
      } else {
        std::string error;
        if (!images.Get(im.path(), &error)) {
          errors.Add(l.Field(im, "path"), "cannot load image: " + error);
        }
      }
      if (im.height_m() > 0 && im.width_m() == 0) {
        errors.Add(l.Field(im, "height_m"), "needs width_m as well");
      }
      break;
    }
    default:
      break;
  }
  for (int i = 0; i < s.decal_size(); ++i) {
    const auto& d = s.decal(i);
    const Loc l = loc.Field(s, "decal", i);
    if (!(d.width_m() > 0)) errors.Add(l.Field(d, "width_m"), "must be positive");
    if (!(d.height_m() > 0)) errors.Add(l.Field(d, "height_m"), "must be positive");
    CheckSurface(d.surface(), l.Field(d, "surface"), images, errors, depth + 1);
  }
}

std::vector<Eigen::Vector2d> Points(
    const google::protobuf::RepeatedPtrField<proto::FloorPoint>& pts) {
  std::vector<Eigen::Vector2d> out;
  for (const auto& p : pts) out.emplace_back(p.x_m(), p.y_m());
  return out;
}

int NumSides(const proto::Furniture& f) { return f.has_box() ? 4 : f.polygon().point_size(); }

void CheckFurniture(const proto::Furniture& f, const Loc& loc, double wall_height,
                    internal::ImageCache& images, Errors& errors) {
  if (f.has_box()) {
    const Loc l = loc.Field(f, "box");
    if (!(f.box().size_x_m() > 0)) errors.Add(l.Field(f.box(), "size_x_m"), "must be positive");
    if (!(f.box().size_y_m() > 0)) errors.Add(l.Field(f.box(), "size_y_m"), "must be positive");
  } else if (f.has_polygon()) {
    const Loc l = loc.Field(f, "polygon");
    const std::string problem = PolygonProblem(Points(f.polygon().point()));
    if (!problem.empty()) errors.Add(l.Field(f.polygon(), "point"), problem);
  } else {
    errors.Add(loc, "needs a shape: box or polygon");
  }
  if (!(f.height_m() > 0)) errors.Add(loc.Field(f, "height_m"), "must be positive");
  if (f.z_min_m() >= wall_height) {
    errors.Add(loc.Field(f, "z_min_m"), "must be below the wall height " + Num(wall_height));
  }
  std::set<uint32_t> seen;
  for (int i = 0; i < f.side_surface_size(); ++i) {
    const auto& s = f.side_surface(i);
    const Loc l = loc.Field(f, "side_surface", i);
    if (static_cast<int>(s.index()) >= NumSides(f)) {
      errors.Add(l.Field(s, "index"),
                 "side " + Num(s.index()) + " does not exist (" + Num(NumSides(f)) + " sides)");
    } else if (!seen.insert(s.index()).second) {
      errors.Add(l.Field(s, "index"), "side " + Num(s.index()) + " is given twice");
    }
    CheckSurface(s.surface(), l.Field(s, "surface"), images, errors);
  }
  if (f.has_side()) CheckSurface(f.side(), loc.Field(f, "side"), images, errors);
  if (f.has_top()) CheckSurface(f.top(), loc.Field(f, "top"), images, errors);
  if (f.has_bottom()) CheckSurface(f.bottom(), loc.Field(f, "bottom"), images, errors);
}

// Reads a CSV manifest "image,x_m,y_m,yaw_deg". Appends errors naming file:line and the column.
struct ManifestRow {
  std::string image;
  double x = 0, y = 0, yaw_deg = 0;
  int line = 0;
};

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::vector<ManifestRow> ReadManifest(const std::string& path, Errors& errors) {
  std::vector<ManifestRow> rows;
  std::ifstream in(path);
  if (!in) {
    errors.AddRaw(path + ": cannot open the panorama manifest");
    return rows;
  }
  std::string line;
  int number = 0;
  bool header = false;
  static const char* kColumns[] = {"image", "x_m", "y_m", "yaw_deg"};
  while (std::getline(in, line)) {
    ++number;
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(t);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(Trim(cell));
    if (!t.empty() && t.back() == ',') cells.push_back("");
    const std::string where = path + ":" + std::to_string(number) + ": ";
    if (!header) {
      header = true;
      if (cells.size() != 4 || cells[0] != "image" || cells[1] != "x_m" || cells[2] != "y_m" ||
          cells[3] != "yaw_deg") {
        errors.AddRaw(where + "the header must be \"image,x_m,y_m,yaw_deg\", got \"" + t + "\"");
        return rows;
      }
      continue;
    }
    if (cells.size() != 4) {
      errors.AddRaw(where + "expected 4 columns (image,x_m,y_m,yaw_deg), got " +
                    std::to_string(cells.size()));
      continue;
    }
    ManifestRow row;
    row.line = number;
    row.image = cells[0];
    if (row.image.empty()) errors.AddRaw(where + "image: is empty");
    double* targets[] = {&row.x, &row.y, &row.yaw_deg};
    bool ok = true;
    for (int c = 1; c < 4; ++c) {
      char* end = nullptr;
      const double v = std::strtod(cells[c].c_str(), &end);
      if (cells[c].empty() || end == nullptr || *end != '\0' || !std::isfinite(v)) {
        errors.AddRaw(where + kColumns[c] + ": not a number: \"" + cells[c] + "\"");
        ok = false;
      } else {
        *targets[c - 1] = v;
      }
    }
    if (ok) rows.push_back(row);
  }
  if (!header) errors.AddRaw(path + ": empty manifest (needs the header image,x_m,y_m,yaw_deg)");
  return rows;
}

std::string DirOf(const std::string& path) {
  return std::filesystem::path(path).parent_path().string();
}

void Validate(const proto::World& w, const Loc& root, internal::ImageCache& images,
              Errors& errors) {
  CheckNumbers(w, root, errors);
  CheckColors(w, root, errors);
  if (w.format_version() > kFormatVersion) {
    errors.Add(root.Field(w, "format_version"), "version " + Num(w.format_version()) +
                                                    " is newer than this reader (" +
                                                    Num(kFormatVersion) + ")");
  }
  if (w.texel_size_m() != 0 && (w.texel_size_m() < 0.002 || w.texel_size_m() > 0.1)) {
    errors.Add(root.Field(w, "texel_size_m"),
               "must be in [0.002, 0.1], got " + Num(w.texel_size_m()));
  }
  std::set<std::string> pose_names;
  for (int i = 0; i < w.pose_size(); ++i) {
    const Loc l = root.Field(w, "pose", i);
    if (w.pose(i).name().empty()) {
      errors.Add(l.Field(w.pose(i), "name"), "is empty");
    } else if (!pose_names.insert(w.pose(i).name()).second) {
      errors.Add(l.Field(w.pose(i), "name"), "\"" + w.pose(i).name() + "\" is given twice");
    }
  }
  std::set<std::string> light_names;
  for (int i = 0; i < w.lighting_change_size(); ++i) {
    const proto::LightingChange& lc = w.lighting_change(i);
    const Loc l = root.Field(w, "lighting_change", i);
    if (lc.name().empty()) {
      errors.Add(l.Field(lc, "name"), "is empty");
    } else if (!light_names.insert(lc.name()).second) {
      errors.Add(l.Field(lc, "name"), "\"" + lc.name() + "\" is given twice");
    }
    const std::pair<const char*, std::optional<double>> values[] = {
        {"gain", lc.has_gain() ? std::optional(lc.gain()) : std::nullopt},
        {"gamma", lc.has_gamma() ? std::optional(lc.gamma()) : std::nullopt},
        {"red_gain", lc.has_red_gain() ? std::optional(lc.red_gain()) : std::nullopt},
        {"green_gain", lc.has_green_gain() ? std::optional(lc.green_gain()) : std::nullopt},
        {"blue_gain", lc.has_blue_gain() ? std::optional(lc.blue_gain()) : std::nullopt}};
    for (const auto& [field, v] : values) {
      if (v && !(*v > 0 && *v < 100)) {
        errors.Add(l.Field(lc, field), "must be in (0, 100), got " + Num(*v));
      }
    }
  }
  if (w.has_room()) {
    const proto::Room& room = w.room();
    const Loc l = root.Field(w, "room");
    const std::string problem = PolygonProblem(Points(room.outline()));
    if (!problem.empty()) errors.Add(l.Field(room, "outline"), problem);
    const double height = room.wall_height_m() > 0 ? room.wall_height_m() : kDefaultWallHeight;
    std::set<uint32_t> seen;
    for (int i = 0; i < room.wall_size(); ++i) {
      const auto& wall = room.wall(i);
      const Loc wl = l.Field(room, "wall", i);
      if (static_cast<int>(wall.index()) >= room.outline_size()) {
        errors.Add(wl.Field(wall, "index"), "wall " + Num(wall.index()) +
                                                " does not exist (the outline has " +
                                                Num(room.outline_size()) + " walls)");
      } else if (!seen.insert(wall.index()).second) {
        errors.Add(wl.Field(wall, "index"), "wall " + Num(wall.index()) + " is given twice");
      }
      CheckSurface(wall.surface(), wl.Field(wall, "surface"), images, errors);
    }
    if (room.has_default_wall()) {
      CheckSurface(room.default_wall(), l.Field(room, "default_wall"), images, errors);
    }
    if (room.has_floor()) CheckSurface(room.floor(), l.Field(room, "floor"), images, errors);
    if (room.has_ceiling()) {
      CheckSurface(room.ceiling(), l.Field(room, "ceiling"), images, errors);
    }
    for (int i = 0; i < room.furniture_size(); ++i) {
      CheckFurniture(room.furniture(i), l.Field(room, "furniture", i), height, images, errors);
    }
    for (int g = 0; g < room.group_size(); ++g) {
      const auto& group = room.group(g);
      const Loc gl = l.Field(room, "group", g);
      if (group.instance_size() == 0) {
        errors.Add(gl, "needs at least one instance");
      }
      for (int i = 0; i < group.furniture_size(); ++i) {
        CheckFurniture(group.furniture(i), gl.Field(group, "furniture", i), height, images, errors);
      }
    }
    if (room.lighting().wall_shading() > 1.0) {
      errors.Add(l.Field(room, "lighting").Field(room.lighting(), "wall_shading"),
                 "must be in 0..1, got " + Num(room.lighting().wall_shading()));
    }
  } else if (w.has_panorama()) {
    const auto& pano = w.panorama();
    const Loc l = root.Field(w, "panorama");
    for (int i = 0; i < pano.capture_size(); ++i) {
      const auto& c = pano.capture(i);
      const Loc cl = l.Field(pano, "capture", i);
      std::string error;
      if (c.image().empty()) {
        errors.Add(cl.Field(c, "image"), "is empty");
      } else if (!images.Get(c.image(), &error)) {
        errors.Add(cl.Field(c, "image"), "cannot load image: " + error);
      }
    }
    if (!pano.manifest().empty()) {
      const std::string path = images.Resolve(pano.manifest());
      if (!std::filesystem::exists(path)) {
        errors.Add(l.Field(pano, "manifest"), "cannot open \"" + path + "\"");
      }
    } else if (pano.capture_size() == 0) {
      errors.Add(l, "needs at least one capture or a manifest");
    }
  } else {
    errors.Add(root, "needs a scene: room or panorama");
  }
}

// ---------------------------------------------------------------------------------------------
// Building the geometry

// 2D rigid transform of a group instance.
struct Placement2 {
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  double yaw = 0.0;
  Eigen::Vector2d Apply(const Eigen::Vector2d& p) const {
    const double c = std::cos(yaw), s = std::sin(yaw);
    return t + Eigen::Vector2d(c * p.x() - s * p.y(), s * p.x() + c * p.y());
  }
};

class Builder {
 public:
  Builder(const proto::World& msg, World* world, internal::ImageCache* images,
          const std::string& file)
      : msg_(msg), world_(world), images_(images), file_(file) {
    texel_ = msg.texel_size_m() > 0 ? msg.texel_size_m() : kDefaultTexel;
  }

  void BuildRoom() {
    const proto::Room& room = msg_.room();
    World& w = *world_;
    w.kind = World::Kind::kRoom;
    w.wall_height_m = room.wall_height_m() > 0 ? room.wall_height_m() : kDefaultWallHeight;
    const auto& light = room.lighting();
    w.light_level = light.has_level() ? light.level() : 1.0;
    light_dir_ = Eigen::Vector2d(std::cos(light.light_azimuth_deg() * kDegToRad),
                                 std::sin(light.light_azimuth_deg() * kDegToRad));
    wall_shading_ = light.has_wall_shading() ? light.wall_shading() : 0.15;
    w.ceiling_shade = static_cast<float>(light.has_ceiling_level() ? light.ceiling_level() : 0.85);
    underside_ = light.has_underside_level() ? light.underside_level() : 0.55;

    std::vector<Eigen::Vector2d> pts = Points(room.outline());
    const bool ccw = SignedArea(pts) > 0;
    w.outline = pts;
    if (!ccw) std::reverse(w.outline.begin(), w.outline.end());

    // Walls.
    std::map<uint32_t, const proto::Surface*> wall_surfaces;
    for (const auto& wall : room.wall()) wall_surfaces[wall.index()] = &wall.surface();
    const proto::Surface default_wall = room.default_wall();
    const size_t n = pts.size();
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d A = pts[i], B = pts[(i + 1) % n];
      Face f;
      // Seen from inside, the left end is B for a counter-clockwise outline.
      f.a = ccw ? B : A;
      f.b = ccw ? A : B;
      f.z_min = 0.0;
      f.z_max = w.wall_height_m;
      auto it = wall_surfaces.find(static_cast<uint32_t>(i));
      const proto::Surface& s = it != wall_surfaces.end() ? *it->second : default_wall;
      f.texture = AddTexture(s, (f.b - f.a).norm(), w.wall_height_m, texel_, 0, 0,
                             "room.wall[" + std::to_string(i) + "]");
      f.shade = VerticalShade(f);
      w.faces.push_back(f);
    }
    w.num_walls = static_cast<int>(w.faces.size());

    // Floor and ceiling.
    Eigen::Vector2d lo = w.outline[0], hi = w.outline[0];
    for (const auto& p : w.outline) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    w.floor_origin = lo;
    proto::Surface floor = room.floor();
    if (!room.has_floor()) floor.mutable_paint()->mutable_color()->set_hex("#8a8580");
    proto::Surface ceiling = room.ceiling();
    if (!room.has_ceiling()) ceiling.mutable_paint()->mutable_color()->set_hex("#f0f0ec");
    const Eigen::Vector2d size = hi - lo;
    w.floor_texture =
        AddTexture(floor, size.x(), size.y(), 2 * texel_, lo.x(), lo.y(), "room.floor");
    w.ceiling_texture =
        AddTexture(ceiling, size.x(), size.y(), 2 * texel_, lo.x(), lo.y(), "room.ceiling");

    // Furniture.
    for (int i = 0; i < room.furniture_size(); ++i) {
      AddFurniture(room.furniture(i), Placement2(), "room.furniture[" + std::to_string(i) + "]");
    }
    for (int g = 0; g < room.group_size(); ++g) {
      const auto& group = room.group(g);
      for (int k = 0; k < group.instance_size(); ++k) {
        Placement2 p;
        p.t = Eigen::Vector2d(group.instance(k).x_m(), group.instance(k).y_m());
        p.yaw = group.instance(k).yaw_deg() * kDegToRad;
        for (int i = 0; i < group.furniture_size(); ++i) {
          AddFurniture(
              group.furniture(i), p,
              "room.group[" + std::to_string(g) + "].furniture[" + std::to_string(i) + "]");
        }
      }
    }
  }

 private:
  float VerticalShade(const Face& f) const {
    const Eigen::Vector2d e = (f.b - f.a).normalized();
    const Eigen::Vector2d front(e.y(), -e.x());  // toward a viewer who sees a on the left
    const double cosine = front.dot(light_dir_);
    return static_cast<float>(1.0 - wall_shading_ * 0.5 * (1.0 - cosine));
  }

  int AddTexture(const proto::Surface& s, double w_m, double h_m, double texel, double u_off,
                 double v_off, const std::string& what) {
    const auto key = std::make_tuple(&s, std::lround(w_m * 1e6), std::lround(h_m * 1e6),
                                     std::lround(u_off * 1e6), std::lround(v_off * 1e6),
                                     std::lround(texel * 1e6));
    auto it = cache_.find(key);
    if (it != cache_.end()) return it->second;
    const double texels = std::ceil(w_m / texel) * std::ceil(h_m / texel);
    if (texels > static_cast<double>(kMaxTexelsPerSurface)) {
      throw WorldError(file_ + ": " + what + ": " + Num(w_m) + " x " + Num(h_m) + " m at " +
                       Num(texel) + " m per texel is too large; raise texel_size_m");
    }
    world_->textures.emplace_back(
        internal::RasterizeSurface(s, w_m, h_m, texel, u_off, v_off, *images_), texel);
    const int index = static_cast<int>(world_->textures.size()) - 1;
    cache_[key] = index;
    return index;
  }

  void AddFurniture(const proto::Furniture& f, const Placement2& place, const std::string& what) {
    World& w = *world_;
    Solid solid;
    solid.name = f.name().empty() ? what : f.name();
    solid.z_min = f.z_min_m();
    solid.z_max = std::min(f.z_min_m() + f.height_m(), w.wall_height_m);
    std::vector<Eigen::Vector2d> pts;  // in the file's side order
    Eigen::Vector2d cap_size;
    double cap_u_off = 0, cap_v_off = 0;
    if (f.has_box()) {
      const auto& b = f.box();
      const double hx = 0.5 * b.size_x_m(), hy = 0.5 * b.size_y_m();
      Placement2 local;
      local.t = Eigen::Vector2d(b.x_m(), b.y_m());
      local.yaw = b.yaw_deg() * kDegToRad;
      const Eigen::Vector2d corners[4] = {{hx, -hy}, {hx, hy}, {-hx, hy}, {-hx, -hy}};
      for (const auto& c : corners) pts.push_back(place.Apply(local.Apply(c)));
      const double yaw = local.yaw + place.yaw;
      solid.cap_u = Eigen::Vector2d(std::cos(yaw), std::sin(yaw));
      solid.cap_v = Eigen::Vector2d(-std::sin(yaw), std::cos(yaw));
      solid.cap_origin = place.Apply(local.Apply(Eigen::Vector2d(-hx, -hy)));
      cap_size = Eigen::Vector2d(b.size_x_m(), b.size_y_m());
    } else {
      for (const auto& p : f.polygon().point()) {
        pts.push_back(place.Apply(Eigen::Vector2d(p.x_m(), p.y_m())));
      }
      Eigen::Vector2d lo = pts[0], hi = pts[0];
      for (const auto& p : pts) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
      solid.cap_origin = Eigen::Vector2d::Zero();
      cap_u_off = lo.x();
      cap_v_off = lo.y();
      cap_size = hi - lo;
    }
    const bool ccw = SignedArea(pts) > 0;
    solid.polygon = pts;
    if (!ccw) std::reverse(solid.polygon.begin(), solid.polygon.end());

    const int solid_index = static_cast<int>(w.solids.size());
    std::map<uint32_t, const proto::Surface*> sides;
    for (const auto& s : f.side_surface()) sides[s.index()] = &s.surface();
    const proto::Surface& side_default = f.side();
    const size_t n = pts.size();
    const double height = solid.z_max - solid.z_min;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d A = pts[i], B = pts[(i + 1) % n];
      Face face;
      // Seen from outside, the left end is A for a counter-clockwise polygon.
      face.a = ccw ? A : B;
      face.b = ccw ? B : A;
      face.z_min = solid.z_min;
      face.z_max = solid.z_max;
      face.solid = solid_index;
      auto it = sides.find(static_cast<uint32_t>(i));
      face.texture =
          AddTexture(it != sides.end() ? *it->second : side_default, (face.b - face.a).norm(),
                     height, texel_, 0, 0, what + ".side " + std::to_string(i));
      face.shade = VerticalShade(face);
      w.faces.push_back(face);
    }
    const proto::Surface& top = f.has_top() ? f.top() : side_default;
    const proto::Surface& bottom = f.has_bottom() ? f.bottom() : top;
    if (solid.z_max < w.wall_height_m - 1e-9) {
      solid.top_texture =
          AddTexture(top, cap_size.x(), cap_size.y(), texel_, cap_u_off, cap_v_off, what + ".top");
    }
    if (solid.z_min > 1e-9) {
      solid.bottom_texture = AddTexture(bottom, cap_size.x(), cap_size.y(), texel_, cap_u_off,
                                        cap_v_off, what + ".bottom");
      solid.bottom_shade = static_cast<float>(underside_);
    }
    w.solids.push_back(std::move(solid));
  }

  const proto::World& msg_;
  World* world_;
  internal::ImageCache* images_;
  std::string file_;
  double texel_;
  Eigen::Vector2d light_dir_ = Eigen::Vector2d::UnitX();
  double wall_shading_ = 0.15;
  double underside_ = 0.55;
  // Rasters by surface address and size: group instances and shared defaults reuse them. The
  // surfaces all outlive the builder.
  std::map<std::tuple<const proto::Surface*, long, long, long, long, long>, int> cache_;
};

void AddCaptures(World& w, const std::vector<ManifestRow>& rows, internal::ImageCache& images,
                 const std::string& manifest, Errors& errors) {
  for (const auto& row : rows) {
    std::string error;
    auto image = images.Get(row.image, &error);
    if (!image) {
      errors.AddRaw(manifest + ":" + std::to_string(row.line) +
                    ": image: cannot load image: " + error);
      continue;
    }
    PanoramaCapture c;
    c.image_path = images.Resolve(row.image);
    c.x_m = row.x;
    c.y_m = row.y;
    c.yaw_rad = row.yaw_deg * kDegToRad;
    c.image = std::move(image);
    w.captures.push_back(std::move(c));
  }
}

std::shared_ptr<const World> Build(const proto::World& msg, const std::string& file,
                                   internal::ImageCache& images) {
  auto world = std::make_shared<World>();
  world->name = msg.name();
  world->description = msg.description();
  for (const auto& p : msg.pose()) {
    world->poses.push_back({p.name(), p.x_m(), p.y_m(), p.heading_deg() * kDegToRad});
  }
  for (const auto& lc : msg.lighting_change()) {
    world->lighting_changes.push_back(
        {lc.name(),
         lc.has_gain() ? lc.gain() : 1.0,
         lc.has_gamma() ? lc.gamma() : 1.0,
         {lc.has_red_gain() ? lc.red_gain() : 1.0, lc.has_green_gain() ? lc.green_gain() : 1.0,
          lc.has_blue_gain() ? lc.blue_gain() : 1.0}});
  }
  if (msg.has_room()) {
    Builder(msg, world.get(), &images, file).BuildRoom();
  } else {
    world->kind = World::Kind::kPanorama;
    Errors errors;
    std::vector<ManifestRow> rows;
    for (const auto& c : msg.panorama().capture()) {
      rows.push_back({c.image(), c.x_m(), c.y_m(), c.yaw_deg(), 0});
    }
    AddCaptures(*world, rows, images, file, errors);
    if (!msg.panorama().manifest().empty()) {
      const std::string path = images.Resolve(msg.panorama().manifest());
      internal::ImageCache manifest_images(DirOf(path));
      const auto more = ReadManifest(path, errors);
      AddCaptures(*world, more, manifest_images, path, errors);
      if (more.empty() && errors.empty()) errors.AddRaw(path + ": no captures in the manifest");
    }
    errors.ThrowIfAny();
  }
  return world;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Texture

Texture::Texture(RgbImage base, double texel_size_m) : texel_size_m_(texel_size_m) {
  const double w_m = base.width * texel_size_m, h_m = base.height * texel_size_m;
  levels_.push_back(std::move(base));
  while (levels_.back().width > 1 && levels_.back().height > 1 && levels_.size() < 16) {
    const RgbImage& src = levels_.back();
    RgbImage dst((src.width + 1) / 2, (src.height + 1) / 2);
    for (int y = 0; y < dst.height; ++y) {
      const int y0 = 2 * y, y1 = std::min(2 * y + 1, src.height - 1);
      for (int x = 0; x < dst.width; ++x) {
        const int x0 = 2 * x, x1 = std::min(2 * x + 1, src.width - 1);
        const uint8_t* a = src.Pixel(x0, y0);
        const uint8_t* b = src.Pixel(x1, y0);
        const uint8_t* c = src.Pixel(x0, y1);
        const uint8_t* d = src.Pixel(x1, y1);
        uint8_t* o = dst.Pixel(x, y);
        for (int k = 0; k < 3; ++k)
          o[k] = static_cast<uint8_t>((a[k] + b[k] + c[k] + d[k] + 2) / 4);
      }
    }
    levels_.push_back(std::move(dst));
  }
  for (const auto& l : levels_) {
    info_.push_back({static_cast<float>(l.width / w_m), static_cast<float>(l.height / h_m),
                     l.width - 1, l.height - 1});
  }
  inv_texel_size_ = static_cast<float>(1.0 / texel_size_m);
}

int Texture::LevelFor(double footprint_m) const {
  const double ratio = footprint_m / texel_size_m_;
  if (!(ratio >= 2.0)) return 0;
  return std::min(levels() - 1, std::ilogb(ratio));
}

// ---------------------------------------------------------------------------------------------
// World

bool Solid::Contains(const Eigen::Vector2d& p) const { return PointInPolygon(polygon, p); }

std::optional<WorldPose> World::FindPose(const std::string& pose_name) const {
  for (const auto& p : poses) {
    if (p.name == pose_name) return p;
  }
  return std::nullopt;
}

bool World::InsideRoom(const Eigen::Vector2d& p) const {
  if (kind == Kind::kPanorama) return true;
  return PointInPolygon(outline, p);
}

bool World::Collides(const Eigen::Vector2d& p, double radius, double height) const {
  if (kind == Kind::kPanorama) return false;
  if (!InsideRoom(p)) return true;
  for (int i = 0; i < num_walls; ++i) {
    if (PointSegmentDistance(p, faces[i].a, faces[i].b) < radius) return true;
  }
  for (const Solid& s : solids) {
    if (s.z_min >= height) continue;
    if (s.Contains(p)) return true;
    for (size_t i = 0; i < s.polygon.size(); ++i) {
      if (PointSegmentDistance(p, s.polygon[i], s.polygon[(i + 1) % s.polygon.size()]) < radius) {
        return true;
      }
    }
  }
  return false;
}

const PanoramaCapture& World::NearestCapture(const Eigen::Vector2d& p) const {
  size_t best = 0;
  double best_d = 1e300;
  for (size_t i = 0; i < captures.size(); ++i) {
    const double d = (Eigen::Vector2d(captures[i].x_m, captures[i].y_m) - p).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = i;
    }
  }
  return captures.at(best);
}

Eigen::Vector2d World::min_corner() const {
  Eigen::Vector2d lo(1e300, 1e300);
  if (kind == Kind::kRoom) {
    for (const auto& p : outline) lo = lo.cwiseMin(p);
  } else {
    for (const auto& c : captures) lo = lo.cwiseMin(Eigen::Vector2d(c.x_m, c.y_m));
  }
  return lo;
}

Eigen::Vector2d World::max_corner() const {
  Eigen::Vector2d hi(-1e300, -1e300);
  if (kind == Kind::kRoom) {
    for (const auto& p : outline) hi = hi.cwiseMax(p);
  } else {
    for (const auto& c : captures) hi = hi.cwiseMax(Eigen::Vector2d(c.x_m, c.y_m));
  }
  return hi;
}

// ---------------------------------------------------------------------------------------------
// Loading

std::shared_ptr<const World> ParseWorldText(const std::string& text,
                                            const std::string& filename_for_errors,
                                            const std::string& base_dir) {
  std::vector<std::string> parse_errors;
  Collector collector(filename_for_errors, text, &parse_errors);
  TextFormat::Parser parser;
  parser.RecordErrorsTo(&collector);
  TextFormat::ParseInfoTree tree;
  parser.WriteLocationsTo(&tree);
  proto::World msg;
  if (!parser.ParseFromString(text, &msg)) {
    std::string all;
    for (const auto& e : parse_errors) all += (all.empty() ? "" : "\n") + e;
    if (all.empty()) all = filename_for_errors + ": cannot parse the world";
    throw WorldError(all);
  }
  const std::string dir = base_dir.empty() ? DirOf(filename_for_errors) : base_dir;
  internal::ImageCache images(dir);
  Errors errors;
  const Loc root(&filename_for_errors, &tree);
  Validate(msg, root, images, errors);
  errors.ThrowIfAny();
  auto world = Build(msg, filename_for_errors, images);
  // A named pose (the robot's start, an experiment's spot) must be on the floor.
  for (int i = 0; i < msg.pose_size(); ++i) {
    const proto::WorldPose& p = msg.pose(i);
    if (!world->InsideRoom(Eigen::Vector2d(p.x_m(), p.y_m()))) {
      errors.Add(root.Field(msg, "pose", i), "\"" + p.name() + "\" at (" + Num(p.x_m()) + ", " +
                                                 Num(p.y_m()) +
                                                 ") m is outside the room's floor outline");
    }
  }
  errors.ThrowIfAny();
  return world;
}

std::shared_ptr<const World> LoadWorldFile(const std::string& path) {
  // A world file is text of a few kilobytes; reading stops at this size (e.g. for /dev/zero).
  constexpr size_t kMaxWorldFileBytes = 16 << 20;
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    throw WorldError(path + ": is a directory, not a world file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw WorldError(path + ": cannot open the world file");
  std::string text;
  char chunk[65536];
  while (in.read(chunk, sizeof(chunk)) || in.gcount() > 0) {
    text.append(chunk, static_cast<size_t>(in.gcount()));
    if (text.size() > kMaxWorldFileBytes) {
      throw WorldError(path + ": larger than " + std::to_string(kMaxWorldFileBytes) +
                       " bytes: not a world file");
    }
  }
  return ParseWorldText(text, path, DirOf(path));
}

std::vector<std::string> BuiltinWorldNames() {
  std::vector<std::string> names;
  for (int i = 0; i < internal::kNumBuiltinWorlds; ++i) {
    names.emplace_back(internal::kBuiltinWorlds[i].name);
  }
  return names;
}

std::string BuiltinWorldText(const std::string& name) {
  for (int i = 0; i < internal::kNumBuiltinWorlds; ++i) {
    if (name == internal::kBuiltinWorlds[i].name) return internal::kBuiltinWorlds[i].text;
  }
  return "";
}

std::shared_ptr<const World> BuiltinWorld(const std::string& name) {
  static std::mutex mu;
  static std::map<std::string, std::shared_ptr<const World>> cache;
  std::lock_guard<std::mutex> lock(mu);
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  const std::string text = BuiltinWorldText(name);
  if (text.empty()) {
    std::string known;
    for (const auto& n : BuiltinWorldNames()) known += (known.empty() ? "" : ", ") + n;
    throw WorldError("unknown built-in world \"" + name + "\" (known: " + known + ")");
  }
  auto world = ParseWorldText(text, "builtin:" + name, "");
  cache[name] = world;
  return world;
}

std::shared_ptr<const World> LoadPanoramaSet(const std::string& manifest_path) {
  Errors errors;
  const auto rows = ReadManifest(manifest_path, errors);
  errors.ThrowIfAny();
  if (rows.empty()) throw WorldError(manifest_path + ": no captures in the manifest");
  auto world = std::make_shared<World>();
  world->kind = World::Kind::kPanorama;
  world->name = std::filesystem::path(manifest_path).stem().string();
  internal::ImageCache images(DirOf(manifest_path));
  AddCaptures(*world, rows, images, manifest_path, errors);
  errors.ThrowIfAny();
  return world;
}

}  // namespace panoloc::sim
