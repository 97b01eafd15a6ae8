// Stage 3 of the hybrid scheme, fused with compositing, for every sampler.
//
// After the exchange a rank holds, for its own tiles, the samples made in stage 1 and
// the large items (elements, bricks, kernel points) whose footprints cover those tiles.
// Each tile is sampled one depth window at a time, front to back, and the window is
// composited before the next one: a sample behind a ray that already reached the
// termination opacity is never made, and a window's bricks are freed once composited.
// The pixels are exactly those of sampling everything and compositing afterwards.
#pragma once
#include <cstdint>
#include <vector>

#include "composite.h"
#include "footprint.h"
#include "frame.h"
#include "sample_store.h"
#include "schedule.h"

namespace hybridvr {

/// One sampler's stage-3 items with their screen footprints. The per-item kernel stays
/// the sampler's own; this interface only lets the scheduling below be written once.
class Stage3Work {
 public:
  virtual ~Stage3Work() = default;
  /// Samples item i over `rect` (inside one tile) in slices [d0, d1]. With `ray_end`,
  /// pixel p of the tile (y * kTileSize + x) needs only slices < ray_end[p]. Returns true
  /// when it wrote or updated a sample.
  virtual bool sample(int64_t i, const PixelRect& rect, int d0, int d1, const int* ray_end, SampleStore& store,
                      SampleCounts& counts) const = 0;

  std::vector<Footprint> footprints;
};

/// Slices per depth window: a multiple of the brick depth, small enough that rays end
/// early, large enough that an item is not set up again too often.
constexpr int kStage3Window = 4 * kChunkDepth;

struct Stage3Stats {
  SampleCounts counts;
  CompositeStats composite;
};

/// Samples and composites `works` over `own_tiles` (pixels of other tiles untouched).
/// With `own_quarters` (one mask per own tile, see TileCompositor::begin) only those
/// quarters of a tile are sampled and composited: a heavy tile can be shared by ranks.
void stage3_composite(const std::vector<const Stage3Work*>& works, const std::vector<int32_t>& own_tiles,
                      const std::vector<uint8_t>* own_quarters, const Frame& frame, const CompositeOptions& options,
                      SampleStore& store, float* rgba, Stage3Stats& stats);

}  // namespace hybridvr
