#include "sample_store.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace hybridvr {

SampleStore::SampleStore(int width, int height, int samples, int channels, bool additive)
    : width_(width), height_(height), samples_(samples), channels_(channels), additive_(additive) {
  if (width < 1 || height < 1 || samples < 1) throw std::invalid_argument("SampleStore: empty sample grid");
  if (!additive && (channels < 1 || channels > 2))
    throw std::invalid_argument("SampleStore: channels = " + std::to_string(channels) + ", expected 1 or 2");
  if (additive && (channels < 1 || channels > kMaxStoreChannels))
    throw std::invalid_argument("SampleStore: channels = " + std::to_string(channels) +
                                ", expected 1 to 3 for an additive store");
  tiles_x_ = (width + kTileSize - 1) / kTileSize;
  tiles_y_ = (height + kTileSize - 1) / kTileSize;
  chunks_ = (samples + kChunkDepth - 1) / kChunkDepth;
  bricks_.resize(static_cast<size_t>(tiles_x_) * tiles_y_ * chunks_);
}

float* SampleStore::touch_brick(int tile, int chunk) {
  auto& slot = bricks_[index(tile, chunk)];
  if (!slot) {
    const size_t n = size_t(kBrickSamples) * channels_;
    slot.reset(new float[n]);
    std::fill_n(slot.get(), n, empty_value());
    const int64_t now = (bytes_ += brick_bytes());
    int64_t peak = peak_bytes_.load();
    while (now > peak && !peak_bytes_.compare_exchange_weak(peak, now)) {
    }
  }
  return slot.get();
}

int SampleStore::write(int w, int h, int s, const float* values) {
  float* b = touch_brick(tile_of(w, h), s / kChunkDepth);
  const int offset = offset_in_brick(w % kTileSize, h % kTileSize, s % kChunkDepth);
  if (additive_) return add_sample(b, offset, channels_, values) ? 1 : 0;
  if (store_sample(b, offset, channels_, values)) return 1;
  ++overlapping_writes_;
  return 0;
}

int64_t SampleStore::resolve_candidates() {
  auto& c = candidates_;
  // Group by sample, best first; the order of arrival does not matter.
  std::sort(c.begin(), c.end(), [](const Candidate& a, const Candidate& b) {
    if (a.pixel != b.pixel) return a.pixel < b.pixel;
    if (a.depth != b.depth) return a.depth < b.depth;
    return candidate_wins(a, b);
  });
  int64_t filled = 0;
  for (size_t i = 0; i < c.size(); ++i) {
    if (i > 0 && c[i].pixel == c[i - 1].pixel && c[i].depth == c[i - 1].depth) continue;
    const int w = int(c[i].pixel % width_), h = int(c[i].pixel / width_);
    float* b = touch_brick(tile_of(w, h), c[i].depth / kChunkDepth);
    const int offset = offset_in_brick(w % kTileSize, h % kTileSize, c[i].depth % kChunkDepth);
    if (!is_empty(b[offset])) continue;
    for (int k = 0; k < channels_; ++k) b[offset + k * kBrickSamples] = c[i].values[k];
    ++filled;
  }
  c.clear();
  c.shrink_to_fit();
  return filled;
}

int64_t SampleStore::count_samples() const {
  int64_t n = 0;
  for (const auto& b : bricks_) {
    if (!b) continue;
    for (int i = 0; i < kBrickSamples; ++i) n += !is_empty(b[i]);
  }
  return n;
}

std::vector<int64_t> SampleStore::tile_sample_counts(int unit) const {
  if (unit < 1 || kTileSize % unit != 0) throw std::invalid_argument("tile_sample_counts: unit must divide the tile size");
  const int per_tile = kTileSize / unit;
  const int units_x = (width_ + unit - 1) / unit, units_y = (height_ + unit - 1) / unit;
  std::vector<int64_t> counts(int64_t(units_x) * units_y, 0);
  for (int tile = 0; tile < num_tiles(); ++tile) {
    const int ux0 = (tile % tiles_x_) * per_tile, uy0 = (tile / tiles_x_) * per_tile;
    for (int chunk = 0; chunk < chunks_; ++chunk) {
      const float* b = brick(tile, chunk);
      if (!b) continue;
      for (int i = 0; i < kBrickSamples; ++i) {
        if (is_empty(b[i])) continue;
        const int x = i % kTileSize, y = (i / kTileSize) % kTileSize;  // [slice][y][x]
        // Samples only exist on the image, so the unit is inside the unit grid.
        ++counts[int64_t(uy0 + y / unit) * units_x + ux0 + x / unit];
      }
    }
  }
  return counts;
}

void SampleStore::extract(const std::vector<int32_t>& tiles, std::vector<int64_t>& runs,
                          std::vector<float>& values, std::vector<Candidate>& candidates) const {
  for (int32_t tile : tiles) {
    bool any_brick = false;
    for (int chunk = 0; chunk < chunks_ && !any_brick; ++chunk) any_brick = brick(tile, chunk) != nullptr;
    if (!any_brick) continue;
    const int tx = tile % tiles_x_, ty = tile / tiles_x_;
    for (int y = 0; y < kTileSize; ++y) {
      const int h = ty * kTileSize + y;
      if (h >= height_) break;
      for (int x = 0; x < kTileSize; ++x) {
        const int w = tx * kTileSize + x;
        if (w >= width_) break;
        int64_t run_start = -1;
        for (int chunk = 0; chunk < chunks_; ++chunk) {
          const float* b = brick(tile, chunk);
          if (!b) {  // most bricks of a sparse store are never allocated
            run_start = -1;
            continue;
          }
          for (int d = 0; d < kChunkDepth; ++d) {
            const int s = chunk * kChunkDepth + d;
            if (s >= samples_) break;
            const bool filled = !is_empty(b[offset_in_brick(x, y, d)]);
            if (filled) {
              if (run_start < 0) {
                run_start = int64_t(runs.size());
                runs.insert(runs.end(), {int64_t(h) * width_ + w, s, 0});
              }
              ++runs[run_start + 2];
              for (int c = 0; c < channels_; ++c)
                values.push_back(b[offset_in_brick(x, y, d) + c * kBrickSamples]);
            } else {
              run_start = -1;
            }
          }
        }
      }
    }
  }
  std::vector<char> wanted(num_tiles(), 0);
  for (int32_t tile : tiles) wanted[tile] = 1;
  for (const Candidate& c : candidates_)
    if (wanted[tile_of(int(c.pixel % width_), int(c.pixel / width_))]) candidates.push_back(c);
}

int64_t SampleStore::merge(const int64_t* runs, int64_t num_runs, const float* values,
                           const Candidate* candidates, int64_t num_candidates) {
  if (additive_ && num_candidates > 0)
    throw std::invalid_argument("merge: an additive store takes no nearest-rule candidates");
  int64_t filled = 0;
  const float* v = values;
  for (int64_t r = 0; r < num_runs; ++r) {
    const int64_t pixel = runs[3 * r];
    const int s0 = int(runs[3 * r + 1]), count = int(runs[3 * r + 2]);
    const int w = int(pixel % width_), h = int(pixel / width_);
    for (int s = s0; s < s0 + count; ++s, v += channels_) filled += write(w, h, s, v);
  }
  candidates_.insert(candidates_.end(), candidates, candidates + num_candidates);
  return filled;
}

void SampleStore::release_chunks(int tile, int first, int last) {
  for (int chunk = std::max(0, first); chunk <= std::min(last, chunks_ - 1); ++chunk) {
    auto& slot = bricks_[index(tile, chunk)];
    if (slot) {
      slot.reset();
      bytes_ -= brick_bytes();
    }
  }
}

void SampleStore::release(const std::vector<int32_t>& tiles) {
  for (int32_t tile : tiles)
    for (int chunk = 0; chunk < chunks_; ++chunk) {
      auto& slot = bricks_[index(tile, chunk)];
      if (slot) {
        slot.reset();
        bytes_ -= brick_bytes();
      }
    }
}

}  // namespace hybridvr
