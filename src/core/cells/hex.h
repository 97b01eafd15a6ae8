// Trilinear hexahedron, VTK order; parametric cube [0,1]^3.
#pragma once
#include "tables.h"

namespace hybridvr {

struct Hex {
  static constexpr int num_nodes = 8;
  static constexpr int num_faces = 6;
  static constexpr Face faces[6] = {{{0, 3, 2, 1}}, {{4, 5, 6, 7}}, {{0, 1, 5, 4}},
                                    {{1, 2, 6, 5}}, {{2, 3, 7, 6}}, {{3, 0, 4, 7}}};
  static constexpr double center[3] = {0.5, 0.5, 0.5};
  // Parametric corner of each node: (r, s, t) in {0, 1}.
  static constexpr int corner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                       {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};

  static void shape_functions(const double p[3], double n[8]) {
    for (int i = 0; i < 8; ++i) {
      double f = 1.0;
      for (int k = 0; k < 3; ++k) f *= corner[i][k] ? p[k] : 1.0 - p[k];
      n[i] = f;
    }
  }
  static void derivatives(const double p[3], double d[8][3]) {
    for (int i = 0; i < 8; ++i) {
      double lin[3], dlin[3];
      for (int k = 0; k < 3; ++k) {
        lin[k] = corner[i][k] ? p[k] : 1.0 - p[k];
        dlin[k] = corner[i][k] ? 1.0 : -1.0;
      }
      d[i][0] = dlin[0] * lin[1] * lin[2];
      d[i][1] = lin[0] * dlin[1] * lin[2];
      d[i][2] = lin[0] * lin[1] * dlin[2];
    }
  }
  static bool inside(const double p[3], double tol) {
    for (int k = 0; k < 3; ++k)
      if (p[k] < -tol || p[k] > 1.0 + tol) return false;
    return true;
  }
};

}  // namespace hybridvr
