#include "proto/framing.h"

namespace panoloc::wire {

void AppendVarint(uint64_t value, std::string* out) {
  while (value >= 0x80) {
    out->push_back(static_cast<char>((value & 0x7f) | 0x80));
    value >>= 7;
  }
  out->push_back(static_cast<char>(value));
}

std::string EncodeFrame(const google::protobuf::MessageLite& message) {
  std::string body = message.SerializeAsString();
  std::string out;
  out.reserve(body.size() + 5);
  AppendVarint(body.size(), &out);
  out += body;
  return out;
}

FrameDecoder::FrameDecoder(size_t max_frame_bytes) : max_frame_bytes_(max_frame_bytes) {}

FrameDecoder::Result FrameDecoder::Feed(const uint8_t* data, size_t size, size_t* consumed) {
  *consumed = 0;
  if (failed_ != Result::kNeedMore) return failed_;
  size_t i = 0;
  while (i < size) {
    if (in_prefix_) {
      if (prefix_bytes_ == 0) {
        length_ = 0;
        payload_.clear();
        // Give back the room of a large frame rather than keep it for every later small one.
        if (payload_.capacity() > 64 * 1024) std::string().swap(payload_);
      }
      const uint8_t b = data[i++];
      if (prefix_bytes_ == 9 && b > 1) {  // would overflow 64 bits
        failed_ = Result::kBadPrefix;
        break;
      }
      length_ |= static_cast<uint64_t>(b & 0x7f) << (7 * prefix_bytes_);
      ++prefix_bytes_;
      if (b & 0x80) {
        if (prefix_bytes_ == 10) {
          failed_ = Result::kBadPrefix;
          break;
        }
        continue;
      }
      in_prefix_ = false;
      prefix_bytes_ = 0;
      if (length_ > max_frame_bytes_) {
        failed_ = Result::kTooLarge;
        break;
      }
      if (length_ == 0) {
        in_prefix_ = true;
        *consumed = i;
        return Result::kFrame;
      }
      continue;
    }
    const size_t want = length_ - payload_.size();
    const size_t take = std::min(want, size - i);
    payload_.append(reinterpret_cast<const char*>(data + i), take);
    i += take;
    if (payload_.size() == length_) {
      in_prefix_ = true;
      *consumed = i;
      return Result::kFrame;
    }
  }
  *consumed = i;
  return failed_;
}

}  // namespace panoloc::wire
