#include "proto/framing.h"

#include <gtest/gtest.h>

#include "proto/api.pb.h"

namespace panoloc::wire {
namespace {

std::vector<std::string> FeedAll(FrameDecoder* decoder, const std::string& bytes, size_t chunk,
                                 FrameDecoder::Result* last) {
  std::vector<std::string> frames;
  size_t pos = 0;
  *last = FrameDecoder::Result::kNeedMore;
  while (pos < bytes.size()) {
    const size_t n = std::min(chunk, bytes.size() - pos);
    size_t off = 0;
    while (off < n) {
      size_t used = 0;
      *last =
          decoder->Feed(reinterpret_cast<const uint8_t*>(bytes.data() + pos + off), n - off, &used);
      off += used;
      if (*last == FrameDecoder::Result::kFrame) {
        frames.push_back(decoder->payload());
      } else if (*last != FrameDecoder::Result::kNeedMore) {
        return frames;
      }
    }
    pos += n;
  }
  return frames;
}

TEST(FramingTest, VarintEncoding) {
  std::string out;
  AppendVarint(0, &out);
  AppendVarint(127, &out);
  AppendVarint(300, &out);
  EXPECT_EQ(out, std::string("\x00\x7f\xac\x02", 4));
}

TEST(FramingTest, RoundTripsEnvelopesInAnyChunking) {
  std::string stream;
  for (int i = 0; i < 5; ++i) {
    proto::Envelope env;
    env.mutable_request()->set_id(i + 1);
    env.mutable_request()->mutable_hello()->set_client_name(std::string(i * 100, 'x'));
    stream += EncodeFrame(env);
  }
  stream += EncodeFrame(proto::Envelope());  // an empty message is a zero-length frame
  for (size_t chunk : {size_t{1}, size_t{3}, size_t{64}, stream.size()}) {
    FrameDecoder decoder;
    FrameDecoder::Result last;
    auto frames = FeedAll(&decoder, stream, chunk, &last);
    ASSERT_EQ(frames.size(), 6u) << "chunk " << chunk;
    for (int i = 0; i < 5; ++i) {
      proto::Envelope env;
      ASSERT_TRUE(env.ParseFromString(frames[i]));
      EXPECT_EQ(env.request().id(), static_cast<uint64_t>(i + 1));
      EXPECT_EQ(env.request().hello().client_name().size(), static_cast<size_t>(i * 100));
    }
    EXPECT_TRUE(frames[5].empty());
  }
}

TEST(FramingTest, RefusesOversizedFrameFromThePrefixAlone) {
  std::string prefix;
  AppendVarint(kMaxFrameBytes + 1, &prefix);
  FrameDecoder decoder;
  size_t used = 0;
  auto r = decoder.Feed(reinterpret_cast<const uint8_t*>(prefix.data()), prefix.size(), &used);
  EXPECT_EQ(r, FrameDecoder::Result::kTooLarge);
  EXPECT_EQ(decoder.announced(), kMaxFrameBytes + 1);
  EXPECT_LT(decoder.payload().capacity(), 1024u);  // nothing was allocated for it
  // The decoder stays refused.
  r = decoder.Feed(reinterpret_cast<const uint8_t*>("\x01"), 1, &used);
  EXPECT_EQ(r, FrameDecoder::Result::kTooLarge);
}

TEST(FramingTest, AnnouncedSizeIsNotReservedBeforeThePayloadArrives) {
  FrameDecoder decoder(kMaxFrameBytes);
  std::string bytes;
  AppendVarint(kMaxFrameBytes, &bytes);  // the cap, announced ...
  bytes += std::string(10, 'x');         // ... and 10 bytes sent
  size_t used = 0;
  EXPECT_EQ(decoder.Feed(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), &used),
            FrameDecoder::Result::kNeedMore);
  EXPECT_EQ(used, bytes.size());
  EXPECT_LT(decoder.payload().capacity(), 4096u);
}

TEST(FramingTest, CapCanBeRaisedForLaterFrames) {
  FrameDecoder decoder(16);
  std::string bytes;
  AppendVarint(100, &bytes);
  size_t used = 0;
  FrameDecoder small(16);
  EXPECT_EQ(small.Feed(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), &used),
            FrameDecoder::Result::kTooLarge);
  decoder.set_max_frame_bytes(1000);
  bytes += std::string(100, 'y');
  EXPECT_EQ(decoder.Feed(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), &used),
            FrameDecoder::Result::kFrame);
  EXPECT_EQ(decoder.payload(), std::string(100, 'y'));
}

TEST(FramingTest, AcceptsFrameOfExactlyTheCap) {
  std::string stream;
  AppendVarint(kMaxFrameBytes, &stream);
  stream += std::string(kMaxFrameBytes, 'a');
  FrameDecoder decoder;
  FrameDecoder::Result last;
  auto frames = FeedAll(&decoder, stream, 4096, &last);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].size(), kMaxFrameBytes);
}

TEST(FramingTest, RefusesOverlongVarint) {
  const std::string bad(11, '\xff');
  FrameDecoder decoder(std::numeric_limits<size_t>::max());
  FrameDecoder::Result last;
  FeedAll(&decoder, bad, 1, &last);
  EXPECT_EQ(last, FrameDecoder::Result::kBadPrefix);
}

}  // namespace
}  // namespace panoloc::wire
