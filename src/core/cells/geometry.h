// Element geometry for slicing: every shape becomes a set of tetrahedra whose union is
// the polyhedron bounded by the element's faces, each quadrilateral face split along
// the diagonal through its lexicographically smallest vertex (world coordinates). Shared
// faces are split the same way by both neighbours, so slicing stays watertight; values
// never come from these tetrahedra, only from the element's own interpolation.
#pragma once
#include <cmath>

#include "shapes.h"

namespace hybridvr {

/// Indices of a sub-tetrahedron into the element's nodes; index num_nodes is the centroid.
struct SubTet {
  int v[4];
};

constexpr int kMaxSubTets = 12;  // hexahedron: 6 quads x 2 triangles, coned to the centroid

inline bool lex_less_world(const double* a, const double* b) {
  if (a[0] != b[0]) return a[0] < b[0];
  if (a[1] != b[1]) return a[1] < b[1];
  return a[2] < b[2];
}

/// Sub-tetrahedra of a shape; `world` decides the split of quadrilateral faces.
template <class Shape>
int build_subtets(const double (&world)[Shape::num_nodes][3], SubTet (&out)[kMaxSubTets]) {
  if constexpr (Shape::num_nodes == 4) {
    out[0] = {{0, 1, 2, 3}};
    return 1;
  } else {
    constexpr int centroid = Shape::num_nodes;
    int n = 0;
    for (int f = 0; f < Shape::num_faces; ++f) {
      const Face& face = Shape::faces[f];
      if (face.size() == 3) {
        out[n++] = {{face.nodes[0], face.nodes[1], face.nodes[2], centroid}};
        continue;
      }
      int k = 0;  // smallest vertex; a tie keeps the first in face order
      for (int i = 1; i < 4; ++i)
        if (lex_less_world(world[face.nodes[i]], world[face.nodes[k]])) k = i;
      const int a = face.nodes[k], b = face.nodes[(k + 1) % 4];
      const int c = face.nodes[(k + 2) % 4], d = face.nodes[(k + 3) % 4];
      out[n++] = {{a, b, c, centroid}};
      out[n++] = {{a, c, d, centroid}};
    }
    return n;
  }
}

/// Six times the signed volume of the tetrahedron (a, b, c, d).
inline double tet_volume6(const double* a, const double* b, const double* c, const double* d) {
  const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  const double w[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
  return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
         u[2] * (v[0] * w[1] - v[1] * w[0]);
}

}  // namespace hybridvr
