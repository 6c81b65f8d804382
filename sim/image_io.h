#ifndef PANOLOC_SIM_IMAGE_IO_H_
#define PANOLOC_SIM_IMAGE_IO_H_

// 8-bit RGB images and their PNG / JPEG files (libpng, libjpeg).

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "core/image.h"

namespace panoloc::sim {

// Row-major, interleaved R, G, B; row 0 is the top row unless a user says otherwise.
struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> data;  // width * height * 3 bytes

  RgbImage() = default;
  RgbImage(int w, int h) : width(w), height(h), data(static_cast<size_t>(w) * h * 3, 0) {}
  uint8_t* Pixel(int x, int y) { return &data[(static_cast<size_t>(y) * width + x) * 3]; }
  const uint8_t* Pixel(int x, int y) const {
    return &data[(static_cast<size_t>(y) * width + x) * 3];
  }
};

// The largest image file LoadImageFile reads (a 16384 x 8192 panorama as PNG is far below).
inline constexpr size_t kMaxImageFileBytes = size_t{512} << 20;

// Reads a PNG or JPEG file (recognised by its first bytes) of at most kMaxImageFileBytes. Grey,
// palette and alpha images are converted to RGB (alpha dropped). Returns false with a message in
// `error` (naming the file) on failure.
bool LoadImageFile(const std::string& path, RgbImage* image, std::string* error);

// Decodes a PNG or JPEG held in memory, as LoadImageFile does a file's bytes; `name` (a path or
// "upload") starts every error message. Each side must be 1..32768 pixels, and the image at most
// `max_pixels` pixels (checked from the header, before the pixels are allocated).
bool LoadImageBytes(std::string_view bytes, const std::string& name, RgbImage* image,
                    std::string* error, size_t max_pixels = std::numeric_limits<size_t>::max());

// Writes an 8-bit RGB PNG. Returns false with a message in `error` on failure.
bool SavePng(const std::string& path, const RgbImage& image, std::string* error);

// Converts a camera frame to RGB (for saving and looking at frames).
RgbImage ToRgb(const core::YCbCrImage& image);

}  // namespace panoloc::sim

#endif  // PANOLOC_SIM_IMAGE_IO_H_
