#include "daemon/spot_picture.h"

#include <png.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>

#include "storage/spot_file.h"

namespace panoloc::daemon {

namespace {

// A dark-blue-to-yellow scale (close to viridis) at t in [0, 1].
std::array<uint8_t, 3> Scale(double t) {
  static constexpr std::array<std::array<double, 3>, 5> kStops = {
      {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}}};
  t = std::clamp(t, 0.0, 1.0) * (kStops.size() - 1);
  const size_t i = std::min(static_cast<size_t>(t), kStops.size() - 2);
  const double f = t - static_cast<double>(i);
  std::array<uint8_t, 3> out{};
  for (int c = 0; c < 3; ++c) {
    out[c] =
        static_cast<uint8_t>(std::lround(kStops[i][c] + f * (kStops[i + 1][c] - kStops[i][c])));
  }
  return out;
}

void Fill(RgbImage* image, int x0, int y0, int w, int h, std::array<uint8_t, 3> colour) {
  for (int y = y0; y < y0 + h; ++y) {
    for (int x = x0; x < x0 + w; ++x) {
      uint8_t* p = &image->rgb[(static_cast<size_t>(y) * image->width + x) * 3];
      p[0] = colour[0];
      p[1] = colour[1];
      p[2] = colour[2];
    }
  }
}

void AppendToString(png_structp png, png_bytep data, png_size_t length) {
  auto* out = static_cast<std::string*>(png_get_io_ptr(png));
  out->append(reinterpret_cast<const char*>(data), length);
}

std::string ErrorJson(const std::string& message) {
  return nlohmann::json{{"error", message}}.dump();
}

}  // namespace

RgbImage RenderSpotModel(const core::PanoramaModel& model) {
  constexpr int kSectors = core::kNumSectors;
  constexpr int kPairs = core::kNumPairs;
  constexpr int kBins = core::kNumBins;
  RgbImage image;
  image.width = kSectors * kSpotPictureSectorWidth;
  image.height = kPairs * kSpotPicturePairHeight + kSpotPictureSeenHeight;
  image.rgb.assign(static_cast<size_t>(image.width) * image.height * 3, 0);
  int max_seen = 1;
  for (int s = 0; s < kSectors; ++s) max_seen = std::max<int>(max_seen, model.times_seen(s));
  const int seen_top = kPairs * kSpotPicturePairHeight;
  for (int s = 0; s < kSectors; ++s) {
    const int x = s * kSpotPictureSectorWidth;
    if (model.times_seen(s) == 0) {
      for (int y = 0; y < image.height; ++y) {
        for (int dx = 0; dx < kSpotPictureSectorWidth; ++dx) {
          const uint8_t v = ((x + dx + y) % 4 == 0) ? 150 : 90;
          Fill(&image, x + dx, y, 1, 1, {v, v, v});
        }
      }
      continue;
    }
    for (int p = 0; p < kPairs; ++p) {
      double total = 0.0, weighted = 0.0;
      for (int b = 0; b < kBins; ++b) {
        total += model.count(s, p, b);
        weighted += static_cast<double>(b) * model.count(s, p, b);
      }
      const double mean_bin = total > 0 ? weighted / total : 0.0;
      Fill(&image, x, p * kSpotPicturePairHeight, kSpotPictureSectorWidth, kSpotPicturePairHeight,
           Scale(mean_bin / (kBins - 1)));
    }
    const auto v = static_cast<uint8_t>(40 + std::lround(215.0 * model.times_seen(s) / max_seen));
    Fill(&image, x, seen_top, kSpotPictureSectorWidth, kSpotPictureSeenHeight, {v, v, v});
  }
  return image;
}

std::string EncodePng(const RgbImage& image) {
  std::string out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!png) return out;
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, info ? &info : nullptr);
    return {};
  }
  png_set_write_fn(png, &out, AppendToString, nullptr);
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.width),
               static_cast<png_uint_32>(image.height), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < image.height; ++y) {
    png_write_row(png, const_cast<png_bytep>(&image.rgb[static_cast<size_t>(y) * image.width * 3]));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return out;
}

void HandleSpotPictureRequest(Service* service, uint64_t session_id, const std::string& name,
                              PictureDone done) {
  if (name.empty()) {
    return done(400, "application/json", ErrorJson("name the spot: /api/spot.png?name=NAME"));
  }
  proto::Request request;
  request.mutable_export_spot()->set_name(name);
  service->Handle(session_id, request, [name, done = std::move(done)](proto::Reply reply) {
    if (reply.status().code() != proto::Status::OK) {
      const int http = reply.status().code() == proto::Status::NOT_FOUND          ? 404
                       : reply.status().code() == proto::Status::INVALID_ARGUMENT ? 400
                                                                                  : 503;
      return done(http, "application/json",
                  ErrorJson(proto::Status::Code_Name(reply.status().code()) + ": " +
                            reply.status().message()));
    }
    auto spot = storage::DecodeSpotFile(reply.export_spot().file(), "spot '" + name + "'");
    if (!spot.ok()) return done(500, "application/json", ErrorJson(spot.status().ToString()));
    std::string png = EncodePng(RenderSpotModel(spot.value().model));
    if (png.empty()) return done(500, "application/json", ErrorJson("cannot encode the picture"));
    done(200, "image/png", std::move(png));
  });
}

std::string DecodeQueryValue(const std::string& value) {
  auto hex = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  std::string out;
  out.reserve(value.size());
  for (size_t i = 0; i < value.size(); ++i) {
    if (value[i] == '+') {
      out += ' ';
    } else if (value[i] == '%' && i + 2 < value.size() && hex(value[i + 1]) >= 0 &&
               hex(value[i + 2]) >= 0) {
      out += static_cast<char>(hex(value[i + 1]) * 16 + hex(value[i + 2]));
      i += 2;
    } else {
      out += value[i];
    }
  }
  return out;
}

}  // namespace panoloc::daemon
