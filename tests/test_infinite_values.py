"""±inf in a field clamps to the transfer function's range end (DESIGN's clamping rule),
for node and cell data, every data kind and every sampler (hybridvr._sampled_fields
replaces each infinity by a finite stand-in beyond the range end before sampling).

References: the raster and direct samplers must give the bytes of the same data with
each ±inf replaced by ±1e12, a finite value far beyond the control points (so the
transfer function clamps it too, and every sample position is the same); the kernel
sampler must match its closed form (tests/test_closed_form.py's oracle, where a sample
any infinite point reaches takes the range end), and give node data the picture of the
cell data its elements average to. Before the stand-ins, an infinite node made its
cells' samples NaN (dropped, counted in samples_nan)."""
import numpy as np
import pytest

import hybridvr
from _design_oracle import composite, kernel_weight, sample_grid, segment_opacity
from hybridvr._sampled_fields import INFINITY_SPANS, infinity_stand_ins, replace_infinities
from hybridvr.demo import demo_curvilinear, demo_grid, demo_tets
from hybridvr.parallel import SimulatedComm
from test_closed_form import HEIGHT, ONE, SAMPLES, UNIT, WIDTH, _assert_close, _kernel_camera, _ramp_color, _tf

KW = dict(width=40, height=32, samples=48)
#: Control points inside the finite data's range (the demo fields lie in [0, 1]), so
#: that both ends clamp: values above 0.8 get the top colour and opacity, below 0.2 the bottom.
TF = hybridvr.TransferFunction(colors=[(0.2, (0.1, 0.2, 0.9)), (0.8, (0.95, 0.3, 0.1))],
                               opacity=[(0.2, 0.05), (0.8, 0.6)])
FAR = 1e12  # a finite stand-in far beyond the control points, for the reference pictures


def _tets():
    d = demo_tets(n=5)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


def _with_field(data, values, per_node):
    """`data` with field "f" = `values` (node or cell data) and nothing else."""
    point_data, cell_data = ({"f": values}, None) if per_node else (None, {"f": values})
    if isinstance(data, hybridvr.UnstructuredMesh):
        return hybridvr.UnstructuredMesh.from_vtk(data.points, data.connectivity, data.offsets, data.cell_types,
                                                  point_data=point_data, cell_data=cell_data)
    if isinstance(data, hybridvr.RectilinearGrid):
        return hybridvr.RectilinearGrid(*data.axes, point_data=point_data, cell_data=cell_data)
    return hybridvr.CurvilinearGrid(data.points, point_data=point_data, cell_data=cell_data)


DATA = {"tets": _tets, "grid": lambda: demo_grid(9), "curvilinear": lambda: demo_curvilinear((7, 6, 5))}
SAMPLERS = {"tets": ["raster", "kernel"], "grid": ["direct", "raster", "kernel"], "curvilinear": ["raster", "kernel"]}
CASES = [(kind, sampler) for kind in DATA for sampler in SAMPLERS[kind]]


def _field(data, per_node):
    """A field in [0, 1] of the data's nodes or cells, with +inf and -inf at a few of them."""
    base = data.field("density").values
    if not per_node:  # cells: a ramp in cell order, shaped as the node field is (grids: one less per axis)
        shape = (data.num_cells,) if base.ndim == 1 else tuple(n - 1 for n in base.shape)
        base = np.linspace(0.0, 1.0, data.num_cells).reshape(shape)
    values = np.array((base - base.min()) / (base.max() - base.min()), dtype=np.float64)
    flat = values.reshape(-1)
    rng = np.random.default_rng(7)
    chosen = rng.choice(flat.size, size=max(4, flat.size // 40), replace=False)
    flat[chosen[::2]], flat[chosen[1::2]] = np.inf, -np.inf
    return values


def _render(data, sampler, **kw):
    return hybridvr.render(data, "f", sampler=sampler, transfer_function=TF, **KW, **kw)


@pytest.mark.parametrize("per_node", [True, False], ids=["node", "cell"])
@pytest.mark.parametrize("kind, sampler", CASES)
def test_infinities_clamp_to_the_range_ends(kind, sampler, per_node):
    base = DATA[kind]()
    values = _field(base, per_node)
    before = values.copy()
    result = _render(_with_field(base, values, per_node), sampler)
    infinite = int(np.isinf(values).sum())
    assert np.array_equal(values, before, equal_nan=True)  # the caller's array is not modified
    assert result.stats["values_inf"] == infinite > 0
    assert result.stats["samples_nan"] == 0 and np.isfinite(result.rgba).all()
    if sampler == "kernel":  # see the closed-form and node-vs-cell tests below
        return
    far = np.where(np.isposinf(values), FAR, np.where(np.isneginf(values), -FAR, values))
    reference = _render(_with_field(base, far, per_node), sampler)
    assert reference.stats["values_inf"] == 0
    assert result.rgba.tobytes() == reference.rgba.tobytes()


@pytest.mark.parametrize("kind", list(DATA))
def test_kernel_node_infinities_give_the_cell_picture(kind):
    # The kernel sampler puts each element's node average at its centre: infinite node
    # values make it infinite, as the cell field of those averages is.
    base = DATA[kind]()
    values = _field(base, True)
    values[np.isneginf(values)] = 0.5  # one sign per element: +inf and -inf in one element have no average
    mesh = _with_field(base, values, True)
    pieces = mesh if isinstance(mesh, hybridvr.UnstructuredMesh) else mesh.to_unstructured()
    node_values = pieces.field("f").values  # in the unstructured mesh's node order
    per_cell = np.add.reduceat(node_values[pieces.connectivity], pieces.offsets[:-1]) / np.diff(pieces.offsets)
    cells = hybridvr.UnstructuredMesh.from_vtk(pieces.points, pieces.connectivity, pieces.offsets, pieces.cell_types,
                                               cell_data={"f": per_cell})
    node_result = _render(mesh, "kernel")
    cell_result = _render(cells, "kernel")
    assert node_result.stats["values_inf"] == int(np.isinf(values).sum()) > 0
    assert cell_result.stats["values_inf"] == int(np.isinf(per_cell).sum())
    assert node_result.stats["samples_nan"] == 0 and np.isfinite(node_result.rgba).all()
    # The finite cells' totals are kept relative to the field's range midpoint, which differs a little.
    assert np.abs(node_result.rgba - cell_result.rgba).max() <= 1e-5


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_kernel_points_with_an_infinite_point_follow_the_closed_form(sign, parallel):
    # Two overlapping points, one of them infinite: a sample it reaches takes the range
    # end's colour and opacity; a sample only the finite point reaches, that point's.
    camera = _kernel_camera(parallel)
    centers = np.array([ONE["centers"][0], (-0.45, 0.3, -0.1)])
    radii, values = [0.9, 0.6], [ONE["values"][0], sign * np.inf]
    near, far = camera.clipping_range
    points, segment, _ = sample_grid(camera, WIDTH, HEIGHT, SAMPLES, near, far)
    weights = np.stack([kernel_weight("paper", np.linalg.norm(points - c, axis=-1) / r)
                        for c, r in zip(centers, radii)])
    total = weights.sum(axis=0)
    value = np.where(weights[1] > 0, 1.0 if sign > 0 else 0.0, values[0])  # [0, 1]: the control points' span
    fade = np.minimum(1.0, total / (0.5 * kernel_weight("paper", 0.0)))
    opacity = 0.05 + 0.15 * value
    opacities = np.where(total > 0, segment_opacity(opacity * fade, segment[..., np.newaxis], UNIT), 0.0)
    want = composite(_ramp_color(value), opacities)
    cloud = hybridvr.PointCloud(centers, {"f": np.array(values)}, radius=np.array(radii))
    result = hybridvr.render(cloud, "f", camera=camera, transfer_function=_tf([(0.0, 0.05), (1.0, 0.2)]),
                             width=WIDTH, height=HEIGHT, samples=SAMPLES, kernel_min_radius=0)
    assert result.stats["values_inf"] == 1 and result.stats["samples_nan"] == 0
    assert (weights[1] > 0).any() and ((weights[0] > 0) & (weights[1] == 0)).any()
    _assert_close(result.rgba, want, (total > 0).sum(axis=-1).max())


def test_infinities_render_the_same_on_several_ranks():
    base = _tets()
    mesh = _with_field(base, _field(base, True), True)
    serial = _render(mesh, "raster")
    parallel = _render(mesh, "raster", comm=SimulatedComm(3))
    assert parallel.rgba.tobytes() == serial.rgba.tobytes()
    # Counted in each rank's piece: a node that pieces share counts in each of them.
    assert parallel.stats["values_inf"] == sum(r["values_inf"] for r in parallel.stats["ranks"])
    assert parallel.stats["values_inf"] >= serial.stats["values_inf"] > 0


def test_stand_ins_lie_far_beyond_the_range():
    low, high = infinity_stand_ins(-2.0, 3.0)
    assert (low, high) == (-2.0 - INFINITY_SPANS * 5.0, 3.0 + INFINITY_SPANS * 5.0)
    assert infinity_stand_ins(5.0, 5.0) == (5.0 - INFINITY_SPANS * 5.0, 5.0 + INFINITY_SPANS * 5.0)
    assert infinity_stand_ins(0.0, 0.0) == (-INFINITY_SPANS, INFINITY_SPANS)
    values = np.array([1.0, np.inf, np.nan, -np.inf, 2.0])
    replaced, count = replace_infinities(values, (low, high))
    assert count == 2 and replaced is not values
    assert np.array_equal(replaced, [1.0, high, np.nan, low, 2.0], equal_nan=True)
    finite = np.array([1.0, np.nan])
    assert replace_infinities(finite, (low, high)) == (finite, 0)
