#ifndef PANOLOC_STORAGE_INTERNAL_CRC32_H_
#define PANOLOC_STORAGE_INTERNAL_CRC32_H_

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace panoloc::storage::internal {

// CRC-32 as in IEEE 802.3, zlib and PNG (reflected polynomial 0xEDB88320, initial and final
// XOR 0xFFFFFFFF). Incremental like zlib's crc32(): pass the previous result as `crc`
// (0 to start). Crc32("123456789") == 0xCBF43926.
uint32_t Crc32(std::string_view bytes, uint32_t crc = 0);

}  // namespace panoloc::storage::internal

#endif  // PANOLOC_STORAGE_INTERNAL_CRC32_H_
