#include "tools/eval/panoset.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "core/alignment.h"
#include "sim/image_io.h"
#include "tools/eval/engine_return.h"
#include "tools/eval/panorama_manifest.h"

namespace panoloc::eval {
namespace {

using nlohmann::json;
constexpr double kDeg = std::numbers::pi / 180.0;
// A manifest lists a few hundred photos at most; reading stops there (e.g. for /dev/zero).
constexpr size_t kMaxManifestBytes = size_t{16} << 20;
constexpr int kMinWidth = 64, kMinHeight = 32;

std::string Where(const std::string& path, int line) { return path + ":" + std::to_string(line); }

// A JPEG ends with the EOI marker (FF D9), possibly followed by padding; libjpeg decodes a
// truncated file with a warning and grey rows, so it is checked here.
bool JpegIsComplete(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  const std::streamoff tail = std::min<std::streamoff>(size, 4096);
  in.seekg(size - tail);
  std::string bytes(static_cast<size_t>(tail), '\0');
  in.read(bytes.data(), tail);
  for (size_t i = bytes.size(); i-- > 1;) {
    const auto b = static_cast<unsigned char>(bytes[i]);
    if (b == 0xD9 && static_cast<unsigned char>(bytes[i - 1]) == 0xFF) return true;
    if (b != 0x00 && b != 0xFF && b != '\n' && b != '\r') return false;
  }
  return false;
}

bool IsJpeg(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char m[2] = {0, 0};
  in.read(reinterpret_cast<char*>(m), 2);
  return m[0] == 0xFF && m[1] == 0xD8;
}

// The text of a manifest file, at most kMaxManifestBytes. `what` names it in messages.
std::string ReadManifestText(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw sim::WorldError(path + ": cannot open the " + what);
  std::string text;
  char buf[1 << 16];
  while (in.read(buf, sizeof(buf)) || in.gcount() > 0) {
    text.append(buf, static_cast<size_t>(in.gcount()));
    if (text.size() > kMaxManifestBytes) {
      throw sim::WorldError(path + ": larger than " + std::to_string(kMaxManifestBytes >> 20) +
                            " MiB, too large for a " + what);
    }
  }
  return text;
}

// The messages of `errors` in the order of their lines, one a line.
std::string JoinErrors(std::vector<std::pair<int, std::string>> errors) {
  std::stable_sort(errors.begin(), errors.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::string all;
  for (const auto& e : errors) all += (all.empty() ? "" : "\n") + e.second;
  return all;
}

struct Band {
  const char* name;
  double lo, hi;  // metres, (lo, hi]
};
constexpr Band kBands[] = {{"learn point", -1, 0.05},
                           {"0-1 m", 0.05, 1.0},
                           {"1-2 m", 1.0, 2.0},
                           {"2-4 m", 2.0, 4.0},
                           {"> 4 m", 4.0, 1e300}};

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// The share of samples whose |error| is within 3 x `key` (samples without it are skipped), and
// the median of `key`.
void Coverage(const std::vector<const json*>& samples, const std::string& key, json* out) {
  std::vector<double> sigma;
  int covered = 0;
  for (const json* s : samples) {
    if (!(*s)["valid"].get<bool>() || !s->contains(key)) continue;
    const double sg = (*s)[key];
    sigma.push_back(sg);
    if (std::abs((*s)["error_deg"].get<double>()) <= 3.0 * sg) ++covered;
  }
  if (sigma.empty()) return;
  (*out)["median_deg"] = Median(sigma);
  (*out)["covered_by_3_sigma"] = covered;
  (*out)["coverage_3_sigma"] = static_cast<double>(covered) / sigma.size();
}

// Errors, uncertainty and ambiguity of a group of samples of one method. The uncertainties:
// `sigma_deg` (best: the heading fit's), `frame_spread_sigma_deg` (the last frame's
// core::MeasureBearingUncertainty) and, for best, `bearing_sigma_deg`, both in quadrature.
json Summarise(const std::vector<const json*>& samples) {
  std::vector<double> err;
  int invalid = 0, within3 = 0, ambiguous = 0, ambiguous_wrong = 0, confident_wrong = 0, flips = 0;
  for (const json* s : samples) {
    if (!(*s)["valid"].get<bool>()) {
      ++invalid;
      continue;
    }
    const double e = std::abs((*s)["error_deg"].get<double>());
    err.push_back(e);
    if (e <= 3.0) ++within3;
    if (s->value("ambiguous", false)) {
      ++ambiguous;
      if (e > 10.0) ++ambiguous_wrong;
    } else if (e > 10.0) {
      ++confident_wrong;
    }
    if (s->value("likely_flip", false)) ++flips;
  }
  json out;
  out["samples"] = err.size();
  out["invalid"] = invalid;
  out["median_abs_error_deg"] = Median(err);
  out["max_abs_error_deg"] = err.empty() ? 0.0 : *std::max_element(err.begin(), err.end());
  out["within_3_deg"] = within3;
  for (const char* key : {"sigma_deg", "frame_spread_sigma_deg", "bearing_sigma_deg"}) {
    json c;
    Coverage(samples, key, &c);
    if (!c.empty()) out["uncertainty"][key] = c;
  }
  out["ambiguous"] = ambiguous;
  out["likely_flip"] = flips;
  out["ambiguous_off_by_10_deg"] = ambiguous_wrong;
  out["unflagged_off_by_10_deg"] = confident_wrong;
  return out;
}

std::shared_ptr<const sim::World> LoadRoom(const std::string& name_or_path) {
  const std::string name = name_or_path.empty() ? "living_room" : name_or_path;
  if (name.find('/') != std::string::npos || name.find(".textproto") != std::string::npos) {
    return sim::LoadWorldFile(name);
  }
  return sim::BuiltinWorld(name);
}

// A synthetic set: 360-degree renderings of a room world at 5 capture points.
std::string RenderSyntheticSet(const ExperimentConfig& config, const ProgressFn& progress,
                               std::string* source) {
  auto room = LoadRoom(config.world);
  const Eigen::Vector2d c = 0.5 * (room->min_corner() + room->max_corner());
  const std::filesystem::path dir = std::filesystem::path(config.out_dir) / "panoset";
  std::filesystem::create_directories(dir);
  std::ofstream csv(dir / "manifest.csv");
  csv << "image,x_m,y_m,yaw_deg\n";
  std::vector<Eigen::Vector2d> points;
  for (const auto& [dx, dy] : config.capture_offsets) {
    const Eigen::Vector2d p = c + Eigen::Vector2d(dx, dy);
    if ((p.array() < room->min_corner().array()).any() ||
        (p.array() > room->max_corner().array()).any()) {
      throw std::invalid_argument("capture point (" + std::to_string(dx) + ", " +
                                  std::to_string(dy) + ") from the centre lies outside " +
                                  room->name);
    }
    points.push_back(p);
  }
  for (size_t i = 0; i < points.size(); ++i) {
    const std::string name = "capture" + std::to_string(i) + ".png";
    std::string err;
    const double yaw_deg = 30.0 * i;
    if (!RenderEquirectangular(room, points[i].x(), points[i].y(), 0.25, yaw_deg * kDeg, 2048,
                               (dir / name).string(), &err)) {
      throw std::runtime_error("cannot write " + name + ": " + err);
    }
    csv << name << "," << points[i].x() << "," << points[i].y() << "," << yaw_deg << "\n";
    if (progress) progress("rendered " + name);
  }
  csv.close();
  if (!csv) throw std::runtime_error("cannot write " + (dir / "manifest.csv").string());
  *source = "synthetic from " + room->name;
  return (dir / "manifest.csv").string();
}

}  // namespace

std::shared_ptr<const sim::World> LoadPanoramaManifest(const std::string& path,
                                                       double vertical_fov_deg) {
  const std::string text = ReadManifestText(path, "panorama manifest");
  ParsedManifest parsed = ParsePanoramaManifest(text, path);
  auto world = std::make_shared<sim::World>();
  world->kind = sim::World::Kind::kPanorama;
  world->name = std::filesystem::path(path).stem().string();
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  // Row errors and image errors, in the order of the manifest's lines.
  std::vector<std::pair<int, std::string>> errors = std::move(parsed.errors);
  for (const ManifestRow& row : parsed.rows) {
    const std::string where = Where(path, row.line) + ": ";
    auto fail = [&](const std::string& message) { errors.emplace_back(row.line, message); };
    std::string err;
    const std::filesystem::path image_path = std::filesystem::path(row.image).is_absolute()
                                                 ? std::filesystem::path(row.image)
                                                 : dir / row.image;
    auto image = std::make_shared<sim::RgbImage>();
    if (!sim::LoadImageFile(image_path.string(), image.get(), &err)) {
      fail(where + "image: cannot load " + image_path.string() + ": " + err);
      continue;
    }
    if (IsJpeg(image_path.string()) && !JpegIsComplete(image_path.string())) {
      fail(where + "image: " + image_path.string() + " is truncated (no end-of-image marker)");
      continue;
    }
    if (image->width < kMinWidth || image->height < kMinHeight) {
      fail(where + "image: " + image_path.string() + " is " + std::to_string(image->width) + " x " +
           std::to_string(image->height) + ", smaller than " + std::to_string(kMinWidth) + " x " +
           std::to_string(kMinHeight));
      continue;
    }
    // The renderer spans 360 degrees across and 360 * height / width degrees top to bottom
    // (square pixels): 2:1 is the full sphere.
    const double implied_fov = 360.0 * image->height / image->width;
    if (image->width != 2 * image->height) {
      std::ostringstream m;
      m << where << "image: " << image_path.string() << " is " << image->width << " x "
        << image->height << ", not 2:1 (a full sphere)";
      if (vertical_fov_deg <= 0) {
        m << "; give its vertical field of view (--vertical-fov; with square pixels it would "
             "be "
          << implied_fov << " degrees)";
        fail(m.str());
        continue;
      }
      if (std::abs(vertical_fov_deg - implied_fov) > 1.0 || implied_fov > 180.0) {
        m << "; its square pixels span " << implied_fov << " degrees vertically, not the "
          << vertical_fov_deg
          << " given (only equirectangular images with square pixels, at "
             "most 180 degrees, are supported)";
        fail(m.str());
        continue;
      }
    }
    sim::PanoramaCapture cap;
    cap.image_path = image_path.string();
    cap.x_m = row.x_m;
    cap.y_m = row.y_m;
    cap.yaw_rad = row.yaw_deg * kDeg;
    cap.image = std::move(image);
    world->captures.push_back(std::move(cap));
  }
  if (!parsed.has_header && errors.empty()) {
    throw sim::WorldError(path + ": empty (no header line)");
  }
  if (!errors.empty()) throw sim::WorldError(JoinErrors(std::move(errors)));
  if (world->captures.empty()) throw sim::WorldError(path + ": no captures in the manifest");
  return world;
}

sim::RgbImage ResamplePinhole(const sim::RgbImage& photo, double fx, double fy, double cx,
                              double cy, double focal_px, double max_half_fov_deg,
                              core::CameraIntrinsics* intrinsics) {
  // Box-average first where the photo is much finer than the target.
  const int kx = std::max(1, static_cast<int>(std::floor(fx / focal_px)));
  const int ky = std::max(1, static_cast<int>(std::floor(fy / focal_px)));
  const int bw = photo.width / kx, bh = photo.height / ky;
  sim::RgbImage boxed;
  const sim::RgbImage* src = &photo;
  if (kx > 1 || ky > 1) {
    boxed = sim::RgbImage(bw, bh);
    for (int y = 0; y < bh; ++y) {
      for (int x = 0; x < bw; ++x) {
        int sum[3] = {0, 0, 0};
        for (int dy = 0; dy < ky; ++dy) {
          for (int dx = 0; dx < kx; ++dx) {
            const uint8_t* p = photo.Pixel(x * kx + dx, y * ky + dy);
            for (int c = 0; c < 3; ++c) sum[c] += p[c];
          }
        }
        for (int c = 0; c < 3; ++c) {
          boxed.Pixel(x, y)[c] = static_cast<uint8_t>((sum[c] + kx * ky / 2) / (kx * ky));
        }
      }
    }
    src = &boxed;
  }
  const double sfx = fx / kx, sfy = fy / ky, scx = cx / kx, scy = cy / ky;
  const double max_tan = std::tan(max_half_fov_deg * kDeg);
  const double tan_x = std::min({scx / sfx, (src->width - scx) / sfx, max_tan});
  const double tan_y = std::min({scy / sfy, (src->height - scy) / sfy, max_tan});
  const int w = 2 * std::max(0, static_cast<int>(std::floor(focal_px * tan_x)));
  const int h = 2 * std::max(0, static_cast<int>(std::floor(focal_px * tan_y)));
  intrinsics->width = w;
  intrinsics->height = h;
  intrinsics->horizontal_fov_deg = 2.0 * std::atan(0.5 * w / focal_px) / kDeg;
  sim::RgbImage out(w, h);
  for (int y = 0; y < h; ++y) {
    // The continuous source coordinate of the ray through this pixel's centre, then the
    // source pixel index space (centres at integers).
    const double v = scy + sfy * (y + 0.5 - 0.5 * h) / focal_px - 0.5;
    const double vc = std::clamp(v, 0.0, src->height - 1.0);
    const int r0 = static_cast<int>(vc);
    const int r1 = std::min(r0 + 1, src->height - 1);
    const double ty = vc - r0;
    for (int x = 0; x < w; ++x) {
      const double u = scx + sfx * (x + 0.5 - 0.5 * w) / focal_px - 0.5;
      const double uc = std::clamp(u, 0.0, src->width - 1.0);
      const int c0 = static_cast<int>(uc);
      const int c1 = std::min(c0 + 1, src->width - 1);
      const double tx = uc - c0;
      const uint8_t* p00 = src->Pixel(c0, r0);
      const uint8_t* p01 = src->Pixel(c1, r0);
      const uint8_t* p10 = src->Pixel(c0, r1);
      const uint8_t* p11 = src->Pixel(c1, r1);
      uint8_t* o = out.Pixel(x, y);
      for (int c = 0; c < 3; ++c) {
        const double top = p00[c] + (p01[c] - p00[c]) * tx;
        const double bottom = p10[c] + (p11[c] - p10[c]) * tx;
        o[c] = static_cast<uint8_t>(std::lround(std::clamp(top + (bottom - top) * ty, 0.0, 255.0)));
      }
    }
  }
  return out;
}

std::vector<QueryPhoto> LoadQueryManifest(const std::string& path, double focal_px) {
  const std::string text = ReadManifestText(path, "query manifest");
  ParsedQueryManifest parsed = ParseQueryManifest(text, path);
  std::vector<std::pair<int, std::string>> errors = std::move(parsed.errors);
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::vector<QueryPhoto> out;
  for (const QueryRow& row : parsed.rows) {
    const std::string where = Where(path, row.line) + ": ";
    auto fail = [&](const std::string& message) { errors.emplace_back(row.line, where + message); };
    const std::filesystem::path image_path = std::filesystem::path(row.image).is_absolute()
                                                 ? std::filesystem::path(row.image)
                                                 : dir / row.image;
    const std::string ip = image_path.string();
    sim::RgbImage image;
    std::string err;
    if (!sim::LoadImageFile(ip, &image, &err)) {
      fail("image: cannot load " + ip + ": " + err);
      continue;
    }
    if (IsJpeg(ip) && !JpegIsComplete(ip)) {
      fail("image: " + ip + " is truncated (no end-of-image marker)");
      continue;
    }
    constexpr int kMinPhoto = 16, kMinResampled = 32;
    const std::string size = std::to_string(image.width) + " x " + std::to_string(image.height);
    if (image.width < kMinPhoto || image.height < kMinPhoto) {
      fail("image: " + ip + " is " + size + ", smaller than 16 x 16");
      continue;
    }
    bool ok = true;
    for (const auto& [name, value, limit] :
         {std::tuple{"cx", row.cx, image.width}, std::tuple{"cy", row.cy, image.height}}) {
      if (!(value > 0 && value < limit)) {
        std::ostringstream m;
        m << name << ": " << value << " is outside the image (" << ip << " is " << size << ")";
        fail(m.str());
        ok = false;
      }
    }
    if (!ok) continue;
    QueryPhoto q;
    q.line = row.line;
    q.name = image_path.filename().string();
    q.path = ip;
    q.source_width = image.width;
    q.source_height = image.height;
    q.fx = row.fx;
    q.fy = row.fy;
    q.cx = row.cx;
    q.cy = row.cy;
    q.yaw_deg = row.yaw_deg;
    q.pitch_deg = row.pitch_deg;
    q.x_m = row.x_m;
    q.y_m = row.y_m;
    q.image = ResamplePinhole(image, row.fx, row.fy, row.cx, row.cy, focal_px, kMaxQueryHalfFovDeg,
                              &q.intrinsics);
    if (q.image.width < kMinResampled || q.image.height < kMinResampled) {
      std::ostringstream m;
      m << "image: " << ip << " covers too small a field of view: at the robot camera's "
        << focal_px << " pixels focal length it is " << q.image.width << " x " << q.image.height
        << " pixels, less than 32 x 32";
      fail(m.str());
      continue;
    }
    out.push_back(std::move(q));
  }
  if (!parsed.has_header && errors.empty()) {
    throw sim::WorldError(path + ": empty (no header line)");
  }
  if (!errors.empty()) throw sim::WorldError(JoinErrors(std::move(errors)));
  if (out.empty()) throw sim::WorldError(path + ": no photos in the query manifest");
  return out;
}

sim::LightChange ParseLightChange(const std::string& spec, const sim::World* world) {
  sim::LightChange l;
  if (spec == "none" || spec.empty()) return l;
  if (world) {
    for (const auto& w : world->lighting_changes) {
      if (w.name == spec) {
        l.gain = w.gain;
        l.gamma = w.gamma;
        l.channel_gain = w.channel_gain;
        return l;
      }
    }
  }
  if (spec == "warm") {
    l.channel_gain = {1.1, 1.0, 0.9};
    return l;
  }
  if (spec == "cool") {
    l.channel_gain = {0.9, 1.0, 1.1};
    return l;
  }
  std::stringstream ss(spec);
  for (std::string item; std::getline(ss, item, ',');) {
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : item.substr(eq + 1);
    double v = 0;
    if (key == "gain" || key == "gamma") {
      if (!ParseNumber(value, &v) || !(v > 0.05 && v < 20)) {
        throw std::invalid_argument("light " + key + " must be a number in (0.05, 20), got \"" +
                                    value + "\"");
      }
      (key == "gain" ? l.gain : l.gamma) = v;
    } else if (key == "cast") {
      std::stringstream cs(value);
      std::string part;
      for (int c = 0; c < 3; ++c) {
        if (!std::getline(cs, part, ':') || !ParseNumber(part, &v) || !(v > 0.05 && v < 20)) {
          throw std::invalid_argument(
              "light cast must be R:G:B, three numbers in (0.05, 20), "
              "got \"" +
              value + "\"");
        }
        l.channel_gain[c] = v;
      }
      if (std::getline(cs, part, ':')) {
        throw std::invalid_argument("light cast must be R:G:B, got \"" + value + "\"");
      }
    } else {
      std::string names;
      if (world) {
        for (const auto& w : world->lighting_changes) names += ", " + w.name;
      }
      throw std::invalid_argument("unknown light \"" + spec +
                                  "\" (gain=G, gamma=Y, cast=R:G:B, warm, cool" + names + ")");
    }
  }
  return l;
}

std::vector<std::pair<std::string, sim::LightChange>> ParseLightList(const std::string& spec,
                                                                     const sim::World* world) {
  std::vector<std::string> items;
  if (spec == "sweep") {
    items = {"gain=0.7",
             "gain=0.8",
             "gain=1.2",
             "gain=1.3",
             "gamma=0.8",
             "gamma=1.25",
             "warm",
             "cool",
             "gain=0.7,gamma=1.25,cast=1.1:1:0.9",
             "gain=1.3,gamma=0.8,cast=0.9:1:1.1"};
  } else {
    std::stringstream ss(spec);
    for (std::string item; std::getline(ss, item, ';');) {
      if (!item.empty()) items.push_back(item);
    }
  }
  if (items.empty()) throw std::invalid_argument("--light needs at least one light change");
  std::vector<std::pair<std::string, sim::LightChange>> out;
  for (const auto& item : items) out.emplace_back(item, ParseLightChange(item, world));
  return out;
}

// A text format string literal.
std::string Quoted(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

// The position estimate from all the learn points together, through the daemon's engine: a world
// file holding the set's captures (written to `dir`), every learn point learned as a spot, then
// every capture point queried at headings 90 degrees apart (quick: 0 only).
json RunPanosetPositions(const ExperimentConfig& config, const sim::World& world,
                         const std::string& dir, const ProgressFn& progress) {
  std::filesystem::create_directories(dir);
  const std::string world_path = (std::filesystem::path(dir) / "positions.textproto").string();
  {
    std::ofstream f(world_path);
    f << "name: " << Quoted(world.name) << "\npanorama {\n";
    for (const auto& c : world.captures) {
      f << "  capture { image: " << Quoted(std::filesystem::absolute(c.image_path).string())
        << " x_m: " << c.x_m << " y_m: " << c.y_m << " yaw_deg: " << c.yaw_rad / kDeg << " }\n";
    }
    f << "}\n";
    if (!f) throw std::runtime_error("cannot write " + world_path);
  }
  EnginePositionSetup setup;
  setup.options = config.engine;
  setup.options.calibration.illumination = config.runner.illumination.mode;
  setup.world = world_path;
  setup.seed = config.seed;
  for (const int li : config.learn_at) {
    setup.spots.emplace_back(world.captures[li].x_m, world.captures[li].y_m);
  }
  const double step = config.quick ? 360.0 : 90.0;
  std::vector<int> capture_of;
  for (size_t ci = 0; ci < world.captures.size(); ++ci) {
    for (double yaw = 0; yaw < 360.0 - 1e-9; yaw += step) {
      setup.queries.push_back({world.captures[ci].x_m, world.captures[ci].y_m, yaw * kDeg});
      capture_of.push_back(static_cast<int>(ci));
    }
  }
  setup.localize_s = config.quick ? 10.0 : 20.0;
  json samples = json::array();
  RunPositionsWithEngine(setup, progress, &samples);
  std::vector<double> errors;
  int valid = 0, covered = 0, within = 0;
  for (size_t q = 0; q < samples.size(); ++q) {
    json& j = samples[q];
    const int ci = capture_of[q];
    j["capture"] = ci;
    j["image"] = std::filesystem::path(world.captures[ci].image_path).filename().string();
    double nearest = 1e300;
    for (const auto& spot : setup.spots) {
      nearest = std::min(nearest, std::hypot(spot.x() - world.captures[ci].x_m,
                                             spot.y() - world.captures[ci].y_m));
    }
    j["nearest_spot_m"] = nearest;
    if (!j["valid"].get<bool>()) continue;
    ++valid;
    const double e = j["position_error_m"];
    errors.push_back(e);
    if (e <= 3.0 * j["position_std_m"].get<double>()) ++covered;
    if (e <= 0.3) ++within;
  }
  json summary;
  summary["queries"] = samples.size();
  summary["valid"] = valid;
  summary["localize_s"] = setup.localize_s;
  if (!errors.empty()) {
    std::sort(errors.begin(), errors.end());
    summary["median_position_error_m"] = Median(errors);
    summary["max_position_error_m"] = errors.back();
    summary["within_0.3_m"] = within;
    summary["coverage_3_sigma"] = static_cast<double>(covered) / valid;
  }
  json out;
  out["learned_at"] = config.learn_at;
  out["samples"] = samples;
  out["summary"] = summary;
  return out;
}

json RunPanoset(const ExperimentConfig& config, const ProgressFn& progress) {
  CheckMethods(config.methods);
  if (!config.manifest.empty() && !config.world.empty()) {
    throw std::invalid_argument(
        "--world and --manifest both given: panoset uses either a manifest of photos or a room "
        "world rendered into a synthetic set");
  }
  if (!config.manifest.empty() && config.capture_offsets != ExperimentConfig{}.capture_offsets) {
    throw std::invalid_argument(
        "--capture-points and --manifest both given: capture points place a synthetic set "
        "rendered from a room world");
  }
  if (config.capture_offsets.empty()) throw std::invalid_argument("no capture points");
  if (!(config.yaw_step_deg >= 0.1 && config.yaw_step_deg <= 360.0)) {
    throw std::invalid_argument("--yaw-step must be in [0.1, 360] degrees");
  }
  std::string manifest = config.manifest;
  std::string source = "manifest";
  // The manifest and every image are checked before any work.
  std::shared_ptr<const sim::World> world;
  if (!manifest.empty()) world = LoadPanoramaManifest(manifest, config.vertical_fov_deg);
  if (config.learn_at.empty()) throw std::invalid_argument("--learn-at needs a capture index");
  if (config.learn_at.size() > 1 && config.vertical_fov_deg != 0.0) {
    throw std::invalid_argument(
        "several --learn-at points score the position estimate, which needs full-sphere (2:1) "
        "panoramas: --vertical-fov is not supported with it");
  }
  for (size_t i = 0; i < config.learn_at.size(); ++i) {
    for (size_t k = 0; k < i; ++k) {
      if (config.learn_at[i] == config.learn_at[k]) {
        throw std::invalid_argument("--learn-at names capture " +
                                    std::to_string(config.learn_at[i]) + " twice");
      }
    }
  }
  if (!manifest.empty()) {
    for (const int li : config.learn_at) {
      if (li < 0 || li >= static_cast<int>(world->captures.size())) {
        throw std::invalid_argument("--learn-at " + std::to_string(li) + ": " + manifest +
                                    " has captures 0.." +
                                    std::to_string(world->captures.size() - 1));
      }
    }
  }
  std::vector<QueryPhoto> photos;
  if (!config.queries.empty()) {
    if (config.manifest.empty()) {
      throw std::invalid_argument(
          "--queries needs --manifest: the photos' positions are in the frame of a panorama "
          "set");
    }
    photos = LoadQueryManifest(config.queries, config.runner.robot.intrinsics.FocalPx());
  }
  std::vector<std::pair<std::string, sim::LightChange>> lights = {{"as learned", {}}};
  if (!config.light_spec.empty()) {
    std::shared_ptr<const sim::World> named = world;
    if (!named) named = LoadRoom(config.world);
    for (auto& l : ParseLightList(config.light_spec, named.get())) lights.push_back(l);
  }
  if (manifest.empty()) {
    manifest = RenderSyntheticSet(config, progress, &source);
    world = LoadPanoramaManifest(manifest, 0.0);
    for (const int li : config.learn_at) {
      if (li < 0 || li >= static_cast<int>(world->captures.size())) {
        throw std::invalid_argument("--learn-at " + std::to_string(li) +
                                    ": the synthetic set has captures 0.." +
                                    std::to_string(world->captures.size() - 1));
      }
    }
  }
  json out;
  out["experiment"] = "panoset";
  out["world"] = world->name;
  out["seed"] = config.seed;
  out["methods"] = config.methods;
  out["axial_window_frames"] = config.axial_window_frames;
  out["schema_version"] = 2;
  out["config"] = {{"manifest", manifest},
                   {"source", source},
                   {"learned_at", config.learn_at},
                   {"yaw_step_deg", config.quick ? 90.0 : config.yaw_step_deg},
                   {"illumination", core::IlluminationModeName(config.runner.illumination.mode)}};
  json captures = json::array();
  for (const auto& c : world->captures) {
    captures.push_back({{"image", std::filesystem::path(c.image_path).filename().string()},
                        {"x_m", c.x_m},
                        {"y_m", c.y_m},
                        {"yaw_deg", c.yaw_rad / kDeg}});
  }
  out["captures"] = captures;
  if (!photos.empty()) {
    out["config"]["queries"] = config.queries;
    json qs = json::array();
    for (const QueryPhoto& q : photos) {
      qs.push_back({{"image", q.name},
                    {"line", q.line},
                    {"width", q.source_width},
                    {"height", q.source_height},
                    {"fx", q.fx},
                    {"fy", q.fy},
                    {"cx", q.cx},
                    {"cy", q.cy},
                    {"yaw_deg", q.yaw_deg},
                    {"pitch_deg", q.pitch_deg},
                    {"x_m", q.x_m},
                    {"y_m", q.y_m},
                    {"resampled_width", q.intrinsics.width},
                    {"resampled_height", q.intrinsics.height},
                    {"resampled_horizontal_fov_deg", q.intrinsics.horizontal_fov_deg}});
    }
    out["query_photos"] = qs;
  }
  out["samples"] = json::array();
  const double yaw_step = config.quick ? 90.0 : config.yaw_step_deg;
  for (const int li : config.learn_at) {
    const auto& learn = world->captures[li];
    HeadingSession session(world, config, {learn.x_m, learn.y_m, 0.0}, progress);
    for (const auto& [light_name, light] : lights) {
      session.robot().SetLightChange(light);
      for (size_t ci = 0; ci < world->captures.size(); ++ci) {
        const auto& cap = world->captures[ci];
        for (double yaw = 0; yaw < 360.0 - 1e-9; yaw += yaw_step) {
          const sim::Pose2 pose{cap.x_m, cap.y_m, core::WrapRad(yaw * kDeg)};
          for (json& j : session.Query(pose)) {
            if (j.contains("sigma_deg") && j.contains("frame_spread_sigma_deg")) {
              j["bearing_sigma_deg"] = std::hypot(j["sigma_deg"].get<double>(),
                                                  j["frame_spread_sigma_deg"].get<double>());
            }
            j["query"] = "rendered";
            j["learn_at"] = li;
            j["capture"] = ci;
            j["image"] = captures[ci]["image"];
            j["x_m"] = cap.x_m;
            j["y_m"] = cap.y_m;
            j["yaw_deg"] = yaw;
            j["distance_m"] = std::hypot(cap.x_m - learn.x_m, cap.y_m - learn.y_m);
            j["light"] = light_name;
            out["samples"].push_back(std::move(j));
          }
        }
        if (progress) {
          progress("learned at " + std::to_string(li) + ", light " + light_name + ": capture " +
                   std::to_string(ci + 1) + "/" + std::to_string(world->captures.size()));
        }
      }
    }
    session.robot().SetLightChange({});
    for (const QueryPhoto& q : photos) {
      for (json& j :
           session.QueryPhoto(q.image, q.intrinsics, q.pitch_deg * kDeg, q.yaw_deg * kDeg)) {
        if (j.contains("sigma_deg") && j.contains("frame_spread_sigma_deg")) {
          j["bearing_sigma_deg"] =
              std::hypot(j["sigma_deg"].get<double>(), j["frame_spread_sigma_deg"].get<double>());
        }
        j["query"] = "photo";
        j["learn_at"] = li;
        j["image"] = q.name;
        j["query_line"] = q.line;
        j["x_m"] = q.x_m;
        j["y_m"] = q.y_m;
        j["yaw_deg"] = q.yaw_deg;
        j["pitch_deg"] = q.pitch_deg;
        j["distance_m"] = std::hypot(q.x_m - learn.x_m, q.y_m - learn.y_m);
        j["light"] = "as photographed";
        out["samples"].push_back(std::move(j));
      }
    }
    if (progress && !photos.empty()) {
      progress("learned at " + std::to_string(li) + ": " + std::to_string(photos.size()) +
               " query photos");
    }
  }
  if (config.learn_at.size() > 1) {
    out["positions"] = RunPanosetPositions(
        config, *world, (std::filesystem::path(config.out_dir) / "panoset").string(), progress);
  }
  // Summaries: per method overall (every sample), and split by learn point, capture, distance
  // band and light.
  for (const auto& m : config.methods) {
    std::vector<const json*> all;
    std::map<std::string, std::vector<const json*>> by_capture, by_band, by_light, by_query;
    for (const json& s : out["samples"]) {
      if (s["method"] != m) continue;
      all.push_back(&s);
      const std::string lp = "learned at " + std::to_string(s["learn_at"].get<int>());
      if (s["query"] == "photo") {
        by_capture[lp + ", photo " + s["image"].get<std::string>()].push_back(&s);
      } else {
        by_capture[lp + ", capture " + std::to_string(s["capture"].get<int>()) + " (" +
                   s["image"].get<std::string>() + ")"]
            .push_back(&s);
      }
      by_query[s["query"].get<std::string>()].push_back(&s);
      const double d = s["distance_m"];
      for (const Band& b : kBands) {
        if (d > b.lo && d <= b.hi) by_band[b.name].push_back(&s);
      }
      by_light[s["light"].get<std::string>()].push_back(&s);
    }
    json sm = Summarise(all);
    for (const auto& [k, v] : by_capture) sm["by_capture"][k] = Summarise(v);
    for (const Band& b : kBands) {
      if (by_band.count(b.name)) sm["by_distance"][b.name] = Summarise(by_band[b.name]);
    }
    if (!photos.empty()) {
      for (const auto& [k, v] : by_query) sm["by_query"][k] = Summarise(v);
    }
    if (lights.size() > 1) {
      for (const auto& [name, l] : lights) {
        if (by_light.count(name)) sm["by_light"][name] = Summarise(by_light[name]);
      }
    }
    out["summary"][m] = sm;
  }
  return out;
}

}  // namespace panoloc::eval
