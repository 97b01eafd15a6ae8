// VTK cell type ids and the one place a runtime id becomes a compile-time shape.
#pragma once
#include <cstdint>

namespace hybridvr {

enum class CellType : uint8_t { Tetra = 10, Hexahedron = 12, Wedge = 13, Pyramid = 14 };

struct Tet;
struct Hex;
struct Wedge;
struct Pyramid;

/// Calls `f(Shape{})` with the shape type of `vtk_type`; returns false for an unknown type.
template <class F>
bool dispatch_cell_type(uint8_t vtk_type, F&& f);

}  // namespace hybridvr
