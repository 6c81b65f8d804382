#ifndef PANOLOC_CORE_INTERNAL_COLOR_SEGMENT_H_
#define PANOLOC_CORE_INTERNAL_COLOR_SEGMENT_H_

#include <array>
#include <cstddef>
#include <cstdint>

namespace panoloc::core::internal {

// The pixel loops of ColorTable::Segment, one per code path, so that tests can check each one
// against ColorTable::Classify on any machine that has it. `ycbcr` holds `n` pixels (3 bytes
// each) and `end` is the end of the readable buffer (the SIMD path reads up to 4 bytes past a
// group of pixels while it stays before `end`); `table` is a colour table of `bits` bits per
// channel; the classes go to out[0, n).

// ColorTable::Classify's table index, one channel at a time: index = y[Y] | cb[Cb] | cr[Cr].
struct ChannelIndex {
  explicit ChannelIndex(int bits);
  std::array<uint32_t, 256> y, cb, cr;
};

// Per-channel index tables: works for every bits in [1, 8] on every machine.
void SegmentPixelsScalar(const uint8_t* ycbcr, size_t n, const ChannelIndex& index,
                         const uint8_t* table, uint8_t* out);

// True when SegmentPixelsSimd runs on this CPU (x86 with SSSE3, checked at run time) for tables
// of `bits` bits per channel (1 to 6).
bool HasSimdSegment(int bits);

// SSSE3: the table indices of four pixels from one 16-byte load, a byte shuffle and two
// multiply-adds, then one table read per pixel. Precondition: HasSimdSegment(bits).
void SegmentPixelsSimd(const uint8_t* ycbcr, size_t n, const uint8_t* end, int bits,
                       const uint8_t* table, uint8_t* out);

}  // namespace panoloc::core::internal

#endif  // PANOLOC_CORE_INTERNAL_COLOR_SEGMENT_H_
