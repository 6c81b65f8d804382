// Fuzz target: the daemon's configuration file (protobuf text format, proto/config.proto).

#include <cstddef>
#include <cstdint>
#include <string>

#include "daemon/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  panoloc::daemon::DaemonSettings settings;
  (void)panoloc::daemon::ApplyConfigText(std::string(reinterpret_cast<const char*>(data), size),
                                         "fuzz.conf", &settings);
  return 0;
}
