// The transfer function as compositing reads it (DESIGN "Transfer function and
// compositing"): float tables built once per frame, with the opacity correction
// 1 - (1 - a)^(L / unit_distance) turned into one exponential of an interpolated optical
// depth. The per-sample loop is composite_slice_kernel.h; the samples it leaves to the
// exact formula are handled by exact_corrected_opacity below.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "composite_slice.h"
#include "mesh_view.h"

namespace hybridvr {

/// The colour and opacity tables of one frame: planes of float entries, each with its
/// last entry repeated once so that entry i + 1 always exists, and the optical depth per
/// unit distance -ln(1 - a) instead of a (interpolating it lets one exponential give the
/// corrected opacity; +inf where a = 1).
struct ClassifyTables {
  std::vector<float> red, green, blue, optical_depth;
  Table1D opacity;  // the source table, for exact_corrected_opacity
  // Positions: t = (value - lo) * scale clamped to [0, last]; a collapsed domain has
  // scale = +inf, which puts values above lo at the last entry and the others at the
  // first, as Table1D does.
  double opacity_lo = 0.0, opacity_scale = 0.0, opacity_last = 0.0;
  int opacity_index_max = 0;  // max(size - 2, 0): entries i and i + 1 interpolate
  SliceTables slice_tables;   // the same, as the kernel reads them

  ClassifyTables(const Table1D& color_table, const Table1D& opacity_table) : opacity(opacity_table) {
    const int nc = color_table.size, no = opacity_table.size;
    red.resize(nc + 1), green.resize(nc + 1), blue.resize(nc + 1), optical_depth.resize(no + 1);
    for (int i = 0; i <= nc; ++i) {
      const float* rgb = color_table.entries + std::min(i, nc - 1) * color_table.stride;
      red[i] = rgb[0], green[i] = rgb[1], blue[i] = rgb[2];
    }
    for (int i = 0; i <= no; ++i) {
      const double a = opacity_table.entries[std::min(i, no - 1) * opacity_table.stride];
      optical_depth[i] = a >= 1.0 ? std::numeric_limits<float>::infinity() : float(-std::log1p(-std::max(0.0, a)));
    }
    const double collapsed = std::numeric_limits<double>::infinity();
    const double color_scale = color_table.scale > 0.0 ? color_table.scale : collapsed;
    opacity_lo = opacity_table.lo, opacity_scale = opacity_table.scale > 0.0 ? opacity_table.scale : collapsed;
    opacity_last = no - 1, opacity_index_max = std::max(no - 2, 0);
    slice_tables = SliceTables{red.data(),           green.data(),           blue.data(),
                               optical_depth.data(), color_table.lo,         opacity_lo,
                               float(color_scale),   float(opacity_scale),   float(nc - 1),
                               float(no - 1),        std::max(nc - 2, 0),    opacity_index_max};
  }
  ClassifyTables(const ClassifyTables&) = delete;  // slice_tables points into this object
  ClassifyTables& operator=(const ClassifyTables&) = delete;
};

/// Exact opacity of a sample over its ray segment, 1 - (1 - fade a)^exponent, for the
/// samples the float lanes leave out: next to a fully opaque table entry (infinite
/// optical depth: a is then the table's own linear interpolation) and faded kernel
/// samples (a from the interpolated optical depth, as for every other sample).
inline float exact_corrected_opacity(const ClassifyTables& t, double value, double exponent, double fade) {
  double position = (value - t.opacity_lo) * t.opacity_scale;
  position = position > 0.0 ? std::min(position, t.opacity_last) : 0.0;  // NaN too
  const int i = std::min(int(position), t.opacity_index_max);
  const double f = position - i;
  const double ta = t.optical_depth[i], tb = t.optical_depth[i + 1];
  const double a = fade * (std::isfinite(ta) && std::isfinite(tb) ? -std::expm1(-(ta + (tb - ta) * f))
                                                                  : double(t.opacity.lookup(value)));
  return a >= 1.0 ? 1.0f : float(-std::expm1(exponent * std::log1p(-a)));
}

}  // namespace hybridvr
