#ifndef PANOLOC_DAEMON_CONFIG_H_
#define PANOLOC_DAEMON_CONFIG_H_

#include <google/protobuf/message.h>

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

// Checks every field set in `message` (a configuration message of proto/config.proto, nested
// messages included) against its (valid) rule; the error names the field's path below
// `prefix` ("go_to.arrival_radius_m must be > 0, got -1"). Empty when all are valid.
std::string CheckFields(const google::protobuf::Message& message, const std::string& prefix);
// ... one scalar field of `message` at `path`.
std::string CheckValue(const google::protobuf::Message& message,
                       const google::protobuf::FieldDescriptor* field, const std::string& path);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_CONFIG_H_
