// Fuzz target: a PNG or JPEG file as the image loaders read it (sim/image_io.h: world textures,
// panorama photos), decoded from memory. Images are capped at 4 M pixels here, so that a header
// announcing a huge image is refused before its pixels are allocated (the file loader's own cap
// is 32768 pixels a side).

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "sim/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  panoloc::sim::RgbImage image;
  std::string error;
  if (panoloc::sim::LoadImageBytes(std::string_view(reinterpret_cast<const char*>(data), size),
                                   "fuzz", &image, &error, size_t{1} << 22)) {
    // A decoded image is whole: every pixel of its size is there.
    if (image.data.size() != static_cast<size_t>(image.width) * image.height * 3) __builtin_trap();
  }
  return 0;
}
