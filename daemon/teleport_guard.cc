#include "daemon/teleport_guard.h"

#include <cmath>
#include <numbers>

namespace panoloc::daemon {

void TeleportGuard::Handle(uint64_t session_id, const proto::Request& request, ReplyFn reply) {
  if (sim_ && request.body_case() == proto::Request::kSimTeleport) {
    const auto& t = request.sim_teleport();
    if (std::isfinite(t.x_m()) && std::isfinite(t.y_m()) && std::isfinite(t.heading_deg())) {
      const std::string why =
          sim_->WhyCannotStand({t.x_m(), t.y_m(), t.heading_deg() * std::numbers::pi / 180.0});
      if (!why.empty()) {
        reply(MakeReply(request.id(), proto::Status::INVALID_ARGUMENT,
                        "cannot teleport the robot there: " + why));
        return;
      }
    }
  }
  inner_->Handle(session_id, request, std::move(reply));
}

}  // namespace panoloc::daemon
