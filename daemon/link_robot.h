#ifndef PANOLOC_DAEMON_LINK_ROBOT_H_
#define PANOLOC_DAEMON_LINK_ROBOT_H_

// The link backend of the robot seam: a robot in another process (or on another machine) that
// connects to panolocd and speaks the robot link (proto/link.proto, docs/robots.md). Depends on
// the Robot interface only.

#include <memory>
#include <string>

#include "core/camera.h"
#include "daemon/robot.h"

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace panoloc::daemon {

struct LinkRobotOptions {
  std::string address = "127.0.0.1";  // where the daemon listens for the robot
  uint16_t port = 7879;
  // The camera the daemon localizes with (the stored colour table and spots are for it). A
  // robot announcing another camera is refused, naming the --robot options that would fit it.
  core::CameraIntrinsics camera;
  // A connected robot that sends no frame for this long is a stalled camera (a fault); with no
  // robot connected, the engine waits this long for one before it reports the fault.
  double timeout_s = 5.0;
  // When not empty, a robot's Hello must carry this token.
  std::string token;
  // When set, a robot beyond loopback must speak TLS with this context (one on loopback may
  // speak plain); a plain one is refused, saying so.
  std::shared_ptr<boost::asio::ssl::context> tls;
};

// Parses "link:ADDR:PORT[,width=W][,height=H][,hfov_deg=F][,timeout_s=T]". Error text, empty on
// success.
std::string ParseLinkRobotSpec(const std::string& spec, LinkRobotOptions* options);

// True when `spec` names a robot backend that MakeExternalRobot makes: "link:..." or
// "replay:FILE" (a recording, daemon/recorder.h).
bool IsExternalRobotSpec(const std::string& spec);

// Listens on the link address at once (so a robot can connect before the engine starts). Null
// with `*error` set when the address cannot be bound.
std::unique_ptr<Robot> MakeLinkRobot(const LinkRobotOptions& options, std::string* error);

// The factory panolocd calls for such a spec; `token` is the API token
// (required from the robot when the link listens on a non-loopback address), `tls` the context
// of a link beyond loopback (null: plain). Null with `*error`.
std::unique_ptr<Robot> MakeExternalRobot(const std::string& spec, const std::string& token,
                                         std::string* error,
                                         std::shared_ptr<boost::asio::ssl::context> tls = nullptr);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_LINK_ROBOT_H_
