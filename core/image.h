#ifndef PANOLOC_CORE_IMAGE_H_
#define PANOLOC_CORE_IMAGE_H_

#include <cassert>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace panoloc::core {

// One YCbCr pixel, 8 bits per channel (full range, as the ERS-7 delivers it).
struct YCbCr {
  uint8_t y = 0;
  uint8_t cb = 128;
  uint8_t cr = 128;
  friend bool operator==(const YCbCr&, const YCbCr&) = default;
};

// A camera frame: row-major, interleaved Y, Cb, Cr. The default size is the ERS-7 camera's.
struct YCbCrImage {
  static constexpr int kDefaultWidth = 416;
  static constexpr int kDefaultHeight = 320;

  int width = 0;
  int height = 0;
  std::vector<uint8_t> data;  // width * height * 3 bytes

  YCbCrImage() = default;
  YCbCrImage(int w, int h, YCbCr fill = {})
      : width(w), height(h), data(static_cast<size_t>(w) * h * 3) {
    for (size_t i = 0; i < data.size(); i += 3) {
      data[i] = fill.y;
      data[i + 1] = fill.cb;
      data[i + 2] = fill.cr;
    }
  }

  bool Contains(int x, int y) const { return x >= 0 && y >= 0 && x < width && y < height; }
  YCbCr At(int x, int y) const {
    assert(Contains(x, y));
    const uint8_t* p = &data[(static_cast<size_t>(y) * width + x) * 3];
    return {p[0], p[1], p[2]};
  }
  void Set(int x, int y, YCbCr c) {
    assert(Contains(x, y));
    uint8_t* p = &data[(static_cast<size_t>(y) * width + x) * 3];
    p[0] = c.y;
    p[1] = c.cb;
    p[2] = c.cr;
  }
  // True when the buffer size matches width and height (a frame from outside may not).
  bool IsConsistent() const {
    return width > 0 && height > 0 && data.size() == static_cast<size_t>(width) * height * 3;
  }
};

// Converts 8-bit RGB to full-range YCbCr (ITU-R BT.601, as JPEG uses).
YCbCr RgbToYCbCr(uint8_t r, uint8_t g, uint8_t b);
// The inverse, clamped to [0, 255].
void YCbCrToRgb(YCbCr c, uint8_t* r, uint8_t* g, uint8_t* b);

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_IMAGE_H_
