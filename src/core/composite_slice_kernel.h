// The body of the compositing kernel (composite_slice.h), written once with GCC/Clang
// vector extensions and compiled by each composite_slice_<isa>.cpp with its own
// instruction set. Include it only there, after defining HYBRIDVR_LANES (floats per
// vector) and HYBRIDVR_ISA (the suffix of the two functions it defines). Everything
// here has internal linkage, so no function compiled for AVX can be picked by the
// linker for code that runs without it.
#include <cstdint>
#include <cstring>

#if defined(__AVX2__) || defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "composite_slice.h"

#define HYBRIDVR_CONCAT2(a, b) a##_##b
#define HYBRIDVR_CONCAT(a, b) HYBRIDVR_CONCAT2(a, b)

namespace hybridvr {
namespace {

constexpr int kLanes = HYBRIDVR_LANES;
typedef float vfloat __attribute__((vector_size(4 * kLanes)));
typedef int32_t vint __attribute__((vector_size(4 * kLanes)));
typedef uint32_t vuint __attribute__((vector_size(4 * kLanes)));
typedef double vdouble __attribute__((vector_size(8 * kLanes)));

template <class V, class T>
inline V load(const T* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}
template <class V, class T>
inline void store(T* p, const V& v) {
  std::memcpy(p, &v, sizeof(V));
}
inline vfloat splat(float x) { return vfloat{} + x; }
inline bool any_lane(vint mask) {
  int32_t any = 0;
  for (int k = 0; k < kLanes; ++k) any |= mask[k];
  return any != 0;
}
inline vint splat_int(int32_t x) { return vint{} + x; }

/// table[index] per lane.
inline vfloat gather(const float* table, vint index) {
#if defined(__AVX512F__) && HYBRIDVR_LANES == 16
  return (vfloat)_mm512_i32gather_ps((__m512i)index, table, 4);
#elif defined(__AVX2__) && HYBRIDVR_LANES == 8
  return (vfloat)_mm256_i32gather_ps(table, (__m256i)index, 4);
#else
  vfloat out;
  for (int k = 0; k < kLanes; ++k) out[k] = table[index[k]];
  return out;
#endif
}

/// a + (b - a) f between table entries i and i + 1.
inline vfloat interpolate(const float* table, vint i, vfloat f) {
  const vfloat a = gather(table, i), b = gather(table, i + 1);
  return a + (b - a) * f;
}

/// Table entry i and fraction f from (value - lo) * scale: the lane form of
/// Table1D::locate. NaN lands on entry 0; scale = +inf (a collapsed domain) puts values
/// above lo at the last entry and the others at the first, as Table1D does.
inline void position(vfloat t, float last, int32_t index_max, vint& i, vfloat& f) {
  t = t > 0.0f ? t : 0.0f;  // NaN too
  t = t < last ? t : last;
  const vint k = __builtin_convertvector(t, vint);
  i = k < index_max ? k : index_max;
  f = t - __builtin_convertvector(i, vfloat);
}

/// Per lane (value - lo) * scale, the subtraction in double so that data far from 0
/// keeps its digits.
inline vfloat scaled(const vdouble& value, double lo, float scale) {
  return __builtin_convertvector(value - lo, vfloat) * scale;
}

/// 1 - exp(-x) per lane for finite x >= 0, within 4e-7 relative of the exact value
/// (tests/core/test_classify.py checks the bound). x = n ln2 + r with |r| <= ln2 / 2
/// gives 1 - e^-x = (1 - 2^-n) + 2^-n (1 - e^-r), and 1 - e^-r is a degree-7 Taylor
/// polynomial: no cancellation for the faint samples that dominate a frame, no branch,
/// no library call. ln2 is split as 0.693359375 (9 bits, so n times it is exact) minus
/// 2.12194440e-4 (Cephes' split); e^-88 is below float's normal range, so x is capped there.
inline vfloat one_minus_exp_neg(vfloat x) {
  x = x < 88.0f ? x : 88.0f;
  const vint n = __builtin_convertvector(x * 1.44269504f + 0.5f, vint);
  const vfloat nf = __builtin_convertvector(n, vfloat);
  const vfloat r = (x - nf * 0.693359375f) + nf * 2.12194440e-4f;
  const vfloat q =
      r * (1.0f + r * (-0.5f + r * (1.0f / 6 + r * (-1.0f / 24 + r * (1.0f / 120 + r * (-1.0f / 720 + r * (1.0f / 5040)))))));
  const vfloat scale = (vfloat)((127 - n) << 23);
  return (1.0f - scale) + scale * q;
}

/// Pass 1: classification of slice s. Samples with a NaN value are counted and left out;
/// lanes whose optical depth is not finite (next to a fully opaque entry) or whose
/// kernel fade is below 1 are marked for the exact formula.
template <bool Kernel>
void classify(const SlicePlanes& planes, int s, const SliceTables& t, const KernelValues& kernel,
              const TileRays& rays, ClassifiedSlice& out, SliceCounts& counts) {
  vint composited = splat_int(0), nans = splat_int(0), any_exact = splat_int(0), any_present = splat_int(0);
  for (int p = 0; p < kSliceRays; p += kLanes) {
    const vint present_marker = (vint)(load<vuint>(planes.marker + p) != 0xFFFFFFFFu);
    const vint live = (load<vint>(rays.ray_end + p) > s) & (load<vint>(rays.ray_begin + p) <= s);
    vint present = present_marker & live;
    if (!any_lane(present)) {  // most lanes of a sparse store: nothing to look up
      const vfloat zero = splat(0.0f);
      store(out.opacity + p, zero), store(out.red + p, zero), store(out.green + p, zero), store(out.blue + p, zero);
      store(out.exact + p, splat_int(0));
      continue;
    }
    any_present |= present;
    vdouble color_rel, opacity_rel;
    vfloat fade = splat(1.0f);
    const vfloat color_raw = load<vfloat>(planes.color + p), opacity_raw = load<vfloat>(planes.opacity + p);
    if constexpr (Kernel) {
      const vfloat sum_w = load<vfloat>(planes.weight + p);
      present &= (vint)(sum_w > 0.0f);  // sum(w) = 0: empty (the empty marker fails > too)
      const vdouble w = __builtin_convertvector(sum_w, vdouble);
      color_rel = __builtin_convertvector(color_raw, vdouble) / w + kernel.color_offset;
      opacity_rel = __builtin_convertvector(opacity_raw, vdouble) / w + kernel.opacity_offset;
      if (kernel.fade_weight > 0.0) {
        const vfloat ratio = __builtin_convertvector(w / kernel.fade_weight, vfloat);
        fade = ratio < 1.0f ? ratio : 1.0f;
      }
    } else {
      color_rel = __builtin_convertvector(color_raw, vdouble);
      opacity_rel = __builtin_convertvector(opacity_raw, vdouble);
    }
    const vint nan = __builtin_convertvector((color_rel != color_rel) | (opacity_rel != opacity_rel), vint);
    const vfloat color_scaled = scaled(color_rel, t.color_lo, t.color_scale);
    const vfloat opacity_scaled = scaled(opacity_rel, t.opacity_lo, t.opacity_scale);
    const vint take = present & ~nan;
    nans -= present & nan;
    composited -= take;
    vint ic, io;
    vfloat fc, fo;
    position(color_scaled, t.color_last, t.color_index_max, ic, fc);
    position(opacity_scaled, t.opacity_last, t.opacity_index_max, io, fo);
    const vfloat tau = interpolate(t.optical_depth, io, fo);
    const vfloat x = load<vfloat>(rays.exponent + p) * tau;
    const vint finite = (vint)(x <= 3.40282347e38f);  // false for inf and NaN (inf - inf)
    const vint exact = take & (~finite | (vint)(fade < 1.0f));
    any_exact |= exact;
    store(out.exact + p, exact);
    const vfloat a = one_minus_exp_neg(finite ? x : 0.0f);
    store(out.opacity + p, take ? a : 0.0f);
    store(out.red + p, interpolate(t.red, ic, fc));
    store(out.green + p, interpolate(t.green, ic, fc));
    store(out.blue + p, interpolate(t.blue, ic, fc));
  }
  for (int k = 0; k < kLanes; ++k) counts.composited += composited[k], counts.nan += nans[k];
  out.any_exact = any_lane(any_exact);
  out.any_present = any_lane(any_present);
}

/// Pass 2: front-to-back blending, C += (1 - A) a c, A += (1 - A) a, and early
/// termination once A >= termination.
void blend(const ClassifiedSlice& in, int s, float termination, TileRays& rays, SliceCounts& counts) {
  vint terminated = splat_int(0), active = splat_int(0);
  for (int p = 0; p < kSliceRays; p += kLanes) {
    const vfloat a = load<vfloat>(in.opacity + p);
    vfloat alpha = load<vfloat>(rays.alpha + p);
    const vfloat weight = (1.0f - alpha) * a;
    store(rays.red + p, load<vfloat>(rays.red + p) + weight * load<vfloat>(in.red + p));
    store(rays.green + p, load<vfloat>(rays.green + p) + weight * load<vfloat>(in.green + p));
    store(rays.blue + p, load<vfloat>(rays.blue + p) + weight * load<vfloat>(in.blue + p));
    alpha += weight;
    store(rays.alpha + p, alpha);
    const vint ends = (vint)(a > 0.0f) & (vint)(alpha >= termination);
    terminated -= ends;
    const vint ray_end = ends ? splat_int(0) : load<vint>(rays.ray_end + p);
    store(rays.ray_end + p, ray_end);
    active -= (vint)(ray_end > s + 1);
  }
  int total = 0;
  for (int k = 0; k < kLanes; ++k) counts.terminated += terminated[k], total += active[k];
  counts.active = total;
}

}  // namespace

void HYBRIDVR_CONCAT(classify_slice, HYBRIDVR_ISA)(const SlicePlanes& planes, int s, const SliceTables& tables,
                                                    const KernelValues* kernel, const TileRays& rays,
                                                    ClassifiedSlice& out, SliceCounts& counts) {
  if (kernel) classify<true>(planes, s, tables, *kernel, rays, out, counts);
  else classify<false>(planes, s, tables, KernelValues{}, rays, out, counts);
}

void HYBRIDVR_CONCAT(one_minus_exp_neg, HYBRIDVR_ISA)(const float* x, float* out, int64_t n) {
  for (int64_t i = 0; i < n; i += kLanes) {
    float lanes[kLanes] = {};
    for (int k = 0; k < kLanes && i + k < n; ++k) lanes[k] = x[i + k];
    const vfloat a = one_minus_exp_neg(load<vfloat>(lanes));
    for (int k = 0; k < kLanes && i + k < n; ++k) out[i + k] = a[k];
  }
}

void HYBRIDVR_CONCAT(blend_slice, HYBRIDVR_ISA)(const ClassifiedSlice& in, int s, float termination, TileRays& rays,
                                                 SliceCounts& counts) {
  blend(in, s, termination, rays, counts);
}

}  // namespace hybridvr
