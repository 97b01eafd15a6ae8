// 3D rasterization sampler (PAPER "Sampler 1"), split into the paper's two stages.
//
// Stage 1 classifies every element by its screen-space footprint, samples the small
// ones and returns the large ones; stage 3 samples given (large) elements over the
// tiles a process owns. Both run the same per-tile loop: elements are binned to the
// 16 x 16 pixel tiles their footprint overlaps and one thread owns a tile at a time,
// so writes need no locks and the result does not depend on the thread count.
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

struct RasterOptions {
  /// An element whose screen box holds more lattice points than this is large.
  int64_t large_element_samples = 100;
  /// Nearest rule for elements that contain no sample (else they are dropped).
  bool nearest = true;
  /// Opacity of the opacity channel, used by the nearest-rule arbitrator and to skip
  /// transparent elements.
  Table1D opacity;
  int opacity_channel = 0;
  /// Leave out elements whose opacity-channel values all map to zero opacity
  /// (transparency.h); only without the nearest rule, which must see every element.
  bool skip_transparent = false;
};

struct RasterStats {
  int64_t elements_sampled = 0;
  int64_t elements_deferred = 0;
  int64_t elements_culled = 0;  // footprint entirely outside the sample grid
  int64_t elements_transparent = 0;  // every value maps to zero opacity: left out
  int64_t elements_skipped_degenerate = 0;
  int64_t elements_unsupported = 0;  // cell type the core does not know
  int64_t samples_written = 0;       // distinct samples newly filled
  int64_t overlapping_writes = 0;    // a second element wrote an already written sample
  int64_t nearest_candidates = 0;
  int64_t nearest_filled = 0;
};

/// Stage 1: samples the small elements of `mesh` into `store`; returns the local indices
/// of the deferred large elements, in order (and their footprints, if asked for: the
/// image partition and stage 3 need them, and they cost as much as a fifth of stage 1).
std::vector<int64_t> rasterize_stage1(const MeshView& mesh, const Frame& frame,
                                      const RasterOptions& options, SampleStore& store,
                                      RasterStats& stats, std::vector<Footprint>* deferred_footprints = nullptr);

/// Stage 3: samples `elements` of `mesh` over the tiles listed in `own_tiles` only.
/// Returns, per element, 1 if it filled a sample here (deferred elements that fill none
/// anywhere get a nearest-rule candidate: see add_nearest_candidates).
std::vector<uint8_t> rasterize_stage3(const MeshView& mesh, const Frame& frame, const std::vector<int64_t>& elements,
                                      const std::vector<int32_t>& own_tiles, SampleStore& store, RasterStats& stats);

/// Elements of `mesh` as stage-3 work for stage3_composite (the mesh must outlive it);
/// their footprints are computed unless given (one per element, as stage 1 returns them).
std::unique_ptr<Stage3Work> raster_stage3_work(const MeshView& mesh, const Frame& frame,
                                               std::vector<int64_t> elements,
                                               std::vector<Footprint> footprints = {});

/// Adds the nearest-rule candidates of `elements` (which contain no sample) to the store.
void add_nearest_candidates(const MeshView& mesh, const Frame& frame, const std::vector<int64_t>& elements,
                            const RasterOptions& options, SampleStore& store, RasterStats& stats);

/// Footprint of one element (exposed for tests and for the image partition).
Footprint element_footprint(const MeshView& mesh, const Frame& frame, int64_t e,
                            int64_t large_element_samples);

/// The tetrahedra the rasterizer slices each of `elements` into (build_element_tets),
/// for the image partition's probe rays: per tet the position in `elements` of its
/// element, its four corners in camera space (nodes, or the node average) and the value
/// of field `channel` there (the node values and their mean, or the cell value). The
/// signed cones of a strongly warped element are all listed.
struct ElementTetList {
  std::vector<int64_t> owner;   // (m,)
  std::vector<double> corners;  // (m, 4, 3)
  std::vector<double> values;   // (m, 4)
};
ElementTetList element_tets(const MeshView& mesh, const std::vector<int64_t>& elements, int channel);

/// Lattice points (x, y, d) a tetrahedron given directly in screen space covers, with
/// the ownership rules (slices at integer d). For tests: the paper's worked example.
std::vector<int32_t> rasterize_screen_tet(const double (&v)[4][3]);

}  // namespace hybridvr
