"""The tets the image partition's probe rays cross are the rasterizer's own
(_core.element_tets, cells/geometry.h build_element_tets): they fill each cell
(closed-form volumes of a box, a wedge and a pyramid), their corners are the cell's
nodes or its node average, and their values the node values, their mean or the cell value."""

import numpy as np
import pytest

from hybridvr import _core

# VTK node order of a unit box, a unit right wedge (height 1) and a pyramid (unit square
# base, apex at height 1): volumes 1, 1/2 and 1/3.
BOX = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]
WEDGE = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]]
PYRAMID = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]]
TET = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
CELLS = {"tet": (10, TET, 1 / 6), "hex": (12, BOX, 1.0), "wedge": (13, WEDGE, 0.5), "pyramid": (14, PYRAMID, 1 / 3)}


def _mesh(cells, values, per_node):
    """MeshArrays of the cells (list of (vtk type, nodes)), nodes numbered in turn; the
    same points serve as camera and world points (the split is made in world space)."""
    points = np.concatenate([np.asarray(nodes, dtype=np.float64) for _, nodes in cells])
    sizes = [len(nodes) for _, nodes in cells]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    types = np.array([t for t, _ in cells], dtype=np.uint8)
    return points, _core.MeshArrays(points, points, np.arange(len(points), dtype=np.int64), offsets, types,
                                    [np.ascontiguousarray(values, dtype=np.float64)], [per_node])


def _volumes(corners):
    a, b, c, d = (corners[:, i] for i in range(4))
    return np.abs(np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))) / 6


@pytest.mark.parametrize("name", list(CELLS))
def test_the_tets_fill_the_cell(name):
    code, nodes, volume = CELLS[name]
    rng = np.random.default_rng(7)
    values = rng.uniform(size=len(nodes))
    points, mesh = _mesh([(code, nodes)], values, per_node=True)
    owner, corners, corner_values = _core.element_tets(mesh, np.array([0]), 0)
    assert corners.shape == (len(owner), 4, 3) and corner_values.shape == (len(owner), 4)
    assert np.all(owner == 0)
    assert _volumes(corners).sum() == pytest.approx(volume, rel=1e-12)
    # Each corner is a node (with its value) or the node average (with the mean value).
    centroid = points.mean(axis=0)
    for corner, value in zip(corners.reshape(-1, 3), corner_values.ravel()):
        node = np.flatnonzero(np.all(points == corner, axis=1))
        if len(node):
            assert value == values[node[0]]
        else:
            np.testing.assert_allclose(corner, centroid, rtol=0, atol=1e-15)
            assert value == pytest.approx(values.mean(), rel=1e-12)


def test_cells_of_a_mixed_piece_and_cell_values():
    cells = [(c, np.asarray(n, dtype=np.float64) + 3.0 * i) for i, (c, n, _) in enumerate(CELLS.values())]
    values = np.array([10.0, 20.0, 30.0, 40.0])
    _, mesh = _mesh(cells, values, per_node=False)
    which = np.array([3, 1])  # the pyramid, then the hexahedron
    owner, corners, corner_values = _core.element_tets(mesh, which, 0)
    assert set(owner.tolist()) == {0, 1} and np.all(np.diff(owner) >= 0)  # in the order asked for
    np.testing.assert_array_equal(corner_values, np.repeat(values[which][owner], 4).reshape(-1, 4))
    assert _volumes(corners[owner == 0]).sum() == pytest.approx(1 / 3, rel=1e-12)
    assert _volumes(corners[owner == 1]).sum() == pytest.approx(1.0, rel=1e-12)


def test_bad_channel_or_element_is_an_error():
    _, mesh = _mesh([(10, TET)], np.zeros(4), per_node=True)
    with pytest.raises(ValueError, match="element_tets: channel 1, expected 0 <= channel < 1"):
        _core.element_tets(mesh, np.array([0]), 1)
    with pytest.raises(ValueError, match="element_tets: element index 5 out of range"):
        _core.element_tets(mesh, np.array([5]), 0)
