"""Tests of hybridvr.render: the compositing contract against closed forms and a numpy
reference, background depth, two-field rendering, parameters, stats and determinism."""

import os
import sys

import numpy as np
import pytest

import hybridvr
from hybridvr import Camera, TransferFunction, UnstructuredMesh
from hybridvr.demo import demo_hexes, demo_tets
from hybridvr.errors import InvalidMeshError, InvalidParameterError
from hybridvr.parallel import SimulatedComm

sys.path.insert(0, os.path.dirname(__file__))
from _oracle import locate_samples  # noqa: E402

RGB = (1.0, 0.5, 0.25)
W, H = 32, 24


# --- helpers ---------------------------------------------------------------------------------


def box_mesh(kind="tets", n=3, scale=(1.0, 1.0, 1.0), jitter=0.0, value=1.0):
    """A watertight mesh of the box scale * [-1, 1]^3 with the constant field "c"."""
    d = demo_tets(n, jitter=jitter) if kind == "tets" else demo_hexes(n, jitter=jitter)
    key = "tetra" if kind == "tets" else "hexahedron"
    points = d["points"] * np.asarray(scale)
    return UnstructuredMesh(points, {key: d[key]}, point_data={"c": np.full(len(points), value)})


def constant_tf(a, unit, rgb=RGB):
    """Colour `rgb` and opacity `a` for every value in [0, 2]."""
    return TransferFunction(colors=[(0.0, rgb), (2.0, rgb)], opacity=[(0.0, a), (2.0, a)], unit_distance=unit)


def top_camera(**kw):
    """Parallel projection straight down -z; 32 x 24 pixels of 0.125 world units."""
    return Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0), parallel_projection=True,
                  parallel_scale=1.5, **kw)


def slab_alpha(a, length, unit):
    """Closed form: opacity a per unit distance over a ray length."""
    return 1.0 - (1.0 - a) ** (np.asarray(length, float) / unit)


def inside_footprint(frame, half=1.0):
    """(H, W) mask of the parallel rays that pass through [-half, half]^2 in x, y."""
    origins = frame.ray_origins()
    return (np.abs(origins[..., 0]) < half) & (np.abs(origins[..., 1]) < half)


def composite_reference(rgb, alpha, segment, unit, termination=1.0):
    """Front-to-back compositing as DESIGN states it, in float64.

    rgb (H, W, S, 3), alpha (H, W, S) transfer-function opacity (0 where there is no
    sample), segment (H, W) ray length per slice. Returns (H, W, 4): C / A and A."""
    corrected = 1.0 - (1.0 - alpha) ** (segment[..., None] / unit)
    C = np.zeros(alpha.shape[:2] + (3,))
    A = np.zeros(alpha.shape[:2])
    for s in range(alpha.shape[2]):
        weight = np.where(A < termination, (1.0 - A) * corrected[..., s], 0.0)
        C += weight[..., None] * rgb[..., s, :]
        A += weight
    out = np.zeros(alpha.shape[:2] + (4,))
    out[..., 3] = A
    out[..., :3] = np.where(A[..., None] > 0, C / np.where(A > 0, A, 1.0)[..., None], 0.0)
    return out


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return np.inf if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


def demo_mesh(n=8, kind="tets"):
    d = demo_tets(n) if kind == "tets" else demo_hexes(n)
    key = "tetra" if kind == "tets" else "hexahedron"
    return UnstructuredMesh(d["points"], {key: d[key]}, point_data=d["point_data"], cell_data=d["cell_data"])


def shrunken_tets(n=12, factor=0.15):
    """demo_tets(n) with every tet shrunk about its centroid: many separate tiny cells."""
    d = demo_tets(n)
    corners = d["points"][d["tetra"]]
    centroid = corners.mean(axis=1, keepdims=True)
    points = (centroid + factor * (corners - centroid)).reshape(-1, 3)
    values = d["point_data"]["density"][d["tetra"]].reshape(-1)
    return UnstructuredMesh(points, {"tetra": np.arange(len(points)).reshape(-1, 4)},
                            point_data={"density": values})


# --- homogeneous slab: closed forms ----------------------------------------------------------


@pytest.mark.parametrize("kind, jitter", [("tets", 0.0), ("tets", 0.3), ("hexes", 0.3)])
@pytest.mark.parametrize("samples", [32, 50])
def test_slab_parallel_matches_closed_form(kind, jitter, samples):
    a, unit = 0.1, 0.25
    mesh = box_mesh(kind, n=4, jitter=jitter)
    result = hybridvr.render(mesh, "c", camera=top_camera(), transfer_function=constant_tf(a, unit),
                             width=W, height=H, samples=samples, early_termination=1.0)
    frame = result.frame
    assert (frame.near, frame.far) == (4.0, 6.0)
    thickness, dz = 2.0, frame.dz
    inside = inside_footprint(frame)
    alpha = result.rgba[..., 3]
    # Within one slice's worth of the closed form ...
    assert np.all(alpha[inside] >= slab_alpha(a, thickness - dz, unit) - 1e-6)
    assert np.all(alpha[inside] <= slab_alpha(a, thickness + dz, unit) + 1e-6)
    # ... and, with the slab filling near..far exactly, S samples of length dz each.
    np.testing.assert_allclose(alpha[inside], slab_alpha(a, thickness, unit), atol=2e-6)
    np.testing.assert_allclose(result.rgba[inside][:, :3], np.broadcast_to(RGB, (inside.sum(), 3)), atol=1e-6)
    assert np.all(result.rgba[~inside] == 0)
    # Every sample inside the box was written exactly once.
    stats = result.stats
    assert stats["samples_stage1"] + stats["samples_stage3"] == inside.sum() * samples
    assert stats["samples_overlapping"] == 0


@pytest.mark.parametrize("samples", [32, 50, 64])
def test_slab_within_wider_clipping_range(samples):
    a, unit = 0.1, 0.25
    result = hybridvr.render(box_mesh(), "c", camera=top_camera(clipping_range=(3.3, 7.1)),
                             transfer_function=constant_tf(a, unit), width=W, height=H, samples=samples,
                             early_termination=1.0)
    frame = result.frame
    depths = frame.slice_depths()
    count = int(np.sum((depths > 4.0) & (depths < 6.0)))
    alpha = result.rgba[..., 3][inside_footprint(frame)]
    assert np.all(alpha >= slab_alpha(a, 2.0 - frame.dz, unit) - 1e-6)
    assert np.all(alpha <= slab_alpha(a, 2.0 + frame.dz, unit) + 1e-6)
    np.testing.assert_allclose(alpha, slab_alpha(a, count * frame.dz, unit), atol=2e-6)


def test_slab_perspective_uses_ray_length():
    """Under perspective a sample stands for dz / cos(theta) of its ray."""
    a, unit, samples = 0.1, 0.25, 40
    mesh = box_mesh(n=4, scale=(3.0, 3.0, 0.5))
    camera = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0), view_angle=30.0)
    result = hybridvr.render(mesh, "c", camera=camera, transfer_function=constant_tf(a, unit),
                             width=W, height=H, samples=samples, early_termination=1.0)
    frame = result.frame
    assert (frame.near, frame.far) == (4.5, 5.5)
    lengths = frame.segment_lengths()
    np.testing.assert_allclose(lengths, frame.dz / frame.cos_theta())
    expected = slab_alpha(a, samples * lengths, unit)
    np.testing.assert_allclose(result.rgba[..., 3], expected, atol=2e-6)
    # The corner rays are long enough that ignoring cos(theta) would show.
    assert expected.max() - expected.min() > 0.02


def test_early_termination_stops_at_threshold():
    a, unit, samples = 0.1, 0.25, 32
    camera = top_camera()
    kw = dict(camera=camera, transfer_function=constant_tf(a, unit), width=W, height=H, samples=samples)
    full = hybridvr.render(box_mesh(), "c", early_termination=1.0, **kw)
    inside = inside_footprint(full.frame)
    corrected = slab_alpha(a, full.frame.dz, unit)
    for threshold in (0.3, 0.5):
        A, count = 0.0, 0
        while A < threshold and count < samples:
            A += (1.0 - A) * corrected
            count += 1
        result = hybridvr.render(box_mesh(), "c", early_termination=threshold, **kw)
        alpha = result.rgba[..., 3][inside]
        np.testing.assert_allclose(alpha, A, atol=2e-6)
        assert alpha.min() >= threshold and alpha.max() < full.rgba[..., 3][inside].min()


# --- sampling convergence --------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["tets", "hexes"])
@pytest.mark.parametrize("samples", [50, 100])
def test_samples_and_twice_the_samples_agree(kind, samples):
    mesh = demo_mesh(8, kind)
    tf = TransferFunction(unit_distance=0.05)
    a = hybridvr.render(mesh, transfer_function=tf, width=W, height=H, samples=samples)
    b = hybridvr.render(mesh, transfer_function=tf, width=W, height=H, samples=2 * samples)
    assert a.rgba[..., 3].max() > 0.5
    # Different sample grids, so a PSNR: measured 62-65 dB. Opacity per unit length 30 %
    # off between the two (a segment-length correction that does not scale with dz)
    # gives 42 dB, so 55 dB catches it.
    assert psnr(a.image(), b.image()) >= 55.0


# --- background depth ------------------------------------------------------------------------


def slab_render(**kw):
    args = dict(camera=top_camera(), transfer_function=constant_tf(0.1, 0.25), width=W, height=H, samples=30,
                early_termination=1.0)
    args.update(kw)
    return hybridvr.render(box_mesh(), "c", **args)


def test_background_depth_in_front_of_the_data():
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    for depth in (3.99, 1.0, 0.0, -2.0):
        result = slab_render(background_image=image, background_depth=np.full((H, W), depth))
        assert np.all(result.rgba == 0)
        np.testing.assert_array_equal(result.image(), image)


def test_background_depth_inf_is_no_depth():
    plain = slab_render()
    for kw in (dict(background_depth=np.full((H, W), np.inf)), dict(background_depth=np.full((H, W), 1e30))):
        assert slab_render(**kw).rgba.tobytes() == plain.rgba.tobytes()
    demo = demo_mesh(6)
    a = hybridvr.render(demo, width=W, height=H, samples=40)
    b = hybridvr.render(demo, width=W, height=H, samples=40, background_depth=np.full((H, W), np.inf))
    assert a.rgba.tobytes() == b.rgba.tobytes()


@pytest.mark.parametrize("depth", [4.5, 5.0, 5.51, 6.2])
def test_background_depth_in_the_middle_parallel(depth):
    """Samples at distance >= depth are dropped; parallel rays: distance = z."""
    plain = slab_render()
    result = slab_render(background_depth=np.full((H, W), depth))
    frame = result.frame
    kept = int(np.sum((frame.slice_depths() < depth) & (frame.slice_depths() > 4.0)))
    inside = inside_footprint(frame)
    np.testing.assert_allclose(result.rgba[..., 3][inside], slab_alpha(0.1, kept * frame.dz, 0.25), atol=2e-6)
    assert np.all(result.rgba[~inside] == 0)
    if depth < 6.0:
        assert np.all(result.rgba[..., 3][inside] < plain.rgba[..., 3][inside])


def test_background_depth_is_a_distance_along_the_ray():
    """Under perspective sample s lies at z_s / cos(theta) along its ray."""
    a, unit, samples = 0.1, 0.25, 32
    mesh = box_mesh(n=4, scale=(3.0, 3.0, 0.5))
    camera = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0), view_angle=30.0)
    kw = dict(camera=camera, transfer_function=constant_tf(a, unit), width=W, height=H, samples=samples,
              early_termination=1.0)
    frame = hybridvr.render(mesh, "c", **kw).frame
    cos = frame.cos_theta()
    z = frame.slice_depths()
    lengths = frame.segment_lengths()
    # The mid plane z = 5 at its distance along each ray: 16 of 32 samples stay on every ray.
    result = hybridvr.render(mesh, "c", background_depth=5.0 / cos, **kw)
    np.testing.assert_allclose(result.rgba[..., 3], slab_alpha(a, 16 * lengths, unit), atol=2e-6)
    # One distance for all rays: off-axis rays keep fewer samples.
    result = hybridvr.render(mesh, "c", background_depth=np.full((H, W), 5.02), **kw)
    kept = np.sum(z[None, None, :] / cos[..., None] < 5.02, axis=2)
    assert kept.min() < kept.max()
    np.testing.assert_allclose(result.rgba[..., 3], slab_alpha(a, kept * lengths, unit), atol=2e-6)


def test_background_depth_in_the_middle_of_demo_data():
    mesh = demo_mesh(6)
    tf = TransferFunction(opacity=[(0.0, 0.05), (1.2, 0.6)], unit_distance=0.05)
    kw = dict(transfer_function=tf, width=W, height=H, samples=64, early_termination=1.0)
    plain = hybridvr.render(mesh, **kw)
    frame = plain.frame
    middle = 0.5 * (frame.near + frame.far) / frame.cos_theta()
    result = hybridvr.render(mesh, background_depth=middle, **kw)
    alpha, alpha0 = result.rgba[..., 3], plain.rgba[..., 3]
    assert np.all(alpha <= alpha0 + 1e-6)
    # Every sample inside the box has opacity >= 0.05: rays with samples in the box
    # beyond the middle lose opacity, rays with samples in front of it keep some.
    h, w, s = np.meshgrid(np.arange(H), np.arange(W), np.arange(64), indexing="ij")
    extent = np.abs(frame.sample_points(w, h, s)).max(axis=-1)
    behind = frame.slice_depths() >= 0.5 * (frame.near + frame.far)
    back, front = np.any((extent < 0.98) & behind, axis=2), np.any((extent < 0.98) & ~behind, axis=2)
    assert back.sum() > 100 and front.sum() > 100
    assert np.all(alpha[back] < alpha0[back])
    assert np.all(alpha[front] > 0)
    assert np.all(alpha[~np.any((extent <= 1.0) & ~behind, axis=2)] == 0)


def test_background_depth_at_a_sample_drops_it():
    frame = slab_render().frame
    z = frame.slice_depths()
    # 4.5 is exact in float32; z[4] = 4.3 rounds up in float32.
    for s in (7, 4):
        result = slab_render(background_depth=np.full((H, W), z[s]))
        inside = inside_footprint(frame)
        np.testing.assert_allclose(result.rgba[..., 3][inside], slab_alpha(0.1, s * frame.dz, 0.25), atol=2e-6)


def test_background_depth_exactly_at_a_float32_sample_drops_it():
    frame = slab_render().frame
    assert frame.slice_depths()[7] == 4.5
    result = slab_render(background_depth=np.full((H, W), 4.5))
    inside = inside_footprint(frame)
    np.testing.assert_allclose(result.rgba[..., 3][inside], slab_alpha(0.1, 7 * frame.dz, 0.25), atol=2e-6)


def test_background_depth_minus_inf_is_in_front():
    try:
        result = slab_render(background_depth=np.full((H, W), -np.inf))
    except InvalidParameterError as error:  # rejecting it would honour the contract too
        assert "background_depth" in str(error)
        return
    assert np.all(result.rgba == 0)


# --- colour field and opacity field ----------------------------------------------------------


def two_field_mesh():
    d = demo_tets(5)
    x, y = d["points"][:, 0], d["points"][:, 1]
    return UnstructuredMesh(d["points"], {"tetra": d["tetra"]},
                            point_data={"cx": 0.5 + 0.5 * x, "oy": 0.5 + 0.5 * y,
                                        "half": np.full(len(x), 0.25), "zero": np.zeros(len(x))})


def test_opacity_field_drives_opacity_and_field_colour():
    mesh = two_field_mesh()
    tf = TransferFunction(colors=[(0.0, (0.0, 0.0, 1.0)), (1.0, (1.0, 0.0, 0.0))],
                          opacity=[(0.0, 0.0), (1.0, 0.8)], unit_distance=0.1)
    kw = dict(transfer_function=tf, width=W, height=H, samples=48, early_termination=1.0)
    # Constant colour field: every covered pixel has that colour, whatever the opacity field does.
    result = hybridvr.render(mesh, "half", opacity_field="oy", **kw)
    alpha = result.rgba[..., 3]
    covered = alpha > 1e-3
    assert covered.sum() > 100 and alpha.max() - alpha[covered].min() > 0.1
    np.testing.assert_allclose(result.rgba[covered][:, :3],
                               np.broadcast_to(tf.color(0.25), (covered.sum(), 3)), atol=2e-3)
    # An all-zero opacity field makes the volume invisible; the colour field alone would not.
    assert np.all(hybridvr.render(mesh, "cx", opacity_field="zero", **kw).rgba == 0)
    assert hybridvr.render(mesh, "cx", **kw).rgba[..., 3].max() > 0.3
    # Constant opacity field: alpha does not depend on the colour field.
    a = hybridvr.render(mesh, "cx", opacity_field="half", **kw)
    b = hybridvr.render(mesh, "oy", opacity_field="half", **kw)
    np.testing.assert_array_equal(a.rgba[..., 3], b.rgba[..., 3])
    assert np.abs(a.rgba[..., :3] - b.rgba[..., :3]).max() > 0.2


def test_swapping_colour_and_opacity_fields_changes_the_picture():
    mesh = two_field_mesh()
    tf = TransferFunction(colors=[(0.0, (0.0, 0.0, 1.0)), (1.0, (1.0, 0.0, 0.0))],
                          opacity=[(0.0, 0.0), (1.0, 0.8)], unit_distance=0.1)
    kw = dict(transfer_function=tf, width=W, height=H, samples=48)
    a = hybridvr.render(mesh, "cx", opacity_field="oy", **kw)
    b = hybridvr.render(mesh, "oy", opacity_field="cx", **kw)
    assert np.abs(a.rgba[..., 3] - b.rgba[..., 3]).max() > 0.1
    assert psnr(a.image(), b.image()) < 30.0
    # Naming the colour field as the opacity field is the same as leaving it out.
    c = hybridvr.render(mesh, "cx", opacity_field="cx", **kw)
    assert c.rgba.tobytes() == hybridvr.render(mesh, "cx", **kw).rgba.tobytes()


# --- numpy reference -------------------------------------------------------------------------


def mixed_mesh():
    """A 2 x 2 x 2 block of cubes, affinely distorted: 2 hexes, 4 wedges, 6 pyramids, 12 tets."""
    hexes, tets = demo_hexes(3, jitter=0.0), demo_tets(3, jitter=0.0)
    assert np.array_equal(hexes["points"], tets["points"])
    cubes = hexes["hexahedron"]
    cells = {"hexahedron": cubes[[0, 7]],
             "wedge": np.concatenate([cubes[[1, 6]][:, [0, 1, 3, 4, 5, 7]], cubes[[1, 6]][:, [1, 2, 3, 5, 6, 7]]]),
             "pyramid": np.concatenate([cubes[[2, 5]][:, [0, 1, 2, 3, 6]], cubes[[2, 5]][:, [0, 4, 5, 1, 6]],
                                        cubes[[2, 5]][:, [0, 3, 7, 4, 6]]]),
             "tetra": np.concatenate([tets["tetra"][18:24], tets["tetra"][24:30]])}
    rng = np.random.default_rng(7)
    matrix = np.eye(3) + 0.25 * rng.uniform(-1.0, 1.0, (3, 3))
    points = hexes["points"] @ matrix.T + rng.uniform(-0.2, 0.2, 3)
    num_cells = sum(len(c) for c in cells.values())
    return UnstructuredMesh(points, cells, point_data={"p": rng.uniform(0.0, 1.0, len(points))},
                            cell_data={"q": rng.uniform(0.0, 1.0, num_cells)})


@pytest.mark.parametrize("case", ["jittered_tets", "jittered_hexes", "mixed"])
def test_matches_numpy_reference(case):
    width, height, samples = 12, 10, 30
    if case == "mixed":
        mesh, field, opacity_field = mixed_mesh(), "p", "q"
        direction = (-1.0, -0.6, -0.35)
    else:
        mesh, field, opacity_field = demo_mesh(3, "tets" if case == "jittered_tets" else "hexes"), "density", None
        direction = (-1.0, -0.7, -0.4)
    unit = 0.3
    tf = TransferFunction(colormap="viridis", opacity=[(0.0, 0.05), (0.6, 0.3), (1.2, 0.9)], unit_distance=unit)
    camera = Camera.fit(mesh.bounds, direction=direction).zoom(1.8)
    frame = camera.frame(mesh.bounds, width, height, samples)
    h, w, s = np.meshgrid(np.arange(height), np.arange(width), np.arange(samples), indexing="ij")
    positions = frame.sample_points(w, h, s).reshape(-1, 3)
    color_field = mesh.field(field)
    owner, values = locate_samples(mesh.points, mesh.connectivity, mesh.offsets, mesh.cell_types, positions,
                                   point_values=color_field.values)
    owner, values = owner.reshape(h.shape), values.reshape(h.shape)
    assert np.sum(owner >= 0) > 500
    if opacity_field is None:
        opacity_values, opacity_range = values, color_field.finite_range()
    else:
        cell_values = mesh.field(opacity_field).values
        opacity_values = np.where(owner >= 0, cell_values[np.maximum(owner, 0)], np.nan)
        opacity_range = mesh.field(opacity_field).finite_range()
    rgb = tf.color(values, color_field.finite_range())
    alpha = tf.opacity(np.where(owner >= 0, opacity_values, np.nan), opacity_range)
    reference = composite_reference(rgb, alpha, frame.segment_lengths(), unit)

    result = hybridvr.render(mesh, field, opacity_field=opacity_field, camera=camera, transfer_function=tf,
                             width=width, height=height, samples=samples, small_elements="drop",
                             early_termination=1.0)
    assert result.frame.near == frame.near and result.frame.far == frame.far
    clean = ~np.any(owner <= -2, axis=2)
    assert clean.sum() >= 0.8 * clean.size
    assert reference[..., 3][clean].max() > 0.2
    np.testing.assert_allclose(result.rgba[clean], reference[clean], rtol=0, atol=2e-3)
    written = result.stats["samples_stage1"] + result.stats["samples_stage3"]
    assert abs(written - np.sum(owner >= 0)) <= np.sum(owner <= -2)


# --- parameters ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny():
    return demo_mesh(3)


@pytest.mark.parametrize("kw, message", [
    (dict(width=0), r"^width = 0, expected 1 <= width <= 32768$"),
    (dict(width=40000), r"^width = 40000, expected 1 <= width <= 32768$"),
    (dict(height=0), r"^height = 0, expected 1 <= height <= 32768$"),
    (dict(width=8.0), r"^width = 8\.0, expected an integer$"),
    (dict(samples=0), r"^samples = 0, expected 1 <= samples <= 100000$"),
    (dict(samples=100001), r"^samples = 100001, expected"),
    (dict(sampler="bogus"), r"^sampler = 'bogus', expected one of 'auto', 'raster', 'direct', 'kernel'$"),
    (dict(small_elements="x"), r"^small_elements = 'x', expected one of 'nearest', 'drop'$"),
    (dict(large_element_samples=-1), r"^large_element_samples = -1, expected 0 <="),
    (dict(early_termination=0), r"^early_termination = 0, expected 0 < early_termination <= 1$"),
    (dict(early_termination=1.5), r"^early_termination = 1\.5, expected"),
    (dict(threads=0), r"^threads = 0, expected 1 <= threads <= 4096$"),
    (dict(background=(2, 0, 0)), r"^background = \(2, 0, 0\), expected \(r, g, b\) with each in \[0, 1\]$"),
    (dict(background=(0.5, 0.5)), r"^background = \(0\.5, 0\.5\), expected \(r, g, b\)"),
    (dict(background_image=np.zeros((3, 3, 3))), r"^background_image: shape \(3, 3, 3\), expected \(6, 8, 3\)$"),
    (dict(background_image=np.zeros((6, 8))), r"^background_image: shape \(6, 8\), expected \(6, 8, 3\)$"),
    (dict(background_image=np.full((6, 8, 3), 1.5)), r"^background_image: values must be finite and in \[0, 1\]"),
    (dict(background_depth=np.zeros((8, 6))), r"^background_depth: shape \(8, 6\), expected \(6, 8\)$"),
    (dict(background_depth=np.full((6, 8), np.nan)), r"^background_depth: NaN depth"),
    (dict(camera="front"), r"^camera: str, expected a hybridvr\.Camera$"),
    (dict(camera={"position": (0, 0, 5)}), r"^camera: dict, expected a hybridvr\.Camera$"),
    (dict(transfer_function="viridis"), r"^transfer_function: str, expected a hybridvr\.TransferFunction$"),
])
def test_bad_parameters(tiny, kw, message):
    args = dict(width=8, height=6, samples=8)
    args.update(kw)
    with pytest.raises(InvalidParameterError, match=message):
        hybridvr.render(tiny, **args)


def test_bad_data():
    with pytest.raises(InvalidParameterError, match=r"^data: dict is not a data kind hybridvr renders"):
        hybridvr.render(demo_tets(3), width=8, height=6, samples=8)


# --- stats -----------------------------------------------------------------------------------


COUNTERS = ["elements_sampled", "elements_deferred", "elements_skipped_degenerate", "samples_stage1",
            "samples_stage3", "kernel_updates", "samples_sent", "samples_received", "elements_sent",
            "elements_received", "bytes_sent", "bytes_received", "sample_store_peak_bytes", "passes",
            "samples_nan"]


def test_stats_keys_and_values():
    d = demo_tets(5)
    # One extra, flat tet (four coplanar nodes) is skipped as degenerate.
    tetra = np.vstack([d["tetra"], [[0, 1, 2, 3]]])
    mesh = UnstructuredMesh(d["points"], {"tetra": tetra}, point_data=d["point_data"])
    result = hybridvr.render(mesh, width=W, height=H, samples=40)
    stats = result.stats
    for key in COUNTERS:
        assert key in stats, key
        assert isinstance(stats[key], (int, np.integer)) and stats[key] >= 0, key
    assert set(stats["seconds"]) >= {"stage1", "partition", "exchange", "stage3", "composite", "collect"}
    assert all(isinstance(v, float) and v >= 0 for v in stats["seconds"].values())
    assert isinstance(stats["ranks"], list)
    assert set(stats["imbalance"]) >= {"stage1", "post_exchange"}
    assert all(v >= 1.0 for v in stats["imbalance"].values())
    assert stats["samples_stage1"] + stats["samples_stage3"] > 0
    assert stats["sample_store_peak_bytes"] > 0
    assert stats["passes"] >= 1
    assert stats["kernel_updates"] == 0 and stats["samples_nan"] == 0
    assert stats["elements_skipped_degenerate"] == 1
    assert stats["elements_sampled"] + stats["elements_deferred"] + 1 == mesh.num_cells
    # One process: nothing travels.
    assert all(stats[k] == 0 for k in ("samples_sent", "samples_received", "elements_sent", "elements_received",
                                       "bytes_sent", "bytes_received"))


def test_stats_follow_large_element_samples():
    mesh = demo_mesh(6)
    kw = dict(width=W, height=H, samples=40)
    none = hybridvr.render(mesh, large_element_samples=10**12, **kw).stats
    every = hybridvr.render(mesh, large_element_samples=0, **kw).stats
    assert none["elements_deferred"] == 0 and none["samples_stage3"] == 0
    assert every["elements_deferred"] > 0 and every["samples_stage3"] > 0
    assert every["elements_deferred"] + every["elements_sampled"] == mesh.num_cells
    assert none["samples_stage1"] == every["samples_stage1"] + every["samples_stage3"]


# --- determinism -----------------------------------------------------------------------------


@pytest.mark.parametrize("small_elements", ["drop", "nearest"])
def test_large_element_samples_does_not_change_the_image(small_elements):
    mesh = demo_mesh(10)
    kw = dict(width=40, height=32, samples=60, small_elements=small_elements)
    images = [hybridvr.render(mesh, large_element_samples=a, **kw).rgba.tobytes() for a in (0, 5, 10**12)]
    assert images[0] == images[2]
    assert images[1] == images[2]


def sliver_camera_and_mesh():
    """A parallel view and one tet whose screen box holds sample (3, 2, 4) but not the tet."""
    camera = top_camera(clipping_range=(4.0, 6.0))
    frame = camera.frame((-1, 1, -1, 1, -1, 1), 8, 6, 10)
    spacing = np.array([2.0 * frame.parallel_scale * frame.aspect / 8, 2.0 * frame.parallel_scale / 6, frame.dz])
    offsets = np.array([[-0.4, 0.3, 0.3], [0.3, -0.4, 0.3], [0.3, 0.3, -0.4], [0.4, 0.4, 0.4]])
    points = frame.camera_to_world(frame.sample_camera_points(3, 2, 4) + offsets * spacing)
    return camera, UnstructuredMesh(points, {"tetra": [[0, 1, 2, 3]]}, point_data={"v": np.ones(4)})


def test_nearest_rule_for_a_deferred_element():
    camera, mesh = sliver_camera_and_mesh()
    tf = constant_tf(0.5, 1.0)
    kw = dict(camera=camera, transfer_function=tf, width=8, height=6, samples=10, small_elements="nearest")
    small = hybridvr.render(mesh, large_element_samples=10**12, **kw)
    assert small.stats["samples_nearest"] == 1 and small.rgba[2, 3, 3] > 0
    large = hybridvr.render(mesh, large_element_samples=0, **kw)
    assert large.stats["elements_deferred"] == 1
    assert large.rgba.tobytes() == small.rgba.tobytes()


@pytest.mark.parametrize("make", [lambda: demo_mesh(10), lambda: shrunken_tets(12)], ids=["demo", "tiny_cells"])
def test_threads_do_not_change_the_image(make):
    mesh = make()
    kw = dict(width=40, height=32, samples=60)
    one = hybridvr.render(mesh, threads=1, **kw)
    assert one.rgba[..., 3].max() > 0.1
    for threads in (2, 3):
        assert hybridvr.render(mesh, threads=threads, **kw).rgba.tobytes() == one.rgba.tobytes()


def test_same_input_same_bytes():
    mesh = demo_mesh(6)
    a = hybridvr.render(mesh, width=W, height=H, samples=40)
    b = hybridvr.render(mesh, width=W, height=H, samples=40)
    assert a.rgba.tobytes() == b.rgba.tobytes()


# --- NaN values ------------------------------------------------------------------------------


def nan_case():
    d = demo_tets(6)
    points, tetra = d["points"], d["tetra"]
    rng = np.random.default_rng(3)
    interior = np.flatnonzero(np.all(np.abs(points) < 0.9, axis=1))
    bad = rng.choice(interior, 5, replace=False)
    density = d["point_data"]["density"]
    with_nan = density.copy()
    with_nan[bad] = np.nan
    return points, tetra, density, with_nan, bad


@pytest.mark.parametrize("small_elements", ["drop", "nearest"])
def test_nan_samples_are_transparent(small_elements):
    points, tetra, density, with_nan, bad = nan_case()
    camera = Camera.fit((-1, 1, -1, 1, -1, 1), direction=(-1.0, -0.5, -0.3))
    tf = TransferFunction(opacity=[(0.0, 0.0), (1.2, 0.8)], range=(0.0, 1.2), unit_distance=0.1)
    kw = dict(camera=camera, transfer_function=tf, width=W, height=H, samples=64, early_termination=1.0,
              small_elements=small_elements)
    nan = hybridvr.render(UnstructuredMesh(points, {"tetra": tetra}, point_data={"f": with_nan}), **kw)
    clean = hybridvr.render(UnstructuredMesh(points, {"tetra": tetra}, point_data={"f": density}), **kw)
    keep = ~np.isin(tetra, bad).any(axis=1)
    removed = hybridvr.render(UnstructuredMesh(points, {"tetra": tetra[keep]}, point_data={"f": with_nan}), **kw)
    assert nan.stats["samples_nan"] > 0
    assert clean.stats["samples_nan"] == removed.stats["samples_nan"] == 0
    assert not np.isnan(nan.rgba).any()
    # A NaN sample is as if its cell were not there ...
    assert nan.rgba.tobytes() == removed.rgba.tobytes()
    # ... so it can only lower the opacity.
    assert np.all(nan.rgba[..., 3] <= clean.rgba[..., 3] + 1e-6)
    assert np.sum(nan.rgba[..., 3] < clean.rgba[..., 3] - 1e-3) > 0


def test_nan_in_the_opacity_field_only():
    points, tetra, density, _, bad = nan_case()
    opacity = np.ones(len(points))
    opacity[bad] = np.nan
    mesh = UnstructuredMesh(points, {"tetra": tetra}, point_data={"f": density, "o": opacity})
    tf = constant_tf(0.2, 0.1)
    kw = dict(transfer_function=tf, width=W, height=H, samples=64, early_termination=1.0)
    with_nan = hybridvr.render(mesh, "f", opacity_field="o", **kw)
    assert with_nan.stats["samples_nan"] > 0
    keep = ~np.isin(tetra, bad).any(axis=1)
    removed = hybridvr.render(UnstructuredMesh(points, {"tetra": tetra[keep]},
                                               point_data={"f": density, "o": opacity}),
                              "f", opacity_field="o", camera=with_nan.camera, **kw)
    assert with_nan.rgba.tobytes() == removed.rgba.tobytes()


# --- small elements --------------------------------------------------------------------------


def test_small_elements_nearest_and_drop():
    mesh = shrunken_tets(12)
    tf = TransferFunction(unit_distance=0.05)
    kw = dict(transfer_function=tf, width=24, height=24, samples=48, early_termination=1.0)
    nearest = hybridvr.render(mesh, small_elements="nearest", **kw)
    drop = hybridvr.render(mesh, small_elements="drop", **kw)
    assert nearest.stats["samples_nearest"] > 100
    assert drop.stats["samples_nearest"] == 0
    assert nearest.stats["samples_stage1"] == drop.stats["samples_stage1"]
    assert np.all(nearest.rgba[..., 3] >= drop.rgba[..., 3])
    assert nearest.rgba[..., 3].sum() > 10 * drop.rgba[..., 3].sum()


def test_small_elements_on_a_watertight_mesh():
    mesh = demo_mesh(20)
    kw = dict(width=24, height=24, samples=32, early_termination=1.0)
    nearest = hybridvr.render(mesh, small_elements="nearest", **kw)
    drop = hybridvr.render(mesh, small_elements="drop", **kw)
    assert np.all(nearest.rgba[..., 3] >= drop.rgba[..., 3])
    # The mesh fills its box: the nearest rule may only add samples just outside it.
    assert nearest.stats["samples_stage1"] + nearest.stats["samples_stage3"] == \
        drop.stats["samples_stage1"] + drop.stats["samples_stage3"]
    assert psnr(nearest.image(), drop.image()) > 40.0


def two_tiny_tets(values):
    """Two tiny tets near sample (3, 2, 4), neither containing it, with cell values."""
    camera = top_camera(clipping_range=(4.0, 6.0))
    frame = camera.frame((-1, 1, -1, 1, -1, 1), 8, 6, 10)
    spacing = np.array([2.0 * frame.parallel_scale * frame.aspect / 8, 2.0 * frame.parallel_scale / 6, frame.dz])
    base = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) - 0.25) * 0.02 * spacing
    target = frame.sample_camera_points(3, 2, 4)
    points = np.vstack([target + [0.2, 0.1, 0.1] * spacing + base, target + [-0.15, 0.2, -0.2] * spacing + base])
    mesh = UnstructuredMesh(frame.camera_to_world(points), {"tetra": [[0, 1, 2, 3], [4, 5, 6, 7]]},
                            cell_data={"v": np.array(values, float)})
    return camera, frame, mesh


@pytest.mark.parametrize("values", [(0.2, 0.8), (0.8, 0.2)])
def test_nearest_rule_highest_opacity_wins(values):
    camera, frame, mesh = two_tiny_tets(values)
    tf = TransferFunction(colors=[(0.0, (0.0, 0.0, 1.0)), (1.0, (1.0, 0.0, 0.0))],
                          opacity=[(0.0, 0.0), (1.0, 0.5)], unit_distance=1.0)
    kw = dict(camera=camera, transfer_function=tf, width=8, height=6, samples=10, early_termination=1.0)
    result = hybridvr.render(mesh, small_elements="nearest", **kw)
    assert result.stats["samples_nearest"] == 1
    np.testing.assert_allclose(result.rgba[2, 3, :3], tf.color(0.8), atol=1e-3)
    np.testing.assert_allclose(result.rgba[2, 3, 3], slab_alpha(0.4, frame.dz, 1.0), atol=1e-5)
    mask = np.ones((6, 8), bool)
    mask[2, 3] = False
    assert np.all(result.rgba[mask] == 0)
    assert np.all(hybridvr.render(mesh, small_elements="drop", **kw).rgba == 0)


@pytest.mark.parametrize("values", [(0.2, 0.8), (0.8, 0.2)])
def test_nearest_rule_tie_goes_to_the_lowest_element_id(values):
    camera, frame, mesh = two_tiny_tets(values)
    tf = TransferFunction(colors=[(0.0, (0.0, 0.0, 1.0)), (1.0, (1.0, 0.0, 0.0))],
                          opacity=[(0.0, 0.3), (1.0, 0.3)], unit_distance=1.0)
    result = hybridvr.render(mesh, camera=camera, transfer_function=tf, width=8, height=6, samples=10,
                             small_elements="nearest")
    np.testing.assert_allclose(result.rgba[2, 3, :3], tf.color(values[0]), atol=1e-3)


# --- defaults --------------------------------------------------------------------------------


def test_default_render(tiny):
    result = hybridvr.render(tiny, width=W, height=H, samples=32, background=(0.2, 0.4, 0.6))
    assert result.rgba.shape == (H, W, 4) and result.rgba.dtype == np.float32
    assert 0.0 <= result.rgba.min() and result.rgba.max() <= 1.0
    assert result.rgba[..., 3].max() > 0.1
    empty = result.rgba[..., 3] == 0
    assert empty.any()
    assert np.all(result.rgba[empty] == 0)
    np.testing.assert_array_equal(result.image()[empty], np.broadcast_to([51, 102, 153], (empty.sum(), 3)))


@pytest.mark.parametrize("kind, order", [
    ("tets", [0, 1, 3, 2]),              # inverted
    ("tets", [1, 2, 0, 3]),              # same orientation, other first node
    ("hexes", [4, 5, 6, 7, 0, 1, 2, 3]),  # inverted
    ("hexes", [1, 2, 3, 0, 5, 6, 7, 4]),
])
def test_node_and_cell_order_do_not_change_the_image(kind, order):
    d = demo_tets(6) if kind == "tets" else demo_hexes(6)
    key = "tetra" if kind == "tets" else "hexahedron"
    kw = dict(width=W, height=H, samples=48, small_elements="drop")
    base = hybridvr.render(UnstructuredMesh(d["points"], {key: d[key]}, point_data=d["point_data"]), **kw)
    renumbered = hybridvr.render(UnstructuredMesh(d["points"], {key: d[key][:, order]}, point_data=d["point_data"]),
                                 **kw)
    assert renumbered.stats["elements_skipped_degenerate"] == 0
    assert renumbered.rgba.tobytes() == base.rgba.tobytes()
    permutation = np.random.default_rng(0).permutation(len(d[key]))
    shuffled = hybridvr.render(UnstructuredMesh(d["points"], {key: d[key][permutation]}, point_data=d["point_data"]),
                               **kw)
    assert shuffled.rgba.tobytes() == base.rgba.tobytes()


def test_from_vtk_renders_like_the_constructor():
    d = demo_hexes(5)
    cells = d["hexahedron"]
    kw = dict(width=W, height=H, samples=40)
    a = hybridvr.render(UnstructuredMesh(d["points"], {"hexahedron": cells}, point_data=d["point_data"]), **kw)
    b = hybridvr.render(UnstructuredMesh.from_vtk(d["points"], cells.ravel(), np.arange(len(cells) + 1) * 8,
                                                  np.full(len(cells), 12), point_data=d["point_data"]), **kw)
    assert a.rgba.tobytes() == b.rgba.tobytes()


def test_memory_guard_defers_more_and_keeps_the_image():
    d = demo_tets(target_tets=20_000, seed=3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    kw = dict(width=96, height=96, samples=200)
    free = hybridvr.render(mesh, "density", max_memory="20GB", **kw)
    tight = hybridvr.render(mesh, "density", max_memory="2MB", **kw)
    assert free.stats["elements_sampled"] > 1000  # small elements go to stage 1 when memory allows
    assert tight.stats["ranks"][0]["stage1_threshold"] < free.stats["ranks"][0]["stage1_threshold"] == 100
    assert tight.stats["elements_deferred"] > free.stats["elements_deferred"]
    assert tight.stats["sample_store_peak_bytes"] < free.stats["sample_store_peak_bytes"]
    assert np.array_equal(tight.rgba, free.rgba)
    assert tight.stats["passes"] == -(-200 // hybridvr._core.STAGE3_WINDOW)


def test_memory_guard_skips_the_exact_count_when_a_sample_of_items_fits_easily(monkeypatch):
    import hybridvr._scheme as scheme

    d = demo_tets(target_tets=60_000, seed=3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    camera = Camera.fit(mesh.bounds)
    camera.zoom(0.3)  # the mesh covers a tenth of the image: stage 1 needs far less than a dense store
    kw = dict(width=96, height=96, samples=200, camera=camera)  # a dense store: 14.7 MB
    free = hybridvr.render(mesh, "density", max_memory="20GB", **kw)
    exact = scheme.stage1_threshold
    calls = []
    monkeypatch.setattr(scheme, "stage1_threshold", lambda *a: calls.append(a) or exact(*a))
    roomy = hybridvr.render(mesh, "density", max_memory="20MB", **kw)  # a 10 MB budget: stage 1 fits 4x over
    assert not calls and roomy.stats["ranks"][0]["stage1_threshold"] == 100
    assert np.array_equal(roomy.rgba, free.rgba)
    tight = hybridvr.render(mesh, "density", max_memory="1MB", **kw)
    assert calls and tight.stats["ranks"][0]["stage1_threshold"] < 100
    assert np.array_equal(tight.rgba, free.rgba)


@pytest.mark.parametrize("value", ["lots", -5, 0, "3XB", 1.5, True])
def test_bad_max_memory(value):
    with pytest.raises(InvalidParameterError, match=r"max_memory = .*, expected a positive number of bytes"):
        d = demo_tets(n=3)
        mesh = UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
        hybridvr.render(mesh, width=8, height=8, samples=8, max_memory=value)


def test_an_all_degenerate_mesh_is_a_clear_error():
    flat = hybridvr.UnstructuredMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 0]],
                                     {"tetra": [[0, 1, 2, 3], [0, 1, 2, 4]]}, point_data={"f": [0.0, 1, 2, 3, 4]})
    for comm in (None, SimulatedComm(2)):
        with pytest.raises(InvalidMeshError, match="every one of the 2 cells is degenerate"):
            hybridvr.render(flat, width=16, height=16, samples=16, comm=comm)


def test_more_than_100000_samples_need_force():
    d = demo_tets(3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    with pytest.raises(InvalidParameterError, match=r"samples = 100001, .*force=True"):
        hybridvr.render(mesh, width=2, height=2, samples=100_001)
    with pytest.raises(InvalidParameterError, match="force = 'yes'"):
        hybridvr.render(mesh, width=2, height=2, samples=10, force="yes")
    result = hybridvr.render(mesh, width=2, height=2, samples=100_001, force=True)
    assert result.stats["samples_stage1"] + result.stats["samples_stage3"] > 0


def test_default_camera_fits_the_data_into_a_tall_image():
    # The fitted camera honours the image aspect (Camera.fit(aspect=), as ParaView's Reset
    # Camera): in an image three times taller than wide, the square fit cut an opaque box
    # off left and right; the default camera leaves the first and last columns empty.
    mesh, tf = box_mesh(value=1.0), constant_tf(0.9, 0.1)
    tall = hybridvr.render(mesh, "c", transfer_function=tf, width=16, height=48, samples=24)
    assert tall.rgba[..., 3].max() > 0.5 and not tall.rgba[:, [0, -1], 3].any()
    assert tall.camera.distance == Camera.fit(mesh.bounds, aspect=16 / 48).distance
    square_fit = hybridvr.render(mesh, "c", transfer_function=tf, camera=Camera.fit(mesh.bounds), width=16,
                                 height=48, samples=24)
    assert square_fit.rgba[:, [0, -1], 3].any()
    wide = hybridvr.render(mesh, "c", transfer_function=tf, width=48, height=16, samples=24)
    assert wide.camera.distance == Camera.fit(mesh.bounds).distance  # wide images: the vertical fit, as before
