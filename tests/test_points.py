"""Tests of hybridvr.points: PointCloud validation, fields, split, nearest_distances and
the default-radius estimate, each against a brute-force numpy reference."""

import numpy as np
import pytest

from hybridvr.demo import demo_points
from hybridvr.errors import FieldError, InvalidMeshError, InvalidParameterError
from hybridvr.mesh import SelectedField
from hybridvr.points import PointCloud, nearest_distances

POS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])


def brute_nearest(positions, probes, exclude):
    """O(N M) reference: distance to the nearest point whose index is not exclude[m]."""
    d = np.linalg.norm(probes[:, None, :] - positions[None, :, :], axis=2)
    rows = np.flatnonzero(exclude >= 0)
    d[rows, exclude[rows]] = np.inf
    return d.min(axis=1)


def random_points(rng, n, duplicates=0):
    pts = rng.uniform(-1.0, 1.0, size=(n, 3))
    if duplicates:
        src = rng.choice(n, duplicates, replace=False)
        dst = rng.choice(np.setdiff1d(np.arange(n), src), duplicates, replace=False)
        pts[dst] = pts[src]
    return pts


# --- construction ----------------------------------------------------------------------------


@pytest.mark.parametrize("positions, shape", [
    (np.zeros((4, 2)), r"\(4, 2\)"), (np.zeros(12), r"\(12,\)"), (np.zeros((2, 2, 3)), r"\(2, 2, 3\)")])
def test_positions_wrong_shape(positions, shape):
    with pytest.raises(InvalidMeshError, match=rf"^positions: shape {shape}, expected \(N, 3\)$") as info:
        PointCloud(positions)
    assert info.value.array == "positions"


def test_positions_empty_or_not_finite():
    with pytest.raises(InvalidMeshError, match=r"^positions: no points$"):
        PointCloud(np.zeros((0, 3)))
    pts = POS.copy()
    pts[2, 1] = np.nan
    pts[3, 0] = np.inf
    with pytest.raises(InvalidMeshError, match=r"^positions\[2, 1\] = nan, expected a finite coordinate$") as info:
        PointCloud(pts)
    assert (info.value.index, info.value.array) == ((2, 1), "positions")
    with pytest.raises(InvalidMeshError, match=r"^positions: dtype <U1 is not numeric$"):
        PointCloud([["a", "b", "c"]])


def test_point_data_validation():
    with pytest.raises(InvalidMeshError, match=r"^point_data\['f'\]: shape \(3,\), expected \(4,\) or \(4, k\): "
                                                r"one value per point$"):
        PointCloud(POS, {"f": [1.0, 2.0, 3.0]})
    with pytest.raises(InvalidMeshError, match=r"^point_data: expected a dict"):
        PointCloud(POS, [np.zeros(4)])
    cloud = PointCloud(POS, {"i": np.arange(4), "f32": np.ones(4, np.float32), "v": np.ones((4, 3))})
    assert cloud.point_data["i"].dtype == np.float64 and cloud.point_data["f32"].dtype == np.float32
    assert cloud.point_data["v"].shape == (4, 3)


@pytest.mark.parametrize("radius, match, index", [
    (0.0, r"^radius = 0\.0, expected a positive finite number$", None),
    (-1, r"^radius = -1\.0, expected a positive finite number$", None),
    (np.nan, r"^radius = nan, expected", None),
    (np.array([1.0, 2.0, -0.5, 1.0]), r"^radius\[2\] = -0\.5, expected a positive finite radius$", 2),
    (np.array([1.0, np.inf, 0.0, 1.0]), r"^radius\[1\] = inf, expected a positive finite radius$", 1),
    (np.ones(3), r"^radius: shape \(3,\), expected a scalar or \(4,\): one radius per point$", None),
    (np.ones((4, 1)), r"^radius: shape \(4, 1\)", None),
    (True, r"^radius: dtype bool", None),
])
def test_radius_validation(radius, match, index):
    with pytest.raises(InvalidMeshError, match=match) as info:
        PointCloud(POS, radius=radius)
    assert info.value.array == "radius" and info.value.index == index
    with pytest.raises(InvalidMeshError, match=r"^radius: dtype <U3 is not numeric$"):
        PointCloud(POS, radius="big")


@pytest.mark.parametrize("factor", [0.0, -2.0, np.inf, np.nan, "2", None, True])
def test_radius_factor_validation(factor):
    with pytest.raises(InvalidParameterError, match=r"^radius_factor = .*, expected a positive finite number$"):
        PointCloud(POS, radius_factor=factor)


def test_properties():
    radius = np.array([1, 2, 3, 4], np.int32)
    cloud = PointCloud(POS.astype(np.float32), {"m": np.arange(4.0)}, radius, radius_factor=1.5)
    assert cloud.num_points == cloud.num_cells == 4
    assert cloud.bounds == (0.0, 1.0, 0.0, 2.0, 0.0, 3.0)
    assert all(type(b) is float for b in cloud.bounds)
    assert cloud.positions.dtype == np.float64 and cloud.positions.flags.c_contiguous
    assert cloud.radius.dtype == np.float64 and cloud.radius.tolist() == [1.0, 2.0, 3.0, 4.0]
    assert cloud.radius_factor == 1.5
    assert PointCloud(POS).radius is None
    scalar = PointCloud(POS, radius=np.float32(0.25)).radius
    assert type(scalar) is float and scalar == 0.25
    assert repr(cloud) == "PointCloud(4 points, radius=per point, radius_factor=1.5, fields=['m'])"
    assert repr(PointCloud(POS)) == "PointCloud(4 points, radius=estimated, radius_factor=2, fields=[])"


def test_field():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(4, 3))
    cloud = PointCloud(POS, {"s": np.arange(4.0), "v": v})
    field = cloud.field()
    assert isinstance(field, SelectedField) and field.name == "s" and field.per_node
    np.testing.assert_array_equal(cloud.field("v:y").values, v[:, 1])
    np.testing.assert_allclose(cloud.field("v").values, np.linalg.norm(v, axis=1), rtol=1e-15)
    with pytest.raises(FieldError, match=r"^the data has no point or cell field to render$"):
        PointCloud(POS).field()
    with pytest.raises(FieldError, match=r"^field 'w' not found; the data has 's', 'v'$"):
        cloud.field("w")


# --- split -----------------------------------------------------------------------------------


@pytest.mark.parametrize("radius", ["array", "scalar", None])
@pytest.mark.parametrize("n", [1, 2, 3, 7, 10])
def test_split_concatenates_to_the_original(radius, n):
    rng = np.random.default_rng(n)
    pts = rng.normal(size=(10, 3))
    r = {"array": rng.uniform(0.1, 1.0, 10), "scalar": 0.3, None: None}[radius]
    cloud = PointCloud(pts, {"s": rng.normal(size=10), "v": rng.normal(size=(10, 3))}, r, radius_factor=2.5)
    pieces = cloud.split(n)
    assert len(pieces) == n and all(isinstance(p, PointCloud) for p in pieces)
    assert [p.num_points for p in pieces] == np.diff(np.linspace(0, 10, n + 1).astype(int)).tolist()
    np.testing.assert_array_equal(np.concatenate([p.positions for p in pieces]), cloud.positions)
    for name in ("s", "v"):
        np.testing.assert_array_equal(np.concatenate([p.point_data[name] for p in pieces]), cloud.point_data[name])
    assert all(p.radius_factor == 2.5 for p in pieces)
    if radius == "array":
        np.testing.assert_array_equal(np.concatenate([p.radius for p in pieces]), cloud.radius)
    else:
        assert all(p.radius == r for p in pieces)


@pytest.mark.parametrize("n, shown", [(0, "0"), (5, "5"), (-1, "-1"), (2.0, "2.0"), (True, "True"), ("2", "'2'")])
def test_split_bad_n(n, shown):
    with pytest.raises(InvalidMeshError, match=rf"^split: n = {shown}, expected an integer with 1 <= n <= 4 "
                                                r"\(the number of points\)$"):
        PointCloud(POS).split(n)


# --- nearest_distances -----------------------------------------------------------------------


@pytest.mark.parametrize("seed, n, duplicates", [(0, 200, 0), (1, 300, 40), (2, 50, 20), (3, 2, 1)])
def test_nearest_distances_match_brute_force(seed, n, duplicates):
    rng = np.random.default_rng(seed)
    pts = random_points(rng, n, duplicates)
    every = np.arange(n)
    got = nearest_distances(pts, pts, exclude=every)
    np.testing.assert_allclose(got, brute_nearest(pts, pts, every), rtol=1e-14, atol=0)
    if duplicates:
        assert (got == 0).sum() >= duplicates  # a duplicate is another point: distance 0
    # A subset of probes, in any order.
    some = rng.permutation(n)[: max(1, n // 3)]
    np.testing.assert_allclose(nearest_distances(pts, pts[some], exclude=some), brute_nearest(pts, pts[some], some),
                               rtol=1e-14, atol=0)
    # Probes that are not points (exclude = -1, the default).
    outside = rng.uniform(-1.2, 1.2, size=(25, 3))
    want = brute_nearest(pts, outside, np.full(25, -1))
    np.testing.assert_allclose(nearest_distances(pts, outside), want, rtol=1e-14, atol=0)
    np.testing.assert_allclose(nearest_distances(pts, outside, exclude=np.full(25, -1)), want, rtol=1e-14)
    # Without exclude a probe that is a point finds itself.
    assert (nearest_distances(pts, pts[some]) == 0).all()


def test_nearest_distances_triplicates_and_lone_points():
    pts = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 0], [5, 0, 0]])
    assert nearest_distances(pts, pts, exclude=np.arange(4)).tolist() == [0.0, 0.0, 0.0, 5.0]
    assert nearest_distances(pts[:1], pts[:1], exclude=[0]).tolist() == [np.inf]
    assert nearest_distances(pts[:1], pts[:1]).tolist() == [0.0]
    assert nearest_distances(np.zeros((0, 3)), pts[:2]).tolist() == [np.inf, np.inf]
    assert nearest_distances(pts, np.zeros((0, 3))).shape == (0,)
    # "Itself" is by index: excluding another index than the probe's own leaves distance 0.
    assert nearest_distances(pts, pts[3:], exclude=[0]).tolist() == [0.0]


def test_nearest_distances_bad_input():
    with pytest.raises(InvalidParameterError, match=r"^exclude: shape \(3,\) dtype int64, expected \(4,\) integers"):
        nearest_distances(POS, POS, exclude=np.arange(3))
    with pytest.raises(InvalidParameterError, match=r"^exclude: shape \(4,\) dtype float64, expected \(4,\) integers"):
        nearest_distances(POS, POS, exclude=np.zeros(4))
    with pytest.raises(InvalidParameterError, match=r"^exclude\[2\] = 4, expected -1 or an index in \[0, 4\) "):
        nearest_distances(POS, POS, exclude=[0, 1, 4, 3])
    with pytest.raises(InvalidParameterError, match=r"^exclude\[0\] = -2, expected -1"):
        nearest_distances(POS, POS, exclude=[-2, 1, 2, 3])
    with pytest.raises(InvalidMeshError, match=r"^probes\[1, 2\] = nan, expected a finite coordinate$"):
        nearest_distances(POS, [[0, 0, 0], [0, 0, np.nan]])
    with pytest.raises(InvalidMeshError, match=r"^probes: shape \(3,\), expected \(N, 3\)$"):
        nearest_distances(POS, [0.0, 0.0, 0.0])
    with pytest.raises(InvalidMeshError, match=r"^positions: shape \(4, 2\)"):
        nearest_distances(POS[:, :2], POS)


# --- estimate_radius -------------------------------------------------------------------------


def test_estimate_radius_all_probes_matches_brute_force():
    rng = np.random.default_rng(21)
    pts = random_points(rng, 400, duplicates=10)
    cloud = PointCloud(pts, radius_factor=1.75)
    every = np.arange(400)
    want = 1.75 * brute_nearest(pts, pts, every).mean()
    for probes in (400, 10000):  # probes >= N: every point, so no randomness at all
        assert cloud.estimate_radius(probes=probes, seed=5) == pytest.approx(want, rel=1e-12)


def test_estimate_radius_subset_is_seeded_and_close():
    pts = random_points(np.random.default_rng(4), 3000)
    cloud = PointCloud(pts)
    full = cloud.estimate_radius(probes=3000)
    a, b = cloud.estimate_radius(probes=1000, seed=7), cloud.estimate_radius(probes=1000, seed=7)
    assert a == b
    assert cloud.estimate_radius(probes=1000, seed=8) != a
    assert a == pytest.approx(full, rel=0.05)
    # The subset estimate is the brute-force mean over the same seeded subset.
    chosen = np.sort(np.random.default_rng(7).choice(len(pts), 1000, replace=False))
    assert a == pytest.approx(2.0 * brute_nearest(pts, pts[chosen], chosen).mean(), rel=1e-12)
    # The demo's clustered points: the default subset is deterministic and close too.
    demo = demo_points(30000, seed=2)
    assert demo.estimate_radius() == demo.estimate_radius()
    assert demo.estimate_radius() == pytest.approx(demo.estimate_radius(probes=30000), rel=0.05)


def test_estimate_radius_errors():
    with pytest.raises(InvalidMeshError, match=r"^positions: a single point has no nearest neighbour .* radius=$"):
        PointCloud(POS[:1]).estimate_radius()
    with pytest.raises(InvalidMeshError, match=r"^positions: all 3 probed points coincide with another point"):
        PointCloud(np.zeros((3, 3))).estimate_radius()
    with pytest.raises(InvalidParameterError, match=r"^probes = 0, expected 1 <= probes"):
        PointCloud(POS).estimate_radius(probes=0)
    with pytest.raises(InvalidParameterError, match=r"^seed = -1, expected 0 <= seed"):
        PointCloud(POS).estimate_radius(seed=-1)
    with pytest.raises(InvalidParameterError, match=r"^probes = 2\.5, expected an integer$"):
        PointCloud(POS).estimate_radius(probes=2.5)
