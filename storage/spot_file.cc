#include "storage/spot_file.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>

#include "proto/store.pb.h"
#include "storage/conversions.h"
#include "storage/internal/crc32.h"
#include "storage/internal/file_util.h"

namespace panoloc::storage {
namespace {

void PutLe32(std::string* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

uint32_t GetLe32(std::string_view bytes, size_t offset) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) {
    v |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[offset + i])) << (8 * i);
  }
  return v;
}

std::string Hex32(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "0x%08x", v);
  return buf;
}

}  // namespace

std::string EncodeSpotFile(const Spot& spot) {
  std::string payload;
  ToProto(spot).SerializeToString(&payload);
  std::string out(kSpotFileMagic, sizeof(kSpotFileMagic));
  PutLe32(&out, kSpotFileFormatVersion);
  PutLe32(&out, static_cast<uint32_t>(payload.size()));
  out += payload;
  PutLe32(&out, internal::Crc32(out));
  return out;
}

StatusOr<Spot> DecodeSpotFile(std::string_view bytes, std::string_view source) {
  std::string src(1, '\'');  // built step by step: GCC 12 warns falsely on "'" + string&&
  src.append(source);
  src.push_back('\'');
  if (bytes.empty()) return DataLossError(src + " is empty (0 bytes)");
  const size_t magic_len = sizeof(kSpotFileMagic);
  const size_t prefix = std::min(bytes.size(), magic_len);
  if (std::memcmp(bytes.data(), kSpotFileMagic, prefix) != 0) {
    return InvalidArgumentError(src + " is not a panoloc spot file (it does not start with " +
                                "the magic \"PANOSPOT\")");
  }
  if (bytes.size() < kSpotFileHeaderBytes) {
    return DataLossError(src + " is truncated: " + std::to_string(bytes.size()) +
                         " bytes, shorter than the " + std::to_string(kSpotFileHeaderBytes) +
                         "-byte header");
  }
  const uint32_t version = GetLe32(bytes, 8);
  if (version == 0) {
    return DataLossError(src + " has file format version 0, which no panoloc writes (corrupt)");
  }
  if (version > kSpotFileFormatVersion) {
    return FailedPreconditionError(
        src + " has spot file format version " + std::to_string(version) +
        ", newer than this panoloc supports (up to " + std::to_string(kSpotFileFormatVersion) +
        "); upgrade panoloc to import it");
  }
  const uint32_t payload_len = GetLe32(bytes, 12);
  if (payload_len > kMaxSpotFilePayloadBytes) {
    return DataLossError(src + " declares a payload of " + std::to_string(payload_len) +
                         " bytes, more than the limit of " +
                         std::to_string(kMaxSpotFilePayloadBytes) + " (corrupt header)");
  }
  const size_t expected = kSpotFileHeaderBytes + payload_len + kSpotFileTrailerBytes;
  if (bytes.size() < expected) {
    return DataLossError(src + " is truncated: " + std::to_string(bytes.size()) +
                         " bytes, but its header announces " + std::to_string(expected));
  }
  if (bytes.size() > expected) {
    return DataLossError(src + " has " + std::to_string(bytes.size() - expected) +
                         " unexpected bytes after the checksum (expected " +
                         std::to_string(expected) + " bytes in all)");
  }
  const size_t body = kSpotFileHeaderBytes + payload_len;
  const uint32_t stored_crc = GetLe32(bytes, body);
  const uint32_t actual_crc = internal::Crc32(bytes.substr(0, body));
  if (stored_crc != actual_crc) {
    return DataLossError(src + " is corrupt: checksum mismatch (stored CRC-32 " +
                         Hex32(stored_crc) + ", computed " + Hex32(actual_crc) + ")");
  }
  proto::StoredSpot stored;
  if (!stored.ParseFromArray(bytes.data() + kSpotFileHeaderBytes, static_cast<int>(payload_len))) {
    return DataLossError(src + " is corrupt: its payload does not parse as a StoredSpot");
  }
  Spot spot;
  if (Status s = FromProto(stored, &spot); !s.ok()) {
    return Status{s.code, src + ": " + s.message};
  }
  return spot;
}

Status WriteSpotFile(const Spot& spot, const std::string& path) {
  if (Status s = Validate(spot); !s.ok()) return s;
  return internal::WriteFileAtomically(path, EncodeSpotFile(spot));
}

StatusOr<Spot> ReadSpotFile(const std::string& path) {
  StatusOr<std::string> bytes = internal::ReadFileToString(path, kMaxSpotFileBytes);
  if (!bytes.ok()) return bytes.status();
  return DecodeSpotFile(*bytes, path);
}

}  // namespace panoloc::storage
