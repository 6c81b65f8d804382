#include "sim/renderer.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <numbers>

#include "sim/internal/random.h"

namespace panoloc::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr float kInf = std::numeric_limits<float>::infinity();

// atan2 with a maximum error of about 1e-5 radians.
template <typename T>
inline T FastAtan2(T y, T x) {
  const T ax = std::abs(x), ay = std::abs(y);
  const T mx = std::max(ax, ay), mn = std::min(ax, ay);
  if (mx == T(0)) return T(0);
  const T a = mn / mx;
  const T s = a * a;
  T r = ((T(-0.0464964749) * s + T(0.15931422)) * s - T(0.327622764)) * s * a + a;
  if (ay > ax) r = T(0.5 * kPi) - r;
  if (x < 0) r = T(kPi) - r;
  if (y < 0) r = -r;
  return r;
}

inline double Cross(double ax, double ay, double bx, double by) { return ax * by - ay * bx; }

// floor(log2(r)) for r >= 1, from the float's exponent.
inline int FloorLog2(float r) {
  return static_cast<int>((std::bit_cast<uint32_t>(r) >> 23) & 0xff) - 127;
}

// A standard normal table: 4096 values at evenly spaced quantiles, shuffled-free and exact in
// mean and spread; indexed by 12 random bits.
const std::vector<float>& NormalTable() {
  static const std::vector<float> table = [] {
    std::vector<float> t(4096);
    internal::Rng rng(0x6e6f697365ULL);
    double sum = 0, sum2 = 0;
    for (auto& v : t) {
      v = static_cast<float>(rng.Normal());
      sum += v;
    }
    const double mean = sum / t.size();
    for (auto& v : t) {
      v = static_cast<float>(v - mean);
      sum2 += static_cast<double>(v) * v;
    }
    const double scale = 1.0 / std::sqrt(sum2 / t.size());
    for (auto& v : t) v = static_cast<float>(v * scale);
    return t;
  }();
  return table;
}

// Rounds to the nearest byte, clamped to [0, 255].
inline uint8_t ToByte(float v) {
  v = v < 0.0f ? 0.0f : (v > 255.0f ? 255.0f : v);
  return static_cast<uint8_t>(static_cast<int>(v + 0.5f));
}

// Box-filters a panorama by an integer factor.
RgbImage Downsample(const RgbImage& src, int k) {
  RgbImage dst(std::max(1, src.width / k), std::max(1, src.height / k));
  for (int y = 0; y < dst.height; ++y) {
    for (int x = 0; x < dst.width; ++x) {
      int acc[3] = {0, 0, 0};
      for (int dy = 0; dy < k; ++dy) {
        for (int dx = 0; dx < k; ++dx) {
          const uint8_t* p =
              src.Pixel(std::min(x * k + dx, src.width - 1), std::min(y * k + dy, src.height - 1));
          for (int c = 0; c < 3; ++c) acc[c] += p[c];
        }
      }
      uint8_t* o = dst.Pixel(x, y);
      for (int c = 0; c < 3; ++c) o[c] = static_cast<uint8_t>((acc[c] + k * k / 2) / (k * k));
    }
  }
  return dst;
}

}  // namespace

struct Renderer::Scratch {
  std::vector<float> rgb;  // width * height * 3, linear with exposure

  // Per frame, in the local frame (camera at the origin, rotated by -ref_yaw).
  struct Entry {
    float s;  // horizontal distance along the bin's central ray
    int face;
  };
  struct Interval {
    float s_in, s_out;
    int solid;
  };
  struct Raw {
    int bin;
    Entry e;
  };
  std::vector<Raw> raw;
  std::vector<int> bin_start;  // entries of bin i: [bin_start[i], bin_start[i + 1])
  std::vector<Entry> entries;
  std::vector<int> iv_start;
  std::vector<Interval> intervals;
  std::vector<double> bin_cos, bin_sin;
  std::vector<Eigen::Vector2d> a_local, b_local;
  std::vector<char> solid_has_caps, camera_inside;
};

Renderer::Renderer(std::shared_ptr<const World> world, const core::CameraIntrinsics& intrinsics)
    : world_(std::move(world)),
      intrinsics_(intrinsics),
      focal_(0.5 * intrinsics.width / std::tan(0.5 * intrinsics.horizontal_fov_deg * kPi / 180)),
      scratch_(std::make_unique<Scratch>()) {
  // Panoramas finer than the camera alias; prefilter them to about 1.5 texels per pixel.
  const double wanted = 2 * kPi * focal_ * 1.5;
  for (const auto& c : world_->captures) {
    const int k = static_cast<int>(std::floor(c.image->width / wanted));
    panoramas_.push_back(k >= 2 ? Downsample(*c.image, k) : *c.image);
  }
}

Renderer::~Renderer() = default;

void Renderer::Shade(const CameraPose& pose, const RenderSettings& settings) {
  scratch_->rgb.assign(static_cast<size_t>(intrinsics_.width) * intrinsics_.height * 3, 0.0f);
  if (world_->kind == World::Kind::kPanorama) {
    ShadePanorama(pose, settings);
  } else {
    ShadeRoom(pose, settings);
  }
}

void Renderer::ShadePanorama(const CameraPose& pose, const RenderSettings& settings) {
  if (world_->captures.empty()) return;
  const int W = intrinsics_.width, H = intrinsics_.height;
  const double cx = intrinsics_.Cx(), cy = intrinsics_.Cy();
  const Eigen::Vector2d here = pose.position.head<2>();
  size_t index = 0;
  double best = 1e300;
  for (size_t i = 0; i < world_->captures.size(); ++i) {
    const auto& c = world_->captures[i];
    const double d = (Eigen::Vector2d(c.x_m, c.y_m) - here).squaredNorm();
    if (d < best) {
      best = d;
      index = i;
    }
  }
  const PanoramaCapture& cap = world_->captures[index];
  const RgbImage& img = panoramas_[index];
  const double pw = img.width, ph = img.height;
  const double px_per_rad = pw / (2 * kPi);
  const float gain = static_cast<float>(settings.exposure);
  float* out = scratch_->rgb.data();
  for (int y = 0; y < H; ++y) {
    const double row_yaw = settings.shutter_yaw_per_row * (y + 0.5 - cy);
    const Eigen::Matrix3d M = RotZ(row_yaw) * pose.world_from_camera;
    const Eigen::Vector3d step = M.col(0);
    Eigen::Vector3d d = M.col(0) * (0.5 - cx) + M.col(1) * (y + 0.5 - cy) + M.col(2) * focal_;
    for (int x = 0; x < W; ++x, d += step, out += 3) {
      const double h = std::sqrt(d.x() * d.x() + d.y() * d.y());
      const double az = FastAtan2(d.y(), d.x()) - cap.yaw_rad;
      const double el = FastAtan2(d.z(), h);
      double col = 0.5 * pw - az * px_per_rad - 0.5;
      col -= pw * std::floor(col / pw);
      const double row = std::clamp(0.5 * ph - el * px_per_rad - 0.5, 0.0, ph - 1.0);
      const int c0 = std::min(static_cast<int>(col), img.width - 1);
      const int c1 = c0 + 1 == img.width ? 0 : c0 + 1;
      const int r0 = static_cast<int>(row);
      const int r1 = std::min(r0 + 1, img.height - 1);
      const float tx = static_cast<float>(col - c0), ty = static_cast<float>(row - r0);
      const uint8_t* p00 = img.Pixel(c0, r0);
      const uint8_t* p01 = img.Pixel(c1, r0);
      const uint8_t* p10 = img.Pixel(c0, r1);
      const uint8_t* p11 = img.Pixel(c1, r1);
      for (int k = 0; k < 3; ++k) {
        const float top = p00[k] + (p01[k] - p00[k]) * tx;
        const float bottom = p10[k] + (p11[k] - p10[k]) * tx;
        out[k] = (top + (bottom - top) * ty) * gain;
      }
    }
  }
}

void Renderer::ShadeRoom(const CameraPose& pose, const RenderSettings& settings) {
  const World& world = *world_;
  Scratch& sc = *scratch_;
  const int W = intrinsics_.width, H = intrinsics_.height;
  const double cx = intrinsics_.Cx(), cy = intrinsics_.Cy();
  const double f = focal_;
  const Eigen::Vector3d cam = pose.position;
  const double cz = cam.z();

  // Reference yaw: the optical axis (or, looking straight up or down, the image's up).
  const Eigen::Matrix3d& R = pose.world_from_camera;
  Eigen::Vector2d axis = R.col(2).head<2>();
  if (axis.norm() < 1e-6) axis = -R.col(1).head<2>();
  const double ref = std::atan2(axis.y(), axis.x());
  const double cr = std::cos(ref), sr = std::sin(ref);
  auto to_local = [&](const Eigen::Vector2d& p) {
    const double dx = p.x() - cam.x(), dy = p.y() - cam.y();
    return Eigen::Vector2d(cr * dx + sr * dy, -sr * dx + cr * dy);
  };
  // Per-row rotation from camera to the local frame.
  auto row_matrix = [&](double y) -> Eigen::Matrix3d {
    return RotZ(settings.shutter_yaw_per_row * (y + 0.5 - cy) - ref) * R;
  };

  // The azimuth range of the image, from its border (or everything, when the zenith or nadir
  // is in view).
  double amin = kPi, amax = -kPi;
  bool full = false;
  {
    const Eigen::Matrix3d Mc = row_matrix(cy - 0.5);
    for (double sign : {1.0, -1.0}) {
      const Eigen::Vector3d v = Mc.transpose() * Eigen::Vector3d(0, 0, sign);
      if (v.z() > 1e-9) {
        const double u = cx + f * v.x() / v.z(), w = cy + f * v.y() / v.z();
        if (u > -2 && u < W + 2 && w > -2 && w < H + 2) full = true;
      }
    }
    auto visit = [&](double x, double y) {
      const Eigen::Matrix3d M = row_matrix(y);
      const Eigen::Vector3d d = M * Eigen::Vector3d(x + 0.5 - cx, y + 0.5 - cy, f);
      const double a = std::atan2(d.y(), d.x());
      amin = std::min(amin, a);
      amax = std::max(amax, a);
    };
    for (int x = 0; x <= W; x += 4) {
      visit(std::min(x, W - 1), 0);
      visit(std::min(x, W - 1), H - 1);
    }
    for (int y = 0; y <= H; y += 4) {
      visit(0, std::min(y, H - 1));
      visit(W - 1, std::min(y, H - 1));
    }
    if (amax - amin > 1.5 * kPi) full = true;
  }
  const double margin = 2.0 / f;
  amin = full ? -kPi : std::max(-kPi, amin - margin);
  amax = full ? kPi : std::min(kPi, amax + margin);
  const int nbins = std::clamp(static_cast<int>(std::ceil((amax - amin) / (0.25 / f))), 16, 16384);
  const double bin_w = (amax - amin) / nbins;
  const double inv_bin_w = 1.0 / bin_w;
  sc.bin_cos.resize(nbins);
  sc.bin_sin.resize(nbins);
  for (int i = 0; i < nbins; ++i) {
    const double a = amin + (i + 0.5) * bin_w;
    sc.bin_cos[i] = std::cos(a);
    sc.bin_sin[i] = std::sin(a);
  }

  // Faces into bins.
  const int nfaces = static_cast<int>(world.faces.size());
  sc.a_local.resize(nfaces);
  sc.b_local.resize(nfaces);
  sc.raw.clear();
  for (int fi = 0; fi < nfaces; ++fi) {
    const Face& face = world.faces[fi];
    const Eigen::Vector2d a = to_local(face.a), b = to_local(face.b);
    sc.a_local[fi] = a;
    sc.b_local[fi] = b;
    const Eigen::Vector2d e = b - a;
    if (std::abs(Cross(a.x(), a.y(), e.x(), e.y())) < 1e-12) continue;  // seen edge-on
    const double aa = std::atan2(a.y(), a.x());
    double d = std::atan2(b.y(), b.x()) - aa;
    if (d > kPi) d -= 2 * kPi;
    if (d < -kPi) d += 2 * kPi;
    const double lo = std::min(aa, aa + d), hi = std::max(aa, aa + d);
    for (double shift : {0.0, 2 * kPi, -2 * kPi}) {
      const double l = std::max(lo + shift, amin), h = std::min(hi + shift, amax);
      if (l > h) continue;
      const int i0 = std::clamp(static_cast<int>(std::floor((l - amin) * inv_bin_w)), 0, nbins - 1);
      const int i1 = std::clamp(static_cast<int>(std::floor((h - amin) * inv_bin_w)), 0, nbins - 1);
      for (int i = i0; i <= i1; ++i) {
        const double dx = sc.bin_cos[i], dy = sc.bin_sin[i];
        const double denom = Cross(dx, dy, e.x(), e.y());
        if (std::abs(denom) < 1e-12) continue;
        const double s = Cross(a.x(), a.y(), e.x(), e.y()) / denom;
        const double t = Cross(a.x(), a.y(), dx, dy) / denom;
        if (s <= 1e-6 || t < -1e-6 || t > 1 + 1e-6) continue;
        sc.raw.push_back({i, {static_cast<float>(s), fi}});
      }
    }
  }
  // Counting sort by bin, then by distance within each bin; cut each list after its first wall
  // (walls span the full height, nothing behind one is visible).
  sc.bin_start.assign(nbins + 1, 0);
  for (const auto& r : sc.raw) ++sc.bin_start[r.bin + 1];
  for (int i = 0; i < nbins; ++i) sc.bin_start[i + 1] += sc.bin_start[i];
  sc.entries.resize(sc.raw.size());
  {
    std::vector<int> fill(sc.bin_start.begin(), sc.bin_start.end() - 1);
    for (const auto& r : sc.raw) sc.entries[fill[r.bin]++] = r.e;
  }
  const int nsolids = static_cast<int>(world.solids.size());
  sc.solid_has_caps.assign(nsolids, 0);
  sc.camera_inside.assign(nsolids, 0);
  std::vector<int> inside_at_start;
  for (int si = 0; si < nsolids; ++si) {
    const Solid& s = world.solids[si];
    sc.solid_has_caps[si] = s.top_texture >= 0 || s.bottom_texture >= 0;
    if (sc.solid_has_caps[si] && s.Contains(cam.head<2>())) {
      sc.camera_inside[si] = 1;
      inside_at_start.push_back(si);
    }
  }
  sc.iv_start.assign(nbins + 1, 0);
  sc.intervals.clear();
  std::vector<int> compact_start(nbins + 1, 0);
  int write = 0;
  struct Open {
    int solid;
    float s_in;
  };
  std::vector<Open> open;
  for (int i = 0; i < nbins; ++i) {
    auto begin = sc.entries.begin() + sc.bin_start[i],
         end = sc.entries.begin() + sc.bin_start[i + 1];
    std::sort(begin, end, [](const Scratch::Entry& x, const Scratch::Entry& y) {
      return x.s < y.s || (x.s == y.s && x.face < y.face);
    });
    compact_start[i] = write;
    open.clear();
    for (int si : inside_at_start) open.push_back({si, 0.0f});
    float s_end = kInf;
    for (auto it = begin; it != end; ++it) {
      sc.entries[write++] = *it;
      const Face& face = world.faces[it->face];
      if (face.solid < 0) {
        s_end = it->s;
        break;
      }
      if (!sc.solid_has_caps[face.solid]) continue;
      auto o = std::find_if(open.begin(), open.end(),
                            [&](const Open& x) { return x.solid == face.solid; });
      if (o == open.end()) {
        open.push_back({face.solid, it->s});
      } else {
        sc.intervals.push_back({o->s_in, it->s, face.solid});
        open.erase(o);
      }
    }
    for (const Open& o : open) sc.intervals.push_back({o.s_in, s_end, o.solid});
    sc.iv_start[i + 1] = static_cast<int>(sc.intervals.size());
  }
  compact_start[nbins] = write;
  sc.bin_start.swap(compact_start);

  // Per pixel, in float: all that matters here is well within its precision.
  const float gain = static_cast<float>(settings.exposure * world.light_level);
  const float H_wall = static_cast<float>(world.wall_height_m);
  const Texture& floor_tex = world.textures[world.floor_texture];
  const Texture& ceil_tex = world.textures[world.ceiling_texture];
  const float floor_shade = world.floor_shade, ceil_shade = world.ceiling_shade;
  const float inv_f = static_cast<float>(1.0 / f);
  const float fcz = static_cast<float>(cz);
  const float famin = static_cast<float>(amin), finv_bin_w = static_cast<float>(inv_bin_w);
  const float fcr = static_cast<float>(cr), fsr = static_cast<float>(sr);
  const float cam_x = static_cast<float>(cam.x()), cam_y = static_cast<float>(cam.y());
  const float floor_ox = static_cast<float>(world.floor_origin.x());
  const float floor_oy = static_cast<float>(world.floor_origin.y());
  const int* bin_start = sc.bin_start.data();
  const int* iv_start = sc.iv_start.data();
  const Scratch::Entry* entries = sc.entries.data();
  const Scratch::Interval* intervals = sc.intervals.data();
  const Face* faces = world.faces.data();
  const Solid* solids = world.solids.data();
  float* out = sc.rgb.data();
  for (int y = 0; y < H; ++y) {
    const Eigen::Matrix3d M = row_matrix(y);
    const Eigen::Vector3f step = M.col(0).cast<float>();
    const Eigen::Vector3f base =
        (M.col(0) * (0.5 - cx) + M.col(1) * (y + 0.5 - cy) + M.col(2) * f).cast<float>();
    for (int x = 0; x < W; ++x, out += 3) {
      const float fx = static_cast<float>(x);
      const float dx = base.x() + fx * step.x();
      const float dy = base.y() + fx * step.y();
      const float dz = base.z() + fx * step.z();
      const float h2 = dx * dx + dy * dy;
      const float len2 = h2 + dz * dz;
      const float h = std::sqrt(h2);
      const float inv_h = h > 1e-12f ? 1.0f / h : 1e12f;
      const float k = dz * inv_h;
      const float dx2 = h > 1e-12f ? dx * inv_h : 1.0f, dy2 = h > 1e-12f ? dy * inv_h : 0.0f;
      int bin = static_cast<int>((static_cast<float>(FastAtan2(dy, dx)) - famin) * finv_bin_w);
      bin = bin < 0 ? 0 : (bin >= nbins ? nbins - 1 : bin);

      enum { kNone, kFace, kTop, kBottom, kFloor, kCeiling } kind = kNone;
      float best = kInf;
      int which = -1;
      for (int j = bin_start[bin], e = bin_start[bin + 1]; j < e; ++j) {
        const Scratch::Entry& en = entries[j];
        const Face& face = faces[en.face];
        const float z = fcz + k * en.s;
        if (z >= face.z_min && z <= face.z_max) {
          best = en.s;
          which = en.face;
          kind = kFace;
          break;
        }
      }
      for (int j = iv_start[bin], e = iv_start[bin + 1]; j < e; ++j) {
        const Scratch::Interval& iv = intervals[j];
        if (iv.s_in >= best) continue;
        const Solid& s = solids[iv.solid];
        if (k < 0 && s.top_texture >= 0 && fcz > s.z_max) {
          const float t = (static_cast<float>(s.z_max) - fcz) / k;
          if (t >= iv.s_in && t <= iv.s_out && t < best) {
            best = t;
            which = iv.solid;
            kind = kTop;
          }
        } else if (k > 0 && s.bottom_texture >= 0 && fcz < s.z_min) {
          const float t = (static_cast<float>(s.z_min) - fcz) / k;
          if (t >= iv.s_in && t <= iv.s_out && t < best) {
            best = t;
            which = iv.solid;
            kind = kBottom;
          }
        }
      }
      if (k < 0) {
        const float t = -fcz / k;
        if (t < best) {
          best = t;
          kind = kFloor;
        }
      } else if (k > 0) {
        const float t = (H_wall - fcz) / k;
        if (t < best) {
          best = t;
          kind = kCeiling;
        }
      }
      if (kind == kNone) continue;  // black: outside everything

      // The pixel's footprint in metres at the hit, in texels of the level-0 texture; its
      // obliquity factor is capped at 4.
      const float len = std::sqrt(len2);
      const uint8_t* texel;
      float shade;
      if (kind == kFace) {
        const Face& face = faces[which];
        const Eigen::Vector2d& a = sc.a_local[which];
        const Eigen::Vector2d& b = sc.b_local[which];
        const float ax = static_cast<float>(a.x()), ay = static_cast<float>(a.y());
        const float ex = static_cast<float>(b.x() - a.x()), ey = static_cast<float>(b.y() - a.y());
        const float denom = dx2 * ey - dy2 * ex;
        float s = best, t = 0.5f;
        if (std::abs(denom) > 1e-9f) {
          const float inv = 1.0f / denom;
          s = (ax * ey - ay * ex) * inv;
          t = (ax * dy2 - ay * dx2) * inv;
        }
        t = t < 0 ? 0 : (t > 1 ? 1 : t);
        const float elen = std::sqrt(ex * ex + ey * ey);
        const float u = t * elen;
        const float v = fcz + k * s - static_cast<float>(face.z_min);
        // 1 / cos(incidence) = len * elen / (|denom| * h).
        const float num = len * elen, den = std::abs(denom) * h;
        const float oblique = num < 4.0f * den ? num / den : 4.0f;
        const Texture& tex = world.textures[face.texture];
        const float r = s * len * inv_h * inv_f * oblique * tex.inv_texel_size();
        texel = tex.Texel(u, v, r >= 2.0f ? FloorLog2(r) : 0);
        shade = face.shade;
      } else {
        const float lx = best * dx2, ly = best * dy2;
        const float px = cam_x + fcr * lx - fsr * ly, py = cam_y + fsr * lx + fcr * ly;
        const float adz = std::abs(dz);
        const float oblique = len < 4.0f * adz ? len / adz : 4.0f;
        const Texture* tex;
        float u, v;
        if (kind == kFloor || kind == kCeiling) {
          tex = kind == kFloor ? &floor_tex : &ceil_tex;
          u = px - floor_ox;
          v = py - floor_oy;
          shade = kind == kFloor ? floor_shade : ceil_shade;
        } else {
          const Solid& s = solids[which];
          tex = &world.textures[kind == kTop ? s.top_texture : s.bottom_texture];
          const float qx = px - static_cast<float>(s.cap_origin.x());
          const float qy = py - static_cast<float>(s.cap_origin.y());
          u = qx * static_cast<float>(s.cap_u.x()) + qy * static_cast<float>(s.cap_u.y());
          v = qx * static_cast<float>(s.cap_v.x()) + qy * static_cast<float>(s.cap_v.y());
          shade = kind == kTop ? s.top_shade : s.bottom_shade;
        }
        const float r = best * len * inv_h * inv_f * oblique * tex->inv_texel_size();
        texel = tex->Texel(u, v, r >= 2.0f ? FloorLog2(r) : 0);
      }
      const float g = gain * shade;
      out[0] = texel[0] * g;
      out[1] = texel[1] * g;
      out[2] = texel[2] * g;
    }
  }
}

std::string LightChange::Validate() const {
  auto bad = [](double v) { return !(v > 0 && std::isfinite(v)); };
  if (bad(gain)) return "light gain must be a positive number, got " + std::to_string(gain);
  if (bad(gamma)) return "light gamma must be a positive number, got " + std::to_string(gamma);
  for (int c = 0; c < 3; ++c) {
    if (bad(channel_gain[c])) {
      return "light channel gain " + std::to_string(c) + " must be a positive number, got " +
             std::to_string(channel_gain[c]);
    }
  }
  return "";
}

void Renderer::ApplyLight(const LightChange& light) {
  if (light.IsIdentity()) return;
  float* v = scratch_->rgb.data();
  const size_t n = scratch_->rgb.size();
  for (size_t i = 0; i < n; ++i) {
    const double x = std::max(0.0f, v[i]) * light.gain * light.channel_gain[i % 3] / 255.0;
    v[i] = static_cast<float>(255.0 * std::pow(x, light.gamma));
  }
}

void Renderer::Render(const CameraPose& pose, const RenderSettings& settings,
                      core::YCbCrImage* out) {
  Shade(pose, settings);
  ApplyLight(settings.light);
  const int W = intrinsics_.width, H = intrinsics_.height;
  if (out->width != W || out->height != H || !out->IsConsistent()) {
    *out = core::YCbCrImage(W, H);
  }
  const std::vector<float>& table = NormalTable();
  const float sigma = static_cast<float>(std::max(0.0, settings.noise_std));
  internal::Rng rng(internal::HashCombine(settings.noise_seed, 0x5e750));
  const float* in = scratch_->rgb.data();
  uint8_t* o = out->data.data();
  const size_t n = static_cast<size_t>(W) * H;
  for (size_t i = 0; i < n; ++i, in += 3, o += 3) {
    const float r = std::clamp(in[0], 0.0f, 255.0f);
    const float g = std::clamp(in[1], 0.0f, 255.0f);
    const float b = std::clamp(in[2], 0.0f, 255.0f);
    float yy = 0.299f * r + 0.587f * g + 0.114f * b;
    float cb = 128.0f - 0.168736f * r - 0.331264f * g + 0.5f * b;
    float cr = 128.0f + 0.5f * r - 0.418688f * g - 0.081312f * b;
    if (sigma > 0) {
      const uint64_t bits = rng.Next();
      yy += sigma * table[bits & 4095];
      cb += sigma * table[(bits >> 12) & 4095];
      cr += sigma * table[(bits >> 24) & 4095];
    }
    o[0] = ToByte(yy);
    o[1] = ToByte(cb);
    o[2] = ToByte(cr);
  }
}

void Renderer::RenderRgb(const CameraPose& pose, const RenderSettings& settings, RgbImage* out) {
  Shade(pose, settings);
  ApplyLight(settings.light);
  *out = RgbImage(intrinsics_.width, intrinsics_.height);
  for (size_t i = 0; i < out->data.size(); ++i) out->data[i] = ToByte(scratch_->rgb[i]);
}

}  // namespace panoloc::sim
