// Direct sampling of rectilinear grids: a grid block's arrays, stage 1 and stage 3.
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/unique_ptr.h>
#include <nanobind/stl/vector.h>

#include <array>
#include <optional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

#include "common.h"
#include "rectilinear.h"

namespace hybridvr::bindings {

namespace {

using Axis = CArray<double, nb::ndim<1>>;
// Any strides: numpy views (transposes, slices of the user's arrays) cross without copies;
// float64 or float32 (read as they are), nothing else (the caller converts).
using Field3 = nb::ndarray<nb::ro, nb::ndim<3>, nb::device::cpu>;

/// One grid block's arrays as Python hands them over (node coordinates relative to the
/// render's reference point).
struct GridArrays {
  Axis x, y, z;
  std::vector<Field3> fields;
  std::vector<bool> per_node;
  std::array<bool, 3> closed_hi;

  GridBlock block() const {
    GridBlock b;
    const Axis* axes[3] = {&x, &y, &z};
    for (int a = 0; a < 3; ++a) {
      if (axes[a]->shape(0) < 2) throw std::invalid_argument("grid: every axis needs at least 2 nodes");
      b.axis[a] = axes[a]->data();
      b.cells[a] = int(axes[a]->shape(0)) - 1;
      b.closed_hi[a] = closed_hi[a];
    }
    if (fields.empty() || fields.size() > size_t(kMaxChannels) || fields.size() != per_node.size())
      throw std::invalid_argument("grid: need 1 or 2 fields with matching per_node flags");
    b.channels = int(fields.size());
    for (size_t c = 0; c < fields.size(); ++c) {
      for (int a = 0; a < 3; ++a) {
        const size_t want = size_t(b.cells[a]) + (per_node[c] ? 1 : 0);
        if (fields[c].shape(a) != want)
          throw std::invalid_argument("grid: field " + std::to_string(c) + " has " + std::to_string(fields[c].shape(a)) +
                                      " values along axis " + std::to_string(a) + ", expected " + std::to_string(want));
        b.fields[c].stride[a] = fields[c].stride(a);
      }
      const nb::dlpack::dtype dtype = fields[c].dtype();
      if (dtype != nb::dtype<double>() && dtype != nb::dtype<float>())
        throw std::invalid_argument("grid: field " + std::to_string(c) + " must be float64 or float32");
      b.fields[c].values = fields[c].data();
      b.fields[c].single = dtype == nb::dtype<float>();
      b.fields[c].per_node = per_node[c];
    }
    return b;
  }
};

WorldRays rays_from(const CArray<double, nb::shape<4, 3>>& basis) {
  WorldRays r;
  const double* p = basis.data();
  for (int k = 0; k < 3; ++k) r.eye[k] = p[k], r.right[k] = p[3 + k], r.up[k] = p[6 + k], r.forward[k] = p[9 + k];
  return r;
}

nb::dict stats_dict(const DirectStats& s) {
  return counters({{"elements_sampled", s.bricks_sampled}, {"elements_deferred", s.bricks_deferred},
                   {"elements_culled", s.bricks_culled}, {"elements_transparent", s.bricks_transparent},
                   {"samples_written", s.samples_written}});
}

/// The bricks of `grids`: every brick of each grid when `bricks[i]` is None, else the listed ones.
std::vector<GridBlock> selected_bricks(const std::vector<const GridArrays*>& grids,
                                       const std::vector<std::optional<std::vector<int64_t>>>& bricks) {
  if (grids.size() != bricks.size()) throw std::invalid_argument("direct_stage3: one brick list per grid");
  std::vector<GridBlock> out;
  for (size_t g = 0; g < grids.size(); ++g) {
    const std::vector<GridBlock> all = grid_bricks(grids[g]->block());
    if (!bricks[g]) {
      out.insert(out.end(), all.begin(), all.end());
      continue;
    }
    for (int64_t i : *bricks[g]) {
      if (i < 0 || i >= int64_t(all.size()))
        throw std::invalid_argument("direct_stage3: brick index " + std::to_string(i) + " out of range");
      out.push_back(all[i]);
    }
  }
  return out;
}

nb::tuple stage1(SampleStore& store, const GridArrays& grid, const Frame& frame,
                 const CArray<double, nb::shape<4, 3>>& basis, int64_t large_element_samples,
                 const CArray<float, nb::ndim<1>>& opacity_table, std::pair<double, double> opacity_domain,
                 int opacity_channel, bool skip_transparent) {
  const GridBlock whole = grid.block();
  if (opacity_channel < 0 || opacity_channel >= whole.channels)
    throw std::invalid_argument("direct_stage1: opacity_channel " + std::to_string(opacity_channel) +
                                " out of range for " + std::to_string(whole.channels) + " field(s)");
  const std::vector<GridBlock> bricks = grid_bricks(whole);
  const WorldRays rays = rays_from(basis);
  DirectOptions options;
  options.large_element_samples = large_element_samples;
  options.opacity = table_from(opacity_table.data(), opacity_table.size(), opacity_domain, 1);
  options.opacity_channel = opacity_channel;
  options.skip_transparent = skip_transparent;
  DirectStats stats;
  std::vector<int64_t> deferred =
      run_cancellable([&] { return direct_stage1(bricks, frame, rays, options, store, stats); });
  const size_t n = deferred.size();
  return nb::make_tuple(to_numpy(std::move(deferred), {n}), stats_dict(stats));
}

nb::dict stage3(SampleStore& store, const std::vector<const GridArrays*>& grids,
                const std::vector<std::optional<std::vector<int64_t>>>& bricks, const Frame& frame,
                const CArray<double, nb::shape<4, 3>>& basis, const CArray<int32_t, nb::ndim<1>>& tiles) {
  const std::vector<GridBlock> selected = selected_bricks(grids, bricks);
  const WorldRays rays = rays_from(basis);
  std::vector<int32_t> own(tiles.data(), tiles.data() + tiles.size());
  DirectStats stats;
  run_cancellable([&] {
    direct_stage3(selected, frame, rays, own, store, stats);
    return 0;
  });
  return stats_dict(stats);
}

std::unique_ptr<Stage3Work> work(const std::vector<const GridArrays*>& grids,
                                 const std::vector<std::optional<std::vector<int64_t>>>& bricks, const Frame& frame,
                                 const CArray<double, nb::shape<4, 3>>& basis) {
  return direct_stage3_work(selected_bricks(grids, bricks), frame, rays_from(basis));
}

/// Cell ranges (n, 6) int64 [lo_x, hi_x, lo_y, hi_y, lo_z, hi_z) of a grid's bricks.
nb::ndarray<nb::numpy, int64_t> brick_ranges(const GridArrays& grid) {
  const GridBlock whole = grid.block();
  const std::vector<GridBlock> bricks = grid_bricks(whole);
  std::vector<int64_t> out;
  out.reserve(bricks.size() * 6);
  for (const GridBlock& b : bricks)
    for (int a = 0; a < 3; ++a) {
      const int64_t lo = b.axis[a] - whole.axis[a];
      out.push_back(lo), out.push_back(lo + b.cells[a]);
    }
  return to_numpy(std::move(out), {bricks.size(), 6});
}

nb::ndarray<nb::numpy, int64_t> footprints(const GridArrays& grid, const Frame& frame,
                                           const CArray<double, nb::shape<4, 3>>& basis, const std::vector<int64_t>& which) {
  const std::vector<GridBlock> bricks = grid_bricks(grid.block());
  const WorldRays rays = rays_from(basis);
  for (int64_t b : which)
    if (b < 0 || b >= int64_t(bricks.size()))
      throw std::invalid_argument("brick_footprints: brick index " + std::to_string(b) + " out of range");
  return footprint_rows(which.size(), [&](int64_t i) {
    return brick_footprint(bricks[which[i]], frame, rays, std::numeric_limits<int64_t>::max());
  });
}

}  // namespace

void bind_rectilinear(nb::module_& m) {
  nb::class_<GridArrays>(m, "GridArrays", "One rectilinear grid block's arrays for the direct sampler.")
      .def(nb::init<Axis, Axis, Axis, std::vector<Field3>, std::vector<bool>, std::array<bool, 3>>(), nb::arg("x"),
           nb::arg("y"), nb::arg("z"), nb::arg("fields"), nb::arg("per_node"), nb::arg("closed_hi"))
      .def_prop_ro("cells", [](const GridArrays& g) {
        const GridBlock b = g.block();
        return std::array<int, 3>{b.cells[0], b.cells[1], b.cells[2]};
      });
  m.def("direct_stage1", &stage1, nb::arg("store"), nb::arg("grid"), nb::arg("frame"), nb::arg("basis"),
        nb::arg("large_element_samples"), nb::arg("opacity_table"), nb::arg("opacity_domain"),
        nb::arg("opacity_channel"), nb::kw_only(), nb::arg("skip_transparent") = false,
        "Stage 1: samples the grid's small bricks; returns (deferred brick indices, stats). basis (4, 3): eye, "
        "right, up, forward, relative to the grid's reference point. With skip_transparent, bricks whose "
        "opacity-channel values (every node their cells interpolate, ghost nodes included) all map to zero "
        "opacity are neither sampled nor deferred (stats['elements_transparent']): the picture is the same bits.");
  m.def("direct_stage3", &stage3, nb::arg("store"), nb::arg("grids"), nb::arg("bricks"), nb::arg("frame"),
        nb::arg("basis"), nb::arg("tiles"),
        "Stage 3: samples the listed bricks of each grid (None: all of it) over the listed tiles only.");
  m.def("direct_work", &work, nb::arg("grids"), nb::arg("bricks"), nb::arg("frame"), nb::arg("basis"),
        nb::keep_alive<0, 1>(), "The listed bricks of each grid (None: all) as stage-3 work for stage3_composite([...], ...).");
  m.def("grid_brick_ranges", &brick_ranges, nb::arg("grid"), "Cell ranges (n, 6) of the grid's bricks.");
  m.def("brick_footprints", &footprints, nb::arg("grid"), nb::arg("frame"), nb::arg("basis"), nb::arg("bricks"),
        "Screen footprints (n, 7) int64 of the listed bricks, as element_footprints.");
}

}  // namespace hybridvr::bindings
