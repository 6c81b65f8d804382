#include "core/panorama_model.h"

#include <stdexcept>

namespace panoloc::core {

PanoramaModel::PanoramaModel() : counts_(kNumCounts, 0) {}

void PanoramaModel::AddSector(const SectorObservation& obs) {
  if (obs.sector < 0 || obs.sector >= kNumSectors) {
    throw std::invalid_argument("sector index out of range: " + std::to_string(obs.sector));
  }
  if (seen_[obs.sector] < 65535) ++seen_[obs.sector];
  for (int p = 0; p < kNumPairs; ++p) {
    const int bin = obs.bins[p];
    if (bin >= kNumBins) throw std::invalid_argument("bin out of range: " + std::to_string(bin));
    uint16_t& c = counts_[Index(obs.sector, p, bin)];
    if (c < 65535) ++c;
  }
}

void PanoramaModel::Add(const FrameFeatures& features) {
  for (const SectorObservation& obs : features.sectors) AddSector(obs);
}

double PanoramaModel::PLearned(int sector, int pair, int bin) const {
  uint32_t total = 0;
  for (int b = 0; b < kNumBins; ++b) total += counts_[Index(sector, pair, b)];
  if (total == 0) return 0.0;
  return static_cast<double>(counts_[Index(sector, pair, bin)]) / total;
}

PanoramaModel PanoramaModel::FromCounts(std::vector<uint16_t> counts,
                                        const std::array<uint16_t, kNumSectors>& seen) {
  if (counts.size() != kNumCounts) {
    throw std::invalid_argument("panorama model needs " + std::to_string(kNumCounts) +
                                " counts, got " + std::to_string(counts.size()));
  }
  PanoramaModel m;
  m.counts_ = std::move(counts);
  m.seen_ = seen;
  return m;
}

}  // namespace panoloc::core
