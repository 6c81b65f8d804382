#ifndef PANOLOC_DAEMON_ACCESS_H_
#define PANOLOC_DAEMON_ACCESS_H_

// What a client may ask, by the token it authenticated with (docs/security.md, "The watch
// token"): the full token (or none, on loopback) allows every request; the watch token only
// the requests that change nothing. The one classification of every request type is here, and
// the checks the TCP API and the web gateway share: whether a peer is on loopback and what a
// presented token allows.

#include <boost/asio/ip/address.hpp>
#include <string>
#include <string_view>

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

// Whether a connection's peer address is on loopback: 127.0.0.0/8, ::1, or an IPv4-mapped
// ::ffff:127.x.y.z. Only numeric addresses: a name (even "localhost") is not resolved and is not
// loopback.
bool IsLoopbackPeer(const boost::asio::ip::address& address);
bool IsLoopbackPeer(const std::string& numeric_address);

// Constant-time comparison, so that a wrong token does not leak how much of it was right (the
// time depends only on the lengths).
bool TokenEquals(std::string_view a, std::string_view b);

// What a client's token gets it.
enum class TokenCheck {
  kFull,          // the token, or no token where none is required
  kReadOnly,      // the watch token
  kMissingToken,  // no token where one is required
  kWrongToken,    // a token that is neither
};

// The one token rule of the API and the web gateway: a presented token is always checked,
// against `token` and `watch_token` (both compared, whichever matches; an empty one matches
// nothing); without one the client has full access unless `token_required`.
TokenCheck CheckToken(std::string_view presented, std::string_view token,
                      std::string_view watch_token, bool token_required);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_ACCESS_H_
