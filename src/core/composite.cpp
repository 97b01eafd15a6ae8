#include "composite.h"

#include "cancel.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

namespace hybridvr {
namespace {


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

}  // namespace

std::vector<double> optical_depth_table(const Table1D& opacity) {
  std::vector<double> tau(opacity.size);
  for (int i = 0; i < opacity.size; ++i) {
    const double a = opacity.entries[i * opacity.stride];
    tau[i] = a >= 1.0 ? std::numeric_limits<double>::infinity() : -std::log1p(-std::max(0.0, a));
  }
  return tau;
}

namespace {

/// corrected_opacity with the table position (i, f) of v already located.
inline double corrected_opacity_at(const Table1D& opacity, const std::vector<double>& tau, int i, double f, double v,
                                   double exponent) {
  const int j = opacity.size > 1 ? i + 1 : i;
  const double ta = tau[i], tb = tau[j];
  if (std::isfinite(ta) && std::isfinite(tb)) return -expm1_nonpositive(-exponent * (ta + (tb - ta) * f));
  const double a = opacity.lookup(v);  // next to a fully opaque entry: the exact formula
  return a >= 1.0 ? 1.0 : -std::expm1(exponent * std::log1p(-a));
}

/// Opacity of a sample over its ray segment, 1 - (1 - a)^exponent, a from the table at v.
inline double corrected_opacity(const Table1D& opacity, const std::vector<double>& tau, double v, double exponent) {
  int i;
  double f;
  opacity.locate(v, i, f);
  return corrected_opacity_at(opacity, tau, i, f, v, exponent);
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

}  // namespace

TileCompositor::TileCompositor(const SampleStore& store, const Frame& frame, const CompositeOptions& options,
                               const std::vector<double>& tau)
    : store_(store), frame_(frame), o_(options), tau_(tau) {}

void TileCompositor::begin(int tile, unsigned quarters) {
  tile_ = tile;
  tx0_ = (tile % store_.tiles_x()) * kTileSize, ty0_ = (tile / store_.tiles_x()) * kTileSize;
  active_ = 0;
  for (int y = 0; y < kTileSize; ++y)
    for (int x = 0; x < kTileSize; ++x) {
      const int p = y * kTileSize + x, w = tx0_ + x, h = ty0_ + y;
      color_[p][0] = color_[p][1] = color_[p][2] = alpha_[p] = 0.0f;
      const bool on_image = w < frame_.width && h < frame_.height && (quarters & quarter_bit(x, y));
      done_[p] = !on_image;
      last_slice_[p] = ray_end_[p] = 0;
      if (!on_image) continue;
      ++active_;
      const double cos_theta = frame_.cos_theta(w, h);
      exponent_[p] = float(frame_.dz / cos_theta / o_.unit_distance);
      int last = frame_.samples;
      if (o_.background_depth) {
        const double depth = o_.background_depth[int64_t(h) * frame_.width + w];
        // Sample s lies at distance z_s / cos(theta) along the ray; keep those in front.
        if (depth != std::numeric_limits<double>::infinity()) {
          last = 0;
          while (last < frame_.samples && frame_.slice_z(last) / cos_theta < depth) ++last;
        }
      }
      last_slice_[p] = ray_end_[p] = last;
    }
}

void TileCompositor::add_slices(int s_begin, int s_end) {
  if (o_.weight_channel >= 0) add_slices_impl<true>(s_begin, s_end);
  else add_slices_impl<false>(s_begin, s_end);
}

inline void TileCompositor::end_ray(int p) {
  done_[p] = true, ray_end_[p] = 0, --active_;
}

/// Kernel = true reads kernel totals (CompositeOptions::weight_channel); it is a
/// separate instantiation so the loop over plain values stays as it was.
template <bool Kernel>
void TileCompositor::add_slices_impl(int s_begin, int s_end) {
  const CompositeOptions& o = o_;
  const float termination = float(o.early_termination);
  // The colour and opacity of one field over one domain: locate each sample once.
  const bool shared_lookup = !Kernel && o.color_channel == o.opacity_channel && o.color.size == o.opacity.size &&
                             o.color.lo == o.opacity.lo && o.color.hi == o.opacity.hi;
  s_end = std::min(s_end, frame_.samples);
  for (int s = s_begin; s < s_end && active_ > 0;) {
    const int chunk = s / kChunkDepth, chunk_end = std::min(s_end, (chunk + 1) * kChunkDepth);
    const float* brick = store_.brick(tile_, chunk);
    if (!brick) {
      s = chunk_end;
      continue;
    }
    const float* color_plane = brick + o.color_channel * kBrickSamples;
    const float* opacity_plane = brick + o.opacity_channel * kBrickSamples;
    const float* weight_plane = Kernel ? brick + o.weight_channel * kBrickSamples : nullptr;
    for (; s < chunk_end && active_ > 0; ++s) {
      const int d = s - chunk * kChunkDepth;
      for (int p = 0; p < kTilePixels; ++p) {
        const int offset = d * kTilePixels + p;
        if (done_[p] || is_empty(brick[offset])) continue;
        if constexpr (Kernel) {
          if (!(weight_plane[offset] > 0.0f)) continue;  // sum(w) = 0: empty (the marker fails > too)
        }
        if (s >= last_slice_[p]) {
          end_ray(p);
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
          corrected = float(fade < 1.0 ? faded_opacity(o.opacity, tau_, ov, exponent_[p], fade)
                                       : corrected_opacity(o.opacity, tau_, ov, exponent_[p]));
        } else if (shared_lookup) {  // one table position serves opacity and colour
          int i;
          double t;
          o.opacity.locate(ov, i, t);
          corrected = float(corrected_opacity_at(o.opacity, tau_, i, t, ov, exponent_[p]));
          if (!(corrected > 0.0f)) continue;
          const float weight = (1.0f - alpha_[p]) * corrected;
          float rgb[3];
          o.color.interpolate3(i, t, rgb);
          for (int k = 0; k < 3; ++k) color_[p][k] += weight * rgb[k];
          alpha_[p] += weight;
          if (alpha_[p] >= termination) {
            end_ray(p);
            ++stats.rays_terminated_early;
          }
          continue;
        } else {
          corrected = float(corrected_opacity(o.opacity, tau_, ov, exponent_[p]));
        }
        if (!(corrected > 0.0f)) continue;
        const float weight = (1.0f - alpha_[p]) * corrected;
        float rgb[3];
        o.color.lookup3(cv, rgb);
        for (int k = 0; k < 3; ++k) color_[p][k] += weight * rgb[k];
        alpha_[p] += weight;
        if (alpha_[p] >= termination) {
          end_ray(p);
          ++stats.rays_terminated_early;
        }
      }
    }
  }
}

void TileCompositor::finish(float* rgba) const {
  for (int y = 0; y < kTileSize; ++y)
    for (int x = 0; x < kTileSize; ++x) {
      const int w = tx0_ + x, h = ty0_ + y, p = y * kTileSize + x;
      if (w >= frame_.width || h >= frame_.height) continue;
      float* out = rgba + (int64_t(h) * frame_.width + w) * 4;
      const float a = alpha_[p];
      for (int k = 0; k < 3; ++k) out[k] = a > 0.0f ? color_[p][k] / a : 0.0f;
      out[3] = a;
    }
}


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
    TileCompositor tile(store, frame, options, tau);
    tile.begin((*tiles)[i]);
    tile.add_slices(0, frame.samples);
    tile.finish(rgba);
    const CompositeStats& local = tile.stats;
    composited += local.samples_composited, nans += local.samples_nan, terminated += local.rays_terminated_early;
  }
  stats.samples_composited += composited;
  stats.samples_nan += nans;
  stats.rays_terminated_early += terminated;
}

}  // namespace hybridvr
