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
    """The camera of the settings `s` for data of `bounds`: ``--camera`` (outside: fitted to
    an image of ``--size``, looking along ``--view`` with ``--view-up``), then the turns and zoom."""
    from ..camera import Camera

    spec = s.camera
    view, view_up = getattr(s, "view", None) or "iso", getattr(s, "view_up", None)
    if spec != "outside" and (view != "iso" or view_up is not None):
        shown = "--view" if view != "iso" else "--view-up"
        where = "a camera table" if isinstance(spec, dict) else f"--camera {spec}"
        raise errors.InvalidParameterError(f"{shown}: sets the direction of the fitted camera (--camera outside); "
                                           f"{where} gives its own")
    if isinstance(spec, dict):
        try:
            camera = Camera.from_dict(spec)
        except errors.HybridVRError as exc:
            raise type(exc)(f"camera table of the scene file: {exc}") from None
    elif spec == "outside":
        width, height = s.size
        up = {} if view_up is None else {"view_up": view_up}
        if view_up is not None and _parallel(view, view_up):
            raise errors.InvalidParameterError(f"--view-up {','.join(f'{v:g}' for v in view_up)}: parallel to the "
                                               f"view direction {view}; give an up direction across it")
        camera = Camera.fit(bounds, direction=view, aspect=width / height, **up)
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


def _parallel(view, view_up):
    import numpy as np

    from ..camera import PARALLEL_TOLERANCE, VIEW_DIRECTIONS

    d, u = (np.asarray(v, dtype=np.float64) for v in (VIEW_DIRECTIONS[view], view_up))
    return bool(np.linalg.norm(np.cross(d / np.linalg.norm(d), u / np.linalg.norm(u))) < PARALLEL_TOLERANCE)
