// Probe rays of the image partition (hybridvr/parallel/partition.py, docs/parallel.md):
// how many slices, and how much optical depth, each deferred tetrahedron puts along a
// sparse grid of rays, per depth bin. A prediction of stage 3's work, not a sampler: it
// is exact along each ray but only the partition uses it, never the picture.
#pragma once
#include <cstdint>
#include <vector>

namespace hybridvr {

/// The probe rays and the frame's depth lattice. Ray r starts at (x0[r], y0[r], 0) in
/// camera space and runs along (dx[r], dy[r], 1) (parallel projection: dx = dy = 0).
struct ProbeRays {
  const double *x0, *y0, *dx, *dy;
  const double* secant;       // ray length per unit depth
  const int64_t* end_slice;   // slices >= this are behind background geometry
  int64_t rays_x;             // rays per row (ray index = row * rays_x + column)
  bool perspective;
  double near, far, dz;       // slice s lies at depth near + (s + 0.5) dz
  int64_t samples, bin, bins;  // slices, slices per depth bin, bins per ray
};

/// Opacity as optical depth per unit distance, -ln(1 - a), tabulated over [lo, hi].
struct OpticalDepthTable {
  const double* values;
  int64_t size;
  double lo, hi, unit_distance;
  double at(double v) const;  // linear interpolation, clamped; NaN -> 0
};

/// Adds, for tets m (vertices xyz[k][i][t]: coordinate k of vertex i of tet t, camera
/// space; node values values[i][t], or one cell value values[0][t] when per_node is
/// false) and the probe rays inside each tet's screen box (spans: first column, columns,
/// first row, rows), weight x (slices) into slices_out and weight x (optical depth) into
/// tau_out, both (rays x bins).
void probe_tets(const double* xyz, const double* values, bool per_node, const int64_t* spans, int64_t m,
                const ProbeRays& rays, const OpticalDepthTable& kappa, double weight, double* slices_out,
                double* tau_out);

}  // namespace hybridvr
