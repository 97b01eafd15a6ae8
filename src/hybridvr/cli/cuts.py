"""``--clip-plane``, the exact ``--crop`` (six clip planes) and ``--crop-mode cells``,
``--outline``, ``--axes``, ``--interpolation`` and ``--categories``: what they add to a
render's arguments and to its picture."""

from __future__ import annotations

from .. import errors
from .data import crop


def crop_box_bounds(box, bounds):
    """The part of the data's `bounds` inside the crop `box` (what the camera fits).

    Raises
    ------
    InvalidParameterError
        When they do not overlap, naming the data's bounds.
    """
    lo = [max(box[2 * a], bounds[2 * a]) for a in range(3)]
    hi = [min(box[2 * a + 1], bounds[2 * a + 1]) for a in range(3)]
    if any(l > h for l, h in zip(lo, hi)):
        shown = ",".join(f"{v:g}" for v in box)
        extent = ", ".join(f"{a} {bounds[2 * i]:g}..{bounds[2 * i + 1]:g}" for i, a in enumerate("xyz"))
        raise errors.InvalidParameterError(f"--crop {shown}: no part of the data lies inside (the data's bounds "
                                           f"are {extent})")
    return tuple(v for pair in zip(lo, hi) for v in pair)


def exact_crop(s):
    """Whether ``--crop`` cuts with planes (the default) rather than keeping whole cells."""
    return s.crop is not None and getattr(s, "crop_mode", "exact") != "cells"


def cells_crop(s, data):
    """The data with ``--crop --crop-mode cells`` applied (the cells whose centroid is inside)."""
    return crop(data, s.crop) if s.crop is not None and not exact_crop(s) else data


def fitted_bounds(s, bounds):
    """The bounds the camera fits: the data's, or their part inside an exact crop box."""
    return crop_box_bounds(s.crop, bounds) if exact_crop(s) else bounds


def hug(camera, s, bounds, width, height):
    """With an exact crop, near/far hug the crop box (as they hug the data without one),
    so the slices are spent on what is kept."""
    if exact_crop(s) and camera.clipping_range is None:
        frame = camera.frame(crop_box_bounds(s.crop, bounds), width, height, 1)
        camera.clipping_range = (frame.near, frame.far)
    return camera


def clip_planes(s):
    """The planes of ``--clip-plane`` and of an exact ``--crop``, as render(clip_planes=) takes them."""
    from ..clip import box_planes

    planes = list(getattr(s, "clip_plane", None) or [])
    if exact_crop(s):
        planes += box_planes(s.crop)
    return planes or None


def check_interpolation(s):
    """--interpolation of render/demo/simulate: linear or nearest (catmull-rom is movie --path's)."""
    value = getattr(s, "interpolation", None) or "linear"
    if value not in ("linear", "nearest"):
        raise errors.InvalidParameterError(f"--interpolation {value}: expected linear or nearest (catmull-rom "
                                           "interpolates the key frames of hybridvr movie --path)")
    return value


def render_options(s):
    """The keyword arguments of :func:`hybridvr.render` these options give."""
    return {"clip_planes": clip_planes(s), "outline": True if getattr(s, "outline", False) else None,
            "interpolation": check_interpolation(s) if hasattr(s, "axes") else "linear"}


def categorical(s):
    """(TransferFunction, legend entries) of ``--categories``, or None without it."""
    if getattr(s, "categories", None) is None:
        return None
    from ..categories import DEFAULT_OPACITY, categorical_transfer_function

    if s.range is not None or s.scale == "log" or s.colormap is not None:
        given = "--range" if s.range is not None else "--scale log" if s.scale == "log" else "--colormap"
        raise errors.InvalidParameterError(f"{given}: does not apply with --categories (each label has its colour)")
    opacity = DEFAULT_OPACITY
    if s.opacity is not None:  # --opacity overrides the labels' opacity, in data units (label values)
        if any(kind == "%" for kind, _, _ in s.opacity):
            raise errors.InvalidParameterError("--opacity: give label values, not percentages, with --categories")
        opacity = [(x, a) for _, x, a in s.opacity]
    return categorical_transfer_function(s.categories, opacity=opacity, unit_distance=s.unit_distance)


def draw_axes_into(image, s, camera):
    """The picture with ``--axes``' triad in its lower-left corner (unchanged without)."""
    if not getattr(s, "axes", False):
        return image
    from ..overlay import draw_axes

    return draw_axes(image, camera)
