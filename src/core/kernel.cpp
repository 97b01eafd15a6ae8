#include "kernel.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "cancel.h"
#include "column.h"
#include "schedule.h"
#include "stage3.h"

namespace hybridvr {
namespace {

/// w(D) with the kind fixed at compile time, so the per-sample loop has no switch.
template <KernelWeight Kind>
struct Weight {
  double epsilon, w_at_one;  // paper: 1 / (1 + e), so that w(1) = 0

  explicit Weight(double e) : epsilon(e), w_at_one(1.0 / (1.0 + e)) {}
  double operator()(double D) const {
    if (!(D < 1.0)) return 0.0;
    if constexpr (Kind == KernelWeight::Paper) return 1.0 / (D + epsilon) - w_at_one;
    if constexpr (Kind == KernelWeight::InverseSquare) {
      const double m = std::max(D, 0.05);
      return 1.0 / (m * m) - 1.0;
    }
    if constexpr (Kind == KernelWeight::Wendland) {
      const double u = 1.0 - D, u2 = u * u;
      return u2 * u2 * (4.0 * D + 1.0);
    }
    return 0.0;
  }
};

template <class F>
auto dispatch_weight(KernelWeight kind, double epsilon, F&& f) {
  switch (kind) {
    case KernelWeight::InverseSquare: return f(Weight<KernelWeight::InverseSquare>(epsilon));
    case KernelWeight::Wendland: return f(Weight<KernelWeight::Wendland>(epsilon));
    case KernelWeight::Paper: break;
  }
  return f(Weight<KernelWeight::Paper>(epsilon));
}

/// One point as the per-item kernel needs it.
struct Splat {
  double c[3];
  double R;
  double dv[kMaxChannels];          // value minus its channel's offset (NaN stays NaN)
  int channels;
};

Splat load_splat(const KernelPoints& points, int64_t i, double R) {
  Splat sp{};
  for (int k = 0; k < 3; ++k) sp.c[k] = points.centers[3 * i + k];
  sp.R = R;
  sp.channels = points.num_channels;
  for (int ch = 0; ch < points.num_channels; ++ch) sp.dv[ch] = points.values[ch][i] - points.offsets[ch];
  return sp;
}

/// Lattice indices k whose coordinate (k - offset) * scale may lie within `center` +- r
/// (inv_scale = 1 / scale): the solved range widened by one (the exact distance test
/// decides), clamped to [first, last] in double before the int conversion.
inline void index_range(double center, double r, double offset, double inv_scale, int first, int last, int& lo,
                        int& hi) {
  const double a = offset + (center - r) * inv_scale, b = offset + (center + r) * inv_scale;
  auto clamp = [&](double k) { return std::min(last + 1.0, std::max(first - 1.0, k)); };
  lo = std::max(first, int(clamp(std::floor(std::min(a, b)) - 1.0)));
  hi = std::min(last, int(clamp(std::ceil(std::max(a, b)) + 1.0)));
}

/// Stores NaN as the one quiet NaN, so a total never takes the empty marker's bits.
inline float to_total(double v) { return v == v ? float(v) : std::numeric_limits<float>::quiet_NaN(); }

/// The per-item kernel: adds point `sp`'s contributions to the samples of `rect` (a
/// region one thread owns) in slices [d0, d1]. Each slice, row and column range is
/// bounded by the sphere's cross-section; whether a sample counts is decided only by
/// d^2 < R^2, with d from the sample's position as ColumnSpace::sample_point puts it
/// (its weight then takes D = sqrt(d^2) / R).
template <class W>
bool splat_point(const Splat& sp, const W& weight, const ColumnSpace& space, const PixelRect& rect, int d0, int d1,
                 SampleStore& store, SampleCounts& counts, const int* ray_end = nullptr) {
  if (!(sp.R > 0.0)) return false;
  const double R2 = sp.R * sp.R, inv_R = 1.0 / sp.R;
  const int nc = sp.channels;
  bool updated = false;
  for (int s = d0; s <= d1; ++s) {
    if (cancel_requested()) break;  // one point may cover the whole frame: poll per slice
    const double z = space.slice_z(s), dz = z - sp.c[2];
    if (!(std::fabs(dz) < sp.R)) continue;  // then d >= |dz| >= R for every sample here
    const double r_slice = std::sqrt(std::max(0.0, R2 - dz * dz));
    const double lateral = space.perspective ? z : 1.0;  // camera x = ax(w) * lateral
    // Two divisions a slice, not two a row (the ranges are widened by one anyway).
    const double inv_x = 1.0 / (space.ax_scale * lateral), inv_y = 1.0 / (space.ay_scale * lateral);
    int h0, h1;
    index_range(sp.c[1], r_slice, space.ay_offset, inv_y, rect.y0, rect.y1, h0, h1);
    const int chunk = s / kChunkDepth, d_local = s % kChunkDepth;
    for (int h = h0; h <= h1; ++h) {
      const double dy = space.ay(h) * lateral - sp.c[1];
      const double r_row = std::sqrt(std::max(0.0, R2 - dz * dz - dy * dy));
      int w0, w1;
      index_range(sp.c[0], r_row, space.ax_offset, inv_x, rect.x0, rect.x1, w0, w1);
      for (int w = w0; w <= w1; ++w) {
        if (ray_end && s >= ray_end[(h % kTileSize) * kTileSize + w % kTileSize]) continue;
        double p[3];
        space.sample_point(w, h, s, p);
        const double ex = p[0] - sp.c[0], ey = p[1] - sp.c[1], ez = p[2] - sp.c[2];
        const double d2 = ex * ex + ey * ey + ez * ez;
        if (!(d2 < R2)) continue;  // outside the sphere: no square root, no division
        const double wgt = weight(std::sqrt(d2) * inv_R);
        if (!(wgt > 0.0)) continue;
        float totals[kMaxStoreChannels];
        for (int ch = 0; ch < nc; ++ch) totals[ch] = to_total(wgt * sp.dv[ch]);
        totals[nc] = float(wgt);
        const int tile = store.tile_of(w, h);
        float* brick = store.brick(tile, chunk);
        if (!brick) brick = store.touch_brick(tile, chunk);
        counts.written += add_sample(brick, SampleStore::offset_in_brick(w % kTileSize, h % kTileSize, d_local),
                                     nc + 1, totals);
        ++counts.updates;
        updated = true;
      }
    }
  }
  return updated;
}

/// Footprints and effective radii of `items` (all points when null).
void footprints_of(const KernelPoints& points, const std::vector<int64_t>* items, const Frame& frame,
                   double min_radius, int64_t large_element_samples, std::vector<Footprint>& fps,
                   std::vector<double>& radii) {
  const int64_t n = items ? int64_t(items->size()) : points.n;
  fps.resize(n), radii.resize(n);
#pragma omp parallel for schedule(static, 4096) if (n > kParallelFootprints)
  for (int64_t k = 0; k < n; ++k) {
    const int64_t i = items ? (*items)[k] : k;
    radii[k] = kernel_radius(points, i, frame, min_radius);
    fps[k] = kernel_footprint(points, i, frame, min_radius, large_element_samples);
  }
}

/// Samples points `items` (footprints `fps`, radii `radii`) with the shared region
/// scheduling; `wrote` (if given) flags the items that updated a sample.
void sample_items(const KernelPoints& points, const Frame& frame, const KernelOptions& options,
                  const std::vector<int64_t>& items, const std::vector<Footprint>& fps,
                  const std::vector<double>& radii, const std::vector<char>* tile_mask, SampleStore& store,
                  std::vector<uint8_t>* wrote, KernelStats& stats) {
  const ColumnSpace space = column_space(frame);
  SampleCounts counts;
  dispatch_weight(options.weight, options.epsilon, [&](const auto& weight) {
    sample_by_regions(fps, store.tiles_x(), store.tiles_y(), tile_mask, wrote, counts,
                      [&](int64_t k, const PixelRect& rect, SampleCounts& c) {
                        const Splat sp = load_splat(points, items[k], radii[k]);
                        return splat_point(sp, weight, space, rect, fps[k].d0, fps[k].d1, store, c);
                      });
    return 0;
  });
  stats.samples_written += counts.written;
  stats.kernel_updates += counts.updates;
}

void check_store(const KernelPoints& points, const Frame& frame, const SampleStore& store, const char* where) {
  const std::string w(where);
  if (!store.additive()) throw std::invalid_argument(w + ": the sample store is not additive");
  if (store.channels() != points.num_channels + 1)
    throw std::invalid_argument(w + ": the sample store has " + std::to_string(store.channels()) +
                                " channels, expected " + std::to_string(points.num_channels + 1) +
                                " (value channels + the weight total)");
  if (store.width() != frame.width || store.height() != frame.height || store.samples() != frame.samples)
    throw std::invalid_argument(w + ": frame and sample store sizes differ");
}

/// Stage-3 items of the kernel sampler: points of one KernelPoints.
class KernelWork : public Stage3Work {
 public:
  KernelWork(const KernelPoints& points, const Frame& frame, const KernelOptions& options, std::vector<int64_t> items)
      : points_(points), options_(options), space_(column_space(frame)), items_(std::move(items)) {
    footprints_of(points_, &items_, frame, options.min_radius, std::numeric_limits<int64_t>::max(), footprints,
                  radii_);
  }
  bool sample(int64_t k, const PixelRect& rect, int d0, int d1, const int* ray_end, SampleStore& store,
              SampleCounts& counts) const override {
    const Splat sp = load_splat(points_, items_[k], radii_[k]);
    return dispatch_weight(options_.weight, options_.epsilon, [&](const auto& weight) {
      return splat_point(sp, weight, space_, rect, d0, d1, store, counts, ray_end);
    });
  }

 private:
  KernelPoints points_;
  KernelOptions options_;
  ColumnSpace space_;
  std::vector<int64_t> items_;
  std::vector<double> radii_;
};

}  // namespace

std::unique_ptr<Stage3Work> kernel_stage3_work(const KernelPoints& points, const Frame& frame,
                                               const KernelOptions& options, std::vector<int64_t> items) {
  return std::make_unique<KernelWork>(points, frame, options, std::move(items));
}

bool parse_kernel_weight(const std::string& name, KernelWeight& out) {
  if (name == "paper") return out = KernelWeight::Paper, true;
  if (name == "inverse_square") return out = KernelWeight::InverseSquare, true;
  if (name == "wendland") return out = KernelWeight::Wendland, true;
  return false;
}

double kernel_weight(KernelWeight kind, double D, double epsilon) {
  return dispatch_weight(kind, epsilon, [&](const auto& weight) { return weight(D); });
}

double kernel_min_radius(const double c[3], const Frame& frame) {
  if (!frame.perspective) return 1.5 * std::max(2.0 * frame.parallel_scale / frame.height, frame.dz);
  const double z = std::max(c[2], frame.near);
  const double pixel = 2.0 * z * frame.tan_half / frame.height;
  const double t = frame.tan_half;
  const double corner_inv_cos = std::sqrt(1.0 + t * t * (1.0 + frame.aspect * frame.aspect));
  const double inv_cos = std::min(corner_inv_cos, std::sqrt(c[0] * c[0] + c[1] * c[1] + z * z) / z);
  return 1.5 * std::max(pixel, frame.dz * inv_cos);
}

double kernel_radius(const KernelPoints& points, int64_t i, const Frame& frame, double min_radius) {
  const double floor_radius = min_radius >= 0.0 ? min_radius : kernel_min_radius(points.centers + 3 * i, frame);
  return std::max(points.radii[i], floor_radius);
}

Footprint kernel_footprint(const KernelPoints& points, int64_t i, const Frame& frame, double min_radius,
                           int64_t large_element_samples) {
  const double R = kernel_radius(points, i, frame, min_radius);
  const double* c = points.centers + 3 * i;
  double corners[8][3];
  for (int k = 0; k < 8; ++k)
    for (int axis = 0; axis < 3; ++axis) corners[k][axis] = c[axis] + ((k >> axis) & 1 ? R : -R);
  return hull_footprint(corners, 8, frame, large_element_samples);
}

std::vector<int64_t> kernel_stage1(const KernelPoints& points, const Frame& frame, const KernelOptions& options,
                                   SampleStore& store, KernelStats& stats) {
  check_store(points, frame, store, "kernel_stage1");
  std::vector<Footprint> fps;
  std::vector<double> radii;
  footprints_of(points, nullptr, frame, options.min_radius, options.large_element_samples, fps, radii);
  std::vector<int64_t> small, deferred;
  std::vector<Footprint> small_fps;
  std::vector<double> small_radii;
  for (int64_t i = 0; i < points.n; ++i) {
    if (fps[i].status == Footprint::Culled) ++stats.elements_culled;
    else if (fps[i].status == Footprint::Large) deferred.push_back(i);
    else small.push_back(i), small_fps.push_back(fps[i]), small_radii.push_back(radii[i]);
  }
  stats.elements_sampled += int64_t(small.size());
  stats.elements_deferred += int64_t(deferred.size());
  sample_items(points, frame, options, small, small_fps, small_radii, nullptr, store, nullptr, stats);
  return deferred;
}

void kernel_stage3(const KernelPoints& points, const Frame& frame, const KernelOptions& options,
                   const std::vector<int64_t>& items, const std::vector<int32_t>& own_tiles, SampleStore& store,
                   KernelStats& stats) {
  check_store(points, frame, store, "kernel_stage3");
  std::vector<Footprint> fps;
  std::vector<double> radii;
  footprints_of(points, &items, frame, options.min_radius, std::numeric_limits<int64_t>::max(), fps, radii);
  for (const Footprint& fp : fps) stats.elements_culled += fp.status == Footprint::Culled;
  const std::vector<char> mask = own_tile_mask(own_tiles, store.num_tiles());
  std::vector<uint8_t> wrote(items.size(), 0);
  sample_items(points, frame, options, items, fps, radii, mask.empty() ? nullptr : &mask, store, &wrote, stats);
  for (uint8_t w : wrote) stats.elements_sampled += w;
}

}  // namespace hybridvr
