"""DESIGN.md's sample grid, compositing and kernel weights written out again in numpy,
from the camera's parameters alone (never from hybridvr.camera.ViewFrame or the core), so
that tests can check the renderer against the formulas instead of against itself.

Float32 tolerance: the core composites in float32, one rounding of relative size
FLOAT32_EPS per operation and a few operations per sample, so after n samples a value
in [0, 1] is off by at most about ``composite_tolerance(n)`` from the float64 result.
"""
import math

import numpy as np

FLOAT32_EPS = float(np.finfo(np.float32).eps)  # 1.19e-7


def composite_tolerance(samples_per_ray):
    """Bound on |float32 compositing - float64 formula| for rays of that many samples:
    4 roundings per sample (opacity, weight, colour, alpha), each <= FLOAT32_EPS, plus
    the table entries' own float32 rounding."""
    return 4.0 * FLOAT32_EPS * (samples_per_ray + 2)


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def basis(camera):
    """(forward f, right r = normalize(f x up), true up u = r x f) of a Camera."""
    f = _unit(np.subtract(camera.focal_point, camera.position))
    r = _unit(np.cross(f, camera.view_up))
    return f, r, np.cross(r, f)


def sample_grid(camera, width, height, samples, near, far):
    """DESIGN "Sample grid G": world positions (H, W, S, 3) of every sample, the ray
    segment each stands for (H, W), and cos(theta) per ray (H, W).

    x = 2 (w + 0.5) / W - 1, y = 1 - 2 (h + 0.5) / H; perspective: direction =
    normalize(f + x t aspect r + y t u) from `position`, sample s at distance
    z_s / cos(theta); parallel: rays parallel to f from position + x parallel_scale
    aspect r + y parallel_scale u, sample s at distance z_s. z_s = near + (s + 0.5) dz.
    """
    f, r, u = basis(camera)
    aspect = width / height
    x = 2.0 * (np.arange(width) + 0.5) / width - 1.0
    y = 1.0 - 2.0 * (np.arange(height) + 0.5) / height
    x, y = x[np.newaxis, :, np.newaxis], y[:, np.newaxis, np.newaxis]
    dz = (far - near) / samples
    z = near + (np.arange(samples) + 0.5) * dz
    position = np.asarray(camera.position, dtype=np.float64)
    if camera.parallel_projection:
        s = camera.parallel_scale
        origins = position + x * s * aspect * r + y * s * u  # (H, W, 3)
        points = origins[:, :, np.newaxis, :] + z[:, np.newaxis] * f
        cos = np.ones((height, width))
    else:
        t = math.tan(math.radians(camera.view_angle) / 2.0)
        direction = f + x * t * aspect * r + y * t * u
        direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
        cos = direction @ f
        points = position + direction[:, :, np.newaxis, :] * (z[np.newaxis, np.newaxis, :, np.newaxis]
                                                              / cos[:, :, np.newaxis, np.newaxis])
    return points, dz / cos, cos


def segment_opacity(alpha, length, unit_distance):
    """DESIGN: a sample of transfer-function opacity `alpha` over a segment `length`
    contributes 1 - (1 - alpha) ** (length / unit_distance)."""
    return 1.0 - (1.0 - alpha) ** (length / unit_distance)


def composite(colors, opacities):
    """Front-to-back over along the last sample axis (no early termination):
    colors (..., S, 3), opacities (..., S) already segment-corrected; returns
    RenderResult.rgba's (..., 4): C / A (0 where A = 0) and A."""
    transmitted = np.cumprod(1.0 - opacities, axis=-1)
    before = np.concatenate([np.ones_like(transmitted[..., :1]), transmitted[..., :-1]], axis=-1)
    weight = before * opacities
    alpha = weight.sum(axis=-1)
    premultiplied = (weight[..., np.newaxis] * colors).sum(axis=-2)
    with np.errstate(invalid="ignore", divide="ignore"):
        color = np.where(alpha[..., np.newaxis] > 0, premultiplied / alpha[..., np.newaxis], 0.0)
    return np.concatenate([color, alpha[..., np.newaxis]], axis=-1)


def kernel_weight(kernel, d, epsilon=0.1):
    """DESIGN's kernel weights of D_p = d / R_max (0 for D_p >= 1)."""
    d = np.asarray(d, dtype=np.float64)
    if kernel == "paper":
        w = 1.0 / (d + epsilon) - 1.0 / (1.0 + epsilon)
    elif kernel == "inverse_square":
        w = 1.0 / np.maximum(d, 0.05) ** 2 - 1.0
    elif kernel == "wendland":
        w = (1.0 - d) ** 4 * (4.0 * d + 1.0)
    else:
        raise ValueError(kernel)
    return np.where(d < 1.0, w, 0.0)
