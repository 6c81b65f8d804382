#ifndef PANOLOC_PROTO_FRAMING_H_
#define PANOLOC_PROTO_FRAMING_H_

// The wire framing of the panolocd API (docs/protocol.md, "Framing"): each message is a
// base-128 varint length followed by that many bytes of a serialized proto::Envelope. One codec
// for both ends: the daemon's server and the client library (both depend on proto/).

#include <google/protobuf/message_lite.h>

#include <cstddef>
#include <cstdint>
#include <string>

namespace panoloc::wire {

// The largest payload accepted, bytes. Frames announcing more are refused before anything is
// allocated for them; a payload is stored as its bytes arrive, never reserved from the announced
// length, so a peer that announces a large frame and sends little costs little.
inline constexpr size_t kMaxFrameBytes = 1 << 20;

// Appends the varint encoding of `value` to `out`.
void AppendVarint(uint64_t value, std::string* out);

// Serializes `message` with its length prefix.
std::string EncodeFrame(const google::protobuf::MessageLite& message);

// Incremental decoder: feed it bytes as they arrive; it yields whole payloads.
class FrameDecoder {
 public:
  enum class Result {
    kNeedMore,   // all input consumed, no complete frame yet
    kFrame,      // a frame is complete: payload() holds it; call Feed again for the rest
    kTooLarge,   // the length prefix announced more than max_frame_bytes (see announced())
    kBadPrefix,  // the length prefix is not a valid varint (more than 10 bytes)
  };

  explicit FrameDecoder(size_t max_frame_bytes = kMaxFrameBytes);

  // Consumes bytes from [data, data + size) until a frame completes or the input is used up;
  // `*consumed` says how many. After kTooLarge or kBadPrefix the decoder stays in that state.
  Result Feed(const uint8_t* data, size_t size, size_t* consumed);

  // The payload of the last complete frame (valid after kFrame until the next Feed).
  const std::string& payload() const { return payload_; }
  // The length the refused frame announced (after kTooLarge).
  uint64_t announced() const { return length_; }
  // Changes the cap for frames whose length prefix has not been read yet (e.g. raised after a
  // handshake, which is checked against a smaller cap).
  void set_max_frame_bytes(size_t max_frame_bytes) { max_frame_bytes_ = max_frame_bytes; }
  size_t max_frame_bytes() const { return max_frame_bytes_; }

 private:
  size_t max_frame_bytes_;
  bool in_prefix_ = true;
  int prefix_bytes_ = 0;
  uint64_t length_ = 0;
  std::string payload_;
  Result failed_ = Result::kNeedMore;
};

}  // namespace panoloc::wire

#endif  // PANOLOC_PROTO_FRAMING_H_
