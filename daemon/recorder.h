#ifndef PANOLOC_DAEMON_RECORDER_H_
#define PANOLOC_DAEMON_RECORDER_H_

// Recording and replay of a robot (docs/robots.md, "Record and replay"): an MCAP file with
// protobuf schemas (proto/link.proto), which Foxglove and the `mcap` tools open. Depends on the
// Robot interface only.
//
// Channels: /robot (link.Hello: the camera, once), /camera (link.Frame with the joints,
// odometry and, for the fake robot, the true pose at capture), /cmd/head, /cmd/body,
// /cmd/camera (link.HeadCommand, BodyCommand, CameraCommand) and /sim/teleport. Log and publish
// times are the robot's clock in nanoseconds; a command carries the time of the last frame
// before it.

#include <memory>
#include <string>

#include "daemon/robot.h"

namespace panoloc::daemon {

struct RecordOptions {
  std::string path;
  // 0: frames as lossless YCbCr 4:4:4 (replays to the same bearings); 1..100: JPEG quality.
  int jpeg_quality = 0;
};

// Wraps `robot`: everything it delivers and is told goes into the file as well. Null with
// `*error` when the file cannot be created.
std::unique_ptr<Robot> MakeRecordingRobot(std::unique_ptr<Robot> robot,
                                          const RecordOptions& options, std::string* error);

// A robot that plays a recording back open loop: its frames in order at their recorded times;
// commands are logged (to stderr, counted) and not obeyed. After the last frame NextFrame
// fails with "end of the recording". Null with `*error` when the file is not a readable
// recording.
std::unique_ptr<Robot> MakeReplayRobot(const std::string& path, std::string* error);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_RECORDER_H_
