#include "composite.h"

#include "cancel.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

namespace hybridvr {
namespace {

constexpr int kTilePixels = kTileSize * kTileSize;

/// exp(x) - 1 for x <= 0 to about 1e-7 relative: a Taylor polynomial near 0 (no
/// cancellation for the faint samples that dominate), else 2^n e^r with |r| <= ln2 / 2.
inline double expm1_nonpositive(double x) {
  if (x > -0.34657359027997264) {
    return x * (1 + x * (1.0 / 2 + x * (1.0 / 6 + x * (1.0 / 24 + x * (1.0 / 120 + x * (1.0 / 720 + x * (1.0 / 5040 + x / 40320)))))));
  }
  if (x < -700.0) return -1.0;
  const double n = std::floor(x * 1.4426950408889634 + 0.5);
  const double r = x - n * 0.6931471805599453;
  const double er = 1 + r * (1 + r * (1.0 / 2 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (1.0 / 720 + r / 5040))))));
  return std::ldexp(er, int(n)) - 1.0;
}

/// Optical depth per unit distance, -ln(1 - a), at each opacity table entry (inf where
/// a = 1): interpolating it instead of a lets one exp give the corrected opacity.
std::vector<double> optical_depth_table(const Table1D& opacity) {
  std::vector<double> tau(opacity.size);
  for (int i = 0; i < opacity.size; ++i) {
    const double a = opacity.entries[i * opacity.stride];
    tau[i] = a >= 1.0 ? std::numeric_limits<double>::infinity() : -std::log1p(-std::max(0.0, a));
  }
  return tau;
}

/// Opacity of a sample over its ray segment, 1 - (1 - a)^exponent, a from the table at v.
inline double corrected_opacity(const Table1D& opacity, const std::vector<double>& tau, double v, double exponent) {
  int i;
  double f;
  opacity.locate(v, i, f);
  const int j = opacity.size > 1 ? i + 1 : i;
  const double ta = tau[i], tb = tau[j];
  if (std::isfinite(ta) && std::isfinite(tb)) return -expm1_nonpositive(-exponent * (ta + (tb - ta) * f));
  const double a = opacity.lookup(v);  // next to a fully opaque entry: the exact formula
  return a >= 1.0 ? 1.0 : -std::expm1(exponent * std::log1p(-a));
}

/// corrected_opacity with the table opacity a scaled by `fade` in (0, 1) first (the
/// kernel's boundary fade): 1 - (1 - fade a)^exponent, with the same a as there.
inline double faded_opacity(const Table1D& opacity, const std::vector<double>& tau, double v, double exponent,
                            double fade) {
  int i;
  double f;
  opacity.locate(v, i, f);
  const int j = opacity.size > 1 ? i + 1 : i;
  const double ta = tau[i], tb = tau[j];
  const double a = std::isfinite(ta) && std::isfinite(tb) ? -expm1_nonpositive(-(ta + (tb - ta) * f)) : opacity.lookup(v);
  return -std::expm1(exponent * std::log1p(-fade * std::min(1.0, a)));
}

/// Per-pixel state of one tile's rays.
struct TileRays {
  float color[kTilePixels][3];
  float alpha[kTilePixels];
  float exponent[kTilePixels];  // segment length / unit distance
  int last_slice[kTilePixels];  // slices >= this are behind geometry (or off the image)
  bool done[kTilePixels];
};

void prepare_rays(const Frame& frame, const CompositeOptions& o, int tx0, int ty0, TileRays& rays, int& active) {
  active = 0;
  for (int y = 0; y < kTileSize; ++y)
    for (int x = 0; x < kTileSize; ++x) {
      const int p = y * kTileSize + x, w = tx0 + x, h = ty0 + y;
      rays.color[p][0] = rays.color[p][1] = rays.color[p][2] = rays.alpha[p] = 0.0f;
      const bool on_image = w < frame.width && h < frame.height;
      rays.done[p] = !on_image;
      rays.last_slice[p] = 0;
      if (!on_image) continue;
      ++active;
      const double cos_theta = frame.cos_theta(w, h);
      rays.exponent[p] = float(frame.dz / cos_theta / o.unit_distance);
      int last = frame.samples;
      if (o.background_depth) {
        const double depth = o.background_depth[int64_t(h) * frame.width + w];
        // Sample s lies at distance z_s / cos(theta) along the ray; keep those in front.
        if (depth != std::numeric_limits<double>::infinity()) {
          last = 0;
          while (last < frame.samples && frame.slice_z(last) / cos_theta < depth) ++last;
        }
      }
      rays.last_slice[p] = last;
    }
}

/// Composites one tile. Kernel = true reads kernel totals (CompositeOptions::weight_channel);
/// it is a separate instantiation so the loop over plain values stays as it was.
template <bool Kernel>
void composite_tile(const SampleStore& store, const Frame& frame, const CompositeOptions& o,
                    const std::vector<double>& tau, int tile, float* rgba, CompositeStats& stats) {
  const int tx0 = (tile % store.tiles_x()) * kTileSize, ty0 = (tile / store.tiles_x()) * kTileSize;
  TileRays rays;
  int active;
  prepare_rays(frame, o, tx0, ty0, rays, active);
  const float termination = float(o.early_termination);
  for (int chunk = 0; chunk < store.chunks() && active > 0; ++chunk) {
    const float* brick = store.brick(tile, chunk);
    if (!brick) continue;
    const float* color_plane = brick + o.color_channel * kBrickSamples;
    const float* opacity_plane = brick + o.opacity_channel * kBrickSamples;
    const float* weight_plane = Kernel ? brick + o.weight_channel * kBrickSamples : nullptr;
    for (int d = 0; d < kChunkDepth && active > 0; ++d) {
      const int s = chunk * kChunkDepth + d;
      if (s >= frame.samples) break;
      for (int p = 0; p < kTilePixels; ++p) {
        const int offset = d * kTilePixels + p;
        if (rays.done[p] || is_empty(brick[offset])) continue;
        if constexpr (Kernel) {
          if (!(weight_plane[offset] > 0.0f)) continue;  // sum(w) = 0: empty (the marker fails > too)
        }
        if (s >= rays.last_slice[p]) {
          rays.done[p] = true, --active;
          continue;
        }
        // Kernel values in double: the offset may be large next to the totals' spread.
        using Value = std::conditional_t<Kernel, double, float>;
        Value cv = color_plane[offset], ov = opacity_plane[offset];
        double fade = 1.0;
        if constexpr (Kernel) {
          const double sum_w = weight_plane[offset];
          cv = cv / sum_w + o.value_offset[o.color_channel];
          ov = ov / sum_w + o.value_offset[o.opacity_channel];
          if (o.fade_weight > 0.0) fade = std::min(1.0, sum_w / o.fade_weight);
        }
        if (cv != cv || ov != ov) {
          ++stats.samples_nan;
          continue;
        }
        ++stats.samples_composited;
        float corrected;
        if constexpr (Kernel) {
          corrected = float(fade < 1.0 ? faded_opacity(o.opacity, tau, ov, rays.exponent[p], fade)
                                       : corrected_opacity(o.opacity, tau, ov, rays.exponent[p]));
        } else {
          corrected = float(corrected_opacity(o.opacity, tau, ov, rays.exponent[p]));
        }
        if (!(corrected > 0.0f)) continue;
        const float weight = (1.0f - rays.alpha[p]) * corrected;
        float rgb[3];
        o.color.lookup3(cv, rgb);
        for (int k = 0; k < 3; ++k) rays.color[p][k] += weight * rgb[k];
        rays.alpha[p] += weight;
        if (rays.alpha[p] >= termination) {
          rays.done[p] = true, --active;
          ++stats.rays_terminated_early;
        }
      }
    }
  }
  for (int y = 0; y < kTileSize; ++y)
    for (int x = 0; x < kTileSize; ++x) {
      const int w = tx0 + x, h = ty0 + y, p = y * kTileSize + x;
      if (w >= frame.width || h >= frame.height) continue;
      float* out = rgba + (int64_t(h) * frame.width + w) * 4;
      const float a = rays.alpha[p];
      for (int k = 0; k < 3; ++k) out[k] = a > 0.0f ? rays.color[p][k] / a : 0.0f;
      out[3] = a;
    }
}

}  // namespace

void composite(const SampleStore& store, const Frame& frame, const CompositeOptions& options,
               const std::vector<int32_t>* tiles, float* rgba, CompositeStats& stats) {
  std::vector<int32_t> all;
  if (!tiles) {
    all.resize(store.num_tiles());
    for (int t = 0; t < store.num_tiles(); ++t) all[t] = t;
    tiles = &all;
  }
  const int64_t n = int64_t(tiles->size());
  const std::vector<double> tau = optical_depth_table(options.opacity);
  int64_t composited = 0, nans = 0, terminated = 0;
#pragma omp parallel for schedule(dynamic, 4) reduction(+ : composited, nans, terminated)
  for (int64_t i = 0; i < n; ++i) {
    if (cancel_requested()) continue;  // Ctrl-C: the caller raises once the loop is done
    CompositeStats local;
    if (options.weight_channel >= 0) composite_tile<true>(store, frame, options, tau, (*tiles)[i], rgba, local);
    else composite_tile<false>(store, frame, options, tau, (*tiles)[i], rgba, local);
    composited += local.samples_composited, nans += local.samples_nan, terminated += local.rays_terminated_early;
  }
  stats.samples_composited += composited;
  stats.samples_nan += nans;
  stats.rays_terminated_early += terminated;
}

}  // namespace hybridvr
