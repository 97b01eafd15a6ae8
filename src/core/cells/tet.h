// Linear tetrahedron, VTK order; parametric nodes (0,0,0) (1,0,0) (0,1,0) (0,0,1).
#pragma once
#include "tables.h"

namespace hybridvr {

struct Tet {
  static constexpr int num_nodes = 4;
  static constexpr int num_faces = 4;
  static constexpr Face faces[4] = {{{0, 1, 3, -1}}, {{1, 2, 3, -1}}, {{2, 0, 3, -1}}, {{0, 2, 1, -1}}};
  static constexpr double center[3] = {0.25, 0.25, 0.25};

  static void shape_functions(const double p[3], double n[4]) {
    n[0] = 1.0 - p[0] - p[1] - p[2];
    n[1] = p[0];
    n[2] = p[1];
    n[3] = p[2];
  }
  /// d[i][k] = dN_i / dp_k.
  static void derivatives(const double[3], double d[4][3]) {
    static constexpr double table[4][3] = {{-1, -1, -1}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (int i = 0; i < 4; ++i)
      for (int k = 0; k < 3; ++k) d[i][k] = table[i][k];
  }
  static bool inside(const double p[3], double tol) {
    return p[0] >= -tol && p[1] >= -tol && p[2] >= -tol && p[0] + p[1] + p[2] <= 1.0 + tol;
  }
};

}  // namespace hybridvr
