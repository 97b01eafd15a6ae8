"""Real meshes made by TetGen, Gmsh and OpenFOAM (../shared/data; skipped when absent)."""

import os
import pathlib

import meshio
import numpy as np
import pytest

import hybridvr

DATA = pathlib.Path(os.environ.get("HYBRIDVR_DATA", pathlib.Path(__file__).resolve().parents[2] / "shared" / "data"))
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data is not here")


def load(name):
    return hybridvr.UnstructuredMesh.from_meshio(meshio.read(DATA / name))


def render_views(mesh, field, **kw):
    """Outside, inside and parallel views of the mesh."""
    views = [hybridvr.Camera.fit(mesh.bounds), hybridvr.Camera.inside(mesh.bounds),
             hybridvr.Camera.fit(mesh.bounds, direction=(1, -0.3, 0.2), parallel_projection=True)]
    return [hybridvr.render(mesh, field, camera=c, width=96, height=80, samples=120, **kw) for c in views]


def assert_watertight(mesh, field, min_samples=1000):
    for result in render_views(mesh, field):
        stats = result.stats
        assert stats["samples_stage1"] + stats["samples_stage3"] > min_samples
        # A conforming mesh has exactly one writer per sample: no gap, no double write.
        assert stats["samples_overlapping"] == 0
        assert stats["elements_skipped_degenerate"] == 0
        assert np.isfinite(result.rgba).all()


def test_tetgen_hinge_renders_watertight():
    mesh = load("hinge_tetgen.vtu")
    mesh.point_data["x"] = mesh.points[:, 0].copy()  # the file has no field
    assert_watertight(mesh, "x")


def test_gmsh_assembly_parts_render_watertight():
    # 18 parts meshed one by one: no node is shared between parts, so their interfaces
    # need not match and a sample there may be claimed by two parts (counted, resolved
    # deterministically). Each part on its own is conforming.
    mesh = load("as1.vtu")
    part = mesh.cell_data["volume_id"]
    tets = mesh.connectivity.reshape(-1, 4)
    for value in np.unique(part)[:6]:
        selected = part == value
        piece = hybridvr.UnstructuredMesh(mesh.points, {"tetra": tets[selected]}, cell_data={"id": part[selected]})
        assert_watertight(piece, "id", min_samples=-1)  # a thin part may miss every sample of a view
    whole = render_views(mesh, "volume_id")
    written = sum(r.stats["samples_stage1"] + r.stats["samples_stage3"] for r in whole)
    assert sum(r.stats["samples_overlapping"] for r in whole) < 1e-3 * written


def test_flange_hexes_and_wedges():
    mesh = load("flange_T.vtu")
    assert set(np.unique(mesh.cell_types)) == {12, 13}
    results = render_views(mesh, "T")
    for result in results:
        assert result.stats["samples_stage1"] + result.stats["samples_stage3"] > 1000
        assert result.rgba[..., 3].max() > 0.05
    # Images do not depend on which stage sampled an element.
    again = hybridvr.render(mesh, "T", camera=hybridvr.Camera.fit(mesh.bounds), width=96, height=80, samples=120,
                            large_element_samples=0)
    assert again.rgba.tobytes() == results[0].rgba.tobytes()
