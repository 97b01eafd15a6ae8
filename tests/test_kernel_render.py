"""The kernel sampler through hybridvr.render: point clouds, meshes, rank and thread
independence, the global radius estimate, and sampler choice per data kind."""
import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_points, demo_tets
from hybridvr.errors import InvalidParameterError
from hybridvr.parallel import SimulatedComm
from hybridvr.points import nearest_distances


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return np.inf if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def premultiplied(rgba):
    return rgba[..., :3] * rgba[..., 3:]


@pytest.fixture(scope="module")
def cloud():
    return demo_points(20_000, seed=3)


@pytest.fixture(scope="module")
def fine_tets():
    d = demo_tets(target_tets=60_000, seed=1)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


def test_kernel_image_of_a_fine_mesh_matches_the_raster_image(fine_tets):
    kw = dict(width=96, height=96, samples=120)
    kernel = hybridvr.render(fine_tets, "density", sampler="kernel", **kw)
    raster = hybridvr.render(fine_tets, "density", sampler="raster", **kw)
    assert kernel.stats["kernel_updates"] > 0 and raster.stats["kernel_updates"] == 0
    # Different samplers, so a PSNR: measured 36.8 dB. The kernel's opacity per unit
    # length off by 30 % gives 33.5 dB, twice it 29.5 dB; 35 dB catches both. (A halved
    # boundary fade costs only 0.3 dB here: tests/test_closed_form.py catches that.)
    assert psnr(kernel.image(), raster.image()) >= 35


@pytest.mark.parametrize("ranks", [2, 5])
def test_kernel_image_does_not_depend_on_ranks_beyond_1_over_255(cloud, ranks):
    kw = dict(width=64, height=64, samples=64, large_element_samples=50)
    one = hybridvr.render(cloud, "density", **kw)
    many = hybridvr.render(cloud, "density", comm=SimulatedComm(ranks), **kw)
    assert many.stats["elements_sent"] + many.stats["samples_sent"] > 0
    assert np.abs(premultiplied(one.rgba) - premultiplied(many.rgba)).max() <= 1 / 255


def test_kernel_image_does_not_depend_on_threads(cloud):
    images = [hybridvr.render(cloud, "density", width=64, height=48, samples=64, threads=t).rgba for t in (1, 2)]
    assert np.abs(premultiplied(images[0]) - premultiplied(images[1])).max() <= 1 / 255


def test_default_radius_is_global_and_matches_brute_force():
    rng = np.random.default_rng(5)
    positions = rng.uniform(-1, 1, (600, 3))
    cloud = hybridvr.PointCloud(positions, {"f": positions[:, 0]})
    # Brute force over every point (fewer points than probes: every point is a probe).
    d = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    expected = cloud.radius_factor * d.min(axis=1).mean()
    np.testing.assert_allclose(cloud.estimate_radius(), expected, rtol=1e-12)
    np.testing.assert_allclose(nearest_distances(positions, positions, exclude=np.arange(600)), d.min(axis=1))
    # Split over ranks, each rank sees only its piece, yet the picture is the same.
    kw = dict(width=40, height=40, samples=40)
    one = hybridvr.render(cloud, "f", **kw)
    many = hybridvr.render(cloud, "f", comm=SimulatedComm(4), **kw)
    assert np.abs(premultiplied(one.rgba) - premultiplied(many.rgba)).max() <= 1 / 255
    explicit = hybridvr.render(hybridvr.PointCloud(positions, {"f": positions[:, 0]}, radius=expected), "f", **kw)
    assert np.array_equal(one.rgba, explicit.rgba)


def test_per_point_radius_and_min_radius(cloud):
    kw = dict(width=48, height=48, samples=48)
    small = hybridvr.PointCloud(cloud.positions, cloud.point_data, radius=1e-6)
    floored = hybridvr.render(small, "density", **kw)
    bare = hybridvr.render(small, "density", kernel_min_radius=0, **kw)
    # The default floor lets sub-sample points reach samples; without it they vanish.
    assert floored.stats["kernel_updates"] > 10 * max(1, bare.stats["kernel_updates"])


@pytest.mark.parametrize("kernel", ["paper", "inverse_square", "wendland"])
def test_each_weight_renders(cloud, kernel):
    result = hybridvr.render(cloud, "density", kernel=kernel, width=32, height=32, samples=32)
    assert result.rgba[..., 3].max() > 0


def test_boundary_fade_lowers_opacity_at_the_edge(cloud):
    kw = dict(width=48, height=48, samples=48)
    faded = hybridvr.render(cloud, "density", **kw)
    hard = hybridvr.render(cloud, "density", kernel_boundary_weight=0, **kw)
    assert faded.rgba[..., 3].sum() < hard.rgba[..., 3].sum()


def test_auto_sampler_per_kind(cloud):
    grid = hybridvr.RectilinearGrid.uniform((5, 5, 5), point_data={"f": np.arange(125.0)})
    assert hybridvr.render(cloud, width=8, height=8, samples=8).stats["kernel_updates"] > 0
    assert hybridvr.render(grid, width=8, height=8, samples=8).stats["kernel_updates"] == 0
    assert hybridvr.render(grid, width=8, height=8, samples=8, sampler="kernel").stats["kernel_updates"] > 0


@pytest.mark.parametrize("sampler", ["raster", "direct"])
def test_cell_samplers_reject_point_clouds(cloud, sampler):
    with pytest.raises(InvalidParameterError, match=f"sampler='{sampler}' "):
        hybridvr.render(cloud, width=8, height=8, samples=8, sampler=sampler)


@pytest.mark.parametrize("kw, message", [
    (dict(kernel="gauss"), r"kernel = 'gauss', expected one of 'paper'"),
    (dict(kernel_epsilon=0), r"kernel_epsilon = 0, expected a finite number > 0"),
    (dict(kernel_min_radius=-1.0), r"kernel_min_radius = -1.0, expected a finite number >= 0"),
    (dict(kernel_boundary_weight=float("nan")), r"kernel_boundary_weight = nan"),
])
def test_bad_kernel_parameters(cloud, kw, message):
    with pytest.raises(InvalidParameterError, match=message):
        hybridvr.render(cloud, width=8, height=8, samples=8, **kw)


def test_curvilinear_split_into_more_ranks_than_layers():
    from hybridvr.demo import demo_curvilinear

    grid = demo_curvilinear((3, 9, 5))
    kw = dict(width=32, height=32, samples=32)
    one = hybridvr.render(grid, "density", **kw)
    many = hybridvr.render(grid, "density", comm=SimulatedComm(5), **kw)  # 2 cell layers: unstructured pieces
    assert np.array_equal(one.rgba, many.rgba)
