// Screen-space footprints: the lattice-point box an element, brick or kernel sphere can
// touch. Every sampler decides "small or large" (stage 1 or 3) and bins work to image
// tiles from these boxes, so they are computed by one function.
#pragma once
#include <cstdint>

#include "frame.h"

namespace hybridvr {

/// Below this many items a footprint loop runs on the calling thread: starting a parallel
/// region costs more than the loop (a rank of a many-rank job receives many small
/// packets; on a busy machine a region can wait a scheduler time slice for its threads).
constexpr int64_t kParallelFootprints = 2048;

/// Inclusive rectangle of pixel indices.
struct PixelRect {
  int x0, x1, y0, y1;
  bool empty() const { return x0 > x1 || y0 > y1; }
};

/// The lattice-point box something can touch, clamped to the sample grid.
struct Footprint {
  enum Status : uint8_t { Small, Large, Culled, Degenerate, Unsupported };
  int32_t x0, x1, y0, y1, d0, d1;
  int64_t lattice_points;  // lattice points inside the closed screen box, clamped
  Status status;

  static Footprint culled() { return Footprint{0, -1, 0, -1, 0, -1, 0, Culled}; }
};

/// Footprint of the convex hull of `n` camera-space points: under perspective the hull
/// is clipped at the near plane first (points behind the eye do not project). Status is
/// Large when the box holds more than `large_element_samples` lattice points.
Footprint hull_footprint(const double (*points)[3], int n, const Frame& frame, int64_t large_element_samples);

}  // namespace hybridvr
