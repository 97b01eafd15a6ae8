#include "composite_slice.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>

#include "classify.h"
#include "sample_store.h"

namespace hybridvr {

static_assert(kSliceRays == kTileSize * kTileSize, "a slice of a tile is kSliceRays rays");

// The variants, one per instruction set (composite_slice_<isa>.cpp).
void classify_slice_baseline(const SlicePlanes&, int, const SliceTables&, const KernelValues*, const TileRays&,
                             ClassifiedSlice&, SliceCounts&);
void blend_slice_baseline(const ClassifiedSlice&, int, float, TileRays&, SliceCounts&);
void one_minus_exp_neg_baseline(const float*, float*, int64_t);
#if HYBRIDVR_X86_VARIANTS
void classify_slice_avx2(const SlicePlanes&, int, const SliceTables&, const KernelValues*, const TileRays&,
                         ClassifiedSlice&, SliceCounts&);
void blend_slice_avx2(const ClassifiedSlice&, int, float, TileRays&, SliceCounts&);
void one_minus_exp_neg_avx2(const float*, float*, int64_t);
void classify_slice_avx512(const SlicePlanes&, int, const SliceTables&, const KernelValues*, const TileRays&,
                           ClassifiedSlice&, SliceCounts&);
void blend_slice_avx512(const ClassifiedSlice&, int, float, TileRays&, SliceCounts&);
void one_minus_exp_neg_avx512(const float*, float*, int64_t);
#endif

namespace {

struct Variant {
  void (*classify)(const SlicePlanes&, int, const SliceTables&, const KernelValues*, const TileRays&, ClassifiedSlice&,
                   SliceCounts&);
  void (*blend)(const ClassifiedSlice&, int, float, TileRays&, SliceCounts&);
  void (*one_minus_exp_neg)(const float*, float*, int64_t);
};

int detect_simd_level() {
  int level = 0;
#if HYBRIDVR_X86_VARIANTS
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2")) level = 1;
  if (level == 1 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl"))
    level = 2;
#endif
  if (const char* cap = std::getenv("HYBRIDVR_SIMD")) {
    int most = level;
    if (std::strcmp(cap, "baseline") == 0) most = 0;
    else if (std::strcmp(cap, "avx2") == 0) most = 1;
    if (most < level) level = most;
  }
  return level;
}

Variant variant(int level) {
#if HYBRIDVR_X86_VARIANTS
  if (level == 2) return {classify_slice_avx512, blend_slice_avx512, one_minus_exp_neg_avx512};
  if (level == 1) return {classify_slice_avx2, blend_slice_avx2, one_minus_exp_neg_avx2};
#endif
  (void)level;
  return {classify_slice_baseline, blend_slice_baseline, one_minus_exp_neg_baseline};
}

const Variant& chosen_variant() {
  static const Variant chosen = variant(simd_level());
  return chosen;
}

}  // namespace

int simd_level() {
  static const int level = detect_simd_level();
  return level;
}

void corrected_opacity_lanes(const float* x, float* out, int64_t n) { chosen_variant().one_minus_exp_neg(x, out, n); }

const char* simd_level_name(int level) {
  static const char* const names[] = {"baseline", "avx2", "avx512"};
  return level >= 0 && level <= 2 ? names[level] : "unknown";
}

bool composite_slice(const SlicePlanes& planes, int s, const ClassifyTables& tables, const KernelValues* kernel,
                     float termination, TileRays& rays, SliceCounts& counts) {
  const Variant& chosen = chosen_variant();
  ClassifiedSlice classified;
  chosen.classify(planes, s, tables.slice_tables, kernel, rays, classified, counts);
  if (!classified.any_present) return false;
  if (classified.any_exact) {
    for (int p = 0; p < kSliceRays; ++p) {
      if (!classified.exact[p]) continue;
      double opacity, fade = 1.0;  // as the lanes compute them
      if (kernel) {
        const double sum_w = planes.weight[p];
        opacity = planes.opacity[p] / sum_w + kernel->opacity_offset;
        if (kernel->fade_weight > 0.0) fade = std::min(1.0, double(float(sum_w / kernel->fade_weight)));
      } else {
        opacity = planes.opacity[p];
      }
      classified.opacity[p] = exact_corrected_opacity(tables, opacity, rays.exponent[p], fade);
    }
  }
  chosen.blend(classified, s, termination, rays, counts);
  return true;
}

}  // namespace hybridvr
