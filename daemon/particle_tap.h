#ifndef PANOLOC_DAEMON_PARTICLE_TAP_H_
#define PANOLOC_DAEMON_PARTICLE_TAP_H_

// Monte Carlo localization's particles as events (the PARTICLES topic, ParticlesEvent of
// proto/api.proto), for the web page's map. The MCL position estimator fills a ParticleTap
// when asked (MclEstimatorOptions::particle_tap); ParticleEventSink, in front of the daemon's
// event sink, asks for a sample after every 5th PoseEvent and publishes it after the next one,
// with that event's time: the sample is of the frame that PoseEvent is about.

#include <atomic>
#include <cstdint>
#include <mutex>
#include <optional>
#include <vector>

#include "core/mcl.h"
#include "daemon/service.h"

namespace panoloc::daemon {

inline constexpr size_t kMaxParticlesPerEvent = 200;
inline constexpr int kPoseEventsPerParticlesEvent = 5;

// At most `max` particles of `set`: every k-th, k = ceil(size / max), as the event carries them.
proto::ParticlesEvent SampleParticles(const std::vector<core::MclParticle>& set,
                                      size_t max = kMaxParticlesPerEvent);

// Thread-safe hand-over of one sample from the engine's thread (the estimator) to the sink.
class ParticleTap {
 public:
  // The estimator: whether a sample is wanted now; then Put() it.
  bool Wanted() const { return wanted_.load(std::memory_order_acquire); }
  void Put(proto::ParticlesEvent sample);
  // The sink: ask for a sample of the next frame; take it (empty when none came).
  void Request() { wanted_.store(true, std::memory_order_release); }
  std::optional<proto::ParticlesEvent> Take();

 private:
  std::atomic<bool> wanted_{false};
  std::mutex mutex_;
  std::optional<proto::ParticlesEvent> sample_;
};

// Passes every event on to `inner`; after a PoseEvent it publishes the tap's sample, if one
// came, as a ParticlesEvent with the same time_s (to every session subscribed to PARTICLES).
class ParticleEventSink : public EventSink {
 public:
  ParticleEventSink(EventSink* inner, ParticleTap* tap) : inner_(inner), tap_(tap) {}
  void Publish(proto::Event event, uint64_t owner_session) override;

 private:
  EventSink* inner_;
  ParticleTap* tap_;
  std::mutex mutex_;
  uint64_t pose_events_ = 0;
};

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_PARTICLE_TAP_H_
