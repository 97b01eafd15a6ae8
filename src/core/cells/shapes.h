// All shapes and the runtime -> compile-time dispatch.
#pragma once
#include "cell_type.h"
#include "hex.h"
#include "parametric.h"
#include "pyramid.h"
#include "tet.h"
#include "wedge.h"

namespace hybridvr {

template <class F>
bool dispatch_cell_type(uint8_t vtk_type, F&& f) {
  switch (vtk_type) {
    case 10: f(Tet{}); return true;
    case 12: f(Hex{}); return true;
    case 13: f(Wedge{}); return true;
    case 14: f(Pyramid{}); return true;
    default: return false;
  }
}

}  // namespace hybridvr
