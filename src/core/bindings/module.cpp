// hybridvr._core: the compiled core. Each area binds itself in its own file.
#include <omp.h>

#include "common.h"

NB_MODULE(_core, m) {
  m.doc() = "hybridvr's C++ core: samplers (rasterization, kernel), sample store and compositing.";
  m.def("set_num_threads", [](int n) { omp_set_num_threads(n); }, nanobind::arg("n"),
        "Sets the number of OpenMP threads of later calls.");
  m.def("get_max_threads", []() { return omp_get_max_threads(); }, "OpenMP threads a call will use.");
  m.def("request_cancel", []() { hybridvr::request_cancel(); },
        "Asks the cancellable core call in progress, or the next one, to stop with RenderCancelled "
        "(callable from any thread).");
  m.def("clear_cancel_request", []() { hybridvr::clear_cancel_request(); },
        "Withdraws a request_cancel() that no core call has seen yet.");
  hybridvr::bindings::bind_frame(m);
  hybridvr::bindings::bind_store(m);
  hybridvr::bindings::bind_raster(m);
  hybridvr::bindings::bind_composite(m);
  hybridvr::bindings::bind_rectilinear(m);
  hybridvr::bindings::bind_kernel(m);
  hybridvr::bindings::bind_probe(m);
}
