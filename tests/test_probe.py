"""The image partition's probe rays through tets (core probe_tets) against the numpy
cast they replaced (tests/_probe_oracle.py), on the same deferred elements and rays."""

import os
import sys

import numpy as np
import pytest

import hybridvr
from hybridvr import _scheme
from hybridvr.demo import demo_tets
from hybridvr.parallel import SimulatedComm, partition

sys.path.insert(0, os.path.dirname(__file__))
from _probe_oracle import cast_tets  # noqa: E402

CAMERAS = {
    "outside": lambda b: hybridvr.Camera.fit(b),
    "inside": lambda b: hybridvr.Camera.inside(b),
    "parallel": lambda b: hybridvr.Camera.fit(b, parallel_projection=True),
}


def _probed_ranks(mesh, camera, monkeypatch, **kw):
    """(rank, probe grid) of each rank of a 3-rank render, as the partition probed them."""
    captured = []
    original = _scheme.RankFrame.tile_work

    def spy(self, grid, out):
        captured.append((self, grid))
        return original(self, grid, out)

    monkeypatch.setattr(_scheme.RankFrame, "tile_work", spy)
    hybridvr.render(mesh, camera=camera, comm=SimulatedComm(3), large_element_samples=0, **kw)
    return captured


@pytest.mark.parametrize("camera_kind", list(CAMERAS))
@pytest.mark.parametrize("centering", ["node", "cell"])
def test_core_probe_matches_the_numpy_cast(monkeypatch, camera_kind, centering):
    d = demo_tets(9)
    fields = {"point_data": d["point_data"]} if centering == "node" else {"cell_data": d["cell_data"]}
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, **fields)
    depth = np.full((40, 48), np.inf)
    depth[10:25, 5:30] = 4.0  # background geometry ends some probe rays early
    seen = 0
    core_cast = partition.cast_tets
    for rank, grid in _probed_ranks(mesh, CAMERAS[camera_kind](mesh.bounds), monkeypatch,
                                    width=48, height=40, samples=70, background_depth=depth):
        core, oracle = np.zeros((2, grid.size)), np.zeros((2, grid.size))
        monkeypatch.setattr(partition, "cast_tets", core_cast)
        partition.probe_items(rank.sampler, rank.scene, rank.footprints, grid, core)
        monkeypatch.setattr(partition, "cast_tets", cast_tets)
        partition.probe_items(rank.sampler, rank.scene, rank.footprints, grid, oracle)
        np.testing.assert_allclose(core, oracle, rtol=1e-9, atol=1e-9)
        seen += int(oracle[0].sum() > 0 and oracle[1].sum() > 0)
    assert seen >= 1  # the probes saw the data (slices and optical depth)


def test_probe_tets_rejects_spans_off_the_grid():
    from hybridvr import _core

    rays = np.zeros(4)
    with pytest.raises(ValueError, match="span leaves the probe grid"):
        _core.probe_tets(np.zeros((3, 4, 1)), np.zeros((1, 1)), np.array([[1], [2], [0], [1]]), rays, rays, rays,
                         rays, np.ones(4), np.full(4, 10), 2, True, 1.0, 2.0, 0.1, 10, 4, 3, np.zeros(2), 0.0, 1.0,
                         1.0, 1.0, np.zeros(12), np.zeros(12))
