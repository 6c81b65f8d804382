// Fuzz target: the text of a panorama manifest (tools/eval/panorama_manifest.h), parsed without
// reading any image.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "sim/world.h"
#include "tools/eval/panorama_manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto parsed = panoloc::eval::ParsePanoramaManifest(
        std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.csv");
    for (const auto& row : parsed.rows) {
      // Every row accepted is within the documented ranges.
      if (row.image.empty() || !(std::abs(row.x_m) <= 1e4) || !(std::abs(row.y_m) <= 1e4) ||
          !(std::abs(row.yaw_deg) <= 720.0)) {
        __builtin_trap();
      }
    }
  } catch (const panoloc::sim::WorldError&) {
    // A bad header: the parser's documented way to refuse a manifest.
  }
  return 0;
}
