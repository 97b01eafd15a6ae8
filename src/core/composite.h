// Classification and front-to-back compositing of the sample store (PAPER "Two phases").
#pragma once
#include <cstdint>
#include <vector>

#include "frame.h"
#include "mesh_view.h"
#include "sample_store.h"

namespace hybridvr {

struct CompositeOptions {
  Table1D color;    // stride 3: RGB in [0, 1]
  Table1D opacity;  // opacity in [0, 1] of the transfer function (per unit distance)
  int color_channel = 0, opacity_channel = 0;
  double unit_distance = 1.0;  // world length over which the table's opacity holds
  double early_termination = 0.995;
  /// Optional (height, width) distances along each ray to opaque geometry (inf: none);
  /// samples at or beyond it are dropped.
  const double* background_depth = nullptr;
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
};

/// Composites the pixels of `tiles` (all tiles if null) into rgba (height, width, 4):
/// colour not premultiplied (C / A, 0 where A = 0), alpha = accumulated opacity A.
/// Pixels of other tiles are left untouched.
void composite(const SampleStore& store, const Frame& frame, const CompositeOptions& options,
               const std::vector<int32_t>* tiles, float* rgba, CompositeStats& stats);

}  // namespace hybridvr
