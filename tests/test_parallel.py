"""The hybrid scheme over several ranks (SimulatedComm): the image must not depend on
the number of ranks, and the partition must balance the work."""

import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_hexes, demo_tets
from hybridvr.errors import InvalidMeshError, InvalidParameterError
from hybridvr.parallel import SerialComm, SimulatedComm, partition


def tet_mesh(n=9):
    d = demo_tets(n=n)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"],
                                     cell_data=d["cell_data"])


def hex_mesh(n=7):
    d = demo_hexes(n=n)
    return hybridvr.UnstructuredMesh(d["points"], {"hexahedron": d["hexahedron"]}, point_data=d["point_data"])


KW = dict(width=48, height=40, samples=48)


@pytest.mark.parametrize("ranks", [2, 3, 5])
@pytest.mark.parametrize("camera", ["outside", "inside"])
def test_image_does_not_depend_on_the_rank_count(ranks, camera):
    mesh = tet_mesh()
    cam = (hybridvr.Camera.fit if camera == "outside" else hybridvr.Camera.inside)(mesh.bounds)
    serial = hybridvr.render(mesh, "density", camera=cam, **KW)
    result = hybridvr.render(mesh, "density", camera=cam, comm=SimulatedComm(ranks), **KW)
    assert result.rgba.tobytes() == serial.rgba.tobytes()
    stats = result.stats
    assert len(stats["ranks"]) == ranks
    assert stats["samples_sent"] == stats["samples_received"] > 0
    assert stats["elements_sent"] == stats["elements_received"]
    # Every sample is written once, by stage 1 on its origin or stage 3 on its owner.
    assert stats["samples_stage1"] + stats["samples_stage3"] == \
        serial.stats["samples_stage1"] + serial.stats["samples_stage3"]


@pytest.mark.parametrize("small_elements", ["drop", "nearest"])
@pytest.mark.parametrize("large", [0, 100, 10**9])
def test_two_channels_rules_and_deferral(small_elements, large):
    mesh = hex_mesh()
    mesh.cell_data["id"] = np.arange(mesh.num_cells, dtype=np.float64)
    kw = dict(KW, small_elements=small_elements, large_element_samples=large, opacity_field="id")
    serial = hybridvr.render(mesh, "density", **kw)
    result = hybridvr.render(mesh, "density", comm=SimulatedComm(4), **kw)
    assert result.rgba.tobytes() == serial.rgba.tobytes()


def test_nearest_rule_across_ranks():
    # Many sub-sample cells: candidates cross ranks to the owners of their pixels.
    d = demo_tets(n=14)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    kw = dict(width=12, height=10, samples=9, small_elements="nearest")
    serial = hybridvr.render(mesh, **kw)
    assert serial.stats["samples_nearest"] > 0
    for ranks in (2, 3):
        assert hybridvr.render(mesh, comm=SimulatedComm(ranks), **kw).rgba.tobytes() == serial.rgba.tobytes()


def test_pieces_given_as_a_list_and_thread_counts():
    mesh = tet_mesh(7)
    pieces = mesh.split(3)
    serial = hybridvr.render(mesh, **KW)
    assert hybridvr.render(pieces, comm=SimulatedComm(3), threads=1, **KW).rgba.tobytes() == serial.rgba.tobytes()
    with pytest.raises(InvalidParameterError, match="a list of 3 pieces for 2 ranks"):
        hybridvr.render(pieces, comm=SimulatedComm(2), **KW)
    assert hybridvr.render(mesh, comm=SerialComm(), **KW).rgba.tobytes() == serial.rgba.tobytes()
    with pytest.raises(InvalidParameterError, match="comm: int"):
        hybridvr.render(mesh, comm=3, **KW)


def test_split_keeps_cells_nodes_and_fields():
    mesh = tet_mesh(6)
    pieces = mesh.split(4)
    assert sum(p.num_cells for p in pieces) == mesh.num_cells
    assert max(p.num_cells for p in pieces) - min(p.num_cells for p in pieces) <= 1
    cells = np.concatenate([p.points[p.connectivity.reshape(-1, 4)] for p in pieces])
    np.testing.assert_array_equal(cells, mesh.points[mesh.connectivity.reshape(-1, 4)])
    values = np.concatenate([p.point_data["density"][p.connectivity] for p in pieces])
    np.testing.assert_array_equal(values, mesh.point_data["density"][mesh.connectivity])
    np.testing.assert_array_equal(np.concatenate([p.cell_data["region"] for p in pieces]), mesh.cell_data["region"])
    assert all(p.num_points == len(np.unique(p.connectivity)) for p in pieces)
    with pytest.raises(InvalidMeshError, match="split: n = 0"):
        mesh.split(0)


@pytest.mark.parametrize("parts", [2, 3, 4, 7, 16, 64, 400])
def test_partition_balances_work(parts):
    rng = np.random.default_rng(parts)
    weights = rng.random((64, 64)) * np.outer(np.hanning(64) + 0.1, np.hanning(64) + 0.1)
    owner = partition.partition_tiles(weights, parts)
    work = np.bincount(owner.ravel(), weights=weights.ravel(), minlength=parts)
    assert owner.shape == weights.shape and set(np.unique(owner)) == set(range(parts))
    # 400 parts: about 10 tiles each, the heaviest tile 0.67 of a part (measured 1.02).
    assert work.max() / work.mean() < (1.05 if parts == 400 else 1.03)


def test_partition_pieces():
    # The Hilbert order visits every tile once, each step to a neighbour (on a square of
    # side 2^k; elsewhere mostly).
    order = partition.hilbert_order(5, 7)
    assert sorted(order) == list(range(35))
    y, x = np.divmod(order, 7)
    assert np.all(np.abs(np.diff(y)) + np.abs(np.diff(x)) >= 1)
    assert np.mean(np.abs(np.diff(y)) + np.abs(np.diff(x)) == 1) > 0.8
    square = partition.hilbert_order(8, 8)
    ys, xs = np.divmod(square, 8)
    assert np.all(np.abs(np.diff(ys)) + np.abs(np.diff(xs)) == 1)
    # Balanced cuts: every chain ends at the prefix nearest its share of what is left.
    assert partition.balanced_cuts(np.ones(10), 3).tolist() == [0, 3, 6, 10]
    assert partition.balanced_cuts(np.ones(2), 4).tolist() == [0, 1, 2, 2, 2]
    # Trades: the heavy part gives a tile or swaps with its neighbour on the curve.
    weights = np.array([4.0, 4, 1, 1, 1, 1])
    part = partition.trade_tiles(weights, np.array([0, 0, 0, 1, 1, 1]), 2, tolerance=1.0)
    load = np.bincount(part, weights=weights)
    assert load.max() == 6.0


def test_probes_predict_stage3_work():
    # The partition's predicted work per rank (probe rays' slice counts) matches the
    # post-exchange work, without early termination and with it (opaque rays stop).
    mesh = tet_mesh(12)
    kw = dict(width=192, height=160, samples=256, large_element_samples=0)  # all in stage 3
    for camera in (hybridvr.Camera.fit(mesh.bounds), hybridvr.Camera.inside(mesh.bounds)):
        serial = hybridvr.render(mesh, camera=camera, early_termination=1.0, **kw)
        result = hybridvr.render(mesh, camera=camera, early_termination=1.0, comm=SimulatedComm(6), **kw)
        predicted = np.array([r["predicted_work"] for r in result.stats["ranks"]])
        actual = np.array([r["samples_kept"] + r["samples_received"] + r["samples_stage3"]
                           for r in result.stats["ranks"]])
        assert actual.sum() == serial.stats["samples_stage1"] + serial.stats["samples_stage3"]
        np.testing.assert_allclose(predicted, actual, rtol=0.05)
        # An opaque transfer function: rays stop early, and the probes' small render
        # predicts where.
        tf = hybridvr.TransferFunction(opacity=[(0.0, 0.5), (1.0, 0.5)], unit_distance=0.01)
        opaque = hybridvr.render(mesh, camera=camera, transfer_function=tf, comm=SimulatedComm(6), **kw)
        assert opaque.stats["samples_stage3"] < 0.8 * serial.stats["samples_stage3"]
        predicted = np.array([r["predicted_work"] for r in opaque.stats["ranks"]])
        actual = np.array([r["samples_kept"] + r["samples_received"] + r["samples_stage3"]
                           for r in opaque.stats["ranks"]])
        np.testing.assert_allclose(predicted, actual, rtol=0.15)


def test_relabel_keeps_parts_where_their_samples_are():
    reports = [[(2, 50.0), (0, 10.0)], [(0, 40.0)], [(1, 30.0), (2, 20.0)]]
    assert partition.relabel_parts(reports, 3).tolist() == [1, 2, 0]
    # A rank nobody claims for gets a part that nobody claimed.
    assert sorted(partition.relabel_parts([[(0, 5.0)], [(0, 4.0)], []], 3).tolist()) == [0, 1, 2]


def test_simulated_balance_on_a_demo_render():
    mesh = tet_mesh(10)
    result = hybridvr.render(mesh, width=96, height=96, samples=64, comm=SimulatedComm(4))
    assert result.stats["imbalance"]["post_exchange"] < 1.1


@pytest.fixture(scope="module")
def mesh_200k():
    d = demo_tets(target_tets=200_000)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


@pytest.mark.parametrize("camera", ["outside", "inside"])
def test_64_ranks_balance_and_stage1_bound(mesh_200k, camera):
    # The balance test at CI size: 196,608 tets, 512 x 512 x 400, 64 ranks
    # (1024 tiles, 16 a rank). Work counters, not seconds.
    mesh, a, ranks = mesh_200k, 100, 64
    cam = (hybridvr.Camera.fit if camera == "outside" else hybridvr.Camera.inside)(mesh.bounds)
    kw = dict(camera=cam, width=512, height=512, samples=400, large_element_samples=a)
    result = hybridvr.render(mesh, comm=SimulatedComm(ranks), **kw)
    stats = result.stats
    assert stats["imbalance"]["post_exchange"] <= 1.15
    for piece, rank in zip(mesh.split(ranks), stats["ranks"]):
        assert rank["samples_stage1"] + rank["elements_sampled"] <= (a + 1) * piece.num_cells
    assert stats["elements_deferred"] > 0 and stats["samples_stage3"] > 0 and stats["elements_sent"] > 0
    assert result.rgba.tobytes() == hybridvr.render(mesh, **kw).rgba.tobytes()


@pytest.mark.parametrize("camera", ["outside", "inside"])
def test_stage1_work_is_bounded_by_the_papers_bound(camera):
    # A small element's box holds at most a lattice points, so stage 1 on a rank does at
    # most (a + 1) x its element count (PAPER "Stage 1").
    mesh, a = tet_mesh(12), 40
    cam = (hybridvr.Camera.fit if camera == "outside" else hybridvr.Camera.inside)(mesh.bounds)
    result = hybridvr.render(mesh, camera=cam, width=64, height=64, samples=64, large_element_samples=a,
                             comm=SimulatedComm(8))
    for piece, rank in zip(mesh.split(8), result.stats["ranks"]):
        assert rank["samples_stage1"] + rank["elements_sampled"] <= (a + 1) * piece.num_cells
    assert result.stats["elements_deferred"] > 0 and result.stats["samples_stage3"] > 0
    if camera == "inside":
        assert result.stats["elements_sent"] > 0


def test_mpi_message_cutting_round_trips():
    from hybridvr.parallel.mpi import _cut, _join

    rng = np.random.default_rng(0)
    message = {"runs": rng.integers(0, 99, (1000, 3)), "values": rng.random(5000).astype(np.float32),
               "empty": np.zeros((0, 3)), "one": np.arange(1)}
    pieces = _cut(message, 2048)
    assert len(pieces) > 5
    assert all(sum(np.asarray(v).nbytes for v in p.values()) <= 2048 + 24 for p in pieces)
    joined = _join(pieces)
    assert set(joined) == set(message)
    for key, value in message.items():
        np.testing.assert_array_equal(joined[key], value)
    assert _cut(None, 2048) == [] and _join([]) is None
