#include "daemon/particle_tap.h"

#include <cmath>
#include <numbers>

namespace panoloc::daemon {

proto::ParticlesEvent SampleParticles(const std::vector<core::MclParticle>& set, size_t max) {
  proto::ParticlesEvent out;
  out.set_total(static_cast<uint32_t>(set.size()));
  if (set.empty() || max == 0) return out;
  const size_t step = (set.size() + max - 1) / max;
  for (size_t i = 0; i < set.size(); i += step) {
    auto* p = out.add_particles();
    p->set_x_m(set[i].pose.x());
    p->set_y_m(set[i].pose.y());
    double deg = std::remainder(set[i].pose.z(), 2 * std::numbers::pi) * 180.0 / std::numbers::pi;
    if (deg <= -180.0) deg += 360.0;
    p->set_heading_deg(deg);
    p->set_weight(set[i].weight);
  }
  return out;
}

void ParticleTap::Put(proto::ParticlesEvent sample) {
  std::lock_guard<std::mutex> lock(mutex_);
  sample_ = std::move(sample);
  wanted_.store(false, std::memory_order_release);
}

std::optional<proto::ParticlesEvent> ParticleTap::Take() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::optional<proto::ParticlesEvent> out = std::move(sample_);
  sample_.reset();
  return out;
}

void ParticleEventSink::Publish(proto::Event event, uint64_t owner_session) {
  if (!event.has_pose()) return inner_->Publish(std::move(event), owner_session);
  const double time_s = event.time_s();
  inner_->Publish(std::move(event), owner_session);
  std::optional<proto::ParticlesEvent> sample;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sample = tap_->Take();
    if (++pose_events_ % kPoseEventsPerParticlesEvent == 0) tap_->Request();
  }
  if (!sample) return;
  proto::Event particles;
  particles.set_time_s(time_s);
  *particles.mutable_particles() = std::move(*sample);
  inner_->Publish(std::move(particles), 0);
}

}  // namespace panoloc::daemon
