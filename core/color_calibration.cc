#include "core/color_calibration.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <numeric>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "core/internal/color_segment.h"

// Segment's SSSE3 path: x86 with GCC or Clang, chosen at run time (the build's baseline is SSE2).
#if (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
#define PANOLOC_SEGMENT_SSSE3 1
#else
#define PANOLOC_SEGMENT_SSSE3 0
#endif

namespace panoloc::core {
namespace {

constexpr double kLog2Pi = 1.8378770664093454836;  // log(2 pi)
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
constexpr int kMaxClasses = 255;

// A component whose responsibilities sum to less than one sample (or, for tiny sample sets, to
// less than half its fair share n / k) is treated as empty.
constexpr double kMinComponentSamples = 1.0;
// Each component may be re-seeded this often; after that an empty component is dropped (weight 0)
// so that EM cannot cycle forever between re-seeding and collapsing.
constexpr int kMaxReseedsPerComponent = 3;
// Lloyd iterations run after k-means++ seeding, before EM.
constexpr int kKMeansIterations = 10;
// Seeding plus k-means is repeated this often; EM starts from the run with the lowest k-means cost.
constexpr int kSeedingRestarts = 4;

template <typename T>
std::string Describe(const T& value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

// Uniform in [0, 1) from one 32-bit mt19937 output; unlike std::uniform_real_distribution, the
// result is the same on every standard library.
double Uniform01(std::mt19937& rng) { return static_cast<double>(rng()) * (1.0 / 4294967296.0); }

size_t UniformIndex(std::mt19937& rng, size_t n) {
  return std::min(n - 1, static_cast<size_t>(Uniform01(rng) * static_cast<double>(n)));
}

// log(weight * N(x; mean, covariance)), with the covariance inverted once.
struct LogGaussian {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d precision = Eigen::Matrix3d::Identity();
  double log_norm = kNegInf;  // log(weight) - (3 log(2 pi) + log det covariance) / 2
  bool active = false;        // false for a class of weight 0: it never wins

  double operator()(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d d = x - mean;
    return log_norm - 0.5 * d.dot(precision * d);
  }
};

// Prepares `c` for evaluation. Returns false when the class is unusable: a negative or non-finite
// weight, a non-finite mean, or a covariance that is not symmetric positive definite. A class of
// weight 0 is usable but inactive.
bool MakeLogGaussian(const ColorClass& c, LogGaussian* out) {
  *out = LogGaussian{};
  if (!std::isfinite(c.weight) || c.weight < 0.0) return false;
  if (!c.mean.allFinite() || !c.covariance.allFinite()) return false;
  const double asymmetry = (c.covariance - c.covariance.transpose()).cwiseAbs().maxCoeff();
  if (asymmetry > 1e-9 * (1.0 + c.covariance.cwiseAbs().maxCoeff())) return false;
  const Eigen::LLT<Eigen::Matrix3d> llt(c.covariance);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Vector3d diag = llt.matrixLLT().diagonal();
  if (!(diag.minCoeff() > 0.0)) return false;
  const double log_det = 2.0 * diag.array().log().sum();
  out->mean = c.mean;
  out->precision = llt.solve(Eigen::Matrix3d::Identity());
  if (!std::isfinite(log_det) || !out->precision.allFinite()) return false;
  if (c.weight > 0.0) {
    out->log_norm = std::log(c.weight) - 0.5 * (3.0 * kLog2Pi + log_det);
    out->active = true;
  }
  return true;
}

// Evenly spaced, deterministic subsample of at most `max_samples`.
std::vector<Eigen::Vector3d> Subsample(const std::vector<Eigen::Vector3d>& samples,
                                       int max_samples) {
  const size_t n = samples.size();
  const size_t m = static_cast<size_t>(max_samples);
  if (n <= m) return samples;
  // Sample floor(i * n / m), written as i * q + floor(i * r / m) so that nothing overflows.
  const size_t q = n / m;
  const size_t r = n % m;
  std::vector<Eigen::Vector3d> out(m);
  for (size_t i = 0; i < m; ++i) out[i] = samples[i * q + i * r / m];
  return out;
}

// Index drawn with probability proportional to d2[i] (D^2 weighting); uniform when all are 0.
size_t DrawBySquaredDistance(const std::vector<double>& d2, double total, std::mt19937& rng) {
  const size_t n = d2.size();
  if (!(total > 0.0)) return UniformIndex(rng, n);  // every sample coincides with a centre
  const double target = Uniform01(rng) * total;
  double cumulative = 0.0;
  for (size_t i = 0; i < n; ++i) {
    cumulative += d2[i];
    if (cumulative > target) return i;
  }
  for (size_t i = n; i-- > 0;) {  // only reachable through rounding
    if (d2[i] > 0.0) return i;
  }
  return n - 1;
}

// Greedy k-means++ (as in scikit-learn): each new centre is the best of a few D^2-weighted
// candidates, the one that lowers the sum of squared distances most. Plain k-means++ too often
// puts two centres in one cluster and one between two others, which EM cannot undo.
std::vector<Eigen::Vector3d> SeedKMeansPlusPlus(const std::vector<Eigen::Vector3d>& x, int k,
                                                std::mt19937& rng) {
  const size_t n = x.size();
  const int trials = 2 + static_cast<int>(std::log(static_cast<double>(k)));
  std::vector<Eigen::Vector3d> centres;
  centres.reserve(k);
  centres.push_back(x[UniformIndex(rng, n)]);
  std::vector<double> d2(n), candidate_d2(n), best_d2(n);
  double total = 0.0;
  for (size_t i = 0; i < n; ++i) {
    d2[i] = (x[i] - centres[0]).squaredNorm();
    total += d2[i];
  }
  while (static_cast<int>(centres.size()) < k) {
    size_t best = 0;
    double best_total = std::numeric_limits<double>::infinity();
    for (int t = 0; t < trials; ++t) {
      const size_t candidate = DrawBySquaredDistance(d2, total, rng);
      double candidate_total = 0.0;
      for (size_t i = 0; i < n; ++i) {
        candidate_d2[i] = std::min(d2[i], (x[i] - x[candidate]).squaredNorm());
        candidate_total += candidate_d2[i];
      }
      if (candidate_total < best_total) {
        best = candidate;
        best_total = candidate_total;
        best_d2.swap(candidate_d2);
      }
    }
    centres.push_back(x[best]);
    d2.swap(best_d2);
    total = best_total;
  }
  return centres;
}

// Lloyd iterations. On return labels[i] is the nearest centre of x[i] (lowest index on ties);
// returns the sum of squared distances to those centres.
double RunKMeans(const std::vector<Eigen::Vector3d>& x, int iterations,
                 std::vector<Eigen::Vector3d>* centres, std::vector<int>* labels) {
  const size_t n = x.size();
  const int k = static_cast<int>(centres->size());
  labels->assign(n, -1);
  double cost = 0.0;
  for (int it = 0;; ++it) {
    bool changed = false;
    cost = 0.0;
    for (size_t i = 0; i < n; ++i) {
      int best = 0;
      double best_d2 = (x[i] - (*centres)[0]).squaredNorm();
      for (int j = 1; j < k; ++j) {
        const double d2 = (x[i] - (*centres)[j]).squaredNorm();
        if (d2 < best_d2) {
          best_d2 = d2;
          best = j;
        }
      }
      cost += best_d2;
      if ((*labels)[i] != best) {
        (*labels)[i] = best;
        changed = true;
      }
    }
    if (!changed || it == iterations) break;
    std::vector<Eigen::Vector3d> sums(k, Eigen::Vector3d::Zero());
    std::vector<size_t> counts(k, 0);
    for (size_t i = 0; i < n; ++i) {
      sums[(*labels)[i]] += x[i];
      ++counts[(*labels)[i]];
    }
    for (int j = 0; j < k; ++j) {
      if (counts[j] > 0) (*centres)[j] = sums[j] / static_cast<double>(counts[j]);
    }
  }
  return cost;
}

Eigen::Matrix3d SampleCovariance(const std::vector<Eigen::Vector3d>& x) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& v : x) mean += v;
  mean /= static_cast<double>(x.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& v : x) cov += (v - mean) * (v - mean).transpose();
  return cov / static_cast<double>(x.size());
}

// Hard-assignment mixture from the k-means labels. Empty clusters get weight 0 (EM re-seeds them).
std::vector<ColorClass> InitialClasses(const std::vector<Eigen::Vector3d>& x,
                                       const std::vector<Eigen::Vector3d>& centres,
                                       const std::vector<int>& labels, double floor) {
  const size_t n = x.size();
  const int k = static_cast<int>(centres.size());
  const Eigen::Matrix3d floor_matrix = floor * Eigen::Matrix3d::Identity();
  std::vector<ColorClass> classes(k);
  std::vector<size_t> counts(k, 0);
  for (int j = 0; j < k; ++j) classes[j].mean.setZero();
  for (size_t i = 0; i < n; ++i) {
    classes[labels[i]].mean += x[i];
    ++counts[labels[i]];
  }
  std::vector<Eigen::Matrix3d> scatter(k, Eigen::Matrix3d::Zero());
  for (int j = 0; j < k; ++j) {
    if (counts[j] > 0) classes[j].mean /= static_cast<double>(counts[j]);
  }
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = x[i] - classes[labels[i]].mean;
    scatter[labels[i]] += d * d.transpose();
  }
  const Eigen::Matrix3d global = SampleCovariance(x) + floor_matrix;
  for (int j = 0; j < k; ++j) {
    if (counts[j] == 0) {
      classes[j].mean = centres[j];
      classes[j].covariance = global;
      classes[j].weight = 0.0;
    } else {
      classes[j].covariance = scatter[j] / static_cast<double>(counts[j]) + floor_matrix;
      classes[j].weight = static_cast<double>(counts[j]) / static_cast<double>(n);
    }
  }
  return classes;
}

// Returns true when the image's buffer matches its size (0 x 0 with no data counts).
bool HasValidBuffer(const YCbCrImage& image) {
  return image.width >= 0 && image.height >= 0 &&
         image.data.size() == static_cast<size_t>(image.width) * image.height * 3;
}

void CheckBits(int bits, const char* where) {
  if (bits < 1 || bits > 8) {
    throw std::invalid_argument(std::string(where) + ": bits_per_channel must be in [1, 8], got " +
                                std::to_string(bits));
  }
}

// Value at the given percentile of a histogram of `total` > 0 counts, by nearest rank: the
// smallest value whose cumulative count reaches ceil(percent / 100 * total).
int Percentile(const std::array<int64_t, 256>& histogram, int64_t total, int percent) {
  const int64_t rank = std::max<int64_t>(1, (total * percent + 99) / 100);
  int64_t cumulative = 0;
  for (int v = 0; v < 256; ++v) {
    cumulative += histogram[v];
    if (cumulative >= rank) return v;
  }
  return 255;
}

}  // namespace

std::string ColorClusteringOptions::Validate() const {
  if (num_classes < 1 || num_classes > kMaxClasses) {
    return "num_classes must be in [1, 255], got " + std::to_string(num_classes);
  }
  if (max_iterations < 1)
    return "max_iterations must be >= 1, got " + std::to_string(max_iterations);
  if (!std::isfinite(tolerance) || tolerance < 0.0) {
    return "tolerance must be finite and >= 0, got " + Describe(tolerance);
  }
  if (!std::isfinite(covariance_floor) || covariance_floor <= 0.0) {
    return "covariance_floor must be finite and > 0, got " + Describe(covariance_floor);
  }
  if (max_samples < num_classes) {
    return "max_samples must be >= num_classes (" + std::to_string(num_classes) + "), got " +
           std::to_string(max_samples);
  }
  return "";
}

int GaussianMixture::Classify(const Eigen::Vector3d& x) const {
  int best = -1;
  double best_log_posterior = kNegInf;
  for (size_t j = 0; j < classes.size(); ++j) {
    LogGaussian g;
    if (!MakeLogGaussian(classes[j], &g) || !g.active) continue;
    const double lp = g(x);
    if (best < 0 || lp > best_log_posterior) {
      best = static_cast<int>(j);
      best_log_posterior = lp;
    }
  }
  return best;
}

GaussianMixture FitGaussianMixture(const std::vector<Eigen::Vector3d>& samples,
                                   const ColorClusteringOptions& options) {
  if (const std::string error = options.Validate(); !error.empty()) {
    throw std::invalid_argument("FitGaussianMixture: " + error);
  }
  const int k = options.num_classes;
  if (samples.size() < static_cast<size_t>(k)) {
    throw std::invalid_argument("FitGaussianMixture: needs at least num_classes (" +
                                std::to_string(k) + ") samples, got " +
                                std::to_string(samples.size()));
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!samples[i].allFinite()) {
      throw std::invalid_argument("FitGaussianMixture: sample " + std::to_string(i) +
                                  " is not finite");
    }
  }

  const std::vector<Eigen::Vector3d> x = Subsample(samples, options.max_samples);
  const size_t n = x.size();
  const double n_double = static_cast<double>(n);
  const Eigen::Matrix3d floor_matrix = options.covariance_floor * Eigen::Matrix3d::Identity();
  const double min_count = std::min(kMinComponentSamples, 0.5 * n_double / k);

  std::mt19937 rng(options.seed);
  std::vector<Eigen::Vector3d> centres;
  std::vector<int> labels;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int restart = 0; restart < kSeedingRestarts; ++restart) {
    std::vector<Eigen::Vector3d> trial_centres = SeedKMeansPlusPlus(x, k, rng);
    std::vector<int> trial_labels;
    const double cost = RunKMeans(x, kKMeansIterations, &trial_centres, &trial_labels);
    if (restart == 0 || cost < best_cost) {
      best_cost = cost;
      centres = std::move(trial_centres);
      labels = std::move(trial_labels);
    }
  }

  GaussianMixture mixture;
  mixture.classes = InitialClasses(x, centres, labels, options.covariance_floor);

  std::vector<LogGaussian> components(k);
  std::vector<double> log_p(k);
  std::vector<double> responsibility(n * k);
  std::vector<double> sample_log_likelihood(n);
  std::vector<int> reseeds(k, 0);
  double previous = kNegInf;
  bool check_convergence = false;

  for (;;) {
    // E step: responsibilities and the log-likelihood of the current parameters.
    for (int j = 0; j < k; ++j) {
      if (!MakeLogGaussian(mixture.classes[j], &components[j])) components[j].active = false;
    }
    double total = 0.0;
    for (size_t i = 0; i < n; ++i) {
      double max_log_p = kNegInf;
      for (int j = 0; j < k; ++j) {
        log_p[j] = components[j].active ? components[j](x[i]) : kNegInf;
        max_log_p = std::max(max_log_p, log_p[j]);
      }
      if (!std::isfinite(max_log_p)) {
        throw std::logic_error("FitGaussianMixture: no usable component (internal error)");
      }
      double sum = 0.0;
      double* r = &responsibility[i * k];
      for (int j = 0; j < k; ++j) {
        r[j] = components[j].active ? std::exp(log_p[j] - max_log_p) : 0.0;
        sum += r[j];
      }
      for (int j = 0; j < k; ++j) r[j] /= sum;
      sample_log_likelihood[i] = max_log_p + std::log(sum);
      total += sample_log_likelihood[i];
    }
    mixture.mean_log_likelihood = total / n_double;
    // The floor makes EM not strictly monotone, so the likelihood may dip slightly; as in
    // scikit-learn, converged means the change is small either way.
    if (check_convergence && std::abs(mixture.mean_log_likelihood - previous) < options.tolerance) {
      break;
    }
    if (mixture.iterations >= options.max_iterations) break;
    previous = mixture.mean_log_likelihood;

    // M step.
    std::vector<double> count(k, 0.0);
    std::vector<Eigen::Vector3d> sum_x(k, Eigen::Vector3d::Zero());
    for (size_t i = 0; i < n; ++i) {
      const double* r = &responsibility[i * k];
      for (int j = 0; j < k; ++j) {
        count[j] += r[j];
        sum_x[j] += r[j] * x[i];
      }
    }
    std::vector<bool> healthy(k, false);
    for (int j = 0; j < k; ++j) {
      healthy[j] = count[j] >= min_count;
      if (healthy[j]) mixture.classes[j].mean = sum_x[j] / count[j];
    }
    std::vector<Eigen::Matrix3d> scatter(k, Eigen::Matrix3d::Zero());
    for (size_t i = 0; i < n; ++i) {
      const double* r = &responsibility[i * k];
      for (int j = 0; j < k; ++j) {
        if (!healthy[j]) continue;
        const Eigen::Vector3d d = x[i] - mixture.classes[j].mean;
        scatter[j].noalias() += r[j] * (d * d.transpose());
      }
    }
    Eigen::Matrix3d typical_covariance = Eigen::Matrix3d::Zero();
    double healthy_count = 0.0;
    for (int j = 0; j < k; ++j) {
      if (!healthy[j]) continue;
      ColorClass& c = mixture.classes[j];
      c.covariance = scatter[j] / count[j] + floor_matrix;
      c.covariance = 0.5 * (c.covariance + c.covariance.transpose()).eval();
      c.weight = count[j] / n_double;
      LogGaussian probe;
      if (!MakeLogGaussian(c, &probe)) {
        healthy[j] = false;  // Singular or non-finite: treat as collapsed.
        continue;
      }
      typical_covariance += count[j] * c.covariance;
      healthy_count += count[j];
    }
    typical_covariance =
        healthy_count > 0.0
            ? Eigen::Matrix3d(typical_covariance / healthy_count)
            : Eigen::Matrix3d(SampleCovariance(x) / static_cast<double>(k) + floor_matrix);

    // Re-seed collapsed components at the samples the mixture explains worst.
    std::vector<size_t> worst;
    size_t next_worst = 0;
    bool reseeded = false;
    for (int j = 0; j < k; ++j) {
      if (healthy[j]) continue;
      ColorClass& c = mixture.classes[j];
      if (reseeds[j] >= kMaxReseedsPerComponent) {
        c.weight = 0.0;  // Dropped for good; mean and covariance keep their last values.
        if (!c.mean.allFinite() || !c.covariance.allFinite()) {
          c.mean.setZero();
          c.covariance = typical_covariance;
        }
        continue;
      }
      if (worst.empty()) {
        worst.resize(n);
        std::iota(worst.begin(), worst.end(), size_t{0});
        const size_t needed = std::min<size_t>(n, static_cast<size_t>(k));
        std::partial_sort(worst.begin(), worst.begin() + needed, worst.end(),
                          [&](size_t a, size_t b) {
                            return sample_log_likelihood[a] < sample_log_likelihood[b] ||
                                   (sample_log_likelihood[a] == sample_log_likelihood[b] && a < b);
                          });
        worst.resize(needed);
      }
      c.mean = x[worst[next_worst++ % worst.size()]];
      c.covariance = typical_covariance;
      c.weight = 1.0 / static_cast<double>(k);
      ++reseeds[j];
      ++mixture.reseeds;
      reseeded = true;
    }
    // Re-seeded and dropped components change the total; at least one healthy one remains.
    double weight_sum = 0.0;
    for (const ColorClass& c : mixture.classes) weight_sum += c.weight;
    if (!(weight_sum > 0.0) || !std::isfinite(weight_sum)) {
      throw std::logic_error("FitGaussianMixture: every component collapsed (internal error)");
    }
    for (ColorClass& c : mixture.classes) c.weight /= weight_sum;
    // After a re-seed the likelihood may drop; judge convergence only on ordinary steps.
    check_convergence = !reseeded;
    ++mixture.iterations;
  }
  return mixture;
}

void AppendPixelSamples(const YCbCrImage& image, int stride, std::vector<Eigen::Vector3d>* out) {
  if (stride < 1) {
    throw std::invalid_argument("AppendPixelSamples: stride must be >= 1, got " +
                                std::to_string(stride));
  }
  if (!HasValidBuffer(image)) {
    throw std::invalid_argument("AppendPixelSamples: image data size does not match " +
                                std::to_string(image.width) + " x " + std::to_string(image.height));
  }
  const size_t pixels = image.data.size() / 3;
  out->reserve(out->size() + (pixels + stride - 1) / stride);
  for (size_t p = 0; p < pixels; p += static_cast<size_t>(stride)) {
    const uint8_t* c = &image.data[p * 3];
    out->emplace_back(c[0], c[1], c[2]);
  }
}

ColorTable::ColorTable(const GaussianMixture& mixture, int bits_per_channel)
    : bits_(bits_per_channel) {
  CheckBits(bits_per_channel, "ColorTable");
  const int k = static_cast<int>(mixture.classes.size());
  if (k < 1 || k > kMaxClasses) {
    throw std::invalid_argument(
        "ColorTable: the mixture must have between 1 and 255 classes, got " + std::to_string(k));
  }
  // Per active class: log posterior = log_norm - q/2, q = d' P d with d = centre - mean, expanded
  // per (y, cb) row into a quadratic in cr.
  struct Prepared {
    int index;
    LogGaussian g;
  };
  std::vector<Prepared> active;
  for (int j = 0; j < k; ++j) {
    LogGaussian g;
    if (!MakeLogGaussian(mixture.classes[j], &g)) {
      throw std::invalid_argument(
          "ColorTable: class " + std::to_string(j) +
          " has a negative or non-finite weight, a non-finite mean, or a covariance that is not "
          "symmetric positive definite");
    }
    if (g.active) active.push_back({j, g});
  }
  if (active.empty()) throw std::invalid_argument("ColorTable: no class has a positive weight");
  num_classes_ = k;

  const int cells = 1 << bits_;
  const int shift = 8 - bits_;
  const double half = static_cast<double>(1 << shift) / 2.0;
  auto centre = [&](int c) { return static_cast<double>(c << shift) + half; };
  table_.assign(static_cast<size_t>(1) << (3 * bits_), 0);

  const size_t m = active.size();
  std::vector<double> row_constant(m), row_linear(m), quadratic(m);
  for (size_t a = 0; a < m; ++a) quadratic[a] = -0.5 * active[a].g.precision(2, 2);
  size_t index = 0;
  for (int y = 0; y < cells; ++y) {
    for (int cb = 0; cb < cells; ++cb) {
      for (size_t a = 0; a < m; ++a) {
        const LogGaussian& g = active[a].g;
        const Eigen::Matrix3d& p = g.precision;
        const double dy = centre(y) - g.mean[0];
        const double dcb = centre(cb) - g.mean[1];
        row_constant[a] =
            g.log_norm - 0.5 * (p(0, 0) * dy * dy + 2.0 * p(0, 1) * dy * dcb + p(1, 1) * dcb * dcb);
        row_linear[a] = -(p(0, 2) * dy + p(1, 2) * dcb);
      }
      for (int cr = 0; cr < cells; ++cr, ++index) {
        size_t best = 0;
        double best_score = kNegInf;
        for (size_t a = 0; a < m; ++a) {
          const double dcr = centre(cr) - active[a].g.mean[2];
          const double score = row_constant[a] + (row_linear[a] + quadratic[a] * dcr) * dcr;
          if (a == 0 || score > best_score) {
            best = a;
            best_score = score;
          }
        }
        table_[index] = static_cast<uint8_t>(active[best].index);
      }
    }
  }
}

ColorTable::ColorTable(int bits_per_channel, int num_classes, std::vector<uint8_t> table)
    : bits_(bits_per_channel), num_classes_(num_classes), table_(std::move(table)) {
  CheckBits(bits_per_channel, "ColorTable");
  if (num_classes < 1 || num_classes > kMaxClasses) {
    throw std::invalid_argument("ColorTable: num_classes must be in [1, 255], got " +
                                std::to_string(num_classes));
  }
  const size_t expected = static_cast<size_t>(1) << (3 * bits_per_channel);
  if (table_.size() != expected) {
    throw std::invalid_argument("ColorTable: table has " + std::to_string(table_.size()) +
                                " entries, expected " + std::to_string(expected) + " for " +
                                std::to_string(bits_per_channel) + " bits per channel");
  }
  for (size_t i = 0; i < table_.size(); ++i) {
    if (table_[i] >= num_classes) {
      throw std::invalid_argument("ColorTable: entry " + std::to_string(i) + " holds class " +
                                  std::to_string(table_[i]) + ", but num_classes is " +
                                  std::to_string(num_classes));
    }
  }
}

std::vector<uint8_t> ColorTable::Segment(const YCbCrImage& image) const {
  if (empty()) throw std::logic_error("ColorTable::Segment: the table is empty");
  if (!HasValidBuffer(image)) {
    throw std::invalid_argument("ColorTable::Segment: image data size does not match " +
                                std::to_string(image.width) + " x " + std::to_string(image.height));
  }
  const size_t pixels = image.data.size() / 3;
  // Each chunk's classes go to a buffer on the stack and are appended, so that the output is
  // written once (a std::vector of the frame's size would first be filled with zeros). 2048
  // bytes stay below the size from which glibc's memcpy copies byte by byte (rep movsb).
  constexpr size_t kChunk = 2048;
  std::array<uint8_t, kChunk> buffer;
  std::vector<uint8_t> classes;
  classes.reserve(pixels);
  const bool simd = internal::HasSimdSegment(bits_);
  std::optional<internal::ChannelIndex> index;
  if (!simd) index.emplace(bits_);
  const uint8_t* p = image.data.data();
  const uint8_t* end = p + image.data.size();
  for (size_t i = 0; i < pixels; i += kChunk, p += 3 * kChunk) {
    const size_t n = std::min(kChunk, pixels - i);
    if (simd) {
      internal::SegmentPixelsSimd(p, n, end, bits_, table_.data(), buffer.data());
    } else {
      internal::SegmentPixelsScalar(p, n, *index, table_.data(), buffer.data());
    }
    classes.insert(classes.end(), buffer.begin(), buffer.begin() + static_cast<ptrdiff_t>(n));
  }
  return classes;
}

namespace internal {

ChannelIndex::ChannelIndex(int bits) {
  const int s = 8 - bits;
  for (uint32_t v = 0; v < 256; ++v) {
    y[v] = (v >> s) << (2 * bits);
    cb[v] = (v >> s) << bits;
    cr[v] = v >> s;
  }
}

void SegmentPixelsScalar(const uint8_t* p, size_t n, const ChannelIndex& index,
                         const uint8_t* table, uint8_t* out) {
  // Four pixels an iteration: about a third of the instructions of shifting each channel by a
  // run-time amount.
  const uint32_t* ty = index.y.data();
  const uint32_t* tcb = index.cb.data();
  const uint32_t* tcr = index.cr.data();
  size_t i = 0;
  for (; i + 4 <= n; i += 4, p += 12) {
    out[i] = table[ty[p[0]] | tcb[p[1]] | tcr[p[2]]];
    out[i + 1] = table[ty[p[3]] | tcb[p[4]] | tcr[p[5]]];
    out[i + 2] = table[ty[p[6]] | tcb[p[7]] | tcr[p[8]]];
    out[i + 3] = table[ty[p[9]] | tcb[p[10]] | tcr[p[11]]];
  }
  for (; i < n; ++i, p += 3) out[i] = table[ty[p[0]] | tcb[p[1]] | tcr[p[2]]];
}

#if PANOLOC_SEGMENT_SSSE3

namespace {

// GCC / Clang vector types for the SSSE3 builtins (the same as <tmmintrin.h>'s).
using I8x16 = char __attribute__((vector_size(16)));
using I16x8 = short __attribute__((vector_size(16)));
using I32x4 = int __attribute__((vector_size(16)));

bool CpuHasSsse3() {
  static const bool has = [] {
    __builtin_cpu_init();  // in case this runs before the runtime's own initialisation
    return __builtin_cpu_supports("ssse3") != 0;
  }();
  return has;
}

}  // namespace

bool HasSimdSegment(int bits) { return bits >= 1 && bits <= 6 && CpuHasSsse3(); }

__attribute__((target("ssse3"))) void SegmentPixelsSimd(const uint8_t* p, size_t n,
                                                        const uint8_t* end, int bits,
                                                        const uint8_t* table, uint8_t* out) {
  // With m(v) = v with its low s = 8 - bits bits cleared, i.e. 2^s (v >> s):
  //   2^s index = m(Cr) + m(Cb) 2^bits + m(Y) 2^(2 bits).
  // pshufb puts pixel k's bytes as (Cr, Cb, Y, 0) in 32-bit lane k, pmaddubsw makes the 16-bit
  // pair (m(Cr) + m(Cb) 2^bits, m(Y)) (at most 255 + 255 * 64: no saturation for bits <= 6),
  // pmaddwd the lane's sum with weights (1, 2^(2 bits)).
  const int s = 8 - bits;
  const char low = static_cast<char>((0xFF << s) & 0xFF);
  const I8x16 keep = {low, low, low, low, low, low, low, low,
                      low, low, low, low, low, low, low, low};
  constexpr char kZero = static_cast<char>(0x80);  // pshufb: this byte becomes 0
  const I8x16 order = {2, 1, 0, kZero, 5, 4, 3, kZero, 8, 7, 6, kZero, 11, 10, 9, kZero};
  const char cb = static_cast<char>(1 << bits);
  const I8x16 cr_cb = {1, cb, 1, 0, 1, cb, 1, 0, 1, cb, 1, 0, 1, cb, 1, 0};
  const short y = static_cast<short>(1 << (2 * bits));
  const I16x8 weights = {1, y, 1, y, 1, y, 1, y};
  alignas(16) uint32_t index[16];
  // Sixteen pixels an iteration: four 16-byte loads of which 12 bytes are used, the last one
  // reading 4 bytes past the group, so a group ends at least 4 bytes before `end`.
  const size_t readable = static_cast<size_t>(end - p);
  const size_t groups_end = readable >= 4 ? std::min(n, (readable - 4) / 3) : 0;
  size_t i = 0;
  for (; i + 16 <= groups_end; i += 16) {
    const uint8_t* q = p + 3 * i;
    for (int g = 0; g < 4; ++g) {
      I8x16 v;
      std::memcpy(&v, q + 12 * g, 16);
      const I8x16 lanes = __builtin_ia32_pshufb128(v & keep, order);
      const I32x4 sum =
          __builtin_ia32_pmaddwd128(__builtin_ia32_pmaddubsw128(lanes, cr_cb), weights);
      const I32x4 cell = sum >> s;  // the sum is below 2^31
      std::memcpy(index + 4 * g, &cell, 16);
    }
    // Read the indices back from memory: one load each, fewer instructions than taking the
    // lanes out of the registers, which the compiler would otherwise do.
    __asm__ volatile("" : : "r"(index) : "memory");
    for (int k = 0; k < 16; ++k) out[i + k] = table[index[k]];
  }
  for (; i < n; ++i) {
    const uint8_t* q = p + 3 * i;
    out[i] = table[((q[0] >> s) << (2 * bits)) | ((q[1] >> s) << bits) | (q[2] >> s)];
  }
}

#else

bool HasSimdSegment(int) { return false; }

void SegmentPixelsSimd(const uint8_t*, size_t, const uint8_t*, int, const uint8_t*, uint8_t*) {
  throw std::logic_error("SegmentPixelsSimd: not available on this machine");
}

#endif

}  // namespace internal

std::string AutoShutterOptions::Validate() const {
  if (clip_low < 0 || clip_low > 255) {
    return "clip_low must be in [0, 255], got " + std::to_string(clip_low);
  }
  if (clip_high < 0 || clip_high > 255) {
    return "clip_high must be in [0, 255], got " + std::to_string(clip_high);
  }
  if (clip_low >= clip_high) {
    return "clip_low (" + std::to_string(clip_low) + ") must be < clip_high (" +
           std::to_string(clip_high) + ")";
  }
  if (!(max_clipped_fraction >= 0.0 && max_clipped_fraction <= 1.0)) {
    return "max_clipped_fraction must be in [0, 1], got " + Describe(max_clipped_fraction);
  }
  if (!std::isfinite(clip_penalty) || clip_penalty < 0.0) {
    return "clip_penalty must be finite and >= 0, got " + Describe(clip_penalty);
  }
  return "";
}

ExposureScore ScoreExposure(const YCbCrImage& image, const AutoShutterOptions& options) {
  if (const std::string error = options.Validate(); !error.empty()) {
    throw std::invalid_argument("ScoreExposure: " + error);
  }
  if (!image.IsConsistent()) {
    throw std::invalid_argument(
        "ScoreExposure: the image is empty or its data size does not match " +
        std::to_string(image.width) + " x " + std::to_string(image.height));
  }
  std::array<int64_t, 256> histogram{};
  for (size_t i = 0; i < image.data.size(); i += 3) ++histogram[image.data[i]];
  const int64_t total = static_cast<int64_t>(image.data.size() / 3);
  int64_t clipped = 0;
  for (int v = 0; v < 256; ++v) {
    if (v <= options.clip_low || v >= options.clip_high) clipped += histogram[v];
  }
  ExposureScore s;
  s.spread = Percentile(histogram, total, 95) - Percentile(histogram, total, 5);
  s.clipped_fraction = static_cast<double>(clipped) / static_cast<double>(total);
  s.score = s.spread * (1.0 - options.clip_penalty *
                                  std::max(0.0, s.clipped_fraction - options.max_clipped_fraction));
  return s;
}

int ChooseExposure(const std::vector<YCbCrImage>& frames, const AutoShutterOptions& options,
                   std::vector<ExposureScore>* scores) {
  if (frames.empty()) throw std::invalid_argument("ChooseExposure: no frames given");
  std::vector<ExposureScore> all;
  all.reserve(frames.size());
  int best = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    all.push_back(ScoreExposure(frames[i], options));
    if (all[i].score > all[best].score) best = static_cast<int>(i);
  }
  if (scores != nullptr) *scores = std::move(all);
  return best;
}

}  // namespace panoloc::core
