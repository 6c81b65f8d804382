#ifndef PANOLOC_DAEMON_LINK_CODEC_H_
#define PANOLOC_DAEMON_LINK_CODEC_H_

// The robot link's pixel formats and state messages (proto/link.proto, docs/robots.md), shared
// by the daemon's LinkRobot and the robot-side programs (panoloc-simbot).

#include <string>

#include "core/camera.h"
#include "core/image.h"
#include "proto/link.pb.h"

namespace panoloc::link {

// The link protocol version this build speaks (Hello.link_version).
inline constexpr uint32_t kLinkVersion = 1;

// "YCbCr 4:4:4", "YCbCr 4:2:2", "JPEG", or "unspecified".
std::string PixelFormatName(PixelFormat format);

// Encodes `image` in `format` into `*data`. 4:2:2 averages the chroma of each pixel pair; JPEG
// uses `jpeg_quality` (1..100). Returns the error text, empty on success.
std::string EncodeImage(const core::YCbCrImage& image, PixelFormat format, int jpeg_quality,
                        std::string* data);

// Decodes a frame's pixels, which must be `width` x `height` in `format`. Returns the error
// text naming the problem (wrong size, truncated or corrupt JPEG), empty on success.
std::string DecodeImage(PixelFormat format, int width, int height, const std::string& data,
                        core::YCbCrImage* image);

// State messages to and from core's structures.
JointStates ToLink(const core::JointState& joints, double time_s);
core::JointState FromLink(const JointStates& joints);

}  // namespace panoloc::link

#endif  // PANOLOC_DAEMON_LINK_CODEC_H_
