#include "daemon/access.h"

namespace panoloc::daemon {

RequestClass ClassOf(proto::Request::BodyCase body) {
  using R = proto::Request;
  switch (body) {
    case R::kHello:
      return RequestClass::kHandshake;
    case R::kGetStatus:
    case R::kSubscribe:
    case R::kGetGoalResult:
    case R::kListSpots:
    case R::kListTargets:
    case R::kExportSpot:
    case R::kSimTruePose:
      return RequestClass::kReadOnly;
    case R::kStartGoal:
    case R::kCancelGoal:
    case R::kRenameSpot:
    case R::kForgetSpot:
    case R::kRenameTarget:
    case R::kForgetTarget:
    case R::kMemorizeTarget:
    case R::kImportSpot:
    case R::kSimTeleport:
    case R::kSimAdvance:
    case R::kClearFault:
      return RequestClass::kMutating;
    case R::BODY_NOT_SET:
      return RequestClass::kUnclassified;
  }
  return RequestClass::kUnclassified;
}

std::string RequestName(proto::Request::BodyCase body) {
  const auto* field = proto::Request::descriptor()->FindFieldByNumber(static_cast<int>(body));
  return field != nullptr ? field->name() : "unknown request";
}

std::string CheckAccess(Access access, const proto::Request& request) {
  if (access == Access::kFull || ClassOf(request.body_case()) != RequestClass::kMutating) {
    return {};
  }
  return RequestName(request.body_case()) +
         " changes the daemon's state, and this session authenticated with the watch token, "
         "which allows only requests that change nothing (status, lists, results, subscribe, "
         "export); use the token (`panolocd token`)";
}

}  // namespace panoloc::daemon
