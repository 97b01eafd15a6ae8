// The inverse isoparametric map, written once for every shape (Newton's method).
#pragma once
#include <cmath>

namespace hybridvr {

/// Tolerances shared by every shape.
struct ParametricTolerance {
  static constexpr int max_iterations = 20;
  static constexpr double step = 1e-11;  // converged when the parametric step is below this
};

/// Parametric coordinates of world point `target` in the element with nodes `x`
/// (any consistent frame, e.g. camera space). `p` holds the first guess on entry
/// (a neighbouring sample's answer converges in one or two steps) and the answer on exit.
/// Returns false when the Jacobian is singular or Newton does not converge.
template <class Shape>
bool world_to_parametric(const double (&x)[Shape::num_nodes][3], const double target[3],
                         double p[3]) {
  for (int iter = 0; iter < ParametricTolerance::max_iterations; ++iter) {
    double n[Shape::num_nodes], d[Shape::num_nodes][3];
    Shape::shape_functions(p, n);
    Shape::derivatives(p, d);
    double residual[3] = {-target[0], -target[1], -target[2]};
    double jac[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};  // jac[k][j] = d world_k / d p_j
    for (int i = 0; i < Shape::num_nodes; ++i)
      for (int k = 0; k < 3; ++k) {
        residual[k] += n[i] * x[i][k];
        for (int j = 0; j < 3; ++j) jac[k][j] += x[i][k] * d[i][j];
      }
    const double c00 = jac[1][1] * jac[2][2] - jac[1][2] * jac[2][1];
    const double c01 = jac[1][2] * jac[2][0] - jac[1][0] * jac[2][2];
    const double c02 = jac[1][0] * jac[2][1] - jac[1][1] * jac[2][0];
    const double det = jac[0][0] * c00 + jac[0][1] * c01 + jac[0][2] * c02;
    if (det == 0.0 || !std::isfinite(det)) return false;
    const double inv = 1.0 / det;
    // Cramer's rule for jac * delta = residual.
    double delta[3];
    delta[0] = inv * (residual[0] * c00 + residual[1] * (jac[0][2] * jac[2][1] - jac[0][1] * jac[2][2]) +
                      residual[2] * (jac[0][1] * jac[1][2] - jac[0][2] * jac[1][1]));
    delta[1] = inv * (residual[0] * c01 + residual[1] * (jac[0][0] * jac[2][2] - jac[0][2] * jac[2][0]) +
                      residual[2] * (jac[0][2] * jac[1][0] - jac[0][0] * jac[1][2]));
    delta[2] = inv * (residual[0] * c02 + residual[1] * (jac[0][1] * jac[2][0] - jac[0][0] * jac[2][1]) +
                      residual[2] * (jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0]));
    double step = 0.0;
    for (int k = 0; k < 3; ++k) {
      // Keep iterates near the element so a collapsed corner cannot throw Newton far away.
      p[k] = std::fmin(2.0, std::fmax(-1.0, p[k] - delta[k]));
      step = std::fmax(step, std::fabs(delta[k]));
    }
    if (step < ParametricTolerance::step) return true;
  }
  return false;
}

/// Value of a node field at parametric point `p`.
template <class Shape>
double interpolate(const double p[3], const double (&node_values)[Shape::num_nodes]) {
  double n[Shape::num_nodes];
  Shape::shape_functions(p, n);
  double v = 0.0;
  for (int i = 0; i < Shape::num_nodes; ++i) v += n[i] * node_values[i];
  return v;
}

}  // namespace hybridvr
