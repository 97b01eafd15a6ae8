"""Mouse interaction on a :class:`~hybridvr.Camera`, as VTK's
``vtkInteractorStyleTrackballCamera`` does it (the default style of ParaView's and
VTK's render windows), so a drag in the viewer turns the data the way it turns in them.

Screen deltas are in pixels of the shown image, with y growing downwards (the browser's
convention); VTK's event positions grow upwards, so dy changes sign on the way in.

Examples
--------
>>> from hybridvr import Camera
>>> camera = Camera((0, -10, 0), (0, 0, 0))
>>> print(orbit(camera, dx=-75, dy=0, width=500, height=500).position.round(6))
[ 5.       -8.660254  0.      ]
"""

from __future__ import annotations

import math

import numpy as np

#: vtkInteractorStyle::MotionFactor (degrees of rotation per 1/20 of the window, and the
#: wheel's dolly exponent).
MOTION_FACTOR = 10.0
#: vtkInteractorStyle::MouseWheelMotionFactor.
MOUSE_WHEEL_MOTION_FACTOR = 1.0


def orbit(camera, dx, dy, width, height):
    """Left-button drag (vtkInteractorStyleTrackballCamera::Rotate): azimuth by
    ``-200 dx / width`` degrees, then elevation by ``+200 dy / height`` degrees (dy down
    the screen); view up is kept orthogonal. Changes `camera` in place and returns it."""
    azimuth = dx * (-20.0 / width) * MOTION_FACTOR
    elevation = -dy * (-20.0 / height) * MOTION_FACTOR
    camera.azimuth(azimuth)
    camera.elevation(elevation)
    camera.clipping_range = None  # VTK resets the clipping range after each move
    return camera


def pan(camera, dx, dy, width, height):
    """Shift-drag, middle or right button (vtkInteractorStyleTrackballCamera::Pan): the
    point under the mouse on the focal plane follows the mouse, so the camera and its
    focal point move by ``-(dx right - dy up)`` pixel widths at the focal distance.

    Examples
    --------
    >>> from hybridvr import Camera
    >>> camera = Camera((0, -10, 0), (0, 0, 0), parallel_projection=True, parallel_scale=2.0)
    >>> print(pan(camera, dx=100, dy=0, width=400, height=400).focal_point)
    [-1.  0.  0.]
    """
    forward = camera.direction_of_projection
    right = np.cross(forward, camera.view_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    if camera.parallel_projection:
        world_per_pixel = 2.0 * camera.parallel_scale / height
    else:
        world_per_pixel = 2.0 * camera.distance * math.tan(math.radians(camera.view_angle) / 2.0) / height
    motion = world_per_pixel * (-dx * right + dy * up)
    camera.position = camera.position + motion
    camera.focal_point = camera.focal_point + motion
    camera.clipping_range = None
    return camera


def dolly(camera, steps):
    """Mouse wheel (vtkInteractorStyleTrackballCamera::OnMouseWheelForward/Backward):
    each step forward (away from the user, ``steps > 0``) dollies by
    ``1.1 ** (0.2 MOTION_FACTOR MOUSE_WHEEL_MOTION_FACTOR)``, backward by its inverse:
    the camera moves towards the focal point (under parallel projection the parallel
    scale shrinks instead)."""
    factor = 1.1 ** (0.2 * MOTION_FACTOR * MOUSE_WHEEL_MOTION_FACTOR * steps)
    if camera.parallel_projection:
        camera.zoom(factor)
    else:
        camera.dolly(factor)
    camera.clipping_range = None
    return camera


ACTIONS = {"orbit": orbit, "pan": pan}
