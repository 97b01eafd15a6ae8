// Which lattice points a tetrahedron owns, found column by column (DESIGN "Which element
// writes a sample").
//
// A sample (w, h, s) sits at the camera-space point p(w, h, s) on the ray of pixel (w, h)
// at depth z_s. It belongs to tetrahedron T when it lies strictly inside all four face
// planes, each evaluated as orient(a, b, c, p) with the face's corners in lexicographic
// order, so two tetrahedra sharing a face compute bit-identical values of opposite sign.
// A sample exactly on a face belongs to the side a point nudged by (+eps, +eps^2, +eps^3)
// in screen (X, Y, D) falls into: the top-left rule inside a slice, and the far side in
// depth for a face lying in a slice plane. Every sample inside a watertight mesh is
// therefore owned exactly once.
//
// Testing every sample would be slow, so along each column the face planes are crossed
// analytically (orient is linear along a ray); only samples within kSettle of a crossing,
// or columns nearly parallel to a face, are decided by the exact test.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

#include "cells/geometry.h"
#include "exact.h"
#include "footprint.h"
#include "frame.h"

namespace hybridvr {

/// floor and ceil for values well inside the int range (callers clamp first).
inline int floor_to_int(double x) {
  const int i = int(x);
  return i - (double(i) > x);
}
inline int ceil_to_int(double x) {
  const int i = int(x);
  return i + (double(i) < x);
}

/// Lattice columns as camera-space rays: sample (w, h, s) is at
/// (ax(w) z_s, ay(h) z_s, z_s) under perspective, (ax(w), ay(h), z_s) under parallel.
struct ColumnSpace {
  bool perspective = true;
  double ax_scale = 1, ax_offset = 0, ay_scale = 1, ay_offset = 0;
  double z_first = 0, dz = 1;  // slice s at z_first + s * dz
  double y_nudge = -1;         // camera y of a +Y screen step: -1 (screen Y points down)

  double ax(int w) const { return (w - ax_offset) * ax_scale; }
  double ay(int h) const { return (h - ay_offset) * ay_scale; }
  double slice_z(int s) const { return z_first + s * dz; }
  double depth_of(double z) const { return (z - z_first) / dz; }
  void sample_point(int w, int h, int s, double p[3]) const {
    const double z = slice_z(s);
    p[0] = perspective ? ax(w) * z : ax(w);
    p[1] = perspective ? ay(h) * z : ay(h);
    p[2] = z;
  }
};

inline ColumnSpace column_space(const Frame& f) {
  ColumnSpace c;
  c.perspective = f.perspective;
  const double half_height = f.perspective ? f.tan_half : f.parallel_scale;
  c.ax_scale = 2.0 * half_height * f.aspect / f.width;
  c.ax_offset = f.x_offset();
  c.ay_scale = -2.0 * half_height / f.height;
  c.ay_offset = f.y_offset();
  c.z_first = f.near + 0.5 * f.dz;
  c.dz = f.dz;
  return c;
}

/// One tetrahedron prepared for the ownership test.
struct OwnershipTet {
  const double* corner[4][3];  // per face, its corners in lexicographic order
  double normal[4][3];         // gradient of that face's orient with respect to p
  double offset[4];            // orient(p) ~ normal . p + offset
  double inward[4];            // +1 / -1: the sign orient has inside the tetrahedron
  bool owns_zero[4];           // tie rule for a point exactly on the face
  bool valid = false;

  explicit OwnershipTet(const double* const (&v)[4], double y_nudge) {
    static constexpr int faces[4][4] = {{1, 2, 3, 0}, {0, 2, 3, 1}, {0, 1, 3, 2}, {0, 1, 2, 3}};  // 3 corners + opposite
    valid = true;
    for (int f = 0; f < 4; ++f) {
      const double* c[3] = {v[faces[f][0]], v[faces[f][1]], v[faces[f][2]]};
      std::sort(c, c + 3, lex_less_world);
      for (int k = 0; k < 3; ++k) corner[f][k] = c[k];
      const double u[3] = {c[1][0] - c[0][0], c[1][1] - c[0][1], c[1][2] - c[0][2]};
      const double w[3] = {c[2][0] - c[0][0], c[2][1] - c[0][1], c[2][2] - c[0][2]};
      double* n = normal[f];
      n[0] = u[1] * w[2] - u[2] * w[1], n[1] = u[2] * w[0] - u[0] * w[2], n[2] = u[0] * w[1] - u[1] * w[0];
      offset[f] = -(n[0] * c[0][0] + n[1] * c[0][1] + n[2] * c[0][2]);
      const int opposite = orient_sign(f, v[faces[f][3]]);
      inward[f] = opposite > 0 ? 1.0 : -1.0;
      valid &= opposite != 0;
      // Leading term of orient(p + (eps, y_nudge eps^2, eps^3)) - orient(p): the first
      // nonzero component of the face normal, its sign computed exactly.
      int nudge = exact::orient2d_sign(c[0], c[1], c[2], 1, 2);
      if (nudge == 0) nudge = int(y_nudge) * exact::orient2d_sign(c[0], c[1], c[2], 2, 0);
      if (nudge == 0) nudge = exact::orient2d_sign(c[0], c[1], c[2], 0, 1);
      owns_zero[f] = inward[f] * nudge > 0.0;
    }
  }
  /// Exact sign of six times the signed volume of (face corners, p).
  int orient_sign(int f, const double* p) const {
    const double* const* c = corner[f];
    return exact::orient3d_sign(c[0], c[1], c[2], p, tet_volume6(c[0], c[1], c[2], p));
  }
  bool owns(const double* p) const {
    for (int f = 0; f < 4; ++f) {
      const double e = inward[f] * orient_sign(f, p);
      if (!(e > 0.0 || (e == 0.0 && owns_zero[f]))) return false;
    }
    return true;
  }
};

/// The faces' orient along the columns of one row h: slope(w) * z + intercept(w), each
/// affine in ax(w); `scale` bounds the terms of slope (for the conditioning test). The
/// crossing of face f, in slice units, is depth(w) = numer / denom with
/// numer = -intercept - z_first slope and denom = dz slope, also affine in ax(w): one
/// division per face and column (depth_of(-intercept / slope) would take two).
struct ColumnRow {
  double numer0[4], numer_ax[4], denom0[4], denom_ax[4], scale0[4], scale_ax[4];

  ColumnRow(const OwnershipTet& tet, const ColumnSpace& space, int h) {
    const double ay = space.ay(h);
    for (int f = 0; f < 4; ++f) {
      const double* n = tet.normal[f];
      double slope0, slope_ax, intercept0, intercept_ax;
      if (space.perspective) {  // p(z) = z (ax, ay, 1)
        slope0 = n[1] * ay + n[2], slope_ax = n[0];
        intercept0 = tet.offset[f], intercept_ax = 0.0;
        scale0[f] = std::fabs(n[1] * ay) + std::fabs(n[2]), scale_ax[f] = std::fabs(n[0]);
      } else {  // p(z) = (ax, ay, z)
        slope0 = n[2], slope_ax = 0.0;
        intercept0 = n[1] * ay + tet.offset[f], intercept_ax = n[0];
        scale0[f] = std::fabs(n[0]) + std::fabs(n[1]) + std::fabs(n[2]), scale_ax[f] = 0.0;
      }
      numer0[f] = -intercept0 - space.z_first * slope0, numer_ax[f] = -intercept_ax - space.z_first * slope_ax;
      // The sign of denom tells entering from leaving faces: fold `inward` into it.
      denom0[f] = tet.inward[f] * space.dz * slope0, denom_ax[f] = tet.inward[f] * space.dz * slope_ax;
      numer0[f] *= tet.inward[f], numer_ax[f] *= tet.inward[f];
      scale0[f] *= space.dz, scale_ax[f] *= space.dz;
    }
  }
};

/// Calls visit(s_first, s_last) for the runs of slices in [d0, d1] that `tet` owns in
/// column (w, h) of `row`.
template <class Visit>
inline void column_runs(const OwnershipTet& tet, const ColumnSpace& space, const ColumnRow& row, int w, int h,
                        int d0, int d1, Visit&& visit) {
  constexpr double kSettle = 1e-6;    // slices: closer to a crossing than this is tested exactly
  constexpr double kParallel = 1e-6;  // relative slope below which a face is crossed exactly
  const double ax = space.ax(w), abs_ax = std::fabs(ax);
  double raw_lo = -std::numeric_limits<double>::infinity(), raw_hi = -raw_lo;
  bool exact = false;
  for (int f = 0; f < 4; ++f) {
    const double denom = row.denom0[f] + row.denom_ax[f] * ax;  // > 0: the ray enters through f
    const double cross = (row.numer0[f] + row.numer_ax[f] * ax) / denom;
    // Nearly parallel to the ray: its crossing is ill-conditioned; left out here, the
    // column's samples are then decided exactly.
    const bool parallel = std::fabs(denom) <= kParallel * (row.scale0[f] + row.scale_ax[f] * abs_ax);
    exact |= parallel;
    raw_lo = !parallel && denom > 0.0 ? std::max(raw_lo, cross) : raw_lo;
    raw_hi = !parallel && denom < 0.0 ? std::min(raw_hi, cross) : raw_hi;
  }
  if (!(raw_lo <= raw_hi + kSettle) || raw_lo > d1 + 1.0 || raw_hi < d0 - 1.0) return;  // misses the column
  // Clamped so the int conversion stays in range; a clamped end lies outside [d0, d1].
  const double d_lo = std::max(d0 - 2.0, raw_lo), d_hi = std::min(d1 + 2.0, raw_hi);
  auto owned = [&](int s) {
    double p[3];
    space.sample_point(w, h, s, p);
    return tet.owns(p);
  };
  if (exact) {  // test each sample of the estimated range (and one beyond) exactly
    const int first = std::max(d0, ceil_to_int(d_lo) - 1), last = std::min(d1, floor_to_int(d_hi) + 1);
    for (int s = first; s <= last; ++s) {
      if (!owned(s)) continue;
      int end = s;
      while (end < last && owned(end + 1)) ++end;
      visit(s, end);
      s = end;
    }
    return;
  }
  int first = ceil_to_int(d_lo), last = floor_to_int(d_hi);
  const double lo_round = floor_to_int(d_lo + 0.5), hi_round = floor_to_int(d_hi + 0.5);
  if (d_lo == raw_lo && std::fabs(d_lo - lo_round) < kSettle) {
    first = int(lo_round);
    if (!owned(first)) ++first;
    else if (owned(first - 1)) --first;
  }
  if (d_hi == raw_hi && std::fabs(d_hi - hi_round) < kSettle) {
    last = int(hi_round);
    if (!owned(last)) --last;
    else if (owned(last + 1)) ++last;
  }
  first = std::max(first, d0), last = std::min(last, d1);
  if (first <= last) visit(first, last);
}

/// The lattice columns a tetrahedron with camera-space corners `v` can own inside `rect`:
/// per row, the span of its projected outline (the convex hull of its projected corners:
/// a ray meets the tetrahedron only through it), widened by kEps screen units so that
/// columns on the outline are still decided by the exact test. Visiting these instead
/// of the whole bounding box halves the columns a tetrahedron's setup is paid for.
class ColumnSpans {
 public:
  static constexpr double kEps = 1e-7;  // screen units

  /// Screen-space corners (X, Y) of a tetrahedron, and `box`, the columns to stay in.
  ColumnSpans(const double (&X)[4], const double (&Y)[4], const PixelRect& box) : box_(box), bounded_(true) {
    static constexpr int ends[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
    for (int k = 0; k < 6; ++k) {  // per edge once, not per row
      Edge& e = edges_[k];
      const int a = ends[k][0], b = ends[k][1];
      e.xa = X[a], e.xb = X[b], e.ya = Y[a];
      e.y_lo = std::min(Y[a], Y[b]), e.y_hi = std::max(Y[a], Y[b]);
      e.along_row = e.y_hi - e.y_lo <= kEps;
      e.dx_dy = e.along_row ? 0.0 : (X[b] - X[a]) / (Y[b] - Y[a]);
    }
  }
  /// Every column of `box` (a corner is not in front of the eye: no outline to use).
  explicit ColumnSpans(const PixelRect& box) : box_(box), bounded_(false) {}

  const PixelRect& box() const { return box_; }
  /// The columns [x0, x1] of row h to visit (x0 > x1: none).
  void row(int h, int& x0, int& x1) const {
    x0 = box_.x0, x1 = box_.x1;
    if (!bounded_) return;
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const Edge& e : edges_) {
      if (h < e.y_lo - kEps || h > e.y_hi + kEps) continue;
      if (e.along_row) {  // both ends
        lo = std::min({lo, e.xa, e.xb}), hi = std::max({hi, e.xa, e.xb});
        continue;
      }
      const double y = std::min(std::max(double(h), e.y_lo), e.y_hi);
      const double x = e.xa + (y - e.ya) * e.dx_dy;
      lo = std::min(lo, x), hi = std::max(hi, x);
    }
    if (!(lo <= hi)) {
      x1 = x0 - 1;
      return;
    }
    x0 = std::max(x0, ceil_to_int(std::max(lo - kEps, box_.x0 - 1.0)));
    x1 = std::min(x1, floor_to_int(std::min(hi + kEps, box_.x1 + 1.0)));
  }

 private:
  struct Edge {
    double xa, xb, ya, y_lo, y_hi, dx_dy;
    bool along_row;
  };
  PixelRect box_;
  bool bounded_;
  Edge edges_[6] = {};
};

/// Calls visit(w, h, s_first, s_last) for every run `tet` owns in the columns of `spans`.
template <class Visit>
inline void tet_runs(const OwnershipTet& tet, const ColumnSpace& space, const ColumnSpans& spans, int d0, int d1,
                     Visit&& visit) {
  const PixelRect& box = spans.box();
  for (int h = box.y0; h <= box.y1; ++h) {
    int x0, x1;
    spans.row(h, x0, x1);
    if (x0 > x1) continue;
    const ColumnRow row(tet, space, h);
    for (int w = x0; w <= x1; ++w)
      column_runs(tet, space, row, w, h, d0, d1, [&](int first, int last) { visit(w, h, first, last); });
  }
}

/// The lattice columns a tetrahedron with camera-space corners `v` can own inside `rect`:
/// its projected box and outline, or all of `rect` when a corner is not in front of the eye.
inline ColumnSpans column_spans(const double* const (&v)[4], const Frame& frame, const PixelRect& rect) {
  constexpr double kEps = ColumnSpans::kEps;
  double X[4], Y[4];
  for (int i = 0; i < 4; ++i) {
    if (frame.perspective && !(v[i][2] > 0.0)) return ColumnSpans(rect);
    X[i] = v[i][0] * frame.x_scale(v[i][2]) + frame.x_offset();
    Y[i] = v[i][1] * frame.y_scale(v[i][2]) + frame.y_offset();
  }
  const double x_lo = std::min({X[0], X[1], X[2], X[3]}), x_hi = std::max({X[0], X[1], X[2], X[3]});
  const double y_lo = std::min({Y[0], Y[1], Y[2], Y[3]}), y_hi = std::max({Y[0], Y[1], Y[2], Y[3]});
  auto lo = [](double v, int limit) { return std::max(limit, ceil_to_int(std::max(v - kEps, limit - 1.0))); };
  auto hi = [](double v, int limit) { return std::min(limit, floor_to_int(std::min(v + kEps, limit + 1.0))); };
  return ColumnSpans(X, Y, PixelRect{lo(x_lo, rect.x0), hi(x_hi, rect.x1), lo(y_lo, rect.y0), hi(y_hi, rect.y1)});
}

/// The lattice columns a tetrahedron can own inside `rect`: its projected box (the box of
/// column_spans).
inline PixelRect column_box(const double* const (&v)[4], const Frame& frame, const PixelRect& rect) {
  return column_spans(v, frame, rect).box();
}

}  // namespace hybridvr
