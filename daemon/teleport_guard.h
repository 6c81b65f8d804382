#ifndef PANOLOC_DAEMON_TELEPORT_GUARD_H_
#define PANOLOC_DAEMON_TELEPORT_GUARD_H_

#include "daemon/robot.h"
#include "daemon/service.h"

namespace panoloc::daemon {

// A Service in front of the engine that refuses a SimTeleport to where the fake robot cannot
// stand (outside the room, in a wall, in furniture) with INVALID_ARGUMENT naming the reason, and
// passes every other request on unchanged.
class TeleportGuard : public Service {
 public:
  // `sim` may be null (a real robot: the engine refuses teleports itself). Neither is owned.
  TeleportGuard(Service* inner, const SimulatorControl* sim) : inner_(inner), sim_(sim) {}

  void Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) override;

 private:
  Service* inner_;
  const SimulatorControl* sim_;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_TELEPORT_GUARD_H_
