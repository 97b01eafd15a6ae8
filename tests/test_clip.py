"""Clip planes (hybridvr.clip, render(clip_planes=)): which samples are kept, against a
numpy oracle of DESIGN's ray formula; the cut against renders that drop the same samples
another way (background_depth, a shifted near plane, a mesh cut beforehand), for every
data kind and sampler, and with simulated ranks."""

import numpy as np
import pytest

import hybridvr
from hybridvr import Camera
from hybridvr.clip import box_planes, check_clip_planes, clip_slice_range
from hybridvr.demo import demo_curvilinear, demo_grid, demo_points, demo_tets
from hybridvr.errors import InvalidParameterError
from hybridvr.parallel import SimulatedComm


def _oracle_kept(frame, planes):
    """(H, W, S) bool: sample kept by every plane, positions from DESIGN "Sample grid G"
    (eye + unit direction x z_s / cos(theta); parallel: pixel origin + z_s forward)."""
    f, r, u = frame.forward, frame.right, frame.up
    x = 2 * (np.arange(frame.width) + 0.5) / frame.width - 1
    y = 1 - 2 * (np.arange(frame.height) + 0.5) / frame.height
    x, y = np.meshgrid(x, y)  # (H, W)
    z = frame.near + (np.arange(frame.samples) + 0.5) * frame.dz
    if frame.perspective:
        t = frame.tan_half
        d = f + (x * t * frame.aspect)[..., None] * r + (y * t)[..., None] * u
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        cos = d @ f
        p = frame.position + d[:, :, None, :] * (z[None, None, :] / cos[..., None])[..., None]
    else:
        s = frame.parallel_scale
        origin = frame.position + (x * s * frame.aspect)[..., None] * r + (y * s)[..., None] * u
        p = origin[:, :, None, :] + z[None, None, :, None] * f
    kept = np.ones(p.shape[:3], bool)
    for o, n in planes:
        kept &= (p - o) @ n >= 0
    return kept


def _as_mask(slice_range, samples):
    s = np.arange(samples)
    return (s >= slice_range[..., :1]) & (s < slice_range[..., 1:])


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_kept_slices_match_the_oracle(seed, parallel):
    rng = np.random.default_rng(seed)
    bounds = (-1, 1, -0.5, 1.5, -1, 0.7)
    camera = Camera.fit(bounds, direction=tuple(rng.normal(size=3)), aspect=1.3)
    if parallel:
        camera.parallel_projection = True
    frame = camera.frame(bounds, 26, 20, 40)
    planes = check_clip_planes([(rng.uniform(-0.6, 0.6, 3), rng.normal(size=3)) for _ in range(1 + seed % 3)])
    kept = _oracle_kept(frame, planes)
    assert kept.any() and not kept.all()
    np.testing.assert_array_equal(_as_mask(clip_slice_range(frame, planes), frame.samples), kept)


def test_rows_in_blocks_give_the_same_runs(monkeypatch):
    import hybridvr.clip

    bounds = (0, 2, 0, 1, 0, 1)
    frame = Camera.fit(bounds, direction=(-1, -0.3, -0.5)).frame(bounds, 23, 17, 30)
    planes = box_planes((0.5, 1.5, 0.2, 0.8, 0.1, 0.9))
    whole = clip_slice_range(frame, planes)
    monkeypatch.setattr(hybridvr.clip, "_CHUNK_PIXELS", 50)  # blocks of 2 rows, the last one shorter
    np.testing.assert_array_equal(clip_slice_range(frame, planes), whole)
    np.testing.assert_array_equal(_as_mask(whole, 30), _oracle_kept(frame, planes))


def test_a_box_keeps_what_is_inside_and_planes_can_keep_nothing():
    bounds = (0, 2, 0, 1, 0, 1)
    frame = Camera.fit(bounds, direction=(-1, -0.3, -0.5)).frame(bounds, 16, 16, 30)
    box = box_planes((0.5, 1.5, 0.2, 0.8, 0.1, 0.9))
    np.testing.assert_array_equal(_as_mask(clip_slice_range(frame, box), 30), _oracle_kept(frame, box))
    nothing = check_clip_planes([((1, 0, 0), (1, 0, 0)), ((0.5, 0, 0), (-1, 0, 0))])
    assert not _as_mask(clip_slice_range(frame, nothing), 30).any()
    assert clip_slice_range(frame, ()) is None


@pytest.mark.parametrize("parallel", [False, True])
def test_planes_through_samples_follow_the_test_at_each_sample(parallel):
    """A plane through a row of samples (crossings on integers, where rounding decides):
    the run of kept slices is what the test says sample by sample."""
    from hybridvr.clip import _signed

    bounds = (-1, 1, -1, 1, -1, 1)
    camera = Camera.fit(bounds, direction=(0.2, -1, -0.3))
    camera.parallel_projection = parallel
    frame = camera.frame(bounds, 18, 14, 32)
    planes = check_clip_planes([(frame.sample_points(3, 4, 10), frame.forward),
                                (frame.sample_points(9, 7, 20), -frame.forward),
                                (frame.sample_points(5, 5, 12), (1, 0, 0))])
    rotation = np.stack([frame.right, frame.up, frame.forward])
    h, w, s = np.meshgrid(np.arange(14), np.arange(18), np.arange(32), indexing="ij")
    kept = np.ones(h.shape, bool)
    for origin, normal in planes:
        kept &= _signed(frame, (frame.world_to_camera(origin), rotation @ normal), w, h, s) >= 0
    runs = clip_slice_range(frame, planes)
    np.testing.assert_array_equal(_as_mask(runs, 32), kept)
    assert np.abs(_as_mask(runs, 32) ^ _oracle_kept(frame, planes)).mean() < 0.05  # ties aside, the oracle's


def _data(kind):
    if kind == "unstructured":
        d = demo_tets(target_tets=3000)
        return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    return {"rectilinear": lambda: demo_grid(16), "curvilinear": lambda: demo_curvilinear((8, 12, 8)),
            "points": lambda: demo_points(4000)}[kind]()


KINDS_AND_SAMPLERS = [("unstructured", "raster"), ("unstructured", "kernel"), ("rectilinear", "direct"),
                      ("rectilinear", "raster"), ("rectilinear", "kernel"), ("curvilinear", "raster"),
                      ("points", "kernel")]


def _render(data, sampler, camera, **options):
    return hybridvr.render(data, camera=camera, sampler=sampler, width=24, height=20, samples=48, **options)


def _premultiplied(result):
    return result.rgba[..., :3] * result.rgba[..., 3:]


#: DESIGN "Determinism": the kernel sampler's sums are the same within 1/255 on
#: premultiplied colour (their order depends on how items are split), the others' exactly.
KERNEL_TOLERANCE = 1 / 255


@pytest.mark.parametrize("kind,sampler", KINDS_AND_SAMPLERS)
def test_a_plane_facing_away_cuts_like_the_background_depth(kind, sampler):
    """Under parallel projection a plane with normal -forward at depth d keeps z_s <= d,
    and background_depth = d keeps z_s < d: the same samples (d between slices)."""
    data = _data(kind)
    camera = Camera.fit(data.bounds, direction=(-1, -0.6, -0.4), aspect=24 / 20)
    camera.parallel_projection = True
    frame = camera.frame(data.bounds, 24, 20, 48)
    depth = frame.near + 20.37 * frame.dz
    plane = (frame.position + depth * frame.forward, -frame.forward)
    clipped = _render(data, sampler, camera, clip_planes=[plane])
    behind = _render(data, sampler, camera, background_depth=np.full((20, 24), depth))
    assert clipped.rgba.tobytes() == behind.rgba.tobytes()
    assert clipped.rgba.tobytes() != _render(data, sampler, camera).rgba.tobytes()


@pytest.mark.parametrize("kind,sampler", [ks for ks in KINDS_AND_SAMPLERS if ks[1] != "kernel"])
def test_a_plane_facing_forward_cuts_like_a_nearer_start(kind, sampler):
    """Normal +forward at a depth between slices k - 1 and k keeps slices >= k: the
    samples of a frame whose near plane is k slices further and that has k fewer."""
    data = _data(kind)
    camera = Camera.fit(data.bounds, direction=(-0.5, -1, -0.3), aspect=24 / 20)
    frame = camera.frame(data.bounds, 24, 20, 48)
    k = 17
    plane = (frame.position + (frame.near + k * frame.dz) * frame.forward, frame.forward)
    clipped = _render(data, sampler, camera, clip_planes=[plane])
    later = camera.copy()
    later.clipping_range = (frame.near + k * frame.dz, frame.far)
    shifted = hybridvr.render(data, camera=later, sampler=sampler, width=24, height=20, samples=48 - k)
    # Parallel to the slices in perspective too: z_s >= z_plane is the same test. The slice
    # depths are computed from another near plane: equal within rounding.
    # (The kernel sampler leaves out points whose centre is in front of the near plane:
    # no reference for it here, but the next test.)
    assert np.abs(_premultiplied(clipped) - _premultiplied(shifted)).max() < 2e-4
    assert np.abs(clipped.rgba - _render(data, sampler, camera).rgba).max() > 0.01


@pytest.mark.parametrize("kind,sampler", KINDS_AND_SAMPLERS)
def test_the_two_sides_of_a_plane_composite_to_the_whole(kind, sampler):
    """Front to back, the whole ray is its part in front of a plane over its part behind:
    C = C_front + (1 - A_front) C_back, A likewise (no early termination)."""
    data = _data(kind)
    camera = Camera.fit(data.bounds, direction=(-0.5, -1, -0.3), aspect=24 / 20)
    origin, normal = np.array([0.1, -0.05, 0.2]), np.array([0.3, 0.8, -0.5])
    minus, plus, whole = (_render(data, sampler, camera, early_termination=1.0, clip_planes=planes)
                          for planes in ([(origin, -normal)], [(origin, normal)], None))
    # A ray going along +normal meets the -normal side first.
    along = (whole.frame.ray_directions() @ normal > 0)[..., None]
    front, back = np.where(along, minus.rgba, plus.rgba), np.where(along, plus.rgba, minus.rgba)
    a_front = front[..., 3:]
    composed = front[..., :3] * a_front + (1 - a_front) * back[..., :3] * back[..., 3:]
    assert np.abs(composed - _premultiplied(whole)).max() < 1e-5
    np.testing.assert_allclose(a_front + (1 - a_front) * back[..., 3:], whole.rgba[..., 3:], atol=1e-5)
    assert minus.rgba[..., 3].max() > 0.05 and plus.rgba[..., 3].max() > 0.05


def test_a_plane_on_a_layer_of_faces_renders_like_the_mesh_cut_there():
    """A hex mesh cut at x = 0.25 (a layer of faces) keeps exactly the cells beyond it:
    the samples they write are those the clip keeps."""
    grid = demo_grid(9)  # nodes at -1 + k / 4
    mesh = grid.to_unstructured()
    centres = np.add.reduceat(mesh.points[mesh.connectivity], mesh.offsets[:-1], axis=0) / 8
    keep = np.flatnonzero(centres[:, 0] > 0.25)
    nodes, connectivity = np.unique(mesh.connectivity.reshape(-1, 8)[keep], return_inverse=True)
    cut = hybridvr.UnstructuredMesh(mesh.points[nodes], {"hexahedron": connectivity.reshape(-1, 8)},
                                    point_data={k: v[nodes] for k, v in mesh.point_data.items()})
    camera = Camera.fit(mesh.bounds, direction=(1, -0.7, -0.45), aspect=24 / 20)
    camera.clipping_range = (camera.distance - 2.0, camera.distance + 2.0)  # the same slices for both
    tf = hybridvr.TransferFunction(range=(0, 1), opacity_range=(0, 1), unit_distance=0.05)
    options = dict(camera=camera, transfer_function=tf, width=24, height=20, samples=64, sampler="raster")
    clipped = hybridvr.render(mesh, clip_planes=[((0.25, 0, 0), (1, 0, 0))], **options)
    precut = hybridvr.render(cut, **options)
    assert np.abs(clipped.rgba - precut.rgba).max() < 1e-5
    assert np.abs(clipped.rgba - hybridvr.render(mesh, **options).rgba).max() > 0.01


@pytest.mark.parametrize("kind,sampler", [("unstructured", "raster"), ("rectilinear", "direct"), ("points", "kernel")])
def test_simulated_ranks_give_the_same_bytes(kind, sampler):
    data = _data(kind)
    camera = Camera.fit(data.bounds, aspect=24 / 20)
    planes = [((0.1, 0, 0), (1, 0.3, 0.2)), ((0, 0, -0.3), (0.2, -0.1, -1))]
    serial = _render(data, sampler, camera, clip_planes=planes)
    for ranks in (2, 3):
        ranked = _render(data, sampler, camera, clip_planes=planes, comm=SimulatedComm(ranks))
        if sampler == "kernel":
            assert np.abs(_premultiplied(ranked) - _premultiplied(serial)).max() < KERNEL_TOLERANCE
        else:
            assert ranked.rgba.tobytes() == serial.rgba.tobytes()


@pytest.mark.parametrize("planes,message", [
    ("x", "expected a list of"),
    ([((0, 0), (1, 0, 0))], r"clip_planes\[0\]"),
    ([((0, 0, 0), (0, 0, 0))], r"clip_planes\[0\]: normal \(0.0, 0.0, 0.0\) is zero"),
    ([((0, 0, np.nan), (1, 0, 0))], "finite"),
])
def test_bad_planes(planes, message):
    with pytest.raises(InvalidParameterError, match=message):
        hybridvr.render(demo_grid(4), width=8, height=8, samples=4, clip_planes=planes)


@pytest.mark.parametrize("options,message", [
    ({"outline": (2, 0, 0)}, r"outline = \(2, 0, 0\): expected True or an \(r, g, b\) colour in \[0, 1\]"),
    ({"outline": "white"}, "outline = 'white'"),
    ({"interpolation": "cubic"}, "interpolation = 'cubic', expected one of 'linear', 'nearest'"),
])
def test_bad_outline_and_interpolation(options, message):
    with pytest.raises(InvalidParameterError, match=message):
        hybridvr.render(demo_grid(4), width=8, height=8, samples=4, **options)


def test_outline_colour_and_nearest_through_the_api():
    grid = demo_grid(6)
    red = hybridvr.render(grid, width=32, height=32, samples=16, outline=(1, 0, 0))
    drawn = red.lines
    assert drawn.any() and (red.background_image[drawn] == [1, 0, 0]).all()
    assert (red.background_image[~drawn] == 0).all()
    from hybridvr.nearest import dual_grid

    assert hybridvr.render(grid, width=16, height=16, samples=16, interpolation="nearest").rgba.tobytes() == \
        hybridvr.render(dual_grid(grid), width=16, height=16, samples=16).rgba.tobytes()
