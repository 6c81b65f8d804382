// The daemon's MCL position estimator with the parallax measurement: the spots' frames and
// depths are computed on a worker thread after SetSpots and installed at a fixed frame after it
// (BeginFrame), so the estimates are the same whatever the thread's timing.

#include "daemon/position_estimator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <condition_variable>
#include <iostream>
#include <memory>
#include <mutex>
#include <numbers>

#include "core/alignment.h"
#include "core/localizer.h"
#include "core/testing/textured_room.h"

namespace panoloc::daemon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Four spots 1.2 m apart in core's textured test room, their models learned in the map frame.
std::vector<core::LocalizerSpot> RoomSpots(const core::testing::TexturedRoom& room) {
  std::vector<core::LocalizerSpot> spots;
  const std::vector<Eigen::Vector2d> at = {{-0.6, -0.5}, {0.7, -0.4}, {0.5, 0.7}, {-0.5, 0.6}};
  for (size_t j = 0; j < at.size(); ++j) {
    auto panorama = std::make_shared<core::PanoramaModel>(room.LearnSpot(at[j], 0.0));
    std::string name = "s";
    name += std::to_string(j);
    spots.push_back({name, at[j], 1.0,
                     std::make_shared<core::MatchModel>(*panorama, core::AlignmentOptions{}),
                     panorama});
  }
  return spots;
}

// A robot at (0.2, 0.0) turning on the spot in 12-degree steps with exact odometry, `frames`
// frames of a 60-degree view, fed to `estimator` after SetSpots(spots) `set_spots` times, each
// frame after BeginFrame(true). Returns the estimate's position. The views are taken
// `camera_ahead_m` ahead of the body's origin, where the head at zero joints puts the camera
// (0.135 m on an ERS-7), or at the origin (0).
Eigen::Vector2d TurnOnTheSpot(const core::testing::TexturedRoom& room,
                              const std::vector<core::LocalizerSpot>& spots,
                              PositionEstimator* estimator, int set_spots = 1,
                              double camera_ahead_m = 0.0, int frames = 30) {
  core::LocalizerOptions lo;
  lo.keep_sector_correlation = true;
  core::Localizer localizer(lo, spots);
  for (int i = 0; i < set_spots; ++i) estimator->SetSpots(spots);
  Eigen::Vector3d truth(0.2, 0.0, 100.0 * kDeg);
  double odom = 0.7;
  for (int k = 0; k < frames; ++k) {
    EXPECT_TRUE(estimator->BeginFrame(true));
    const Eigen::Vector3d camera(truth.x() + camera_ahead_m * std::cos(truth.z()),
                                 truth.y() + camera_ahead_m * std::sin(truth.z()), truth.z());
    const core::FrameFeatures f = room.View(camera, odom, 60.0 * kDeg);
    const core::LocalizationResult r = localizer.Update(f, odom);
    estimator->Update(r, localizer.multi_spot().confidences(), Odometry{0.0, 0.0, odom},
                      core::JointState{});
    truth.z() += 12.0 * kDeg;
    odom += 12.0 * kDeg;
  }
  const std::optional<Eigen::Vector2d> p = estimator->Position();
  EXPECT_TRUE(p.has_value());
  return p.value_or(Eigen::Vector2d(1e9, 1e9));
}

TEST(MclPositionEstimatorTest, TheFirstFrameTakesTheDepthsComputedOnTheWorkerThread) {
  const auto room = core::testing::TexturedRoom::Irregular(5, 10);
  const std::vector<core::LocalizerSpot> spots = RoomSpots(room);
  const core::MultiSpotOptions multi;
  MclEstimatorOptions with;
  with.camera_offset = false;  // the test room's views are taken from the body's origin
  with.model_install_frames = 0;
  MclEstimatorOptions without = with;
  without.parallax = false;
  const Eigen::Vector2d truth(0.2, 0.0);
  auto run = [&](const MclEstimatorOptions& o, int set_spots = 1) {
    const std::unique_ptr<PositionEstimator> e = MakeMclPositionEstimator(o, multi);
    return TurnOnTheSpot(room, spots, e.get(), set_spots);
  };
  const Eigen::Vector2d parallax = run(with);
  const Eigen::Vector2d curve = run(without);
  std::cout << "after a turn: parallax " << (parallax - truth).norm() << " m off, bearing curves "
            << (curve - truth).norm() << " m off\n";
  // The depths were used: the parallax measurement finds the robot (measured 0.046 m off), the
  // bearing curves alone end farther off (0.22 m).
  EXPECT_LT((parallax - truth).norm(), 0.15);
  EXPECT_LT((parallax - truth).norm(), (curve - truth).norm());
  // The same inputs give the same estimate, however long the worker took.
  EXPECT_EQ(run(with), parallax);
  EXPECT_EQ(run(with), parallax);
  // Spots set again while the first job may still run: that job is dropped, and the second's
  // depths are used (the filter restarts on each SetSpots, so its draws differ).
  EXPECT_LT((run(with, 2) - truth).norm(), 0.15);
}

TEST(MclPositionEstimatorTest, TheRaysStartAtTheCameraThatTheJointsPlace) {
  // The views are taken from the camera, 0.135 m ahead of the body, which circles the body as
  // it turns. With camera_offset the estimator places the camera from the joints and finds the
  // body; without, it takes the views for the body's and ends farther off.
  const auto room = core::testing::TexturedRoom::Irregular(5, 10);
  const std::vector<core::LocalizerSpot> spots = RoomSpots(room);
  const core::MultiSpotOptions multi;
  MclEstimatorOptions with;
  with.camera_offset = true;
  with.model_install_frames = 0;
  MclEstimatorOptions without = with;
  without.camera_offset = false;
  EXPECT_EQ(with.Validate(), "");
  const double ahead = core::CameraPositionInBody(with.head, core::JointState{}).x();
  EXPECT_NEAR(ahead, 0.135, 1e-12);
  MclEstimatorOptions bad = with;
  bad.head.neck_length_m = -0.1;
  EXPECT_NE(bad.Validate().find("neck_length_m"), std::string::npos) << bad.Validate();
  auto run = [&](const MclEstimatorOptions& o) {
    const std::unique_ptr<PositionEstimator> e = MakeMclPositionEstimator(o, multi);
    return TurnOnTheSpot(room, spots, e.get(), 1, ahead);
  };
  const Eigen::Vector2d truth(0.2, 0.0);
  const double off_with = (run(with) - truth).norm(), off_without = (run(without) - truth).norm();
  std::cout << "views from the camera: " << off_with << " m off with camera_offset, " << off_without
            << " m without\n";
  EXPECT_LT(off_with, 0.15);
  EXPECT_LT(off_with, off_without);
}

TEST(MclPositionEstimatorTest, TheModelIsInstalledAtItsFrameAndNotBefore) {
  const auto room = core::testing::TexturedRoom::Irregular(5, 10);
  const std::vector<core::LocalizerSpot> spots = RoomSpots(room);
  const core::MultiSpotOptions multi;
  MclEstimatorOptions later;
  later.camera_offset = false;
  later.model_install_frames = 10;
  EXPECT_EQ(later.Validate(), "");
  MclEstimatorOptions bad = later;
  bad.model_install_frames = -1;
  EXPECT_NE(bad.Validate().find("model_install_frames"), std::string::npos) << bad.Validate();
  MclEstimatorOptions none = later;
  none.parallax = false;
  auto run = [&](const MclEstimatorOptions& o, int frames) {
    const std::unique_ptr<PositionEstimator> e = MakeMclPositionEstimator(o, multi);
    const Eigen::Vector2d p = TurnOnTheSpot(room, spots, e.get(), 1, 0.0, frames);
    EXPECT_EQ(e->ModelPending(), o.parallax && frames <= o.model_install_frames);
    return p;
  };
  // The first 10 frames are weighted without depths, as without the parallax measurement at
  // all, however soon the job finished; from the 11th on with them.
  EXPECT_EQ(run(later, 10), run(none, 10));
  const Eigen::Vector2d with_depths = run(later, 30);
  EXPECT_NE(with_depths, run(none, 30));
  EXPECT_EQ(run(later, 30), with_depths);
}

// Holds the model jobs from the `hold_from`-th on (1 = the first) until Release().
class JobGate {
 public:
  explicit JobGate(int hold_from) : hold_from_(hold_from) {}
  void Enter() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (++started_ >= hold_from_) cv_.wait(lock, [&] { return released_; });
  }
  void Release() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      released_ = true;
    }
    cv_.notify_all();
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  int hold_from_;
  int started_ = 0;
  bool released_ = false;
};

TEST(MclPositionEstimatorTest, AHeldJobHoldsTheFrameBackAndThePreviousModelStaysInUse) {
  const auto room = core::testing::TexturedRoom::Irregular(5, 10);
  const std::vector<core::LocalizerSpot> spots = RoomSpots(room);
  const core::MultiSpotOptions multi;
  MclEstimatorOptions o;
  o.camera_offset = false;
  o.model_install_frames = 5;
  // The spots set twice, the frames turning on the spot after the second: the second job (the
  // same spots, so the same model) is held back past its install frame or not at all.
  auto run = [&](bool hold) {
    auto gate = std::make_shared<JobGate>(hold ? 2 : 1000);
    MclEstimatorOptions held = o;
    held.before_model_job = [gate] { gate->Enter(); };
    const std::unique_ptr<PositionEstimator> e = MakeMclPositionEstimator(held, multi);
    e->SetSpots(spots);
    for (int k = 0; k <= o.model_install_frames; ++k) EXPECT_TRUE(e->BeginFrame(true));
    EXPECT_FALSE(e->ModelPending());
    core::LocalizerOptions lo;
    lo.keep_sector_correlation = true;
    core::Localizer localizer(lo, spots);
    e->SetSpots(spots);
    EXPECT_TRUE(e->ModelPending());
    double odom = 0.7;
    const Eigen::Vector3d at(0.2, 0.0, 0.0);
    for (int k = 0; k < 20; ++k) {
      if (k < o.model_install_frames) {
        EXPECT_TRUE(e->BeginFrame(false));  // before the install frame: never waits
      } else if (hold && k == o.model_install_frames) {
        // At it, the held job is not done: the frame waits, and asking again does not count.
        EXPECT_FALSE(e->BeginFrame(false));
        EXPECT_FALSE(e->BeginFrame(false));
        EXPECT_TRUE(e->ModelPending());
        gate->Release();
        EXPECT_TRUE(e->BeginFrame(true));
      } else {
        EXPECT_TRUE(e->BeginFrame(true));
      }
      const Eigen::Vector3d camera(at.x(), at.y(), 100.0 * kDeg + 12.0 * kDeg * k);
      const core::FrameFeatures f = room.View(camera, odom, 60.0 * kDeg);
      const core::LocalizationResult r = localizer.Update(f, odom);
      e->Update(r, localizer.multi_spot().confidences(), Odometry{0.0, 0.0, odom},
                core::JointState{});
      odom += 12.0 * kDeg;
    }
    EXPECT_FALSE(e->ModelPending());
    gate->Release();  // (not held: nothing waits)
    return e->Position().value_or(Eigen::Vector2d(1e9, 1e9));
  };
  const Eigen::Vector2d held = run(true);
  EXPECT_LT((held - Eigen::Vector2d(0.2, 0.0)).norm(), 0.15);
  EXPECT_EQ(held, run(false));
}

}  // namespace
}  // namespace panoloc::daemon
