// Monte Carlo localization's particles as PARTICLES events: the sample is bounded and every
// k-th of the set, the sink asks for one after every 5th pose event and publishes it after the
// next with that event's time, and the MCL estimator fills the tap when asked (and only then).

#include "daemon/particle_tap.h"

#include <gtest/gtest.h>

#include <cmath>
#include <mutex>
#include <numbers>
#include <vector>

#include "core/localizer.h"
#include "core/testing/textured_room.h"
#include "daemon/position_estimator.h"

namespace panoloc::daemon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

std::vector<core::MclParticle> Set(int n) {
  std::vector<core::MclParticle> set(n);
  for (int i = 0; i < n; ++i) {
    set[i].pose = Eigen::Vector3d(0.01 * i, -0.02 * i, (i % 8) * 90.0 * kDeg);
    set[i].weight = 1.0 / n;
  }
  return set;
}

TEST(SampleParticles, KeepsEveryKthOfALargeSetUpToTheLimit) {
  const proto::ParticlesEvent e = SampleParticles(Set(500));
  EXPECT_EQ(e.total(), 500u);
  ASSERT_EQ(e.particles_size(), 167);  // every 3rd
  EXPECT_LE(static_cast<size_t>(e.particles_size()), kMaxParticlesPerEvent);
  EXPECT_DOUBLE_EQ(e.particles(1).x_m(), 0.03);
  EXPECT_DOUBLE_EQ(e.particles(1).y_m(), -0.06);
  EXPECT_DOUBLE_EQ(e.particles(1).weight(), 1.0 / 500);
  for (const auto& p : e.particles()) {
    EXPECT_GT(p.heading_deg(), -180.0);
    EXPECT_LE(p.heading_deg(), 180.0);
  }
  EXPECT_NEAR(e.particles(1).heading_deg(), -90.0, 1e-9);  // 3 x 90 = 270 degrees
  EXPECT_EQ(SampleParticles(Set(120)).particles_size(), 120);
  EXPECT_EQ(SampleParticles(Set(201)).particles_size(), 101);
  EXPECT_EQ(SampleParticles({}).particles_size(), 0);
}

// Keeps what it is given.
class Collect : public EventSink {
 public:
  void Publish(proto::Event event, uint64_t owner) override {
    std::lock_guard<std::mutex> lock(mutex_);
    events.push_back(std::move(event));
  }
  std::mutex mutex_;
  std::vector<proto::Event> events;
};

proto::Event Pose(double t) {
  proto::Event e;
  e.set_time_s(t);
  e.mutable_pose()->mutable_pose()->set_valid(true);
  return e;
}

TEST(ParticleEventSink, AsksAfterEveryFifthPoseEventAndPublishesAfterTheNext) {
  Collect out;
  ParticleTap tap;
  ParticleEventSink sink(&out, &tap);
  proto::Event state;
  state.mutable_state()->set_state(proto::ENGINE_STATE_LOCALIZING);
  sink.Publish(state, 0);
  for (int k = 1; k <= 4; ++k) sink.Publish(Pose(k), 0);
  EXPECT_FALSE(tap.Wanted());
  sink.Publish(Pose(5), 0);
  EXPECT_TRUE(tap.Wanted());
  // The estimator fills it on the next frame; that frame's pose event brings it out.
  tap.Put(SampleParticles(Set(10)));
  EXPECT_FALSE(tap.Wanted());
  sink.Publish(Pose(6), 0);
  ASSERT_EQ(out.events.size(), 8u);
  EXPECT_TRUE(out.events[0].has_state());
  EXPECT_TRUE(out.events[6].has_pose());
  ASSERT_TRUE(out.events[7].has_particles());
  EXPECT_EQ(out.events[7].time_s(), 6.0);
  EXPECT_EQ(out.events[7].particles().particles_size(), 10);
  // Nothing more until the next sample.
  for (int k = 7; k <= 12; ++k) sink.Publish(Pose(k), 0);
  EXPECT_EQ(out.events.size(), 14u);
  EXPECT_TRUE(tap.Wanted());
}

TEST(ParticleEventSink, PublishesNothingWhenNoSampleCame) {
  // With position_method "multi_spot" nobody fills the tap: pose events only.
  Collect out;
  ParticleTap tap;
  ParticleEventSink sink(&out, &tap);
  for (int k = 1; k <= 20; ++k) sink.Publish(Pose(k), 0);
  EXPECT_EQ(out.events.size(), 20u);
  for (const auto& e : out.events) EXPECT_TRUE(e.has_pose());
}

TEST(MclParticleTap, TheEstimatorFillsTheTapOnlyWhenAsked) {
  const auto room = core::testing::TexturedRoom::Irregular(5, 10);
  std::vector<core::LocalizerSpot> spots;
  const std::vector<Eigen::Vector2d> at = {{-0.6, -0.5}, {0.7, -0.4}};
  for (size_t j = 0; j < at.size(); ++j) {
    auto panorama = std::make_shared<core::PanoramaModel>(room.LearnSpot(at[j], 0.0));
    std::string name = "s";
    name += std::to_string(j);
    spots.push_back({name, at[j], 1.0,
                     std::make_shared<core::MatchModel>(*panorama, core::AlignmentOptions{}),
                     panorama});
  }
  MclEstimatorOptions o;
  o.camera_offset = false;
  o.particle_tap = std::make_shared<ParticleTap>();
  const auto estimator = MakeMclPositionEstimator(o, core::MultiSpotOptions{});
  core::LocalizerOptions lo;
  lo.keep_sector_correlation = true;
  core::Localizer localizer(lo, spots);
  estimator->SetSpots(spots);
  auto frame = [&](double odom) {
    const core::LocalizationResult r =
        localizer.Update(room.View(Eigen::Vector3d(0.2, 0.0, odom), odom, 60.0 * kDeg), odom);
    estimator->Update(r, localizer.multi_spot().confidences(), Odometry{0.0, 0.0, odom},
                      core::JointState{});
  };
  frame(0.0);
  EXPECT_FALSE(o.particle_tap->Take().has_value()) << "filled without being asked";
  o.particle_tap->Request();
  frame(0.2);
  const auto sample = o.particle_tap->Take();
  ASSERT_TRUE(sample.has_value());
  EXPECT_EQ(sample->total(), static_cast<uint32_t>(o.mcl.num_particles));
  EXPECT_LE(static_cast<size_t>(sample->particles_size()), kMaxParticlesPerEvent);
  EXPECT_GT(sample->particles_size(), 0);
  double weight = 0.0;
  for (const auto& p : sample->particles()) weight += p.weight();
  EXPECT_GT(weight, 0.0);
  EXPECT_LE(weight, 1.0 + 1e-9);
  frame(0.4);
  EXPECT_FALSE(o.particle_tap->Take().has_value()) << "one sample per request";
}

}  // namespace
}  // namespace panoloc::daemon
