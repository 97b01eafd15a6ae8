#include "rectilinear.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "column.h"
#include "schedule.h"
#include "transparency.h"

namespace hybridvr {

GridBlock GridBlock::sub_block(const int lo[3], const int hi[3]) const {
  GridBlock b = *this;
  for (int a = 0; a < 3; ++a) {
    b.axis[a] = axis[a] + lo[a];
    b.cells[a] = hi[a] - lo[a];
    b.closed_hi[a] = closed_hi[a] && hi[a] == cells[a];
  }
  for (int c = 0; c < std::min(channels, kMaxChannels); ++c)
    b.fields[c] = fields[c].shifted(lo[0] * fields[c].stride[0] + lo[1] * fields[c].stride[1] +
                                    lo[2] * fields[c].stride[2]);
  return b;
}

int brick_edge(int cells) { return std::max(8, (cells + 15) / 16); }

std::vector<GridBlock> grid_bricks(const GridBlock& grid) {
  int edge[3], count[3];
  for (int a = 0; a < 3; ++a) edge[a] = brick_edge(grid.cells[a]), count[a] = (grid.cells[a] + edge[a] - 1) / edge[a];
  std::vector<GridBlock> bricks;
  bricks.reserve(size_t(count[0]) * count[1] * count[2]);
  for (int bk = 0; bk < count[2]; ++bk)
    for (int bj = 0; bj < count[1]; ++bj)
      for (int bi = 0; bi < count[0]; ++bi) {
        const int at[3] = {bi, bj, bk};
        int lo[3], hi[3];
        for (int a = 0; a < 3; ++a) lo[a] = at[a] * edge[a], hi[a] = std::min(grid.cells[a], lo[a] + edge[a]);
        bricks.push_back(grid.sub_block(lo, hi));
      }
  return bricks;
}

namespace {

/// A pixel's ray in world space: the sample at camera depth z is at base + z * dir.
struct WorldRay {
  double base[3], dir[3];
};

WorldRay world_ray(const ColumnSpace& space, const WorldRays& r, int w, int h) {
  const double ax = space.ax(w), ay = space.ay(h);
  WorldRay ray;
  for (int k = 0; k < 3; ++k) {
    const double lateral = ax * r.right[k] + ay * r.up[k];
    ray.base[k] = space.perspective ? r.eye[k] : r.eye[k] + lateral;
    ray.dir[k] = space.perspective ? lateral + r.forward[k] : r.forward[k];
  }
  return ray;
}

/// Index of the cell holding p along one axis, walking from the previous one (samples
/// along a ray move monotonically, so this is O(1) per sample).
inline int walk_cell(const double* axis, int cells, double p, int i) {
  while (i + 1 < cells && p >= axis[i + 1]) ++i;
  while (i > 0 && p < axis[i]) --i;
  return i;
}

template <typename T>
inline void load_corners_of(const GridField& field, const T* v, double (&corners)[8]) {
  if (!field.per_node) {
    corners[0] = double(v[0]);
    return;
  }
  const int64_t sx = field.stride[0], sy = field.stride[1], sz = field.stride[2];
  for (int n = 0; n < 8; ++n) corners[n] = double(v[(n & 1 ? sx : 0) + (n & 2 ? sy : 0) + (n & 4 ? sz : 0)]);
}

/// The values at the 8 corners of a cell (x fastest), or the cell's value in [0].
inline void load_corners(const GridBlock& b, const int cell[3], double (&corners)[kMaxChannels][8]) {
  for (int c = 0; c < b.channels; ++c) {
    const GridField& field = b.fields[c];
    const int64_t at = cell[0] * field.stride[0] + cell[1] * field.stride[1] + cell[2] * field.stride[2];
    if (field.single) load_corners_of(field, static_cast<const float*>(field.values) + at, corners[c]);
    else load_corners_of(field, static_cast<const double*>(field.values) + at, corners[c]);
  }
}

/// The per-brick kernel: writes the samples the brick owns inside `rect`.
int64_t sample_brick(const GridBlock& b, const ColumnSpace& space, const WorldRays& rays, const Footprint& fp,
                     const PixelRect& rect, SampleStore& store, const int* ray_end = nullptr) {
  // 1 / cell length per axis, so a sample's weights cost a multiply, not a divide.
  thread_local std::vector<double> inv_length[3];
  for (int a = 0; a < 3; ++a) {
    inv_length[a].resize(b.cells[a]);
    for (int i = 0; i < b.cells[a]; ++i) inv_length[a][i] = 1.0 / (b.axis[a][i + 1] - b.axis[a][i]);
  }
  int64_t written = 0;
  float values[kMaxChannels];
  double corners[kMaxChannels][8];
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a) lo[a] = b.axis[a][0], hi[a] = b.axis[a][b.cells[a]];
  for (int h = rect.y0; h <= rect.y1; ++h)
    for (int w = rect.x0; w <= rect.x1; ++w) {
      const int in_slice = (h % kTileSize) * kTileSize + w % kTileSize;
      const int d_last = ray_end ? std::min(fp.d1, ray_end[in_slice] - 1) : fp.d1;
      if (d_last < fp.d0) continue;  // the ray is done (or its rest is behind geometry)
      const WorldRay ray = world_ray(space, rays, w, h);
      // Depths where the ray is inside the brick's box (the slab test), widened by a
      // sample on each side: the exact per-sample test below decides.
      double z0 = -std::numeric_limits<double>::infinity(), z1 = -z0;
      bool misses = false;
      for (int a = 0; a < 3; ++a) {
        if (ray.dir[a] == 0.0) {
          misses |= ray.base[a] < lo[a] || ray.base[a] > hi[a];
          continue;
        }
        const double inv = 1.0 / ray.dir[a];
        double t0 = (lo[a] - ray.base[a]) * inv, t1 = (hi[a] - ray.base[a]) * inv;
        if (t0 > t1) std::swap(t0, t1);
        z0 = std::max(z0, t0), z1 = std::min(z1, t1);
      }
      if (misses || !(z0 <= z1)) continue;
      const double s_lo = std::max(double(fp.d0), std::floor(space.depth_of(z0)));
      const double s_hi = std::min(double(d_last), std::ceil(space.depth_of(z1)));
      if (s_lo > s_hi) continue;
      const int tile = store.tile_of(w, h);
      int cell[3] = {-1, -1, -1}, loaded[3] = {-1, -1, -1};
      for (int s = int(s_lo), s_last = int(s_hi); s <= s_last;) {
        const int chunk = s / kChunkDepth;
        const int chunk_end = std::min(s_last, chunk * kChunkDepth + kChunkDepth - 1);
        float* brick_memory = nullptr;
        for (; s <= chunk_end; ++s) {
          const double z = space.slice_z(s);
          const double p[3] = {ray.base[0] + z * ray.dir[0], ray.base[1] + z * ray.dir[1], ray.base[2] + z * ray.dir[2]};
          bool inside = true;
          for (int a = 0; a < 3; ++a) inside &= p[a] >= lo[a] && (p[a] < hi[a] || (b.closed_hi[a] && p[a] == hi[a]));
          if (!inside) continue;
          double f[3];
          for (int a = 0; a < 3; ++a) {
            const double* axis = b.axis[a];
            cell[a] = cell[a] < 0 ? std::clamp(int(std::upper_bound(axis, axis + b.cells[a] + 1, p[a]) - axis) - 1, 0,
                                               b.cells[a] - 1)
                                  : walk_cell(axis, b.cells[a], p[a], cell[a]);
            f[a] = std::clamp((p[a] - axis[cell[a]]) * inv_length[a][cell[a]], 0.0, 1.0);
          }
          // Consecutive samples of a ray mostly stay in one cell: its corners are loaded once.
          if (cell[0] != loaded[0] || cell[1] != loaded[1] || cell[2] != loaded[2]) {
            load_corners(b, cell, corners);
            loaded[0] = cell[0], loaded[1] = cell[1], loaded[2] = cell[2];
          }
          for (int c = 0; c < b.channels; ++c) {
            const double* v = corners[c];
            double value = v[0];
            if (b.fields[c].per_node) {
              const double c00 = v[0] + f[0] * (v[1] - v[0]);
              const double c10 = v[2] + f[0] * (v[3] - v[2]);
              const double c01 = v[4] + f[0] * (v[5] - v[4]);
              const double c11 = v[6] + f[0] * (v[7] - v[6]);
              const double c0 = c00 + f[1] * (c10 - c00), c1 = c01 + f[1] * (c11 - c01);
              value = c0 + f[2] * (c1 - c0);
            }
            values[c] = value == value ? float(value) : std::numeric_limits<float>::quiet_NaN();
          }
          if (!brick_memory) brick_memory = store.touch_brick(tile, chunk);
          written += store_sample(brick_memory, (s % kChunkDepth) * kTileSize * kTileSize + in_slice, b.channels,
                                  values);
        }
      }
    }
  return written;
}

void sample_bricks(const std::vector<GridBlock>& bricks, const std::vector<int64_t>& which,
                   const std::vector<Footprint>& fps, const Frame& frame, const WorldRays& rays,
                   const std::vector<char>* tile_mask, SampleStore& store, DirectStats& stats) {
  const ColumnSpace space = column_space(frame);
  SampleCounts counts;
  sample_by_regions(fps, store.tiles_x(), store.tiles_y(), tile_mask, nullptr, counts,
                    [&](int64_t i, const PixelRect& rect, SampleCounts& c) {
                      const int64_t n = sample_brick(bricks[which[i]], space, rays, fps[i], rect, store);
                      c.written += n;
                      return n > 0;
                    });
  stats.samples_written += counts.written;
}

/// Stage-3 items of the direct path: bricks.
class DirectWork : public Stage3Work {
 public:
  DirectWork(std::vector<GridBlock> bricks, const Frame& frame, const WorldRays& rays)
      : bricks_(std::move(bricks)), rays_(rays), space_(column_space(frame)) {
    footprints.resize(bricks_.size());
#pragma omp parallel for schedule(static, 64)
    for (int64_t i = 0; i < int64_t(bricks_.size()); ++i)
      footprints[i] = brick_footprint(bricks_[i], frame, rays_, std::numeric_limits<int64_t>::max());
  }
  bool sample(int64_t i, const PixelRect& rect, int d0, int d1, const int* ray_end, SampleStore& store,
              SampleCounts& counts) const override {
    Footprint fp = footprints[i];
    fp.d0 = d0, fp.d1 = d1;
    const int64_t n = sample_brick(bricks_[i], space_, rays_, fp, rect, store, ray_end);
    counts.written += n;
    return n > 0;
  }

 private:
  std::vector<GridBlock> bricks_;
  WorldRays rays_;
  ColumnSpace space_;
};

}  // namespace

std::unique_ptr<Stage3Work> direct_stage3_work(std::vector<GridBlock> bricks, const Frame& frame,
                                               const WorldRays& rays) {
  return std::make_unique<DirectWork>(std::move(bricks), frame, rays);
}

Footprint brick_footprint(const GridBlock& b, const Frame& frame, const WorldRays& rays,
                          int64_t large_element_samples) {
  double corners[8][3];
  for (int n = 0; n < 8; ++n) {
    double p[3];
    for (int a = 0; a < 3; ++a) p[a] = b.axis[a][(n >> a) & 1 ? b.cells[a] : 0] - rays.eye[a];
    corners[n][0] = p[0] * rays.right[0] + p[1] * rays.right[1] + p[2] * rays.right[2];
    corners[n][1] = p[0] * rays.up[0] + p[1] * rays.up[1] + p[2] * rays.up[2];
    corners[n][2] = p[0] * rays.forward[0] + p[1] * rays.forward[1] + p[2] * rays.forward[2];
  }
  return hull_footprint(corners, 8, frame, large_element_samples);
}

bool brick_transparent(const GridBlock& b, int channel, const TransparentValues& transparent) {
  const GridField& field = b.fields[channel];
  const int extra = field.per_node ? 1 : 0;
  const int n0 = b.cells[0] + extra, n1 = b.cells[1] + extra, n2 = b.cells[2] + extra;
  const int64_t s0 = field.stride[0], s1 = field.stride[1], s2 = field.stride[2];
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (int k = 0; k < n2; ++k)
    for (int j = 0; j < n1; ++j) {
      const int64_t row = k * s2 + j * s1;
      double row_lo = field.at(row), row_hi = row_lo;
      bool nan = false;
      for (int i = 0; i < n0; ++i) {
        const double v = field.at(row + i * s0);
        nan |= v != v;
        row_lo = std::min(row_lo, v), row_hi = std::max(row_hi, v);
      }
      if (nan) return false;  // a NaN sample is counted when composited
      lo = std::min(lo, row_lo), hi = std::max(hi, row_hi);
      // A wider range is transparent only if the narrower one is: stop at the first
      // row that shows (most visible bricks cost a row or two).
      if (!transparent.all_transparent(lo, hi)) return false;
    }
  return true;
}

std::vector<int64_t> direct_stage1(const std::vector<GridBlock>& bricks, const Frame& frame, const WorldRays& rays,
                                   const DirectOptions& options, SampleStore& store, DirectStats& stats) {
  const int64_t n = int64_t(bricks.size());
  std::vector<Footprint> fps(n);
  const bool skip = options.skip_transparent;
  const TransparentValues transparent(options.opacity);
  std::vector<char> is_transparent(n, 0);
#pragma omp parallel for schedule(dynamic, 4)
  for (int64_t i = 0; i < n; ++i) {
    if (skip && brick_transparent(bricks[i], options.opacity_channel, transparent)) {
      is_transparent[i] = 1;
      continue;
    }
    fps[i] = brick_footprint(bricks[i], frame, rays, options.large_element_samples);
  }
  std::vector<int64_t> small, deferred;
  std::vector<Footprint> small_fps;
  for (int64_t i = 0; i < n; ++i) {
    if (is_transparent[i]) ++stats.bricks_transparent;
    else if (fps[i].status == Footprint::Culled || fps[i].lattice_points == 0) ++stats.bricks_culled;
    else if (fps[i].status == Footprint::Large) deferred.push_back(i);
    else small.push_back(i), small_fps.push_back(fps[i]);
  }
  stats.bricks_sampled += int64_t(small.size());
  stats.bricks_deferred += int64_t(deferred.size());
  sample_bricks(bricks, small, small_fps, frame, rays, nullptr, store, stats);
  return deferred;
}

void direct_stage3(const std::vector<GridBlock>& bricks, const Frame& frame, const WorldRays& rays,
                   const std::vector<int32_t>& own_tiles, SampleStore& store, DirectStats& stats) {
  const int64_t n = int64_t(bricks.size());
  std::vector<Footprint> fps(n);
  std::vector<int64_t> all(n);
#pragma omp parallel for schedule(static, 64)
  for (int64_t i = 0; i < n; ++i)
    fps[i] = brick_footprint(bricks[i], frame, rays, std::numeric_limits<int64_t>::max()), all[i] = i;
  const std::vector<char> mask = own_tile_mask(own_tiles, store.num_tiles());
  sample_bricks(bricks, all, fps, frame, rays, mask.empty() ? nullptr : &mask, store, stats);
}

}  // namespace hybridvr
