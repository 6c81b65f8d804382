#include "core/illumination.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace panoloc::core {
namespace {

// The value at fraction `q` of a histogram of `total` > 0 counts, each 8-bit bin spread evenly
// over [v - 0.5, v + 0.5), so that the percentile moves smoothly with the light.
double Quantile(const std::array<int64_t, 256>& histogram, int64_t total, double q) {
  const double rank = q * static_cast<double>(total);
  double cumulative = 0.0;
  for (int v = 0; v < 256; ++v) {
    const double next = cumulative + static_cast<double>(histogram[v]);
    if (next >= rank && histogram[v] > 0) {
      const double within = (rank - cumulative) / static_cast<double>(histogram[v]);
      return std::max(0.5, v - 0.5 + within);
    }
    cumulative = next;
  }
  return 255.0;
}

}  // namespace

std::string IlluminationOptions::Validate() const {
  std::ostringstream err;
  if (running_frames < 1) {
    err << "illumination.running_frames must be >= 1, got " << running_frames;
  } else if (dark_limit < 0 || bright_limit > 255 || dark_limit + 2 > bright_limit) {
    err << "illumination.dark_limit and bright_limit must satisfy 0 <= dark_limit < bright_limit "
           "- 1 <= 254, got "
        << dark_limit << " and " << bright_limit;
  } else if (!(target_median > 0 && target_median < 255)) {
    err << "illumination.target_median must be in (0, 255), got " << target_median;
  } else if (!(target_log_spread > 0 && target_log_spread < 10)) {
    err << "illumination.target_log_spread must be in (0, 10), got " << target_log_spread;
  } else if (!(max_exponent >= 1 && max_exponent < 100)) {
    err << "illumination.max_exponent must be in [1, 100), got " << max_exponent;
  }
  return err.str();
}

std::optional<IlluminationOptions::Mode> ParseIlluminationMode(const std::string& name) {
  if (name == "off") return IlluminationOptions::Mode::kOff;
  if (name == "frame") return IlluminationOptions::Mode::kFrame;
  if (name == "running") return IlluminationOptions::Mode::kRunning;
  return std::nullopt;
}

std::string IlluminationModeName(IlluminationOptions::Mode mode) {
  switch (mode) {
    case IlluminationOptions::Mode::kOff:
      return "off";
    case IlluminationOptions::Mode::kFrame:
      return "frame";
    case IlluminationOptions::Mode::kRunning:
      return "running";
  }
  return "off";
}

IlluminationStats MeasureIllumination(const YCbCrImage& image, const IlluminationOptions& options) {
  if (!image.IsConsistent()) {
    throw std::invalid_argument("MeasureIllumination: the image's size does not match its data");
  }
  std::array<std::array<int64_t, 256>, 3> hist{};
  int64_t n = 0;
  const size_t pixels = static_cast<size_t>(image.width) * image.height;
  for (size_t i = 0; i < pixels; ++i) {
    const uint8_t* p = &image.data[i * 3];
    uint8_t rgb[3];
    YCbCrToRgb({p[0], p[1], p[2]}, &rgb[0], &rgb[1], &rgb[2]);
    bool usable = true;
    for (const uint8_t c : rgb)
      usable = usable && c > options.dark_limit && c < options.bright_limit;
    if (!usable) continue;
    for (int c = 0; c < 3; ++c) ++hist[c][rgb[c]];
    ++n;
  }
  IlluminationStats s;
  s.pixels = static_cast<int>(n);
  if (n == 0) return s;
  for (int c = 0; c < 3; ++c) s.log_median[c] = std::log(Quantile(hist[c], n, 0.5));
  s.log_spread = std::log(Quantile(hist[1], n, 0.75)) - std::log(Quantile(hist[1], n, 0.25));
  return s;
}

void ApplyIllumination(const IlluminationStats& stats, const IlluminationOptions& options,
                       YCbCrImage* image) {
  if (stats.pixels == 0 || !image->IsConsistent()) return;
  const double exponent = std::clamp(options.target_log_spread / std::max(stats.log_spread, 1e-6),
                                     1.0 / options.max_exponent, options.max_exponent);
  std::array<std::array<uint8_t, 256>, 3> lut{};
  for (int c = 0; c < 3; ++c) {
    for (int v = 0; v < 256; ++v) {
      const double x = std::max(v, 1);  // log(0) has no value: black stays black-ish
      const double out =
          options.target_median * std::exp(exponent * (std::log(x) - stats.log_median[c]));
      lut[c][v] = static_cast<uint8_t>(std::clamp(std::lround(out), 0L, 255L));
    }
  }
  const size_t pixels = static_cast<size_t>(image->width) * image->height;
  for (size_t i = 0; i < pixels; ++i) {
    uint8_t* p = &image->data[i * 3];
    uint8_t r, g, b;
    YCbCrToRgb({p[0], p[1], p[2]}, &r, &g, &b);
    const YCbCr out = RgbToYCbCr(lut[0][r], lut[1][g], lut[2][b]);
    p[0] = out.y;
    p[1] = out.cb;
    p[2] = out.cr;
  }
}

IlluminationNormalizer::IlluminationNormalizer(const IlluminationOptions& options)
    : options_(options) {
  if (const std::string e = options.Validate(); !e.empty()) {
    throw std::invalid_argument("IlluminationNormalizer: " + e);
  }
}

void IlluminationNormalizer::Normalize(YCbCrImage* image) {
  if (options_.mode == IlluminationOptions::Mode::kOff) return;
  const IlluminationStats frame = MeasureIllumination(*image, options_);
  if (frame.pixels == 0) return;
  if (options_.mode == IlluminationOptions::Mode::kFrame || !running_) {
    running_ = frame;
  } else {
    const double a = 1.0 / options_.running_frames;
    for (int c = 0; c < 3; ++c) {
      running_->log_median[c] += a * (frame.log_median[c] - running_->log_median[c]);
    }
    running_->log_spread += a * (frame.log_spread - running_->log_spread);
    running_->pixels = frame.pixels;
  }
  ApplyIllumination(*running_, options_, image);
}

}  // namespace panoloc::core
