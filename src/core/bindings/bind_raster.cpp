// The 3D rasterization sampler: stage 1, stage 3, and the single-tet test hook.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/unique_ptr.h>
#include <nanobind/stl/vector.h>

#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "common.h"
#include "cells/geometry.h"
#include "exact.h"
#include "rasterize.h"

namespace hybridvr::bindings {

namespace {

/// The arrays of one mesh piece as Python hands them over (already validated there).
struct MeshArrays {
  Points camera_points, world_points;
  Int64s connectivity, offsets;
  CArray<uint8_t, nb::ndim<1>> cell_types;
  std::vector<Doubles> fields;
  std::vector<bool> per_node;

  MeshView view(int64_t first_global_id) const {
    MeshView m;
    m.points = camera_points.data();
    m.world_points = world_points.data();
    m.num_points = int64_t(camera_points.shape(0));
    m.connectivity = connectivity.data();
    m.offsets = offsets.data();
    m.cell_types = cell_types.data();
    m.num_cells = int64_t(cell_types.shape(0));
    if (fields.empty() || fields.size() > size_t(kMaxChannels) || fields.size() != per_node.size())
      throw std::invalid_argument("rasterize: need 1 or 2 fields with matching per_node flags");
    m.num_channels = int(fields.size());
    for (size_t c = 0; c < fields.size(); ++c) {
      const size_t want = per_node[c] ? size_t(m.num_points) : size_t(m.num_cells);
      if (fields[c].shape(0) != want)
        throw std::invalid_argument("rasterize: field " + std::to_string(c) + " has " +
                                    std::to_string(fields[c].shape(0)) + " values, expected " + std::to_string(want));
      m.fields[c] = FieldView{fields[c].data(), per_node[c]};
    }
    if (world_points.shape(0) != camera_points.shape(0) || offsets.shape(0) != cell_types.shape(0) + 1)
      throw std::invalid_argument("rasterize: inconsistent mesh array lengths");
    return m;
  }
};

nb::dict stats_dict(const RasterStats& s) {
  return counters({{"elements_sampled", s.elements_sampled}, {"elements_deferred", s.elements_deferred},
                   {"elements_culled", s.elements_culled}, {"elements_transparent", s.elements_transparent},
                   {"elements_skipped_degenerate", s.elements_skipped_degenerate},
                   {"elements_unsupported", s.elements_unsupported}, {"samples_written", s.samples_written},
                   {"overlapping_writes", s.overlapping_writes}, {"nearest_candidates", s.nearest_candidates}});
}

std::vector<int64_t> checked_elements(const Int64s& elements, const MeshView& view, const char* where) {
  std::vector<int64_t> list(elements.data(), elements.data() + elements.size());
  for (int64_t e : list)
    if (e < 0 || e >= view.num_cells)
      throw std::invalid_argument(std::string(where) + ": element index " + std::to_string(e) + " out of range");
  return list;
}

RasterOptions options_from(int64_t large_element_samples, bool nearest, const CArray<float, nb::ndim<1>>& opacity_table,
                           std::pair<double, double> opacity_domain, int opacity_channel) {
  RasterOptions options;
  options.large_element_samples = large_element_samples;
  options.nearest = nearest;
  options.opacity = table_from(opacity_table.data(), opacity_table.size(), opacity_domain, 1);
  options.opacity_channel = opacity_channel;
  return options;
}

nb::tuple stage1(SampleStore& store, const MeshArrays& mesh, const Frame& frame, int64_t large_element_samples,
                 bool nearest, const CArray<float, nb::ndim<1>>& opacity_table, std::pair<double, double> opacity_domain,
                 int opacity_channel, int64_t first_global_id, bool skip_transparent) {
  const MeshView view = mesh.view(first_global_id);
  RasterOptions options = options_from(large_element_samples, nearest, opacity_table, opacity_domain, opacity_channel);
  options.skip_transparent = skip_transparent;
  RasterStats stats;
  std::vector<Footprint> fps;
  std::vector<int64_t> deferred =
      run_cancellable([&] { return rasterize_stage1(view, frame, options, store, stats, &fps); });
  const size_t n = deferred.size();
  return nb::make_tuple(to_numpy(std::move(deferred), {n}), stats_dict(stats),
                        footprint_rows(n, [&](int64_t i) { return fps[i]; }));
}

nb::tuple stage3(SampleStore& store, const MeshArrays& mesh, const Frame& frame, const Int64s& elements,
                 const CArray<int32_t, nb::ndim<1>>& tiles) {
  const MeshView view = mesh.view(0);
  const std::vector<int64_t> list = checked_elements(elements, view, "rasterize_stage3");
  std::vector<int32_t> own(tiles.data(), tiles.data() + tiles.size());
  RasterStats stats;
  std::vector<uint8_t> wrote = run_cancellable([&] { return rasterize_stage3(view, frame, list, own, store, stats); });
  const size_t n = wrote.size();
  return nb::make_tuple(to_numpy(std::move(wrote), {n}), stats_dict(stats));
}

std::unique_ptr<Stage3Work> work(const MeshArrays& mesh, const Frame& frame, const Int64s& elements,
                                 std::optional<CArray<int64_t, nb::shape<-1, 7>>> footprints) {
  const MeshView view = mesh.view(0);
  std::vector<int64_t> list = checked_elements(elements, view, "raster_work");
  std::vector<Footprint> given;
  if (footprints) {
    if (footprints->shape(0) != list.size())
      throw std::invalid_argument("raster_work: footprints must have one row per element");
    given = footprints_from_rows(footprints->data(), list.size());
  }
  return raster_stage3_work(view, frame, std::move(list), std::move(given));
}

nb::dict nearest(SampleStore& store, const MeshArrays& mesh, const Frame& frame, const Int64s& elements,
                 const CArray<float, nb::ndim<1>>& opacity_table, std::pair<double, double> opacity_domain,
                 int opacity_channel, int64_t first_global_id) {
  const MeshView view = mesh.view(first_global_id);
  const std::vector<int64_t> list = checked_elements(elements, view, "add_nearest_candidates");
  const RasterOptions options = options_from(0, true, opacity_table, opacity_domain, opacity_channel);
  RasterStats stats;
  add_nearest_candidates(view, frame, list, options, store, stats);
  return stats_dict(stats);
}

nb::ndarray<nb::numpy, int32_t> screen_tet(const CArray<double, nb::shape<4, 3>>& vertices) {
  double v[4][3];
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) v[i][k] = vertices.data()[3 * i + k];
  std::vector<int32_t> out = rasterize_screen_tet(v);
  const size_t n = out.size() / 3;
  return to_numpy(std::move(out), {n, 3});
}

nb::ndarray<nb::numpy, int64_t> footprints(const MeshArrays& mesh, const Frame& frame, const Int64s& elements) {
  const MeshView view = mesh.view(0);
  const std::vector<int64_t> list = checked_elements(elements, view, "element_footprints");
  return footprint_rows(list.size(), [&](int64_t i) {
    return element_footprint(view, frame, list[i], std::numeric_limits<int64_t>::max());
  });
}

nb::tuple element_tets_of(const MeshArrays& mesh, const Int64s& elements, int channel) {
  const MeshView view = mesh.view(0);
  if (channel < 0 || channel >= view.num_channels)
    throw std::invalid_argument("element_tets: channel " + std::to_string(channel) + ", expected 0 <= channel < " +
                                std::to_string(view.num_channels));
  const std::vector<int64_t> list = checked_elements(elements, view, "element_tets");
  ElementTetList tets = element_tets(view, list, channel);
  const size_t m = tets.owner.size();
  return nb::make_tuple(to_numpy(std::move(tets.owner), {m}), to_numpy(std::move(tets.corners), {m, 4, 3}),
                        to_numpy(std::move(tets.values), {m, 4}));
}

int orient3d_sign(const CArray<double, nb::shape<4, 3>>& points) {
  const double* p = points.data();
  return exact::orient3d_sign(p, p + 3, p + 6, p + 9, tet_volume6(p, p + 3, p + 6, p + 9));
}

}  // namespace

void bind_raster(nb::module_& m) {
  nb::class_<MeshArrays>(m, "MeshArrays", "One mesh piece's arrays for the rasterizer (camera and world points).")
      .def(nb::init<Points, Points, Int64s, Int64s, CArray<uint8_t, nb::ndim<1>>, std::vector<Doubles>, std::vector<bool>>(),
           nb::arg("camera_points"), nb::arg("world_points"), nb::arg("connectivity"), nb::arg("offsets"),
           nb::arg("cell_types"), nb::arg("fields"), nb::arg("per_node"));
  m.def("rasterize_stage1", &stage1, nb::arg("store"), nb::arg("mesh"), nb::arg("frame"),
        nb::arg("large_element_samples"), nb::arg("nearest"), nb::arg("opacity_table"), nb::arg("opacity_domain"),
        nb::arg("opacity_channel"), nb::arg("first_global_id"), nb::kw_only(), nb::arg("skip_transparent") = false,
        "Stage 1: samples small elements into store; returns (deferred element indices, stats, their "
        "footprints (n, 7) as element_footprints gives them). With skip_transparent (and not nearest), elements "
        "whose opacity-channel values all map to zero opacity are neither sampled nor deferred "
        "(stats['elements_transparent']): the picture is the same bits.");
  m.def("rasterize_stage3", &stage3, nb::arg("store"), nb::arg("mesh"), nb::arg("frame"), nb::arg("elements"),
        nb::arg("tiles"),
        "Stage 3: samples `elements` over the listed tiles only; returns (wrote (n,) uint8 per element, stats).");
  m.def("raster_work", &work, nb::arg("mesh"), nb::arg("frame"), nb::arg("elements"),
        nb::arg("footprints").none() = nb::none(), nb::keep_alive<0, 1>(),
        "Elements of `mesh` as stage-3 work for stage3_composite([...], ...); `footprints` (n, 7), as "
        "rasterize_stage1 returns them for its deferred elements, saves computing them again.");
  m.def("add_nearest_candidates", &nearest, nb::arg("store"), nb::arg("mesh"), nb::arg("frame"), nb::arg("elements"),
        nb::arg("opacity_table"), nb::arg("opacity_domain"), nb::arg("opacity_channel"), nb::arg("first_global_id"),
        "Adds nearest-rule candidates for `elements` (elements that contain no sample).");
  m.def("element_footprints", &footprints, nb::arg("mesh"), nb::arg("frame"), nb::arg("elements"),
        "Screen footprints (n, 7) int64: x0, x1, y0, y1, d0, d1 (inclusive lattice ranges) and lattice points.");
  m.def("element_tets", &element_tets_of, nb::arg("mesh"), nb::arg("elements"), nb::arg("channel"),
        "The tets the rasterizer cuts `elements` into: (owner (m,) int64 position in elements, corners (m, 4, 3) "
        "camera space, values (m, 4) of field `channel` at the corners).");
  m.def("orient3d_sign", &orient3d_sign, nb::arg("points"),
        "Exact sign of (b - a) . ((c - a) x (d - a)) for points (4, 3) = a, b, c, d (test hook).");
  m.def("rasterize_screen_tet", &screen_tet, nb::arg("vertices"),
        "Lattice points (K, 3) int32 (x, y, d) owned by a tetrahedron given in screen space.");
}

}  // namespace hybridvr::bindings
