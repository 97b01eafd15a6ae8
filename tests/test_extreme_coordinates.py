"""Extreme but valid coordinates (DESIGN "How we test", issue 6): data around 1e12 or
scaled to 1e-12 / 1e12 renders the same picture as the same data near the origin, for
every data kind. The renderer works in the camera's frame (relative to the camera and
the scene's reference point), so only the input's own rounding may differ."""

import numpy as np
import pytest

import hybridvr
from _design_oracle import composite_tolerance
from hybridvr.demo import demo_grid, demo_points, demo_tets
from hybridvr.parallel import SimulatedComm

#: (scale, offset): tiny, huge, far from the origin, far and tiny relative to the offset.
TRANSFORMS = [(1e-12, 0.0), (1e12, 0.0), (1.0, 1e6), (1e3, 1e12), (1e-9, 1e-6), (1.0, -1e9)]

KW = dict(width=48, height=40, samples=64)


def _tets(scale, offset):
    d = demo_tets(7)
    return hybridvr.UnstructuredMesh(d["points"] * scale + offset, {"tetra": d["tetra"]},
                                     point_data=d["point_data"])


def _grid(scale, offset):
    g = demo_grid(12)
    return hybridvr.RectilinearGrid(*(a * scale + offset for a in g.axes), point_data=g.point_data)


def _points(scale, offset):
    p = demo_points(3000)
    radius = None if p.radius is None else p.radius * scale
    return hybridvr.PointCloud(p.positions * scale + offset, point_data=p.point_data, radius=radius)


KINDS = {"tets": _tets, "grid": _grid, "points": _points}


@pytest.fixture(scope="module")
def references():
    return {kind: hybridvr.render(make(1.0, 0.0), **KW) for kind, make in KINDS.items()}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("scale,offset", TRANSFORMS)
def test_extreme_coordinates_render_the_same_picture(references, kind, scale, offset):
    data = KINDS[kind](scale, offset)
    rgba = hybridvr.render(data, **KW).rgba
    reference = references[kind].rgba
    assert reference[..., 3].max() > 0.3, "the reference picture is nearly empty"
    # The same scene in other units: every value agrees to float32 compositing rounding,
    # except where the input coordinates' own rounding (offsets of 1e6-1e12 leave ~1e-10
    # to 1e-4 of a cell) moves a sample across a cell face: at most 1 in 1000 values,
    # and by at most one faint sample's share (measured: 0 to 1 values, up to 7e-5).
    error = np.abs(rgba - reference)
    where = f"{kind} at scale {scale}, offset {offset}"
    assert np.mean(error > composite_tolerance(KW["samples"])) <= 1e-3, where
    assert error.max() <= 1e-3, where


@pytest.mark.parametrize("kind", KINDS)
def test_far_from_the_origin_parallel_is_serial(kind):
    data = KINDS[kind](1e3, 1e12)
    serial = hybridvr.render(data, **KW)
    parallel = hybridvr.render(data, comm=SimulatedComm(3), **KW)
    if kind == "points":  # kernel sums in another order: within 1/255
        assert np.abs(parallel.rgba - serial.rgba).max() <= 1 / 255
    else:
        assert parallel.rgba.tobytes() == serial.rgba.tobytes()
