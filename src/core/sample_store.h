// The sparse sample field F over the W x H x S sample grid.
//
// Storage is a table of bricks, each kTileSize x kTileSize pixels x kChunkDepth slices,
// allocated on first touch. A brick keeps one float plane per channel (the colour
// field's value and, when it differs, the opacity field's), laid out [depth][y][x] so a
// slice's x-runs are contiguous for scan conversion and a tile's rays are composited
// brick by brick. One thread owns a tile at a time, so bricks need no locks.
//
// Additive mode (the kernel sampler, DESIGN "Kernel-based sampling"): a write adds into
// a written slot and merge() adds received totals. A kernel store has channels =
// fields + 1: channel c < last holds sum(w (v_c - offset_c)), the last holds sum(w).
// The totals are float32, not float64: at 1e9 samples two float64 totals per sample are
// 16 GB, float32 halves that. The precision cost is bounded: Python subtracts a global
// per-channel offset (the field range's midpoint) before accumulating, so the relative
// error is ~1e-7 of the field's range rather than of the values' magnitude (data far
// from 0 keeps its digits). Contributions to one sample are added in a fixed order
// (schedule.h: one thread per region, items by (d0, index)), so thread counts never
// change the bits; ranks add partial totals in merge(), which changes only the rounding,
// far below the 1/255 the kernel's determinism contract allows.
#pragma once
#include <atomic>
#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

namespace hybridvr {

constexpr int kTileSize = 16;     // pixels per tile side
constexpr int kQuarterSize = kTileSize / 2;  // the image partition's finest unit: a quarter tile
constexpr int kChunkDepth = 16;   // slices per brick
constexpr int kBrickSamples = kTileSize * kTileSize * kChunkDepth;
constexpr int kSampleBytes = sizeof(float);  // bytes of one sample of one channel
/// Most channels a store holds: two fields, plus the weight total in additive mode.
constexpr int kMaxStoreChannels = 3;

/// Bit pattern marking a sample nobody wrote (a NaN that data NaNs are never stored as).
constexpr uint32_t kEmptyBits = 0xFFFFFFFFu;

inline bool is_empty(float v) {
  uint32_t bits;
  std::memcpy(&bits, &v, 4);
  return bits == kEmptyBits;
}
inline float empty_value() {
  float v;
  std::memcpy(&v, &kEmptyBits, 4);
  return v;
}

/// A nearest-rule write proposed by a sub-sample element (DESIGN "Which element writes").
struct Candidate {
  int64_t pixel;       // h * width + w
  int32_t depth;       // slice index
  float opacity;       // transfer-function opacity of the candidate's opacity value
  int64_t element_id;  // global element id: lower wins a tie
  float values[2];
};

/// True when candidate a beats b for the same sample.
inline bool candidate_wins(const Candidate& a, const Candidate& b) {
  if (a.opacity != b.opacity) return a.opacity > b.opacity;
  return a.element_id < b.element_id;
}

class SampleStore {
 public:
  /// channels: 1 or 2 (values); additive stores take up to kMaxStoreChannels (totals).
  SampleStore(int width, int height, int samples, int channels, bool additive = false);

  int width() const { return width_; }
  int height() const { return height_; }
  int samples() const { return samples_; }
  int channels() const { return channels_; }
  bool additive() const { return additive_; }
  int tiles_x() const { return tiles_x_; }
  int tiles_y() const { return tiles_y_; }
  int num_tiles() const { return tiles_x_ * tiles_y_; }
  int chunks() const { return chunks_; }

  /// Brick of tile `tile` holding slices [chunk * kChunkDepth, ...), or nullptr.
  float* brick(int tile, int chunk) const { return bricks_[index(tile, chunk)].get(); }
  /// Same, allocating (filled with the empty marker) on first touch. Only the thread
  /// that owns `tile` may call this.
  float* touch_brick(int tile, int chunk);

  /// Writes a sample; returns 1 if the slot was empty. A second writer (overlapping
  /// cells) is resolved by keeping the lexicographically smaller value bits, so the
  /// result does not depend on the order of writes. In additive mode it adds instead.
  int write(int w, int h, int s, const float* values);

  /// Offset of sample (x, y, d) inside its brick's channel-0 plane (local coordinates).
  static int offset_in_brick(int x, int y, int d) {
    return (d * kTileSize + y) * kTileSize + x;
  }
  int tile_of(int w, int h) const { return (h / kTileSize) * tiles_x_ + w / kTileSize; }

  std::vector<Candidate>& candidates() { return candidates_; }
  const std::vector<Candidate>& candidates() const { return candidates_; }
  /// Applies the nearest-rule candidates: the best one per sample fills it only if no
  /// containing element wrote it. Returns the number of samples filled.
  int64_t resolve_candidates();

  int64_t bytes() const { return bytes_.load(); }
  int64_t peak_bytes() const { return peak_bytes_.load(); }
  int64_t count_samples() const;
  /// Samples written in each tile (the image partition's histogram).
  /// Samples per unit x unit pixel block (unit divides kTileSize), row-major over the
  /// blocks of the image: per tile with unit = kTileSize.
  std::vector<int64_t> tile_sample_counts(int unit = kTileSize) const;
  int64_t overlapping_writes() const { return overlapping_writes_.load(); }
  void add_overlapping_writes(int64_t n) { overlapping_writes_ += n; }

  /// Samples of the given tiles as runs along rays: run = (pixel, first slice, count);
  /// values holds count * channels floats per run, channel-interleaved.
  void extract(const std::vector<int32_t>& tiles, std::vector<int64_t>& runs,
               std::vector<float>& values, std::vector<Candidate>& candidates) const;
  /// Writes received runs (same encoding) into the store; returns samples newly filled.
  /// Additive stores add the received totals to theirs.
  int64_t merge(const int64_t* runs, int64_t num_runs, const float* values,
                const Candidate* candidates, int64_t num_candidates);
  /// Frees the bricks of the given tiles (after they were sent away).
  void release(const std::vector<int32_t>& tiles);
  /// Frees the bricks of one tile's chunks [first, last] (after compositing them). Only
  /// the thread that owns `tile` may call this.
  void release_chunks(int tile, int first, int last);

 private:
  size_t index(int tile, int chunk) const { return static_cast<size_t>(tile) * chunks_ + chunk; }
  int64_t brick_bytes() const { return int64_t(kBrickSamples) * channels_ * kSampleBytes; }

  int width_, height_, samples_, channels_;
  bool additive_;
  int tiles_x_, tiles_y_, chunks_;
  std::vector<std::unique_ptr<float[]>> bricks_;
  std::vector<Candidate> candidates_;
  std::atomic<int64_t> bytes_{0}, peak_bytes_{0}, overlapping_writes_{0};
};

/// Keeps, for one slot, the write that wins regardless of order (see SampleStore::write).
inline bool store_sample(float* plane0, int offset, int channels, const float* values) {
  float& slot = plane0[offset];
  if (is_empty(slot)) {
    for (int c = 0; c < channels; ++c) plane0[offset + c * kBrickSamples] = values[c];
    return true;
  }
  // Overlap: keep the smaller bit pattern, channel by channel, so any order agrees.
  for (int c = 0; c < channels; ++c) {
    uint32_t old_bits, new_bits;
    std::memcpy(&old_bits, &plane0[offset + c * kBrickSamples], 4);
    std::memcpy(&new_bits, &values[c], 4);
    if (new_bits < old_bits) {
      for (int k = 0; k < channels; ++k) plane0[offset + k * kBrickSamples] = values[k];
      break;
    }
    if (new_bits > old_bits) break;
  }
  return false;
}

/// Adds totals into one slot of an additive store (an empty slot takes them); returns
/// true when the slot was empty. Totals never hold the empty marker: NaN contributions
/// are stored as the one quiet NaN (see kernel.cpp), and x86 addition propagates it.
inline bool add_sample(float* plane0, int offset, int channels, const float* totals) {
  const bool was_empty = is_empty(plane0[offset]);
  for (int c = 0; c < channels; ++c) {
    float& slot = plane0[offset + c * kBrickSamples];
    slot = was_empty ? totals[c] : slot + totals[c];
  }
  return was_empty;
}

}  // namespace hybridvr
