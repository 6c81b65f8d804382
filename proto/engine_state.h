#ifndef PANOLOC_PROTO_ENGINE_STATE_H_
#define PANOLOC_PROTO_ENGINE_STATE_H_

// The engine's states (proto/api.proto, EngineState) by the names docs/daemon.md ("States") and
// docs/protocol.md use, for people: the CLI prints them, the daemon's messages say them.

#include "proto/api.pb.h"

namespace panoloc::proto {

inline const char* EngineStateName(EngineState state) {
  switch (state) {
    case ENGINE_STATE_IDLE:
      return "idle";
    case ENGINE_STATE_CALIBRATING:
      return "calibrating";
    case ENGINE_STATE_LEARNING:
      return "learning";
    case ENGINE_STATE_LOCALIZING:
      return "localizing";
    case ENGINE_STATE_GOING_TO_TARGET:
      return "going-to-target";
    case ENGINE_STATE_FAULT:
      return "fault";
    default:
      return "unspecified";
  }
}

}  // namespace panoloc::proto

#endif  // PANOLOC_PROTO_ENGINE_STATE_H_
