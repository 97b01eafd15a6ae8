"""Clipping planes, as VTK's volume mappers have them: each plane keeps the half-space its
normal points into, and a render with several keeps their intersection.

A clip cuts exactly at the samples: sample (w, h, s) is composited only if its world
position p (:meth:`hybridvr.ViewFrame.sample_points`) has ``(p - origin) . normal >= 0``
for every plane. Along one ray that test is affine in the slice's depth, so the kept
samples of a ray are one run of slices ``[first, last)``: :func:`clip_slice_range` works
it out once per frame, and the compositor skips the slices outside it (as it does those
behind ``background_depth``). Nothing of the data is changed, so the cut is the same for
every data kind and sampler, and under any number of ranks.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidParameterError

__all__ = ["check_clip_planes", "box_planes", "clip_slice_range"]


def check_clip_planes(planes, name="clip_planes"):
    """`planes` as a tuple of ``(origin, normal)`` pairs of (3,) float64 arrays, the
    normals of unit length (empty for None).

    Raises
    ------
    InvalidParameterError
        Naming the plane: not a pair of three finite numbers each, or a zero normal.

    Examples
    --------
    >>> [(o.tolist(), n.tolist()) for o, n in check_clip_planes([((0, 0, 1), (0, 0, 2))])]
    [([0.0, 0.0, 1.0], [0.0, 0.0, 1.0])]
    """
    if planes is None:
        return ()
    if isinstance(planes, (str, bytes)) or not hasattr(planes, "__len__"):
        raise InvalidParameterError(f"{name} = {planes!r}: expected a list of (origin, normal) pairs")
    checked = []
    for i, plane in enumerate(planes):
        where = f"{name}[{i}]"
        try:
            origin, normal = (np.asarray(v, dtype=np.float64) for v in plane)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{where} = {plane!r}: expected an (origin, normal) pair of 3 numbers each") \
                from None
        if origin.shape != (3,) or normal.shape != (3,) or not (np.isfinite(origin).all() and np.isfinite(normal).all()):
            raise InvalidParameterError(f"{where} = {plane!r}: expected an (origin, normal) pair of 3 finite "
                                        "numbers each")
        length = float(np.linalg.norm(normal))
        if not length > 0:
            raise InvalidParameterError(f"{where}: normal {tuple(normal.tolist())} is zero; it must point into "
                                        "the half-space to keep")
        checked.append((origin, normal / length))
    return tuple(checked)


def box_planes(box):
    """The six planes that keep the axis-aligned ``box = (xmin, xmax, ymin, ymax, zmin, zmax)``.

    Examples
    --------
    >>> [n.tolist() for _, n in box_planes((0, 1, 0, 2, 0, 3))][:2]
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]
    """
    planes = []
    for axis in range(3):
        lo, hi = np.zeros(3), np.zeros(3)
        lo[axis], hi[axis] = box[2 * axis], box[2 * axis + 1]
        unit = np.eye(3)[axis]
        planes += [(lo, unit), (hi, -unit)]
    return check_clip_planes(planes)


def _signed(frame, origin, normal, w, h, s):
    """(p - origin) . normal at samples (w, h, s) (broadcast), p from the frame's ray formula."""
    p = frame.sample_points(w, h, s)
    return (p[..., 0] - origin[0]) * normal[0] + (p[..., 1] - origin[1]) * normal[1] \
        + (p[..., 2] - origin[2]) * normal[2]


def _settle(frame, origin, normal, w, h, bound, keep_above):
    """The exact bound of one plane's kept slices from an estimate: the first kept slice
    (`keep_above`: kept are s >= bound) or one past the last (kept are s < bound),
    moved until the samples on either side of it are classified as the test says."""
    samples = frame.samples
    for _ in range(samples + 1):  # a few steps in practice: the estimate is off by rounding only
        moved = False
        inside = bound < samples if keep_above else bound > 0
        at = np.where(inside, bound if keep_above else bound - 1, 0)
        value = _signed(frame, origin, normal, w, h, at)
        wrong = inside & (value < 0)  # the sample at the bound's kept side is not kept
        if wrong.any():
            bound = np.where(wrong, bound + 1 if keep_above else bound - 1, bound)
            moved = True
        outside = bound > 0 if keep_above else bound < samples
        at = np.where(outside, bound - 1 if keep_above else bound, 0)
        value = _signed(frame, origin, normal, w, h, at)
        wrong = outside & (value >= 0)  # the sample beyond the bound is kept after all
        if wrong.any():
            bound = np.where(wrong, bound - 1 if keep_above else bound + 1, bound)
            moved = True
        if not moved:
            return bound
    return bound


def clip_slice_range(frame, planes):
    """Per pixel, the run of slices ``[first, last)`` the `planes` keep, (H, W, 2) int32
    (``first >= last`` where a ray keeps nothing); None without planes.

    Parameters
    ----------
    frame : hybridvr.ViewFrame
        The render's frame; sample positions come from :meth:`~hybridvr.ViewFrame.sample_points`.
    planes : sequence of (origin, normal)
        As :func:`check_clip_planes` returns them.

    Examples
    --------
    >>> from hybridvr import Camera
    >>> frame = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0)).frame((-1, 1, -1, 1, -1, 1), 2, 2, 10)
    >>> keep_far_half = check_clip_planes([((0, 0, 0), (0, 0, -1))])  # z <= 0: the half away from the eye
    >>> clip_slice_range(frame, keep_far_half)[0, 0].tolist()
    [5, 10]
    """
    if not planes:
        return None
    height, width, samples = frame.height, frame.width, frame.samples
    h, w = (a.ravel() for a in np.divmod(np.arange(height * width), width))
    first = np.zeros(height * width, np.int64)
    last = np.full(height * width, samples, np.int64)
    for origin, normal in planes:
        f0 = _signed(frame, origin, normal, w, h, 0)
        f1 = _signed(frame, origin, normal, w, h, samples - 1) if samples > 1 else f0
        slope = (f1 - f0) / max(samples - 1, 1)  # the test is affine in s along a ray
        with np.errstate(divide="ignore", invalid="ignore"):
            crossing = np.where(slope != 0, -f0 / slope, 0.0)
        crossing = np.clip(np.nan_to_num(crossing, nan=0.0), -1.0, samples + 1.0)
        for rays, keep_above in ((np.flatnonzero(slope > 0), True), (np.flatnonzero(slope < 0), False)):
            if not len(rays):
                continue
            estimate = np.ceil(crossing[rays]) if keep_above else np.floor(crossing[rays]) + 1
            bound = _settle(frame, origin, normal, w[rays], h[rays],
                            np.clip(estimate, 0, samples).astype(np.int64), keep_above)
            if keep_above:
                first[rays] = np.maximum(first[rays], bound)
            else:
                last[rays] = np.minimum(last[rays], bound)
        last[(slope == 0) & (f0 < 0)] = 0  # parallel to the plane, on its removed side
    return np.ascontiguousarray(np.stack([first, last], axis=-1).astype(np.int32).reshape(height, width, 2))
