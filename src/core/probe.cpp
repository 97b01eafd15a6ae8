#include "probe.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hybridvr {

double OpticalDepthTable::at(double v) const {
  if (std::isnan(v)) return 0.0;  // NaN samples are transparent
  if (v <= lo || size < 2 || !(hi > lo)) return values[0];
  if (v >= hi) return values[size - 1];
  const double f = (v - lo) / (hi - lo) * double(size - 1);
  const int64_t j = std::min<int64_t>(int64_t(f), size - 2);
  const double t = f - double(j);
  return values[j] + t * (values[j + 1] - values[j]);
}

namespace {

constexpr int kFaces[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};  // opposite each vertex

/// Barycentric coordinate i of a tet as the linear function n . p - c (1 at vertex i, 0
/// on the opposite face); false for a degenerate tet.
bool barycentric_planes(const double (&v)[4][3], double (&plane)[4][4]) {
  for (int i = 0; i < 4; ++i) {
    const double* a = v[kFaces[i][0]];
    const double* b = v[kFaces[i][1]];
    const double* c = v[kFaces[i][2]];
    const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
    const double scale = 1.0 / (n[0] * (v[i][0] - a[0]) + n[1] * (v[i][1] - a[1]) + n[2] * (v[i][2] - a[2]));
    for (double& x : n) x *= scale;
    plane[i][0] = n[0], plane[i][1] = n[1], plane[i][2] = n[2];
    plane[i][3] = n[0] * a[0] + n[1] * a[1] + n[2] * a[2];
    for (double x : plane[i])
      if (!std::isfinite(x)) return false;
  }
  return true;
}

}  // namespace

void probe_tets(const double* xyz, const double* values, bool per_node, const int64_t* spans, int64_t m,
                const ProbeRays& rays, const OpticalDepthTable& kappa, double weight, double* slices_out,
                double* tau_out) {
  const double inf = std::numeric_limits<double>::infinity();
  for (int64_t t = 0; t < m; ++t) {
    const int64_t fx = spans[t], nx = spans[m + t], fy = spans[2 * m + t], ny = spans[3 * m + t];
    if (nx <= 0 || ny <= 0) continue;
    double v[4][3], plane[4][4], node[4];
    for (int i = 0; i < 4; ++i) {
      for (int k = 0; k < 3; ++k) v[i][k] = xyz[(k * 4 + i) * m + t];
      node[i] = per_node ? values[i * m + t] : values[t];
    }
    if (!barycentric_planes(v, plane)) continue;
    for (int64_t row = fy; row < fy + ny; ++row)
      for (int64_t col = fx; col < fx + nx; ++col) {
        const int64_t r = row * rays.rays_x + col;
        // Along the ray (x0 + z dx, y0 + z dy, z): lambda_i = A_i z + B_i >= 0 inside.
        double z_lo = -inf, z_hi = inf, alpha = 0.0, beta = per_node ? 0.0 : node[0];
        for (int i = 0; i < 4; ++i) {
          const double A = plane[i][0] * rays.dx[r] + plane[i][1] * rays.dy[r] + plane[i][2];
          double B = -plane[i][3];
          if (!rays.perspective) B += plane[i][0] * rays.x0[r] + plane[i][1] * rays.y0[r];
          if (A > 0) z_lo = std::max(z_lo, -B / A);
          else if (A < 0) z_hi = std::min(z_hi, -B / A);
          else if (B < 0) z_hi = -inf;
          if (per_node) alpha += A * node[i], beta += B * node[i];
        }
        z_lo = std::max(z_lo, rays.near), z_hi = std::min(z_hi, rays.far);
        if (!(z_lo <= z_hi)) continue;
        const int64_t s_lo = std::max<int64_t>(int64_t(std::ceil((z_lo - rays.near) / rays.dz - 0.5)), 0);
        const int64_t s_hi = std::min<int64_t>(int64_t(std::floor((z_hi - rays.near) / rays.dz - 0.5)),
                                               rays.end_slice[r] - 1);
        // The window pieces of the segment: slices and the value at each piece's middle.
        for (int64_t b = s_lo / rays.bin; s_lo <= s_hi && b <= s_hi / rays.bin; ++b) {
          const int64_t first = std::max(s_lo, b * rays.bin), last = std::min(s_hi, b * rays.bin + rays.bin - 1);
          const double slices = double(last - first + 1);
          const double z_mid = rays.near + (0.5 * double(first + last) + 0.5) * rays.dz;
          const double tau = slices * kappa.at(alpha * z_mid + beta) * rays.secant[r] * (rays.dz / kappa.unit_distance);
          slices_out[r * rays.bins + b] += weight * slices;
          tau_out[r * rays.bins + b] += weight * tau;
        }
      }
  }
}

}  // namespace hybridvr
