#ifndef PANOLOC_CORE_PANORAMA_MODEL_H_
#define PANOLOC_CORE_PANORAMA_MODEL_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/sector_features.h"

namespace panoloc::core {

// The learned appearance of one spot: for each of the 80 sectors (in the reference frame used
// while learning) and each of the 100 colour pairs, how often each of the 5 bins was seen.
// Counts are 16-bit and saturate at 65535: 80 x 100 x 5 x 2 bytes = 80 KB.
class PanoramaModel {
 public:
  static constexpr size_t kNumCounts = static_cast<size_t>(kNumSectors) * kNumPairs * kNumBins;

  PanoramaModel();

  // Adds one frame's sectors. The features must be in the model's reference frame (extracted
  // with the learning heading).
  void Add(const FrameFeatures& features);
  void AddSector(const SectorObservation& obs);

  uint16_t count(int sector, int pair, int bin) const { return counts_[Index(sector, pair, bin)]; }
  // How many observations sector `sector` received (saturating at 65535).
  uint16_t times_seen(int sector) const { return seen_[sector]; }
  // Equation (2): count(s, pair, bin) / sum over bins of count(s, pair, .). 0 for an unseen sector.
  double PLearned(int sector, int pair, int bin) const;

  // Raw access, for storage.
  const std::vector<uint16_t>& counts() const { return counts_; }
  const std::array<uint16_t, kNumSectors>& seen() const { return seen_; }
  // Rebuilds from raw counts; throws std::invalid_argument on a size mismatch.
  static PanoramaModel FromCounts(std::vector<uint16_t> counts,
                                  const std::array<uint16_t, kNumSectors>& seen);

  friend bool operator==(const PanoramaModel&, const PanoramaModel&) = default;

 private:
  static size_t Index(int sector, int pair, int bin) {
    return (static_cast<size_t>(sector) * kNumPairs + pair) * kNumBins + bin;
  }
  std::vector<uint16_t> counts_;
  std::array<uint16_t, kNumSectors> seen_{};
};

}  // namespace panoloc::core

#endif  // PANOLOC_CORE_PANORAMA_MODEL_H_
