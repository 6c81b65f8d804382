// Fuzz target: a world file of the fake robot (sim/world.h), with image paths resolved in an
// empty folder.

#include <cstddef>
#include <cstdint>
#include <string>

#include "sim/world.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    (void)panoloc::sim::ParseWorldText(std::string(reinterpret_cast<const char*>(data), size),
                                       "fuzz.world", "/nonexistent-panoloc-fuzz");
  } catch (const panoloc::sim::WorldError&) {
    // The parser's documented way to refuse a world.
  }
  return 0;
}
