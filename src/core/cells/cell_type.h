// VTK cell type ids and the one place a runtime id becomes a compile-time shape.
#pragma once
#include <cstdint>

namespace hybridvr {

enum class CellType : uint8_t { Tetra = 10, Hexahedron = 12, Wedge = 13, Pyramid = 14 };

struct Tet;
struct Hex;
struct Wedge;
struct Pyramid;

/// Number of nodes of a VTK cell type, 0 for a type the core does not know.
inline int cell_num_nodes(uint8_t vtk_type) {
  switch (vtk_type) {
    case 10: return 4;
    case 12: return 8;
    case 13: return 6;
    case 14: return 5;
    default: return 0;
  }
}

/// Calls `f(Shape{})` with the shape type of `vtk_type`; returns false for an unknown type.
template <class F>
bool dispatch_cell_type(uint8_t vtk_type, F&& f);

}  // namespace hybridvr
