#include "core/mcl.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <numbers>
#include <span>
#include <vector>

#include "core/alignment.h"
#include "core/internal/seeded_random.h"
#include "core/panorama_model.h"
#include "core/sector_features.h"
#include "core/spot_depth.h"
#include "core/testing/textured_room.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A spot's appearance with known polynomials: confidence 0.6 - 0.15 d^2 (spread 0.03 + 0.01 d),
// bearing sigma 1 + d + 3 d^2 degrees, over [0, 2.5] m.
AppearanceModel KnownAppearance() {
  AppearanceParams p;
  p.confidence = Eigen::Vector3d(0.6, 0.0, -0.15);
  p.confidence_spread = Eigen::Vector3d(0.03, 0.01, 0.0);
  p.bearing_sigma_deg = Eigen::Vector3d(1.0, 1.0, 3.0);
  p.min_distance_m = 0.0;
  p.max_distance_m = 2.5;
  p.num_samples = 100;
  return AppearanceModel(p);
}

double SectorDistance(double a, double b) {
  double d = std::fmod(std::abs(a - b), static_cast<double>(kNumSectors));
  return std::min(d, kNumSectors - d);
}

// Frames generated from a true pose: every spot sees the robot with the model's statistics.
class SyntheticWorld {
 public:
  explicit SyntheticWorld(std::vector<Eigen::Vector2d> spots, uint32_t seed = 9)
      : spots_(std::move(spots)), model_(KnownAppearance()), rng_(seed) {
    curves_.resize(spots_.size());
  }
  SyntheticWorld(uint32_t seed = 9)
      : SyntheticWorld({{1.0, 0.0}, {-1.0, 0.0}, {0.0, 1.0}, {0.0, -1.0}}, seed) {}

  // Measurements of a robot at `truth` (x, y, heading) whose odometry heading is `odom_heading`.
  const std::vector<MclMeasurement>& Measure(const Eigen::Vector3d& truth, double odom_heading) {
    measurements_.clear();
    for (size_t s = 0; s < spots_.size(); ++s) {
      const double d = (truth.head<2>() - spots_[s]).norm();
      double c = model_.ExpectedConfidence(d) + model_.ConfidenceSpread(d) * rng_.Normal();
      c = std::clamp(c, 0.0, 0.95);
      const double rotation_deg =
          (truth.z() - odom_heading) / kDeg + model_.BearingSigmaDeg(d) * rng_.Normal();
      auto& curve = curves_[s];
      curve.resize(kNumSectors);
      for (int k = 0; k < kNumSectors; ++k) {
        curve[k] = -600.0 - 400.0 * SectorDistance(k, rotation_deg / kSectorWidthDeg) +
                   10.0 * rng_.Normal();
      }
      MclMeasurement m;
      m.spot_position = spots_[s];
      m.offset_log_likelihood = curve;
      m.snr = 1.0 / (1.0 - c);
      m.odom_heading_rad = odom_heading;
      m.confidence = c;
      m.appearance = &model_;
      measurements_.push_back(m);
    }
    return measurements_;
  }

 private:
  std::vector<Eigen::Vector2d> spots_;
  AppearanceModel model_;
  internal::SeededRandom rng_;
  std::vector<std::vector<double>> curves_;
  std::vector<MclMeasurement> measurements_;
};

MapBounds Box(double min_x, double min_y, double max_x, double max_y) {
  MapBounds b;
  b.min = Eigen::Vector2d(min_x, min_y);
  b.max = Eigen::Vector2d(max_x, max_y);
  return b;
}

MapBounds Room() { return Box(-1.5, -1.5, 1.5, 1.5); }

// The robot walks a slow circle; odometry is exact. Moves `truth` and the odometry heading.
Eigen::Vector3d Step(Eigen::Vector3d* truth, double* odom_heading) {
  const Eigen::Vector3d delta(0.01, 0.0, 2.0 * kDeg);
  const double c = std::cos(truth->z()), s = std::sin(truth->z());
  truth->x() += c * delta.x() - s * delta.y();
  truth->y() += s * delta.x() + c * delta.y();
  truth->z() = WrapRad(truth->z() + delta.z());
  *odom_heading += delta.z();
  return delta;
}

double PositionError(const MclEstimate& e, const Eigen::Vector3d& truth) {
  return (e.pose.head<2>() - truth.head<2>()).norm();
}
double HeadingErrorDeg(const MclEstimate& e, const Eigen::Vector3d& truth) {
  return std::abs(WrapRad(e.pose.z() - truth.z())) / kDeg;
}

// Parallax measurements from a textured room (testing::TexturedRoom): four learned spots about
// 1.2 m apart, their sector depths from EstimateSectorDepths, and frames of a robot with a
// 60-degree field of view (13 or 14 sectors) aligned against every spot.
struct ParallaxWorldOptions {
  uint32_t room_seed = 5;
  int changed_pairs = 10;            // the room's texture changes gradually along the walls
  bool rotated_spot_frames = false;  // each spot learned in a frame of its own
};

class ParallaxWorld {
 public:
  explicit ParallaxWorld(const ParallaxWorldOptions& o = {})
      : room_(testing::TexturedRoom::Irregular(o.room_seed, o.changed_pairs)),
        spots_({{-0.6, -0.5}, {0.7, -0.4}, {0.5, 0.7}, {-0.5, 0.6}}) {
    frames_ = o.rotated_spot_frames ? std::vector<double>{0.7, -2.1, 3.0, 1.234}
                                    : std::vector<double>(spots_.size(), 0.0);
    for (size_t j = 0; j < spots_.size(); ++j) {
      models_.push_back(room_.LearnSpot(spots_[j], frames_[j]));
    }
    std::vector<SpotView> views;
    for (size_t j = 0; j < spots_.size(); ++j) {
      views.push_back({spots_[j], frames_[j], &models_[j]});
      match_.emplace_back(models_[j], AlignmentOptions{});
    }
    depths_ = EstimateSectorDepths(views);
  }

  // One frame of a robot at `truth` (x, y, map heading) whose odometry heading is
  // `odom_heading`, aligned against every spot: its parallax measurements and the plain curve
  // measurements of the same alignments.
  class Frame {
   public:
    Frame(const ParallaxWorld& world, const Eigen::Vector3d& truth, double odom_heading) {
      const FrameFeatures f = world.room_.View(truth, odom_heading, 60.0 * kDeg);
      alignments_.reserve(world.spots_.size());
      for (size_t j = 0; j < world.spots_.size(); ++j) {
        alignments_.push_back(Align(f, world.match_[j], AlignmentOptions{}, /*keep_matrix=*/true));
        const AlignmentResult& a = alignments_.back();
        if (!a.valid) continue;
        MclMeasurement m;
        m.spot_position = world.spots_[j];
        m.spot_frame_rad = world.frames_[j];
        m.offset_log_likelihood = a.offset_log_likelihood;
        m.snr = a.snr;
        m.odom_heading_rad = odom_heading;
        m.confidence = ConfidenceFromSnr(a.snr);
        plain_.push_back(m);
        m.sector_correlation = &a.matrix;
        m.observed_sectors = a.observed_sectors;
        m.depths = &world.depths_[j];
        parallax_.push_back(m);
      }
    }
    Frame(const Frame&) = delete;
    Frame& operator=(const Frame&) = delete;

    // Both point into this frame.
    const std::vector<MclMeasurement>& parallax() const { return parallax_; }
    const std::vector<MclMeasurement>& plain() const { return plain_; }
    int observed_sectors() const {
      return alignments_.empty() ? 0 : static_cast<int>(alignments_[0].observed_sectors.size());
    }

   private:
    std::vector<AlignmentResult> alignments_;
    std::vector<MclMeasurement> parallax_, plain_;
  };

 private:
  testing::TexturedRoom room_;
  std::vector<Eigen::Vector2d> spots_;
  std::vector<double> frames_;
  std::vector<PanoramaModel> models_;
  std::vector<MatchModel> match_;
  std::vector<SectorDepths> depths_;
};

// Bounds inside ParallaxWorld's room.
MapBounds ParallaxRoom() { return Box(-2.0, -1.8, 2.5, 2.2); }

// Random poses among the spots (up to about 0.8 m from the nearest), with random odometry
// headings (the last value).
std::vector<Eigen::Vector4d> RandomPoses(uint32_t seed, int n) {
  internal::SeededRandom rng(seed);
  std::vector<Eigen::Vector4d> poses;
  for (int i = 0; i < n; ++i) {
    poses.emplace_back(rng.Uniform(-0.8, 0.9), rng.Uniform(-0.7, 0.9), rng.Uniform(-3.1, 3.1),
                       rng.Uniform(-3.0, 3.0));
  }
  return poses;
}

// The best log-likelihood of the last Update over headings within +-15 degrees of `heading`.
double BestOverHeading(const MonteCarloLocalizer& mcl, const Eigen::Vector2d& xy, double heading) {
  double best = -std::numeric_limits<double>::infinity();
  for (double d = -15.0; d <= 15.0; d += 0.25) {
    best = std::max(best, mcl.MeasurementLogLikelihood({xy.x(), xy.y(), heading + d * kDeg}));
  }
  return best;
}

// After one Update with `z`: the true pose's log-likelihood minus that of the pose 0.5 m away in
// each of eight directions (0, 45, ... degrees from the robot's heading: 0 ahead, 90 to its
// left), each with its heading re-optimised.
std::array<double, 8> MarginsOverDisplacedPoses(std::span<const MclMeasurement> z,
                                                const Eigen::Vector3d& truth) {
  MonteCarloLocalizer mcl;
  mcl.Initialize(ParallaxRoom());
  EXPECT_TRUE(mcl.Update(z));
  const double at_truth = mcl.MeasurementLogLikelihood(truth);
  std::array<double, 8> margins;
  for (int i = 0; i < 8; ++i) {
    const double a = truth.z() + i * 45.0 * kDeg;
    const Eigen::Vector2d xy = truth.head<2>() + 0.5 * Eigen::Vector2d(std::cos(a), std::sin(a));
    margins[i] = at_truth - BestOverHeading(mcl, xy, truth.z());
  }
  return margins;
}

TEST(MclTest, ConvergesNearTheTruePoseFromAUniformStart) {
  SyntheticWorld world;
  MonteCarloLocalizer mcl;
  mcl.Initialize(Room());
  Eigen::Vector3d truth(0.3, -0.2, 40.0 * kDeg);
  double odom = 1.0;  // the odometry frame is rotated against the map
  for (int k = 0; k < 40; ++k) {
    mcl.Predict(Step(&truth, &odom));
    ASSERT_TRUE(mcl.Update(world.Measure(truth, odom)));
  }
  const MclEstimate e = mcl.Estimate();
  ASSERT_TRUE(e.valid);
  EXPECT_LT(PositionError(e, truth), 0.1);
  EXPECT_LT(HeadingErrorDeg(e, truth), 3.0);
  EXPECT_LT(std::sqrt(e.covariance(0, 0) + e.covariance(1, 1)), 0.15);
  EXPECT_GE(e.effective_sample_size, 1.0);
  EXPECT_LE(e.effective_sample_size, 500.0);
}

TEST(MclTest, CovarianceShrinksAsMeasurementsComeIn) {
  SyntheticWorld world;
  MonteCarloLocalizer mcl;
  mcl.Initialize(Room());
  const double initial = mcl.Estimate().covariance.topLeftCorner<2, 2>().trace();
  Eigen::Vector3d truth(-0.4, 0.5, -120.0 * kDeg);
  double odom = 0.0;
  std::vector<double> traces;
  for (int k = 0; k < 30; ++k) {
    mcl.Predict(Step(&truth, &odom));
    mcl.Update(world.Measure(truth, odom));
    traces.push_back(mcl.Estimate().covariance.topLeftCorner<2, 2>().trace());
  }
  // From the room's 1.5 m^2 to a few cm^2, where motion noise and measurements balance.
  EXPECT_LT(traces[0], 0.1 * initial);
  EXPECT_LT(traces[3], 0.2 * traces[0]);
  for (size_t k = 10; k < traces.size(); ++k) EXPECT_LT(traces[k], 0.005) << k;
  EXPECT_LT(std::sqrt(mcl.Estimate().covariance(2, 2)) / kDeg, 5.0);
}

// 40 steps from a uniform start with the robot at (0.5, 0.4) facing 10 degrees (moving as Step
// moves it); `truth` and `odom` are where they end.
void SettleBeforeKidnap(SyntheticWorld* world, MonteCarloLocalizer* mcl, Eigen::Vector3d* truth,
                        double* odom) {
  mcl->Initialize(Room());
  *truth = Eigen::Vector3d(0.5, 0.4, 10.0 * kDeg);
  *odom = 0.0;
  for (int k = 0; k < 40; ++k) {
    mcl->Predict(Step(truth, odom));
    mcl->Update(world->Measure(*truth, *odom));
  }
}

TEST(MclTest, RecoversFromAKidnapping) {
  SyntheticWorld world;
  MonteCarloLocalizer mcl;
  Eigen::Vector3d truth;
  double odom = 0.0;
  SettleBeforeKidnap(&world, &mcl, &truth, &odom);
  ASSERT_LT(PositionError(mcl.Estimate(), truth), 0.1);
  // Carried away and turned round; the odometry notices nothing.
  truth = Eigen::Vector3d(-0.6, -0.5, -150.0 * kDeg);
  int recovered_after = -1;
  int injected = 0;
  for (int k = 0; k < 150 && recovered_after < 0; ++k) {
    mcl.Predict(Step(&truth, &odom));
    mcl.Update(world.Measure(truth, odom));
    injected += mcl.last_injected();
    const MclEstimate e = mcl.Estimate();
    if (PositionError(e, truth) < 0.3 && HeadingErrorDeg(e, truth) < 10.0) recovered_after = k + 1;
  }
  std::cout << "recovered after " << recovered_after << " updates, " << injected
            << " random particles injected\n";
  ASSERT_GT(recovered_after, 0);
  EXPECT_LE(recovered_after, 60);
  EXPECT_GT(injected, 0);
  // And it stays there.
  for (int k = 0; k < 20; ++k) {
    mcl.Predict(Step(&truth, &odom));
    mcl.Update(world.Measure(truth, odom));
  }
  EXPECT_LT(PositionError(mcl.Estimate(), truth), 0.12);
  EXPECT_LT(HeadingErrorDeg(mcl.Estimate(), truth), 3.0);
}

// The recovery cap: after the same kidnapping no update replaces more than 1 % of the
// particles (5 of 500), where without the cap some update replaces more, and the robot is still
// found. (Measured on x86-64: at most 27 without the cap, found after 9 updates; 5 with it,
// found after 3. Which run recovers first depends on the draws, so it is not asserted.)
TEST(MclTest, RecoveryCapBoundsTheRandomParticlesPerUpdate) {
  auto run = [](double cap, int* max_injected) {
    SyntheticWorld world;
    MclOptions o;
    o.max_random_fraction = cap;
    MonteCarloLocalizer mcl(o);
    Eigen::Vector3d truth;
    double odom = 0.0;
    SettleBeforeKidnap(&world, &mcl, &truth, &odom);
    truth = Eigen::Vector3d(-0.6, -0.5, -150.0 * kDeg);
    *max_injected = 0;
    for (int k = 0; k < 300; ++k) {
      mcl.Predict(Step(&truth, &odom));
      mcl.Update(world.Measure(truth, odom));
      *max_injected = std::max(*max_injected, mcl.last_injected());
      const MclEstimate e = mcl.Estimate();
      if (PositionError(e, truth) < 0.3 && HeadingErrorDeg(e, truth) < 10.0) return k + 1;
    }
    return -1;
  };
  int max_uncapped = 0, max_capped = 0;
  const int uncapped = run(1.0, &max_uncapped);
  const int capped = run(0.01, &max_capped);
  std::cout << "recovered after " << uncapped << " updates (at most " << max_uncapped
            << " random particles per update), capped at 1 %: " << capped << " (at most "
            << max_capped << ")\n";
  EXPECT_GT(max_uncapped, 5);
  EXPECT_LE(max_capped, 5);
  EXPECT_GT(uncapped, 0);
  EXPECT_GT(capped, 0);
}

TEST(MclTest, SameSeedSameResultDifferentSeedDifferentParticles) {
  auto run = [](uint32_t seed) {
    SyntheticWorld world;  // same measurements for all runs
    MclOptions o;
    o.seed = seed;
    MonteCarloLocalizer mcl(o);
    mcl.Initialize(Room());
    Eigen::Vector3d truth(0.1, 0.2, 0.3);
    double odom = 0.0;
    for (int k = 0; k < 15; ++k) {
      mcl.Predict(Step(&truth, &odom));
      mcl.Update(world.Measure(truth, odom));
    }
    return mcl.Particles();
  };
  const auto a = run(7), b = run(7), c = run(8);
  ASSERT_EQ(a.size(), 500u);
  ASSERT_EQ(a.size(), b.size());
  bool all_same_as_c = true;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].pose, b[i].pose);
    EXPECT_EQ(a[i].weight, b[i].weight);
    all_same_as_c = all_same_as_c && a[i].pose == c[i].pose;
  }
  EXPECT_FALSE(all_same_as_c);
}

MapBounds LargeRoom() { return Box(-5.0, -5.0, 5.0, 5.0); }

TEST(MclTest, PredictMovesParticlesWithTheOdometry) {
  MclOptions o;
  o.alpha1 = o.alpha2 = o.alpha3 = o.alpha4 = 0.0;
  MonteCarloLocalizer mcl(o);
  mcl.InitializeAround(Eigen::Vector3d(1.0, 2.0, 90.0 * kDeg), Eigen::Vector3d::Zero(),
                       LargeRoom());
  // One metre forward, half a metre to the left, then a quarter turn left.
  const Eigen::Vector3d from(5.0, -3.0, -0.4);
  const Eigen::Vector3d to =
      from + Eigen::Vector3d(std::cos(-0.4) * 1.0 - std::sin(-0.4) * 0.5,
                             std::sin(-0.4) * 1.0 + std::cos(-0.4) * 0.5, 90.0 * kDeg);
  const Eigen::Vector3d delta = OdometryDelta(from, to);
  EXPECT_NEAR(delta.x(), 1.0, 1e-12);
  EXPECT_NEAR(delta.y(), 0.5, 1e-12);
  EXPECT_NEAR(delta.z(), 90.0 * kDeg, 1e-12);
  mcl.Predict(delta);
  const MclEstimate e = mcl.Estimate();
  EXPECT_NEAR(e.pose.x(), 1.0 - 0.5, 1e-9);
  EXPECT_NEAR(e.pose.y(), 2.0 + 1.0, 1e-9);
  EXPECT_NEAR(e.pose.z(), 180.0 * kDeg, 1e-9);
  EXPECT_NEAR(e.covariance.norm(), 0.0, 1e-12);
  // With noise the particles spread, and more for a longer walk.
  MonteCarloLocalizer noisy;
  noisy.InitializeAround(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), LargeRoom());
  noisy.Predict(Eigen::Vector3d(0.5, 0.0, 0.0));
  const double short_walk = noisy.Estimate().covariance(0, 0);
  noisy.Predict(Eigen::Vector3d(1.5, 0.0, 0.0));
  const double long_walk = noisy.Estimate().covariance(0, 0);
  EXPECT_GT(short_walk, 0.0);
  EXPECT_GT(long_walk, 2.0 * short_walk);
  EXPECT_NEAR(noisy.Estimate().pose.x(), 2.0, 0.05);
}

// The particles stay inside the map bounds: a walk past the wall ends on it.
TEST(MclTest, PredictKeepsParticlesInsideTheBounds) {
  MonteCarloLocalizer mcl;
  mcl.InitializeAround(Eigen::Vector3d(1.0, 0.0, 0.0), Eigen::Vector3d(0.2, 0.2, 0.1), Room());
  mcl.Predict(Eigen::Vector3d(3.0, 0.0, 0.0));
  double max_x = -1e9;
  for (const MclParticle& p : mcl.Particles()) {
    EXPECT_GE(p.pose.x(), Room().min.x());
    EXPECT_LE(p.pose.x(), Room().max.x());
    EXPECT_GE(p.pose.y(), Room().min.y());
    EXPECT_LE(p.pose.y(), Room().max.y());
    max_x = std::max(max_x, p.pose.x());
  }
  EXPECT_EQ(max_x, Room().max.x());  // the walk pushed particles onto the wall
}

TEST(MclTest, FramesWithoutUsableCurvesChangeNothing) {
  MonteCarloLocalizer mcl;
  EXPECT_FALSE(mcl.Estimate().valid);
  EXPECT_FALSE(mcl.Update({}));  // not initialised
  mcl.Initialize(Room());
  const auto before = mcl.Particles();
  const std::vector<double> flat(kNumSectors, -3.0);
  MclMeasurement m;
  m.offset_log_likelihood = flat;
  m.confidence = 0.3;
  EXPECT_FALSE(mcl.Update(std::vector<MclMeasurement>{m}));
  const auto after = mcl.Particles();
  for (size_t i = 0; i < before.size(); ++i) EXPECT_EQ(before[i].pose, after[i].pose);
}

TEST(MclTest, TwentySpotsAFrame) {
  // The measurement model with many spots (the daemon matches every spot every frame), with the
  // default appearance model for the spots that have none.
  std::vector<Eigen::Vector2d> spots;
  for (int i = 0; i < 20; ++i) spots.emplace_back(std::cos(i * 0.314) * 1.2, std::sin(i * 0.314));
  SyntheticWorld world(spots, 21);
  MonteCarloLocalizer mcl;
  mcl.Initialize(Room());
  Eigen::Vector3d truth(0.2, 0.1, 2.0);
  double odom = 0.0;
  for (int k = 0; k < 20; ++k) {
    mcl.Predict(Step(&truth, &odom));
    std::vector<MclMeasurement> z = world.Measure(truth, odom);
    for (size_t i = 0; i < z.size(); i += 2) z[i].appearance = nullptr;
    ASSERT_TRUE(mcl.Update(z));
  }
  EXPECT_LT(PositionError(mcl.Estimate(), truth), 0.15);
  EXPECT_LT(HeadingErrorDeg(mcl.Estimate(), truth), 3.0);
}

TEST(MclTest, ParallaxPrefersTheTruePoseOverPosesHalfAMetreAway) {
  // A 60-degree view pins the distance to what it sees: moving 0.5 m ahead or back changes the
  // angles between its sectors, which no heading undoes. Sideways, the heading undoes most of
  // the change (a second-order effect of a fraction of a sector), so only most of those lose.
  // The plain curve knows little of position (only through the confidence's fall-off with the
  // distance from the spot).
  for (const ParallaxWorldOptions& o :
       {ParallaxWorldOptions{}, ParallaxWorldOptions{7, kNumPairs, true}}) {
    ParallaxWorld world(o);
    int parallax_wins = 0, curve_wins = 0, total = 0;
    for (const Eigen::Vector4d& pose : RandomPoses(o.room_seed, 8)) {
      const Eigen::Vector3d truth = pose.head<3>();
      const ParallaxWorld::Frame frame(world, truth, pose[3]);
      ASSERT_EQ(frame.parallax().size(), 4u);
      EXPECT_GE(frame.observed_sectors(), 13);
      EXPECT_LE(frame.observed_sectors(), 14);
      const std::array<double, 8> with_parallax =
          MarginsOverDisplacedPoses(frame.parallax(), truth);
      const std::array<double, 8> curve_only = MarginsOverDisplacedPoses(frame.plain(), truth);
      EXPECT_GT(with_parallax[0], 0.0) << "ahead of " << truth.transpose();
      EXPECT_GT(with_parallax[4], 0.0) << "behind " << truth.transpose();
      for (int i = 0; i < 8; ++i) {
        parallax_wins += with_parallax[i] > 0.0;
        curve_wins += curve_only[i] > 0.0;
        ++total;
      }
    }
    std::cout << "room " << o.room_seed << ": the true pose beats a pose 0.5 m away in "
              << parallax_wins << "/" << total << " cases with parallax, " << curve_wins << "/"
              << total << " with the curve only\n";
    // Over rooms 1 to 8, with and without rotated spot frames: parallax 55 to 62 of 64, the
    // curve 6 to 33.
    EXPECT_GE(parallax_wins, 0.8 * total);
    EXPECT_LE(curve_wins, 0.6 * total);
  }
}

TEST(MclTest, ParallaxLocalizesARobotTurningOnTheSpot) {
  // From a uniform start, the robot turns on the spot in 12-degree steps (exact odometry), one
  // frame each: a full turn of 60-degree views. With parallax it finds its position; with the
  // plain curves it cannot.
  ParallaxWorld world;
  const std::vector<Eigen::Vector4d> starts = {{0.2, 0.0, 100.0 * kDeg, 0.7},
                                               {-0.3, 0.0, -30.0 * kDeg, -1.0},
                                               {0.0, 0.1, 200.0 * kDeg, 2.0}};
  auto run = [&](const Eigen::Vector4d& start, uint32_t seed, bool parallax) {
    MclOptions o;
    o.seed = seed;
    MonteCarloLocalizer mcl(o);
    mcl.Initialize(ParallaxRoom());
    Eigen::Vector3d truth = start.head<3>();
    double odom = start[3];
    for (int k = 0; k < 30; ++k) {
      if (k > 0) {
        mcl.Predict(Eigen::Vector3d(0.0, 0.0, 12.0 * kDeg));
        truth.z() = WrapRad(truth.z() + 12.0 * kDeg);
        odom += 12.0 * kDeg;
      }
      const ParallaxWorld::Frame frame(world, truth, odom);
      EXPECT_TRUE(mcl.Update(parallax ? frame.parallax() : frame.plain()));
    }
    return PositionError(mcl.Estimate(), truth);
  };
  std::vector<double> with_parallax, curve_only;
  for (const Eigen::Vector4d& start : starts) {
    for (uint32_t seed : {1u, 2u, 3u}) {
      with_parallax.push_back(run(start, seed, true));
      curve_only.push_back(run(start, seed, false));
    }
  }
  std::sort(with_parallax.begin(), with_parallax.end());
  std::sort(curve_only.begin(), curve_only.end());
  const size_t n = with_parallax.size();
  std::cout << "position error after a turn: parallax median " << with_parallax[n / 2] << " max "
            << with_parallax.back() << "; curve only median " << curve_only[n / 2] << " min "
            << curve_only.front() << "\n";
  // Rooms 1 to 3 and 5: parallax median at most 0.1 m, all runs but one within 0.25 m; curve
  // only median 0.52 to 0.94 m.
  EXPECT_LT(with_parallax[n / 2], 0.15);
  EXPECT_LT(with_parallax[n - 2], 0.3);  // all runs but at most one within 0.3 m
  EXPECT_GT(curve_only[n / 2], 0.4);
  EXPECT_GT(curve_only[n / 2], 2.0 * with_parallax[n / 2]);
}

// A sweeping view fits better in some directions than in others, at the true pose as
// everywhere (in panoloc-eval's return experiment the log-likelihood at the true pose swings by
// about 8 nats with the head's sweep of about 1 s). w_fast averages over about one sweep
// (alpha_fast 0.03, 33 frames), so the swing is not taken for a kidnapping; at 0.1 (10 frames)
// it followed the swing, and recovery replaced particles of a set that was right.
TEST(MclTest, ASweepingViewIsNotTakenForAKidnapping) {
  ParallaxWorld world;
  const Eigen::Vector3d start(0.1, 0.1, 40.0 * kDeg);
  auto run = [&](double alpha_fast, double* max_error_m) {
    MclOptions o;
    o.alpha_fast = alpha_fast;
    MonteCarloLocalizer mcl(o);
    mcl.InitializeAround(start, Eigen::Vector3d(0.05, 0.05, 3.0 * kDeg), ParallaxRoom());
    Eigen::Vector3d truth = start;
    const double odom0 = 0.5;
    int injected = 0;
    *max_error_m = 0.0;
    for (int k = 0; k < 240; ++k) {
      // The view swings +-90 degrees, 30 frames a sweep; the robot stays where it is.
      const double heading = start.z() + 90.0 * kDeg * std::sin(2.0 * std::numbers::pi * k / 30.0);
      mcl.Predict(Eigen::Vector3d(0.0, 0.0, WrapRad(heading - truth.z())));
      truth.z() = heading;
      const ParallaxWorld::Frame frame(world, truth, odom0 + heading - start.z());
      EXPECT_TRUE(mcl.Update(frame.parallax()));
      if (k >= 60) injected += mcl.last_injected();
      *max_error_m = std::max(*max_error_m, PositionError(mcl.Estimate(), truth));
    }
    return injected;
  };
  double err_default = 0.0, err_fast = 0.0;
  const int by_default = run(MclOptions{}.alpha_fast, &err_default);
  const int fast = run(0.1, &err_fast);
  std::cout << "over 180 frames of a sweeping view at the true pose, alpha_fast "
            << MclOptions{}.alpha_fast << " replaced " << by_default
            << " particles (largest position error " << err_default << " m), 0.1 " << fast << " ("
            << err_fast << " m)\n";
  EXPECT_LT(by_default, fast / 2);
  EXPECT_LT(err_default, 0.25);
}

TEST(MclTest, ParallaxNeedsAllThreeFields) {
  ParallaxWorld world;
  const Eigen::Vector3d truth(0.2, 0.0, 100.0 * kDeg);
  const ParallaxWorld::Frame frame(world, truth, 0.7);
  const std::vector<MclMeasurement>& parallax = frame.parallax();
  const std::vector<MclMeasurement>& plain = frame.plain();
  // Three ways to get one of them wrong: each turns the measurement into a plain one.
  std::vector<MclMeasurement> no_matrix = parallax, no_depths = parallax, short_rows = parallax;
  for (MclMeasurement& m : no_matrix) m.sector_correlation = nullptr;
  for (MclMeasurement& m : no_depths) m.depths = nullptr;
  for (MclMeasurement& m : short_rows) m.observed_sectors = m.observed_sectors.first(3);
  auto updated = [](const std::vector<MclMeasurement>& z) {
    auto mcl = std::make_unique<MonteCarloLocalizer>();
    mcl->Initialize(ParallaxRoom());
    EXPECT_TRUE(mcl->Update(z));
    return mcl;
  };
  const auto p = updated(parallax), c = updated(plain);
  const auto a = updated(no_matrix), b = updated(no_depths), r = updated(short_rows);
  bool differs = false;
  for (const Eigen::Vector4d& pose : RandomPoses(3, 10)) {
    const Eigen::Vector3d x = pose.head<3>();
    const double curve = c->MeasurementLogLikelihood(x);
    EXPECT_EQ(a->MeasurementLogLikelihood(x), curve);
    EXPECT_EQ(b->MeasurementLogLikelihood(x), curve);
    EXPECT_EQ(r->MeasurementLogLikelihood(x), curve);
    differs = differs || p->MeasurementLogLikelihood(x) != curve;
  }
  EXPECT_TRUE(differs);
}

// ScorePoses gives, pose by pose, what Update's measurement gives (one frame's, or the sum of
// two frames'), leaves the particles alone, and finds the true heading among headings at the
// true position.
TEST(MclTest, ScorePosesScoresWhatUpdateWouldWithoutTouchingTheParticles) {
  ParallaxWorld world;
  const Eigen::Vector3d truth(0.2, -0.1, 100.0 * kDeg);
  const ParallaxWorld::Frame one(world, truth, 0.7), two(world, truth, -0.5);
  MonteCarloLocalizer updated, scorer;
  updated.Initialize(ParallaxRoom());
  scorer.Initialize(ParallaxRoom());
  ASSERT_TRUE(updated.Update(one.parallax()));
  const std::vector<MclParticle> before = scorer.Particles();
  std::vector<Eigen::Vector3d> poses;
  for (const Eigen::Vector4d& pose : RandomPoses(5, 10)) poses.push_back(pose.head<3>());
  std::vector<double> ll(poses.size(), 1.0);  // added to
  scorer.ScorePoses(one.parallax(), poses, ll);
  for (size_t k = 0; k < poses.size(); ++k) {
    EXPECT_DOUBLE_EQ(ll[k], 1.0 + updated.MeasurementLogLikelihood(poses[k])) << k;
  }
  const std::vector<MclParticle> after = scorer.Particles();
  ASSERT_EQ(after.size(), before.size());
  for (size_t i = 0; i < after.size(); ++i) {
    EXPECT_EQ(after[i].pose, before[i].pose);
    EXPECT_EQ(after[i].weight, before[i].weight);
  }
  // Two frames at the true position, headings every degree: the best is the truth's.
  std::vector<Eigen::Vector3d> headings;
  for (int d = -180; d < 180; ++d) headings.push_back({truth.x(), truth.y(), d * kDeg});
  std::vector<double> sum(headings.size(), 0.0);
  scorer.ScorePoses(one.parallax(), headings, sum);
  scorer.ScorePoses(two.parallax(), headings, sum);
  const int best = static_cast<int>(std::max_element(sum.begin(), sum.end()) - sum.begin());
  EXPECT_NEAR(WrapRad(headings[best].z() - truth.z()), 0.0, 2.0 * kDeg);
  std::vector<double> wrong_size(3);
  EXPECT_THROW(scorer.ScorePoses(one.parallax(), headings, wrong_size), std::invalid_argument);
}

// Many poses are scored four at a time (a particle a lane), one pose alone one sector at a
// time: the two give the same log-likelihood to the bit, for any number of poses (the last
// group part empty), with the rays from the body or the camera, with and without the
// confidence term, and with plain, view-scaled and parallax measurements mixed in one frame.
TEST(MclTest, PosesScoredTogetherScoreAsEachAlone) {
  ParallaxWorld world;
  const Eigen::Vector3d truth(0.2, -0.1, 100.0 * kDeg);
  const ParallaxWorld::Frame frame(world, truth, 0.7);
  ASSERT_GE(frame.parallax().size(), 3u);
  std::vector<Eigen::MatrixXf> scaled;
  for (size_t q = 0; q < kParallaxScales.size(); ++q) {
    scaled.push_back(frame.parallax()[1].sector_correlation->array().pow(0.6f + 0.2f * q).matrix());
  }
  std::vector<Eigen::Vector3d> poses;
  for (const Eigen::Vector4d& p : RandomPoses(77, 37)) poses.push_back(p.head<3>());
  poses.push_back({0.7, -0.4, 0.3});  // on a spot
  poses.push_back({0.1, 0.2, 7.0});   // a heading beyond +-pi
  int compared = 0;
  for (const int variant : {0, 1, 2, 3}) {
    std::vector<MclMeasurement> z = frame.parallax();
    MclOptions o;
    if (variant == 1) {
      for (MclMeasurement& m : z) m.camera_in_body = Eigen::Vector2d(0.135, -0.04);
    }
    if (variant == 2) o.parallax_keep_confidence = true;
    if (variant == 3) {
      z[1].scaled_correlation = scaled;  // view-scaled
      z.push_back(frame.plain()[0]);     // the heading measurement
    }
    for (const size_t count :
         {size_t{1}, size_t{2}, size_t{3}, size_t{4}, size_t{5}, poses.size()}) {
      MonteCarloLocalizer mcl(o);
      mcl.Initialize(ParallaxRoom());
      const std::span<const Eigen::Vector3d> some(poses.data(), count);
      std::vector<double> together(count, 0.0);
      mcl.ScorePoses(z, some, together);
      for (size_t k = 0; k < count; ++k) {
        EXPECT_EQ(together[k], mcl.MeasurementLogLikelihood(poses[k]))
            << "variant " << variant << " count " << count << " pose " << k;
        ++compared;
      }
    }
  }
  std::cout << compared << " poses compared\n";
}

// Estimate's heading mean uses the cos and sin computed while weighing the particles as long as
// their headings are those: the same mean as from the particles' own headings, to the bit,
// after updates that resample and after a prediction that moves every particle.
TEST(MclTest, EstimateMatchesTheParticlesToTheBit) {
  ParallaxWorld world;
  Eigen::Vector3d truth(0.2, -0.1, 100.0 * kDeg);
  MonteCarloLocalizer mcl;
  mcl.Initialize(ParallaxRoom());
  auto check = [&](const char* when) {
    const std::vector<MclParticle> particles = mcl.Particles();
    double mx = 0.0, my = 0.0, c = 0.0, s = 0.0;
    for (const MclParticle& p : particles) {
      mx += p.weight * p.pose.x();
      my += p.weight * p.pose.y();
      c += p.weight * std::cos(p.pose.z());
      s += p.weight * std::sin(p.pose.z());
    }
    const MclEstimate e = mcl.Estimate();
    EXPECT_EQ(e.pose.x(), mx) << when;
    EXPECT_EQ(e.pose.y(), my) << when;
    EXPECT_EQ(e.pose.z(), WrapRad(std::atan2(s, c))) << when;
  };
  bool resampled = false;
  for (int i = 0; i < 6; ++i) {
    const ParallaxWorld::Frame frame(world, truth, 0.3 * i);
    ASSERT_TRUE(mcl.Update(frame.parallax()));
    resampled = resampled || mcl.last_resampled();
    check("after an update");
    mcl.Predict(Eigen::Vector3d(0.02, 0.0, 0.05));
    truth += Eigen::Vector3d(0.02 * std::cos(truth.z()), 0.02 * std::sin(truth.z()), 0.05);
    check("after a prediction");
  }
  EXPECT_TRUE(resampled);
}

TEST(MclTest, CameraInBodyStartsTheRaysAtTheCamera) {
  // A view from the camera at `camera`: the body is behind it, by the lever arm turned with the
  // heading. With camera_in_body set, a body pose scores what the camera's pose scores without.
  ParallaxWorld world;
  const Eigen::Vector3d camera(0.3, -0.2, 40.0 * kDeg);
  const ParallaxWorld::Frame frame(world, camera, -0.4);
  const Eigen::Vector2d arm(0.135, 0.06);
  std::vector<MclMeasurement> with_arm = frame.parallax();
  for (MclMeasurement& m : with_arm) m.camera_in_body = arm;
  MonteCarloLocalizer at_origin, at_camera;
  at_origin.Initialize(ParallaxRoom());
  at_camera.Initialize(ParallaxRoom());
  ASSERT_TRUE(at_origin.Update(frame.parallax()));
  ASSERT_TRUE(at_camera.Update(with_arm));
  for (const Eigen::Vector4d& pose : RandomPoses(5, 10)) {
    const Eigen::Vector3d body = pose.head<3>();
    const Eigen::Vector2d cam = body.head<2>() + Eigen::Rotation2Dd(body.z()) * arm;
    const double expected = at_origin.MeasurementLogLikelihood({cam.x(), cam.y(), body.z()});
    EXPECT_NEAR(at_camera.MeasurementLogLikelihood(body), expected,
                1e-9 * std::abs(expected) + 1e-9);
  }
}

TEST(MclTest, ParallaxTermScalesWithTheTemperatureAndIsBoundedByTheClip) {
  ParallaxWorld world;
  const Eigen::Vector3d truth(-0.3, 0.0, -30.0 * kDeg);
  const ParallaxWorld::Frame frame(world, truth, -1.0);
  const std::vector<MclMeasurement>& z = frame.parallax();
  ASSERT_EQ(z.size(), 4u);
  const int rows = 4 * frame.observed_sectors();
  auto updated = [&z](const MclOptions& o) {
    auto mcl = std::make_unique<MonteCarloLocalizer>(o);
    mcl->Initialize(ParallaxRoom());
    EXPECT_TRUE(mcl->Update(z));
    return mcl;
  };
  MclOptions hot, tight, keep;
  hot.parallax_temperature = 160.0;
  tight.parallax_clip = 0.5;
  keep.parallax_keep_confidence = true;
  const auto base = updated({}), h = updated(hot), t = updated(tight), k = updated(keep);
  const double base_t = MclOptions{}.parallax_temperature;
  // The confidence term depends on the position only.
  const double conf_at = k->MeasurementLogLikelihood({0.3, 0.2, 0.0}) -
                         base->MeasurementLogLikelihood({0.3, 0.2, 0.0});
  bool conf_varies = false;
  for (const Eigen::Vector4d& pose : RandomPoses(4, 10)) {
    const Eigen::Vector3d x = pose.head<3>();
    const double l = base->MeasurementLogLikelihood(x);
    EXPECT_LE(l, 0.0);
    EXPECT_GE(l, -rows * MclOptions{}.parallax_clip / base_t * (1.0 + 1e-6));
    EXPECT_NEAR(h->MeasurementLogLikelihood(x) * 160.0, l * base_t, 1e-4 * std::abs(l * base_t));
    const double lt = t->MeasurementLogLikelihood(x);
    EXPECT_LE(lt, 0.0);
    EXPECT_GE(lt, -rows * 0.5 / base_t * (1.0 + 1e-6));  // float rows
    EXPECT_GE(lt, l);
    const double conf = k->MeasurementLogLikelihood(x) - l;
    const Eigen::Vector3d turned(x.x(), x.y(), x.z() + 1.0);
    EXPECT_NEAR(k->MeasurementLogLikelihood(turned) - base->MeasurementLogLikelihood(turned), conf,
                1e-9);
    conf_varies = conf_varies || std::abs(conf - conf_at) > 1e-6;
  }
  EXPECT_TRUE(conf_varies);
}

TEST(MclTest, ConfidenceTermOnlyWhileTheSetIsSpread) {
  ParallaxWorld world;
  const Eigen::Vector3d truth(-0.3, 0.0, -30.0 * kDeg);
  const ParallaxWorld::Frame frame(world, truth, -1.0);
  const std::vector<MclMeasurement>& z = frame.parallax();
  MclOptions spread, keep;
  spread.parallax_confidence_above_spread_m = 0.3;
  keep.parallax_keep_confidence = true;
  // Particles around the truth with a position spread of `std_m`, updated once.
  auto updated = [&](const MclOptions& o, double std_m) {
    auto mcl = std::make_unique<MonteCarloLocalizer>(o);
    mcl->InitializeAround(truth, Eigen::Vector3d(std_m, std_m, 5.0 * kDeg), ParallaxRoom());
    EXPECT_TRUE(mcl->Update(z));
    return mcl;
  };
  const auto base = updated({}, 0.05), with = updated(keep, 0.05);
  const auto narrow = updated(spread, 0.05), wide = updated(spread, 0.8);
  int differs = 0;
  for (const Eigen::Vector4d& pose : RandomPoses(6, 10)) {
    const Eigen::Vector3d x = pose.head<3>();
    const double l = base->MeasurementLogLikelihood(x);
    const double lk = with->MeasurementLogLikelihood(x);
    EXPECT_DOUBLE_EQ(narrow->MeasurementLogLikelihood(x), l);  // found: parallax only
    EXPECT_DOUBLE_EQ(wide->MeasurementLogLikelihood(x), lk);   // spread: with the confidence
    differs += std::abs(lk - l) > 1e-6;
  }
  EXPECT_GT(differs, 5);
  MclOptions bad;
  bad.parallax_confidence_above_spread_m = -0.1;
  EXPECT_NE(bad.Validate().find("parallax_confidence_above_spread_m"), std::string::npos);
}

TEST(MclTest, ScaledParallaxReadsEachSectorAtTheScaleOfItsView) {
  ParallaxWorld world;
  const Eigen::Vector3d truth(0.2, 0.0, 100.0 * kDeg);
  const ParallaxWorld::Frame frame(world, truth, 0.7);
  const std::vector<MclMeasurement>& parallax = frame.parallax();
  ASSERT_EQ(parallax.size(), 4u);
  // Per spot: the five scales all the frame's own matrix; the real matrix only at the scales
  // below 1 (a view from farther than the spot's) or above 1 (nearer), a poor one elsewhere.
  constexpr int kScales = static_cast<int>(kParallaxScales.size());
  std::vector<std::vector<Eigen::MatrixXf>> same, farther, nearer;
  for (const MclMeasurement& m : parallax) {
    const Eigen::MatrixXf& real = *m.sector_correlation;
    const Eigen::MatrixXf poor = Eigen::MatrixXf::Constant(real.rows(), real.cols(), 1e-3f);
    same.emplace_back(kScales, real);
    farther.emplace_back(kScales, poor);
    nearer.emplace_back(kScales, poor);
    for (int q = 0; q < kScales; ++q) {
      if (kParallaxScales[q] < 1.0) farther.back()[q] = real;
      if (kParallaxScales[q] > 1.0) nearer.back()[q] = real;
    }
  }
  auto with = [&](const std::vector<std::vector<Eigen::MatrixXf>>& scaled) {
    std::vector<MclMeasurement> z = parallax;
    for (size_t j = 0; j < z.size(); ++j) z[j].scaled_correlation = scaled[j];
    auto mcl = std::make_unique<MonteCarloLocalizer>();
    mcl->Initialize(ParallaxRoom());
    EXPECT_TRUE(mcl->Update(z));
    return mcl;
  };
  auto plain = std::make_unique<MonteCarloLocalizer>();
  plain->Initialize(ParallaxRoom());
  ASSERT_TRUE(plain->Update(parallax));
  // The same matrix at every scale is the unscaled measurement.
  const auto s = with(same);
  for (const Eigen::Vector4d& pose : RandomPoses(6, 10)) {
    const double l = plain->MeasurementLogLikelihood(pose.head<3>());
    EXPECT_NEAR(s->MeasurementLogLikelihood(pose.head<3>()), l, 1e-5 * std::abs(l));
  }
  // 0.5 m back, the robot sees its scene points from farther than the spot did (scales below
  // 1); 0.5 m ahead, from nearer. Each scaled measurement favours the pose its real matrices
  // are read at, against the unscaled one.
  const Eigen::Vector2d ahead(std::cos(truth.z()), std::sin(truth.z()));
  const Eigen::Vector2d back_xy = truth.head<2>() - 0.5 * ahead;
  const Eigen::Vector2d ahead_xy = truth.head<2>() + 0.5 * ahead;
  auto back_minus_ahead = [&](const MonteCarloLocalizer& mcl) {
    return BestOverHeading(mcl, back_xy, truth.z()) - BestOverHeading(mcl, ahead_xy, truth.z());
  };
  const double d_plain = back_minus_ahead(*plain);
  const double d_farther = back_minus_ahead(*with(farther));
  const double d_nearer = back_minus_ahead(*with(nearer));
  std::cout << "log-likelihood back minus ahead: unscaled " << d_plain << ", real at scales < 1 "
            << d_farther << ", real at scales > 1 " << d_nearer << "\n";
  EXPECT_GT(d_farther, d_plain + 1.0);
  EXPECT_LT(d_nearer, d_plain - 1.0);
}

// The parallax measurement in its direct formulation, kept as the reference that the filter's
// faster evaluation must reproduce: every sector's ray direction from a polynomial atan2, the
// scene point's azimuth from the spot by atan2 after each of the two fixed-point steps, the
// depths through DepthAt, and the rows of log Corr built per measurement.
namespace reference {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;

double FastWrap(double a) { return a - kTwoPi * std::floor((a + kPi) / kTwoPi); }

double FastAtan2(double y, double x) {
  const double ax = std::abs(x), ay = std::abs(y);
  const double mx = std::max(ax, ay);
  if (mx == 0.0) return 0.0;
  const double a = std::min(ax, ay) / mx;
  const double s = a * a;
  double r = ((-0.0464964749 * s + 0.15931422) * s - 0.327622764) * s * a + a;
  if (ay > ax) r = 0.5 * kPi - r;
  if (x < 0.0) r = kPi - r;
  return y < 0.0 ? -r : r;
}

// Row i of `corr` as MclOptions describes it (kNumSectors + 1 values, wrapped).
std::vector<float> Row(const MclMeasurement& z, const Eigen::MatrixXf& corr, Eigen::Index i,
                       const MclOptions& o) {
  float best = -std::numeric_limits<float>::infinity();
  for (int b = 0; b < kNumSectors; ++b) {
    if (z.depths->seen[b]) {
      best = std::max(best, kNumPairs * std::log(std::max((*z.sector_correlation)(i, b), 1e-30f)));
    }
  }
  if (!std::isfinite(best)) best = 0.0f;
  std::vector<float> dst(kNumSectors + 1);
  const float scale = static_cast<float>(1.0 / o.parallax_temperature);
  const float clip = static_cast<float>(-o.parallax_clip);
  for (int b = 0; b < kNumSectors; ++b) {
    const float v = kNumPairs * std::log(std::max(corr(i, b), 1e-30f));
    dst[b] = std::max(v - best, clip) * scale;
  }
  double mean = 0.0;
  int seen = 0;
  for (int b = 0; b < kNumSectors; ++b) {
    if (z.depths->seen[b]) mean += dst[b], ++seen;
  }
  if (seen > 0 && seen < kNumSectors) {
    for (int b = 0; b < kNumSectors; ++b) {
      if (!z.depths->seen[b]) dst[b] = static_cast<float>(mean / seen);
    }
  }
  dst[kNumSectors] = dst[0];
  return dst;
}

// The parallax term of one measurement at pose (x, y, theta), without the confidence term.
double ParallaxLogLikelihood(const MclMeasurement& z, const MclOptions& o, double x, double y,
                             double theta) {
  constexpr double kSectorRad = kTwoPi / kNumSectors;
  const double frame = WrapRad(z.spot_frame_rad);
  const bool scaled = z.scaled_correlation.size() == kParallaxScales.size();
  const double ct = std::cos(theta), st = std::sin(theta);
  const double cam_x = z.camera_in_body.x(), cam_y = z.camera_in_body.y();
  const double dx = x + ct * cam_x - st * cam_y - z.spot_position.x();
  const double dy = y + st * cam_x + ct * cam_y - z.spot_position.y();
  const double dd = dx * dx + dy * dy;
  double sum = 0.0;
  for (Eigen::Index k = 0; k < z.sector_correlation->rows(); ++k) {
    const double c = (z.observed_sectors[k] + 0.5) * kSectorRad - z.odom_heading_rad;
    const double ux = ct * std::cos(c) - st * std::sin(c);
    const double uy = st * std::cos(c) + ct * std::sin(c);
    const double b = ux * dx + uy * dy;
    double psi = FastAtan2(uy, ux);
    double r = 0.0, t = 0.0;
    for (int it = 0; it < 2; ++it) {
      r = DepthAt(*z.depths, psi - frame);
      const double disc = b * b - dd + r * r;
      t = disc > 0.0 ? std::max(-b + std::sqrt(disc), 0.05) : r;
      psi = FastAtan2(dy + t * uy, dx + t * ux);
    }
    double u = FastWrap(psi - frame) / kSectorRad - 0.5;
    if (u < 0.0) u += kNumSectors;
    const int i = std::min(static_cast<int>(u), kNumSectors - 1);
    const double f = u - i;
    if (!scaled) {
      const std::vector<float> row = Row(z, *z.sector_correlation, k, o);
      sum += row[i] + f * (row[i + 1] - row[i]);
      continue;
    }
    const int num_scales = static_cast<int>(kParallaxScales.size());
    const double q = std::clamp(2.0 * std::log2(r / t) + 2.0, 0.0, num_scales - 1.000001);
    const int qi = static_cast<int>(q);
    const double qf = q - qi;
    const std::vector<float> lo = Row(z, z.scaled_correlation[qi], k, o);
    const std::vector<float> hi = Row(z, z.scaled_correlation[qi + 1], k, o);
    const double vlo = lo[i] + f * (lo[i + 1] - lo[i]);
    const double vhi = hi[i] + f * (hi[i + 1] - hi[i]);
    sum += vlo + qf * (vhi - vlo);
  }
  return sum;
}

}  // namespace reference

// The filter's parallax log-likelihood against the reference formulation on fixed inputs: spot
// frames as learned and rotated, the rays from the body and from a camera ahead of it, the
// plain and the view-scaled reading, poses among the spots with headings beyond +-pi too. The
// two differ by the polynomial atan2's error (2.1e-4 rad, 0.003 sectors) where the reference
// takes the ray's own direction through it.
TEST(MclTest, ParallaxLikelihoodMatchesTheReferenceFormulation) {
  const MclOptions options;
  double worst = 0.0;
  int compared = 0;
  for (const bool rotated : {false, true}) {
    ParallaxWorldOptions wo;
    wo.rotated_spot_frames = rotated;
    const ParallaxWorld world(wo);
    const std::vector<Eigen::Vector4d> truths = RandomPoses(rotated ? 11 : 12, 3);
    for (const Eigen::Vector4d& truth : truths) {
      const ParallaxWorld::Frame frame(world, truth.head<3>(), truth.w());
      for (const int variant : {0, 1, 2}) {
        std::vector<MclMeasurement> z = frame.parallax();
        ASSERT_FALSE(z.empty());
        std::vector<std::vector<Eigen::MatrixXf>> scaled(z.size());
        for (size_t j = 0; j < z.size(); ++j) {
          if (variant == 1) z[j].camera_in_body = Eigen::Vector2d(0.135, -0.04);
          if (variant == 2) {
            // Each scale's matrix a different power of the frame's, so the scales differ.
            for (size_t q = 0; q < kParallaxScales.size(); ++q) {
              scaled[j].push_back(z[j].sector_correlation->array().pow(0.6f + 0.2f * q).matrix());
            }
            z[j].scaled_correlation = scaled[j];
          }
        }
        std::vector<Eigen::Vector3d> poses;
        for (const Eigen::Vector4d& p : RandomPoses(100 + compared, 60)) {
          poses.push_back(p.head<3>());
        }
        poses.push_back(truth.head<3>());
        poses.push_back({0.1, 0.2, 7.0});    // headings beyond +-pi
        poses.push_back({-0.3, 0.4, -9.5});  //
        poses.push_back({0.7, -0.4, 0.3});   // on a spot
        MonteCarloLocalizer scorer(options);
        std::vector<double> ll(poses.size(), 0.0);
        scorer.ScorePoses(z, poses, ll);
        for (size_t k = 0; k < poses.size(); ++k) {
          double expected = 0.0;
          for (const MclMeasurement& m : z) {
            expected += reference::ParallaxLogLikelihood(m, options, poses[k].x(), poses[k].y(),
                                                         poses[k].z());
          }
          // Per sector term (each in [-0.8, 0]): within 1e-3 on average.
          const double terms = static_cast<double>(z.size() * frame.observed_sectors());
          EXPECT_NEAR(ll[k], expected, 1e-3 * terms)
              << "rotated " << rotated << " variant " << variant << " pose " << k;
          worst = std::max(worst, std::abs(ll[k] - expected) / terms);
          ++compared;
        }
      }
    }
  }
  std::cout << compared << " poses; the largest difference per sector term: " << worst << "\n";
}

TEST(MclTest, OptionsNameTheBadField) {
  MclOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.num_particles = 3;
  EXPECT_EQ(o.Validate(), "mcl.num_particles must be >= 10, got 3");
  o = {};
  o.alpha_slow = 0.5;
  EXPECT_NE(o.Validate().find("mcl.alpha_slow"), std::string::npos);
  o = {};
  o.alpha3 = -1;
  EXPECT_NE(o.Validate().find("mcl.alpha3"), std::string::npos);
  o = {};
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    o = {};
    o.parallax_temperature = bad;
    EXPECT_NE(o.Validate().find("mcl.parallax_temperature"), std::string::npos) << bad;
    EXPECT_THROW(MonteCarloLocalizer{o}, std::invalid_argument);
    o = {};
    o.parallax_clip = bad;
    EXPECT_NE(o.Validate().find("mcl.parallax_clip"), std::string::npos) << bad;
    EXPECT_THROW(MonteCarloLocalizer{o}, std::invalid_argument);
  }
  for (double bad : {0.0, -0.1, 1.5}) {
    o = {};
    o.max_random_fraction = bad;
    EXPECT_NE(o.Validate().find("mcl.max_random_fraction"), std::string::npos) << bad;
  }
  o = {};
  o.bearing.min_sigma_deg = 0;
  EXPECT_NE(o.Validate().find("mcl.bearing.min_sigma_deg"), std::string::npos);
  EXPECT_THROW(MonteCarloLocalizer{o}, std::invalid_argument);
  MapBounds bad;
  EXPECT_NE(bad.Validate(), "");
  MonteCarloLocalizer mcl;
  EXPECT_THROW(mcl.Initialize(bad), std::invalid_argument);
}

}  // namespace
}  // namespace panoloc::core
