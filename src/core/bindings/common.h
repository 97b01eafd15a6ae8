// Shared helpers of the thin nanobind layer: array aliases, tables, cancellation.
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <csignal>
#include <cstdint>
#include <initializer_list>
#include <utility>
#include <vector>

#include "cancel.h"
#include "footprint.h"
#include "frame.h"
#include "mesh_view.h"

namespace hybridvr::bindings {

namespace nb = nanobind;

template <class T, class... Shape>
using CArray = nb::ndarray<const T, nb::c_contig, nb::device::cpu, Shape...>;
using Points = CArray<double, nb::shape<-1, 3>>;
using Int64s = CArray<int64_t, nb::ndim<1>>;
using Doubles = CArray<double, nb::ndim<1>>;

void bind_frame(nb::module_& m);
void bind_store(nb::module_& m);
void bind_raster(nb::module_& m);
void bind_composite(nb::module_& m);
void bind_rectilinear(nb::module_& m);
void bind_kernel(nb::module_& m);
void bind_probe(nb::module_& m);

/// A transfer-function table over [domain[0], domain[1]].
inline Table1D table_from(const float* entries, size_t count, std::pair<double, double> domain, int stride) {
  return Table1D(entries, int(count / stride), stride, domain.first, domain.second);
}

/// Runs f() without the GIL, with Ctrl-C / SIGTERM turned into a cancel flag the core
/// polls; afterwards a SIGINT becomes KeyboardInterrupt, a SIGTERM is re-raised (so the
/// process ends as the signal asks) and a request_cancel() becomes
/// hybridvr.errors.RenderCancelled (and is cleared). f must return a value.
template <class F>
auto run_cancellable(F&& f) {
  int received = 0;
  auto result = [&] {
    nb::gil_scoped_release release;
    CancelScope scope;
    auto r = f();
    received = scope.received();
    return r;
  }();
  if (received == SIGTERM) std::raise(SIGTERM);
  if (received == kCancelRequested) {
    clear_cancel_request();
    nb::object cancelled = nb::module_::import_("hybridvr.errors").attr("RenderCancelled");
    PyErr_SetString(cancelled.ptr(), "the render was cancelled (request_cancel)");
    throw nb::python_error();
  }
  if (received) {
    PyErr_SetNone(PyExc_KeyboardInterrupt);
    throw nb::python_error();
  }
  return result;
}

/// Footprints (n, 7) int64 [x0, x1, y0, y1, d0, d1, lattice points] of n items,
/// footprint_of(i) computing item i's (in parallel, without the GIL).
template <class F>
auto footprint_rows(size_t n, F&& footprint_of);

/// Footprints from n rows [x0, x1, y0, y1, d0, d1, lattice points] (footprint_rows'
/// layout); a row with points is Large (a deferred item), one without Culled.
inline std::vector<Footprint> footprints_from_rows(const int64_t* rows, size_t n) {
  std::vector<Footprint> out(n);
  for (size_t i = 0; i < n; ++i) {
    const int64_t* r = rows + 7 * i;
    out[i] = Footprint{int32_t(r[0]), int32_t(r[1]), int32_t(r[2]), int32_t(r[3]), int32_t(r[4]), int32_t(r[5]), r[6],
                       r[6] > 0 ? Footprint::Large : Footprint::Culled};
  }
  return out;
}

/// A dict of a core call's named counters (its stats), in the order given.
inline nb::dict counters(std::initializer_list<std::pair<const char*, int64_t>> named) {
  nb::dict d;
  for (const auto& [name, value] : named) d[name] = value;
  return d;
}

/// Wraps a std::vector in a numpy array that owns it.
template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& v, std::initializer_list<size_t> shape) {
  auto* owned = new std::vector<T>(std::move(v));
  nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), shape, owner);
}

template <class F>
auto footprint_rows(size_t n, F&& footprint_of) {
  std::vector<int64_t> out(n * 7);
  {
    nb::gil_scoped_release release;
#pragma omp parallel for schedule(static, 4096) if (int64_t(n) > kParallelFootprints)
    for (int64_t i = 0; i < int64_t(n); ++i) {
      const Footprint fp = footprint_of(i);
      int64_t* row = out.data() + 7 * i;
      row[0] = fp.x0, row[1] = fp.x1, row[2] = fp.y0, row[3] = fp.y1, row[4] = fp.d0, row[5] = fp.d1;
      row[6] = fp.lattice_points;
    }
  }
  return to_numpy(std::move(out), {n, 7});
}

}  // namespace hybridvr::bindings
