// SampleStore: the sparse sample field F.
#include <nanobind/stl/pair.h>
#include <nanobind/stl/tuple.h>

#include <stdexcept>
#include <string>

#include "common.h"
#include "sample_store.h"

namespace hybridvr::bindings {

namespace {

/// Every stored sample as (K, 3) int32 (w, h, s) and (K, channels) float32 values.
nb::tuple sample_list(const SampleStore& store) {
  std::vector<int32_t> where;
  std::vector<float> values;
  const int c = store.channels();
  for (int tile = 0; tile < store.num_tiles(); ++tile) {
    const int tx0 = (tile % store.tiles_x()) * kTileSize, ty0 = (tile / store.tiles_x()) * kTileSize;
    for (int chunk = 0; chunk < store.chunks(); ++chunk) {
      const float* b = store.brick(tile, chunk);
      if (!b) continue;
      for (int d = 0; d < kChunkDepth; ++d)
        for (int y = 0; y < kTileSize; ++y)
          for (int x = 0; x < kTileSize; ++x) {
            const int offset = SampleStore::offset_in_brick(x, y, d);
            if (is_empty(b[offset])) continue;
            where.insert(where.end(), {tx0 + x, ty0 + y, chunk * kChunkDepth + d});
            for (int k = 0; k < c; ++k) values.push_back(b[offset + k * kBrickSamples]);
          }
    }
  }
  const size_t n = where.size() / 3;
  return nb::make_tuple(to_numpy(std::move(where), {n, 3}), to_numpy(std::move(values), {n, size_t(c)}));
}

/// The (item, unit) pairs of every unit x unit pixel block (units_x a row) each
/// footprint's box overlaps, in item order (see hybridvr._scheme.footprint_tiles).
nb::tuple footprint_units(const CArray<int64_t, nb::shape<-1, 7>>& footprints, int64_t units_x, int64_t unit) {
  if (unit < 1 || units_x < 1) throw std::invalid_argument("footprint_units: unit and units_x must be >= 1");
  const int64_t n = int64_t(footprints.shape(0));
  const int64_t* fp = footprints.data();
  std::vector<int64_t> items, units;
  {
    nb::gil_scoped_release release;
    items.reserve(size_t(n)), units.reserve(size_t(n));
    for (int64_t i = 0; i < n; ++i) {
      const int64_t* f = fp + 7 * i;
      if (f[0] > f[1] || f[2] > f[3]) continue;  // an empty box (culled item)
      for (int64_t uy = f[2] / unit; uy <= f[3] / unit; ++uy)
        for (int64_t ux = f[0] / unit; ux <= f[1] / unit; ++ux) items.push_back(i), units.push_back(uy * units_x + ux);
    }
  }
  const size_t m = items.size();
  return nb::make_tuple(to_numpy(std::move(items), {m}), to_numpy(std::move(units), {m}));
}

nb::tuple extract(const SampleStore& store, const CArray<int32_t, nb::ndim<1>>& tiles) {
  std::vector<int32_t> list(tiles.data(), tiles.data() + tiles.size());
  std::vector<int64_t> runs, cand_ints;
  std::vector<float> values, cand_floats;
  std::vector<Candidate> candidates;
  store.extract(list, runs, values, candidates);
  for (const Candidate& c : candidates) {
    cand_ints.insert(cand_ints.end(), {c.pixel, c.depth, c.element_id});
    cand_floats.insert(cand_floats.end(), {c.opacity, c.values[0], c.values[1]});
  }
  const size_t nr = runs.size() / 3, nc = candidates.size();
  return nb::make_tuple(to_numpy(std::move(runs), {nr, 3}), to_numpy(std::move(values), {values.size()}),
                        to_numpy(std::move(cand_ints), {nc, 3}), to_numpy(std::move(cand_floats), {nc, 3}));
}

int64_t merge(SampleStore& store, const CArray<int64_t, nb::shape<-1, 3>>& runs, const CArray<float, nb::ndim<1>>& values,
              const CArray<int64_t, nb::shape<-1, 3>>& cand_ints, const CArray<float, nb::shape<-1, 3>>& cand_floats) {
  int64_t total = 0;
  for (size_t r = 0; r < runs.shape(0); ++r) total += runs.data()[3 * r + 2];
  if (total * store.channels() != int64_t(values.size()))
    throw std::invalid_argument("merge: values has " + std::to_string(values.size()) + " floats, runs need " +
                                std::to_string(total * store.channels()));
  if (cand_ints.shape(0) != cand_floats.shape(0)) throw std::invalid_argument("merge: candidate arrays differ in length");
  if (store.additive() && cand_ints.shape(0) > 0)
    throw std::invalid_argument("merge: an additive store takes no nearest-rule candidates");
  std::vector<Candidate> candidates(cand_ints.shape(0));
  for (size_t i = 0; i < candidates.size(); ++i) {
    const int64_t* ci = cand_ints.data() + 3 * i;
    const float* cf = cand_floats.data() + 3 * i;
    candidates[i] = Candidate{ci[0], int32_t(ci[1]), cf[0], ci[2], {cf[1], cf[2]}};
  }
  nb::gil_scoped_release release;
  return store.merge(runs.data(), int64_t(runs.shape(0)), values.data(), candidates.data(), int64_t(candidates.size()));
}

}  // namespace

void bind_store(nb::module_& m) {
  nb::class_<SampleStore>(m, "SampleStore", "Sparse W x H x S sample field, bricks allocated on first touch.")
      .def(nb::init<int, int, int, int, bool>(), nb::arg("width"), nb::arg("height"), nb::arg("samples"),
           nb::arg("channels") = 1, nb::arg("additive") = false,
           "additive: writes and merges add into written slots (kernel totals; channels up to 3).")
      .def_prop_ro("width", &SampleStore::width)
      .def_prop_ro("height", &SampleStore::height)
      .def_prop_ro("samples", &SampleStore::samples)
      .def_prop_ro("channels", &SampleStore::channels)
      .def_prop_ro("additive", &SampleStore::additive)
      .def_prop_ro("num_tiles", &SampleStore::num_tiles)
      .def_prop_ro("tiles_x", &SampleStore::tiles_x)
      .def_prop_ro("tiles_y", &SampleStore::tiles_y)
      .def_prop_ro("bytes", &SampleStore::bytes)
      .def_prop_ro("peak_bytes", &SampleStore::peak_bytes)
      .def_prop_ro("num_candidates", [](const SampleStore& s) { return int64_t(s.candidates().size()); })
      .def_prop_ro("overlapping_writes", &SampleStore::overlapping_writes)
      .def("count_samples", &SampleStore::count_samples, "Number of samples written.")
      .def("tile_sample_counts", [](const SampleStore& s, int unit) {
        std::vector<int64_t> counts = s.tile_sample_counts(unit);
        const size_t n = counts.size();
        return to_numpy(std::move(counts), {n});
      }, nb::arg("unit") = kTileSize,
      "Samples written per unit x unit pixel block (default: per tile), int64, row-major "
      "(block = by * ceil(width / unit) + bx); unit must divide TILE_SIZE.")
      .def("resolve_candidates", &SampleStore::resolve_candidates, nb::call_guard<nb::gil_scoped_release>(),
           "Applies the nearest-rule candidates; returns the samples they filled.")
      .def("sample_list", &sample_list, "Every sample as ((K, 3) int32 w, h, s; (K, channels) float32 values).")
      .def("extract", &extract, nb::arg("tiles"),
           "Samples of `tiles` as runs (R, 3) int64 (pixel, first slice, count), values float32, and the "
           "nearest-rule candidates as (C, 3) int64 (pixel, slice, element id) and (C, 3) float32 (opacity, v0, v1).")
      .def("merge", &merge, nb::arg("runs"), nb::arg("values"), nb::arg("candidate_ints"), nb::arg("candidate_floats"),
           "Writes buffers made by extract(); returns the samples newly filled.")
      .def("release", [](SampleStore& s, const CArray<int32_t, nb::ndim<1>>& tiles) {
        s.release(std::vector<int32_t>(tiles.data(), tiles.data() + tiles.size()));
      }, nb::arg("tiles"), "Frees the bricks of `tiles`.");
  m.def("footprint_units", &footprint_units, nb::arg("footprints"), nb::arg("units_x"), nb::arg("unit"),
        "(item, unit) int64 arrays: every unit x unit pixel block each footprint (n, 7) box overlaps, "
        "item by item (units row-major, units_x a row).");
  m.attr("TILE_SIZE") = kTileSize;
  m.attr("QUARTER_SIZE") = kQuarterSize;
  m.attr("CHUNK_DEPTH") = kChunkDepth;
  m.attr("SAMPLE_BYTES") = kSampleBytes;
}

}  // namespace hybridvr::bindings
