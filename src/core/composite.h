// Classification and front-to-back compositing of the sample store (PAPER "Two phases").
#pragma once
#include <cstdint>
#include <vector>

#include "classify.h"
#include "composite_slice.h"
#include "footprint.h"
#include "frame.h"
#include "mesh_view.h"
#include "sample_store.h"

namespace hybridvr {

struct CompositeOptions {
  /// The transfer function as classification reads it (built once per frame; not owned).
  const ClassifyTables* tables = nullptr;
  int color_channel = 0, opacity_channel = 0;
  double unit_distance = 1.0;  // world length over which the table's opacity holds
  double early_termination = 0.995;
  /// Optional (height, width) distances along each ray to opaque geometry (inf: none);
  /// samples at or beyond it are dropped.
  const double* background_depth = nullptr;
  /// Optional (height, width, 2) runs of slices [first, last) to composite per ray (clip
  /// planes, hybridvr.clip); the others are dropped as if never sampled.
  const int32_t* slice_range = nullptr;
  /// Kernel stores (DESIGN "Kernel-based sampling"): the channel holding sum(w), or -1
  /// for a store of values. Then value_c = total_c / sum(w) + value_offset[c], a sample
  /// with sum(w) <= 0 is empty, and the table opacity a (before the opacity correction)
  /// is multiplied by min(1, sum(w) / fade_weight) when fade_weight > 0.
  int weight_channel = -1;
  double fade_weight = 0.0;  // kernel_boundary_weight x w(0)
  double value_offset[kMaxChannels] = {0.0, 0.0};
};

struct CompositeStats {
  int64_t samples_composited = 0;
  int64_t samples_nan = 0;
  int64_t rays_terminated_early = 0;

  CompositeStats& operator+=(const CompositeStats& o) {
    samples_composited += o.samples_composited, samples_nan += o.samples_nan;
    rays_terminated_early += o.rays_terminated_early;
    return *this;
  }
};

constexpr unsigned kAllQuarters = 0xF;

/// The bit of the quarter holding pixel (x, y) of a tile.
inline unsigned quarter_bit(int x, int y) { return 1u << (2 * (y >= kQuarterSize) + (x >= kQuarterSize)); }

/// Front-to-back compositing of one tile's rays, a slice range at a time, so stage 3 can
/// sample a depth window, composite it and then skip the rays that are done: a sample
/// behind a ray that reached the termination opacity is never made.
///
/// A slice of a tile is 256 contiguous rays in the store, so each slice is classified
/// and blended as one loop over the tile's pixels in float lanes (composite_slice.h),
/// compiled for the best vector instructions the processor has (simd_level()).
class TileCompositor {
 public:
  /// `options.tables` must be set.
  TileCompositor(const SampleStore& store, const Frame& frame, const CompositeOptions& options);
  /// Starts `tile`. `quarters` (bit 2 * (y >= kTileSize / 2) + (x >= kTileSize / 2) per
  /// 8 x 8 pixel quarter) says which pixels this rank composites; the others are left 0
  /// and never sampled (their ray_end is 0), as another rank owns them.
  void begin(int tile, unsigned quarters = kAllQuarters);
  /// Composites the store's samples of slices [s_begin, s_end) of the current tile.
  void add_slices(int s_begin, int s_end);
  bool finished() const { return active_ == 0; }
  /// Per tile pixel (y * kTileSize + x): slices >= this are not needed (0 once done).
  const int* ray_end() const { return rays_.ray_end; }
  /// True when some ray of `rect` (pixels of the current tile) still composites a slice
  /// in [first, last]: between its ray_begin (clip planes) and its ray_end (background
  /// depth, clip planes, termination). Samples elsewhere would never be composited.
  bool needs(const PixelRect& rect, int first, int last) const {
    for (int y = rect.y0; y <= rect.y1; ++y)
      for (int x = rect.x0; x <= rect.x1; ++x) {
        const int p = (y - ty0_) * kTileSize + (x - tx0_);
        if (rays_.ray_end[p] > first && rays_.ray_begin[p] <= last) return true;
      }
    return false;
  }
  /// Writes the tile's pixels (colour not premultiplied, alpha) into rgba (H, W, 4).
  void finish(float* rgba) const;
  CompositeStats stats;

 private:
  const SampleStore& store_;
  const Frame& frame_;
  const CompositeOptions& o_;
  const ClassifyTables& tables_;
  int tile_ = 0, tx0_ = 0, ty0_ = 0, active_ = 0;
  TileRays rays_;
};

/// Composites the pixels of `tiles` (all tiles if null) into rgba (height, width, 4):
/// colour not premultiplied (C / A, 0 where A = 0), alpha = accumulated opacity A.
/// Pixels of other tiles are left untouched.
void composite(const SampleStore& store, const Frame& frame, const CompositeOptions& options,
               const std::vector<int32_t>* tiles, float* rgba, CompositeStats& stats);

}  // namespace hybridvr
