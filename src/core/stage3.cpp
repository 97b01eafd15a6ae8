#include "stage3.h"

#include <algorithm>

#include "cancel.h"

namespace hybridvr {

namespace {

/// An item of one work, binned to a tile.
struct ItemRef {
  int32_t work;
  int64_t item;
};

}  // namespace

void stage3_composite(const std::vector<const Stage3Work*>& works, const std::vector<int32_t>& own_tiles,
                      const std::vector<uint8_t>* own_quarters, const Frame& frame, const CompositeOptions& options,
                      SampleStore& store, float* rgba, Stage3Stats& stats) {
  const int num_tiles = store.num_tiles(), tiles_x = store.tiles_x();
  std::vector<int32_t> slot_of_tile(num_tiles, -1), tiles;
  std::vector<unsigned> quarters;
  for (size_t k = 0; k < own_tiles.size(); ++k) {
    const int32_t t = own_tiles[k];
    const unsigned mask = own_quarters ? (*own_quarters)[k] & kAllQuarters : kAllQuarters;
    if (t < 0 || t >= num_tiles || !mask) continue;
    if (slot_of_tile[t] < 0) slot_of_tile[t] = int32_t(tiles.size()), tiles.push_back(t), quarters.push_back(0);
    quarters[slot_of_tile[t]] |= mask;
  }
  const int64_t n = int64_t(tiles.size());

  // Bin every (work, item) to the own tiles its footprint overlaps.
  std::vector<int64_t> start(n + 1, 0);
  auto for_each_slot = [&](const Footprint& fp, auto&& f) {
    if (fp.lattice_points == 0) return;
    for (int ty = fp.y0 / kTileSize; ty <= fp.y1 / kTileSize; ++ty)
      for (int tx = fp.x0 / kTileSize; tx <= fp.x1 / kTileSize; ++tx)
        if (const int slot = slot_of_tile[ty * tiles_x + tx]; slot >= 0) f(slot);
  };
  for (const Stage3Work* work : works)
    for (const Footprint& fp : work->footprints) for_each_slot(fp, [&](int slot) { ++start[slot + 1]; });
  for (int64_t k = 0; k < n; ++k) start[k + 1] += start[k];
  std::vector<ItemRef> refs(start[n]);
  std::vector<int64_t> fill(start.begin(), start.end() - 1);
  for (size_t w = 0; w < works.size(); ++w)
    for (size_t i = 0; i < works[w]->footprints.size(); ++i)
      for_each_slot(works[w]->footprints[i], [&](int slot) { refs[fill[slot]++] = ItemRef{int32_t(w), int64_t(i)}; });

  auto footprint = [&](const ItemRef& r) -> const Footprint& { return works[r.work]->footprints[r.item]; };
  int64_t written = 0, updates = 0, composited = 0, nans = 0, terminated = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : written, updates, composited, nans, terminated) if (n > 1)
  for (int64_t slot = 0; slot < n; ++slot) {
    if (cancel_requested()) continue;  // Ctrl-C: the caller raises once the loop is done
    const int tile = tiles[slot];
    const int tx0 = (tile % tiles_x) * kTileSize, ty0 = (tile / tiles_x) * kTileSize;
    const auto first = refs.begin() + start[slot], last = refs.begin() + start[slot + 1];
    // Binned in (work, item) order, so this is (d0, work, item) order.
    stable_sort_by_slice(refs.data() + start[slot], refs.data() + start[slot + 1],
                         [&](const ItemRef& r) { return footprint(r).d0; });
    // The pixel rectangles this rank samples: the tile, or its own quarters.
    PixelRect parts[4];
    int num_parts = 0;
    if (quarters[slot] == kAllQuarters) {
      parts[num_parts++] = PixelRect{tx0, tx0 + kTileSize - 1, ty0, ty0 + kTileSize - 1};
    } else {
      for (int q = 0; q < 4; ++q)
        if (quarters[slot] & (1u << q)) {
          const int x0 = tx0 + (q & 1) * kQuarterSize, y0 = ty0 + (q >> 1) * kQuarterSize;
          parts[num_parts++] = PixelRect{x0, x0 + kQuarterSize - 1, y0, y0 + kQuarterSize - 1};
        }
    }
    TileCompositor compositor(store, frame, options);
    compositor.begin(tile, quarters[slot]);
    SampleCounts counts;
    std::vector<ItemRef> active;
    auto next = first;
    for (int w0 = 0; w0 < frame.samples && !compositor.finished(); w0 += kStage3Window) {
      if (next == last && active.empty()) {  // nothing left to sample: composite the rest
        compositor.add_slices(w0, frame.samples);
        break;
      }
      const int w1 = std::min(frame.samples, w0 + kStage3Window) - 1;
      for (; next != last && footprint(*next).d0 <= w1; ++next) active.push_back(*next);
      size_t kept = 0;
      for (const ItemRef& r : active) {
        const Footprint& fp = footprint(r);
        for (int k = 0; k < num_parts; ++k) {
          const PixelRect& part = parts[k];
          const PixelRect rect{std::max(fp.x0, part.x0), std::min(fp.x1, part.x1), std::max(fp.y0, part.y0),
                               std::min(fp.y1, part.y1)};
          if (rect.x0 > rect.x1 || rect.y0 > rect.y1) continue;
          const int d_first = std::max(fp.d0, w0), d_last = std::min(fp.d1, w1);
          // Behind opaque rays (or outside clip planes) there is nothing to sample: skip
          // the item before its setup, not sample by sample.
          if (!compositor.needs(rect, d_first, d_last)) continue;
          works[r.work]->sample(r.item, rect, d_first, d_last, compositor.ray_end(), store, counts);
        }
        if (fp.d1 > w1) active[kept++] = r;
      }
      active.resize(kept);
      compositor.add_slices(w0, w1 + 1);
      store.release_chunks(tile, w0 / kChunkDepth, w1 / kChunkDepth);
      if (cancel_requested()) break;
    }
    compositor.finish(rgba);
    store.release_chunks(tile, 0, store.chunks() - 1);
    written += counts.written, updates += counts.updates;
    composited += compositor.stats.samples_composited, nans += compositor.stats.samples_nan;
    terminated += compositor.stats.rays_terminated_early;
  }
  stats.counts += SampleCounts{written, 0, updates};
  stats.composite += CompositeStats{composited, nans, terminated};
}

}  // namespace hybridvr
