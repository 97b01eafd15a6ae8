"""The previews' stand-in grid (hybridvr.viewer.proxy) against independent references: a
linear field is interpolated exactly inside the tets (closed form), scipy's Delaunay
point location says which nodes are inside which tet, pieces merge to the whole, and a
viewer's previews are the stand-in's renders while its full frames are the mesh's."""

import numpy as np
import pytest

import hybridvr
from hybridvr import Camera
from hybridvr.viewer import proxy

from _viewer import png_array, running_viewer, small_mesh, with_client

GRADIENT, CONSTANT = np.array([0.7, -1.3, 2.1]), 0.4


@pytest.fixture(scope="module")
def delaunay_mesh():
    """Tets of scipy's Delaunay triangulation of random points, a linear point field
    and each tet's index as a cell field."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(7)
    points = rng.uniform(-1.0, 1.0, (300, 3)) * [1.0, 0.8, 0.6]
    triangulation = Delaunay(points)
    mesh = hybridvr.UnstructuredMesh(points, {"tetra": triangulation.simplices},
                                     point_data={"linear": points @ GRADIENT + CONSTANT},
                                     cell_data={"index": np.arange(len(triangulation.simplices), dtype=np.float64)})
    return mesh, triangulation


def _nodes(grid):
    x, y, z = np.meshgrid(*grid.axes, indexing="ij")
    return np.stack([x.ravel(order="F"), y.ravel(order="F"), z.ravel(order="F")], axis=1)  # x fastest


def test_a_linear_field_is_exact_inside_and_nan_outside(delaunay_mesh):
    mesh, triangulation = delaunay_mesh
    dims = (11, 9, 7)
    grid = proxy.preview_grid(mesh, mesh.bounds, dims)
    assert grid.dims == dims
    np.testing.assert_allclose(grid.bounds, mesh.bounds, rtol=0, atol=1e-12)
    nodes = _nodes(grid)
    simplex = triangulation.find_simplex(nodes)
    inside = simplex >= 0
    assert 0.2 < inside.mean() < 0.9  # both kinds of node are tested
    linear = grid.point_data["linear"].ravel(order="F")
    index = grid.point_data["index"].ravel(order="F")
    np.testing.assert_allclose(linear[inside], nodes[inside] @ GRADIENT + CONSTANT, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(index[inside], simplex[inside])  # no node lies on a face of random tets
    assert np.isnan(linear[~inside]).all() and np.isnan(index[~inside]).all()


def test_the_pieces_sum_to_the_whole(delaunay_mesh):
    mesh, _ = delaunay_mesh
    dims = (9, 8, 6)
    whole, counts = proxy.resample_sums(mesh, mesh.bounds, dims)
    parts = [proxy.resample_sums(piece, mesh.bounds, dims) for piece in mesh.split(3)]
    np.testing.assert_array_equal(sum(p[1] for p in parts), counts)
    for name in whole:
        np.testing.assert_allclose(sum(p[0][name] for p in parts), whole[name], rtol=1e-12, atol=1e-12)


def test_when_there_is_a_stand_in():
    from hybridvr.parallel import SerialComm

    tets = small_mesh()
    bounds = tets.bounds
    assert proxy.wanted_dims("auto", tets, bounds, SerialComm()) is None  # few tets: the mesh itself
    assert proxy.wanted_dims(0, tets, bounds, SerialComm()) is None
    assert max(proxy.wanted_dims(20, tets, bounds, SerialComm())) == 20
    grid = hybridvr.demo.demo_grid(8)
    assert proxy.wanted_dims(20, grid, grid.bounds, SerialComm()) is None  # not a tet mesh
    assert proxy.grid_dims((0, 1, 0, 1, 0, 0), 10) is None  # flat


def test_previews_are_the_stand_ins_renders_and_full_frames_the_meshs():
    mesh = small_mesh()
    size, samples = (48, 40), 24
    with running_viewer(mesh, size=size, samples=samples, preview_grid=14, colormap="plasma") as (server, _):
        grid = server.session.backend.proxy
        assert grid is not None and max(grid.dims) == 14

        async def script(client, http):
            full, full_png = await client.next("frame")
            await client.send({"type": "interact", "action": "orbit", "dx": 20, "dy": 5, "width": 48, "height": 40})
            preview, preview_png = await client.next("frame")
            return full, full_png, preview, preview_png
        full, full_png, preview, preview_png = with_client(server, script)
    assert preview["quality"] == "preview" and full["quality"] == "full"
    exact = hybridvr.render(mesh, "density", camera=Camera.from_dict(full["camera"]),
                            transfer_function=hybridvr.TransferFunction(colormap="plasma"), width=48, height=40,
                            samples=samples)
    np.testing.assert_array_equal(png_array(full_png), exact.image())
    # The stand-in with the mesh's range (its own is a little narrower).
    values = mesh.field("density").values
    span = (float(values.min()), float(values.max()))
    tf = hybridvr.TransferFunction(colormap="plasma", range=span, opacity_range=span)
    stand_in = hybridvr.render(grid, "density", camera=Camera.from_dict(preview["camera"]), transfer_function=tf,
                               width=12, height=10, samples=16)
    np.testing.assert_array_equal(png_array(preview_png), stand_in.image())
    # And it looks like the mesh: the same frame of the mesh differs little.
    mesh_preview = hybridvr.render(mesh, "density", camera=Camera.from_dict(preview["camera"]),
                                   transfer_function=tf, width=12, height=10, samples=16)
    assert np.abs(stand_in.image().astype(int) - mesh_preview.image().astype(int)).mean() < 3.0
