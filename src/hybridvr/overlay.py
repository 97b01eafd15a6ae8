"""Lines drawn with the volume: the data's outline (its bounding box) and an orientation
triad, as ParaView shows them.

The outline is opaque geometry in the scene: its lines are rasterized with their depth
(the distance along each pixel's ray, as DESIGN's ``background_depth``) into a
background image, so the compositor drops the samples behind a line that is in front of
the volume, and a line behind the volume shows through it, attenuated. The triad is a
2D overlay in a corner of the finished picture (ParaView draws it in its own viewport),
its axes drawn far to near so the nearer one is on top.
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import InvalidParameterError

__all__ = ["outline_segments", "rasterize_lines", "with_lines", "draw_axes", "check_line_color", "AXIS_COLORS"]

#: Colours of the x, y and z axes of the triad (ParaView's: red, yellow, green).
AXIS_COLORS = ((1.0, 0.25, 0.25), (1.0, 1.0, 0.25), (0.25, 1.0, 0.25))
WHITE = (1.0, 1.0, 1.0)


def check_line_color(value, name):
    """None for None/False, white for True, else an RGB triple in [0, 1] as a tuple of floats."""
    if value is None or value is False:
        return None
    if value is True:
        return WHITE
    try:
        rgb = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        rgb = ()
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
        raise InvalidParameterError(f"{name} = {value!r}: expected True or an (r, g, b) colour in [0, 1]")
    return rgb


def outline_segments(bounds):
    """The 12 edges of the box ``bounds = (xmin, xmax, ymin, ymax, zmin, zmax)``, (12, 2, 3) float64.

    Examples
    --------
    >>> outline_segments((0, 1, 0, 2, 0, 3)).shape
    (12, 2, 3)
    """
    lo, hi = np.asarray(bounds[0::2], np.float64), np.asarray(bounds[1::2], np.float64)
    corners = np.array([[(hi if (i >> a) & 1 else lo)[a] for a in range(3)] for i in range(8)])
    edges = [(i, i | (1 << a)) for i in range(8) for a in range(3) if not (i >> a) & 1]
    return np.array([[corners[i], corners[j]] for i, j in edges])


def _line_width(frame):
    return max(1, round(min(frame.width, frame.height) / 400))


def rasterize_lines(frame, segments, *, width=None):
    """Rasterize world `segments` ((n, 2, 3)) into the image of `frame`.

    Each segment is sampled at about two points per pixel of its projection (its middle
    among them); a point lands on the pixel that contains it and on the pixels around it
    within ``width / 2``; the nearest point wins a pixel. The depth is the distance along
    that pixel's ray to the point's slice-depth plane, z / cos(theta), the same measure
    as ``background_depth``. Parts of a perspective segment behind the eye are cut off.

    Returns
    -------
    depth : (H, W) float64
        inf where no line is.
    segment : (H, W) int64
        Index of the segment drawn at each pixel (-1: none).

    Examples
    --------
    >>> from hybridvr import Camera
    >>> frame = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0)).frame((-1, 1, -1, 1, -1, 1), 32, 32, 8)
    >>> depth, segment = rasterize_lines(frame, outline_segments((-1, 1, -1, 1, -1, 1)))
    >>> bool(np.isfinite(depth).any()), int(segment.max())
    (True, 11)
    """
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    width = _line_width(frame) if width is None else int(width)
    height_px, width_px = frame.height, frame.width
    cos_theta = frame.cos_theta()
    eps = 1e-9 * max(abs(frame.far), 1.0)
    flat_depth, flat_segment = [], []
    reach = np.arange(width) - (width - 1) // 2
    offsets = np.stack(np.meshgrid(reach, reach, indexing="ij"), -1).reshape(-1, 2)
    for index, (a, b) in enumerate(segments):
        ca, cb = frame.world_to_camera(np.stack([a, b]))
        if frame.perspective:  # keep the part in front of the eye
            if ca[2] <= eps and cb[2] <= eps:
                continue
            if ca[2] <= eps or cb[2] <= eps:
                t = (eps - ca[2]) / (cb[2] - ca[2])
                cut = ca + t * (cb - ca)
                ca, cb = (cut, cb) if ca[2] <= eps else (ca, cut)
        sa, sb = frame.camera_to_screen(np.stack([ca, cb]))[:, :2]
        span = float(np.abs(sb - sa).max())
        if not np.isfinite(span):
            continue
        count = 2 * int(min(np.ceil(span), 4 * (width_px + height_px))) + 1  # odd: the middle is a point
        t = np.linspace(0.0, 1.0, count)[:, None]
        points = ca + t * (cb - ca)  # camera space is linear in world space
        screen = frame.camera_to_screen(points)
        pixel = np.round(screen[:, :2]).astype(np.int64)[:, None, :] + offsets[None]
        z = np.repeat(points[:, 2], len(offsets))
        pixel = pixel.reshape(-1, 2)
        on = (pixel[:, 0] >= 0) & (pixel[:, 0] < width_px) & (pixel[:, 1] >= 0) & (pixel[:, 1] < height_px)
        pixel, z = pixel[on], z[on]
        flat = pixel[:, 1] * width_px + pixel[:, 0]
        flat_depth.append(np.stack([flat.astype(np.float64), z / cos_theta.ravel()[flat]], -1))
        flat_segment.append(np.full(len(flat), index, np.int64))
    depth = np.full(height_px * width_px, np.inf)
    segment = np.full(height_px * width_px, -1, np.int64)
    if flat_depth:
        pairs, owners = np.concatenate(flat_depth), np.concatenate(flat_segment)
        order = np.lexsort((owners, pairs[:, 1], pairs[:, 0]))  # per pixel, nearest first (ties: lowest segment)
        pairs, owners = pairs[order], owners[order]
        first = np.r_[True, pairs[1:, 0] != pairs[:-1, 0]]
        pixels = pairs[first, 0].astype(np.int64)
        depth[pixels], segment[pixels] = pairs[first, 1], owners[first]
    return depth.reshape(height_px, width_px), segment.reshape(height_px, width_px)


def with_lines(frame, segments, color, *, background_image=None, background_depth=None,
               background=(0.0, 0.0, 0.0), width=None):
    """`background_image` and `background_depth` (or the plain `background`, nothing
    opaque) with the `segments` drawn in `color` where they are nearer: the pair to pass
    to :func:`hybridvr.render` (which does this itself for ``outline=``).

    Returns
    -------
    image : (H, W, 3) float64
    depth : (H, W) float64
    drawn : (H, W) bool
        Where a line was drawn (nearer than what was there).

    Examples
    --------
    >>> from hybridvr import Camera
    >>> box = (-1, 1, -1, 1, -1, 1)
    >>> frame = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0)).frame(box, 32, 32, 8)
    >>> image, depth, drawn = with_lines(frame, outline_segments(box), (1, 1, 1))
    >>> image.shape, bool((image[np.isfinite(depth)] == 1).all())
    ((32, 32, 3), True)
    """
    depth, segment = rasterize_lines(frame, segments, width=width)
    shape = (frame.height, frame.width)
    image = np.broadcast_to(np.asarray(background, np.float64), shape + (3,)) if background_image is None \
        else np.asarray(background_image, np.float64)
    old_depth = np.full(shape, np.inf) if background_depth is None else np.asarray(background_depth, np.float64)
    nearer = depth < old_depth
    image = np.where(nearer[..., None], np.asarray(color, np.float64), image)
    return np.ascontiguousarray(image), np.ascontiguousarray(np.where(nearer, depth, old_depth)), nearer


def draw_axes(image, camera, *, size=None, corner="lower left"):
    """Draw an orientation triad (x, y, z in :data:`AXIS_COLORS`, labelled) into a copy of
    `image` ((H, W, 3) or (H, W, 4) uint8), in the lower-left corner.

    The axes are the world axes seen from `camera`'s direction (its projection ignores
    perspective, as ParaView's triad does); they are drawn far to near, so the nearer
    axis is on top.

    Examples
    --------
    >>> from hybridvr import Camera
    >>> out = draw_axes(np.zeros((100, 100, 3), np.uint8), Camera((5, 4, 3), (0, 0, 0)))
    >>> bool(out[50:, :50].any()), bool(out[:40, 60:].any())
    (True, False)
    """
    from PIL import Image, ImageDraw, ImageFont

    if corner != "lower left":
        raise InvalidParameterError(f"corner = {corner!r}: only 'lower left' is supported")
    height, width = image.shape[:2]
    channels = image.shape[2]
    size = max(12, round(0.12 * min(width, height))) if size is None else int(size)
    line = max(1, round(size / 25))
    margin = max(4, round(0.03 * min(width, height)))
    try:
        font = ImageFont.load_default(size=max(8, round(size / 5)))
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        font = ImageFont.load_default()
    forward = np.asarray(camera.focal_point, np.float64) - np.asarray(camera.position, np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(camera.view_up, np.float64))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    centre = np.array([margin + 0.7 * size, height - margin - 0.7 * size])
    pil = Image.fromarray(np.ascontiguousarray(image))
    draw = ImageDraw.Draw(pil)
    black = (0,) * 3 + ((255,) if channels == 4 else ())
    for axis in np.argsort([-(np.eye(3)[a] @ forward) for a in range(3)], kind="stable"):  # far (along forward) first
        unit = np.eye(3)[axis]
        tip = centre + 0.6 * size * np.array([unit @ right, -(unit @ up)])
        color = tuple(round(255 * c) for c in AXIS_COLORS[axis]) + ((255,) if channels == 4 else ())
        draw.line([tuple(centre), tuple(tip)], fill=color, width=line)
        label = tip + 0.18 * size * (tip - centre) / max(np.linalg.norm(tip - centre), 1e-9)
        draw.text(tuple(label), "xyz"[axis], font=font, fill=color, anchor="mm", stroke_width=1, stroke_fill=black)
    return np.asarray(pil)
