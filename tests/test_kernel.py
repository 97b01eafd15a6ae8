"""Tests of the kernel-based sampler (PAPER "Sampler 2"; DESIGN "Kernel-based sampling")
through hybridvr._core, against a brute-force numpy oracle: every point against every
sample of a small frame, sum(w (v - offset)) and sum(w) by hybridvr._kernel.weight.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import _fixtures as fx  # noqa: E402
from hybridvr import Camera, _core  # noqa: E402
from hybridvr._kernel import WEIGHTS, element_kernel_points, weight  # noqa: E402

W, H, S = 24, 20, 24
BOUNDS = (-1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
EPSILON = 0.1
TIE = 1e-9  # samples this close (relative to R) to a kernel sphere may go either way
RTOL = 1e-5


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def make_frame(camera, width=W, height=H, samples=S, bounds=BOUNDS):
    if camera == "inside":
        cam = Camera.inside(bounds)
    else:
        rng = np.random.default_rng(5)
        cam = Camera.fit(bounds, direction=rng.normal(size=3), parallel_projection=camera == "parallel").zoom(1.3)
    return cam.frame(bounds, width, height, samples)


def random_cloud(rng, n=150, channels=1, radius=(0.05, 0.6)):
    """n points in BOUNDS (a few beyond), log-uniform radii: some below the default floor,
    some large enough to be deferred at large_element_samples = 100."""
    centers = rng.uniform(-1.1, 1.1, size=(n, 3))
    radii = np.exp(rng.uniform(np.log(radius[0]), np.log(radius[1]), size=n))
    values = [rng.uniform(-3.0, 5.0, size=n) for _ in range(channels)]
    return centers, radii, values


def mesh_points(rng):
    """Element points of a random tet mesh: a node field and a cell field."""
    mesh = fx.block_mesh(rng, "tet", 2, jitter=0.15)
    mesh.points *= 1.8
    node_field = np.sin(2.0 * mesh.points[:, 0]) + mesh.points[:, 1]
    cell_field = rng.uniform(10.0, 20.0, size=mesh.num_cells)
    return element_kernel_points(mesh.points, mesh.connectivity, mesh.offsets,
                                 [(node_field, True), (cell_field, False)])


def midpoints(values):
    return [float(0.5 * (np.nanmin(v) + np.nanmax(v))) for v in values]


def kernel_points(frame, centers, radii, values, offsets):
    cam = np.ascontiguousarray(frame.world_to_camera(centers))
    return _core.KernelPoints(cam, np.ascontiguousarray(radii, np.float64),
                              [np.ascontiguousarray(v, np.float64) for v in values], offsets)


def splat(frame, points, *, kernel="paper", epsilon=EPSILON, min_radius=-1.0, large=100, tiles=None, store=None):
    """Stage 1, then stage 3 of the deferred points over `tiles` (default all)."""
    if store is None:
        store = _core.SampleStore(frame.width, frame.height, frame.samples, points.channels + 1, additive=True)
    core_frame = frame.core
    deferred, stats1 = _core.kernel_stage1(store, points, core_frame, kernel, epsilon, min_radius, large)
    if tiles is None:
        tiles = np.arange(store.num_tiles, dtype=np.int32)
    stats3 = _core.kernel_stage3(store, points, core_frame, deferred, tiles, kernel, epsilon, min_radius)
    return store, deferred, stats1, stats3


def dense(frame, store):
    """(W*H*S,) bool touched and (W*H*S, channels) totals (0 where untouched), w slowest."""
    where, values = store.sample_list()
    index = (where[:, 0].astype(np.int64) * frame.height + where[:, 1]) * frame.samples + where[:, 2]
    touched = np.zeros(frame.width * frame.height * frame.samples, bool)
    totals = np.zeros((len(touched), store.channels), np.float64)
    touched[index] = True
    totals[index] = values
    return touched, totals


def default_min_radius(frame, c):
    """DESIGN's R_min at camera-space points c (n, 3), as kernel.h documents its clamps."""
    if not frame.perspective:
        return np.full(len(c), 1.5 * max(2.0 * frame.parallel_scale / frame.height, frame.dz))
    z = np.maximum(c[:, 2], frame.near)
    t = frame.tan_half
    inv_cos = np.minimum(np.sqrt(1.0 + t * t * (1.0 + frame.aspect ** 2)),
                         np.sqrt(c[:, 0] ** 2 + c[:, 1] ** 2 + z ** 2) / z)
    return 1.5 * np.maximum(2.0 * z * t / frame.height, frame.dz * inv_cos)


def oracle(frame, centers, radii, values, offsets, kernel, *, epsilon=EPSILON, min_radius=-1.0):
    """Brute force: (touched, totals (N, channels + 1), tie mask, weight-update count)."""
    w, h, s = (a.ravel() for a in np.meshgrid(np.arange(frame.width), np.arange(frame.height),
                                              np.arange(frame.samples), indexing="ij"))
    samples = frame.sample_camera_points(w, h, s)
    cam = frame.world_to_camera(centers)
    floor = default_min_radius(frame, cam) if min_radius < 0 else np.full(len(cam), min_radius)
    R = np.maximum(radii, floor)
    d = np.linalg.norm(samples[:, None, :] - cam[None, :, :], axis=2)
    wt = weight(kernel, d / R, epsilon)
    totals = np.stack([wt @ (v - off) for v, off in zip(values, offsets)] + [wt.sum(axis=1)], axis=1)
    tie = (np.abs(d - R) <= TIE * R).any(axis=1)
    return (wt > 0).any(axis=1), totals, tie, int((wt > 0).sum()), int((np.abs(d - R) <= TIE * R).sum())


def assert_totals_close(got, want, rtol, what):
    for c in range(want.shape[1]):
        scale = np.abs(want[:, c]).max()
        err = np.abs(got[:, c] - want[:, c]).max()
        assert err <= rtol * scale, f"{what}: channel {c} differs by {err:.3g}, max |total| {scale:.3g}"


@pytest.fixture
def restore_threads():
    before = _core.get_max_threads()
    yield
    _core.set_num_threads(before)


# --------------------------------------------------------------------------------------
# 1. the weight functions and element points
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", WEIGHTS)
def test_weight_reference(kernel):
    D = np.linspace(0.0, 1.2, 121)
    w = weight(kernel, D, 0.1)
    assert np.all(w[D < 1] > 0) and np.all(w[D >= 1] == 0)
    assert np.all(np.diff(w[D < 1]) <= 0), "weights fall with distance"
    assert _core.kernel_weight_at_zero(kernel, 0.1) == pytest.approx(float(w[0]), rel=1e-15)


def test_element_kernel_points_match_a_loop():
    rng = np.random.default_rng(1)
    mesh = fx.block_mesh(rng, "mixed", 2)
    node_field = rng.normal(size=len(mesh.points))
    node_field[3] = np.nan
    cell_field = rng.normal(size=mesh.num_cells)
    centers, radii, (node_mean, cell) = element_kernel_points(
        mesh.points, mesh.connectivity, mesh.offsets, [(node_field, True), (cell_field, False)])
    assert len(set(np.diff(mesh.offsets).tolist())) > 1, "mixed node counts"
    for i in range(mesh.num_cells):
        nodes = mesh.cell_nodes(i)
        lo, hi = mesh.points[nodes].min(axis=0), mesh.points[nodes].max(axis=0)
        np.testing.assert_allclose(centers[i], (lo + hi) / 2, rtol=0, atol=1e-15)
        assert radii[i] == pytest.approx(1.5 * np.linalg.norm(hi - lo) / 2, rel=1e-14)
        np.testing.assert_allclose(node_mean[i], node_field[nodes].mean(), rtol=1e-14)
    assert np.isnan(node_mean).sum() == sum(3 in mesh.cell_nodes(i) for i in range(mesh.num_cells)) > 0
    np.testing.assert_array_equal(cell, cell_field)


def test_element_kernel_points_bad_input():
    points = np.zeros((4, 3))
    with pytest.raises(ValueError, match=r"offsets\[1:3\] = \[4, 4\]: every element needs at least one node"):
        element_kernel_points(points, np.arange(4), np.array([0, 4, 4]), [])
    with pytest.raises(ValueError, match=r"fields\[0\] has shape \(3,\), expected \(4,\) \(one per node\)"):
        element_kernel_points(points, np.arange(4), np.array([0, 4]), [(np.ones(3), True)])
    with pytest.raises(ValueError, match="kernel = 'gauss', expected one of"):
        weight("gauss", 0.5)


# --------------------------------------------------------------------------------------
# 2. against the brute-force oracle
# --------------------------------------------------------------------------------------
def check_against_oracle(frame, centers, radii, values, kernel, **kw):
    offsets = midpoints(values)
    points = kernel_points(frame, centers, radii, values, offsets)
    store, deferred, stats1, stats3 = splat(frame, points, kernel=kernel, **kw)
    touched, totals = dense(frame, store)
    want_touched, want, tie, updates, tie_pairs = oracle(frame, centers, radii, values, offsets, kernel, **kw)
    differ = np.flatnonzero((touched != want_touched) & ~tie)
    assert len(differ) == 0, f"{len(differ)} samples touched differently, first {differ[:5]}"
    assert_totals_close(totals, want, RTOL, kernel)
    assert abs(stats1["kernel_updates"] + stats3["kernel_updates"] - updates) <= tie_pairs
    assert stats1["samples_written"] + stats3["samples_written"] == store.count_samples() == touched.sum()
    assert stats1["elements_sampled"] + stats1["elements_deferred"] + stats1["elements_culled"] == len(centers)
    return stats1, touched


@pytest.mark.parametrize("camera", ["perspective", "parallel"])
@pytest.mark.parametrize("kernel", WEIGHTS)
def test_point_cloud_matches_oracle(kernel, camera):
    rng = np.random.default_rng(10 + WEIGHTS.index(kernel))
    frame = make_frame(camera)
    stats1, touched = check_against_oracle(frame, *random_cloud(rng), kernel)
    assert stats1["elements_deferred"] >= 5 and stats1["elements_sampled"] >= 20
    assert touched.mean() > 0.15


@pytest.mark.parametrize("camera", ["perspective", "parallel"])
@pytest.mark.parametrize("kernel", WEIGHTS)
def test_tet_mesh_element_points_match_oracle(kernel, camera):
    rng = np.random.default_rng(20 + WEIGHTS.index(kernel))
    frame = make_frame(camera)
    centers, radii, values = mesh_points(rng)
    stats1, _ = check_against_oracle(frame, centers, radii, values, kernel)
    assert stats1["elements_sampled"] + stats1["elements_deferred"] == len(centers) == 48


def test_camera_inside_the_cloud_matches_oracle():
    # Points behind the eye and straddling the near plane: footprints clip at near.
    rng = np.random.default_rng(30)
    frame = make_frame("inside")
    stats1, _ = check_against_oracle(frame, *random_cloud(rng, n=80), "paper")
    assert stats1["elements_culled"] > 5


@pytest.mark.parametrize("min_radius", [0.0, 0.3])
def test_explicit_min_radius_matches_oracle(min_radius):
    rng = np.random.default_rng(31)
    check_against_oracle(make_frame("perspective"), *random_cloud(rng, channels=2), "wendland",
                         min_radius=min_radius)


# --------------------------------------------------------------------------------------
# 3. radius floor, footprints, stages, threads
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("camera", ["perspective", "parallel"])
def test_default_floor_lets_a_tiny_point_reach_a_sample(camera):
    rng = np.random.default_rng(40)
    frame = make_frame(camera)
    where = rng.uniform(0, 1, size=(20, 3)) * [W - 1, H - 1, S - 1]
    centers = frame.sample_points(where[:, 0], where[:, 1], where[:, 2])
    for c in centers:
        points = kernel_points(frame, c[None], np.array([1e-7]), [np.array([1.0])], [0.0])
        floor, *_ = splat(frame, points)
        bare, *_ = splat(frame, points, min_radius=0.0)
        assert floor.count_samples() >= 1
        assert bare.count_samples() == 0


def test_footprints_agree_with_deferral_and_contain_the_samples():
    rng = np.random.default_rng(41)
    frame = make_frame("perspective")
    centers, radii, values = random_cloud(rng)
    points = kernel_points(frame, centers, radii, values, [1.0])
    fps = _core.kernel_footprints(points, frame.core, np.arange(len(centers)), -1.0)
    assert fps.shape == (len(centers), 7) and fps.dtype == np.int64
    _, deferred, _, _ = splat(frame, points, large=100)
    np.testing.assert_array_equal(deferred, np.flatnonzero(fps[:, 6] > 100))
    for i in rng.choice(len(centers), 8, replace=False):
        one = kernel_points(frame, centers[[i]], radii[[i]], [values[0][[i]]], [1.0])
        where, _ = splat(frame, one)[0].sample_list()
        x0, x1, y0, y1, d0, d1, _ = fps[i]
        assert np.all((where[:, 0] >= x0) & (where[:, 0] <= x1) & (where[:, 1] >= y0) & (where[:, 1] <= y1)
                      & (where[:, 2] >= d0) & (where[:, 2] <= d1)), i


@pytest.mark.parametrize("kernel", WEIGHTS)
def test_stage_split_does_not_change_the_totals(kernel):
    rng = np.random.default_rng(50)
    frame = make_frame("perspective")
    centers, radii, values = random_cloud(rng, channels=2)
    points = kernel_points(frame, centers, radii, values, midpoints(values))
    runs = [splat(frame, points, kernel=kernel, large=a) for a in (0, 100, 10 ** 12)]
    assert runs[0][2]["elements_sampled"] == 0 and len(runs[2][1]) == 0 and 0 < len(runs[1][1]) < len(centers)
    base_touched, base = dense(frame, runs[1][0])
    for store, *_ in runs:
        touched, totals = dense(frame, store)
        np.testing.assert_array_equal(touched, base_touched)
        assert_totals_close(totals, base, 1e-6, kernel)


def test_thread_count_does_not_change_the_bits(restore_threads):
    rng = np.random.default_rng(60)
    frame = make_frame("perspective", width=70, height=52, samples=40)
    centers, radii, values = random_cloud(rng, n=400, channels=2, radius=(0.02, 0.5))
    points = kernel_points(frame, centers, radii, values, midpoints(values))
    stores = []
    for threads in (1, 2, 1, 2):
        _core.set_num_threads(threads)
        assert _core.get_max_threads() == threads
        stores.append(splat(frame, points, large=100)[0].sample_list())
    for where, totals in stores[1:]:
        np.testing.assert_array_equal(where, stores[0][0])
        np.testing.assert_array_equal(totals.view(np.uint32), stores[0][1].view(np.uint32))
    assert stores[0][1].shape[1] == 3 and len(stores[0][0]) > 20000


# --------------------------------------------------------------------------------------
# 4. additive store: stage 3 by tiles, extract and merge
# --------------------------------------------------------------------------------------
def test_stage3_by_tiles_and_merge_rebuild_the_store():
    rng = np.random.default_rng(70)
    frame = make_frame("parallel", width=40, height=36)
    centers, radii, values = random_cloud(rng)
    points = kernel_points(frame, centers, radii, values, midpoints(values))
    full = splat(frame, points, large=0)[0]
    tiles = np.arange(full.num_tiles, dtype=np.int32)
    even = splat(frame, points, large=0, tiles=tiles[::2])[0]
    odd = splat(frame, points, large=0, tiles=tiles[1::2])[0]
    runs, vals, cand_ints, cand_floats = odd.extract(tiles)
    assert len(cand_ints) == 0
    filled = even.merge(runs, vals, cand_ints, cand_floats)
    assert filled == odd.count_samples() > 0 and even.count_samples() == full.count_samples()
    for got, want in zip(even.sample_list(), full.sample_list()):
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))


def test_merge_adds_the_totals():
    rng = np.random.default_rng(71)
    frame = make_frame("perspective", width=40, height=36)
    clouds = [random_cloud(rng) for _ in range(2)]
    a, b = (splat(frame, kernel_points(frame, *c, [0.5]))[0] for c in clouds)
    touched_a, totals_a = dense(frame, a)
    touched_b, totals_b = dense(frame, b)
    half = np.arange(0, a.num_tiles, 2, dtype=np.int32)
    runs, vals, ci, cf = a.extract(half)
    filled = b.merge(runs, vals, ci, cf)
    touched, totals = dense(frame, b)
    w, h = np.unravel_index(np.arange(len(touched)) // S, (40, 36))
    in_half = np.isin((h // _core.TILE_SIZE) * a.tiles_x + w // _core.TILE_SIZE, half)
    np.testing.assert_array_equal(touched, touched_b | (touched_a & in_half))
    assert filled == (touched_a & in_half & ~touched_b).sum() > 0
    want = np.where(in_half[:, None], (totals_a.astype(np.float32) + totals_b.astype(np.float32)), totals_b)
    np.testing.assert_array_equal(totals.astype(np.float32), want.astype(np.float32))
    with pytest.raises(ValueError, match="additive store takes no nearest-rule candidates"):
        b.merge(runs[:0], vals[:0], np.zeros((1, 3), np.int64), np.zeros((1, 3), np.float32))


# --------------------------------------------------------------------------------------
# 5. compositing a kernel store
# --------------------------------------------------------------------------------------
RAMP = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.25]], np.float32)  # colour = v * RAMP[1] on [0, 1]
OPACITY = np.array([0.4, 0.4], np.float32)


def composite(frame, store, channels, *, fade_weight, offsets, opacity_channel=0, unit=None):
    unit = frame.dz if unit is None else unit
    options = _core.CompositeOptions(ramp_tables(), opacity_channel=opacity_channel, unit_distance=unit,
                                     weight_channel=channels, fade_weight=fade_weight, value_offsets=offsets)
    return _core.composite(store, frame.core, options)


def ramp_tables():
    return _core.TransferTables(RAMP, (0.0, 1.0), OPACITY, (0.0, 1.0))


def test_uniform_cloud_composites_to_the_colour_of_its_value():
    rng = np.random.default_rng(80)
    frame = make_frame("perspective")
    centers, radii, _ = random_cloud(rng, n=120)
    points = kernel_points(frame, centers, radii, [np.full(120, 0.3)], [0.7])
    store = splat(frame, points)[0]
    fade = 0.5 * _core.kernel_weight_at_zero("paper", EPSILON)
    rgba, stats = composite(frame, store, 1, fade_weight=fade, offsets=[0.7])
    seen = rgba[..., 3] > 0
    assert seen.mean() > 0.5 and stats["samples_composited"] == store.count_samples()
    np.testing.assert_allclose(rgba[seen][:, :3], np.broadcast_to(0.3 * RAMP[1], (seen.sum(), 3)), atol=2e-6)


@pytest.mark.parametrize("fade_factor", [0.0, 0.5, 3.0])
def test_boundary_fade_scales_the_opacity(fade_factor):
    rng = np.random.default_rng(81)
    frame = make_frame("perspective", samples=1)
    centers, radii, values = random_cloud(rng, n=100, channels=2, radius=(0.1, 0.5))
    values = [rng.uniform(0.0, 1.0, 100), values[1]]
    offsets = midpoints(values)
    points = kernel_points(frame, centers, radii, values, offsets)
    # One slice is dz = far - near thick: the default floor would cover everything.
    store = splat(frame, points, kernel="wendland", min_radius=0.0)[0]
    fade = fade_factor * _core.kernel_weight_at_zero("wendland", EPSILON)
    rgba, _ = composite(frame, store, 2, fade_weight=fade, offsets=offsets, opacity_channel=1)
    where, totals = store.sample_list()
    totals = totals.astype(np.float64)
    v = totals[:, 0] / totals[:, 2] + offsets[0]
    f = np.minimum(1.0, totals[:, 2] / fade) if fade > 0 else np.ones(len(v))
    exponent = frame.segment_lengths()[where[:, 1], where[:, 0]] / frame.dz
    alpha = 1.0 - (1.0 - f * OPACITY[0]) ** exponent
    got = rgba[where[:, 1], where[:, 0]]
    assert len(where) > 150
    assert (f < 1).sum() > (20 if fade_factor > 0 else -1)
    np.testing.assert_allclose(got[:, 3], alpha, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(got[:, :3], np.clip(v, 0, 1)[:, None] * RAMP[1], atol=1e-5)
    assert (rgba[..., 3] > 0).sum() == len(where)


def test_nan_values_stay_nan_and_are_counted():
    rng = np.random.default_rng(82)
    frame = make_frame("parallel")
    centers, radii, values = random_cloud(rng, n=30)
    values[0][4] = np.nan
    points = kernel_points(frame, centers, radii, values, [1.0])
    store = splat(frame, points)[0]
    alone = splat(frame, kernel_points(frame, centers[[4]], radii[[4]], [values[0][[4]]], [1.0]))[0]
    nan_where, nan_totals = alone.sample_list()
    assert len(nan_where) > 0 and np.isnan(nan_totals[:, 0]).all() and np.isfinite(nan_totals[:, 1]).all()
    touched, totals = dense(frame, store)
    reached, _ = dense(frame, alone)
    np.testing.assert_array_equal(np.isnan(totals[:, 0]), reached)
    assert np.isfinite(totals[:, 1]).all()
    _, stats = composite(frame, store, 1, fade_weight=0.0, offsets=[1.0])
    assert stats["samples_nan"] == reached.sum()


def test_plain_stores_composite_unchanged_with_the_new_keywords():
    rng = np.random.default_rng(83)
    frame = make_frame("perspective")
    store = _core.SampleStore(W, H, S, 1)
    runs = np.array([[5, 0, S], [W * 3 + 7, 4, 9]], np.int64)
    values = rng.uniform(0, 1, S + 9).astype(np.float32)
    store.merge(runs, values, np.zeros((0, 3), np.int64), np.zeros((0, 3), np.float32))
    plain, _ = _core.composite(store, frame.core, _core.CompositeOptions(ramp_tables(), unit_distance=frame.dz))
    explicit_options = _core.CompositeOptions(ramp_tables(), unit_distance=frame.dz, weight_channel=-1,
                                              fade_weight=0.0, value_offsets=[])
    explicit, _ = _core.composite(store, frame.core, explicit_options)
    np.testing.assert_array_equal(plain.view(np.uint32), explicit.view(np.uint32))
    assert (plain[..., 3] > 0).sum() == 2


# --------------------------------------------------------------------------------------
# 6. bad input
# --------------------------------------------------------------------------------------
def test_bad_input_is_rejected():
    frame = make_frame("perspective")
    core_frame = frame.core
    centers, radii, values = random_cloud(np.random.default_rng(90), n=4)
    points = kernel_points(frame, centers, radii, values, [0.0])
    store = _core.SampleStore(W, H, S, 2, additive=True)
    tiles = np.arange(store.num_tiles, dtype=np.int32)
    cam = np.ascontiguousarray(frame.world_to_camera(centers))
    with pytest.raises(ValueError, match="kernel = 'gauss', expected 'paper', 'inverse_square' or 'wendland'"):
        _core.kernel_stage1(store, points, core_frame, "gauss", EPSILON, -1.0, 100)
    with pytest.raises(ValueError, match="epsilon = 0, expected a finite number > 0"):
        _core.kernel_stage1(store, points, core_frame, "paper", 0.0, -1.0, 100)
    with pytest.raises(ValueError, match=r"min_radius = nan, expected a finite number \(< 0: the default\)"):
        _core.kernel_footprints(points, core_frame, np.array([0], np.int64), float("nan"))
    with pytest.raises(ValueError, match="radii has 3 entries, expected 4"):
        _core.KernelPoints(cam, radii[:3].copy(), values, [0.0])
    with pytest.raises(ValueError, match=r"values\[1\] has 2 entries, expected 4"):
        _core.KernelPoints(cam, radii, [values[0], values[0][:2].copy()], [0.0, 0.0])
    with pytest.raises(ValueError, match="1 offsets for 2 value channels"):
        _core.KernelPoints(cam, radii, [values[0], values[0]], [0.0])
    with pytest.raises(ValueError, match="3 value channels, expected 1 or 2"):
        _core.KernelPoints(cam, radii, [values[0]] * 3, [0.0] * 3)
    with pytest.raises(ValueError, match="kernel_stage1: the sample store is not additive"):
        _core.kernel_stage1(_core.SampleStore(W, H, S, 2), points, core_frame, "paper", EPSILON, -1.0, 100)
    with pytest.raises(ValueError, match="kernel_stage3: the sample store has 3 channels, expected 2"):
        _core.kernel_stage3(_core.SampleStore(W, H, S, 3, additive=True), points, core_frame,
                            np.array([0], np.int64), tiles, "paper", EPSILON, -1.0)
    with pytest.raises(ValueError, match="frame and sample store sizes differ"):
        _core.kernel_stage1(_core.SampleStore(W, H + 1, S, 2, additive=True), points, core_frame, "paper",
                            EPSILON, -1.0, 100)
    with pytest.raises(ValueError, match=r"kernel_stage3: items\[1\] = 4, expected 0 <= index < 4"):
        _core.kernel_stage3(store, points, core_frame, np.array([0, 4], np.int64), tiles, "paper", EPSILON, -1.0)
    with pytest.raises(ValueError, match=r"kernel_footprints: items\[0\] = -1"):
        _core.kernel_footprints(points, core_frame, np.array([-1], np.int64), -1.0)
    with pytest.raises(ValueError, match="channels = 4, expected 1 to 3 for an additive store"):
        _core.SampleStore(W, H, S, 4, additive=True)
    with pytest.raises(ValueError, match="channels = 3, expected 1 or 2"):
        _core.SampleStore(W, H, S, 3)
    assert store.count_samples() == 0 and store.additive and not _core.SampleStore(2, 2, 2, 1).additive


def test_composite_rejects_mismatched_kernel_options():
    frame = make_frame("perspective")
    kernel_store = _core.SampleStore(W, H, S, 2, additive=True)
    plain_store = _core.SampleStore(W, H, S, 2)

    def run(store, **kw):
        return _core.composite(store, frame.core, _core.CompositeOptions(ramp_tables(), **kw))

    with pytest.raises(ValueError, match="the store is additive .* need weight_channel"):
        run(kernel_store)
    with pytest.raises(ValueError, match="weight_channel given but the store is not additive"):
        run(plain_store, weight_channel=1)
    with pytest.raises(ValueError, match="weight_channel = 1, expected the store's last channel, 2"):
        run(_core.SampleStore(W, H, S, 3, additive=True), weight_channel=1)
    with pytest.raises(ValueError, match="colour and opacity channels must come before weight_channel"):
        run(kernel_store, weight_channel=0)
    with pytest.raises(ValueError, match="2 value_offsets for 1 value channels"):
        run(kernel_store, weight_channel=1, value_offsets=[0.0, 1.0])
    with pytest.raises(ValueError, match="fade_weight must be a finite number >= 0"):
        run(kernel_store, weight_channel=1, fade_weight=-1.0)
    with pytest.raises(ValueError, match="value_offsets and fade_weight need weight_channel"):
        run(plain_store, fade_weight=1.0)
    rgba, stats = run(kernel_store, weight_channel=1, fade_weight=1.0, value_offsets=[0.5])
    assert stats["samples_composited"] == 0 and not rgba.any()
