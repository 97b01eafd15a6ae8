// Transfer-function-aware skipping: an element whose values all map to zero opacity
// composites to nothing, so a sampler may leave it out before any sampling (and the
// exchange need not send it). The picture is the same bits: a zero-opacity sample adds
// exactly 0 to colour and opacity (its optical depth is 0 and 1 - exp(-0) = 0).
#pragma once
#include <algorithm>
#include <cmath>
#include <vector>

#include "mesh_view.h"

namespace hybridvr {

/// The value intervals an opacity table maps to exactly zero.
class TransparentValues {
 public:
  explicit TransparentValues(const Table1D& opacity) : table_(opacity), nonzero_before_(opacity.size + 1, 0) {
    for (int i = 0; i < opacity.size; ++i)
      nonzero_before_[i + 1] = nonzero_before_[i] + (opacity.entries[i * opacity.stride] != 0.0f);
  }

  /// True when every value in [lo, hi] classifies to opacity 0; false for NaN bounds.
  /// One table entry more on each side than the interpolation reads, so that the float
  /// position of a stored (float-rounded) sample value cannot reach a nonzero entry.
  bool all_transparent(double lo, double hi) const {
    if (!(lo <= hi) || table_.size < 1) return false;
    const int first = std::max(0, int(std::floor(table_.position(lo))) - 1);
    const int last = std::min(table_.size - 1, int(std::ceil(table_.position(hi))) + 1);
    return nonzero_before_[last + 1] == nonzero_before_[first];
  }

  /// True when element e's values of `channel` (its nodes', or its cell value) all map
  /// to zero opacity. An element with a NaN value is never transparent (its NaN samples
  /// are counted when composited).
  bool element(const MeshView& mesh, int64_t e, int channel) const {
    const FieldView& field = mesh.fields[channel];
    if (!field.per_node) return all_transparent(field.values[e], field.values[e]);
    const int64_t* nodes = mesh.nodes_of(e);
    const int64_t count = mesh.offsets[e + 1] - mesh.offsets[e];
    double lo = field.values[nodes[0]], hi = lo;
    for (int64_t i = 1; i < count; ++i) {
      const double v = field.values[nodes[i]];
      if (v != v) return false;
      lo = std::min(lo, v), hi = std::max(hi, v);
    }
    return all_transparent(lo, hi);
  }

 private:
  Table1D table_;
  std::vector<int> nonzero_before_;  // nonzero entries among the first i
};

}  // namespace hybridvr
