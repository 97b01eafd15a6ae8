// Linear pyramid, VTK order: base nodes 0..3 at (r, s) = (0,0) (1,0) (1,1) (0,1), t = 0;
// apex node 4 at t = 1. Shape functions as vtkPyramid.
#pragma once
#include "tables.h"

namespace hybridvr {

struct Pyramid {
  static constexpr int num_nodes = 5;
  static constexpr int num_faces = 5;
  static constexpr Face faces[5] = {{{0, 3, 2, 1}}, {{0, 1, 4, -1}}, {{1, 2, 4, -1}},
                                    {{2, 3, 4, -1}}, {{3, 0, 4, -1}}};
  static constexpr double center[3] = {0.5, 0.5, 0.25};

  static void shape_functions(const double p[3], double n[5]) {
    const double r = p[0], s = p[1], t = p[2];
    n[0] = (1 - r) * (1 - s) * (1 - t);
    n[1] = r * (1 - s) * (1 - t);
    n[2] = r * s * (1 - t);
    n[3] = (1 - r) * s * (1 - t);
    n[4] = t;
  }
  static void derivatives(const double p[3], double d[5][3]) {
    const double r = p[0], s = p[1], t = p[2];
    d[0][0] = -(1 - s) * (1 - t), d[0][1] = -(1 - r) * (1 - t), d[0][2] = -(1 - r) * (1 - s);
    d[1][0] = (1 - s) * (1 - t), d[1][1] = -r * (1 - t), d[1][2] = -r * (1 - s);
    d[2][0] = s * (1 - t), d[2][1] = r * (1 - t), d[2][2] = -r * s;
    d[3][0] = -s * (1 - t), d[3][1] = (1 - r) * (1 - t), d[3][2] = -(1 - r) * s;
    d[4][0] = 0, d[4][1] = 0, d[4][2] = 1;
  }
  static bool inside(const double p[3], double tol) {
    return p[0] >= -tol && p[0] <= 1.0 + tol && p[1] >= -tol && p[1] <= 1.0 + tol &&
           p[2] >= -tol && p[2] <= 1.0 + tol;
  }
};

}  // namespace hybridvr
