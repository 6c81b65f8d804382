#ifndef PANOLOC_DAEMON_REQUEST_CHECKS_H_
#define PANOLOC_DAEMON_REQUEST_CHECKS_H_

#include <google/protobuf/message.h>

#include <string>

#include "daemon/service.h"
#include "proto/api.pb.h"

namespace panoloc::daemon {

// Checks the values of a request against their physical ranges (docs/security.md, "Range
// checks"): positions within storage::kMaxCoordinateM of the origin, headings within one turn,
// everything finite. Returns an empty string when the request is acceptable, otherwise a message
// naming the field (e.g. "start_goal.learn_spot.position.x_m is 1e+308 m; ...").
std::string CheckRequest(const proto::Request& request);

// Checks every floating-point field set in `message` (recursively) against the range its name's
// unit suffix implies: all finite; "_s" (seconds, and rates per second) in [0, 86400]; "_m"
// within +-storage::kMaxCoordinateM; "_deg" within +-3600. Returns a message naming the field
// by its path (e.g. "learning.max_duration_s is inf; ..."), or empty. Used for configuration
// files, whose values are otherwise checked only where the engine uses them.
std::string CheckValueRanges(const google::protobuf::Message& message,
                             const std::string& prefix = "");

// A Service in front of another: refuses a request that fails CheckRequest with
// INVALID_ARGUMENT naming the field, and passes every other request on unchanged. The engine
// behind it never sees a value out of range.
// It also fills GetStatusReply's disk figures from the file system of `data_dir` (when given).
class CheckedService : public Service {
 public:
  explicit CheckedService(Service* inner, std::string data_dir = {})
      : inner_(inner), data_dir_(std::move(data_dir)) {}
  void Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) override;

 private:
  Service* inner_;
  std::string data_dir_;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_REQUEST_CHECKS_H_
