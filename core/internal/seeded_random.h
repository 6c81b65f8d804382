#ifndef PANOLOC_CORE_INTERNAL_SEEDED_RANDOM_H_
#define PANOLOC_CORE_INTERNAL_SEEDED_RANDOM_H_

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace panoloc::core::internal {

// Seeded draws that are the same on every platform: std::mt19937's raw output is specified by
// the standard, its distributions are not.
class SeededRandom {
 public:
  explicit SeededRandom(uint32_t seed = 1) : engine_(seed) {}

  void Seed(uint32_t seed) {
    engine_.seed(seed);
    has_spare_ = false;
  }
  // Uniform in (0, 1).
  double Uniform() { return (static_cast<double>(engine_()) + 0.5) * (1.0 / 4294967296.0); }
  // Uniform in (lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Standard normal (Box-Muller; the second value of each pair is kept for the next call).
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double r = std::sqrt(-2.0 * std::log(Uniform()));
    const double a = 2.0 * std::numbers::pi * Uniform();
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }

 private:
  std::mt19937 engine_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace panoloc::core::internal

#endif  // PANOLOC_CORE_INTERNAL_SEEDED_RANDOM_H_
