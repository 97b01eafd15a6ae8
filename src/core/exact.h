// Exact signs of the orientation predicates, so the ownership rule stays consistent in
// degenerate configurations (lattice points exactly on faces, edges and corners).
//
// A floating-point determinant is trusted when it exceeds a bound on its rounding error
// (the usual case); otherwise the sign is recomputed exactly with floating-point
// expansions (Shewchuk, "Adaptive Precision Floating-Point Arithmetic and Fast Robust
// Geometric Predicates", 1997): sums and products whose rounding errors are kept as
// extra terms. Requires round-to-nearest doubles and no fused multiply-add contraction
// (the core is built with -ffp-contract=off).
#pragma once
#include <cmath>

namespace hybridvr::exact {

/// x + y == a + b exactly, with x the rounded sum.
inline void two_sum(double a, double b, double& x, double& y) {
  x = a + b;
  const double b_virtual = x - a, a_virtual = x - b_virtual;
  y = (a - a_virtual) + (b - b_virtual);
}

/// hi + lo == a, each with at most 26 significant bits.
inline void split(double a, double& hi, double& lo) {
  const double c = 134217729.0 * a;  // 2^27 + 1
  hi = c - (c - a);
  lo = a - hi;
}

/// x + y == a * b exactly, with x the rounded product.
inline void two_product(double a, double b, double& x, double& y) {
  x = a * b;
  double a_hi, a_lo, b_hi, b_lo;
  split(a, a_hi, a_lo);
  split(b, b_hi, b_lo);
  const double err = x - a_hi * b_hi - a_lo * b_hi - a_hi * b_lo;
  y = a_lo * b_lo - err;
}

/// A sum of non-overlapping doubles in increasing magnitude; its sign is its last term's.
template <int N>
struct Expansion {
  double term[N];
  int size = 0;

  /// Adds b exactly (grow-expansion, zeros dropped).
  void add(double b) {
    double q = b;
    int n = 0;
    for (int i = 0; i < size; ++i) {
      double sum, err;
      two_sum(q, term[i], sum, err);
      q = sum;
      if (err != 0.0) term[n++] = err;
    }
    if (q != 0.0) term[n++] = q;
    size = n;
  }
  template <int M>
  void add(const Expansion<M>& e) {
    for (int i = 0; i < e.size; ++i) add(e.term[i]);
  }
  template <int M>
  void subtract(const Expansion<M>& e) {
    for (int i = 0; i < e.size; ++i) add(-e.term[i]);
  }
  /// Adds e * b exactly.
  template <int M>
  void add_scaled(const Expansion<M>& e, double b) {
    for (int i = 0; i < e.size; ++i) {
      double product, err;
      two_product(e.term[i], b, product, err);
      add(err);
      add(product);
    }
  }
  int sign() const { return size == 0 ? 0 : (term[size - 1] > 0 ? 1 : -1); }
};

/// xj * yk - xk * yj exactly.
inline Expansion<4> cross2(double xj, double yj, double xk, double yk) {
  Expansion<4> e;
  double p, q;
  two_product(xj, yk, p, q);
  e.add(q), e.add(p);
  two_product(-xk, yj, p, q);
  e.add(q), e.add(p);
  return e;
}

/// Exact sign of the 2D orientation of (a, b, c) in coordinates (i, j):
/// (b_i - a_i)(c_j - a_j) - (b_j - a_j)(c_i - a_i).
inline int orient2d_sign(const double* a, const double* b, const double* c, int i, int j) {
  const double det = (b[i] - a[i]) * (c[j] - a[j]) - (b[j] - a[j]) * (c[i] - a[i]);
  const double permanent = std::fabs((b[i] - a[i]) * (c[j] - a[j])) + std::fabs((b[j] - a[j]) * (c[i] - a[i]));
  if (std::fabs(det) > 1e-14 * permanent) return det > 0 ? 1 : -1;
  Expansion<12> e;  // ab + bc + ca
  e.add(cross2(a[i], a[j], b[i], b[j]));
  e.add(cross2(b[i], b[j], c[i], c[j]));
  e.add(cross2(c[i], c[j], a[i], a[j]));
  return e.sign();
}

/// Exact sign of (b - a) . ((c - a) x (d - a)), given its floating-point value `det`.
inline int orient3d_sign(const double* a, const double* b, const double* c, const double* d, double det) {
  const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  const double w[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
  const double permanent = std::fabs(u[0]) * (std::fabs(v[1] * w[2]) + std::fabs(v[2] * w[1])) +
                           std::fabs(u[1]) * (std::fabs(v[0] * w[2]) + std::fabs(v[2] * w[0])) +
                           std::fabs(u[2]) * (std::fabs(v[0] * w[1]) + std::fabs(v[1] * w[0]));
  if (std::fabs(det) > 1e-14 * permanent) return det > 0 ? 1 : -1;
  // (b - a) . ((c - a) x (d - a)) = -det[[a 1] [b 1] [c 1] [d 1]], expanded along z with
  // the exact 2D minors of (x, y): jk = xj yk - xk yj.
  const auto pair = [](const double* j, const double* k) { return cross2(j[0], j[1], k[0], k[1]); };
  const Expansion<4> ab = pair(a, b), bc = pair(b, c), cd = pair(c, d), da = pair(d, a), ac = pair(a, c),
                     bd = pair(b, d);
  Expansion<12> minor_a, minor_b, minor_c, minor_d;
  minor_a.add(bc), minor_a.add(cd), minor_a.subtract(bd);  // bc + cd + db
  minor_b.add(ac), minor_b.add(cd), minor_b.add(da);                // ac + cd + da
  minor_c.add(ab), minor_c.add(bd), minor_c.add(da);                // ab + bd + da
  minor_d.add(ab), minor_d.add(bc), minor_d.subtract(ac);  // ab + bc + ca
  Expansion<96> total;  // -(az A - bz B + cz C - dz D)
  total.add_scaled(minor_a, -a[2]);
  total.add_scaled(minor_b, b[2]);
  total.add_scaled(minor_c, -c[2]);
  total.add_scaled(minor_d, d[2]);
  return total.sign();
}

}  // namespace hybridvr::exact
