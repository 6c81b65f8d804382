#include "sim/internal/surface_raster.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <vector>

#include "sim/internal/random.h"

namespace panoloc::sim::internal {
namespace {

using Rgb = std::array<float, 3>;

Rgb Hex(uint32_t v) {
  return {static_cast<float>((v >> 16) & 0xff), static_cast<float>((v >> 8) & 0xff),
          static_cast<float>(v & 0xff)};
}

Rgb Col(const proto::SurfaceColor& c) {
  Rgb out;
  ColorOf(c, out.data());
  return out;
}

// The colour field if set, otherwise the default.
template <typename Msg>
Rgb ColOr(bool has, const Msg& c, Rgb def) {
  return has ? Col(c) : def;
}

std::vector<Rgb> Palette(const google::protobuf::RepeatedPtrField<proto::SurfaceColor>& colors,
                         std::initializer_list<uint32_t> def) {
  std::vector<Rgb> out;
  for (const auto& c : colors) out.push_back(Col(c));
  if (out.empty()) {
    for (uint32_t v : def) out.push_back(Hex(v));
  }
  return out;
}

double Or(double v, double def) { return v > 0.0 ? v : def; }

double PosMod(double a, double m) {
  double r = std::fmod(a, m);
  return r < 0 ? r + m : r;
}

Rgb Scale(Rgb c, double f) {
  return {static_cast<float>(c[0] * f), static_cast<float>(c[1] * f), static_cast<float>(c[2] * f)};
}

// A uniform random value with zero mean and unit variance from a texel's integer position.
double Grain(double u, double v, double texel, uint64_t seed) {
  const auto i = static_cast<int64_t>(std::floor(u / texel));
  const auto j = static_cast<int64_t>(std::floor(v / texel));
  return (LatticeValue(i, j, seed) * 2.0 - 1.0) * 1.7320508;
}

void AddGrain(Rgb& c, double amount, double u, double v, double texel, uint64_t seed) {
  if (amount <= 0) return;
  const float g = static_cast<float>(amount * Grain(u, v, texel, seed));
  for (float& x : c) x += g;
}

class Pattern {
 public:
  virtual ~Pattern() = default;
  virtual Rgb Eval(double u, double v) const = 0;
};

class PaintPattern : public Pattern {
 public:
  PaintPattern(const proto::PaintTexture& p, double texel, uint64_t seed)
      : color_(ColOr(p.has_color(), p.color(), Hex(0x9a9a9a))),
        noise_(p.noise()),
        blotch_(p.blotch()),
        blotch_size_(Or(p.blotch_size_m(), 0.3)),
        texel_(texel),
        seed_(seed) {}
  Rgb Eval(double u, double v) const override {
    Rgb c = color_;
    if (blotch_ > 0) {
      const double n = ValueNoise(u / blotch_size_, v / blotch_size_, seed_ ^ 0xb10c) * 2.0 - 1.0;
      for (float& x : c) x += static_cast<float>(blotch_ * n);
    }
    AddGrain(c, noise_, u, v, texel_, seed_);
    return c;
  }

 private:
  Rgb color_;
  double noise_, blotch_, blotch_size_, texel_;
  uint64_t seed_;
};

class StripesPattern : public Pattern {
 public:
  StripesPattern(const proto::StripesTexture& s, double extent_m, double texel, uint64_t seed)
      : colors_(Palette(s.colors(), {0xe8e0d0, 0xb04a3a})),
        horizontal_(s.horizontal()),
        noise_(s.noise()),
        texel_(texel),
        seed_(seed) {
    const double width = Or(s.width_m(), 0.1);
    width_ = width;
    const double jitter = std::clamp(s.width_jitter(), 0.0, 1.0);
    Rng rng(seed);
    double x = 0.0;
    // Generous upper bound on the extent: floors may start at negative coordinates.
    while (x < extent_m + width && bounds_.size() < 200000) {
      x += width * (1.0 + jitter * (2.0 * rng.Uniform() - 1.0));
      bounds_.push_back(x);
    }
  }
  Rgb Eval(double u, double v) const override {
    const double t = horizontal_ ? v : u;
    size_t idx;
    if (t < 0 || bounds_.empty() || t >= bounds_.back()) {
      const auto n = static_cast<int64_t>(colors_.size());
      idx = static_cast<size_t>((static_cast<int64_t>(std::floor(t / width_)) % n + n) % n);
    } else {
      idx = static_cast<size_t>(std::upper_bound(bounds_.begin(), bounds_.end(), t) -
                                bounds_.begin());
    }
    Rgb c = colors_[idx % colors_.size()];
    AddGrain(c, noise_, u, v, texel_, seed_);
    return c;
  }

 private:
  std::vector<Rgb> colors_;
  std::vector<double> bounds_;  // upper edges of the stripes
  double width_ = 0.1;
  bool horizontal_;
  double noise_, texel_;
  uint64_t seed_;
};

class PaintingPattern : public Pattern {
 public:
  PaintingPattern(const proto::PaintingTexture& p, double w, double h, double texel, uint64_t seed)
      : w_(w), h_(h), texel_(texel), seed_(seed) {
    palette_ = Palette(p.palette(), {0xd62828, 0xf77f00, 0xfcbf49, 0x2a9d8f, 0x264653, 0x6a4c93,
                                     0x1982c4, 0x8ac926, 0xff595e, 0x111111});
    background_ = ColOr(p.has_background(), p.background(), Hex(0xf1ede4));
    frame_color_ = ColOr(p.has_frame_color(), p.frame_color(), Hex(0x3b2a1e));
    frame_ = p.no_frame() ? 0.0 : Or(p.frame_width_m(), 0.03);
    style_ = p.style() == proto::PaintingTexture::STYLE_UNSPECIFIED
                 ? proto::PaintingTexture::RECTANGLES
                 : p.style();
    const int n = p.shapes() > 0 ? static_cast<int>(std::min<uint32_t>(p.shapes(), 400)) : 12;
    Rng rng(seed);
    auto pick = [&]() { return palette_[rng.Index(static_cast<int>(palette_.size()))]; };
    switch (style_) {
      case proto::PaintingTexture::DISCS:
        for (int i = 0; i < n; ++i) {
          const double r = rng.Uniform(0.08, 0.3) * std::min(w, h);
          shapes_.push_back({Shape::kDisc, rng.Uniform(0, w), rng.Uniform(0, h), r, 0, pick()});
        }
        break;
      case proto::PaintingTexture::LANDSCAPE: {
        sky_ = pick();
        for (int i = 0; i < 3; ++i) {
          Hill hill;
          hill.base = h * (0.15 + 0.2 * i) * rng.Uniform(0.8, 1.2);
          hill.amp = h * rng.Uniform(0.05, 0.15);
          hill.freq = rng.Uniform(1.0, 4.0) * 2 * std::numbers::pi / w;
          hill.phase = rng.Uniform(0, 6.28);
          hill.color = pick();
          hills_.push_back(hill);
        }
        std::reverse(hills_.begin(), hills_.end());  // nearest (lowest) hill last = on top
        shapes_.push_back({Shape::kDisc, rng.Uniform(0.2, 0.8) * w, rng.Uniform(0.7, 0.85) * h,
                           0.08 * std::min(w, h), 0, Hex(0xffd23f)});
        for (int i = 0; i < std::max(2, n / 4); ++i) {
          const double x = rng.Uniform(0.05, 0.95) * w;
          const double th = rng.Uniform(0.15, 0.3) * h;
          const double base = rng.Uniform(0.02, 0.15) * h;
          shapes_.push_back(
              {Shape::kRect, x - 0.01 * w, base, x + 0.01 * w, base + th, Hex(0x5a3a22)});
          shapes_.push_back({Shape::kDisc, x, base + th, 0.06 * std::min(w, h) * 1.5, 0, pick()});
        }
        break;
      }
      case proto::PaintingTexture::BANDS: {
        double y = 0.0;
        while (y < h) {
          const double bh = rng.Uniform(0.04, 0.2) * h;
          shapes_.push_back({Shape::kRect, 0, y, w, y + bh, pick()});
          y += bh;
        }
        for (int i = 0; i < n / 3; ++i) {
          const double x0 = rng.Uniform(0, w), y0 = rng.Uniform(0, h);
          shapes_.push_back({Shape::kRect, x0, y0, x0 + rng.Uniform(0.05, 0.3) * w,
                             y0 + rng.Uniform(0.03, 0.12) * h, pick()});
        }
        break;
      }
      default:
        for (int i = 0; i < n; ++i) {
          const double x0 = rng.Uniform(-0.1, 0.9) * w, y0 = rng.Uniform(-0.1, 0.9) * h;
          shapes_.push_back({Shape::kRect, x0, y0, x0 + rng.Uniform(0.1, 0.5) * w,
                             y0 + rng.Uniform(0.1, 0.5) * h, pick()});
        }
        break;
    }
  }

  Rgb Eval(double u, double v) const override {
    if (frame_ > 0 && (u < frame_ || v < frame_ || u > w_ - frame_ || v > h_ - frame_)) {
      return frame_color_;
    }
    for (auto it = shapes_.rbegin(); it != shapes_.rend(); ++it) {
      if (it->Contains(u, v)) return it->color;
    }
    if (style_ == proto::PaintingTexture::LANDSCAPE) {
      for (auto it = hills_.rbegin(); it != hills_.rend(); ++it) {
        if (v < it->base + it->amp * std::sin(it->freq * u + it->phase)) return it->color;
      }
      return Scale(sky_, 0.8 + 0.3 * v / h_);
    }
    Rgb c = background_;
    AddGrain(c, 3.0, u, v, texel_, seed_);
    return c;
  }

 private:
  struct Shape {
    enum Kind { kRect, kDisc } kind;
    double a, b, c, d;  // rect: x0, y0, x1, y1; disc: cx, cy, r
    Rgb color;
    bool Contains(double u, double v) const {
      if (kind == kRect) return u >= a && u < c && v >= b && v < d;
      return (u - a) * (u - a) + (v - b) * (v - b) < c * c;
    }
  };
  struct Hill {
    double base, amp, freq, phase;
    Rgb color;
  };
  double w_, h_, texel_;
  uint64_t seed_;
  double frame_ = 0.03;
  proto::PaintingTexture::Style style_;
  std::vector<Rgb> palette_;
  Rgb background_, frame_color_, sky_{};
  std::vector<Shape> shapes_;
  std::vector<Hill> hills_;
};

class BookshelfPattern : public Pattern {
 public:
  BookshelfPattern(const proto::BookshelfTexture& b, double w, double h, double texel,
                   uint64_t seed)
      : w_(w), h_(h), texel_(texel), seed_(seed) {
    frame_color_ = ColOr(b.has_frame_color(), b.frame_color(), Hex(0xc8a276));
    back_color_ = ColOr(b.has_back_color(), b.back_color(), Hex(0x3d2b1f));
    spacing_ = Or(b.shelf_spacing_m(), 0.35);
    board_ = Or(b.board_thickness_m(), 0.025);
    const auto colors =
        Palette(b.book_colors(), {0x8c2f39, 0x1d3557, 0x2a6041, 0xe9c46a, 0x6d597a, 0xf4f1de,
                                  0x264653, 0xbc6c25, 0x111111, 0xa8dadc});
    const double wmin = Or(b.book_width_min_m(), 0.02);
    const double wmax = std::max(wmin, Or(b.book_width_max_m(), 0.06));
    const double hmin = b.book_height_min() > 0 ? std::min(b.book_height_min(), 1.0) : 0.55;
    const double fill = b.fill() > 0 ? std::min(b.fill(), 1.0) : 0.85;
    Rng rng(seed);
    for (double y = 0.0; y + board_ < h; y += spacing_) {
      Shelf shelf;
      shelf.v0 = y + board_;
      shelf.v1 = std::min(y + spacing_, h - board_);
      const double room = shelf.v1 - shelf.v0;
      double x = board_;
      while (x < w - board_) {
        if (rng.Uniform() > fill) {  // a gap
          x += rng.Uniform(wmin, wmax * 3);
          continue;
        }
        Book book;
        book.u0 = x;
        book.u1 = std::min(x + rng.Uniform(wmin, wmax), w - board_);
        book.top = shelf.v0 + room * rng.Uniform(hmin, 0.95);
        book.color = colors[rng.Index(static_cast<int>(colors.size()))];
        book.band_color = rng.Uniform() < 0.5 ? Hex(0xe8d8a0) : Scale(book.color, 0.55);
        const double band_at = rng.Uniform(0.15, 0.8);
        book.band0 = shelf.v0 + (book.top - shelf.v0) * band_at;
        book.band1 = book.band0 + (rng.Uniform() < 0.6 ? 0.012 : 0.0);
        shelf.books.push_back(book);
        x = book.u1 + (rng.Uniform() < 0.3 ? 0.003 : 0.0);
      }
      shelves_.push_back(std::move(shelf));
    }
  }

  Rgb Eval(double u, double v) const override {
    if (u < board_ || u > w_ - board_ || v > h_ - board_) return Shade(frame_color_, u, v);
    const int idx = static_cast<int>(std::floor(v / spacing_));
    if (idx < 0 || idx >= static_cast<int>(shelves_.size())) return Shade(frame_color_, u, v);
    const Shelf& s = shelves_[idx];
    if (v < s.v0 || v >= s.v1) return Shade(frame_color_, u, v);
    auto it = std::upper_bound(s.books.begin(), s.books.end(), u,
                               [](double x, const Book& b) { return x < b.u1; });
    if (it != s.books.end() && u >= it->u0 && v < it->top) {
      if (v >= it->band0 && v < it->band1) return it->band_color;
      Rgb c = it->color;
      AddGrain(c, 2.0, u, v, texel_, seed_);
      return c;
    }
    return back_color_;
  }

 private:
  Rgb Shade(Rgb c, double u, double v) const {
    AddGrain(c, 2.0, u, v, texel_, seed_);
    return c;
  }
  struct Book {
    double u0, u1, top, band0, band1;
    Rgb color, band_color;
  };
  struct Shelf {
    double v0, v1;
    std::vector<Book> books;  // sorted by u
  };
  double w_, h_, texel_;
  uint64_t seed_;
  double spacing_, board_;
  Rgb frame_color_, back_color_;
  std::vector<Shelf> shelves_;
};

class DoorPattern : public Pattern {
 public:
  DoorPattern(const proto::DoorTexture& d, double w, double h, double texel, uint64_t seed)
      : w_(w), h_(h), texel_(texel), seed_(seed) {
    leaf_ = ColOr(d.has_leaf_color(), d.leaf_color(), Hex(0xf2f0ea));
    frame_color_ = ColOr(d.has_frame_color(), d.frame_color(), Hex(0xc9c9c4));
    handle_ = ColOr(d.has_handle_color(), d.handle_color(), Hex(0x404040));
    panels_ = static_cast<int>(std::min<uint32_t>(d.panels(), 8));
    if (!d.has_leaf_color() && d.panels() == 0) panels_ = 2;
    frame_ = Or(d.frame_width_m(), 0.06);
    const double hx = d.handle_left() ? frame_ + 0.05 : w - frame_ - 0.11;
    handle_rect_ = {hx, std::min(0.95, 0.45 * h), hx + 0.06, std::min(1.05, 0.5 * h)};
  }
  Rgb Eval(double u, double v) const override {
    if (u < frame_ || u > w_ - frame_ || v > h_ - frame_) return frame_color_;
    if (u >= handle_rect_[0] && u < handle_rect_[2] && v >= handle_rect_[1] &&
        v < handle_rect_[3]) {
      return handle_;
    }
    Rgb c = leaf_;
    if (panels_ > 0) {
      const double lw = w_ - 2 * frame_, lh = h_ - frame_;
      const double margin = 0.12 * lw;
      const double ph = (lh - margin * (panels_ + 1)) / panels_;
      const double x = u - frame_;
      if (x > margin && x < lw - margin && ph > 0) {
        const double y = v - margin;
        const int i = static_cast<int>(std::floor(y / (ph + margin)));
        const double yi = y - i * (ph + margin);
        if (i >= 0 && i < panels_ && yi < ph) {
          const bool edge =
              yi < 0.015 || yi > ph - 0.015 || x < margin + 0.015 || x > lw - margin - 0.015;
          c = Scale(leaf_, edge ? 0.7 : 0.92);
        }
      }
    }
    AddGrain(c, 1.5, u, v, texel_, seed_);
    return c;
  }

 private:
  double w_, h_, texel_;
  uint64_t seed_;
  Rgb leaf_, frame_color_, handle_;
  int panels_;
  double frame_;
  std::array<double, 4> handle_rect_;
};

class WindowPattern : public Pattern {
 public:
  WindowPattern(const proto::WindowTexture& p, double w, double h, double texel, uint64_t seed)
      : w_(w), h_(h), texel_(texel), seed_(seed) {
    frame_color_ = ColOr(p.has_frame_color(), p.frame_color(), Hex(0xf4f4f2));
    sky_ = ColOr(p.has_sky_color(), p.sky_color(), Hex(0xa8cde8));
    ground_ = ColOr(p.has_ground_color(), p.ground_color(), Hex(0x4f7d3a));
    curtain_ = ColOr(p.has_curtain_color(), p.curtain_color(), Hex(0x8e2c2c));
    horizon_ = p.horizon_fraction() > 0 ? std::min(p.horizon_fraction(), 1.0) : 0.4;
    cols_ = p.columns() > 0 ? static_cast<int>(std::min<uint32_t>(p.columns(), 20)) : 2;
    rows_ = p.rows() > 0 ? static_cast<int>(std::min<uint32_t>(p.rows(), 20)) : 2;
    frame_ = Or(p.frame_width_m(), 0.05);
    curtain_fraction_ = std::clamp(p.curtain_fraction(), 0.0, 0.5);
  }
  Rgb Eval(double u, double v) const override {
    const double cw = curtain_fraction_ * w_;
    if (cw > 0 && (u < cw || u > w_ - cw)) {
      const double fold = 0.78 + 0.22 * std::sin(2 * std::numbers::pi * u / 0.11);
      return Scale(curtain_, fold);
    }
    if (u < frame_ || u > w_ - frame_ || v < frame_ || v > h_ - frame_) return frame_color_;
    const double iw = w_ - 2 * frame_, ih = h_ - 2 * frame_;
    const double x = u - frame_, y = v - frame_;
    const double m = 0.5 * frame_;
    const double px = PosMod(x, iw / cols_), py = PosMod(y, ih / rows_);
    if ((px < m * 0.5 || px > iw / cols_ - m * 0.5) && x > m && x < iw - m) return frame_color_;
    if ((py < m * 0.5 || py > ih / rows_ - m * 0.5) && y > m && y < ih - m) return frame_color_;
    const double f = y / ih;
    if (f < horizon_) {
      const double n = ValueNoise(u / 0.15, v / 0.15, seed_ ^ 0x7ee5);
      const double tree_top = horizon_ * (0.6 + 0.5 * ValueNoise(u / 0.3, 0.0, seed_ ^ 0x70b));
      if (f > tree_top) return Scale(sky_, 0.95);
      return Scale(ground_, 0.65 + 0.6 * n);
    }
    const double cloud = ValueNoise(u / 0.4, v / 0.2, seed_ ^ 0xc10d);
    Rgb c = Scale(sky_, 1.1 - 0.25 * (f - horizon_));
    if (cloud > 0.65) c = {235, 238, 242};
    return c;
  }

 private:
  double w_, h_, texel_;
  uint64_t seed_;
  Rgb frame_color_, sky_, ground_, curtain_;
  double horizon_, frame_, curtain_fraction_;
  int cols_, rows_;
};

class TilesPattern : public Pattern {
 public:
  TilesPattern(const proto::TilesTexture& t, double texel, uint64_t seed)
      : colors_(Palette(t.colors(), {0xeeeeee, 0x9a9a9a})),
        size_(Or(t.tile_size_m(), 0.3)),
        grout_(ColOr(t.has_grout_color(), t.grout_color(), Hex(0x808080))),
        grout_w_(t.grout_width_m() > 0 ? t.grout_width_m() : 0.005),
        noise_(t.noise()),
        texel_(texel),
        seed_(seed) {}
  Rgb Eval(double u, double v) const override {
    if (PosMod(u, size_) < grout_w_ || PosMod(v, size_) < grout_w_) return grout_;
    const auto i = static_cast<int64_t>(std::floor(u / size_));
    const auto j = static_cast<int64_t>(std::floor(v / size_));
    const auto n = static_cast<int64_t>(colors_.size());
    Rgb c = colors_[static_cast<size_t>(((i + j) % n + n) % n)];
    AddGrain(c, noise_, u, v, texel_, seed_);
    return c;
  }

 private:
  std::vector<Rgb> colors_;
  double size_;
  Rgb grout_;
  double grout_w_, noise_, texel_;
  uint64_t seed_;
};

class PlanksPattern : public Pattern {
 public:
  PlanksPattern(const proto::PlanksTexture& p, double texel, uint64_t seed)
      : colors_(Palette(p.colors(), {0xb07d4f, 0x9c6b3f, 0xc08a5a, 0xa67246})),
        width_(Or(p.plank_width_m(), 0.15)),
        length_(Or(p.plank_length_m(), 1.2)),
        gap_(ColOr(p.has_gap_color(), p.gap_color(), Hex(0x4a3222))),
        grain_(p.grain() > 0 ? p.grain() : 6.0),
        texel_(texel),
        seed_(seed) {}
  Rgb Eval(double u, double v) const override {
    const auto j = static_cast<int64_t>(std::floor(v / width_));
    const double shift = LatticeValue(j, 0, seed_) * length_;
    const double uu = u + shift;
    const auto i = static_cast<int64_t>(std::floor(uu / length_));
    if (PosMod(v, width_) < 0.003 || PosMod(uu, length_) < 0.004) return gap_;
    const auto n = static_cast<uint64_t>(colors_.size());
    const uint64_t h =
        HashCombine(HashCombine(seed_, static_cast<uint64_t>(i)), static_cast<uint64_t>(j));
    Rgb c = Scale(colors_[h % n], 0.92 + 0.16 * ((h >> 20) & 0xff) / 255.0);
    const double g = (ValueNoise(uu / 0.3, v / 0.01, seed_ ^ 0x9a1) - 0.5) * 2.0 * grain_;
    for (float& x : c) x += static_cast<float>(g);
    return c;
  }

 private:
  std::vector<Rgb> colors_;
  double width_, length_;
  Rgb gap_;
  double grain_, texel_;
  uint64_t seed_;
};

class ImagePattern : public Pattern {
 public:
  ImagePattern(const proto::ImageTexture& t, std::shared_ptr<const RgbImage> image, double w,
               double h, double texel)
      : image_(std::move(image)), w_(w), h_(h) {
    tiled_ = t.width_m() > 0;
    if (tiled_) {
      tile_w_ = t.width_m();
      tile_h_ = t.height_m() > 0 ? t.height_m() : tile_w_ * image_->height / image_->width;
    } else {
      tile_w_ = w;
      tile_h_ = h;
    }
    // Box-filter when an image pixel is much finer than a texel.
    const double px_per_texel = texel * image_->width / tile_w_;
    sub_ = std::clamp(static_cast<int>(std::ceil(px_per_texel)), 1, 8);
    texel_ = texel;
  }
  Rgb Eval(double u, double v) const override {
    Rgb acc{0, 0, 0};
    for (int sy = 0; sy < sub_; ++sy) {
      for (int sx = 0; sx < sub_; ++sx) {
        const double du = ((sx + 0.5) / sub_ - 0.5) * texel_;
        const double dv = ((sy + 0.5) / sub_ - 0.5) * texel_;
        const Rgb c = Sample(u + du, v + dv);
        for (int k = 0; k < 3; ++k) acc[k] += c[k];
      }
    }
    const float inv = 1.0f / static_cast<float>(sub_ * sub_);
    for (float& x : acc) x *= inv;
    return acc;
  }

 private:
  Rgb Sample(double u, double v) const {
    double fu, fv;
    if (tiled_) {
      fu = PosMod(u, tile_w_) / tile_w_;
      fv = PosMod(v, tile_h_) / tile_h_;
    } else {
      fu = std::clamp(u / tile_w_, 0.0, 1.0);
      fv = std::clamp(v / tile_h_, 0.0, 1.0);
    }
    const int W = image_->width, H = image_->height;
    const double x = fu * W - 0.5, y = (1.0 - fv) * H - 0.5;
    const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
    const double tx = x - x0, ty = y - y0;
    auto px = [&](int xi, int yi) {
      if (tiled_) {
        xi = ((xi % W) + W) % W;
        yi = ((yi % H) + H) % H;
      } else {
        xi = std::clamp(xi, 0, W - 1);
        yi = std::clamp(yi, 0, H - 1);
      }
      return image_->Pixel(xi, yi);
    };
    const uint8_t* a = px(x0, y0);
    const uint8_t* b = px(x0 + 1, y0);
    const uint8_t* c = px(x0, y0 + 1);
    const uint8_t* d = px(x0 + 1, y0 + 1);
    Rgb out;
    for (int k = 0; k < 3; ++k) {
      out[k] = static_cast<float>((a[k] * (1 - tx) + b[k] * tx) * (1 - ty) +
                                  (c[k] * (1 - tx) + d[k] * tx) * ty);
    }
    return out;
  }
  std::shared_ptr<const RgbImage> image_;
  double w_, h_, tile_w_ = 1, tile_h_ = 1, texel_ = 0.01;
  bool tiled_ = false;
  int sub_ = 1;
};

std::unique_ptr<Pattern> MakePattern(const proto::Surface& s, double w, double h, double texel,
                                     uint64_t seed, ImageCache& images) {
  switch (s.texture_case()) {
    case proto::Surface::kStripes:
      return std::make_unique<StripesPattern>(s.stripes(), std::max(w, h) * 2 + 1, texel, seed);
    case proto::Surface::kPainting:
      return std::make_unique<PaintingPattern>(s.painting(), w, h, texel, seed);
    case proto::Surface::kBookshelf:
      return std::make_unique<BookshelfPattern>(s.bookshelf(), w, h, texel, seed);
    case proto::Surface::kDoor:
      return std::make_unique<DoorPattern>(s.door(), w, h, texel, seed);
    case proto::Surface::kWindow:
      return std::make_unique<WindowPattern>(s.window(), w, h, texel, seed);
    case proto::Surface::kTiles:
      return std::make_unique<TilesPattern>(s.tiles(), texel, seed);
    case proto::Surface::kPlanks:
      return std::make_unique<PlanksPattern>(s.planks(), texel, seed);
    case proto::Surface::kImage: {
      std::string error;
      auto image = images.Get(s.image().path(), &error);
      if (image && image->width > 0 && image->height > 0) {
        return std::make_unique<ImagePattern>(s.image(), std::move(image), w, h, texel);
      }
      break;  // validated earlier; fall back to paint
    }
    case proto::Surface::kPaint:
      return std::make_unique<PaintPattern>(s.paint(), texel, seed);
    case proto::Surface::TEXTURE_NOT_SET:
      break;
  }
  return std::make_unique<PaintPattern>(proto::PaintTexture(), texel, seed);
}

struct Canvas {
  int w = 0, h = 0;
  double texel = 0.01;
  std::vector<float> px;
  float* At(int x, int y) { return &px[(static_cast<size_t>(y) * w + x) * 3]; }
};

// Draws `s` with its own coordinate origin at canvas metres (ox, oy), over its extent w x h
// (only inside the extent when `clip`), then its decals.
void Draw(Canvas& canvas, const proto::Surface& s, double ox, double oy, double w, double h,
          uint64_t seed, bool clip, ImageCache& images) {
  const double t = canvas.texel;
  const auto pattern = MakePattern(s, w, h, t, seed, images);
  int x0 = 0, x1 = canvas.w, y0 = 0, y1 = canvas.h;
  if (clip) {
    x0 = std::max(0, static_cast<int>(std::floor(ox / t)));
    x1 = std::min(canvas.w, static_cast<int>(std::ceil((ox + w) / t)) + 1);
    y0 = std::max(0, static_cast<int>(std::floor(oy / t)));
    y1 = std::min(canvas.h, static_cast<int>(std::ceil((oy + h) / t)) + 1);
  }
  for (int y = y0; y < y1; ++y) {
    const double v = (y + 0.5) * t - oy;
    if (clip && (v < 0 || v >= h)) continue;
    for (int x = x0; x < x1; ++x) {
      const double u = (x + 0.5) * t - ox;
      if (clip && (u < 0 || u >= w)) continue;
      const Rgb c = pattern->Eval(u, v);
      float* p = canvas.At(x, y);
      p[0] = c[0];
      p[1] = c[1];
      p[2] = c[2];
    }
  }
  for (int i = 0; i < s.decal_size(); ++i) {
    const proto::Decal& d = s.decal(i);
    const uint64_t child_seed = d.surface().seed() != 0
                                    ? d.surface().seed()
                                    : HashCombine(seed, static_cast<uint64_t>(i) + 1);
    Draw(canvas, d.surface(), ox + d.u_m(), oy + d.v_m(), d.width_m(), d.height_m(), child_seed,
         true, images);
  }
}

}  // namespace

std::string ImageCache::Resolve(const std::string& path) const {
  std::filesystem::path p(path);
  if (p.is_absolute() || base_dir_.empty()) return p.string();
  return (std::filesystem::path(base_dir_) / p).string();
}

std::shared_ptr<const RgbImage> ImageCache::Get(const std::string& path, std::string* error) {
  const std::string resolved = Resolve(path);
  auto it = images_.find(resolved);
  if (it != images_.end()) return it->second;
  auto image = std::make_shared<RgbImage>();
  if (!LoadImageFile(resolved, image.get(), error)) return nullptr;
  images_[resolved] = image;
  return image;
}

void ColorOf(const proto::SurfaceColor& c, float rgb[3]) {
  if (!c.hex().empty()) {
    const uint32_t v = static_cast<uint32_t>(std::stoul(c.hex().substr(1), nullptr, 16));
    rgb[0] = static_cast<float>((v >> 16) & 0xff);
    rgb[1] = static_cast<float>((v >> 8) & 0xff);
    rgb[2] = static_cast<float>(v & 0xff);
    return;
  }
  rgb[0] = static_cast<float>(std::min<uint32_t>(c.r(), 255));
  rgb[1] = static_cast<float>(std::min<uint32_t>(c.g(), 255));
  rgb[2] = static_cast<float>(std::min<uint32_t>(c.b(), 255));
}

RgbImage RasterizeSurface(const proto::Surface& surface, double width_m, double height_m,
                          double texel_size_m, double u_offset_m, double v_offset_m,
                          ImageCache& images) {
  Canvas canvas;
  canvas.texel = texel_size_m;
  canvas.w = std::max(1, static_cast<int>(std::ceil(width_m / texel_size_m - 1e-9)));
  canvas.h = std::max(1, static_cast<int>(std::ceil(height_m / texel_size_m - 1e-9)));
  canvas.px.assign(static_cast<size_t>(canvas.w) * canvas.h * 3, 0.0f);
  const uint64_t seed = surface.seed();
  // The base pattern fills the raster with its coordinates shifted by the offset; decals are
  // placed in the same shifted coordinates.
  Draw(canvas, surface, -u_offset_m, -v_offset_m, width_m + u_offset_m, height_m + v_offset_m, seed,
       false, images);
  RgbImage out(canvas.w, canvas.h);
  for (size_t i = 0; i < canvas.px.size(); ++i) {
    out.data[i] = static_cast<uint8_t>(std::clamp(std::lround(canvas.px[i]), 0L, 255L));
  }
  return out;
}

}  // namespace panoloc::sim::internal
