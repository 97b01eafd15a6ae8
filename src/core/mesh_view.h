// Plain views of an unstructured mesh and its fields, as handed over by the bindings.
#pragma once
#include <algorithm>
#include <cstdint>

namespace hybridvr {

/// Up to two channels are sampled: the colour field and, when different, the opacity field.
constexpr int kMaxChannels = 2;

/// One channel: a node field (num_points values) or a cell field (num_cells values).
struct FieldView {
  const double* values = nullptr;
  bool per_node = true;
};

/// An unstructured mesh in VTK layout with points already in camera space.
struct MeshView {
  const double* points = nullptr;  // (num_points, 3) camera-space coordinates
  const double* world_points = nullptr;  // (num_points, 3) world coordinates (quad splits)
  int64_t num_points = 0;
  const int64_t* connectivity = nullptr;
  const int64_t* offsets = nullptr;  // (num_cells + 1)
  const uint8_t* cell_types = nullptr;
  int64_t num_cells = 0;
  int num_channels = 1;
  FieldView fields[kMaxChannels];
  /// Global id of local element 0; ids are consecutive within a piece.
  int64_t first_global_id = 0;

  const int64_t* nodes_of(int64_t e) const { return connectivity + offsets[e]; }
};

/// A transfer-function table: value -> entries, linear between entries, clamped outside.
struct Table1D {
  const float* entries = nullptr;
  int size = 0;
  int stride = 1;  // floats per entry (3 for colour)
  double lo = 0.0, hi = 1.0;
  double scale = 1.0;  // (size - 1) / (hi - lo)

  Table1D() = default;
  Table1D(const float* table, int entries_count, int floats_per_entry, double domain_lo, double domain_hi)
      : entries(table), size(entries_count), stride(floats_per_entry), lo(domain_lo), hi(domain_hi),
        scale(domain_hi > domain_lo ? (entries_count - 1) / (domain_hi - domain_lo) : 0.0) {}

  /// Fractional table position of value v, clamped to [0, size - 1].
  double position(double v) const {
    if (!(v > lo)) return 0.0;  // also catches v < lo
    if (v >= hi) return size - 1;
    return (v - lo) * scale;
  }
  /// Table entry index i and fraction f with value ~ entry[i] + f * (entry[i+1] - entry[i]).
  void locate(double v, int& i, double& f) const {
    const double t = position(v);
    i = size > 1 ? std::min(int(t), size - 2) : 0;
    f = size > 1 ? t - i : 0.0;
  }
  float lookup(double v, int component = 0) const {
    int i;
    double f;
    locate(v, i, f);
    const float a = entries[i * stride + component];
    const float b = entries[(size > 1 ? i + 1 : i) * stride + component];
    return float(a + (b - a) * f);
  }
  void lookup3(double v, float out[3]) const {
    int i;
    double f;
    locate(v, i, f);
    interpolate3(i, f, out);
  }
  /// The 3 components at table position (i, f) from locate().
  void interpolate3(int i, double f, float out[3]) const {
    const int j = size > 1 ? i + 1 : i;
    for (int k = 0; k < 3; ++k) {
      const float a = entries[i * stride + k], b = entries[j * stride + k];
      out[k] = float(a + (b - a) * f);
    }
  }
};

}  // namespace hybridvr
