"""Tests of the 3D-rasterization sampler (PAPER "Sampler 1"; DESIGN "Sample grid G and
screen space" and "Which element writes a sample") through hybridvr._core.

Reference: tests/_oracle.py (point location by winding numbers, values by the inverse
isoparametric map). For speed the sample-by-sample comparisons use _fixtures.locate,
the same computation vectorized over samples; test_fast_oracle_agrees_with_oracle
checks that it reproduces _oracle.locate_samples exactly.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import _fixtures as fx  # noqa: E402
import _oracle  # noqa: E402
from _fixtures import HEX, PYRAMID, TET, TYPES, WEDGE  # noqa: E402
from hybridvr import Camera, _core  # noqa: E402
from hybridvr.demo import demo_hexes, demo_tets  # noqa: E402

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
LARGE = (0, 100, 10 ** 9)
RTOL, ATOL = 1e-5, 1e-6
PAPER_TET = np.array([(8.5, 6.5, 4.2), (12.5, 6.5, 4.2), (10.5, 11.1, 4.2), (10.5, 7.5, 6.8)])
PAPER_SAMPLES = {(10, 7, 5), (11, 7, 5), (10, 8, 5), (11, 8, 5)}


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def total_overlaps(r):
    return r.stats1["overlapping_writes"] + r.stats3["overlapping_writes"]


def render_every_path(frame, mesh, fields, per_node, **kw):
    """Renders with every element small, the default split and every element large;
    the three stores must be identical to the bit. Returns the default render."""
    renders = [fx.rasterize(frame, mesh, fields, per_node, large=a, **kw) for a in LARGE]
    for a, r in zip(LARGE, renders):
        s = r.stats1
        assert (s["elements_sampled"] + s["elements_deferred"] + s["elements_culled"]
                + s["elements_skipped_degenerate"]) == mesh.num_cells, a
        assert r.store.count_samples() == len(r.where)
        assert s["samples_written"] + r.stats3["samples_written"] == len(r.where) - r.nearest_filled
        np.testing.assert_array_equal(r.where, renders[1].where, err_msg=f"large={a}")
        np.testing.assert_array_equal(r.values.view(np.uint32), renders[1].values.view(np.uint32),
                                      err_msg=f"large={a}")
    assert renders[0].stats1["elements_sampled"] + renders[0].stats1["elements_deferred"] > 0
    return renders[1]


def camera_for(bounds, rng, perspective, zoom=1.3):
    return Camera.fit(bounds, direction=rng.normal(size=3),
                      parallel_projection=not perspective).zoom(zoom)


def assert_values_close(got, want, what):
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    bad = np.abs(got - want) > RTOL * np.abs(want) + ATOL
    assert not bad.any(), (f"{what}: {bad.sum()} of {len(want)} values differ, first got "
                           f"{got[bad][:3]} want {want[bad][:3]}")


def assert_coverage(owner, written, what=""):
    """Written samples == samples the oracle puts inside (boundary samples ignored)."""
    missing = np.flatnonzero((owner >= 0) & ~written)
    extra = np.flatnonzero((owner == -1) & written)
    assert not (owner == -2).any(), f"{what}: the oracle sees overlapping cells"
    assert len(missing) == 0 and len(extra) == 0, (
        f"{what}: {len(missing)} samples inside not written (first {missing[:5]}), "
        f"{len(extra)} samples outside written (first {extra[:5]})")


def check_mesh_against_oracle(frame, mesh, r, node_values, cell_channel=0, node_channel=1):
    """r rendered with channel `cell_channel` = cell index and `node_channel` = node_values."""
    X, _ = fx.sample_grid(frame)
    owner, expected = fx.locate(mesh, X, point_values=node_values)
    written, values = r.dense(frame)
    written, values = written.ravel(), values.reshape(len(X), -1)
    assert_coverage(owner, written)
    inside = (owner >= 0) & written
    np.testing.assert_array_equal(values[inside, cell_channel], owner[inside].astype(np.float32))
    assert_values_close(values[inside, node_channel], expected[inside], "node field")
    return owner


# --------------------------------------------------------------------------------------
# the reference itself
# --------------------------------------------------------------------------------------
def test_fast_oracle_agrees_with_oracle():
    rng = np.random.default_rng(11)
    mesh = fx.block_mesh(rng, "mixed", 2, jitter=0.12)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    samples = [rng.uniform(lo - 0.05, hi + 0.05, size=(120, 3))]
    for i in rng.choice(mesh.num_cells, 10, replace=False):  # points on and near faces
        tris = _oracle.cell_triangles(int(mesh.cell_types[i]), mesh.points[mesh.cell_nodes(i)])
        t = tris[rng.integers(len(tris))]
        w = rng.dirichlet(np.ones(3), size=4)
        samples.append(w @ t + rng.normal(scale=[[0.0], [1e-10], [1e-3], [1e-2]], size=(4, 3)))
    samples = np.concatenate(samples)
    values = _oracle.linear_field(mesh.points) + np.sin(3 * mesh.points[:, 0])
    owner, got = fx.locate(mesh, samples, point_values=values)
    want_owner, want = _oracle.locate_samples(*mesh.oracle_args(), samples, point_values=values)
    np.testing.assert_array_equal(owner, want_owner)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert (owner == -3).sum() >= 10 and (owner >= 0).sum() > 20 and (owner == -1).sum() > 20


# --------------------------------------------------------------------------------------
# 1. the paper's worked example
# --------------------------------------------------------------------------------------
def test_paper_worked_example_screen_tet():
    got = _core.rasterize_screen_tet(PAPER_TET)
    assert got.dtype == np.int32 and got.shape == (4, 3)
    assert {tuple(p) for p in got.tolist()} == PAPER_SAMPLES


@pytest.mark.parametrize("order", [[0, 1, 2, 3], [1, 0, 2, 3], [3, 2, 1, 0]])
def test_paper_worked_example_any_node_order(order):
    got = _core.rasterize_screen_tet(PAPER_TET[order])
    assert sorted(map(tuple, got.tolist())) == sorted(PAPER_SAMPLES)


def test_paper_worked_example_through_the_stages():
    # The same tet as a world-space element in a frame whose screen space is that of the
    # paper: its bounding box holds 4 x 5 x 2 = 40 lattice points, so it is small for
    # a >= 40 and large for a < 40; either way it writes exactly the paper's 4 samples.
    frame, to_world = fx.paper_frame()
    mesh = fx.Mesh.single(TET, to_world(PAPER_TET))
    np.testing.assert_allclose(frame.camera_to_screen(frame.world_to_camera(mesh.points)),
                               PAPER_TET, atol=1e-12)
    for a, sampled in [(40, 1), (39, 0), (10 ** 9, 1), (0, 0)]:
        r = fx.rasterize(frame, mesh, [np.array([2.5])], [False], large=a)
        assert r.stats1["elements_sampled"] == sampled, a
        assert r.stats1["elements_deferred"] == 1 - sampled, a
        assert {tuple(p) for p in r.where.tolist()} == PAPER_SAMPLES, a
        assert np.all(r.values == np.float32(2.5))


# --------------------------------------------------------------------------------------
# 2. single cells and small meshes against the oracle
# --------------------------------------------------------------------------------------
def make_cell(rng, ctype, shape, inverted):
    if shape == "regular":
        return fx.random_cell(rng, ctype, jitter=0.12, inverted=inverted)
    if shape == "thin":  # nearly degenerate: squashed to 3 % of its size
        return fx.random_cell(rng, ctype, jitter=0.05, inverted=inverted, thin=0.03)
    if shape == "near_collapse":  # nearly degenerate: one node almost on another
        pts = fx.random_cell(rng, ctype, jitter=0.05, inverted="none")
        pts[1] = pts[0] + 1e-3 * (pts[1] - pts[0])
        if inverted == "reflect":
            pts[:, 0] = -pts[:, 0]
        elif inverted == "order":
            pts = pts[fx.MIRROR_ORDER[ctype]]
        return pts
    raise ValueError(shape)


@settings(max_examples=50, **SETTINGS)
@given(ctype=st.sampled_from(TYPES), seed=st.integers(0, 2 ** 32 - 1),
       shape=st.sampled_from(["regular", "regular", "thin", "near_collapse"]),
       inverted=st.sampled_from(["none", "order", "reflect"]), perspective=st.booleans())
def test_single_cell_matches_oracle(ctype, seed, shape, inverted, perspective):
    rng = np.random.default_rng(seed)
    pts = make_cell(rng, ctype, shape, inverted)
    mesh = fx.Mesh.single(ctype, pts)
    frame = camera_for(mesh.bounds, rng, perspective).frame(mesh.bounds, 16, 12, 12)
    node_values = rng.normal(size=len(pts))
    cell_value = float(rng.normal())
    r = render_every_path(frame, mesh, [node_values, [cell_value]], [True, False])
    assert total_overlaps(r) == 0
    assert r.stats1["elements_skipped_degenerate"] == 0

    X, _ = fx.sample_grid(frame)
    owner, expected = fx.locate(mesh, X, point_values=node_values)
    written, values = r.dense(frame)
    written, values = written.ravel(), values.reshape(len(X), 2)
    assert_coverage(owner, written, f"{fx.TYPE_NAMES[ctype]} {shape} {inverted}")
    inside = owner == 0
    assert_values_close(values[inside, 0], expected[inside], "node field")
    assert np.all(values[written, 1] == np.float32(cell_value))
    if shape == "regular":
        assert inside.sum() > 5  # the camera really looks at the cell


@settings(max_examples=25, **SETTINGS)
@given(kind=st.sampled_from(["tet", "hex", "wedge", "pyramid", "mixed"]),
       seed=st.integers(0, 2 ** 32 - 1), perspective=st.booleans(),
       inverted=st.sampled_from(["none", "reflect"]))
def test_small_mesh_matches_oracle(kind, seed, perspective, inverted):
    rng = np.random.default_rng(seed)
    mesh = fx.block_mesh(rng, kind, 2, jitter=0.1)
    if inverted == "reflect":  # every cell inverted
        mesh.points[:, 1] = -mesh.points[:, 1]
    frame = camera_for(mesh.bounds, rng, perspective).frame(mesh.bounds, 16, 12, 12)
    node_values = rng.normal(size=len(mesh.points))
    cells = np.arange(mesh.num_cells, dtype=np.float64)
    r = render_every_path(frame, mesh, [cells, node_values], [False, True])
    assert total_overlaps(r) == 0
    owner = check_mesh_against_oracle(frame, mesh, r, node_values)
    assert (owner >= 0).sum() > 50


# --------------------------------------------------------------------------------------
# 3. watertight meshes
# --------------------------------------------------------------------------------------
def demo_meshes():
    return {"tets": fx.demo_mesh(demo_tets(5), "tetra", TET),
            "hexes": fx.demo_mesh(demo_hexes(4), "hexahedron", HEX)}


DEMO = demo_meshes()
DEMO_CAMERAS = {
    "perspective": lambda b: Camera.fit(b, direction=(-1.0, -0.7, -0.4)).zoom(1.4),
    "parallel": lambda b: Camera.fit(b, direction=(0.3, -1.0, 0.5), parallel_projection=True),
    "inside": lambda b: Camera.inside(b, view_angle=60.0),
}


@pytest.mark.parametrize("camera", sorted(DEMO_CAMERAS))
@pytest.mark.parametrize("name", sorted(DEMO))
def test_demo_mesh_watertight(name, camera):
    mesh = DEMO[name]
    frame = DEMO_CAMERAS[camera](mesh.bounds).frame(mesh.bounds, 24, 20, 16)
    node_values = mesh.points @ (0.3, -0.2, 0.7) + np.sin(2 * mesh.points[:, 1])
    cells = np.arange(mesh.num_cells, dtype=np.float64)
    r = render_every_path(frame, mesh, [cells, node_values], [False, True])
    assert total_overlaps(r) == 0 and r.store.overlapping_writes == 0
    owner = check_mesh_against_oracle(frame, mesh, r, node_values)
    # The demo meshes fill [-1, 1]^3 exactly: an independent check of the union.
    X, _ = fx.sample_grid(frame)
    written = r.dense(frame)[0].ravel()
    assert not (np.all(np.abs(X) < 1 - 1e-9, axis=1) & ~written).any()
    assert not (np.any(np.abs(X) > 1 + 1e-9, axis=1) & written).any()
    assert (owner >= 0).sum() > 1000


def block_regular(kind):
    mesh = fx.block_mesh(np.random.default_rng(0), kind, 2, jitter=0.0, rotate=False)
    mesh.points *= 2.0  # nodes on multiples of 0.5 in [-1, 1]^3, all exact in binary
    return mesh


REGULAR = {"demo_tets": lambda: fx.demo_mesh(demo_tets(5, jitter=0.0), "tetra", TET),
           "demo_hexes": lambda: fx.demo_mesh(demo_hexes(5, jitter=0.0), "hexahedron", HEX),
           "wedges": lambda: block_regular("wedge"), "pyramids": lambda: block_regular("pyramid"),
           "mixed": lambda: block_regular("mixed")}
AXES = [tuple(s * np.eye(3)[i]) for i in range(3) for s in (1.0, -1.0)]
VIEWS = [(f, u) for f in AXES for u in AXES if np.dot(f, u) == 0]


@pytest.mark.parametrize("name", sorted(REGULAR))
def test_lattice_through_vertices_tie_rules(name):
    # Parallel views along each axis (24 orientations) of a regular mesh of [-1, 1]^3
    # whose every node, edge midpoint and face lies exactly on lattice points and slice
    # planes: screen X = 8 x + 10, slices at depths 9, 9.5, ..., 11 (the cube spans
    # depth 9..11). Top-left rule in a slice: X in [2, 18), Y in [2, 18); half-open in
    # depth: the front face (depth 9) belongs to the cube, the back face (11) does not.
    mesh = REGULAR[name]()
    field = _oracle.linear_field(mesh.points)
    expected = np.zeros((21, 21, 5), dtype=bool)
    expected[2:18, 2:18, 0:4] = True
    for forward, up in VIEWS:
        camera = Camera(-10.0 * np.array(forward), (0.0, 0.0, 0.0), view_up=up,
                        parallel_projection=True, parallel_scale=1.3125,
                        clipping_range=(8.75, 11.25))
        frame = camera.frame(mesh.bounds, 21, 21, 5)
        screen = frame.camera_to_screen(frame.world_to_camera(mesh.points))
        # the lattice hits every node (exactly in the core, whose scale factor is 8)
        np.testing.assert_allclose(screen, np.round(screen), rtol=0, atol=1e-12)
        r = render_every_path(frame, mesh, [field], [True])
        written, values = r.dense(frame)
        view = f"forward {forward} up {up}"
        assert total_overlaps(r) == 0, view
        missing, extra = np.argwhere(expected & ~written), np.argwhere(~expected & written)
        assert len(missing) == 0 and len(extra) == 0, (
            f"{view}: missing {missing[:4].tolist()}, extra {extra[:4].tolist()}")
        X = frame.sample_points(*np.nonzero(written))
        assert_values_close(values[written][:, 0], _oracle.linear_field(X), view)


def test_mixed_mesh_is_conforming():
    # Splitting every quad face by the lexicographic rule, each triangle of the mixed
    # block is shared by exactly two cells, except the 2 x 24 triangles of its surface.
    mesh = fx.block_mesh(np.random.default_rng(1), "mixed", 2)
    assert set(mesh.cell_types.tolist()) == {TET, HEX, WEDGE, PYRAMID}
    triangles = {}
    for i in range(mesh.num_cells):
        ids = mesh.cell_nodes(i)
        for f in _oracle.FACES[int(mesh.cell_types[i])]:
            face = tuple(ids[list(f)].tolist())
            for tri in ([face] if len(face) == 3 else _oracle.split_quad(face, mesh.points)):
                key = tuple(sorted(tri))
                triangles[key] = triangles.get(key, 0) + 1
    assert max(triangles.values()) == 2
    assert sum(n == 1 for n in triangles.values()) == 48


# --------------------------------------------------------------------------------------
# 4. linear fields
# --------------------------------------------------------------------------------------
@settings(max_examples=40, **SETTINGS)
@given(what=st.sampled_from([f"cell:{t}" for t in TYPES] + ["mesh:tet", "mesh:hex", "mesh:wedge",
                                                              "mesh:pyramid", "mesh:mixed"]),
       seed=st.integers(0, 2 ** 32 - 1), perspective=st.booleans(),
       inverted=st.sampled_from(["none", "order", "reflect"]))
def test_linear_field_reproduced_everywhere(what, seed, perspective, inverted):
    rng = np.random.default_rng(seed)
    kind, arg = what.split(":")
    if kind == "cell":
        ctype = int(arg)
        mesh = fx.Mesh.single(ctype, fx.random_cell(rng, ctype, jitter=0.12, inverted=inverted))
    else:
        mesh = fx.block_mesh(rng, arg, 2, jitter=0.1)
    a, b = float(rng.normal()), rng.normal(size=3) * 3
    field = _oracle.linear_field(mesh.points, a, b)
    frame = camera_for(mesh.bounds, rng, perspective).frame(mesh.bounds, 16, 12, 12)
    r = render_every_path(frame, mesh, [field], [True])
    assert len(r.where) > 10
    X = frame.sample_points(*r.where.T)  # every written sample, boundary ones included
    assert_values_close(r.values[:, 0], _oracle.linear_field(X, a, b), what)


# --------------------------------------------------------------------------------------
# 5. two channels
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("perspective", [True, False])
def test_two_channels_land_in_their_channels(perspective):
    rng = np.random.default_rng(5)
    mesh = fx.block_mesh(rng, "mixed", 2, jitter=0.1)
    frame = camera_for(mesh.bounds, rng, perspective).frame(mesh.bounds, 24, 20, 16)
    node_values = 10.0 + np.cos(3 * mesh.points[:, 2]) + mesh.points[:, 0]
    cell_values = -5.0 - np.arange(mesh.num_cells, dtype=np.float64)
    X, _ = fx.sample_grid(frame)
    owner, expected = fx.locate(mesh, X, point_values=node_values)
    inside = owner >= 0
    for fields, per_node, node_ch, cell_ch in [([node_values, cell_values], [True, False], 0, 1),
                                               ([cell_values, node_values], [False, True], 1, 0)]:
        r = render_every_path(frame, mesh, fields, per_node)
        assert r.values.shape == (len(r.where), 2) and r.store.channels == 2
        written, values = r.dense(frame)
        written, values = written.ravel(), values.reshape(len(X), 2)
        assert_coverage(owner, written)
        assert_values_close(values[inside, node_ch], expected[inside], "node channel")
        np.testing.assert_array_equal(values[inside, cell_ch], (-5.0 - owner[inside]).astype(np.float32))
        # each channel equals the one-channel render of its field, bit for bit
        for ch in (0, 1):
            single = fx.rasterize(frame, mesh, [fields[ch]], [per_node[ch]])
            np.testing.assert_array_equal(single.where, r.where)
            np.testing.assert_array_equal(single.values[:, 0].view(np.uint32),
                                          r.values[:, ch].view(np.uint32))


# --------------------------------------------------------------------------------------
# 6. degenerate and collapsed cells
# --------------------------------------------------------------------------------------
def degenerate_cells():
    rng = np.random.default_rng(6)
    tet = rng.uniform(-1, 1, (4, 3))
    tet[3] = tet[0] + 0.3 * (tet[1] - tet[0]) + 0.5 * (tet[2] - tet[0])  # coplanar
    hex_flat = np.array(fx.UNIT[HEX], float) * 2 - 1
    hex_flat[4:] = hex_flat[:4]  # top face on the bottom face
    hex_flat = hex_flat @ fx.random_rotation(rng).T
    wedge_flat = np.array(fx.UNIT[WEDGE], float) * (2, 2, 0) - (1, 1, 0)
    pyramid_flat = np.array(fx.UNIT[PYRAMID], float) * 2 - 1
    pyramid_flat[4] = (0.2, 0.1, -1.0)  # apex in the base plane
    point_tet = np.zeros((4, 3)) + 0.25
    return {"coplanar tet": (TET, tet), "flat hex": (HEX, hex_flat),
            "flat wedge": (WEDGE, wedge_flat), "flat pyramid": (PYRAMID, pyramid_flat),
            "tet collapsed to a point": (TET, point_tet)}


@pytest.mark.parametrize("nearest", [False, True])
@pytest.mark.parametrize("name", sorted(degenerate_cells()))
def test_degenerate_cells_are_skipped(name, nearest):
    ctype, pts = degenerate_cells()[name]
    mesh = fx.Mesh.single(ctype, pts)
    frame = Camera.fit((-1, 1, -1, 1, -1, 1), direction=(-1, -0.6, -0.3)).frame(
        (-1, 1, -1, 1, -1, 1), 24, 20, 16)
    for a in LARGE:
        r = fx.rasterize(frame, mesh, [np.arange(len(pts), dtype=float)], [True], large=a,
                         nearest=nearest)
        assert r.stats1["elements_skipped_degenerate"] == 1, (name, a)
        assert r.stats1["elements_sampled"] == r.stats1["elements_deferred"] == 0
        assert r.stats1["nearest_candidates"] == 0
        assert r.store.count_samples() == 0 and len(r.where) == 0


def test_degenerate_cell_among_valid_ones_changes_nothing():
    rng = np.random.default_rng(8)
    mesh = fx.block_mesh(rng, "hex", 2, jitter=0.1)
    frame = camera_for(mesh.bounds, rng, True).frame(mesh.bounds, 24, 20, 16)
    field = np.sin(mesh.points[:, 0] * 3)
    base = fx.rasterize(frame, mesh, [field], [True])
    ids = mesh.cell_nodes(3).tolist()
    flat = fx.Mesh.from_cells(mesh.points, [(int(t), mesh.cell_nodes(i).tolist())
                                            for i, t in enumerate(mesh.cell_types)]
                              + [(HEX, [ids[0], ids[1], ids[1], ids[0]] * 2),  # a segment
                                 (TET, [ids[0], ids[1], ids[1], ids[2]])])
    r = fx.rasterize(frame, flat, [field], [True])
    assert r.stats1["elements_skipped_degenerate"] == 2
    np.testing.assert_array_equal(r.where, base.where)
    np.testing.assert_array_equal(r.values.view(np.uint32), base.values.view(np.uint32))


def revolution_mesh(sectors=6, radii=(0.0, 0.5, 1.0), heights=(-0.5, 0.0, 0.5)):
    """A curvilinear (r, theta, z) grid on a body of revolution as hexahedra; the nodes on
    the axis are repeated for every theta, so each cell next to the axis has two pairs
    of coincident nodes (0 = 3 and 4 = 7) and is a wedge in disguise."""
    points, index = [], {}
    for k, z in enumerate(heights):
        for j in range(sectors):
            theta = 2 * np.pi * j / sectors
            for i, rad in enumerate(radii):
                index[(i, j, k)] = len(points)
                points.append((rad * np.cos(theta), rad * np.sin(theta), z))
    cells = []
    for k in range(len(heights) - 1):
        for j in range(sectors):
            for i in range(len(radii) - 1):
                cells.append((HEX, [index[(i + di, (j + dj) % sectors, k + dk)]
                                    for di, dj, dk in fx.HEX_CORNERS.tolist()]))
    return fx.Mesh.from_cells(np.array(points), cells)


@pytest.mark.parametrize("perspective", [True, False])
def test_hexes_collapsed_on_an_axis(perspective):
    mesh = revolution_mesh()
    rng = np.random.default_rng(9 + perspective)
    frame = camera_for(mesh.bounds, rng, perspective, zoom=1.2).frame(mesh.bounds, 24, 20, 16)
    node_values = _oracle.linear_field(mesh.points) + mesh.points[:, 0] * mesh.points[:, 1]
    cells = np.arange(mesh.num_cells, dtype=np.float64)
    r = render_every_path(frame, mesh, [cells, node_values], [False, True])
    assert r.stats1["elements_skipped_degenerate"] == 0
    assert total_overlaps(r) == 0
    owner = check_mesh_against_oracle(frame, mesh, r, node_values)
    assert np.isin(np.arange(0, mesh.num_cells, 2), owner).all()  # every axis cell got samples
    # The union is a hexagonal prism: an independent check.
    X, _ = fx.sample_grid(frame)
    normals = np.array([(np.cos(a), np.sin(a)) for a in 2 * np.pi * (np.arange(6) + 0.5) / 6])
    depth = X[:, :2] @ normals.T - np.cos(np.pi / 6)
    inside = (depth.max(axis=1) < -1e-9) & (np.abs(X[:, 2]) < 0.5 - 1e-9)
    outside = (depth.max(axis=1) > 1e-9) | (np.abs(X[:, 2]) > 0.5 + 1e-9)
    written = r.dense(frame)[0].ravel()
    assert not (inside & ~written).any() and not (outside & written).any()


def test_collapsed_hex_writes_what_the_equivalent_wedge_writes():
    # Hex nodes 0 = 3 and 4 = 7 on wedge nodes 0 and 3: the same solid, planar faces.
    rng = np.random.default_rng(12)
    as_hex = [0, 1, 2, 0, 3, 4, 5, 3]
    for perspective in (True, False):
        wedge = fx.Mesh.single(WEDGE, fx.random_cell(rng, WEDGE, jitter=0.0))
        collapsed = fx.Mesh.single(HEX, wedge.points[as_hex])
        frame = camera_for(wedge.bounds, rng, perspective).frame(wedge.bounds, 24, 20, 16)
        field = _oracle.linear_field(wedge.points)
        rw = render_every_path(frame, wedge, [field], [True])
        rh = render_every_path(frame, collapsed, [field[as_hex]], [True])
        assert len(rw.where) > 20 and rh.stats1["elements_skipped_degenerate"] == 0
        np.testing.assert_array_equal(rh.where, rw.where)
        assert_values_close(rh.values[:, 0], rw.values[:, 0], "collapsed hex vs wedge")


# --------------------------------------------------------------------------------------
# Cells that are not star-shaped about their node average (cones from another apex,
# or signed cones), and pinched cells
# --------------------------------------------------------------------------------------
WARPED = {
    # Valid pyramid (both base-triangle cones from the apex positive), base nodes 0 and
    # 2 lifted by 0.3: the node average (z = 0.22) lies below the base's ridge (z = 0.3).
    "pyramid": (PYRAMID, [(0, 0, 0.3), (1, 0, 0), (1, 1, 0.3), (0, 1, 0), (0.5, 0.5, 0.5)],
                Camera((0.5, -3, 0.25), (0.5, 0.5, 0.25), view_up=(0, 0, 1),
                       parallel_projection=True, parallel_scale=0.4)),
    # Valid wedge (positive Jacobian at every corner) whose quad face 1-4-5-2 is folded
    # inward along its diagonal 2-4 past the node average.
    "wedge": (WEDGE, [(0, 0, 0), (1, 0, 0), (-0.3, 0.7, 0), (0, 0, 1), (0.7, -0.3, 1), (0, 1, 1)],
              Camera((3, 3, 0.5), (0.3, 0.3, 0.5), view_up=(0, 0, 1),
                     parallel_projection=True, parallel_scale=0.8)),
}


@pytest.mark.parametrize("name", sorted(WARPED))
def test_cells_not_star_shaped_about_their_node_average(name):
    ctype, pts, camera = WARPED[name]
    pts = np.array(pts, dtype=np.float64)
    assert not fx.centroid_cones_consistent(ctype, pts)
    mesh = fx.Mesh.single(ctype, pts)
    frame = camera.frame(mesh.bounds, 24, 20, 24)
    X, _ = fx.sample_grid(frame)
    owner, _ = fx.locate(mesh, X)
    r = fx.rasterize(frame, mesh, [np.array([1.0])], [False])
    assert (owner == 0).sum() > 300
    assert_coverage(owner, r.dense(frame)[0].ravel(), name)
    assert total_overlaps(r) == 0


def test_hex_pinched_onto_a_warped_quad_writes_nothing():
    # Top face == bottom face, a non-planar quad (a pinch-out layer of a curvilinear
    # grid): zero volume, the oracle finds nothing inside, so nothing may be written.
    quad = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0.3), (0, 1, 0)], dtype=np.float64)
    mesh = fx.Mesh.single(HEX, np.vstack([quad, quad]))
    camera = Camera((0.5, -3, 0.1), (0.5, 0.5, 0.1), view_up=(0, 0, 1),
                    parallel_projection=True, parallel_scale=0.5)
    frame = camera.frame(mesh.bounds, 24, 20, 24)
    X, _ = fx.sample_grid(frame)
    assert not (fx.locate(mesh, X)[0] >= 0).any()
    for a in LARGE:
        r = fx.rasterize(frame, mesh, [np.array([1.0])], [False], large=a)
        assert len(r.where) == 0 and total_overlaps(r) == 0, a


# --------------------------------------------------------------------------------------
# 7. the nearest rule
# --------------------------------------------------------------------------------------
def tiny_tet(centre, size, rng):
    """A random tet of diameter ~ size whose node average is exactly `centre` (up to
    rounding)."""
    offsets = rng.normal(size=(4, 3))
    offsets -= offsets.mean(axis=0)
    offsets *= size / np.abs(offsets).max()
    return np.asarray(centre, dtype=np.float64) + offsets


def screen_of(frame, points):
    return frame.camera_to_screen(frame.world_to_camera(points))


@pytest.mark.parametrize("perspective", [True, False])
def test_nearest_rule_single_tiny_tet(perspective):
    rng = np.random.default_rng(20 + perspective)
    bounds = (-1, 1, -1, 1, -1, 1)
    frame = Camera.fit(bounds, direction=(-1, -0.5, -0.3), parallel_projection=not perspective).frame(
        bounds, 24, 20, 16)
    spacing = 2.0 / 40  # well below one sample spacing in every direction
    done = 0
    while done < 8:
        centre = rng.uniform(-0.7, 0.7, 3)
        s = screen_of(frame, centre)
        frac = s - np.floor(s)
        if (np.any(np.abs(frac - 0.5) < 0.1) or np.any(np.minimum(frac, 1 - frac) < 0.02)
                or np.any(s < 0) or np.any(s > (23, 19, 15))):
            continue
        pts = tiny_tet(centre, 1e-3 * spacing, rng)
        mesh = fx.Mesh.single(TET, pts)
        values = rng.uniform(1, 2, 4)
        off = fx.rasterize(frame, mesh, [values], [True], nearest=False)
        assert len(off.where) == 0 and off.stats1["nearest_candidates"] == 0
        on = fx.rasterize(frame, mesh, [values], [True], nearest=True)
        assert on.stats1["samples_written"] == 0 and on.stats1["nearest_candidates"] == 1
        assert on.nearest_filled == 1
        centroid_screen = screen_of(frame, pts.mean(axis=0))
        assert on.where.tolist() == [np.round(centroid_screen).astype(int).tolist()]
        np.testing.assert_allclose(on.values[0, 0], values.mean(), rtol=1e-6)
        done += 1


def test_nearest_rule_applies_to_deferred_elements():
    # A needle whose screen box holds 9 x 8 x 8 = 576 lattice points but which contains
    # none: with the nearest rule it fills the lattice point nearest its centroid
    # (8, 8, 8) whether it is sampled in stage 1 or deferred to stage 3.
    frame, to_world = fx.paper_frame()
    needle = [(1.8, 1.3, 1.3), (10.2, 9.6, 9.8), (10.3, 9.7, 9.6), (10.1, 9.8, 9.7)]
    mesh = fx.Mesh.single(TET, to_world(needle))
    X, _ = fx.sample_grid(frame)
    assert not (fx.locate(mesh, X)[0] >= 0).any()
    for a, deferred in [(10 ** 9, 0), (576, 0), (575, 1), (0, 1)]:
        r = fx.rasterize(frame, mesh, [np.array([1.0])], [False], large=a, nearest=True)
        assert r.stats1["elements_deferred"] == deferred, a
        assert r.where.tolist() == [[8, 8, 8]], a
        off = fx.rasterize(frame, mesh, [np.array([1.0])], [False], large=a, nearest=False)
        assert len(off.where) == 0


@pytest.mark.parametrize("name", sorted(DEMO))
def test_nearest_rule_store_independent_of_large_element_samples(name):
    # A coarse image: many elements hold no sample; the nearest rule fills samples
    # only where nothing contains them, identically for every split of the elements.
    mesh = DEMO[name]
    frame = Camera.fit(mesh.bounds, direction=(-1, -0.7, -0.4)).frame(mesh.bounds, 10, 8, 6)
    fields = [mesh.points @ (0.3, -0.2, 0.7), np.arange(mesh.num_cells, dtype=np.float64)]
    r = render_every_path(frame, mesh, fields, [True, False], nearest=True)
    plain = fx.rasterize(frame, mesh, fields, [True, False], nearest=False)
    assert r.nearest_filled == len(r.where) - len(plain.where)
    keep = np.isin(r.where.view("i4,i4,i4").ravel(), plain.where.view("i4,i4,i4").ravel())
    np.testing.assert_array_equal(r.where[keep], plain.where)
    np.testing.assert_array_equal(r.values[keep].view(np.uint32), plain.values.view(np.uint32))
    if name == "tets":
        assert r.nearest_filled > 0


def test_nearest_rule_never_overwrites_a_containing_element():
    frame, to_world = fx.paper_frame()
    big = to_world([(1.2, 1.3, 1.1), (14.1, 1.4, 1.6), (2.1, 14.2, 2.3), (3.3, 2.2, 13.8)])
    tiny = tiny_tet(to_world((4.1, 3.9, 3.2)), 0.01, np.random.default_rng(3))
    mesh = fx.Mesh.from_cells(np.vstack([big, tiny]), [(TET, [0, 1, 2, 3]), (TET, [4, 5, 6, 7])])
    alone = fx.rasterize(frame, fx.Mesh.single(TET, big), [[1.0]], [False])
    assert (alone.where == (4, 4, 3)).all(axis=1).any()  # the big tet owns the sample
    for order in ([0, 1], [1, 0]):
        m = fx.Mesh.from_cells(mesh.points, [[(TET, [0, 1, 2, 3]), (TET, [4, 5, 6, 7])][i] for i in order])
        r = fx.rasterize(frame, m, [np.array([1.0, 5.0])[order]], [False], nearest=True,
                         table=np.full(4, 1.0, np.float32), domain=(0.0, 10.0))
        assert r.stats1["nearest_candidates"] == 1 and r.nearest_filled == 0
        np.testing.assert_array_equal(r.where, alone.where)
        assert np.all(r.values == 1.0)


def competing_tets(channels, order, first_global_id, table, domain, opacity_channel=0):
    """Two tiny tets whose node averages are both nearest to lattice point (5, 7, 3);
    channels: per channel, the cell values of tet a and tet b; order: the element order
    in the mesh. Returns the values of the one sample written."""
    frame, to_world = fx.paper_frame()
    rng = np.random.default_rng(4)
    tets = [tiny_tet(to_world((5.2, 6.9, 3.1)), 0.01, rng),
            tiny_tet(to_world((4.8, 7.2, 2.8)), 0.01, rng)]
    mesh = fx.Mesh.from_cells(np.vstack([tets[i] for i in order]),
                              [(TET, [0, 1, 2, 3]), (TET, [4, 5, 6, 7])])
    fields = [np.asarray(c, dtype=np.float64)[order] for c in channels]
    r = fx.rasterize(frame, mesh, fields, [False] * len(fields), nearest=True,
                     table=np.asarray(table, np.float32), domain=domain,
                     first_global_id=first_global_id, opacity_channel=opacity_channel)
    assert r.stats1["nearest_candidates"] == 2 and r.nearest_filled == 1
    assert r.where.tolist() == [[5, 7, 3]]
    return r.values[0]


RAMP = np.linspace(0.0, 1.0, 11)  # opacity = value / 10 on [0, 10]


@pytest.mark.parametrize("first_global_id", [0, 1000])
@pytest.mark.parametrize("order", [[0, 1], [1, 0]])
def test_nearest_rule_highest_opacity_wins(order, first_global_id):
    got = competing_tets([[2.0, 8.0]], order, first_global_id, RAMP, (0.0, 10.0))
    assert got.tolist() == [8.0]
    got = competing_tets([[8.5, 3.0]], order, first_global_id, RAMP, (0.0, 10.0))
    assert got.tolist() == [8.5]
    # a decreasing table turns the choice around
    got = competing_tets([[2.0, 8.0]], order, first_global_id, RAMP[::-1].copy(), (0.0, 10.0))
    assert got.tolist() == [2.0]


@pytest.mark.parametrize("first_global_id", [0, 7, 1000])
def test_nearest_rule_equal_opacity_lowest_element_id_wins(first_global_id):
    flat = np.full(5, 0.5)
    assert competing_tets([[3.0, 7.0]], [0, 1], first_global_id, flat, (0.0, 10.0)).tolist() == [3.0]
    assert competing_tets([[3.0, 7.0]], [1, 0], first_global_id, flat, (0.0, 10.0)).tolist() == [7.0]
    # values clamped to the same end of the table also tie
    assert competing_tets([[12.0, 15.0]], [1, 0], first_global_id, RAMP, (0.0, 10.0)).tolist() == [15.0]


@pytest.mark.parametrize("opacity_channel", [0, 1])
def test_nearest_rule_uses_the_opacity_channel(opacity_channel):
    colour = [1.0, 9.0]    # channel 0: b would win
    opacity = [9.0, 1.0]   # channel 1: a would win
    got = competing_tets([colour, opacity], [0, 1], 0, RAMP, (0.0, 10.0),
                         opacity_channel=opacity_channel)
    assert got.tolist() == ([1.0, 9.0] if opacity_channel == 1 else [9.0, 1.0])


# --------------------------------------------------------------------------------------
# 8. threads, tiles
# --------------------------------------------------------------------------------------
@pytest.fixture
def restore_threads():
    before = _core.get_max_threads()
    yield
    _core.set_num_threads(before)


@pytest.mark.parametrize("name", sorted(DEMO))
def test_thread_count_does_not_change_the_store(name, restore_threads):
    mesh = DEMO[name]
    frame = Camera.fit(mesh.bounds, direction=(-1, -0.7, -0.4)).zoom(1.6).frame(mesh.bounds, 40, 36, 24)
    fields = [mesh.points @ (0.3, -0.2, 0.7) + np.sin(2 * mesh.points[:, 1]),
              np.arange(mesh.num_cells, dtype=np.float64)]
    renders = []
    for threads in (1, 2, 1, 2):
        _core.set_num_threads(threads)
        assert _core.get_max_threads() == threads
        for a in (0, 100):
            renders.append(fx.rasterize(frame, mesh, fields, [True, False], large=a, nearest=True))
    for r in renders[1:]:
        np.testing.assert_array_equal(r.where, renders[0].where)
        np.testing.assert_array_equal(r.values.view(np.uint32), renders[0].values.view(np.uint32))
    assert renders[0].store.num_tiles == 9 and len(renders[0].where) > 3000


def test_stage3_samples_only_the_tiles_it_is_given():
    mesh = DEMO["tets"]
    frame = Camera.fit(mesh.bounds, direction=(-1, -0.7, -0.4)).zoom(1.6).frame(mesh.bounds, 40, 36, 24)
    field = [mesh.points @ (0.3, -0.2, 0.7)]
    full = fx.rasterize(frame, mesh, field, [True], large=0)
    assert full.stats1["samples_written"] == 0 and full.stats1["elements_deferred"] > 300
    tiles = np.arange(full.store.num_tiles, dtype=np.int32)
    parts = [tiles[::2], tiles[1::2]]
    tile_of = (full.where[:, 1] // _core.TILE_SIZE) * full.store.tiles_x + full.where[:, 0] // _core.TILE_SIZE
    pieces = []
    for own in parts:
        r = fx.rasterize(frame, mesh, field, [True], large=0, tiles=own.copy())
        assert r.stats1["samples_written"] == 0
        keep = np.isin(tile_of, own)
        np.testing.assert_array_equal(r.where, full.where[keep])
        np.testing.assert_array_equal(r.values.view(np.uint32), full.values[keep].view(np.uint32))
        pieces.append(r.stats3["samples_written"])
    assert sum(pieces) == full.stats3["samples_written"] == len(full.where)
    assert min(pieces) > 0


# --------------------------------------------------------------------------------------
# 9. culling
# --------------------------------------------------------------------------------------
def test_elements_outside_the_frustum_are_culled():
    frame, to_world = fx.paper_frame()
    rng = np.random.default_rng(30)
    centres = {"inside": (5.3, 6.2, 7.4), "right": (30.0, 6.0, 7.0), "left": (-9.0, 6.0, 7.0),
               "above": (5.0, -8.0, 7.0), "below": (5.0, 25.0, 7.0), "in front": (5.0, 6.0, -7.0),
               "behind": (5.0, 6.0, 30.0), "straddles the edge": (15.4, 6.0, 7.0)}
    cells, points = [], []
    for k, c in enumerate(centres.values()):
        corner = np.array([(-2, -2, -2), (3, -2, -2), (-2, 3, -2), (-2, -2, 3)], float)
        points.append(to_world(np.asarray(c) + corner + rng.uniform(-0.3, 0.3, (4, 3))))
        cells.append((TET, list(range(4 * k, 4 * k + 4))))
    mesh = fx.Mesh.from_cells(np.vstack(points), cells)
    values = np.arange(mesh.num_cells, dtype=np.float64)
    for a in LARGE:
        r = fx.rasterize(frame, mesh, [values], [False], large=a)
        assert r.stats1["elements_culled"] == 6, a
        assert r.stats1["elements_sampled"] + r.stats1["elements_deferred"] == 2
        assert set(np.unique(r.values).tolist()) == {0.0, 7.0}
    # each sample lies where the oracle says
    X, _ = fx.sample_grid(frame)
    owner, _ = fx.locate(mesh, X)
    assert_coverage(owner, r.dense(frame)[0].ravel())


def test_perspective_culls_elements_behind_the_eye():
    camera = Camera((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), view_up=(0, 0, 1))
    rng = np.random.default_rng(31)
    front = np.array([3.0, 0.0, 0.0]) + rng.uniform(-0.3, 0.3, (4, 3))
    behind = np.array([-3.0, 0.0, 0.0]) + rng.uniform(-0.3, 0.3, (4, 3))
    mesh = fx.Mesh.from_cells(np.vstack([front, behind]), [(TET, [0, 1, 2, 3]), (TET, [4, 5, 6, 7])])
    frame = camera.frame(fx.Mesh.single(TET, front).bounds, 24, 20, 16)
    r = fx.rasterize(frame, mesh, [np.array([1.0, 2.0])], [False])
    assert r.stats1["elements_culled"] == 1
    assert r.stats1["elements_sampled"] + r.stats1["elements_deferred"] == 1
    assert len(r.where) > 0 and np.all(r.values == 1.0)


def test_bad_mesh_arrays_are_rejected():
    frame, to_world = fx.paper_frame()
    mesh = fx.Mesh.single(TET, to_world(PAPER_TET))
    camera_points = np.ascontiguousarray(frame.world_to_camera(mesh.points))
    store = _core.SampleStore(16, 16, 16, 1)
    tiles = np.arange(store.num_tiles, dtype=np.int32)

    def arrays(fields, per_node):
        return _core.MeshArrays(camera_points, mesh.points, mesh.connectivity, mesh.offsets,
                                mesh.cell_types, fields, per_node)

    def stage1(mesh_arrays):
        return _core.rasterize_stage1(store, mesh_arrays, frame.core, 100, False,
                                      fx.DEFAULT_TABLE, (0.0, 1.0), 0, 0)

    with pytest.raises(ValueError, match="field 0 has 3 values, expected 4"):
        stage1(arrays([np.ones(3)], [True]))
    with pytest.raises(ValueError, match="need 1 or 2 fields"):
        stage1(arrays([np.ones(1)] * 3, [False] * 3))
    with pytest.raises(ValueError, match="element index.* out of range"):
        _core.rasterize_stage3(store, arrays([np.ones(1)], [False]), frame.core,
                               np.array([1], np.int64), tiles)
    assert store.count_samples() == 0
