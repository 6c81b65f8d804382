#ifndef PANOLOC_STORAGE_SPOT_FILE_H_
#define PANOLOC_STORAGE_SPOT_FILE_H_

// The export file of one spot (docs/storage.md, "Export file"):
//
//   offset  size  content
//   0       8     magic "PANOSPOT"
//   8       4     file format version, uint32 little-endian (kSpotFileFormatVersion)
//   12      4     payload length N, uint32 little-endian (<= kMaxSpotFilePayloadBytes)
//   16      N     payload: serialized proto::StoredSpot
//   16 + N  4     CRC-32 (IEEE, zlib's) of bytes [0, 16 + N), little-endian
//
// The client can read and write these files without a database (for export/import over the
// API the daemon sends and receives the bytes).

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "storage/records.h"
#include "storage/status.h"

namespace panoloc::storage {

inline constexpr char kSpotFileMagic[8] = {'P', 'A', 'N', 'O', 'S', 'P', 'O', 'T'};
inline constexpr uint32_t kSpotFileFormatVersion = 1;
inline constexpr size_t kSpotFileHeaderBytes = 16;
inline constexpr size_t kSpotFileTrailerBytes = 4;
inline constexpr size_t kMaxSpotFilePayloadBytes = size_t{64} << 20;
inline constexpr size_t kMaxSpotFileBytes =
    kSpotFileHeaderBytes + kMaxSpotFilePayloadBytes + kSpotFileTrailerBytes;

// Encodes a spot as a file image. Precondition: Validate(spot).ok() (checked by the callers
// that take user input; a spot read from a store always is).
std::string EncodeSpotFile(const Spot& spot);

// Decodes and checks a file image. `source` names the file in messages (a path, or "upload").
// Errors, each with a message naming `source` and what is wrong:
//   kInvalidArgument     not a spot file (bad magic), or content that fails validation
//   kFailedPrecondition  file format version (or StoredSpot version) newer than this panoloc knows
//   kDataLoss            truncated, trailing bytes, checksum mismatch, unparsable payload
StatusOr<Spot> DecodeSpotFile(std::string_view bytes, std::string_view source = "spot file");

// Writes EncodeSpotFile(spot) to `path` atomically (temporary file + rename); an existing file
// is replaced. kInvalidArgument when the spot fails Validate.
Status WriteSpotFile(const Spot& spot, const std::string& path);
// Reads and decodes `path`; kNotFound when it does not exist, otherwise as DecodeSpotFile.
StatusOr<Spot> ReadSpotFile(const std::string& path);

}  // namespace panoloc::storage

#endif  // PANOLOC_STORAGE_SPOT_FILE_H_
