#include "core/image.h"

#include <algorithm>
#include <cmath>

namespace panoloc::core {
namespace {

uint8_t RoundToByte(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

}  // namespace

// Full-range BT.601 as in JFIF: Y in [0, 255], Cb and Cr centred on 128.
YCbCr RgbToYCbCr(uint8_t r, uint8_t g, uint8_t b) {
  const double rd = r, gd = g, bd = b;
  return {RoundToByte(0.299 * rd + 0.587 * gd + 0.114 * bd),
          RoundToByte(128.0 - 0.168736 * rd - 0.331264 * gd + 0.5 * bd),
          RoundToByte(128.0 + 0.5 * rd - 0.418688 * gd - 0.081312 * bd)};
}

void YCbCrToRgb(YCbCr c, uint8_t* r, uint8_t* g, uint8_t* b) {
  const double y = c.y;
  const double cb = c.cb - 128.0;
  const double cr = c.cr - 128.0;
  *r = RoundToByte(y + 1.402 * cr);
  *g = RoundToByte(y - 0.344136 * cb - 0.714136 * cr);
  *b = RoundToByte(y + 1.772 * cb);
}

}  // namespace panoloc::core
