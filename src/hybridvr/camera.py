"""Cameras and the per-render view frame, following VTK/ParaView conventions.

:class:`Camera` is the mutable, user-facing view (with VTK's azimuth, elevation,
zoom and dolly).  :meth:`Camera.frame` turns it, for one data set and image size,
into a frozen :class:`ViewFrame` whose *screen coordinates* put sample ``(w, h, s)``
(pixel column ``w``, row ``h`` counted from the top, depth slice ``s``) at the
integer point ``(w, h, s)``.

One concept in one module (over 600 lines): the view, the camera a user moves and the
frame it fixes for a render. The per-pixel ray formulas are the core's
(``_core.pixel_rays``, src/core/frame.h), which samples and composites with them.
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hybridvr import _core
from hybridvr.errors import InvalidCameraError, InvalidParameterError

__all__ = ["Camera", "ViewFrame"]

MAX_IMAGE_SIZE = 32768
MAX_SAMPLES = 100_000
#: Samples per ray allowed with ``force=True`` (the store's brick table grows with it).
MAX_FORCED_SAMPLES = 1 << 24
# |cross(unit direction, unit view_up)| below which no right vector can be formed reliably.
PARALLEL_TOLERANCE = 1e-12
# A camera inside the data would get near <= 0, a singular perspective projection.
NEAR_FAR_RATIO = 1e-4
# Flat data still needs a slab of non-zero thickness (dz > 0).
FLAT_SLAB_PADDING = 1e-6
#: Named view directions (the way the camera looks), as ParaView's "Set view direction to
#: +X" buttons; "iso" is the default diagonal view. Camera.fit's view_up (+z) gives way to
#: +y for the views along z, as in ParaView.
VIEW_DIRECTIONS = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
                   "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0), "iso": (-1.0, -1.0, -1.0)}
_FIELDS = ("position", "focal_point", "view_up", "view_angle", "clipping_range",
           "parallel_projection", "parallel_scale")


def _show(value):
    """Format a bad value for an error message (numbers as plain Python floats)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return repr(value)
    return repr(float(array)) if array.ndim == 0 else repr(tuple(array.ravel().tolist()))


def _array(value, name, size, error, expected):
    """`value` as a finite float64 array of shape ``(size,)``, else `error`."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        array = np.full(0, np.nan)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise error(f"{name} = {_show(value)}, expected {expected}")
    return array


def _vector(value, name, error, *, nonzero=False):
    vector = _array(value, name, 3, error, "3 finite numbers")
    if nonzero and not np.any(vector):
        raise error(f"{name} = {_show(vector)}, expected a non-zero vector")
    return vector


def _number(value, name, error, *, low=-math.inf, high=math.inf, rule=None):
    """`value` as a finite float with ``low < value < high``, else `error`."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise error(f"{name} = {_show(value)}, expected a finite number")
    if not low < number < high:
        raise error(f"{name} = {number!r}, expected {rule}")
    return number


def _factor(value):
    return _number(value, "factor", InvalidParameterError, low=0.0, rule="factor > 0")


def _view_angle(value):
    return _number(value, "view_angle", InvalidCameraError, low=0.0, high=180.0,
                   rule="0 < view_angle < 180")


def _count(value, name, maximum):
    try:
        number = None if isinstance(value, (bool, np.bool_)) else operator.index(value)
    except TypeError:
        number = None
    if number is None or not 1 <= number <= maximum:
        raise InvalidParameterError(
            f"{name} = {value!r}, expected an integer with 1 <= {name} <= {maximum}")
    return number


def _unit(vector):
    # Scaling by the largest component first keeps huge or tiny vectors from
    # overflowing or underflowing in the norm.
    vector = vector / np.max(np.abs(vector))
    return vector / np.linalg.norm(vector)


def _is_parallel(direction, view_up):
    return bool(np.linalg.norm(np.cross(_unit(direction), _unit(view_up))) < PARALLEL_TOLERANCE)


def _rotate(vector, axis, degrees):
    """Rotate `vector` right-handedly about `axis` (Rodrigues' formula)."""
    axis, angle = _unit(axis), math.radians(degrees)
    cos, sin = math.cos(angle), math.sin(angle)
    return vector * cos + np.cross(axis, vector) * sin + axis * np.dot(axis, vector) * (1.0 - cos)


def _basis(position, focal_point, view_up):
    forward = _unit(focal_point - position)
    right = _unit(np.cross(forward, view_up))
    return forward, right, np.cross(right, forward)


def _bounds(bounds):
    box = _array(bounds, "bounds", 6, InvalidParameterError,
                 "6 finite numbers (xmin, xmax, ymin, ymax, zmin, zmax)")
    for axis, letter in enumerate("xyz"):
        low, high = float(box[2 * axis]), float(box[2 * axis + 1])
        if low > high:
            raise InvalidParameterError(f"bounds[{2 * axis + 1}] = {high!r} < bounds[{2 * axis}]"
                                        f" = {low!r}, expected {letter}min <= {letter}max")
    return box


def _center_radius(box):
    low, high = box[0::2], box[1::2]
    radius = 0.5 * float(np.linalg.norm(high - low))
    # VTK's ResetCamera convention: a point-sized box is framed as a unit sphere.
    return 0.5 * (low + high), (radius if radius > 0.0 else 1.0)


def _usable_up(direction, view_up):
    """`view_up`, or the first of +y, +z not parallel to `direction`."""
    view_up = _vector(view_up, "view_up", InvalidCameraError, nonzero=True)
    for candidate in (view_up, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])):
        if not _is_parallel(direction, candidate):
            return candidate
    raise AssertionError("unreachable: +y and +z cannot both be parallel to one direction")


class Camera:
    """A VTK-style camera.

    Parameters
    ----------
    position, focal_point : array_like of 3 floats
        Where the camera is and the point it looks at.
    view_up : array_like of 3 floats
        Approximate up; it need only not be parallel to the view direction.
    view_angle : float
        Full vertical view angle in degrees, ``0 < view_angle < 180``.
    clipping_range : (float, float) or None
        Explicit ``(near, far)`` depths; ``None`` lets :meth:`frame` hug the data.
    parallel_projection : bool
        Orthographic instead of perspective projection.
    parallel_scale : float
        Half the image height in world units under parallel projection.

    Raises
    ------
    InvalidCameraError
        If a value is non-finite or out of range, `position` equals
        `focal_point`, or `view_up` is parallel to the view direction.  The
        same checks run again in :meth:`frame`, since attributes may be reassigned.

    Examples
    --------
    >>> camera = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0))
    >>> camera.distance
    5.0
    >>> print(camera.azimuth(90).position.round(12))
    [5. 0. 0.]
    >>> Camera((5, 0, 0), (0, 0, 0), view_angle=190)
    Traceback (most recent call last):
    ...
    hybridvr.errors.InvalidCameraError: view_angle = 190.0, expected 0 < view_angle < 180
    """

    def __init__(self, position, focal_point, *, view_up=(0.0, 0.0, 1.0), view_angle=30.0,
                 clipping_range=None, parallel_projection=False, parallel_scale=1.0):
        self.position, self.focal_point, self.view_up = position, focal_point, view_up
        self.view_angle, self.clipping_range = view_angle, clipping_range
        self.parallel_projection, self.parallel_scale = parallel_projection, parallel_scale
        self._validate()

    def _validate(self):
        """Check every attribute and store it in canonical float64 form."""
        error = InvalidCameraError
        position = _vector(self.position, "position", error)
        focal_point = _vector(self.focal_point, "focal_point", error)
        view_up = _vector(self.view_up, "view_up", error, nonzero=True)
        if np.array_equal(position, focal_point):
            raise error(f"position = {_show(position)} equals focal_point, "
                        "expected distinct points")
        direction = focal_point - position
        if not np.all(np.isfinite(direction)):
            raise error(f"focal_point - position = {_show(direction)}, expected finite values")
        if _is_parallel(direction, view_up):
            raise error(f"view_up = {_show(view_up)} is parallel to the view direction "
                        f"{_show(_unit(direction))}, expected view_up not parallel to it")
        view_angle = _view_angle(self.view_angle)
        parallel_scale = _number(self.parallel_scale, "parallel_scale", error, low=0.0,
                                 rule="parallel_scale > 0")
        if not isinstance(self.parallel_projection, (bool, np.bool_)):
            raise error(f"parallel_projection = {self.parallel_projection!r}, "
                        "expected True or False")
        clipping_range = self.clipping_range
        if clipping_range is not None:
            near, far = _array(clipping_range, "clipping_range", 2, error,
                               "None or 2 finite numbers (near, far)").tolist()
            clipping_range = (near, far)
            if near >= far:
                raise error(f"clipping_range = {clipping_range!r}, expected near < far")
            if near <= 0.0 and not self.parallel_projection:
                raise error(f"clipping_range = {clipping_range!r}, "
                            "expected near > 0 under perspective projection")
        self.position, self.focal_point, self.view_up = position, focal_point, view_up
        self.view_angle, self.parallel_scale = view_angle, parallel_scale
        self.parallel_projection = bool(self.parallel_projection)
        self.clipping_range = clipping_range

    @classmethod
    def fit(cls, bounds, *, direction=(-1.0, -1.0, -1.0), view_up=(0.0, 0.0, 1.0),
            view_angle=30.0, parallel_projection=False, aspect=1.0):
        """Frame `bounds` like VTK's ``vtkRenderer::ResetCamera`` (ParaView's Reset Camera).

        The camera looks along `direction` at the box centre, from the distance at
        which the box's bounding sphere just fits the narrower field of view: the
        vertical `view_angle` for images at least as wide as tall (``aspect >= 1``),
        else the horizontal one, ``2 atan(tan(view_angle / 2) aspect)``. So the whole
        box is in view whatever the image's shape.

        Parameters
        ----------
        bounds : array_like of 6 floats
            ``(xmin, xmax, ymin, ymax, zmin, zmax)``.
        direction : array_like of 3 floats, or str
            View direction (the way the camera looks), or its name in
            :data:`VIEW_DIRECTIONS`: ``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``, ``"+z"``,
            ``"-z"`` (looking along that axis) or ``"iso"`` (the default diagonal).
        view_up : array_like of 3 floats
            Replaced by +y (or +z) if parallel to `direction`.
        view_angle : float
            Vertical view angle in degrees.
        parallel_projection : bool
            Orthographic, with ``parallel_scale`` the bounding sphere's radius
            (divided by `aspect` when that is below 1).
        aspect : float
            Image width / height the camera is for (default 1: the fit of a square
            image, which is also that of any wider one).

        Examples
        --------
        >>> camera = Camera.fit((0, 1, 0, 1, 0, 1))
        >>> print(camera.focal_point)
        [0.5 0.5 0.5]
        >>> math.isclose(camera.distance, (3 ** 0.5 / 2) / math.sin(math.radians(15)))
        True

        An image half as wide as tall fits the sphere into its horizontal angle:

        >>> tall = Camera.fit((0, 1, 0, 1, 0, 1), aspect=0.5)
        >>> half_width = math.atan(0.5 * math.tan(math.radians(15)))
        >>> math.isclose(tall.distance, (3 ** 0.5 / 2) / math.sin(half_width))
        True

        Looking down the z axis (ParaView's "-Z" button), +y up:

        >>> top = Camera.fit((0, 1, 0, 1, 0, 1), direction="-z")
        >>> print(top.direction_of_projection, top.view_up)
        [ 0.  0. -1.] [0. 1. 0.]
        """
        box = _bounds(bounds)
        if isinstance(direction, str):
            if direction.lower() not in VIEW_DIRECTIONS:
                raise InvalidParameterError(f"direction = {direction!r}, expected three numbers or one of "
                                            f"{', '.join(map(repr, VIEW_DIRECTIONS))}")
            direction = VIEW_DIRECTIONS[direction.lower()]
        direction = _vector(direction, "direction", InvalidParameterError, nonzero=True)
        view_angle = _view_angle(view_angle)
        aspect = _number(aspect, "aspect", InvalidParameterError, low=0.0, rule="aspect > 0")
        center, radius = _center_radius(box)
        half_angle = math.radians(view_angle) / 2.0
        parallel_scale = radius
        if aspect < 1.0:  # taller than wide: the horizontal angle is the narrower one
            half_angle = math.atan(math.tan(half_angle) * aspect)
            parallel_scale = radius / aspect
        distance = radius / math.sin(half_angle)
        return cls(center - distance * _unit(direction), center,
                   view_up=_usable_up(direction, view_up), view_angle=view_angle,
                   parallel_projection=parallel_projection, parallel_scale=parallel_scale)

    @classmethod
    def inside(cls, bounds, *, view_up=(0.0, 0.0, 1.0), view_angle=30.0):
        """A perspective camera at the centre of `bounds`, looking along +x.

        Examples
        --------
        >>> camera = Camera.inside((0, 2, 0, 4, 0, 2))
        >>> print(camera.position, camera.focal_point)
        [1. 2. 1.] [3. 2. 1.]
        """
        box = _bounds(bounds)
        center, _ = _center_radius(box)
        offset = 0.5 * float(np.max(box[1::2] - box[0::2])) or 1.0
        # The focal point must stay distinct from the centre after rounding.
        offset = max(offset, 4.0 * float(np.spacing(np.max(np.abs(center)))))
        return cls(center, center + (offset, 0.0, 0.0), view_angle=view_angle,
                   view_up=_usable_up((1.0, 0.0, 0.0), view_up))

    @property
    def direction_of_projection(self):
        """Unit vector from `position` towards `focal_point`."""
        return _unit(np.asarray(self.focal_point, float) - np.asarray(self.position, float))

    @property
    def distance(self):
        """Distance from `position` to `focal_point`."""
        return float(np.linalg.norm(np.subtract(self.focal_point, self.position, dtype=float)))

    def azimuth(self, degrees):
        """Rotate `position` `degrees` about `view_up` through the focal point; return self."""
        self._validate()
        angle = _number(degrees, "degrees", InvalidParameterError)
        self.position = self.focal_point + _rotate(self.position - self.focal_point,
                                                   self.view_up, angle)
        return self

    def elevation(self, degrees):
        """Rotate `position` `degrees` up over the focal point (VTK Elevation); return self.

        As in VTK the axis is ``cross(view_up, direction_of_projection)``, so
        positive angles raise the camera.  The orthogonalized `view_up` turns
        with the camera, so passing over a pole stays valid.

        Examples
        --------
        >>> camera = Camera((0, -5, 0), (0, 0, 0)).elevation(90)
        >>> print(camera.position.round(12) + 0.0, camera.view_up.round(12) + 0.0)
        [0. 0. 5.] [0. 1. 0.]
        """
        self._validate()
        angle = _number(degrees, "degrees", InvalidParameterError)
        _, right, up = _basis(self.position, self.focal_point, self.view_up)
        self.position = self.focal_point + _rotate(self.position - self.focal_point, -right, angle)
        forward, view_up = self.direction_of_projection, _rotate(up, -right, angle)
        view_up = view_up - np.dot(view_up, forward) * forward  # rounding drift
        self.view_up = view_up / np.linalg.norm(view_up)
        return self

    def zoom(self, factor):
        """Magnify by `factor`: divide `view_angle` (or `parallel_scale`) by it; return self."""
        self._validate()
        factor = _factor(factor)
        # The result is checked too: factor < 1 can push view_angle past 180.
        context = f"factor = {factor!r} gives "
        if self.parallel_projection:
            self.parallel_scale = _number(self.parallel_scale / factor, context + "parallel_scale",
                                          InvalidParameterError, low=0.0, rule="parallel_scale > 0")
        else:
            self.view_angle = _number(self.view_angle / factor, context + "view_angle",
                                      InvalidParameterError, low=0.0, high=180.0,
                                      rule="0 < view_angle < 180")
        return self

    def dolly(self, factor):
        """Move `position` towards the focal point, dividing the distance by `factor`; return self.

        Examples
        --------
        >>> print(Camera((0, 0, 8), (0, 0, 0), view_up=(0, 1, 0)).dolly(4).position)
        [0. 0. 2.]
        """
        self._validate()
        factor = _factor(factor)
        position = self.focal_point - (self.distance / factor) * self.direction_of_projection
        if np.array_equal(position, self.focal_point) or not np.all(np.isfinite(position)):
            raise InvalidParameterError(f"factor = {factor!r} moves position to {_show(position)},"
                                        " expected a finite position distinct from focal_point")
        self.position = position
        return self

    def copy(self):
        """An independent copy."""
        return Camera.from_dict(self.to_dict())

    def to_dict(self):
        """The constructor arguments as a JSON-able dict.

        Examples
        --------
        >>> camera = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0))
        >>> camera.to_dict()["position"], Camera.from_dict(camera.to_dict()).view_angle
        ([0.0, 0.0, 5.0], 30.0)
        """
        self._validate()
        clipping_range = None if self.clipping_range is None else list(self.clipping_range)
        return {"position": self.position.tolist(), "focal_point": self.focal_point.tolist(),
                "view_up": self.view_up.tolist(), "view_angle": self.view_angle,
                "clipping_range": clipping_range, "parallel_projection": self.parallel_projection,
                "parallel_scale": self.parallel_scale}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; unknown or missing keys raise InvalidParameterError."""
        if (not isinstance(data, Mapping) or not set(data) <= set(_FIELDS)
                or not {"position", "focal_point"} <= set(data)):
            raise InvalidParameterError(f"data = {data!r}, expected a mapping with keys "
                                        f"'position', 'focal_point' and optionally {_FIELDS[2:]}")
        return cls(**data)

    def __repr__(self):
        return (f"Camera(position={_show(self.position)}, focal_point={_show(self.focal_point)}, "
                f"view_up={_show(self.view_up)}, view_angle={self.view_angle!r}, "
                f"clipping_range={self.clipping_range!r}, "
                f"parallel_projection={self.parallel_projection!r}, "
                f"parallel_scale={self.parallel_scale!r})")

    def frame(self, bounds, width, height, samples, *, force=False):
        """The :class:`ViewFrame` rendering `bounds` into ``width x height x samples``.
        With `force`, `samples` may exceed 100000 (up to 2**24).

        Without a `clipping_range`, near/far are the extreme depths of the 8 box
        corners; under perspective near is kept >= ``1e-4 * far`` (camera inside
        the data), and flat data gets a thin slab around its depth.

        Raises
        ------
        InvalidCameraError
            If the camera is invalid, or (perspective) the box lies behind it.
        InvalidParameterError
            If `bounds`, `width`, `height` (1..32768) or `samples` (1..100000) is invalid.

        Examples
        --------
        >>> camera = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0))
        >>> view = camera.frame((-1, 1, -1, 1, -1, 1), 64, 32, 100)
        >>> view.near, view.far, view.aspect
        (4.0, 6.0, 2.0)
        """
        self._validate()
        width = _count(width, "width", MAX_IMAGE_SIZE)
        height = _count(height, "height", MAX_IMAGE_SIZE)
        samples = _count(samples, "samples", MAX_FORCED_SAMPLES if force else MAX_SAMPLES)
        box = _bounds(bounds)
        forward, right, up = _basis(self.position, self.focal_point, self.view_up)
        perspective = not self.parallel_projection
        if self.clipping_range is not None:
            near, far = self.clipping_range
        else:
            corners = np.array(np.meshgrid(box[0:2], box[2:4], box[4:6])).reshape(3, 8).T
            depths = (corners - self.position) @ forward
            near, far = float(depths.min()), float(depths.max())
            if perspective and far <= 0.0:
                raise InvalidCameraError(
                    f"position = {_show(self.position)}, focal_point = {_show(self.focal_point)}"
                    f" looks away from the data (far = {far!r}), expected far > 0")
            if near == far:
                padding = FLAT_SLAB_PADDING * (max(1.0, abs(far)) + _center_radius(box)[1])
                near, far = near - padding, far + padding
            if perspective:
                near = max(near, NEAR_FAR_RATIO * far)
        return ViewFrame(
            position=self.position, forward=forward, right=right, up=up, near=near, far=far,
            dz=(far - near) / samples, perspective=perspective,
            tan_half=math.tan(math.radians(self.view_angle) / 2.0), aspect=width / height,
            parallel_scale=self.parallel_scale, width=width, height=height, samples=samples)


_TRANSFORM_CHUNK = 1 << 16  # points per chunk of world_to_camera


@dataclass(frozen=True, eq=False)
class ViewFrame:
    """Maps between world, camera and screen coordinates for one render.

    Camera coordinates are ``(x, y, z)`` along ``(right, up, forward)`` from
    `position`; screen coordinates put sample ``(w, h, s)`` at the integer point
    ``(w, h, s)``.  Build one with :meth:`Camera.frame`.

    Examples
    --------
    >>> camera = Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0))
    >>> view = camera.frame((-1, 1, -1, 1, -1, 1), 4, 2, 10)
    >>> print(view.camera_to_screen(view.world_to_camera(view.sample_points(3, 0, 9))).round(9))
    [3. 0. 9.]
    >>> print(view.slice_depths()[:2].round(9), view.ray_directions().shape)
    [4.1 4.3] (2, 4, 3)
    """

    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    near: float
    far: float
    dz: float
    perspective: bool
    tan_half: float
    aspect: float
    parallel_scale: float
    width: int
    height: int
    samples: int

    def __post_init__(self):
        for name in ("position", "forward", "right", "up"):
            array = np.array(getattr(self, name), dtype=np.float64)
            array.setflags(write=False)  # frozen all the way down
            object.__setattr__(self, name, array)

    def _rotation(self):
        return np.stack([self.right, self.up, self.forward])

    def _half_extents(self):
        """Half image width and height, per unit depth (perspective) or in world units."""
        half_height = self.tan_half if self.perspective else self.parallel_scale
        return half_height * self.aspect, half_height

    def _pixel_rays(self, w, h):
        """The camera-space rays of pixels (w, h) (broadcast together), as the core
        samples them (``_core.pixel_rays``): (x0, y0, dx, dy, cos_theta), the ray from
        (x0, y0, 0) along (dx, dy, 1)."""
        w, h = np.broadcast_arrays(np.asarray(w, dtype=np.float64), np.asarray(h, dtype=np.float64))
        rays = _core.pixel_rays(self.core, np.ascontiguousarray(w.ravel()), np.ascontiguousarray(h.ravel()))
        return [a.reshape(w.shape) for a in rays]

    def _pixel_offsets(self):
        """Per-pixel (x, y) offsets, ``(1, width)`` and ``(height, 1)``: per unit depth
        (perspective) or in world units (parallel)."""
        x0, _, dx, _, _ = self._pixel_rays(np.arange(self.width), 0)
        _, y0, _, dy, _ = self._pixel_rays(0, np.arange(self.height))
        return (x0 + dx)[np.newaxis, :], (y0 + dy)[:, np.newaxis]  # one of each pair is 0

    def world_to_camera(self, points):
        """World points ``(..., 3)`` to camera coordinates ``(..., 3)``."""
        # Subtracting first keeps the digits of data far from the origin. Element-wise
        # products and sums, not a matrix product: BLAS kernels may round differently
        # for different array sizes, and a node shared by two pieces must land on the
        # same bits in both (DESIGN "Determinism").
        points = np.asarray(points, dtype=np.float64)
        rotation = self._rotation()
        out = np.empty(points.shape, dtype=np.float64)
        flat_in, flat_out = points.reshape(-1, 3), out.reshape(-1, 3)
        # In chunks of contiguous columns: the temporaries stay small and in cache.
        for start in range(0, len(flat_in), _TRANSFORM_CHUNK):
            chunk = flat_in[start:start + _TRANSFORM_CHUNK]
            d = [chunk[:, j] - self.position[j] for j in range(3)]
            for k in range(3):
                column = d[0] * rotation[k, 0]
                column += d[1] * rotation[k, 1]
                column += d[2] * rotation[k, 2]
                flat_out[start:start + _TRANSFORM_CHUNK, k] = column
        return out

    def camera_to_world(self, points):
        """Camera coordinates ``(..., 3)`` to world points ``(..., 3)``."""
        return self.position + np.asarray(points, dtype=np.float64) @ self._rotation()

    def camera_to_screen(self, points):
        """Camera coordinates ``(..., 3)`` to screen coordinates ``(X, Y, D)``.

        Under perspective, ``z == 0`` gives inf/nan without a warning and points
        behind the camera (``z < 0``) are mirrored through it.
        """
        points = np.asarray(points, dtype=np.float64)
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        half_width, half_height = self._half_extents()
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.perspective:
                half_width, half_height = half_width * z, half_height * z
            return np.stack([(x / half_width + 1.0) * (self.width / 2.0) - 0.5,
                             (1.0 - y / half_height) * (self.height / 2.0) - 0.5,
                             (z - self.near) / self.dz - 0.5], axis=-1)

    def slice_depths(self):
        """Depth ``z`` of each slice centre, shape ``(samples,)``."""
        return self.near + (np.arange(self.samples) + 0.5) * self.dz

    def ray_directions(self):
        """Unit world direction of the ray through each pixel centre, ``(height, width, 3)``."""
        if not self.perspective:
            return np.broadcast_to(self.forward, (self.height, self.width, 3)).copy()
        x, y = self._pixel_offsets()
        directions = self.forward + x[..., np.newaxis] * self.right + y[..., np.newaxis] * self.up
        return directions / np.linalg.norm(directions, axis=-1, keepdims=True)

    def ray_origins(self):
        """World origin of the ray through each pixel centre, ``(height, width, 3)``."""
        if self.perspective:
            return np.broadcast_to(self.position, (self.height, self.width, 3)).copy()
        x, y = self._pixel_offsets()
        return self.position + x[..., np.newaxis] * self.right + y[..., np.newaxis] * self.up

    def cos_theta(self):
        """Cosine between each pixel's ray and `forward`, ``(height, width)``."""
        if not self.perspective:
            return np.ones((self.height, self.width))
        return self._pixel_rays(np.arange(self.width)[np.newaxis, :], np.arange(self.height)[:, np.newaxis])[4]

    def sample_camera_points(self, w, h, s):
        """Camera coordinates ``(..., 3)`` of samples ``(w, h, s)``, broadcast together."""
        w, h, s = np.broadcast_arrays(w, h, s)
        x0, y0, dx, dy, _ = self._pixel_rays(w, h)
        z = self.near + (np.asarray(s, dtype=np.float64) + 0.5) * self.dz
        return np.stack([x0 + dx * z, y0 + dy * z, z], axis=-1)

    def sample_points(self, w, h, s):
        """World positions ``(..., 3)`` of samples ``(w, h, s)``, broadcast together."""
        return self.camera_to_world(self.sample_camera_points(w, h, s))

    def segment_lengths(self):
        """World length of one slice along each pixel's ray, ``(height, width)``."""
        return self.dz / self.cos_theta()

    @functools.cached_property
    def core(self):
        """The frame as the compiled core takes it (a ``hybridvr._core.Frame``), made once."""
        return _core.Frame(width=int(self.width), height=int(self.height), samples=int(self.samples),
                           near=float(self.near), far=float(self.far), dz=float(self.dz),
                           perspective=bool(self.perspective), tan_half=float(self.tan_half),
                           aspect=float(self.aspect), parallel_scale=float(self.parallel_scale))
