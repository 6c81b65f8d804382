#include "core/mcl.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr int kNumScales = static_cast<int>(kParallaxScales.size());
// Zeros after each float table of the four-lane parallax evaluation: a masked index reads
// within it.
constexpr int kLanePadding = 128 + 2 - (kNumSectors + 1);
const double kInvSqrtTwoPi = 1.0 / std::sqrt(2.0 * std::numbers::pi);

// Wraps into [-pi, pi) without fmod (the argument is within a few turns).
inline double FastWrap(double a) { return a - kTwoPi * std::floor((a + kPi) / kTwoPi); }

// atan2 to within 2.1e-4 rad (a sector is 0.079 rad): a minimax polynomial of atan on [0, 1]
// and the octant symmetries. About ten times cheaper than std::atan2 in the parallax loop.
inline double FastAtan2(double y, double x) {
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

// Sector coordinates: v = (map azimuth - the spot's frame) / sector width - 0.5, in [0, 80),
// sector k's centre at v = k; DepthAt's and the parallax rows' interpolation variable.
constexpr double kSectorsPerRad = kNumSectors / (2.0 * std::numbers::pi);

// Into [0, kNumSectors) from [-kNumSectors, 2 kNumSectors).
inline double WrapSectors(double v) {
  if (v < 0.0) v += kNumSectors;
  if (v >= kNumSectors) v -= kNumSectors;
  return v;
}

// AMCL's measure of a turn for the noise: walking backwards is a small turn, not a half turn.
double TurnForNoise(double rot) {
  const double a = std::abs(WrapRad(rot));
  return std::min(a, kPi - a);
}

}  // namespace

std::string MclOptions::Validate() const {
  std::ostringstream err;
  if (num_particles < 10) {
    err << "mcl.num_particles must be >= 10, got " << num_particles;
  } else if (!(alpha1 >= 0.0 && std::isfinite(alpha1))) {
    err << "mcl.alpha1 must be >= 0, got " << alpha1;
  } else if (!(alpha2 >= 0.0 && std::isfinite(alpha2))) {
    err << "mcl.alpha2 must be >= 0, got " << alpha2;
  } else if (!(alpha3 >= 0.0 && std::isfinite(alpha3))) {
    err << "mcl.alpha3 must be >= 0, got " << alpha3;
  } else if (!(alpha4 >= 0.0 && std::isfinite(alpha4))) {
    err << "mcl.alpha4 must be >= 0, got " << alpha4;
  } else if (!(alpha_fast > 0.0 && alpha_fast <= 1.0)) {
    err << "mcl.alpha_fast must be in (0, 1], got " << alpha_fast;
  } else if (!(alpha_slow > 0.0 && alpha_slow < alpha_fast)) {
    err << "mcl.alpha_slow must be in (0, mcl.alpha_fast = " << alpha_fast << "), got "
        << alpha_slow;
  } else if (!(max_random_fraction > 0.0 && max_random_fraction <= 1.0)) {
    err << "mcl.max_random_fraction must be in (0, 1], got " << max_random_fraction;
  } else if (!(resample_ess_fraction > 0.0 && resample_ess_fraction <= 1.0)) {
    err << "mcl.resample_ess_fraction must be in (0, 1], got " << resample_ess_fraction;
  } else if (!(roughening_xy_m >= 0.0 && std::isfinite(roughening_xy_m))) {
    err << "mcl.roughening_xy_m must be >= 0, got " << roughening_xy_m;
  } else if (!(roughening_heading_deg >= 0.0 && std::isfinite(roughening_heading_deg))) {
    err << "mcl.roughening_heading_deg must be >= 0, got " << roughening_heading_deg;
  } else if (!(parallax_confidence_above_spread_m >= 0.0 &&
               std::isfinite(parallax_confidence_above_spread_m))) {
    err << "mcl.parallax_confidence_above_spread_m must be >= 0, got "
        << parallax_confidence_above_spread_m;
  } else if (!(regularization >= 0.0 && std::isfinite(regularization))) {
    err << "mcl.regularization must be >= 0, got " << regularization;
  } else if (!(heading_outlier_weight >= 0.0 && heading_outlier_weight < 1.0)) {
    err << "mcl.heading_outlier_weight must be in [0, 1), got " << heading_outlier_weight;
  } else if (!(recovery_heading_from_measurement >= 0.0 &&
               recovery_heading_from_measurement <= 1.0)) {
    err << "mcl.recovery_heading_from_measurement must be in [0, 1], got "
        << recovery_heading_from_measurement;
  } else if (!(parallax_temperature > 0.0 && std::isfinite(parallax_temperature))) {
    err << "mcl.parallax_temperature must be > 0, got " << parallax_temperature;
  } else if (!(parallax_clip > 0.0 && std::isfinite(parallax_clip))) {
    err << "mcl.parallax_clip must be > 0, got " << parallax_clip;
  } else if (std::string e = bearing.Validate(); !e.empty()) {
    err << "mcl." << e;
  }
  return err.str();
}

std::string MapBounds::Validate() const {
  std::ostringstream err;
  if (!(min.allFinite() && max.allFinite() && (max - min).allFinite() && min.x() < max.x() &&
        min.y() < max.y())) {
    err << "bounds must have min < max in x and y, got min (" << min.x() << ", " << min.y()
        << ") max (" << max.x() << ", " << max.y() << ")";
  }
  return err.str();
}

Eigen::Vector3d OdometryDelta(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  const double c = std::cos(from.z()), s = std::sin(from.z());
  const double dx = to.x() - from.x(), dy = to.y() - from.y();
  return {c * dx + s * dy, -s * dx + c * dy, WrapRad(to.z() - from.z())};
}

MonteCarloLocalizer::MonteCarloLocalizer(const MclOptions& options)
    : options_(options), rng_(options.seed) {
  if (const std::string e = options_.Validate(); !e.empty()) {
    throw std::invalid_argument("MonteCarloLocalizer: " + e);
  }
  const size_t n = options_.num_particles;
  for (auto* v : {&x_, &y_, &theta_, &w_, &loglik_, &nx_, &ny_, &ntheta_, &cos_theta_, &sin_theta_,
                  &rx_, &ry_, &rtheta_, &rratio_, &rll_}) {
    v->resize(n);
  }
  trig_theta_.assign(n, std::numeric_limits<double>::quiet_NaN());  // no heading's
  order_.resize(n);
}

void MonteCarloLocalizer::Initialize(const MapBounds& bounds) {
  if (const std::string e = bounds.Validate(); !e.empty()) {
    throw std::invalid_argument("MonteCarloLocalizer::Initialize: " + e);
  }
  bounds_ = bounds;
  const int n = options_.num_particles;
  for (int i = 0; i < n; ++i) {
    x_[i] = rng_.Uniform(bounds_.min.x(), bounds_.max.x());
    y_[i] = rng_.Uniform(bounds_.min.y(), bounds_.max.y());
    theta_[i] = rng_.Uniform(-kPi, kPi);
    w_[i] = 1.0 / n;
  }
  initialized_ = true;
  global_pending_ = true;
  num_averaged_ = 0;
}

void MonteCarloLocalizer::InitializeAround(const Eigen::Vector3d& pose,
                                           const Eigen::Vector3d& stddev, const MapBounds& bounds) {
  if (const std::string e = bounds.Validate(); !e.empty()) {
    throw std::invalid_argument("MonteCarloLocalizer::InitializeAround: " + e);
  }
  if (!(pose.allFinite() && stddev.allFinite() && (stddev.array() >= 0.0).all())) {
    throw std::invalid_argument(
        "MonteCarloLocalizer::InitializeAround: pose and stddev must be finite, stddev >= 0");
  }
  bounds_ = bounds;
  const int n = options_.num_particles;
  for (int i = 0; i < n; ++i) {
    x_[i] = pose.x() + stddev.x() * rng_.Normal();
    y_[i] = pose.y() + stddev.y() * rng_.Normal();
    theta_[i] = WrapRad(pose.z() + stddev.z() * rng_.Normal());
    w_[i] = 1.0 / n;
  }
  initialized_ = true;
  global_pending_ = false;
  num_averaged_ = 0;
}

void MonteCarloLocalizer::Predict(const Eigen::Vector3d& delta) {
  if (!initialized_) return;
  const double trans = std::hypot(delta.x(), delta.y());
  if (trans == 0.0 && delta.z() == 0.0) return;
  const double rot1 = trans < 1e-6 ? 0.0 : std::atan2(delta.y(), delta.x());
  const double rot2 = WrapRad(delta.z() - rot1);
  const double r1 = TurnForNoise(rot1), r2 = TurnForNoise(rot2);
  const double a1 = options_.alpha1, a2 = options_.alpha2, a3 = options_.alpha3,
               a4 = options_.alpha4;
  double var_rot1, var_trans, var_rot2;
  if (options_.motion_noise == MotionNoiseModel::kLinear) {
    var_rot1 = a1 * r1 + a2 * trans;
    var_trans = a3 * trans + a4 * (r1 + r2);
    var_rot2 = a1 * r2 + a2 * trans;
  } else {
    var_rot1 = a1 * r1 * r1 + a2 * trans * trans;
    var_trans = a3 * trans * trans + a4 * (r1 * r1 + r2 * r2);
    var_rot2 = a1 * r2 * r2 + a2 * trans * trans;
  }
  const double s_rot1 = std::sqrt(var_rot1), s_trans = std::sqrt(var_trans),
               s_rot2 = std::sqrt(var_rot2);
  const int n = options_.num_particles;
  for (int i = 0; i < n; ++i) {
    const double h1 = rot1 - s_rot1 * rng_.Normal();
    const double t = trans - s_trans * rng_.Normal();
    const double h2 = rot2 - s_rot2 * rng_.Normal();
    const double dir = theta_[i] + h1;
    x_[i] = std::clamp(x_[i] + t * std::cos(dir), bounds_.min.x(), bounds_.max.x());
    y_[i] = std::clamp(y_[i] + t * std::sin(dir), bounds_.min.y(), bounds_.max.y());
    theta_[i] = FastWrap(dir + h2);
  }
}

inline void MonteCarloLocalizer::Lookup(const Prepared& m, double x, double y, double* log_conf,
                                        double* var_a) const {
  const double dx = x - m.sx, dy = y - m.sy;
  const double d = std::sqrt(dx * dx + dy * dy);
  const double raw = (d - m.d_min) * m.inv_step;
  // NaN (a distance that overflowed) goes to the first entry: it must never become an index.
  const double u = raw > 0.0 ? std::min(raw, kTableSize - 1.000001) : 0.0;
  const int k = static_cast<int>(u);
  const double f = u - k;
  const double* llc = &tables_[m.table];
  const double* s2a = llc + kTableSize;
  *log_conf = llc[k] + f * (llc[k + 1] - llc[k]);
  *var_a = s2a[k] + f * (s2a[k + 1] - s2a[k]);
}

inline double MonteCarloLocalizer::HeadingDensity(const Prepared& m, double var_a,
                                                  double theta) const {
  double p = 0.0;
  for (int j = m.mode_begin; j < m.mode_end; ++j) {
    const Mode& mode = modes_[j];
    const double e = FastWrap(theta - mode.mean_rad);
    const double var = mode.var_rad2 + var_a;
    p += mode.weight * std::exp(-0.5 * e * e / var) / std::sqrt(var);
  }
  return kInvSqrtTwoPi * p;
}

// The particle's measurement through one spot's parallax rows. Per observed sector k the ray
// from the camera (displacement d from the spot) along u = (cos alpha, sin alpha), alpha = theta
// + c_k, meets the spot's depth r(psi) at t with |d + t u| = r: t = -b + sqrt(r^2 - c^2), b = u.d
// and c = u x d, so that the scene point's azimuth from the spot is psi = alpha + atan2(c, b + t)
// (exactly: the point's components along u and across it are b + t and c). Two fixed-point
// steps from psi = alpha, as the reference formulation: t floored at 0.05 m, t = r where the
// ray misses the circle. `tv` is theta in sector units in [-40, 40).
inline double MonteCarloLocalizer::ParallaxLogLikelihood(const Prepared& m, double x, double y,
                                                         double ct, double st, double tv) const {
  // The camera's position relative to the spot, and in the body frame.
  const double dx = x + ct * m.cam_x - st * m.cam_y - m.sx;
  const double dy = y + st * m.cam_x + ct * m.cam_y - m.sy;
  const double bx = ct * dx + st * dy;
  const double by = ct * dy - st * dx;
  const double* depth = &depth_tables_[m.depth_table];
  auto depth_at = [depth](double v) {
    const int k = static_cast<int>(v);
    const double f = v - k;
    return depth[k] + f * (depth[k + 1] - depth[k]);
  };
  double sum = 0.0;
  for (int k = m.row_begin; k < m.row_end; ++k) {
    const double ca = cos_az_[k], sa = sin_az_[k];
    const double b = ca * bx + sa * by;
    const double c = ca * by - sa * bx;
    const double c2 = c * c;
    const double v0 = WrapSectors(tv + row_offset_[k]);
    double v = v0;
    double r = 0.0, t = 0.0;  // the scene point's distance from the spot and from the particle
    for (int it = 0; it < 2; ++it) {
      r = depth_at(v);
      const double disc = r * r - c2;
      t = disc > 0.0 ? std::max(std::sqrt(disc) - b, 0.05) : r;
      v = WrapSectors(v0 + FastAtan2(c, b + t) * kSectorsPerRad);
    }
    const int i = std::min(static_cast<int>(v), kNumSectors - 1);
    const double f = v - i;
    if (!m.scaled) {
      const float* row = &rows_[static_cast<size_t>(k) * (kNumSectors + 1)];
      sum += row[i] + f * (row[i + 1] - row[i]);
      continue;
    }
    // The scale r / t of the last fixed-point step, in half-octaves from kParallaxScales[0].
    const double q = std::clamp(2.0 * std::log2(r / t) + 2.0, 0.0, kNumScales - 1.000001);
    const int qi = static_cast<int>(q);
    const double qf = q - qi;
    const float* lo = &scaled_rows_[(static_cast<size_t>(k) * kNumScales + qi) * (kNumSectors + 1)];
    const float* hi = lo + (kNumSectors + 1);
    const double vlo = lo[i] + f * (lo[i + 1] - lo[i]);
    const double vhi = hi[i] + f * (hi[i + 1] - hi[i]);
    sum += vlo + qf * (vhi - vlo);
  }
  return sum;
}

namespace {

// Four floats or ints in one register (GCC / Clang vector types: SSE on x86, NEON on ARM, scalar
// code elsewhere).
using F4 = float __attribute__((vector_size(16)));
using I4 = int32_t __attribute__((vector_size(16)));
using D2 = double __attribute__((vector_size(16)));

inline F4 Splat(float v) { return F4{v, v, v, v}; }
inline F4 Load4(const float* p) {
  F4 v;
  std::memcpy(&v, p, sizeof(F4));
  return v;
}
inline F4 Sqrt4(F4 v) {
#if defined(__SSE__)
  return __builtin_ia32_sqrtps(v);  // one instruction (GCC and Clang)
#else
  return F4{std::sqrt(v[0]), std::sqrt(v[1]), std::sqrt(v[2]), std::sqrt(v[3])};
#endif
}
inline F4 Abs4(F4 v) { return reinterpret_cast<F4>(reinterpret_cast<I4>(v) & 0x7fffffff); }
// a < b ? a : b and a > b ? a : b lane by lane, NaNs and signed zeros included (b where the
// comparison is false): what SSE's minps and maxps compute.
inline F4 Min4(F4 a, F4 b) {
#if defined(__SSE__)
  return __builtin_ia32_minps(a, b);
#else
  return a < b ? a : b;
#endif
}
inline F4 Max4(F4 a, F4 b) {
#if defined(__SSE__)
  return __builtin_ia32_maxps(a, b);
#else
  return a > b ? a : b;
#endif
}

// FastAtan2, lane by lane.
inline F4 FastAtan2x4(F4 y, F4 x) {
  const F4 ax = Abs4(x), ay = Abs4(y);
  const F4 a = Min4(ax, ay) / Max4(Max4(ax, ay), Splat(1e-30f));
  const F4 s = a * a;
  F4 r = ((-0.0464964749f * s + 0.15931422f) * s - 0.327622764f) * s * a + a;
  const F4 zero = Splat(0.0f);
  r = ay > ax ? Splat(static_cast<float>(0.5 * kPi)) - r : r;
  r = x < zero ? Splat(static_cast<float>(kPi)) - r : r;
  // -r where y < 0: the sign bit flipped.
  const I4 sign = (y < zero) & static_cast<int32_t>(0x80000000u);
  return reinterpret_cast<F4>(reinterpret_cast<I4>(r) ^ sign);
}

// [-80, 160) into [0, 80).
inline F4 WrapSectors4(F4 v) {
  const F4 zero = Splat(0.0f);
  const F4 n = Splat(static_cast<float>(kNumSectors));
  v += reinterpret_cast<F4>(reinterpret_cast<I4>(v < zero) & reinterpret_cast<I4>(n));
  return v - reinterpret_cast<F4>(reinterpret_cast<I4>(v >= n) & reinterpret_cast<I4>(n));
}

// Index and fraction of v in [0, kNumSectors). The index is masked to [0, 128) (a NaN's
// conversion reads 0): the tables have room to index 128.
inline void Split4(F4 v, I4* i, F4* f) {
  const I4 k = __builtin_convertvector(v, I4) & 127;
  *i = k;
  *f = v - __builtin_convertvector(k, F4);
}

// A table t of floats as pairs (t[j], t[j + 1] - t[j]) at pairs[2 j], pairs[2 j + 1]: the
// interpolation t[j] + f (t[j + 1] - t[j]) of four lanes reads one 8-byte pair per lane.
inline F4 Interpolate4(const float* pairs, I4 j, F4 f) {
  const char* base = reinterpret_cast<const char*>(pairs);
  double p[4];
  for (int l = 0; l < 4; ++l) {
    std::memcpy(&p[l], base + 8 * static_cast<size_t>(static_cast<uint32_t>(j[l])), 8);
  }
  const F4 lo = reinterpret_cast<F4>(D2{p[0], p[1]});
  const F4 hi = reinterpret_cast<F4>(D2{p[2], p[3]});
  const F4 value = __builtin_shufflevector(lo, hi, 0, 2, 4, 6);
  const F4 slope = __builtin_shufflevector(lo, hi, 1, 3, 5, 7);
  return value + f * slope;
}

// Pairs of `table` (Interpolate4) into `pairs`; the last one has slope 0.
void BuildPairs(const std::vector<float>& table, std::vector<float>* pairs) {
  const size_t n = table.size();
  pairs->resize(2 * n);
  float* out = pairs->data();
  for (size_t j = 0; j + 1 < n; ++j) {
    out[2 * j] = table[j];
    out[2 * j + 1] = table[j + 1] - table[j];
  }
  if (n > 0) out[2 * n - 2] = table[n - 1], out[2 * n - 1] = 0.0f;
}

// The scene point's position from the spot in sector units along four rays: b and c the
// camera's displacement from the spot along and across each ray, v0 the ray's direction in
// sector units; the two fixed-point steps of ParallaxLogLikelihood on the spot's depth pairs.
inline F4 SceneSectors4(F4 b, F4 c, F4 v0, const float* depth_pairs) {
  const F4 zero = Splat(0.0f);
  const F4 c2 = c * c;
  F4 v = v0;
  for (int it = 0; it < 2; ++it) {
    I4 i;
    F4 f;
    Split4(v, &i, &f);
    const F4 r = Interpolate4(depth_pairs, i, f);
    const F4 disc = r * r - c2;
    const F4 t = disc > zero ? Max4(Sqrt4(Max4(disc, zero)) - b, Splat(0.05f)) : r;
    v = WrapSectors4(v0 + FastAtan2x4(c, b + t) * static_cast<float>(kSectorsPerRad));
  }
  return v;
}

}  // namespace

// The same, for a measurement read at one scale, four sectors at a time in float.
inline double MonteCarloLocalizer::ParallaxLogLikelihood4(const Prepared& m, double x, double y,
                                                          double ct, double st, double tv) const {
  const double dx = x + ct * m.cam_x - st * m.cam_y - m.sx;
  const double dy = y + st * m.cam_x + ct * m.cam_y - m.sy;
  const F4 bx = Splat(static_cast<float>(ct * dx + st * dy));
  const F4 by = Splat(static_cast<float>(ct * dy - st * dx));
  const F4 tvv = Splat(static_cast<float>(tv));
  const float* depth_pairs = &lane_depth_pairs_[2 * static_cast<size_t>(m.lane_depth)];
  constexpr int kRow = kNumSectors + 1;
  const I4 lane_row{0, kRow, 2 * kRow, 3 * kRow};
  F4 sum = Splat(0.0f);
  for (int k = m.lane_begin; k < m.lane_end; k += 4) {
    const F4 ca = Load4(&lane_cos_[k]), sa = Load4(&lane_sin_[k]);
    const F4 b = ca * bx + sa * by;
    const F4 c = ca * by - sa * bx;
    const F4 v = SceneSectors4(b, c, WrapSectors4(tvv + Load4(&lane_offset_[k])), depth_pairs);
    I4 i;
    F4 f;
    Split4(v, &i, &f);
    sum += Interpolate4(&lane_row_pairs_[2 * static_cast<size_t>(k) * kRow], i + lane_row, f);
  }
  return static_cast<double>(sum[0]) + sum[1] + sum[2] + sum[3];
}

// ParallaxLogLikelihood4 for four particles at once, one lane each: the same arithmetic lane by
// lane, its four partial sums kept apart (row r of the measurement adds to partial r mod 4) so
// that each lane's result is ParallaxLogLikelihood4's to the bit, without its padding rows.
inline void MonteCarloLocalizer::ParallaxLogLikelihoodLanes(const Prepared& m, const float* bx4,
                                                            const float* by4, const float* tv4,
                                                            double* out) const {
  const F4 bx = Load4(bx4), by = Load4(by4), tvv = Load4(tv4);
  const float* depth_pairs = &lane_depth_pairs_[2 * static_cast<size_t>(m.lane_depth)];
  constexpr int kRow = kNumSectors + 1;
  const float* ray = &lane_rays_[12 * static_cast<size_t>(m.lane_begin)];  // cos, sin, offset
  const float* row = &lane_row_pairs_[2 * static_cast<size_t>(m.lane_begin) * kRow];
  auto term = [&]() {
    const F4 ca = Load4(ray), sa = Load4(ray + 4);
    const F4 b = ca * bx + sa * by;
    const F4 c = ca * by - sa * bx;
    const F4 v = SceneSectors4(b, c, WrapSectors4(tvv + Load4(ray + 8)), depth_pairs);
    I4 i;
    F4 f;
    Split4(v, &i, &f);
    const F4 value = Interpolate4(row, i, f);
    ray += 12;
    row += 2 * kRow;
    return value;
  };
  const int rows = m.row_end - m.row_begin;
  F4 s0 = Splat(0.0f), s1 = s0, s2 = s0, s3 = s0;
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    s0 += term();
    s1 += term();
    s2 += term();
    s3 += term();
  }
  if (r < rows) s0 += term();
  if (r + 1 < rows) s1 += term();
  if (r + 2 < rows) s2 += term();
  for (int l = 0; l < 4; ++l) out[l] = static_cast<double>(s0[l]) + s1[l] + s2[l] + s3[l];
}

inline double MonteCarloLocalizer::LogLikelihood(const Prepared& m, double x, double y,
                                                 double theta, double ct, double st,
                                                 double tv) const {
  double log_conf, var_a;
  if (m.depths != nullptr) {
    double ll = m.scaled ? ParallaxLogLikelihood(m, x, y, ct, st, tv)
                         : ParallaxLogLikelihood4(m, x, y, ct, st, tv);
    if (use_confidence_) {
      Lookup(m, x, y, &log_conf, &var_a);
      ll += log_conf;
    }
    return ll;
  }
  Lookup(m, x, y, &log_conf, &var_a);
  const double eps = options_.heading_outlier_weight;
  const double p_heading = (1.0 - eps) * HeadingDensity(m, var_a, theta) + eps / kTwoPi;
  return log_conf + std::log(p_heading);
}

double MonteCarloLocalizer::TotalLogLikelihood(double x, double y, double theta) const {
  const double ct = std::cos(theta), st = std::sin(theta);
  double tv = theta * kSectorsPerRad;
  if (!(tv >= -0.5 * kNumSectors && tv < 0.5 * kNumSectors)) {
    tv -= kNumSectors * std::floor(tv / kNumSectors + 0.5);
    if (!(tv >= -0.5 * kNumSectors && tv < 0.5 * kNumSectors)) tv = 0.0;  // rounding, NaN
  }
  double ll = 0.0;
  for (const Prepared& m : prepared_) ll += LogLikelihood(m, x, y, theta, ct, st, tv);
  return ll;
}

// TotalLogLikelihood of `count` poses, four at a time (ParallaxLogLikelihoodLanes): the same
// value for each to the bit. With cos_out and sin_out, the poses' cos and sin of the heading.
void MonteCarloLocalizer::LogLikelihoods(const double* x, const double* y, const double* theta,
                                         int count, double* out, double* cos_out,
                                         double* sin_out) const {
  for (int i0 = 0; i0 < count; i0 += 4) {
    // Lanes past the end repeat the last pose.
    double lx[4], ly[4], lt[4], ct[4], st[4], tv[4], ll[4], par[4];
    float bx[4], by[4], tvf[4];
    for (int l = 0; l < 4; ++l) {
      const int i = std::min(i0 + l, count - 1);
      lx[l] = x[i];
      ly[l] = y[i];
      lt[l] = theta[i];
      ct[l] = std::cos(lt[l]);
      st[l] = std::sin(lt[l]);
      double v = lt[l] * kSectorsPerRad;
      if (!(v >= -0.5 * kNumSectors && v < 0.5 * kNumSectors)) {
        v -= kNumSectors * std::floor(v / kNumSectors + 0.5);
        if (!(v >= -0.5 * kNumSectors && v < 0.5 * kNumSectors)) v = 0.0;  // rounding, NaN
      }
      tv[l] = v;
      tvf[l] = static_cast<float>(v);
      ll[l] = 0.0;
    }
    for (const Prepared& m : prepared_) {
      if (m.depths == nullptr || m.scaled) {
        for (int l = 0; l < 4; ++l) {
          ll[l] += LogLikelihood(m, lx[l], ly[l], lt[l], ct[l], st[l], tv[l]);
        }
        continue;
      }
      for (int l = 0; l < 4; ++l) {
        const double dx = lx[l] + ct[l] * m.cam_x - st[l] * m.cam_y - m.sx;
        const double dy = ly[l] + st[l] * m.cam_x + ct[l] * m.cam_y - m.sy;
        bx[l] = static_cast<float>(ct[l] * dx + st[l] * dy);
        by[l] = static_cast<float>(ct[l] * dy - st[l] * dx);
      }
      ParallaxLogLikelihoodLanes(m, bx, by, tvf, par);
      for (int l = 0; l < 4; ++l) {
        double v = par[l];
        if (use_confidence_) {
          double log_conf, var_a;
          Lookup(m, lx[l], ly[l], &log_conf, &var_a);
          v += log_conf;
        }
        ll[l] += v;
      }
    }
    const int lanes = std::min(4, count - i0);
    for (int l = 0; l < lanes; ++l) {
      out[i0 + l] = ll[l];
      if (cos_out != nullptr) cos_out[i0 + l] = ct[l], sin_out[i0 + l] = st[l];
    }
  }
}

void MonteCarloLocalizer::FillTables(Prepared* p) {
  const AppearanceModel& model = *p->appearance;
  const double step = (model.eval_max_distance_m() - p->d_min) / (kTableSize - 1);
  p->table = static_cast<int>(tables_.size());
  tables_.resize(tables_.size() + 2 * kTableSize);
  double* llc = &tables_[p->table];
  for (int k = 0; k < kTableSize; ++k) {
    const double d = p->d_min + k * step;
    llc[k] = model.LogLikelihood(p->confidence, d);
    const double s = model.BearingSigmaDeg(d) * kDegToRad;
    llc[kTableSize + k] = s * s;
  }
}

// Step 1 of Update: each usable measurement's modes in the map frame, its tables over distance
// and its parallax rows, into prepared_ and the scratch arrays. Returns whether any was usable.
bool MonteCarloLocalizer::Prepare(std::span<const MclMeasurement> measurements) {
  prepared_.clear();
  modes_.clear();
  tables_.clear();
  rows_.clear();
  scaled_rows_.clear();
  cos_az_.clear();
  sin_az_.clear();
  row_offset_.clear();
  depth_tables_.clear();
  lane_cos_.clear();
  lane_sin_.clear();
  lane_offset_.clear();
  lane_rows_.clear();
  lane_depths_.clear();
  lane_rays_.clear();
  best_measurement_ = -1;
  // A measurement's bearing modes in the map frame into modes_.
  auto add_modes = [this](const MclMeasurement& z, Prepared* p) {
    BearingModes(z.offset_log_likelihood, z.snr, options_.bearing, &bearing_modes_);
    p->mode_begin = static_cast<int>(modes_.size());
    for (const BearingMode& b : bearing_modes_) {
      modes_.push_back({z.spot_frame_rad + z.odom_heading_rad + b.rotation_rad,
                        b.sigma_rad * b.sigma_rad, b.weight});
    }
    p->mode_end = static_cast<int>(modes_.size());
  };
  for (size_t source = 0; source < measurements.size(); ++source) {
    const MclMeasurement& z = measurements[source];
    if (!HasBearingModes(z.offset_log_likelihood) || !std::isfinite(z.confidence) ||
        !z.spot_position.allFinite() || !std::isfinite(z.odom_heading_rad)) {
      continue;
    }
    const AppearanceModel& model = z.appearance ? *z.appearance : default_appearance_;
    Prepared p;
    p.sx = z.spot_position.x();
    p.sy = z.spot_position.y();
    p.d_min = model.eval_min_distance_m();
    const double step = (model.eval_max_distance_m() - p.d_min) / (kTableSize - 1);
    p.inv_step = 1.0 / step;
    p.appearance = &model;
    p.confidence = z.confidence;
    p.source = static_cast<int>(source);
    const bool parallax =
        z.sector_correlation != nullptr && z.depths != nullptr &&
        z.sector_correlation->cols() == kNumSectors &&
        z.sector_correlation->rows() == static_cast<Eigen::Index>(z.observed_sectors.size());
    // A parallax term reads neither the modes nor (without the confidence term) the tables;
    // the recovery reads the most confident measurement's, added below.
    if (!parallax) add_modes(z, &p);
    if (!parallax || use_confidence_) FillTables(&p);
    if (parallax) {
      p.depths = z.depths;
      p.frame_rad = WrapRad(z.spot_frame_rad);
      // The depths, wrapped: kNumSectors + 1 values.
      p.depth_table = static_cast<int>(depth_tables_.size());
      depth_tables_.insert(depth_tables_.end(), z.depths->depth_m.begin(), z.depths->depth_m.end());
      depth_tables_.push_back(z.depths->depth_m[0]);
      if (z.camera_in_body.allFinite()) {
        p.cam_x = z.camera_in_body.x();
        p.cam_y = z.camera_in_body.y();
      }
      p.row_begin = static_cast<int>(cos_az_.size());
      const float scale = static_cast<float>(1.0 / options_.parallax_temperature);
      const float clip = static_cast<float>(-options_.parallax_clip);
      p.scaled = z.scaled_correlation.size() == kParallaxScales.size();
      for (const Eigen::MatrixXf& c : z.scaled_correlation) {
        p.scaled = p.scaled && c.rows() == z.sector_correlation->rows() && c.cols() == kNumSectors;
      }
      // Row i of `corr` as log Corr relative to `best`, clipped, scaled, unseen sectors neutral,
      // wrapped (kNumSectors + 1 values at dst).
      // Row i of `corr` as log Corr relative to `best`, clipped, scaled, unseen sectors neutral,
      // wrapped (kNumSectors + 1 values at dst).
      std::array<float, kNumSectors> log_corr;
      auto log_row = [&](const Eigen::MatrixXf& corr, Eigen::Index i) {
        for (int b = 0; b < kNumSectors; ++b) {
          log_corr[b] = kNumPairs * std::log(std::max(corr(i, b), 1e-30f));
        }
      };
      int num_seen = 0;
      for (int b = 0; b < kNumSectors; ++b) num_seen += z.depths->seen[b] ? 1 : 0;
      const bool all_seen = num_seen == kNumSectors;
      auto fill_row = [&](float best, float* dst) {
        // std::max(log_corr - best, clip) * scale, four at a time (maxps(clip, v) is clip > v ?
        // clip : v, as std::max for NaNs too).
        static_assert(kNumSectors % 4 == 0);
        for (int b = 0; b < kNumSectors; b += 4) {
          const F4 v = Max4(Splat(clip), Load4(&log_corr[b]) - best) * scale;
          std::memcpy(&dst[b], &v, sizeof(F4));
        }
        if (all_seen) {  // nothing to fill in
          dst[kNumSectors] = dst[0];
          return;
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
      };
      for (Eigen::Index i = 0; i < z.sector_correlation->rows(); ++i) {
        // Relative to the row's best seen sector at the frame's own scale.
        log_row(*z.sector_correlation, i);
        float best = -std::numeric_limits<float>::infinity();
        if (all_seen) {
          // Four running maxima (maxps(v, m) is v > m ? v : m, std::max(m, v) for NaNs too: a
          // NaN never becomes the maximum), then the largest of them: the same value, as the
          // row holds no negative zero (kNumPairs log c is +0 at c = 1).
          F4 m = Splat(best);
          for (int b = 0; b < kNumSectors; b += 4) m = Max4(Load4(&log_corr[b]), m);
          for (int l = 0; l < 4; ++l) best = std::max(best, m[l]);
        } else {
          for (int b = 0; b < kNumSectors; ++b) {
            if (z.depths->seen[b]) best = std::max(best, log_corr[b]);
          }
        }
        if (!std::isfinite(best)) best = 0.0f;
        const size_t base = rows_.size();
        rows_.resize(base + kNumSectors + 1);
        fill_row(best, &rows_[base]);
        if (p.scaled) {
          // This row's index is cos_az_.size(), pushed below.
          const size_t sbase = cos_az_.size() * kNumScales * (kNumSectors + 1);
          scaled_rows_.resize(sbase + kNumScales * (kNumSectors + 1));
          for (int q = 0; q < kNumScales; ++q) {
            log_row(z.scaled_correlation[q], i);
            fill_row(best, &scaled_rows_[sbase + q * (kNumSectors + 1)]);
          }
        }
        // The sector's centre relative to the body, and its start in sector units relative to
        // the spot's frame (added to the particle's heading).
        const double c =
            (z.observed_sectors[i] + 0.5) * (kTwoPi / kNumSectors) - z.odom_heading_rad;
        cos_az_.push_back(std::cos(c));
        sin_az_.push_back(std::sin(c));
        double off = (c - p.frame_rad) * kSectorsPerRad - 0.5;
        off -= kNumSectors * std::floor(off / kNumSectors);
        if (!(off >= 0.0 && off < kNumSectors)) off = 0.0;  // rounding at the top
        row_offset_.push_back(off);
      }
      p.row_end = static_cast<int>(cos_az_.size());
      if (!p.scaled) {
        // The same rows in float, four at a time (padded with rows of zeros, which add 0).
        p.lane_begin = static_cast<int>(lane_cos_.size());
        for (int k = p.row_begin; k < p.row_end; ++k) {
          lane_cos_.push_back(static_cast<float>(cos_az_[k]));
          lane_sin_.push_back(static_cast<float>(sin_az_[k]));
          lane_offset_.push_back(static_cast<float>(row_offset_[k]));
          for (const float v : {lane_cos_.back(), lane_sin_.back(), lane_offset_.back()}) {
            lane_rays_.insert(lane_rays_.end(), 4, v);
          }
        }
        if (!lane_rows_.empty()) lane_rows_.resize(lane_rows_.size() - kLanePadding);
        lane_rows_.insert(lane_rows_.end(), rows_.begin() + p.row_begin * (kNumSectors + 1),
                          rows_.begin() + p.row_end * (kNumSectors + 1));
        while (lane_cos_.size() % 4 != 0) {
          lane_cos_.push_back(1.0f);
          lane_sin_.push_back(0.0f);
          lane_offset_.push_back(0.0f);
          lane_rays_.resize(lane_rays_.size() + 12, 0.0f);
          lane_rows_.resize(lane_rows_.size() + kNumSectors + 1, 0.0f);
        }
        lane_rows_.resize(lane_rows_.size() + kLanePadding, 0.0f);  // room to index 128
        p.lane_end = static_cast<int>(lane_cos_.size());
        p.lane_depth = static_cast<int>(lane_depths_.size());
        for (int k = 0; k <= kNumSectors; ++k) {
          lane_depths_.push_back(static_cast<float>(depth_tables_[p.depth_table + k]));
        }
        lane_depths_.resize(lane_depths_.size() + kLanePadding, 0.0f);
      }
    }
    if (best_measurement_ < 0 || z.confidence > prepared_[best_measurement_].confidence) {
      best_measurement_ = static_cast<int>(prepared_.size());
    }
    prepared_.push_back(p);
  }
  if (best_measurement_ >= 0) {
    Prepared& best = prepared_[best_measurement_];
    if (best.mode_begin < 0) add_modes(measurements[best.source], &best);
    if (best.table < 0) FillTables(&best);
  }
  BuildPairs(lane_rows_, &lane_row_pairs_);
  BuildPairs(lane_depths_, &lane_depth_pairs_);
  return !prepared_.empty();
}

void MonteCarloLocalizer::ScorePoses(std::span<const MclMeasurement> measurements,
                                     std::span<const Eigen::Vector3d> poses,
                                     std::span<double> log_likelihood) {
  if (log_likelihood.size() != poses.size()) {
    throw std::invalid_argument("MonteCarloLocalizer::ScorePoses: one log-likelihood per pose");
  }
  use_confidence_ = options_.parallax_keep_confidence;
  if (!Prepare(measurements)) return;
  const size_t count = poses.size();
  std::vector<double> xyt(4 * count);  // x, y, heading, log-likelihood
  for (size_t k = 0; k < count; ++k) {
    xyt[k] = poses[k].x();
    xyt[count + k] = poses[k].y();
    xyt[2 * count + k] = poses[k].z();
  }
  LogLikelihoods(&xyt[0], &xyt[count], &xyt[2 * count], static_cast<int>(count), &xyt[3 * count]);
  for (size_t k = 0; k < count; ++k) log_likelihood[k] += xyt[3 * count + k];
}

bool MonteCarloLocalizer::Update(std::span<const MclMeasurement> measurements) {
  last_injected_ = 0;
  last_resampled_ = false;
  if (!initialized_) return false;
  use_confidence_ = options_.parallax_keep_confidence;
  if (!use_confidence_ && options_.parallax_confidence_above_spread_m > 0.0 && !global_pending_) {
    const Eigen::Matrix3d c = Estimate().covariance;
    use_confidence_ =
        std::sqrt(0.5 * (c(0, 0) + c(1, 1))) > options_.parallax_confidence_above_spread_m;
  }
  // 1. Prepare each usable measurement: modes in the map frame, tables over distance.
  if (!Prepare(measurements)) return false;
  const int n = options_.num_particles;
  const int num_spots = static_cast<int>(prepared_.size());
  if (global_pending_) {
    // The first frame after a uniform start: draw the particles as recovery particles, with
    // prior weights that undo the heading proposal.
    for (int i = 0; i < n; ++i) w_[i] = DrawRandomParticle(&x_[i], &y_[i], &theta_[i]);
    Normalize();
    global_pending_ = false;
  }

  // 2. Likelihoods, the prior-weighted average and the posterior weights.
  LogLikelihoods(x_.data(), y_.data(), theta_.data(), n, loglik_.data(), cos_theta_.data(),
                 sin_theta_.data());
  trig_theta_ = theta_;  // cos_theta_ and sin_theta_ are these headings'
  double max_ll = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    if (w_[i] > 0.0) max_ll = std::max(max_ll, loglik_[i]);
  }
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    w_[i] *= std::exp(loglik_[i] - max_ll);
    sum += w_[i];
  }
  // sum > 0: the particle attaining max_ll had weight > 0 and contributes exp(0) times it.
  const double log_avg = max_ll + std::log(sum);
  for (int i = 0; i < n; ++i) w_[i] /= sum;

  // 3. Augmented recovery.
  const double w_avg = std::exp(log_avg / num_spots);
  // Running means until there are 1 / alpha values to average.
  ++num_averaged_;
  const double inv = 1.0 / num_averaged_;
  w_slow_ += std::max(options_.alpha_slow, inv) * (w_avg - w_slow_);
  w_fast_ += std::max(options_.alpha_fast, inv) * (w_avg - w_fast_);
  const double p_random =
      w_slow_ > 0.0 ? std::clamp(1.0 - w_fast_ / w_slow_, 0.0, options_.max_random_fraction) : 0.0;
  const int num_random = std::min(n, static_cast<int>(p_random * n + rng_.Uniform()));

  // 4. Resample or replace.
  if (EffectiveSampleSize() < options_.resample_ess_fraction * n) {
    Resample(num_random, log_avg);
  } else if (num_random > 0) {
    ReplaceLightest(num_random, log_avg);
  }
  last_injected_ = num_random;
  return true;
}

double MonteCarloLocalizer::DrawRandomParticle(double* x, double* y, double* theta) {
  *x = rng_.Uniform(bounds_.min.x(), bounds_.max.x());
  *y = rng_.Uniform(bounds_.min.y(), bounds_.max.y());
  const double r = options_.recovery_heading_from_measurement;
  if (best_measurement_ < 0 || r == 0.0) {
    *theta = rng_.Uniform(-kPi, kPi);
    return 1.0;
  }
  const Prepared& m = prepared_[best_measurement_];
  double log_conf, var_a;
  Lookup(m, *x, *y, &log_conf, &var_a);
  if (rng_.Uniform() < r) {
    // A mode by weight, then a heading with the mode's width at this distance from the spot.
    double u = rng_.Uniform();
    int j = m.mode_begin;
    while (j + 1 < m.mode_end && u > modes_[j].weight) {
      u -= modes_[j].weight;
      ++j;
    }
    *theta = FastWrap(modes_[j].mean_rad + std::sqrt(modes_[j].var_rad2 + var_a) * rng_.Normal());
  } else {
    *theta = rng_.Uniform(-kPi, kPi);
  }
  // Uniform heading density over the proposal's.
  const double q = r * HeadingDensity(m, var_a, *theta) + (1.0 - r) / kTwoPi;
  return 1.0 / (kTwoPi * q);
}

void MonteCarloLocalizer::RandomParticleWeights(int count, double log_avg) {
  LogLikelihoods(rx_.data(), ry_.data(), rtheta_.data(), count, rll_.data());
  for (int r = 0; r < count; ++r) {
    const double rel = std::min(rll_[r] - log_avg, 700.0);
    rll_[r] = rratio_[r] * std::exp(rel) / options_.num_particles;
  }
}

void MonteCarloLocalizer::Resample(int num_random, double log_avg) {
  const int n = options_.num_particles;
  const int draws = n - num_random;
  // Regularisation (a regularised particle filter): each copy is moved by a Gaussian kernel
  // whose covariance is h^2 times the weighted covariance of the set before resampling, plus
  // the fixed roughening.
  Eigen::Matrix3d jitter = Eigen::Matrix3d::Zero();
  if (options_.regularization > 0.0) {
    const double h =
        options_.regularization * 0.9686 * std::pow(static_cast<double>(n), -1.0 / 7.0);
    jitter = h * h * Estimate().covariance;
  }
  const double xy = options_.roughening_xy_m;
  const double th = options_.roughening_heading_deg * kDegToRad;
  jitter.diagonal() += Eigen::Vector3d(xy * xy, xy * xy, th * th);
  jitter.diagonal().array() += 1e-18;
  const Eigen::Matrix3d chol = jitter.llt().matrixL();
  // Low-variance resampling of `draws` particles.
  if (draws > 0) {
    const double step = 1.0 / draws;
    double u = rng_.Uniform() * step;
    double c = w_[0];
    int i = 0;
    for (int m = 0; m < draws; ++m) {
      while (u > c && i + 1 < n) c += w_[++i];
      const Eigen::Vector3d e = chol * Eigen::Vector3d(rng_.Normal(), rng_.Normal(), rng_.Normal());
      nx_[m] = std::clamp(x_[i] + e.x(), bounds_.min.x(), bounds_.max.x());
      ny_[m] = std::clamp(y_[i] + e.y(), bounds_.min.y(), bounds_.max.y());
      ntheta_[m] = FastWrap(theta_[i] + e.z());
      u += step;
    }
  }
  for (int m = 0; m < draws; ++m) w_[m] = 1.0 / n;
  for (int m = draws; m < n; ++m) {
    const int r = m - draws;
    rratio_[r] = DrawRandomParticle(&nx_[m], &ny_[m], &ntheta_[m]);
    rx_[r] = nx_[m];
    ry_[r] = ny_[m];
    rtheta_[r] = ntheta_[m];
  }
  RandomParticleWeights(n - draws, log_avg);
  for (int m = draws; m < n; ++m) w_[m] = rll_[m - draws];
  x_.swap(nx_);
  y_.swap(ny_);
  theta_.swap(ntheta_);
  Normalize();
  last_resampled_ = true;
}

void MonteCarloLocalizer::ReplaceLightest(int num_random, double log_avg) {
  const int n = options_.num_particles;
  for (int i = 0; i < n; ++i) order_[i] = i;
  std::nth_element(order_.begin(), order_.begin() + (num_random - 1), order_.end(),
                   [this](int a, int b) { return w_[a] < w_[b] || (w_[a] == w_[b] && a < b); });
  // Posterior weights are normalised: a resampled particle would have 1 / n.
  for (int r = 0; r < num_random; ++r) {
    const int i = order_[r];
    rratio_[r] = DrawRandomParticle(&x_[i], &y_[i], &theta_[i]);
    rx_[r] = x_[i];
    ry_[r] = y_[i];
    rtheta_[r] = theta_[i];
  }
  RandomParticleWeights(num_random, log_avg);
  for (int r = 0; r < num_random; ++r) w_[order_[r]] = rll_[r];
  Normalize();
}

void MonteCarloLocalizer::Normalize() {
  double sum = 0.0;
  for (double w : w_) sum += w;
  if (!(sum > 0.0) || !std::isfinite(sum)) {
    std::fill(w_.begin(), w_.end(), 1.0 / w_.size());
    return;
  }
  for (double& w : w_) w /= sum;
}

double MonteCarloLocalizer::EffectiveSampleSize() const {
  if (!initialized_) return 0.0;
  double s2 = 0.0;
  for (double w : w_) s2 += w * w;
  return s2 > 0.0 ? 1.0 / s2 : 0.0;
}

MclEstimate MonteCarloLocalizer::Estimate() const {
  MclEstimate e;
  if (!initialized_) return e;
  const int n = options_.num_particles;
  double mx = 0.0, my = 0.0, c = 0.0, s = 0.0;
  for (int i = 0; i < n; ++i) {
    mx += w_[i] * x_[i];
    my += w_[i] * y_[i];
    // The last Update's cos and sin while the heading is the one they were computed for.
    const double t = theta_[i];
    double ct, st;
    if (trig_theta_[i] == t) {
      ct = cos_theta_[i];
      st = sin_theta_[i];
    } else {
      ct = std::cos(t);
      st = std::sin(t);
    }
    c += w_[i] * ct;
    s += w_[i] * st;
  }
  const double mt = std::atan2(s, c);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d v(x_[i] - mx, y_[i] - my, WrapRad(theta_[i] - mt));
    cov += w_[i] * v * v.transpose();
  }
  e.valid = true;
  e.pose = Eigen::Vector3d(mx, my, WrapRad(mt));
  e.covariance = cov;
  e.effective_sample_size = EffectiveSampleSize();
  return e;
}

std::vector<MclParticle> MonteCarloLocalizer::Particles() const {
  std::vector<MclParticle> out;
  if (!initialized_) return out;
  out.resize(options_.num_particles);
  for (int i = 0; i < options_.num_particles; ++i) {
    out[i].pose = Eigen::Vector3d(x_[i], y_[i], theta_[i]);
    out[i].weight = w_[i];
  }
  return out;
}

}  // namespace panoloc::core
