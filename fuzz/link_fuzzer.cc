// Fuzz target: the bytes a robot sends on the link (docs/robots.md), as the daemon reads them.
// Frames are cut by the decoder, parsed as RobotMessages; the joint states are converted, and a
// Frame's pixels decoded in its own format and size (up to 640 x 480: the daemon takes only the
// camera it was started with, and its link frames are at most 1 MiB).

#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/image.h"
#include "daemon/link_codec.h"
#include "proto/framing.h"
#include "proto/link.pb.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // protobuf's line about every string that is not UTF-8 (the daemon rate-limits them).
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);
  (void)quiet;
  panoloc::wire::FrameDecoder decoder;
  size_t pos = 0;
  while (pos < size) {
    size_t used = 0;
    const auto result = decoder.Feed(data + pos, size - pos, &used);
    pos += used;
    if (result != panoloc::wire::FrameDecoder::Result::kFrame) break;
    panoloc::link::RobotMessage m;
    if (!m.ParseFromString(decoder.payload())) continue;
    if (m.has_joints()) (void)panoloc::link::FromLink(m.joints());
    if (!m.has_frame()) continue;
    const auto& f = m.frame();
    if (f.has_joints()) (void)panoloc::link::FromLink(f.joints());
    if (f.width() > 640 || f.height() > 480) continue;
    panoloc::core::YCbCrImage image;
    (void)panoloc::link::DecodeImage(f.pixel_format(), static_cast<int>(f.width()),
                                     static_cast<int>(f.height()), f.data(), &image);
  }
  return 0;
}
