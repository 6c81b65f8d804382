// Fuzz target: a spot file as `panoloc import` and ImportSpot receive it.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "storage/spot_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto spot = panoloc::storage::DecodeSpotFile(
      std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.spot");
  if (spot.ok()) (void)panoloc::storage::EncodeSpotFile(*spot);  // a decoded spot re-encodes
  return 0;
}
