// The sample lattice of a frame (frame.h) as a Python object, built once per frame from
// hybridvr.camera.ViewFrame (ViewFrame.core) and passed to every sampler and compositor call.
#include <nanobind/stl/string.h>

#include <cmath>
#include <stdexcept>
#include <string>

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
}

}  // namespace hybridvr::bindings
