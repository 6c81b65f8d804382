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

bool IsLoopbackPeer(const boost::asio::ip::address& address) {
  if (address.is_v6() && address.to_v6().is_v4_mapped()) {
    return address.to_v6().to_v4().is_loopback();
  }
  return address.is_loopback();
}

bool IsLoopbackPeer(const std::string& numeric_address) {
  boost::system::error_code ec;
  const auto address = boost::asio::ip::make_address(numeric_address, ec);
  return !ec && IsLoopbackPeer(address);
}

bool TokenEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

TokenCheck CheckToken(std::string_view presented, std::string_view token,
                      std::string_view watch_token, bool token_required) {
  if (presented.empty()) return token_required ? TokenCheck::kMissingToken : TokenCheck::kFull;
  // Both compared, in constant time, whichever matches.
  const bool full = !token.empty() && TokenEquals(presented, token);
  const bool watcher = !watch_token.empty() && TokenEquals(presented, watch_token);
  if (full) return TokenCheck::kFull;
  if (watcher) return TokenCheck::kReadOnly;
  return TokenCheck::kWrongToken;
}

}  // namespace panoloc::daemon
