// Kernel-based sampler (PAPER "Sampler 2", DESIGN "Kernel-based sampling"), split into
// the paper's two stages like the rasterizer.
//
// Every point (a PointCloud point, or an element's centre with its value there) adds
// w(d / R) (v - offset) and w(d / R) to the totals of each sample within its radius R,
// d being the world (= camera-space) distance from the sample to the point. The store
// is additive (sample_store.h): channels = value channels + 1, the last holding sum(w).
// Stage 1 samples the points whose kernel sphere covers few lattice points and returns
// the others; stage 3 samples given points over the tiles a process owns. Both go
// through the shared region scheduler (schedule.h), so the totals of one sample are
// always summed in the same order, whatever the thread count.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "footprint.h"
#include "frame.h"
#include "mesh_view.h"
#include "sample_store.h"
#include "stage3.h"

namespace hybridvr {

/// The weight w(D) of a point at relative distance D = d / R (zero for D >= 1).
enum class KernelWeight { Paper, InverseSquare, Wendland };

/// Parses "paper", "inverse_square", "wendland"; false for any other name.
bool parse_kernel_weight(const std::string& name, KernelWeight& out);

/// w(D) for 0 <= D < 1: paper 1/(D + e) - 1/(1 + e); inverse_square 1/max(D, 0.05)^2 - 1;
/// wendland (1 - D)^4 (4 D + 1). Zero for D >= 1 (and for NaN).
double kernel_weight(KernelWeight kind, double D, double epsilon);

/// The kernel points, as the bindings hand them over (Python validated them: finite
/// centres and radii).
struct KernelPoints {
  const double* centers = nullptr;  // (n, 3) camera space
  const double* radii = nullptr;    // (n,) R_max, world units (camera space is a rigid motion of world space)
  int64_t n = 0;
  int num_channels = 1;  // 1 or 2 value channels
  const double* values[kMaxChannels] = {nullptr, nullptr};  // (n,) each; NaN allowed
  double offsets[kMaxChannels] = {0.0, 0.0};                // subtracted before accumulating
};

struct KernelOptions {
  KernelWeight weight = KernelWeight::Paper;
  double epsilon = 0.1;
  /// Radius floor R_min in world units: >= 0 is that floor (0: none); < 0 is DESIGN's
  /// default, 1.5 sample spacings at the point's depth (see kernel_min_radius).
  double min_radius = -1.0;
  /// A point whose kernel sphere's screen box holds more lattice points is large.
  int64_t large_element_samples = 100;
};

struct KernelStats {
  int64_t elements_sampled = 0;   // stage 1: small points sampled; stage 3: points that updated a sample here
  int64_t elements_deferred = 0;  // stage 1: large points returned
  int64_t elements_culled = 0;    // kernel sphere entirely outside the sample grid
  int64_t samples_written = 0;    // slots newly filled (distinct samples touched)
  int64_t kernel_updates = 0;     // weight updates with w > 0
};

/// DESIGN's default radius floor for a point at camera-space position c: 1.5 x the larger
/// of the pixel footprint at depth z and the ray step dz / cos(theta) of the ray through
/// c. Under perspective z is clamped to >= near (a point in front of the near plane only
/// reaches samples at near or beyond) and 1 / cos(theta) to at most the image corner's
/// (no ray of the image is steeper), so the floor stays finite for any position.
double kernel_min_radius(const double c[3], const Frame& frame);

/// The effective radius R = max(R_max, R_min) of point i, world units.
double kernel_radius(const KernelPoints& points, int64_t i, const Frame& frame, double min_radius);

/// Screen footprint of point i's kernel sphere: the box of the camera-space cube
/// [c - R, c + R] (conservative), Large above `large_element_samples` lattice points.
Footprint kernel_footprint(const KernelPoints& points, int64_t i, const Frame& frame, double min_radius,
                           int64_t large_element_samples);

/// Stage 1: adds the small points' contributions to `store`; returns the indices of the
/// deferred (large) points, in order.
std::vector<int64_t> kernel_stage1(const KernelPoints& points, const Frame& frame, const KernelOptions& options,
                                   SampleStore& store, KernelStats& stats);

/// Stage 3: adds the contributions of points `items` over the tiles in `own_tiles` only.
void kernel_stage3(const KernelPoints& points, const Frame& frame, const KernelOptions& options,
                   const std::vector<int64_t>& items, const std::vector<int32_t>& own_tiles, SampleStore& store,
                   KernelStats& stats);

/// Points `items` as stage-3 work for stage3_composite (the arrays must outlive it).
std::unique_ptr<Stage3Work> kernel_stage3_work(const KernelPoints& points, const Frame& frame,
                                               const KernelOptions& options, std::vector<int64_t> items);

}  // namespace hybridvr
