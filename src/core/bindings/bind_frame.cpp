// The view frame's per-pixel formulas (frame.h) for Python, so that ViewFrame and the
// image partition's probe rays use the very numbers the core samples and composites with.
#include <stdexcept>
#include <string>

#include "common.h"

namespace hybridvr::bindings {

namespace {

void check_pixels(const Doubles& w, const Doubles& h, const char* where) {
  if (w.shape(0) != h.shape(0))
    throw std::invalid_argument(std::string(where) + ": w has " + std::to_string(w.shape(0)) + " entries and h " +
                                std::to_string(h.shape(0)) + ", expected one h per w");
}

nb::tuple pixel_rays(const nb::dict& frame_dict, const Doubles& w, const Doubles& h) {
  const Frame frame = frame_from_dict(frame_dict);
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

nb::ndarray<nb::numpy, int64_t> slices_before(const nb::dict& frame_dict, const Doubles& w, const Doubles& h,
                                              const Doubles& distance) {
  const Frame frame = frame_from_dict(frame_dict);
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
  m.def("pixel_rays", &pixel_rays, nb::arg("frame"), nb::arg("w"), nb::arg("h"),
        "Camera-space rays through the centres of pixels (w, h) (n,) float64: (x0, y0, dx, dy, cos_theta), the "
        "ray from (x0, y0, 0) along (dx, dy, 1) and its cosine to the view direction (Frame::pixel_ray).");
  m.def("slices_before", &slices_before, nb::arg("frame"), nb::arg("w"), nb::arg("h"), nb::arg("distance"),
        "Slices (n,) int64 the rays of pixels (w, h) sample in front of geometry `distance` along them (inf: all), "
        "as the compositor ends its rays (Frame::slices_before).");
}

}  // namespace hybridvr::bindings
