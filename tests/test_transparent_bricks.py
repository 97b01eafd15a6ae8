"""Min-max skipping on the direct grid path (speed issue, part 2): bricks whose values
(every node their cells interpolate, ghost nodes included) all map to zero opacity are left
out before sampling. The picture must be the same bits as sampling them, in stage 1 and in
the fused stage 3, and no brick with a visible or NaN value may be left out."""
import numpy as np
import pytest

import hybridvr
from hybridvr import _core
from hybridvr.transfer import TransferFunction

W, H, S = 48, 40, 120
N = 40  # nodes per axis: bricks of 8 cells, 5 per axis


def field(nan_nodes=0):
    """A blob in a cube (x fastest: indexed [i, j, k]); most of the cube is far below it."""
    c = np.linspace(-1.0, 1.0, N)
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    values = np.exp(-((x - 0.2) ** 2 + (y + 0.1) ** 2 + z ** 2) / 0.18) + 0.05 * np.sin(3 * x) * np.cos(2 * y)
    if nan_nodes:
        values.ravel()[np.random.default_rng(5).choice(values.size, nan_nodes, replace=False)] = np.nan
    return values


def tables_for(values, zero_below=0.5):
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    tf = TransferFunction(colormap="viridis", opacity=[(lo, 0.0), (lo + zero_below * (hi - lo), 0.0), (hi, 0.8)],
                          unit_distance=0.05)
    return tf, tf.tables((lo, hi), (lo, hi))


def scene(values):
    c = np.linspace(-1.0, 1.0, N)
    grid = hybridvr.RectilinearGrid(c, c, c, point_data={"f": values})
    frame = hybridvr.Camera.fit(grid.bounds).azimuth(20).elevation(10).frame(grid.bounds, W, H, S)
    reference = np.array(grid.bounds[0::2])
    basis = np.ascontiguousarray(np.stack([frame.position - reference, frame.right, frame.up, frame.forward]))
    arrays = _core.GridArrays(*(a - r for a, r in zip(grid.axes, reference)), [values], [True], [True, True, True])
    return frame, basis, arrays


def render_core(values, tables, large, skip):
    """Stage 1, then stage 3 fused with compositing, as render() runs them on one rank."""
    frame, basis, arrays = scene(values)
    store = _core.SampleStore(W, H, S, 1)
    deferred, stats = _core.direct_stage1(store, arrays, frame.core, basis, large, tables.opacity_table,
                                          tables.opacity_domain, 0, skip_transparent=skip)
    options = _core.CompositeOptions(tables.core(), unit_distance=0.05)
    works = [_core.direct_work([arrays], [deferred], frame.core, basis)]
    rgba, composite_stats = _core.stage3_composite(works, store, frame.core, options)
    return rgba, stats, composite_stats, deferred


@pytest.mark.parametrize("large", [2**62, 4])  # every brick in stage 1; every brick deferred to stage 3
def test_skipping_transparent_bricks_keeps_the_picture_bits(large):
    values = field()
    _, tables = tables_for(values)
    plain, plain_stats, plain_composited, plain_deferred = render_core(values, tables, large, False)
    skipped, stats, composited, deferred = render_core(values, tables, large, True)
    np.testing.assert_array_equal(skipped.view(np.uint32), plain.view(np.uint32))
    assert plain[..., 3].max() > 0.1  # something shows
    assert plain_stats["elements_transparent"] == 0
    bricks = plain_stats["elements_sampled"] + plain_stats["elements_deferred"] + plain_stats["elements_culled"]
    assert bricks == 125
    assert 0.3 * bricks < stats["elements_transparent"] < bricks  # some skipped, not all
    # Transparent bricks are neither sampled nor deferred (nor sent to other ranks).
    assert stats["elements_sampled"] + stats["elements_deferred"] + stats["elements_transparent"] == \
        plain_stats["elements_sampled"] + plain_stats["elements_deferred"]
    assert len(deferred) < len(plain_deferred) or large == 2**62
    assert stats["samples_written"] < plain_stats["samples_written"] or large == 4
    assert composited["samples_composited"] < plain_composited["samples_composited"]


def test_a_brick_is_kept_when_only_its_far_face_nodes_show():
    """The nodes on a brick's far faces (shared with the next brick) are interpolated by
    its last cells: one visible value there keeps the brick."""
    values = np.zeros((N, N, N))
    values[0, 0, 0] = 1.0  # sets the range: the table's top
    _, tables = tables_for(values)
    values[8, 20, 20] = 1.0  # node 8 of x: brick 0's far face and brick 1's near face (and nothing else)
    frame, basis, arrays = scene(values)
    store = _core.SampleStore(W, H, S, 1)
    _, stats = _core.direct_stage1(store, arrays, frame.core, basis, 2**62, tables.opacity_table,
                                   tables.opacity_domain, 0, skip_transparent=True)
    # Bricks (0, 2, 2) and (1, 2, 2) keep the node at x = 8, and brick (0, 0, 0) the corner.
    assert stats["elements_transparent"] == 125 - 3


def test_bricks_with_nan_values_are_not_skipped():
    values = field(nan_nodes=40)
    _, tables = tables_for(values)
    plain, _, plain_composited, _ = render_core(values, tables, 2**62, False)
    skipped, stats, composited, _ = render_core(values, tables, 2**62, True)
    np.testing.assert_array_equal(skipped.view(np.uint32), plain.view(np.uint32))
    assert composited["samples_nan"] == plain_composited["samples_nan"] > 0


def test_render_skips_transparent_bricks_and_ranks_agree():
    values = field()
    tf, _ = tables_for(values)
    c = np.linspace(-1.0, 1.0, N)
    grid = hybridvr.RectilinearGrid(c, c, c, point_data={"f": values})
    kw = dict(transfer_function=tf, width=W, height=H, samples=S, sampler="direct")
    serial = hybridvr.render(grid, "f", **kw)
    assert serial.stats["elements_transparent"] > 0
    parallel = hybridvr.render(grid, "f", comm=hybridvr.parallel.SimulatedComm(3), **kw)
    np.testing.assert_array_equal(parallel.rgba.view(np.uint32), serial.rgba.view(np.uint32))
    # Each rank's piece has its own bricks, so the counts differ; some are skipped there too.
    assert parallel.stats["elements_transparent"] > 0


def test_a_visible_table_skips_nothing_and_the_opacity_channel_is_checked():
    values = field()
    _, tables = tables_for(values)
    frame, basis, arrays = scene(values)
    store = _core.SampleStore(W, H, S, 1)
    visible = np.full_like(tables.opacity_table, 0.01)
    _, stats = _core.direct_stage1(store, arrays, frame.core, basis, 2**62, visible, tables.opacity_domain, 0,
                                   skip_transparent=True)
    assert stats["elements_transparent"] == 0
    with pytest.raises(ValueError, match="opacity_channel 1 out of range"):
        _core.direct_stage1(store, arrays, frame.core, basis, 2**62, visible, tables.opacity_domain, 1)


def test_the_opacity_channel_decides_with_two_fields():
    """Colour from one field, opacity from another: bricks are skipped by the opacity
    field's values (where the colour field is visible everywhere), with the same bits."""
    opacity_values = field()
    colour_values = np.ascontiguousarray(opacity_values[::-1])  # visible where opacity is not, and vice versa
    _, tables = tables_for(opacity_values)
    frame, basis, _ = scene(opacity_values)
    c = np.linspace(-1.0, 1.0, N)
    reference = np.full(3, -1.0)
    arrays = _core.GridArrays(*(c - r for r in reference), [colour_values, opacity_values], [True, True],
                              [True, True, True])
    options = _core.CompositeOptions(tables.core(), unit_distance=0.05, opacity_channel=1)
    images, counts = [], []
    for skip in (False, True):
        store = _core.SampleStore(W, H, S, 2)
        deferred, stats = _core.direct_stage1(store, arrays, frame.core, basis, 2**62, tables.opacity_table,
                                              tables.opacity_domain, 1, skip_transparent=skip)
        rgba, _ = _core.stage3_composite([_core.direct_work([arrays], [deferred], frame.core, basis)], store,
                                         frame.core, options)
        images.append(rgba)
        counts.append(stats["elements_transparent"])
    np.testing.assert_array_equal(images[1].view(np.uint32), images[0].view(np.uint32))
    assert counts[0] == 0 and counts[1] > 0.3 * 125
