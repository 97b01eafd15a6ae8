// Linear wedge (triangular prism), VTK order: nodes 0,1,2 at t = 0 with (r, s) =
// (0,0) (1,0) (0,1); nodes 3,4,5 above them at t = 1.
#pragma once
#include "tables.h"

namespace hybridvr {

struct Wedge {
  static constexpr int num_nodes = 6;
  static constexpr int num_faces = 5;
  static constexpr Face faces[5] = {{{0, 1, 2, -1}}, {{3, 5, 4, -1}}, {{0, 3, 4, 1}},
                                    {{1, 4, 5, 2}},  {{2, 5, 3, 0}}};
  static constexpr double center[3] = {1.0 / 3.0, 1.0 / 3.0, 0.5};

  static void shape_functions(const double p[3], double n[6]) {
    const double tri[3] = {1.0 - p[0] - p[1], p[0], p[1]};
    for (int i = 0; i < 3; ++i) {
      n[i] = tri[i] * (1.0 - p[2]);
      n[i + 3] = tri[i] * p[2];
    }
  }
  static void derivatives(const double p[3], double d[6][3]) {
    const double tri[3] = {1.0 - p[0] - p[1], p[0], p[1]};
    const double dtri[3][2] = {{-1, -1}, {1, 0}, {0, 1}};
    for (int i = 0; i < 3; ++i) {
      d[i][0] = dtri[i][0] * (1.0 - p[2]);
      d[i][1] = dtri[i][1] * (1.0 - p[2]);
      d[i][2] = -tri[i];
      d[i + 3][0] = dtri[i][0] * p[2];
      d[i + 3][1] = dtri[i][1] * p[2];
      d[i + 3][2] = tri[i];
    }
  }
  static bool inside(const double p[3], double tol) {
    return p[0] >= -tol && p[1] >= -tol && p[0] + p[1] <= 1.0 + tol && p[2] >= -tol &&
           p[2] <= 1.0 + tol;
  }
};

}  // namespace hybridvr
