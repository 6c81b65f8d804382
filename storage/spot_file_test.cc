#include "storage/spot_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "proto/store.pb.h"
#include "storage/conversions.h"
#include "storage/internal/crc32.h"
#include "storage/testing/test_records.h"

namespace panoloc::storage {
namespace {

using testing::ExpectSpotsEqual;
using ::testing::HasSubstr;
using testing::RandomSpot;
using testing::TempDir;

uint32_t Le32(const std::string& b, size_t at) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= uint32_t{static_cast<unsigned char>(b[at + i])} << (8 * i);
  return v;
}

void SetLe32(std::string* b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) (*b)[at + i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}

// Recomputes the trailing CRC after a deliberate edit, so that a test reaches the check after it.
void FixCrc(std::string* b) {
  SetLe32(b, b->size() - 4, internal::Crc32(std::string_view(*b).substr(0, b->size() - 4)));
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(Crc32Test, MatchesTheStandardCheckValue) {
  EXPECT_EQ(internal::Crc32("123456789"), 0xCBF43926u);
  EXPECT_EQ(internal::Crc32(""), 0u);
  // Incremental use gives the same result as one call.
  EXPECT_EQ(internal::Crc32("6789", internal::Crc32("12345")), 0xCBF43926u);
}

TEST(SpotFileTest, RoundTripsASpot) {
  const Spot spot = RandomSpot("hall", 1);
  StatusOr<Spot> back = DecodeSpotFile(EncodeSpotFile(spot));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ExpectSpotsEqual(spot, *back);
}

TEST(SpotFileTest, HasTheDocumentedLayout) {
  const Spot spot = RandomSpot("hall", 2);
  const std::string file = EncodeSpotFile(spot);
  EXPECT_EQ(file.substr(0, 8), "PANOSPOT");
  EXPECT_EQ(Le32(file, 8), kSpotFileFormatVersion);
  const uint32_t n = Le32(file, 12);
  ASSERT_EQ(file.size(), 16u + n + 4u);
  proto::StoredSpot payload;
  ASSERT_TRUE(payload.ParseFromString(file.substr(16, n)));
  EXPECT_EQ(payload.name(), "hall");
  EXPECT_EQ(Le32(file, 16 + n), internal::Crc32(std::string_view(file).substr(0, 16 + n)));
}

TEST(SpotFileTest, TruncatedAtAnyLengthIsAClearError) {
  const std::string file = EncodeSpotFile(RandomSpot("hall", 3));
  for (size_t len = 0; len < file.size(); len += (len < 40 ? 1 : 997)) {
    StatusOr<Spot> r = DecodeSpotFile(std::string_view(file).substr(0, len), "cut.spot");
    ASSERT_FALSE(r.ok()) << "length " << len;
    EXPECT_EQ(r.status().code, StatusCode::kDataLoss) << "length " << len;
    EXPECT_THAT(r.status().message, HasSubstr("'cut.spot'"));
    if (len == 0) {
      EXPECT_THAT(r.status().message, HasSubstr("empty"));
    } else {
      EXPECT_THAT(r.status().message, HasSubstr("truncated")) << "length " << len;
    }
  }
  StatusOr<Spot> last = DecodeSpotFile(std::string_view(file).substr(0, file.size() - 1));
  EXPECT_THAT(last.status().message, HasSubstr("truncated"));
}

TEST(SpotFileTest, BadMagicIsNotASpotFile) {
  std::string file = EncodeSpotFile(RandomSpot("hall", 4));
  file[3] = 'X';
  StatusOr<Spot> r = DecodeSpotFile(file, "photo.jpg");
  EXPECT_EQ(r.status().code, StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message, HasSubstr("'photo.jpg' is not a panoloc spot file"));
  EXPECT_EQ(DecodeSpotFile("GIF89a").status().code, StatusCode::kInvalidArgument);
}

TEST(SpotFileTest, NewerFormatVersionIsRefusedNamingBothVersions) {
  std::string file = EncodeSpotFile(RandomSpot("hall", 5));
  SetLe32(&file, 8, 2);
  FixCrc(&file);
  StatusOr<Spot> r = DecodeSpotFile(file, "new.spot");
  EXPECT_EQ(r.status().code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message, HasSubstr("format version 2"));
  EXPECT_THAT(r.status().message, HasSubstr("up to 1"));
  // Even when the rest of the file does not look like version 1 at all.
  SetLe32(&file, 12, 0xFFFFFFFF);
  EXPECT_EQ(DecodeSpotFile(file).status().code, StatusCode::kFailedPrecondition);
}

TEST(SpotFileTest, NewerStoredSpotVersionInsideIsRefused) {
  proto::StoredSpot p = ToProto(RandomSpot("hall", 6));
  p.set_format_version(3);
  std::string payload;
  p.SerializeToString(&payload);
  std::string file = EncodeSpotFile(RandomSpot("hall", 6));
  file = file.substr(0, 12);
  file.append(4, '\0');
  SetLe32(&file, 12, static_cast<uint32_t>(payload.size()));
  file += payload;
  file.append(4, '\0');
  FixCrc(&file);
  StatusOr<Spot> r = DecodeSpotFile(file);
  EXPECT_EQ(r.status().code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message, HasSubstr("StoredSpot format version 3"));
}

TEST(SpotFileTest, BadChecksumIsDataLoss) {
  std::string file = EncodeSpotFile(RandomSpot("hall", 7));
  file[1000] ^= 0x01;
  StatusOr<Spot> r = DecodeSpotFile(file, "flipped.spot");
  EXPECT_EQ(r.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(r.status().message, HasSubstr("checksum mismatch"));
  EXPECT_THAT(r.status().message, HasSubstr("'flipped.spot'"));
  // A corrupt checksum itself is reported the same way.
  file = EncodeSpotFile(RandomSpot("hall", 7));
  file.back() ^= 0x40;
  EXPECT_THAT(DecodeSpotFile(file).status().message, HasSubstr("checksum mismatch"));
}

TEST(SpotFileTest, TrailingBytesAndHugeLengthAreDataLoss) {
  std::string file = EncodeSpotFile(RandomSpot("hall", 8));
  StatusOr<Spot> r = DecodeSpotFile(file + "xyz");
  EXPECT_EQ(r.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(r.status().message, HasSubstr("3 unexpected bytes"));
  SetLe32(&file, 12, 0x7FFFFFFF);
  r = DecodeSpotFile(file);
  EXPECT_EQ(r.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(r.status().message, HasSubstr("more than the limit"));
}

TEST(SpotFileTest, UnparsableOrInvalidPayloadWithGoodChecksum) {
  std::string file = EncodeSpotFile(RandomSpot("hall", 9));
  const uint32_t n = Le32(file, 12);
  for (uint32_t i = 0; i < n; ++i) file[16 + i] = static_cast<char>(0xFF);
  FixCrc(&file);
  StatusOr<Spot> r = DecodeSpotFile(file);
  EXPECT_EQ(r.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(r.status().message, HasSubstr("does not parse"));

  proto::StoredSpot p = ToProto(RandomSpot("hall", 9));
  p.set_self_confidence(2.0);
  std::string payload;
  p.SerializeToString(&payload);
  file = std::string("PANOSPOT") + std::string(8, '\0') + payload + std::string(4, '\0');
  SetLe32(&file, 8, 1);
  SetLe32(&file, 12, static_cast<uint32_t>(payload.size()));
  FixCrc(&file);
  r = DecodeSpotFile(file);
  EXPECT_EQ(r.status().code, StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message, HasSubstr("self_confidence is 2"));
}

TEST(SpotFileTest, WritesAtomicallyAndReadsBack) {
  TempDir dir;
  const std::string path = dir.File("hall.spot");
  const Spot first = RandomSpot("hall", 10);
  ASSERT_TRUE(WriteSpotFile(first, path).ok());
  const Spot second = RandomSpot("hall", 11);
  ASSERT_TRUE(WriteSpotFile(second, path).ok());  // replaces
  StatusOr<Spot> back = ReadSpotFile(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ExpectSpotsEqual(second, *back);
  // Nothing but the file itself is left in the directory.
  int entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
    ++entries;
    EXPECT_EQ(e.path().filename(), "hall.spot");
  }
  EXPECT_EQ(entries, 1);
  EXPECT_EQ(ReadAll(path), EncodeSpotFile(second));
}

TEST(SpotFileTest, ReadingAMissingFileIsNotFound) {
  TempDir dir;
  StatusOr<Spot> r = ReadSpotFile(dir.File("nope.spot"));
  EXPECT_EQ(r.status().code, StatusCode::kNotFound);
  EXPECT_THAT(r.status().message, HasSubstr("nope.spot"));
}

TEST(SpotFileTest, WritingAnInvalidSpotOrIntoAMissingDirectoryFails) {
  TempDir dir;
  Spot spot = RandomSpot("hall", 12);
  spot.name = "";
  EXPECT_EQ(WriteSpotFile(spot, dir.File("x.spot")).code, StatusCode::kInvalidArgument);
  const Status s = WriteSpotFile(RandomSpot("hall", 12), dir.File("no/such/dir/x.spot"));
  EXPECT_EQ(s.code, StatusCode::kNotFound);
  EXPECT_THAT(s.message, HasSubstr("x.spot"));
}

}  // namespace
}  // namespace panoloc::storage
