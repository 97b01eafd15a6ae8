// The view frame: camera space -> screen space, as in DESIGN "Sample grid G".
// Camera space: x right, y up, z along the view direction, origin at the eye (or at the
// view plane's centre under parallel projection). Screen space puts sample (w, h, s) at
// the integer point (w, h, s).
#pragma once
#include <cmath>

namespace hybridvr {

struct Frame {
  int width = 1, height = 1, samples = 1;
  double near = 1.0, far = 2.0, dz = 1.0;
  bool perspective = true;
  double tan_half = 0.2679491924311227, aspect = 1.0, parallel_scale = 1.0;

  /// Camera-space depth of slice s.
  double slice_z(int s) const { return near + (s + 0.5) * dz; }
  /// Screen depth D of camera-space depth z (slice s sits at D = s).
  double depth_of(double z) const { return (z - near) / dz - 0.5; }
  /// Screen X = x * x_scale(z) + x_offset() for a camera-space point at depth z.
  double x_scale(double z) const {
    return width / (2.0 * (perspective ? z * tan_half : parallel_scale) * aspect);
  }
  double y_scale(double z) const {
    return -height / (2.0 * (perspective ? z * tan_half : parallel_scale));
  }
  double x_offset() const { return 0.5 * width - 0.5; }
  double y_offset() const { return 0.5 * height - 0.5; }
  /// Cosine between the ray of pixel (w, h) and the view direction (1 under parallel).
  double cos_theta(int w, int h) const {
    if (!perspective) return 1.0;
    const double x = (2.0 * (w + 0.5) / width - 1.0) * tan_half * aspect;
    const double y = (1.0 - 2.0 * (h + 0.5) / height) * tan_half;
    return 1.0 / std::sqrt(1.0 + x * x + y * y);
  }
};

}  // namespace hybridvr
