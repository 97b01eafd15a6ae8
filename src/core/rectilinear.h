// Direct sampling of rectilinear grids (PAPER "Rectilinear fast path"): each sample's
// cell is found from the axis coordinates and the value interpolated trilinearly (node
// fields) or taken as the cell's (cell fields). Rays only visit the samples inside a
// brick's box, so pixels and depths outside the grid cost nothing.
//
// The grid is sampled brick by brick (blocks of cells), and bricks are the work items
// of the two-stage scheme: small ones in stage 1, large ones deferred and sent to the
// ranks whose tiles they cover, exactly as rasterized elements are.
//
// Ownership: cell i of an axis owns [x_i, x_{i+1}); the grid's last cell also owns its
// far face. Pieces and bricks hold the same node coordinates, so every sample is
// written by exactly one brick of one piece.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "footprint.h"
#include "frame.h"
#include "mesh_view.h"
#include "sample_store.h"
#include "stage3.h"

namespace hybridvr {

class TransparentValues;  // transparency.h

/// Sample positions in world space, relative to a reference point the caller chose
/// (node coordinates are relative to the same point, which keeps the digits of data
/// far from the origin): camera basis rows and the eye.
struct WorldRays {
  double eye[3], right[3], up[3], forward[3];
};

/// One field of a grid block: node values (cells + 1 per axis) or cell values, with
/// element strides per axis (numpy arrays of any layout cross without copies), stored
/// as float64 or float32: float32 data is read as it is (widening to double is exact,
/// so the samples are the same bits as from a float64 copy, without the copy).
struct GridField {
  const void* values = nullptr;  // element 0 of the block (double or float)
  bool single = false;           // float32 values
  int64_t stride[3] = {0, 0, 0};
  bool per_node = true;

  /// The value `offset` elements from element 0, as double.
  double at(int64_t offset) const {
    return single ? double(static_cast<const float*>(values)[offset]) : static_cast<const double*>(values)[offset];
  }
  /// The field shifted by `offset` elements (a sub-block's element 0).
  GridField shifted(int64_t offset) const {
    GridField f = *this;
    f.values = single ? static_cast<const void*>(static_cast<const float*>(values) + offset)
                      : static_cast<const void*>(static_cast<const double*>(values) + offset);
    return f;
  }
};

/// A block of cells: node coordinates axis[a][0 .. cells[a]] on each axis.
struct GridBlock {
  const double* axis[3] = {nullptr, nullptr, nullptr};
  int cells[3] = {0, 0, 0};
  bool closed_hi[3] = {false, false, false};  // owns its far face (the grid's last cell)
  int channels = 1;
  GridField fields[kMaxChannels];

  /// The sub-block of cells [lo, hi) (per axis) as a block of its own.
  GridBlock sub_block(const int lo[3], const int hi[3]) const;
};

struct DirectStats {
  int64_t bricks_sampled = 0, bricks_deferred = 0, bricks_culled = 0;
  int64_t bricks_transparent = 0;  // every value its cells interpolate maps to zero opacity: left out
  int64_t samples_written = 0;
};

struct DirectOptions {
  /// A brick whose screen box holds more lattice points than this is deferred.
  int64_t large_element_samples = 100;
  /// Leave out bricks whose opacity-channel values (the nodes its cells interpolate,
  /// or its cell values) all map to zero opacity in `opacity` (transparency.h).
  bool skip_transparent = false;
  Table1D opacity;
  int opacity_channel = 0;
};

/// True when every value of `channel` that brick `b`'s samples interpolate (its nodes
/// 0..cells per axis, or its cells) maps to zero opacity and none is NaN.
bool brick_transparent(const GridBlock& b, int channel, const TransparentValues& transparent);

/// Cells per brick edge along an axis of `cells` cells: at least 8, and at most about
/// 16 bricks per axis, so per-brick overhead stays flat in the grid size.
int brick_edge(int cells);

/// The bricks of `grid`, in x-fastest order.
std::vector<GridBlock> grid_bricks(const GridBlock& grid);

Footprint brick_footprint(const GridBlock& brick, const Frame& frame, const WorldRays& rays,
                          int64_t large_element_samples);

/// Stage 1: samples the small bricks; returns the indices (into `bricks`) of the large
/// ones (transparent bricks, with options.skip_transparent, are neither).
std::vector<int64_t> direct_stage1(const std::vector<GridBlock>& bricks, const Frame& frame, const WorldRays& rays,
                                   const DirectOptions& options, SampleStore& store, DirectStats& stats);

/// Stage 3: samples `bricks` over the tiles in `own_tiles` only.
void direct_stage3(const std::vector<GridBlock>& bricks, const Frame& frame, const WorldRays& rays,
                   const std::vector<int32_t>& own_tiles, SampleStore& store, DirectStats& stats);

/// Bricks as stage-3 work for stage3_composite (their arrays must outlive it).
std::unique_ptr<Stage3Work> direct_stage3_work(std::vector<GridBlock> bricks, const Frame& frame,
                                               const WorldRays& rays);

}  // namespace hybridvr
