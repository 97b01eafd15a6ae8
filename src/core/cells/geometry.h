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

inline double tet_volume6(const double* a, const double* b, const double* c, const double* d);

/// The element's boundary triangles: its faces, quadrilaterals split along the diagonal
/// through their lexicographically smallest vertex (world coordinates).
template <class Shape>
int boundary_triangles(const double (&world)[Shape::num_nodes][3], int (&out)[kMaxSubTets][3]) {
  int n = 0;
  for (int f = 0; f < Shape::num_faces; ++f) {
    const Face& face = Shape::faces[f];
    if (face.size() == 3) {
      out[n][0] = face.nodes[0], out[n][1] = face.nodes[1], out[n][2] = face.nodes[2], ++n;
      continue;
    }
    int k = 0;  // smallest vertex; a tie keeps the first in face order
    for (int i = 1; i < 4; ++i)
      if (lex_less_world(world[face.nodes[i]], world[face.nodes[k]])) k = i;
    const int a = face.nodes[k], b = face.nodes[(k + 1) % 4];
    const int c = face.nodes[(k + 2) % 4], d = face.nodes[(k + 3) % 4];
    out[n][0] = a, out[n][1] = b, out[n][2] = c, ++n;
    out[n][0] = a, out[n][1] = c, out[n][2] = d, ++n;
  }
  return n;
}

/// An element as tetrahedra: cones from one apex over its boundary triangles. Their
/// signed sum covers each point by the surface's winding number, so the element is
/// their union when all cones agree in orientation (the apex sees every face from
/// inside), and otherwise the points where the signed cover is nonzero.
struct ElementTets {
  SubTet tets[kMaxSubTets];
  int8_t sign[kMaxSubTets];
  int count = 0;
  bool signs_agree = true;
  double volume6 = 0.0;  // six times the signed volume
};

/// Cones over the boundary of a shape from the first apex the element is star-shaped
/// about: the node average (index num_nodes), else one of its nodes; failing all, the
/// node average with mixed signs. `world` holds num_nodes + 1 points (the average last).
template <class Shape>
void build_element_tets(const double (&world)[Shape::num_nodes + 1][3], double diag, ElementTets& out) {
  constexpr int n = Shape::num_nodes;
  if constexpr (n == 4) {
    out.tets[0] = {{0, 1, 2, 3}};
    out.sign[0] = 1;
    out.count = 1;
    out.volume6 = tet_volume6(world[0], world[1], world[2], world[3]);
    return;
  } else {
    const double (&nodes)[n][3] = reinterpret_cast<const double(&)[n][3]>(world);
    int tris[kMaxSubTets][3];
    const int num_tris = boundary_triangles<Shape>(nodes, tris);
    const double flat = 1e-13 * diag * diag * diag;  // a cone this thin covers nothing
    for (int candidate = 0; candidate <= n; ++candidate) {
      const int apex = candidate == 0 ? n : candidate - 1;  // the node average first
      int count = 0, positive = 0, negative = 0;
      double total = 0.0;
      for (int t = 0; t < num_tris; ++t) {
        const int* tri = tris[t];
        if (tri[0] == apex || tri[1] == apex || tri[2] == apex) continue;  // a flat cone
        const double v = tet_volume6(world[tri[0]], world[tri[1]], world[tri[2]], world[apex]);
        total += v;
        if (std::fabs(v) <= flat) continue;
        out.tets[count] = {{tri[0], tri[1], tri[2], apex}};
        out.sign[count++] = v > 0 ? 1 : -1;
        (v > 0 ? positive : negative) += 1;
      }
      out.count = count;
      out.volume6 = total;
      out.signs_agree = positive == 0 || negative == 0;
      if (out.signs_agree) return;
    }
    // No apex sees every face from inside: cones from the node average, signed.
    int count = 0;
    for (int t = 0; t < num_tris; ++t) {
      const int* tri = tris[t];
      const double v = tet_volume6(world[tri[0]], world[tri[1]], world[tri[2]], world[n]);
      if (std::fabs(v) <= flat) continue;
      out.tets[count] = {{tri[0], tri[1], tri[2], n}};
      out.sign[count++] = v > 0 ? 1 : -1;
    }
    out.count = count;
    out.signs_agree = false;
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
