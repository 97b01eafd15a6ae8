// The view frame: camera space -> screen space, as in DESIGN "Sample grid G".
// Camera space: x right, y up, z along the view direction, origin at the eye (or at the
// view plane's centre under parallel projection). Screen space puts sample (w, h, s) at
// the integer point (w, h, s).
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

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
  /// The camera-space ray through the centre of pixel (w, h): it starts at (x0, y0, 0)
  /// and runs along (dx, dy, 1); perspective rays start at the eye (x0 = y0 = 0),
  /// parallel ones run along the view direction (dx = dy = 0).
  struct Ray {
    double x0 = 0.0, y0 = 0.0, dx = 0.0, dy = 0.0;
  };
  Ray pixel_ray(int w, int h) const {
    const double half_height = perspective ? tan_half : parallel_scale;
    const double x = (2.0 * (w + 0.5) / width - 1.0) * half_height * aspect;
    const double y = (1.0 - 2.0 * (h + 0.5) / height) * half_height;
    return perspective ? Ray{0.0, 0.0, x, y} : Ray{x, y, 0.0, 0.0};
  }
  /// Cosine between the ray of pixel (w, h) and the view direction (1 under parallel).
  double cos_theta(int w, int h) const {
    if (!perspective) return 1.0;
    const Ray r = pixel_ray(w, h);
    return 1.0 / std::sqrt(1.0 + r.dx * r.dx + r.dy * r.dy);
  }
  /// The slices a ray samples in front of opaque geometry `distance` along it (inf:
  /// none, all `samples`): slice s lies slice_z(s) / cos_theta along the ray, and those
  /// strictly in front count (none for NaN). A closed-form guess, then exact steps: the compositor's
  /// ray end and the image partition's probe rays agree to the slice.
  int slices_before(double distance, double cos_theta) const {
    if (distance == std::numeric_limits<double>::infinity()) return samples;
    const double guess = std::ceil((distance * cos_theta - near) / dz - 0.5);
    int s = guess > 0.0 ? int(std::min<double>(guess, samples)) : 0;
    while (s > 0 && !(slice_z(s - 1) / cos_theta < distance)) --s;
    while (s < samples && slice_z(s) / cos_theta < distance) ++s;
    return s;
  }
};

}  // namespace hybridvr
