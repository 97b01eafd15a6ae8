#include "composite.h"

#include "cancel.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace hybridvr {

TileCompositor::TileCompositor(const SampleStore& store, const Frame& frame, const CompositeOptions& options)
    : store_(store), frame_(frame), o_(options), tables_(*options.tables) {}

void TileCompositor::begin(int tile, unsigned quarters) {
  tile_ = tile;
  tx0_ = (tile % store_.tiles_x()) * kTileSize, ty0_ = (tile / store_.tiles_x()) * kTileSize;
  active_ = 0;
  for (int y = 0; y < kTileSize; ++y)
    for (int x = 0; x < kTileSize; ++x) {
      const int p = y * kTileSize + x, w = tx0_ + x, h = ty0_ + y;
      rays_.red[p] = rays_.green[p] = rays_.blue[p] = rays_.alpha[p] = rays_.exponent[p] = 0.0f;
      rays_.ray_end[p] = rays_.ray_begin[p] = 0;
      const bool on_image = w < frame_.width && h < frame_.height && (quarters & quarter_bit(x, y));
      if (!on_image) continue;
      const double cos_theta = frame_.cos_theta(w, h);
      rays_.exponent[p] = float(frame_.dz / cos_theta / o_.unit_distance);
      int last = o_.background_depth
                     ? frame_.slices_before(o_.background_depth[int64_t(h) * frame_.width + w], cos_theta)
                     : frame_.samples;
      if (o_.slice_range) {
        const int32_t* run = o_.slice_range + 2 * (int64_t(h) * frame_.width + w);
        rays_.ray_begin[p] = std::max(run[0], 0);
        last = std::min(last, int(run[1]));
        if (last <= rays_.ray_begin[p]) last = 0;  // the planes keep nothing of this ray
      }
      rays_.ray_end[p] = last;
      active_ += last > 0;
    }
}

void TileCompositor::add_slices(int s_begin, int s_end) {
  const CompositeOptions& o = o_;
  KernelValues kernel;
  if (o.weight_channel >= 0)
    kernel = KernelValues{o.value_offset[o.color_channel], o.value_offset[o.opacity_channel], o.fade_weight};
  const float termination = float(o.early_termination);
  SliceCounts counts;
  s_end = std::min(s_end, frame_.samples);
  for (int s = s_begin; s < s_end && active_ > 0;) {
    const int chunk = s / kChunkDepth, chunk_end = std::min(s_end, (chunk + 1) * kChunkDepth);
    const float* brick = store_.brick(tile_, chunk);
    if (!brick) {  // nothing sampled here
      s = chunk_end;
      continue;
    }
    for (; s < chunk_end && active_ > 0; ++s) {
      const float* slice = brick + (s - chunk * kChunkDepth) * kSliceRays;
      const SlicePlanes planes{slice, slice + o.color_channel * kBrickSamples, slice + o.opacity_channel * kBrickSamples,
                               o.weight_channel >= 0 ? slice + o.weight_channel * kBrickSamples : nullptr};
      // A slice without samples changes nothing (active_ then stays an upper bound).
      if (composite_slice(planes, s, tables_, o.weight_channel >= 0 ? &kernel : nullptr, termination, rays_, counts))
        active_ = counts.active;
    }
  }
  active_ = 0;  // exact again: the rays that still need slices >= s_end
  for (int p = 0; p < kSliceRays; ++p) active_ += rays_.ray_end[p] > s_end;
  stats.samples_composited += counts.composited;
  stats.samples_nan += counts.nan;
  stats.rays_terminated_early += counts.terminated;
}

void TileCompositor::finish(float* rgba) const {
  for (int y = 0; y < kTileSize; ++y)
    for (int x = 0; x < kTileSize; ++x) {
      const int w = tx0_ + x, h = ty0_ + y, p = y * kTileSize + x;
      if (w >= frame_.width || h >= frame_.height) continue;
      float* out = rgba + (int64_t(h) * frame_.width + w) * 4;
      const float a = rays_.alpha[p];
      out[0] = a > 0.0f ? rays_.red[p] / a : 0.0f;
      out[1] = a > 0.0f ? rays_.green[p] / a : 0.0f;
      out[2] = a > 0.0f ? rays_.blue[p] / a : 0.0f;
      out[3] = a;
    }
}


void composite(const SampleStore& store, const Frame& frame, const CompositeOptions& options,
               const std::vector<int32_t>* tiles, float* rgba, CompositeStats& stats) {
  std::vector<int32_t> all;
  if (!tiles) {
    all.resize(store.num_tiles());
    for (int t = 0; t < store.num_tiles(); ++t) all[t] = t;
    tiles = &all;
  }
  const int64_t n = int64_t(tiles->size());
  int64_t composited = 0, nans = 0, terminated = 0;
#pragma omp parallel for schedule(dynamic, 4) reduction(+ : composited, nans, terminated) if (n > 4)
  for (int64_t i = 0; i < n; ++i) {
    if (cancel_requested()) continue;  // Ctrl-C: the caller raises once the loop is done
    TileCompositor tile(store, frame, options);
    tile.begin((*tiles)[i]);
    tile.add_slices(0, frame.samples);
    tile.finish(rgba);
    const CompositeStats& local = tile.stats;
    composited += local.samples_composited, nans += local.samples_nan, terminated += local.rays_terminated_early;
  }
  stats.samples_composited += composited;
  stats.samples_nan += nans;
  stats.rays_terminated_early += terminated;
}

}  // namespace hybridvr
