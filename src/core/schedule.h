// The scheduling every sampler shares: work items (elements, bricks, kernel points) are
// binned to the image regions their footprints overlap and sampled region by region in
// parallel, one thread per region. A region's samples are therefore written by one
// thread in a fixed item order, so writes need no locks and results do not depend on
// the thread count.
#pragma once
#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "cancel.h"
#include "footprint.h"
#include "sample_store.h"

namespace hybridvr {

/// Per-thread counters a sampler's per-item kernel adds to.
struct SampleCounts {
  int64_t written = 0;   // samples newly filled
  int64_t overlaps = 0;  // writes to an already written sample (rasterization)
  int64_t updates = 0;   // kernel weight updates

  SampleCounts& operator+=(const SampleCounts& o) {
    written += o.written, overlaps += o.overlaps, updates += o.updates;
    return *this;
  }
};

/// Tiles per region side when every tile is sampled: fewer items straddle a border
/// (and get visited twice) than with one-tile regions.
constexpr int kBinTiles = 8;

/// Orders [first, last) by the integer key(x) (a first slice), keeping the present order
/// among equal keys: a counting sort, linear where a comparison sort of millions of
/// items is not.
template <class T, class Key>
void stable_sort_by_slice(T* first, T* last, Key&& key) {
  const int64_t n = last - first;
  if (n < 2) return;
  int lo = key(first[0]), hi = lo;
  for (const T* p = first; p != last; ++p) lo = std::min(lo, key(*p)), hi = std::max(hi, key(*p));
  if (lo == hi) return;
  std::vector<int64_t> offset(static_cast<size_t>(hi - lo) + 2, 0);
  std::vector<T> sorted(static_cast<size_t>(n));
  for (const T* p = first; p != last; ++p) ++offset[size_t(key(*p) - lo) + 1];
  for (size_t d = 1; d < offset.size(); ++d) offset[d] += offset[d - 1];
  for (const T* p = first; p != last; ++p) sorted[size_t(offset[size_t(key(*p) - lo)]++)] = *p;
  std::copy(sorted.begin(), sorted.end(), first);
}

/// Calls sample_one(i, rect, counts) for every item i whose footprint fps[i] overlaps a
/// region, with rect = the footprint clipped to that region; sample_one returns true when
/// it owns a sample, filled now or before by another item (then wrote[i] is set, if given). Without a tile mask a
/// region is kBinTiles x kBinTiles tiles; with one, only tiles whose mask entry is set
/// are sampled, one tile per region. Items run front to back in a region (by d0, then
/// index), so the bricks being written stay in cache.
template <class SampleOne>
void sample_by_regions(const std::vector<Footprint>& fps, int tiles_x, int tiles_y, const std::vector<char>* tile_mask,
                       std::vector<uint8_t>* wrote, SampleCounts& total, SampleOne&& sample_one) {
  const int bin = tile_mask ? 1 : kBinTiles;
  const int region_px = bin * kTileSize;
  const int regions_x = (tiles_x + bin - 1) / bin, regions_y = (tiles_y + bin - 1) / bin;
  const int num_regions = regions_x * regions_y;
  auto for_each_region = [&](const Footprint& fp, auto&& f) {
    if (fp.lattice_points == 0) return;
    for (int ry = fp.y0 / region_px; ry <= fp.y1 / region_px; ++ry)
      for (int rx = fp.x0 / region_px; rx <= fp.x1 / region_px; ++rx) {
        const int region = ry * regions_x + rx;
        if (!tile_mask || (*tile_mask)[region]) f(region);
      }
  };
  std::vector<int64_t> start(num_regions + 1, 0);
  for (const Footprint& fp : fps) for_each_region(fp, [&](int r) { ++start[r + 1]; });
  for (int r = 0; r < num_regions; ++r) start[r + 1] += start[r];
  std::vector<int64_t> binned(start[num_regions]);
  std::vector<int64_t> fill(start.begin(), start.end() - 1);
  for (size_t i = 0; i < fps.size(); ++i) for_each_region(fps[i], [&](int r) { binned[fill[r]++] = int64_t(i); });

  int64_t written = 0, overlaps = 0, updates = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : written, overlaps, updates) if (num_regions > 1)
  for (int region = 0; region < num_regions; ++region) {
    const int rx0 = (region % regions_x) * region_px, ry0 = (region / regions_x) * region_px;
    // Binned in index order, so this is (d0, index) order.
    stable_sort_by_slice(binned.data() + start[region], binned.data() + start[region + 1],
                         [&](int64_t i) { return fps[i].d0; });
    SampleCounts counts;
    for (int64_t k = start[region]; k < start[region + 1]; ++k) {
      if (cancel_requested()) break;  // Ctrl-C: the caller raises once the loop is done
      const int64_t i = binned[k];
      const Footprint& fp = fps[i];
      const PixelRect rect{std::max(fp.x0, rx0), std::min(fp.x1, rx0 + region_px - 1), std::max(fp.y0, ry0),
                           std::min(fp.y1, ry0 + region_px - 1)};
      if (sample_one(i, rect, counts) && wrote) __atomic_store_n(&(*wrote)[i], uint8_t(1), __ATOMIC_RELAXED);
    }
    written += counts.written, overlaps += counts.overlaps, updates += counts.updates;
  }
  total += SampleCounts{written, overlaps, updates};
}

/// The per-tile mask of `own_tiles` for sample_by_regions, or an empty vector when they
/// cover every tile (then whole regions are sampled).
inline std::vector<char> own_tile_mask(const std::vector<int32_t>& own_tiles, int num_tiles) {
  std::vector<char> mask(num_tiles, 0);
  int64_t owned = 0;
  for (int32_t t : own_tiles)
    if (t >= 0 && t < num_tiles && !mask[t]) mask[t] = 1, ++owned;
  if (owned == num_tiles) mask.clear();
  return mask;
}

}  // namespace hybridvr
