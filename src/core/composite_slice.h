// The compositing kernel: one depth slice of one tile, classified and blended front to
// back (DESIGN "Transfer function and compositing").
//
// A tile slice is kSliceRays contiguous rays in the sample store, so the kernel works on
// them in float vector lanes. It is compiled three times (composite_slice_kernel.h in
// composite_slice_{baseline,avx2,avx512}.cpp) and composite_slice() runs the widest
// variant the processor has, chosen once at run time: a wheel built for any x86-64 still
// uses AVX2 / AVX-512 where they exist. Every variant does the same IEEE operations in
// the same order (no FMA contraction: -ffp-contract=off), so a picture's bits never
// depend on the variant (tests/test_composite_simd.py).
//
// This header holds plain structs only: the variants are compiled with other instruction
// sets, and must share no inline function with the rest of the core.
#pragma once
#include <cstdint>

namespace hybridvr {

constexpr int kSliceRays = 256;  // kTileSize * kTileSize (checked in composite_slice.cpp)

/// The rays of one tile, as structures of arrays indexed by y * kTileSize + x.
struct TileRays {
  alignas(64) float red[kSliceRays];  // accumulated premultiplied colour C
  alignas(64) float green[kSliceRays];
  alignas(64) float blue[kSliceRays];
  alignas(64) float alpha[kSliceRays];     // accumulated opacity A
  alignas(64) float exponent[kSliceRays];  // ray segment length / unit distance
  alignas(64) int32_t ray_end[kSliceRays];  // slices >= this are not composited (0: done)
  alignas(64) int32_t ray_begin[kSliceRays];  // slices < this are not composited (clip planes)
};

/// One slice of one tile in the store: kSliceRays floats per plane.
struct SlicePlanes {
  const float* marker;   // channel 0: where the empty marker lives
  const float* color;    // the colour field's values (kernel stores: totals)
  const float* opacity;  // the opacity field's values (kernel stores: totals)
  const float* weight;   // kernel stores: sum(w); nullptr for stores of values
};

/// The frame's transfer-function tables as the kernel reads them (see ClassifyTables).
struct SliceTables {
  const float *red, *green, *blue, *optical_depth;
  double color_lo, opacity_lo;
  float color_scale, opacity_scale, color_last, opacity_last;
  int32_t color_index_max, opacity_index_max;
};

/// Kernel stores: value = total / sum(w) + offset, and the table opacity is faded by
/// min(1, sum(w) / fade_weight) when fade_weight > 0 (DESIGN "Kernel-based sampling").
struct KernelValues {
  double color_offset = 0.0, opacity_offset = 0.0, fade_weight = 0.0;
};

struct SliceCounts {
  int64_t composited = 0, nan = 0, terminated = 0;
  int active = 0;  // after a blended slice: rays that still need slices after it
};

/// What the classification pass leaves for the blend: per ray the sample's colour and
/// corrected opacity (0 where there is none), and which samples need the exact formula.
struct ClassifiedSlice {
  alignas(64) float red[kSliceRays];
  alignas(64) float green[kSliceRays];
  alignas(64) float blue[kSliceRays];
  alignas(64) float opacity[kSliceRays];
  alignas(64) int32_t exact[kSliceRays];
  bool any_exact, any_present;
};

/// Composites slice `s` (planes: that slice's samples) into `rays`. `kernel` is null for
/// stores of values. Returns false, changing nothing, when the slice holds no sample for
/// the rays that still need it; else sets counts.active to the rays whose ray_end is
/// beyond s + 1.
struct ClassifyTables;
bool composite_slice(const SlicePlanes& planes, int s, const ClassifyTables& tables, const KernelValues* kernel,
                     float termination, TileRays& rays, SliceCounts& counts);

/// The variant composite_slice runs: 0 baseline x86-64 (SSE2), 1 AVX2, 2 AVX-512.
/// HYBRIDVR_SIMD=baseline|avx2|avx512 in the environment caps it (for tests and
/// benchmarks); it is read once, at the first call.
int simd_level();
const char* simd_level_name(int level);
/// out[i] = 1 - exp(-x[i]) as the chosen variant's lanes compute it (a test hook).
void corrected_opacity_lanes(const float* x, float* out, int64_t n);

}  // namespace hybridvr
