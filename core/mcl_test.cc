#include "core/mcl.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <numbers>
#include <vector>

#include "core/internal/seeded_random.h"
#include "core/sector_features.h"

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

MapBounds Room() {
  MapBounds b;
  b.min = Eigen::Vector2d(-1.5, -1.5);
  b.max = Eigen::Vector2d(1.5, 1.5);
  return b;
}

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

TEST(MclTest, RecoversFromAKidnapping) {
  SyntheticWorld world;
  MonteCarloLocalizer mcl;
  mcl.Initialize(Room());
  Eigen::Vector3d truth(0.5, 0.4, 10.0 * kDeg);
  double odom = 0.0;
  for (int k = 0; k < 40; ++k) {
    mcl.Predict(Step(&truth, &odom));
    mcl.Update(world.Measure(truth, odom));
  }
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

TEST(MclTest, PredictMovesParticlesWithTheOdometry) {
  MclOptions o;
  o.alpha1 = o.alpha2 = o.alpha3 = o.alpha4 = 0.0;
  MonteCarloLocalizer mcl(o);
  mcl.InitializeAround(Eigen::Vector3d(1.0, 2.0, 90.0 * kDeg), Eigen::Vector3d::Zero(), Room());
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
  noisy.InitializeAround(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Room());
  noisy.Predict(Eigen::Vector3d(0.5, 0.0, 0.0));
  const double short_walk = noisy.Estimate().covariance(0, 0);
  noisy.Predict(Eigen::Vector3d(1.5, 0.0, 0.0));
  const double long_walk = noisy.Estimate().covariance(0, 0);
  EXPECT_GT(short_walk, 0.0);
  EXPECT_GT(long_walk, 2.0 * short_walk);
  EXPECT_NEAR(noisy.Estimate().pose.x(), 2.0, 0.05);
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
