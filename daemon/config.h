#ifndef PANOLOC_DAEMON_CONFIG_H_
#define PANOLOC_DAEMON_CONFIG_H_

#include <cstdint>
#include <string>

#include "daemon/engine.h"
#include "daemon/robot.h"
#include "daemon/server.h"

namespace panoloc::daemon {

// Everything panolocd is configured with: defaults, then the config file, then flags.
struct DaemonSettings {
  EngineOptions engine;
  ServerOptions server;
  SimRobotOptions sim;
  std::string robot = "sim:living_room";
  std::string data_dir;
};

// Parses "ADDR:PORT" ("[::1]:7878" for IPv6). Error text, empty on success.
std::string ParseListenAddress(const std::string& text, std::string* address, uint16_t* port);

// True for 127.0.0.0/8, ::1 and "localhost".
bool IsLoopbackAddress(const std::string& address);

// Applies a DaemonConfig in protobuf text format (proto/config.proto) on top of `settings`.
// Unknown fields, syntax errors and bad values are errors naming the file, line and field.
std::string ApplyConfigText(const std::string& text, const std::string& filename,
                            DaemonSettings* settings);
std::string LoadConfigFile(const std::string& path, DaemonSettings* settings);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_CONFIG_H_
