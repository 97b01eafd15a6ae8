// The sample lattice of a frame (frame.h) as a Python object, built once per frame from
// hybridvr.camera.ViewFrame (ViewFrame.core) and passed to every sampler and compositor call;
// and the frame's per-pixel formulas, so that ViewFrame and the image partition's probe rays
// use the very numbers the core samples and composites with.
#include <nanobind/stl/string.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "common.h"

namespace hybridvr::bindings {

namespace {

Frame make_frame(int width, int height, int samples, double near, double far, double dz, bool perspective,
                 double tan_half, double aspect, double parallel_scale) {
  if (width < 1 || height < 1 || samples < 1)
    throw std::invalid_argument("Frame: width, height and samples must be >= 1, got " + std::to_string(width) + ", " +
                                std::to_string(height) + ", " + std::to_string(samples));
  if (!(std::isfinite(near) && std::isfinite(far) && near < far))
    throw std::invalid_argument("Frame: expected finite near < far");
  if (!(dz > 0.0) || !std::isfinite(dz)) throw std::invalid_argument("Frame: dz must be finite and > 0");
  if (perspective && !(tan_half > 0.0 && std::isfinite(tan_half)))
    throw std::invalid_argument("Frame: a perspective frame needs a finite tan_half > 0");
  if (!(aspect > 0.0 && std::isfinite(aspect))) throw std::invalid_argument("Frame: aspect must be finite and > 0");
  if (!perspective && !(parallel_scale > 0.0 && std::isfinite(parallel_scale)))
    throw std::invalid_argument("Frame: a parallel frame needs a finite parallel_scale > 0");
  Frame f;
  f.width = width, f.height = height, f.samples = samples;
  f.near = near, f.far = far, f.dz = dz;
  f.perspective = perspective, f.tan_half = tan_half, f.aspect = aspect, f.parallel_scale = parallel_scale;
  return f;
}

void check_pixels(const Doubles& w, const Doubles& h, const char* where) {
  if (w.shape(0) != h.shape(0))
    throw std::invalid_argument(std::string(where) + ": w has " + std::to_string(w.shape(0)) + " entries and h " +
                                std::to_string(h.shape(0)) + ", expected one h per w");
}

nb::tuple pixel_rays(const Frame& frame, const Doubles& w, const Doubles& h) {
  check_pixels(w, h, "pixel_rays");
  const size_t n = w.shape(0);
  std::vector<double> x0(n), y0(n), dx(n), dy(n), cos_theta(n);
  for (size_t i = 0; i < n; ++i) {
    const Frame::Ray r = frame.pixel_ray(w.data()[i], h.data()[i]);
    x0[i] = r.x0, y0[i] = r.y0, dx[i] = r.dx, dy[i] = r.dy;
    cos_theta[i] = frame.cos_theta(w.data()[i], h.data()[i]);
  }
  return nb::make_tuple(to_numpy(std::move(x0), {n}), to_numpy(std::move(y0), {n}), to_numpy(std::move(dx), {n}),
                        to_numpy(std::move(dy), {n}), to_numpy(std::move(cos_theta), {n}));
}

nb::ndarray<nb::numpy, int64_t> slices_before(const Frame& frame, const Doubles& w, const Doubles& h,
                                              const Doubles& distance) {
  check_pixels(w, h, "slices_before");
  const size_t n = w.shape(0);
  if (distance.shape(0) != n)
    throw std::invalid_argument("slices_before: " + std::to_string(distance.shape(0)) + " distances for " +
                                std::to_string(n) + " pixels, expected one a pixel");
  std::vector<int64_t> out(n);
  for (size_t i = 0; i < n; ++i)
    out[i] = frame.slices_before(distance.data()[i], frame.cos_theta(w.data()[i], h.data()[i]));
  return to_numpy(std::move(out), {n});
}

}  // namespace

void bind_frame(nb::module_& m) {
  nb::class_<Frame>(m, "Frame",
                    "The sample lattice of one frame (DESIGN \"The sample grid\"): width x height rays of `samples` "
                    "slices at camera depth near + (s + 0.5) dz. Read-only; made by ViewFrame.core.")
      .def(nb::new_(&make_frame), nb::kw_only(), nb::arg("width"), nb::arg("height"), nb::arg("samples"),
           nb::arg("near"), nb::arg("far"), nb::arg("dz"), nb::arg("perspective"), nb::arg("tan_half"),
           nb::arg("aspect"), nb::arg("parallel_scale"))
      .def_ro("width", &Frame::width)
      .def_ro("height", &Frame::height)
      .def_ro("samples", &Frame::samples)
      .def_ro("near", &Frame::near)
      .def_ro("far", &Frame::far)
      .def_ro("dz", &Frame::dz)
      .def_ro("perspective", &Frame::perspective)
      .def_ro("tan_half", &Frame::tan_half)
      .def_ro("aspect", &Frame::aspect)
      .def_ro("parallel_scale", &Frame::parallel_scale)
      .def("__repr__", [](const Frame& f) {
        return "Frame(" + std::to_string(f.width) + "x" + std::to_string(f.height) + ", " + std::to_string(f.samples) +
               " samples, " + (f.perspective ? "perspective" : "parallel") + ")";
      });
  m.def("pixel_rays", &pixel_rays, nb::arg("frame"), nb::arg("w"), nb::arg("h"),
        "Camera-space rays through the centres of pixels (w, h) (n,) float64: (x0, y0, dx, dy, cos_theta), the "
        "ray from (x0, y0, 0) along (dx, dy, 1) and its cosine to the view direction (Frame::pixel_ray).");
  m.def("slices_before", &slices_before, nb::arg("frame"), nb::arg("w"), nb::arg("h"), nb::arg("distance"),
        "Slices (n,) int64 the rays of pixels (w, h) sample in front of geometry `distance` along them (inf: all), "
        "as the compositor ends its rays (Frame::slices_before).");
}

}  // namespace hybridvr::bindings
