// Probe rays of the image partition (see probe.h).
#include <stdexcept>

#include <nanobind/stl/pair.h>

#include "classify.h"
#include "common.h"
#include "probe.h"

namespace hybridvr::bindings {

namespace {

using Out = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

void probe(const CArray<double, nb::shape<3, 4, -1>>& xyz, const CArray<double, nb::ndim<2>>& values,
           const CArray<int64_t, nb::shape<4, -1>>& spans, const Doubles& x0, const Doubles& y0, const Doubles& dx,
           const Doubles& dy, const Doubles& secant, const CArray<int64_t, nb::ndim<1>>& end_slice, int64_t rays_x,
           bool perspective, double near, double far, double dz, int64_t samples, int64_t bin, int64_t bins,
           const Doubles& kappa, double kappa_lo, double kappa_hi, double unit_distance, double weight,
           Out slices_out, Out tau_out) {
  const int64_t m = int64_t(xyz.shape(2)), rays = int64_t(x0.shape(0));
  if (int64_t(spans.shape(1)) != m || int64_t(values.shape(1)) != m || (values.shape(0) != 1 && values.shape(0) != 4))
    throw std::invalid_argument("probe_tets: values must be (4, m) or (1, m) and spans (4, m) for m tets");
  for (const Doubles* a : {&y0, &dx, &dy, &secant})
    if (int64_t(a->shape(0)) != rays) throw std::invalid_argument("probe_tets: every ray array needs one entry per ray");
  if (int64_t(end_slice.shape(0)) != rays || int64_t(slices_out.shape(0)) != rays * bins ||
      int64_t(tau_out.shape(0)) != rays * bins || bin < 1 || rays_x < 1 || kappa.shape(0) < 1 || !(dz > 0))
    throw std::invalid_argument("probe_tets: inconsistent probe grid (rays x bins outputs, bin >= 1, dz > 0)");
  const int64_t* s = spans.data();
  for (int64_t t = 0; t < m; ++t)
    if (s[t] < 0 || s[m + t] < 0 || s[2 * m + t] < 0 || s[3 * m + t] < 0 ||
        (s[m + t] > 0 && s[3 * m + t] > 0 &&
         ((s[t] + s[m + t] - 1) >= rays_x || (s[2 * m + t] + s[3 * m + t]) * rays_x > rays)))
      throw std::invalid_argument("probe_tets: a span leaves the probe grid");
  const ProbeRays grid{x0.data(), y0.data(), dx.data(), dy.data(), secant.data(), end_slice.data(), rays_x,
                       perspective, near, far, dz, samples, bin, bins};
  const OpticalDepthTable table{kappa.data(), int64_t(kappa.shape(0)), kappa_lo, kappa_hi, unit_distance};
  nb::gil_scoped_release release;
  probe_tets(xyz.data(), values.data(), values.shape(0) == 4, s, m, grid, table, weight, slices_out.data(),
             tau_out.data());
}

nb::ndarray<nb::numpy, double> optical_depth_table(const CArray<float, nb::ndim<1>>& opacity_table,
                                                   std::pair<double, double> opacity_domain) {
  if (opacity_table.shape(0) == 0) throw std::invalid_argument("optical_depth_table: the opacity table is empty");
  static const float no_color[3] = {0.0f, 0.0f, 0.0f};
  const ClassifyTables tables(table_from(no_color, 3, {0.0, 1.0}, 3),
                              table_from(opacity_table.data(), opacity_table.size(), opacity_domain, 1));
  std::vector<double> out(tables.optical_depth.begin(), tables.optical_depth.end() - 1);  // less the repeated entry
  const size_t n = out.size();
  return to_numpy(std::move(out), {n});
}

}  // namespace

void bind_probe(nb::module_& m) {
  m.def("probe_tets", &probe, nb::arg("xyz"), nb::arg("values"), nb::arg("spans"), nb::arg("x0"), nb::arg("y0"),
        nb::arg("dx"), nb::arg("dy"), nb::arg("secant"), nb::arg("end_slice"), nb::arg("rays_x"),
        nb::arg("perspective"), nb::arg("near"), nb::arg("far"), nb::arg("dz"), nb::arg("samples"), nb::arg("bin"),
        nb::arg("bins"), nb::arg("kappa"), nb::arg("kappa_lo"), nb::arg("kappa_hi"), nb::arg("unit_distance"),
        nb::arg("weight"), nb::arg("slices_out"), nb::arg("tau_out"),
        "Adds the probe rays' slices and optical depths through tets (xyz (3, 4, m) camera space; values (4, m) "
        "node or (1, m) cell values; spans (4, m) first column, columns, first row, rows of probe rays) into "
        "slices_out and tau_out (rays x bins), times weight (hybridvr.parallel.partition.ProbeGrid).");
  m.def("optical_depth_table", &optical_depth_table, nb::arg("opacity_table"), nb::arg("opacity_domain"),
        "The compositor's optical depth per unit distance, -ln(1 - a), of each opacity table entry (n,) float64 "
        "(computed in float, as ClassifyTables does; inf where a = 1).");
}

}  // namespace hybridvr::bindings
