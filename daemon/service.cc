#include "daemon/service.h"

#include <chrono>
#include <cstdio>
#include <random>

namespace panoloc::daemon {

namespace {

struct Instance {
  std::string id;
  int64_t start_time_us;
};

Instance MakeInstance() {
  std::random_device rd;
  const uint64_t bits = (static_cast<uint64_t>(rd()) << 32) ^ rd();
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(bits));
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  return {hex, std::chrono::duration_cast<std::chrono::microseconds>(now).count()};
}

// Made while the program loads, so that the start time is the process's.
const Instance kInstance = MakeInstance();

}  // namespace

proto::Reply MakeReply(uint64_t id, proto::Status::Code code, std::string message) {
  proto::Reply reply;
  reply.set_id(id);
  reply.mutable_status()->set_code(code);
  reply.mutable_status()->set_message(std::move(message));
  return reply;
}

const char* StatusCodeName(proto::Status::Code code) {
  // Names as in proto/api.proto, which are gRPC's.
  const std::string& name = proto::Status::Code_Name(code);
  return name.empty() ? "UNKNOWN_CODE" : name.c_str();
}

const std::string& DaemonInstanceId() { return kInstance.id; }
int64_t DaemonStartTimeUs() { return kInstance.start_time_us; }

void FillDaemonInstance(proto::HelloReply* hello) {
  hello->set_daemon_instance_id(kInstance.id);
  hello->set_daemon_start_time_us(kInstance.start_time_us);
}

}  // namespace panoloc::daemon
