#ifndef PANOLOC_DAEMON_ACCESS_H_
#define PANOLOC_DAEMON_ACCESS_H_

// What a client may ask, by the token it authenticated with (docs/security.md, "The watch
// token"): the full token (or none, on loopback) allows every request; the watch token only
// the requests that change nothing. The one classification of every request type is here.

#include <string>

#include "proto/api.pb.h"

namespace panoloc::daemon {

enum class Access {
  kFull,      // the token, or no token on loopback
  kReadOnly,  // the watch token
};

enum class RequestClass {
  kHandshake,     // Hello
  kReadOnly,      // changes nothing: status, listings, results, subscribe, export, true pose
  kMutating,      // changes the library, the robot or the simulator, or a goal
  kUnclassified,  // a body this build does not know (BODY_NOT_SET or a future field)
};

// The class of a request body. Every case of Request.body is listed in a switch without a
// default, so that a new request type does not compile (-Wswitch, -Werror) until it is classed.
RequestClass ClassOf(proto::Request::BodyCase body);

// The request body's field name in proto/api.proto ("forget_spot"), or "unknown request".
std::string RequestName(proto::Request::BodyCase body);

// Empty when `access` allows `request`, else the PERMISSION_DENIED message naming it. Hello and
// unknown bodies are allowed here (they are answered by the handshake and the unknown-type
// reply).
std::string CheckAccess(Access access, const proto::Request& request);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_ACCESS_H_
