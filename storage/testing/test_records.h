#ifndef PANOLOC_STORAGE_TESTING_TEST_RECORDS_H_
#define PANOLOC_STORAGE_TESTING_TEST_RECORDS_H_

// Seeded random records and helpers for storage's tests (header-only, tests only).

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <array>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "core/panorama_model.h"
#include "core/sector_features.h"
#include "storage/records.h"

namespace panoloc::storage::testing {

// A model with random counts (including 0 and the 65535 saturation value) and seen counts.
inline core::PanoramaModel RandomModel(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> count(0, 65535);
  std::vector<uint16_t> counts(core::PanoramaModel::kNumCounts);
  for (size_t i = 0; i < counts.size(); ++i) {
    const int r = count(rng);
    counts[i] = static_cast<uint16_t>(r % 7 == 0 ? 0 : (r % 11 == 0 ? 65535 : r));
  }
  std::array<uint16_t, core::kNumSectors> seen{};
  for (auto& s : seen) s = static_cast<uint16_t>(count(rng));
  return core::PanoramaModel::FromCounts(std::move(counts), seen);
}

inline Spot RandomSpot(const std::string& name, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> pos(-5.0, 5.0);
  std::uniform_real_distribution<double> conf(0.05, 1.0);
  Spot spot;
  spot.name = name;
  spot.learned.position = Eigen::Vector2d(pos(rng), pos(rng));
  spot.learned.self_confidence = conf(rng);
  spot.heading_reference_rad = pos(rng) * 0.6;
  spot.created_time_us = 1700000000000000 + static_cast<int64_t>(seed) * 1000;
  spot.model = RandomModel(seed * 7919 + 1);
  return spot;
}

inline Calibration RandomCalibration(uint32_t seed, int bits = 4, int num_classes = 10) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> cls(0, num_classes - 1);
  std::uniform_real_distribution<double> u(0.0, 255.0);
  std::vector<uint8_t> table(size_t{1} << (3 * bits));
  for (auto& t : table) t = static_cast<uint8_t>(cls(rng));
  Calibration c;
  c.table = core::ColorTable(bits, num_classes, std::move(table));
  for (int i = 0; i < num_classes; ++i) {
    core::ColorClass k;
    k.mean = Eigen::Vector3d(u(rng), u(rng), u(rng));
    Eigen::Matrix3d a;
    for (int j = 0; j < 9; ++j) a(j / 3, j % 3) = u(rng) / 12.75 - 10.0;
    k.covariance = a * a.transpose() + Eigen::Matrix3d::Identity() * 4.0;
    k.weight = 1.0 / num_classes;
    c.mixture.classes.push_back(k);
  }
  c.mixture.mean_log_likelihood = -12.5 - seed * 0.01;
  c.mixture.iterations = 17 + static_cast<int>(seed % 5);
  c.camera = {static_cast<int>(seed % 3), static_cast<int>((seed / 3) % 3)};
  c.created_time_us = 1700000000000000 + seed;
  return c;
}

inline Target RandomTarget(const std::string& name, const std::vector<std::string>& spots,
                           uint32_t seed, bool with_pose = true) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Target t;
  t.name = name;
  for (const std::string& s : spots) t.confidences.push_back({s, u(rng)});
  if (with_pose) {
    t.pose = PlanarPose{u(rng) * 3.0 - 1.5, u(rng) * 2.0, u(rng) * 6.0 - 3.0};
    // Per-view positions in every third bin, sorted as the store returns them.
    for (int b = 2; b < kTargetViewBins; b += 3) {
      t.views.push_back({b, u(rng) - 0.5, u(rng) - 0.5, 5 + b});
    }
  }
  t.created_time_us = 1700000000000000 + seed * 3;
  return t;
}

inline void ExpectSpotsEqual(const Spot& a, const Spot& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.learned.position, b.learned.position);
  EXPECT_EQ(a.learned.self_confidence, b.learned.self_confidence);
  EXPECT_EQ(a.heading_reference_rad, b.heading_reference_rad);
  EXPECT_EQ(a.created_time_us, b.created_time_us);
  EXPECT_TRUE(a.model == b.model) << "models of spot '" << a.name << "' differ";
}

inline void ExpectCalibrationsEqual(const Calibration& a, const Calibration& b) {
  EXPECT_EQ(a.table.bits_per_channel(), b.table.bits_per_channel());
  EXPECT_EQ(a.table.num_classes(), b.table.num_classes());
  EXPECT_EQ(a.table.table(), b.table.table());
  ASSERT_EQ(a.mixture.classes.size(), b.mixture.classes.size());
  for (size_t i = 0; i < a.mixture.classes.size(); ++i) {
    EXPECT_EQ(a.mixture.classes[i].mean, b.mixture.classes[i].mean) << "class " << i;
    EXPECT_EQ(a.mixture.classes[i].covariance, b.mixture.classes[i].covariance) << "class " << i;
    EXPECT_EQ(a.mixture.classes[i].weight, b.mixture.classes[i].weight) << "class " << i;
  }
  EXPECT_EQ(a.mixture.mean_log_likelihood, b.mixture.mean_log_likelihood);
  EXPECT_EQ(a.mixture.iterations, b.mixture.iterations);
  EXPECT_EQ(a.camera, b.camera);
  EXPECT_EQ(a.created_time_us, b.created_time_us);
}

// A fresh directory under $TMPDIR (or /tmp), removed with everything in it on destruction.
class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base != nullptr && *base != '\0' ? base : "/tmp") +
                       "/panoloc_storage_test.XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    if (::mkdtemp(buf.data()) == nullptr) std::abort();
    path_ = buf.data();
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

}  // namespace panoloc::storage::testing

#endif  // PANOLOC_STORAGE_TESTING_TEST_RECORDS_H_
