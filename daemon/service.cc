#include "daemon/service.h"

namespace panoloc::daemon {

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

}  // namespace panoloc::daemon
