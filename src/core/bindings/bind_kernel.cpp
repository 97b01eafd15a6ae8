// The kernel-based sampler: points, stage 1, stage 3, footprints and w(0).
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

#include <nanobind/stl/unique_ptr.h>

#include "common.h"
#include "kernel.h"

namespace hybridvr::bindings {

namespace {

/// The arrays of one set of kernel points as Python hands them over (Python validated
/// the values; this re-checks what would crash).
struct KernelArrays {
  Points centers;
  Doubles radii;
  std::vector<Doubles> values;
  std::vector<double> offsets;

  KernelArrays(Points c, Doubles r, std::vector<Doubles> v, std::vector<double> o)
      : centers(std::move(c)), radii(std::move(r)), values(std::move(v)), offsets(std::move(o)) {
    const size_t n = centers.shape(0);
    if (radii.shape(0) != n)
      throw std::invalid_argument("KernelPoints: radii has " + std::to_string(radii.shape(0)) + " entries, expected " +
                                  std::to_string(n) + " (one per center)");
    if (values.empty() || values.size() > size_t(kMaxChannels))
      throw std::invalid_argument("KernelPoints: " + std::to_string(values.size()) + " value channels, expected 1 or 2");
    for (size_t c = 0; c < values.size(); ++c)
      if (values[c].shape(0) != n)
        throw std::invalid_argument("KernelPoints: values[" + std::to_string(c) + "] has " +
                                    std::to_string(values[c].shape(0)) + " entries, expected " + std::to_string(n) +
                                    " (one per center)");
    if (offsets.size() != values.size())
      throw std::invalid_argument("KernelPoints: " + std::to_string(offsets.size()) + " offsets for " +
                                  std::to_string(values.size()) + " value channels");
  }

  KernelPoints view() const {
    KernelPoints p;
    p.centers = centers.data();
    p.radii = radii.data();
    p.n = int64_t(centers.shape(0));
    p.num_channels = int(values.size());
    for (size_t c = 0; c < values.size(); ++c) p.values[c] = values[c].data(), p.offsets[c] = offsets[c];
    return p;
  }
};

std::string show(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.17g", v);
  return buffer;
}

void check_min_radius(double min_radius) {
  if (!std::isfinite(min_radius))
    throw std::invalid_argument("min_radius = " + show(min_radius) + ", expected a finite number (< 0: the default)");
}

KernelOptions options_from(const std::string& kernel, double epsilon, double min_radius, int64_t large_element_samples) {
  KernelOptions o;
  if (!parse_kernel_weight(kernel, o.weight))
    throw std::invalid_argument("kernel = '" + kernel + "', expected 'paper', 'inverse_square' or 'wendland'");
  if (!(epsilon > 0.0) || !std::isfinite(epsilon))
    throw std::invalid_argument("epsilon = " + show(epsilon) + ", expected a finite number > 0");
  check_min_radius(min_radius);
  o.epsilon = epsilon, o.min_radius = min_radius, o.large_element_samples = large_element_samples;
  return o;
}

std::vector<int64_t> checked_items(const Int64s& items, const KernelPoints& points, const char* where) {
  std::vector<int64_t> list(items.data(), items.data() + items.size());
  for (size_t k = 0; k < list.size(); ++k)
    if (list[k] < 0 || list[k] >= points.n)
      throw std::invalid_argument(std::string(where) + ": items[" + std::to_string(k) + "] = " +
                                  std::to_string(list[k]) + ", expected 0 <= index < " + std::to_string(points.n));
  return list;
}

nb::dict stats_dict(const KernelStats& s) {
  return counters({{"samples_written", s.samples_written}, {"kernel_updates", s.kernel_updates},
                   {"elements_sampled", s.elements_sampled}, {"elements_deferred", s.elements_deferred},
                   {"elements_culled", s.elements_culled}});
}

nb::tuple stage1(SampleStore& store, const KernelArrays& points, const Frame& frame, const std::string& kernel,
                 double epsilon, double min_radius, int64_t large_element_samples) {
  const KernelPoints view = points.view();
  const KernelOptions options = options_from(kernel, epsilon, min_radius, large_element_samples);
  KernelStats stats;
  std::vector<int64_t> deferred = run_cancellable([&] { return kernel_stage1(view, frame, options, store, stats); });
  const size_t n = deferred.size();
  return nb::make_tuple(to_numpy(std::move(deferred), {n}), stats_dict(stats));
}

nb::dict stage3(SampleStore& store, const KernelArrays& points, const Frame& frame, const Int64s& items,
                const CArray<int32_t, nb::ndim<1>>& tiles, const std::string& kernel, double epsilon, double min_radius) {
  const KernelPoints view = points.view();
  const KernelOptions options = options_from(kernel, epsilon, min_radius, 0);
  const std::vector<int64_t> list = checked_items(items, view, "kernel_stage3");
  std::vector<int32_t> own(tiles.data(), tiles.data() + tiles.size());
  KernelStats stats;
  run_cancellable([&] {
    kernel_stage3(view, frame, options, list, own, store, stats);
    return 0;
  });
  return stats_dict(stats);
}

std::unique_ptr<Stage3Work> work(const KernelArrays& points, const Frame& frame, const Int64s& items,
                                 const std::string& kernel, double epsilon, double min_radius) {
  const KernelPoints view = points.view();
  const KernelOptions options = options_from(kernel, epsilon, min_radius, 0);
  return kernel_stage3_work(view, frame, options, checked_items(items, view, "kernel_work"));
}

nb::ndarray<nb::numpy, int64_t> footprints(const KernelArrays& points, const Frame& frame, const Int64s& items,
                                           double min_radius) {
  const KernelPoints view = points.view();
  check_min_radius(min_radius);
  const std::vector<int64_t> list = checked_items(items, view, "kernel_footprints");
  return footprint_rows(list.size(), [&](int64_t k) {
    return kernel_footprint(view, list[k], frame, min_radius, std::numeric_limits<int64_t>::max());
  });
}

nb::ndarray<nb::numpy, double> radii(const KernelArrays& points, const Frame& frame, const Int64s& items,
                                     double min_radius) {
  check_min_radius(min_radius);
  const KernelPoints view = points.view();
  std::vector<double> out;
  for (int64_t i : checked_items(items, view, "kernel_radii")) out.push_back(kernel_radius(view, i, frame, min_radius));
  const size_t n = out.size();
  return to_numpy(std::move(out), {n});
}

double weight_at_zero(const std::string& kernel, double epsilon) {
  const KernelOptions o = options_from(kernel, epsilon, 0.0, 0);
  return kernel_weight(o.weight, 0.0, o.epsilon);
}

}  // namespace

void bind_kernel(nb::module_& m) {
  nb::class_<KernelArrays>(m, "KernelPoints", "Kernel points: camera-space centers, radii R_max and value channels.")
      .def(nb::init<Points, Doubles, std::vector<Doubles>, std::vector<double>>(), nb::arg("centers"),
           nb::arg("radii"), nb::arg("values"), nb::arg("offsets"),
           "centers (n, 3) float64 camera space; radii (n,) float64 world units; values: 1 or 2 (n,) float64 "
           "arrays; offsets: one float per value channel, subtracted before accumulating.")
      .def_prop_ro("size", [](const KernelArrays& a) { return int64_t(a.centers.shape(0)); })
      .def_prop_ro("channels", [](const KernelArrays& a) { return int(a.values.size()); });
  m.def("kernel_stage1", &stage1, nb::arg("store"), nb::arg("points"), nb::arg("frame"), nb::arg("kernel"),
        nb::arg("epsilon"), nb::arg("min_radius"), nb::arg("large_element_samples"),
        "Stage 1: adds the small points' kernels to an additive store; returns (deferred (n,) int64 indices, stats).");
  m.def("kernel_stage3", &stage3, nb::arg("store"), nb::arg("points"), nb::arg("frame"), nb::arg("items"),
        nb::arg("tiles"), nb::arg("kernel"), nb::arg("epsilon"), nb::arg("min_radius"),
        "Stage 3: adds the kernels of points `items` over the listed tiles only; returns stats.");
  m.def("kernel_work", &work, nb::arg("points"), nb::arg("frame"), nb::arg("items"), nb::arg("kernel"),
        nb::arg("epsilon"), nb::arg("min_radius"), nb::keep_alive<0, 1>(),
        "Points `items` as stage-3 work for stage3_composite([...], ...).");
  m.def("kernel_footprints", &footprints, nb::arg("points"), nb::arg("frame"), nb::arg("items"), nb::arg("min_radius"),
        "Screen footprints (n, 7) int64 of the points' kernel spheres: x0, x1, y0, y1, d0, d1, lattice points.");
  m.def("kernel_radii", &radii, nb::arg("points"), nb::arg("frame"), nb::arg("items"), nb::arg("min_radius"),
        "Kernel radii (n,) float64 of the points `items` as the sampler uses them: the radius, floored at "
        "min_radius (< 0: kernel_min_radius, 1.5 sample spacings at the point's depth).");
  m.def("kernel_weight_at_zero", &weight_at_zero, nb::arg("kernel"), nb::arg("epsilon"),
        "w(0) of a weight function (the boundary fade is relative to it).");
}

}  // namespace hybridvr::bindings
