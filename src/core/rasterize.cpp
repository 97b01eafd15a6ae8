#include "rasterize.h"
#include "transparency.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "cells/geometry.h"
#include "cancel.h"
#include "column.h"
#include "schedule.h"
#include "stage3.h"

namespace hybridvr {
namespace {

/// One element's nodes (camera and world space, plus the centroid) and field values.
template <class Shape>
struct LoadedElement {
  static constexpr int n = Shape::num_nodes;
  double cam[n + 1][3];    // index n: the node average
  double world[n + 1][3];  // index n: the node average
  double world_diag = 0.0;  // diagonal of the world bounding box
  double nodal[kMaxChannels][n];
  double constant[kMaxChannels];
  double lo[kMaxChannels], hi[kMaxChannels];
  bool per_node[kMaxChannels];
  int channels;

  LoadedElement(const MeshView& mesh, int64_t e) : channels(mesh.num_channels) {
    const int64_t* nodes = mesh.nodes_of(e);
    for (int k = 0; k < 3; ++k) cam[n][k] = world[n][k] = 0.0;
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) {
        cam[i][k] = mesh.points[3 * nodes[i] + k];
        world[i][k] = mesh.world_points[3 * nodes[i] + k];
        cam[n][k] += cam[i][k] / n;
        world[n][k] += world[i][k] / n;
      }
    double d2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      double lo = world[0][k], hi = lo;
      for (int i = 1; i < n; ++i) lo = std::min(lo, world[i][k]), hi = std::max(hi, world[i][k]);
      d2 += (hi - lo) * (hi - lo);
    }
    world_diag = std::sqrt(d2);
    for (int c = 0; c < channels; ++c) {
      per_node[c] = mesh.fields[c].per_node;
      if (!per_node[c]) {
        constant[c] = lo[c] = hi[c] = mesh.fields[c].values[e];
        continue;
      }
      lo[c] = std::numeric_limits<double>::infinity(), hi[c] = -lo[c];
      for (int i = 0; i < n; ++i) {
        nodal[c][i] = mesh.fields[c].values[nodes[i]];
        lo[c] = std::min(lo[c], nodal[c][i]), hi[c] = std::max(hi[c], nodal[c][i]);
      }
    }
  }
  /// Mean node value (or the cell value) of channel c: the value at the centre.
  double center_value(int c) const {
    if (!per_node[c]) return constant[c];
    double sum = 0.0;
    for (int i = 0; i < n; ++i) sum += nodal[c][i];
    return sum / n;
  }
};

/// Stores NaN as the one quiet NaN, so it never collides with the empty marker.
inline float to_stored(double v) {
  return v == v ? float(v) : std::numeric_limits<float>::quiet_NaN();
}
/// Interpolation never leaves the node values' range; NaN passes through.
inline double clamp_to(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/// Field values at camera-space points inside one element, with the element's own
/// interpolation: linear for tets, the inverse isoparametric map for the other shapes.
template <class Shape>
struct Interpolator {
  const LoadedElement<Shape>& el;
  double gradient[kMaxChannels][3];
  double param[3] = {Shape::center[0], Shape::center[1], Shape::center[2]};

  explicit Interpolator(const LoadedElement<Shape>& element) : el(element) {
    if constexpr (Shape::num_nodes == 4) prepare_linear();
  }

  void prepare_linear() {
    const auto& x = el.cam;
    double m[3][3];
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k) m[i][k] = x[i + 1][k] - x[0][k];
    const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                       m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                       m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    for (int c = 0; c < el.channels; ++c) {
      if (!el.per_node[c] || det == 0.0) {
        gradient[c][0] = gradient[c][1] = gradient[c][2] = 0.0;
        continue;
      }
      const double df[3] = {el.nodal[c][1] - el.nodal[c][0], el.nodal[c][2] - el.nodal[c][0],
                            el.nodal[c][3] - el.nodal[c][0]};
      // Cramer's rule for m * g = df.
      for (int col = 0; col < 3; ++col) {
        double a[3][3];
        for (int i = 0; i < 3; ++i)
          for (int k = 0; k < 3; ++k) a[i][k] = k == col ? df[i] : m[i][k];
        gradient[c][col] = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                            a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                            a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])) / det;
      }
    }
  }

  void evaluate(const double p[3], float* out) {
    if constexpr (Shape::num_nodes == 4) {
      for (int c = 0; c < el.channels; ++c) {
        double v = el.constant[c];
        if (el.per_node[c])
          v = el.nodal[c][0] + gradient[c][0] * (p[0] - el.cam[0][0]) +
              gradient[c][1] * (p[1] - el.cam[0][1]) + gradient[c][2] * (p[2] - el.cam[0][2]);
        out[c] = to_stored(clamp_to(v, el.lo[c], el.hi[c]));
      }
    } else {
      bool need_param = false;
      for (int c = 0; c < el.channels; ++c) need_param |= el.per_node[c];
      if (need_param && !world_to_parametric<Shape>(nodes(), p, param)) {
        for (int k = 0; k < 3; ++k) param[k] = Shape::center[k];  // restart from the centre
        world_to_parametric<Shape>(nodes(), p, param);
      }
      for (int c = 0; c < el.channels; ++c) {
        double v = el.constant[c];
        if (el.per_node[c]) v = interpolate<Shape>(param, el.nodal[c]);
        out[c] = to_stored(clamp_to(v, el.lo[c], el.hi[c]));
      }
    }
  }

  /// A tetrahedron's field along column (w, h): value(z) = a + b z at camera depth z,
  /// exactly (the field is linear), so a run costs one multiply-add per sample.
  void column_line(const ColumnSpace& space, int w, int h, double* a, double* b) const {
    static_assert(Shape::num_nodes == 4, "linear along a column only for tetrahedra");
    const double ax = space.ax(w), ay = space.ay(h);
    const double* x0 = el.cam[0];
    for (int c = 0; c < el.channels; ++c) {
      if (!el.per_node[c]) {
        a[c] = el.constant[c], b[c] = 0.0;
        continue;
      }
      const double* g = gradient[c];
      if (space.perspective) {  // p = z (ax, ay, 1)
        a[c] = el.nodal[c][0] - (g[0] * x0[0] + g[1] * x0[1] + g[2] * x0[2]);
        b[c] = g[0] * ax + g[1] * ay + g[2];
      } else {  // p = (ax, ay, z)
        a[c] = el.nodal[c][0] + g[0] * (ax - x0[0]) + g[1] * (ay - x0[1]) - g[2] * x0[2];
        b[c] = g[2];
      }
    }
  }

  const double (&nodes() const)[Shape::num_nodes][3] {
    return reinterpret_cast<const double(&)[Shape::num_nodes][3]>(el.cam);
  }
};

/// Writes element values at the samples of a run (s_first..s_last) of column (w, h).
template <class Shape>
struct RunWriter {
  const ColumnSpace& space;
  SampleStore& store;
  Interpolator<Shape>& interp;
  int channels;
  const int* ray_end = nullptr;  // stage 3 fused with compositing: slices a tile's rays still need
  int64_t written = 0, overlaps = 0;

  void operator()(int w, int h, int s_first, int s_last) {
    const int tile = store.tile_of(w, h);
    const int in_slice = (h % kTileSize) * kTileSize + w % kTileSize;
    if (ray_end) s_last = std::min(s_last, ray_end[in_slice] - 1);
    double a[kMaxChannels], b[kMaxChannels];
    if constexpr (Shape::num_nodes == 4) interp.column_line(space, w, h, a, b);
    // A run may cross bricks in depth; each brick is touched once per piece.
    for (int s = s_first; s <= s_last;) {
      const int chunk = s / kChunkDepth;
      const int piece_end = std::min(s_last, chunk * kChunkDepth + kChunkDepth - 1);
      float* brick = store.touch_brick(tile, chunk);
      for (; s <= piece_end; ++s) {
        float values[kMaxChannels];
        if constexpr (Shape::num_nodes == 4) {
          const double z = space.slice_z(s);
          for (int c = 0; c < channels; ++c) values[c] = to_stored(clamp_to(a[c] + b[c] * z, interp.el.lo[c], interp.el.hi[c]));
        } else {
          double p[3];
          space.sample_point(w, h, s, p);
          interp.evaluate(p, values);
        }
        if (store_sample(brick, (s % kChunkDepth) * kTileSize * kTileSize + in_slice, channels, values)) ++written;
        else ++overlaps;
      }
    }
  }
};

template <class Shape>
void corners_of(const LoadedElement<Shape>& el, const SubTet& t, const double* (&v)[4]) {
  for (int i = 0; i < 4; ++i) v[i] = el.cam[t.v[i]];
}

/// An element no apex sees every face of from inside (strongly warped): per column, the
/// runs of its signed cones are summed and the samples with a nonzero winding number
/// are written.
template <class Shape>
void rasterize_signed(const LoadedElement<Shape>& el, const ElementTets& geometry, const Frame& frame,
                      const ColumnSpace& space, const Footprint& fp, const PixelRect& rect, RunWriter<Shape>& write) {
  static thread_local std::vector<int8_t> cover;
  cover.assign(size_t(fp.d1 - fp.d0 + 1), 0);
  std::vector<OwnershipTet> tets;
  std::vector<PixelRect> boxes;
  std::vector<int8_t> signs;
  for (int t = 0; t < geometry.count; ++t) {
    const double* v[4];
    corners_of(el, geometry.tets[t], v);
    OwnershipTet tet(v, space.y_nudge);
    if (!tet.valid) continue;
    tets.push_back(tet), boxes.push_back(column_box(v, frame, rect)), signs.push_back(geometry.sign[t]);
  }
  for (int h = rect.y0; h <= rect.y1; ++h)
    for (int w = rect.x0; w <= rect.x1; ++w) {
      int lo = fp.d1 + 1, hi = fp.d0 - 1;
      for (size_t t = 0; t < tets.size(); ++t) {
        const PixelRect& b = boxes[t];
        if (w < b.x0 || w > b.x1 || h < b.y0 || h > b.y1) continue;
        column_runs(tets[t], space, ColumnRow(tets[t], space, h), w, h, fp.d0, fp.d1, [&](int first, int last) {
          for (int s = first; s <= last; ++s) cover[s - fp.d0] += signs[t];
          lo = std::min(lo, first), hi = std::max(hi, last);
        });
      }
      for (int s = lo; s <= hi; ++s) {
        if (!cover[s - fp.d0]) continue;
        int end = s;
        while (end < hi && cover[end + 1 - fp.d0]) ++end;
        write(w, h, s, end);
        s = end;
      }
      for (int s = lo; s <= hi; ++s) cover[s - fp.d0] = 0;
    }
}

/// The per-element kernel: writes the samples element e owns inside `rect` (a region a
/// single thread owns). Returns the number of samples newly filled.
template <class Shape>
int64_t rasterize_element(const MeshView& mesh, const Frame& frame, const ColumnSpace& space, int64_t e,
                          const Footprint& fp, const PixelRect& rect, SampleStore& store, int64_t& overlaps,
                          const int* ray_end = nullptr) {
  const LoadedElement<Shape> el(mesh, e);
  ElementTets geometry;
  build_element_tets<Shape>(el.world, el.world_diag, geometry);
  Interpolator<Shape> interp(el);
  RunWriter<Shape> write{space, store, interp, el.channels, ray_end};
  if (!geometry.signs_agree) {
    rasterize_signed(el, geometry, frame, space, fp, rect, write);
  } else {
    for (int t = 0; t < geometry.count; ++t) {
      const double* v[4];
      corners_of(el, geometry.tets[t], v);
      const OwnershipTet tet(v, space.y_nudge);
      if (!tet.valid) continue;
      tet_runs(tet, space, column_spans(v, frame, rect), fp.d0, fp.d1,
               [&](int w, int h, int first, int last) { write(w, h, first, last); });
    }
  }
  overlaps += write.overlaps;
  return write.written;
}

template <class Shape>
Footprint footprint_of(const MeshView& mesh, const Frame& frame, int64_t e, int64_t large_element_samples) {
  constexpr int n = Shape::num_nodes;
  const LoadedElement<Shape> el(mesh, e);
  Footprint fp = Footprint::culled();
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) {
    lo[k] = hi[k] = el.cam[0][k];
    for (int i = 1; i < n; ++i) lo[k] = std::min(lo[k], el.cam[i][k]), hi[k] = std::max(hi[k], el.cam[i][k]);
  }
  const double diag = std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                                (hi[2] - lo[2]) * (hi[2] - lo[2]));
  ElementTets geometry;
  build_element_tets<Shape>(el.world, el.world_diag, geometry);
  // The signed volume: cones over a pinched (zero-volume) shape cancel.
  const double volume6 = std::fabs(geometry.volume6), world_diag = el.world_diag;
  if (!(diag > 0.0) || !(volume6 > 6e-12 * world_diag * world_diag * world_diag)) {
    fp.status = Footprint::Degenerate;
    return fp;
  }
  return hull_footprint(el.cam, n, frame, large_element_samples);
}

/// Nearest-rule candidate of an element that contains no sample: the lattice point
/// nearest its centroid, if that point is on the grid.
template <class Shape>
bool nearest_candidate(const MeshView& mesh, const Frame& frame, int64_t e, const RasterOptions& options,
                       Candidate& out) {
  const LoadedElement<Shape> el(mesh, e);
  const double* c = el.cam[Shape::num_nodes];
  if (frame.perspective && c[2] <= 0.0) return false;
  const double X = c[0] * frame.x_scale(c[2]) + frame.x_offset();
  const double Y = c[1] * frame.y_scale(c[2]) + frame.y_offset();
  const double D = frame.depth_of(c[2]);
  const double w = std::floor(X + 0.5), h = std::floor(Y + 0.5), s = std::floor(D + 0.5);
  if (w < 0 || w >= frame.width || h < 0 || h >= frame.height || s < 0 || s >= frame.samples) return false;
  out.pixel = int64_t(h) * frame.width + int64_t(w);
  out.depth = int32_t(s);
  out.element_id = mesh.first_global_id + e;
  out.values[0] = out.values[1] = 0.0f;
  for (int k = 0; k < el.channels; ++k) out.values[k] = to_stored(el.center_value(k));
  const float a = out.values[options.opacity_channel];
  out.opacity = a == a ? options.opacity.lookup(a) : 0.0f;
  return true;
}

/// Rasterizes `elements` (footprints `fps`) with the shared region scheduling.
void sample_by_tiles(const MeshView& mesh, const Frame& frame, const std::vector<int64_t>& elements,
                     const std::vector<Footprint>& fps, const std::vector<char>* tile_mask,
                     SampleStore& store, std::vector<uint8_t>* wrote, RasterStats& stats) {
  const ColumnSpace space = column_space(frame);
  SampleCounts counts;
  sample_by_regions(fps, store.tiles_x(), store.tiles_y(), tile_mask, wrote, counts,
                    [&](int64_t i, const PixelRect& rect, SampleCounts& c) {
                      int64_t n = 0;
                      const int64_t overlaps_before = c.overlaps;
                      dispatch_cell_type(mesh.cell_types[elements[i]], [&](auto shape) {
                        n = rasterize_element<decltype(shape)>(mesh, frame, space, elements[i], fps[i], rect,
                                                               store, c.overlaps);
                      });
                      c.written += n;
                      // An element that owns a sample another element filled first still
                      // "wrote" (the nearest rule must not depend on the order of writes).
                      return n > 0 || c.overlaps > overlaps_before;
                    });
  stats.samples_written += counts.written;
  stats.overlapping_writes += counts.overlaps;
  store.add_overlapping_writes(counts.overlaps);
}

/// Stage-3 items of the rasterizer: elements of one mesh.
class RasterWork : public Stage3Work {
 public:
  RasterWork(const MeshView& mesh, const Frame& frame, std::vector<int64_t> elements, std::vector<Footprint> given)
      : mesh_(mesh), frame_(frame), space_(column_space(frame)), elements_(std::move(elements)) {
    if (!given.empty()) {
      footprints = std::move(given);
      return;
    }
    footprints.resize(elements_.size());
#pragma omp parallel for schedule(static, 256) if (int64_t(elements_.size()) > kParallelFootprints)
    for (int64_t i = 0; i < int64_t(elements_.size()); ++i)
      footprints[i] = element_footprint(mesh_, frame_, elements_[i], std::numeric_limits<int64_t>::max());
  }
  bool sample(int64_t i, const PixelRect& rect, int d0, int d1, const int* ray_end, SampleStore& store,
              SampleCounts& counts) const override {
    Footprint fp = footprints[i];
    fp.d0 = d0, fp.d1 = d1;
    int64_t n = 0;
    const int64_t overlaps_before = counts.overlaps;
    dispatch_cell_type(mesh_.cell_types[elements_[i]], [&](auto shape) {
      n = rasterize_element<decltype(shape)>(mesh_, frame_, space_, elements_[i], fp, rect, store, counts.overlaps,
                                             ray_end);
    });
    counts.written += n;
    return n > 0 || counts.overlaps > overlaps_before;
  }

 private:
  MeshView mesh_;
  Frame frame_;
  ColumnSpace space_;
  std::vector<int64_t> elements_;
};

}  // namespace

std::unique_ptr<Stage3Work> raster_stage3_work(const MeshView& mesh, const Frame& frame,
                                               std::vector<int64_t> elements, std::vector<Footprint> footprints) {
  if (!footprints.empty() && footprints.size() != elements.size())
    throw std::invalid_argument("raster_stage3_work: one footprint per element expected");
  return std::make_unique<RasterWork>(mesh, frame, std::move(elements), std::move(footprints));
}

Footprint element_footprint(const MeshView& mesh, const Frame& frame, int64_t e, int64_t large_element_samples) {
  Footprint fp{0, -1, 0, -1, 0, -1, 0, Footprint::Unsupported};
  dispatch_cell_type(mesh.cell_types[e], [&](auto shape) {
    fp = footprint_of<decltype(shape)>(mesh, frame, e, large_element_samples);
  });
  return fp;
}

ElementTetList element_tets(const MeshView& mesh, const std::vector<int64_t>& elements, int channel) {
  ElementTetList out;
  for (size_t i = 0; i < elements.size(); ++i) {
    dispatch_cell_type(mesh.cell_types[elements[i]], [&](auto shape) {
      using Shape = decltype(shape);
      const LoadedElement<Shape> el(mesh, elements[i]);
      ElementTets geometry;
      build_element_tets<Shape>(el.world, el.world_diag, geometry);
      for (int t = 0; t < geometry.count; ++t) {
        out.owner.push_back(int64_t(i));
        for (int v : geometry.tets[t].v) {
          out.corners.insert(out.corners.end(), el.cam[v], el.cam[v] + 3);
          out.values.push_back(v == Shape::num_nodes || !el.per_node[channel] ? el.center_value(channel)
                                                                              : el.nodal[channel][v]);
        }
      }
    });
  }
  return out;
}

std::vector<int64_t> rasterize_stage1(const MeshView& mesh, const Frame& frame, const RasterOptions& options,
                                      SampleStore& store, RasterStats& stats,
                                      std::vector<Footprint>* deferred_footprints) {
  const int64_t m = mesh.num_cells;
  std::vector<Footprint> fps(m);
  const bool skip = options.skip_transparent && !options.nearest;
  const TransparentValues transparent(options.opacity);
  std::vector<char> is_transparent(skip ? m : 0, 0);
#pragma omp parallel for schedule(static, 4096) if (m > kParallelFootprints)
  for (int64_t e = 0; e < m; ++e) {
    if (cancel_requested()) continue;  // Ctrl-C or a newer viewer event: the caller raises
    if (skip && transparent.element(mesh, e, options.opacity_channel)) {
      is_transparent[e] = 1;
      continue;
    }
    fps[e] = element_footprint(mesh, frame, e, options.large_element_samples);
  }
  if (cancel_requested()) return {};

  std::vector<int64_t> small, deferred;
  std::vector<Footprint> small_fps;
  for (int64_t e = 0; e < m; ++e) {
    if (skip && is_transparent[e]) {
      ++stats.elements_transparent;
      continue;
    }
    switch (fps[e].status) {
      case Footprint::Small: small.push_back(e), small_fps.push_back(fps[e]); break;
      case Footprint::Large:
        deferred.push_back(e);
        if (deferred_footprints) deferred_footprints->push_back(fps[e]);
        break;
      case Footprint::Culled: ++stats.elements_culled; break;
      case Footprint::Degenerate: ++stats.elements_skipped_degenerate; break;
      case Footprint::Unsupported: ++stats.elements_unsupported; break;
    }
  }
  fps.clear();
  fps.shrink_to_fit();
  stats.elements_sampled += int64_t(small.size());
  stats.elements_deferred += int64_t(deferred.size());

  std::vector<uint8_t> wrote(small.size(), 0);
  sample_by_tiles(mesh, frame, small, small_fps, nullptr, store, &wrote, stats);

  if (options.nearest) {
    std::vector<int64_t> silent;
    for (size_t i = 0; i < small.size(); ++i)
      if (!wrote[i]) silent.push_back(small[i]);
    add_nearest_candidates(mesh, frame, silent, options, store, stats);
  }
  return deferred;
}

void add_nearest_candidates(const MeshView& mesh, const Frame& frame, const std::vector<int64_t>& elements,
                            const RasterOptions& options, SampleStore& store, RasterStats& stats) {
  for (int64_t e : elements) {
    Candidate c;
    bool ok = false;
    dispatch_cell_type(mesh.cell_types[e], [&](auto shape) {
      ok = nearest_candidate<decltype(shape)>(mesh, frame, e, options, c);
    });
    if (ok) store.candidates().push_back(c), ++stats.nearest_candidates;
  }
}

std::vector<uint8_t> rasterize_stage3(const MeshView& mesh, const Frame& frame, const std::vector<int64_t>& elements,
                                      const std::vector<int32_t>& own_tiles, SampleStore& store, RasterStats& stats) {
  std::vector<Footprint> fps(elements.size());
#pragma omp parallel for schedule(static, 256) if (int64_t(elements.size()) > kParallelFootprints)
  for (int64_t i = 0; i < int64_t(elements.size()); ++i)
    fps[i] = element_footprint(mesh, frame, elements[i], std::numeric_limits<int64_t>::max());
  const std::vector<char> mask = own_tile_mask(own_tiles, store.num_tiles());
  std::vector<uint8_t> wrote(elements.size(), 0);
  sample_by_tiles(mesh, frame, elements, fps, mask.empty() ? nullptr : &mask, store, &wrote, stats);
  return wrote;
}

std::vector<int32_t> rasterize_screen_tet(const double (&v)[4][3]) {
  // Screen space as its own column space: rays along D through integer (X, Y), slices at
  // integer D, and screen Y as the second axis without a flip.
  ColumnSpace space;
  space.perspective = false;
  space.y_nudge = 1.0;
  const double* corners[4] = {v[0], v[1], v[2], v[3]};
  const OwnershipTet tet(corners, space.y_nudge);
  std::vector<int32_t> out;
  if (!tet.valid) return out;
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::min({v[0][k], v[1][k], v[2][k], v[3][k]});
    hi[k] = std::max({v[0][k], v[1][k], v[2][k], v[3][k]});
  }
  const PixelRect box{int(std::ceil(lo[0])), int(std::floor(hi[0])), int(std::ceil(lo[1])), int(std::floor(hi[1]))};
  const double X[4] = {v[0][0], v[1][0], v[2][0], v[3][0]}, Y[4] = {v[0][1], v[1][1], v[2][1], v[3][1]};
  tet_runs(tet, space, ColumnSpans(X, Y, box), int(std::ceil(lo[2])), int(std::floor(hi[2])), [&](int w, int h, int first, int last) {
    for (int d = first; d <= last; ++d) out.insert(out.end(), {w, h, d});
  });
  return out;
}

}  // namespace hybridvr
