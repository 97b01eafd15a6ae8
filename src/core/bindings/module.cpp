// hybridvr._core: the compiled core. Each area binds itself in its own file.
#include "common.h"

NB_MODULE(_core, m) {
  m.doc() = "hybridvr's C++ core: samplers, sample store and compositing.";
  hybridvr::bindings::bind_store(m);
  hybridvr::bindings::bind_raster(m);
  hybridvr::bindings::bind_composite(m);
}
