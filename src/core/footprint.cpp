#include "footprint.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hybridvr {

namespace {
constexpr double kLatticeEps = 1e-7;  // screen units: keeps lattice points on a box face
}

Footprint hull_footprint(const double (*points)[3], int n, const Frame& frame, int64_t large_element_samples) {
  Footprint fp = Footprint::culled();
  double zmin = points[0][2], zmax = zmin;
  for (int i = 1; i < n; ++i) zmin = std::min(zmin, points[i][2]), zmax = std::max(zmax, points[i][2]);
  if (zmax < frame.near || zmin > frame.far) return fp;
  double sx0 = std::numeric_limits<double>::infinity(), sx1 = -sx0, sy0 = sx0, sy1 = -sx0;
  auto add = [&](double x, double y, double z) {
    const double X = x * frame.x_scale(z) + frame.x_offset(), Y = y * frame.y_scale(z) + frame.y_offset();
    sx0 = std::min(sx0, X), sx1 = std::max(sx1, X), sy0 = std::min(sy0, Y), sy1 = std::max(sy1, Y);
  };
  // The clipped hull's corners are the points in front plus the crossings of the
  // segments between a point in front and one behind.
  const double z_cut = frame.perspective ? frame.near : -std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    if (points[i][2] >= z_cut) add(points[i][0], points[i][1], points[i][2]);
    for (int j = i + 1; j < n && zmin < z_cut; ++j) {
      const double *a = points[i], *b = points[j];
      if ((a[2] < z_cut) == (b[2] < z_cut)) continue;
      const double t = (z_cut - a[2]) / (b[2] - a[2]);
      add(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), z_cut);
    }
  }
  const double dmin = frame.depth_of(std::max(zmin, frame.near)), dmax = frame.depth_of(zmax);
  if (sx1 < -0.5 || sx0 > frame.width - 0.5 || sy1 < -0.5 || sy0 > frame.height - 0.5 || dmax < -0.5 ||
      dmin > frame.samples - 0.5)
    return fp;
  // Clamp in double before converting: a box far outside the grid must not overflow int.
  auto lower = [](double v, int limit) { return int(std::max(0.0, std::min(double(limit), std::ceil(v - kLatticeEps)))); };
  auto upper = [](double v, int limit) { return int(std::max(-1.0, std::min(double(limit), std::floor(v + kLatticeEps)))); };
  fp.x0 = lower(sx0, frame.width), fp.x1 = upper(sx1, frame.width - 1);
  fp.y0 = lower(sy0, frame.height), fp.y1 = upper(sy1, frame.height - 1);
  fp.d0 = lower(dmin, frame.samples), fp.d1 = upper(dmax, frame.samples - 1);
  if (fp.x0 <= fp.x1 && fp.y0 <= fp.y1 && fp.d0 <= fp.d1)
    fp.lattice_points = int64_t(fp.x1 - fp.x0 + 1) * (fp.y1 - fp.y0 + 1) * (fp.d1 - fp.d0 + 1);
  fp.status = fp.lattice_points > large_element_samples ? Footprint::Large : Footprint::Small;
  return fp;
}

}  // namespace hybridvr
