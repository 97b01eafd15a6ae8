"""The camera of the view options (``--camera``, ``--azimuth``, ``--elevation``, ``--zoom``)."""

from __future__ import annotations

import json

from .. import errors

#: Camera zoom of each demo (with --camera outside and no --zoom): the data fill the frame.
DEMO_ZOOM = {"tets": 1.3, "hexes": 1.3, "grid": 1.3, "curvilinear": 1.3, "points": 1.8}


def _global_bounds(piece, comm):
    """The bounds of the whole data set from every rank's piece."""
    import numpy as np

    lows = comm.allreduce([np.array(piece.bounds[0::2], dtype=np.float64)], "min")
    highs = comm.allreduce([np.array(piece.bounds[1::2], dtype=np.float64)], "max")
    return tuple(float(v) for pair in zip(lows, highs) for v in pair)


def _camera(s, bounds):
    from ..camera import Camera

    spec = s.camera
    if isinstance(spec, dict):
        try:
            camera = Camera.from_dict(spec)
        except errors.HybridVRError as exc:
            raise type(exc)(f"camera table of the scene file: {exc}") from None
    elif spec == "outside":
        camera = Camera.fit(bounds)
    elif spec == "inside":
        camera = Camera.inside(bounds)
    else:
        try:
            with open(spec) as f:
                data = json.load(f)
        except (OSError, json.JSONDecodeError) as exc:
            raise errors.ReadError(f"--camera {spec}: not 'outside', 'inside' or a readable camera JSON ({exc})") \
                from None
        try:
            camera = Camera.from_dict(data)
        except errors.HybridVRError as exc:
            raise type(exc)(f"--camera {spec}: {exc}") from None
    if s.azimuth:
        camera.azimuth(s.azimuth)
    if s.elevation:
        camera.elevation(s.elevation)
    if s.zoom != 1.0:
        camera.zoom(s.zoom)
    return camera
