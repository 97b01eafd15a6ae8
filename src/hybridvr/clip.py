"""Clipping planes, as VTK's volume mappers have them: each plane keeps the half-space its
normal points into, and a render with several keeps their intersection.

A clip cuts exactly at the samples: sample (w, h, s) is composited only if its position
p has ``(p - origin) . normal >= 0`` for every plane (evaluated in camera coordinates,
p from :meth:`hybridvr.ViewFrame.sample_camera_points`, the plane brought there by the
frame's own transform). Along one ray that test is affine in the slice's depth, so the kept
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
        finite = np.isfinite(origin).all() and np.isfinite(normal).all()
        if origin.shape != (3,) or normal.shape != (3,) or not finite:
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
        planes += [(lo, unit), (hi, 0.0 - unit)]
    return check_clip_planes(planes)


def _signed(frame, plane, w, h, s):
    """(p - origin) . normal at samples (w, h, s) (broadcast), p from the frame's ray
    formula, in camera coordinates (a rotation keeps the dot product; the plane is
    brought there once: far cheaper than each sample into world space)."""
    origin, normal = plane
    p = frame.sample_camera_points(w, h, s)
    return (p[..., 0] - origin[0]) * normal[0] + (p[..., 1] - origin[1]) * normal[1] \
        + (p[..., 2] - origin[2]) * normal[2]


def _settle(frame, plane, w, h, bound, keep_above):
    """The exact bound of one plane's kept slices from an estimate: the first kept slice
    (`keep_above`: kept are s >= bound) or one past the last (kept are s < bound),
    moved until the samples on either side of it are classified as the test says.
    Only the rays that moved are looked at again."""
    samples = frame.samples
    bound = bound.copy()
    todo = np.arange(len(bound))
    step = 1 if keep_above else -1
    for _ in range(samples + 1):  # a few steps in practice: the estimate is off by rounding only
        if not len(todo):
            break
        b, ww, hh = bound[todo], w[todo], h[todo]
        # The sample on the bound's kept side must be kept ...
        kept_side = b if keep_above else b - 1
        has = (kept_side >= 0) & (kept_side < samples)
        inward = has & (_signed(frame, plane, ww, hh, np.where(has, kept_side, 0)) < 0)
        # ... and the one beyond it not.
        beyond = b - 1 if keep_above else b
        has = (beyond >= 0) & (beyond < samples) & ~inward
        outward = has & (_signed(frame, plane, ww, hh, np.where(has, beyond, 0)) >= 0)
        bound[todo] = b + step * inward - step * outward
        todo = todo[inward | outward]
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
    rotation = np.stack([frame.right, frame.up, frame.forward])
    in_camera = [(frame.world_to_camera(origin), rotation @ normal) for origin, normal in planes]
    runs = np.empty((height, width, 2), np.int32)
    rows = max(1, _CHUNK_PIXELS // width)  # a block of rows at a time: the temporaries stay small
    for top in range(0, height, rows):
        h, w = np.divmod(np.arange(top * width, min(height, top + rows) * width), width)
        first, last = _runs(frame, in_camera, w, h)
        runs[top:top + rows, :, 0] = first.reshape(-1, width)
        runs[top:top + rows, :, 1] = last.reshape(-1, width)
    return runs


_CHUNK_PIXELS = 1 << 17


def _runs(frame, planes, w, h):
    """(first, last) slices the camera-space `planes` keep on the rays (w, h)."""
    samples = frame.samples
    first = np.zeros(len(w), np.int64)
    last = np.full(len(w), samples, np.int64)
    for plane in planes:
        f0 = _signed(frame, plane, w, h, 0)
        f1 = _signed(frame, plane, w, h, samples - 1) if samples > 1 else f0
        slope = (f1 - f0) / max(samples - 1, 1)  # the test is affine in s along a ray
        with np.errstate(divide="ignore", invalid="ignore"):
            crossing = np.where(slope != 0, -f0 / slope, 0.0)
        crossing = np.clip(np.nan_to_num(crossing, nan=0.0), -1.0, samples + 1.0)
        # Rounding moves the test's sign only at samples next to the crossing: the
        # estimate is settled against the test itself where the crossing lies within
        # rounding of a slice (a small share of the rays), and is exact elsewhere.
        error = 1e-13 * (np.abs(plane[0]).sum() + 4.0 * max(abs(frame.far), abs(frame.near), 1.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            doubtful = np.abs(crossing - np.round(crossing)) <= 1e-9 + error / np.abs(slope)
        for keep_above in (True, False):
            rays = np.flatnonzero(slope > 0) if keep_above else np.flatnonzero(slope < 0)
            if not len(rays):
                continue
            estimate = np.ceil(crossing[rays]) if keep_above else np.floor(crossing[rays]) + 1
            bound = np.clip(estimate, 0, samples).astype(np.int64)
            near = np.flatnonzero(doubtful[rays])
            bound[near] = _settle(frame, plane, w[rays[near]], h[rays[near]], bound[near], keep_above)
            if keep_above:
                first[rays] = np.maximum(first[rays], bound)
            else:
                last[rays] = np.minimum(last[rays], bound)
        last[(slope == 0) & (f0 < 0)] = 0  # parallel to the plane, on its removed side
    return first, last
