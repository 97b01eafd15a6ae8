// Slicing a tetrahedron by a depth plane and scan-converting the slice polygon with the
// ownership rules of DESIGN "Which element writes a sample": half-open in depth (a face
// lying in a slice plane belongs to the element on its far side), intersections computed
// from edge endpoints in lexicographic order, and a top-left rule inside the slice.
// Every function here is exact in the sense that two elements sharing a face produce
// bit-identical polygon edges, so every lattice point is claimed by exactly one of them.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

namespace hybridvr {

/// Inclusive rectangle of pixel indices.
struct PixelRect {
  int x0, x1, y0, y1;
  bool empty() const { return x0 > x1 || y0 > y1; }
};

/// floor and ceil for values well inside the int range (the callers clamp first):
/// truncation plus a correction, cheaper than libm's without SSE4.1.
inline int floor_to_int(double x) {
  const int i = int(x);
  return i - (double(i) > x);
}
inline int ceil_to_int(double x) {
  const int i = int(x);
  return i + (double(i) < x);
}

inline bool lex_less3(const double* a, const double* b) {
  if (a[0] != b[0]) return a[0] < b[0];
  if (a[1] != b[1]) return a[1] < b[1];
  return a[2] < b[2];
}

/// Where the edge (p, q) crosses the plane third-coordinate == level; p and q are taken
/// in lexicographic order so every element sharing the edge computes the same point.
inline void edge_crossing(const double* p, const double* q, double level, double out[2]) {
  const double* a = lex_less3(p, q) ? p : q;
  const double* b = (a == p) ? q : p;
  const double t = (level - a[2]) / (b[2] - a[2]);
  out[0] = a[0] + t * (b[0] - a[0]);
  out[1] = a[1] + t * (b[1] - a[1]);
}

/// Slice polygon of tetrahedron `v` with the plane v[.][2] == level, in the tet's own
/// first two coordinates. A vertex counts as below when v[2] <= level, so a face lying in
/// the plane is cut by the tet on its far side only. Returns the vertex count (0, 3, 4).
inline int slice_tet(const double (&v)[4][3], double level, double out[4][2]) {
  int below[4], above[4], nb = 0, na = 0;
  for (int i = 0; i < 4; ++i) {
    if (v[i][2] <= level) below[nb++] = i;
    else above[na++] = i;
  }
  if (nb == 0 || na == 0) return 0;
  if (nb == 1 || na == 1) {
    const int lone = nb == 1 ? below[0] : above[0];
    const int* others = nb == 1 ? above : below;
    for (int k = 0; k < 3; ++k) edge_crossing(v[lone], v[others[k]], level, out[k]);
    return 3;
  }
  // Two below, two above: the four crossing edges in cyclic order.
  edge_crossing(v[below[0]], v[above[0]], level, out[0]);
  edge_crossing(v[below[0]], v[above[1]], level, out[1]);
  edge_crossing(v[below[1]], v[above[1]], level, out[2]);
  edge_crossing(v[below[1]], v[above[0]], level, out[3]);
  return 4;
}

namespace detail {

/// One polygon edge prepared for the inside test: e(p) = (bx-ax)(py-ay) - (by-ay)(px-ax)
/// with (a, b) in lexicographic order; `sign` orients it inward; `owns_zero` is the
/// top-left tie: a point exactly on the edge belongs to the side a point nudged by
/// (+eps, +eps^2) falls into.
struct ScanEdge {
  double ax, ay, dx, dy;
  double sign;
  bool owns_zero;
};

inline bool lex_less2(const double* a, const double* b) {
  return a[0] != b[0] ? a[0] < b[0] : a[1] < b[1];
}

}  // namespace detail

/// Calls visit_span(y, x_first, x_last) for every row of integer points in `rect` that
/// the convex polygon `poly` (n <= 4 vertices, screen coordinates, either orientation)
/// owns under the top-left rule. Each edge's test is monotone in x even in floating
/// point, so a row's points form one run: the run's ends are estimated analytically and
/// then settled with the exact per-point test, giving the same set as testing every point.
template <class VisitSpan>
inline void scan_polygon_spans(const double (*poly)[2], int n, const PixelRect& rect, VisitSpan&& visit_span) {
  double area2 = 0.0, min_x = poly[0][0], max_x = min_x, min_y = poly[0][1], max_y = min_y;
  for (int i = 0; i < n; ++i) {
    const double* p = poly[i];
    const double* q = poly[(i + 1) % n];
    area2 += p[0] * q[1] - q[0] * p[1];
    min_x = std::min(min_x, p[0]), max_x = std::max(max_x, p[0]);
    min_y = std::min(min_y, p[1]), max_y = std::max(max_y, p[1]);
  }
  if (area2 == 0.0 || !std::isfinite(area2)) return;
  // Clamped to the rectangle before converting, so far-off coordinates cannot overflow.
  const int x0 = std::max(rect.x0, ceil_to_int(std::max(min_x, rect.x0 - 1.0)));
  const int x1 = std::min(rect.x1, floor_to_int(std::min(max_x, rect.x1 + 1.0)));
  const int y0 = std::max(rect.y0, ceil_to_int(std::max(min_y, rect.y0 - 1.0)));
  const int y1 = std::min(rect.y1, floor_to_int(std::min(max_y, rect.y1 + 1.0)));
  if (x0 > x1 || y0 > y1) return;
  const double orientation = area2 > 0 ? 1.0 : -1.0;
  int y0_skip = 0, y1_skip = 0;
  detail::ScanEdge edges[4];
  // Each non-horizontal edge bounds a row from one side at its crossing
  // ax + (y - ay) dx / dy: e(x) falls with x when sign * dy > 0 (an upper bound). An
  // edge that is not a lower (upper) bound, and the fourth slot of a triangle, get a
  // neutral entry (-inf, +inf) so the row loop has no branches.
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double lower_ax[4] = {-kInf, -kInf, -kInf, -kInf}, upper_ax[4] = {kInf, kInf, kInf, kInf};
  double lower_ay[4] = {0, 0, 0, 0}, upper_ay[4] = {0, 0, 0, 0};
  double lower_slope[4] = {0, 0, 0, 0}, upper_slope[4] = {0, 0, 0, 0};
  for (int i = 0; i < n; ++i) {
    const double* p = poly[i];
    const double* q = poly[(i + 1) % n];
    const bool forward = detail::lex_less2(p, q);
    const double* a = forward ? p : q;
    const double* b = forward ? q : p;
    detail::ScanEdge& e = edges[i];
    e.ax = a[0], e.ay = a[1], e.dx = b[0] - a[0], e.dy = b[1] - a[1];
    // With this e(p), the interior of a polygon traversed p -> q lies where
    // orientation * e_pq(p) > 0; flipping the endpoints flips the sign.
    e.sign = forward ? orientation : -orientation;
    const double nudge = e.dy != 0.0 ? -e.dy : e.dx;  // leading term of e(p + (eps, eps^2))
    // A zero-length edge (a vertex lying in the slice plane, reached by two edges)
    // constrains nothing.
    e.owns_zero = (e.dx == 0.0 && e.dy == 0.0) || e.sign * nudge > 0.0;
    if (e.dy == 0.0) {
      // A horizontal edge is the polygon's top or bottom: it only decides the row it
      // lies on, by the tie rule.
      if (e.ay == double(floor_to_int(std::max(-1e9, std::min(1e9, e.ay)))) && !e.owns_zero && e.dx != 0.0) {
        if (e.ay == y0) ++y0_skip;
        if (e.ay == y1) ++y1_skip;
      }
    } else if (e.sign * e.dy > 0.0) {
      upper_ax[i] = e.ax, upper_ay[i] = e.ay, upper_slope[i] = e.dx / e.dy;
    } else {
      lower_ax[i] = e.ax, lower_ay[i] = e.ay, lower_slope[i] = e.dx / e.dy;
    }
  }
  const int first_row = y0 + (y0_skip > 0), last_row = y1 - (y1_skip > 0);
  // Away from an integer the estimate decides exactly; a bound within kSnap of an
  // integer is settled by the exact test.
  constexpr double kSnap = 1e-6;
  const double lo_limit = x0 - 2.0, hi_limit = x1 + 2.0;
  for (int y = first_row; y <= last_row; ++y) {
    // Only the edges bound the run (the box would make every row's end an integer
    // and force the exact test).
    double lo = -kInf, hi = kInf;
    for (int i = 0; i < 4; ++i) {
      lo = std::max(lo, lower_ax[i] + (y - lower_ay[i]) * lower_slope[i]);
      hi = std::min(hi, upper_ax[i] + (y - upper_ay[i]) * upper_slope[i]);
    }
    // Keeps the int conversion in range; a convex polygon's bounds lie in its box anyway.
    lo = std::min(std::max(lo, lo_limit), hi_limit), hi = std::min(std::max(hi, lo_limit), hi_limit);
    int first = ceil_to_int(lo), last = floor_to_int(hi);
    const double lo_round = floor_to_int(lo + 0.5), hi_round = floor_to_int(hi + 0.5);
    const bool settle_first = std::fabs(lo - lo_round) < kSnap * (1.0 + std::fabs(lo));
    const bool settle_last = std::fabs(hi - hi_round) < kSnap * (1.0 + std::fabs(hi));
    if (settle_first | settle_last) {
      double row[4];
      for (int i = 0; i < n; ++i) row[i] = edges[i].dx * (y - edges[i].ay);
      auto inside = [&](int x) {
        for (int i = 0; i < n; ++i) {
          const double e = edges[i].sign * (row[i] - edges[i].dy * (x - edges[i].ax));
          if (!(e > 0.0 || (e == 0.0 && edges[i].owns_zero))) return false;
        }
        return true;
      };
      if (settle_first) {
        first = std::max(x0, int(lo_round));
        if (first <= x1 && !inside(first)) ++first;
        else if (first > x0 && inside(first - 1)) --first;
      }
      if (settle_last) {
        last = std::min(x1, int(hi_round));
        if (last >= x0 && !inside(last)) --last;
        else if (last < x1 && inside(last + 1)) ++last;
      }
    }
    first = std::max(first, x0), last = std::min(last, x1);
    if (first <= last) visit_span(y, first, last);
  }
}

/// Calls visit(x, y) for every integer point of `rect` the polygon owns (see above).
template <class Visit>
inline void scan_polygon(const double (*poly)[2], int n, const PixelRect& rect, Visit&& visit) {
  scan_polygon_spans(poly, n, rect, [&](int y, int first, int last) {
    for (int x = first; x <= last; ++x) visit(x, y);
  });
}

}  // namespace hybridvr
