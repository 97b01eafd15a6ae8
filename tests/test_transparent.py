"""Transfer-function-aware skipping (speed issue): elements whose values all map to zero
opacity are left out before sampling. The picture must be the same bits as sampling them,
in stage 1 and in the fused stage 3, and no element with a visible or NaN value may be left
out."""
import numpy as np
import pytest

import hybridvr
from hybridvr import _core
from hybridvr.demo import demo_tets
from hybridvr.transfer import TransferFunction

W, H, S = 48, 40, 120


def scene(nan_nodes=0):
    d = demo_tets(target_tets=6000, seed=3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    values = np.array(d["point_data"]["density"], dtype=np.float64)
    if nan_nodes:
        values[np.random.default_rng(5).choice(len(values), nan_nodes, replace=False)] = np.nan
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    # Zero opacity over the lower 60 % of the range: most elements are transparent.
    tf = TransferFunction(colormap="viridis", opacity=[(lo, 0.0), (lo + 0.6 * (hi - lo), 0.0), (hi, 0.8)],
                          unit_distance=0.05)
    tables = tf.tables((lo, hi), (lo, hi))
    bounds = mesh.bounds
    frame = hybridvr.Camera.fit(bounds).azimuth(20).elevation(10).frame(bounds, W, H, S)
    arrays = _core.MeshArrays(np.ascontiguousarray(frame.world_to_camera(mesh.points)), mesh.points,
                              mesh.connectivity, mesh.offsets, mesh.cell_types, [values], [True])
    return frame, tables, arrays, mesh.num_cells


def render_core(frame, tables, arrays, large, skip):
    """Stage 1, then stage 3 fused with compositing, as render() runs them on one rank."""
    store = _core.SampleStore(W, H, S, 1)
    deferred, stats, footprints = _core.rasterize_stage1(
        store, arrays, frame.core, large, False, tables.opacity_table, tables.opacity_domain, 0, 0,
        skip_transparent=skip)
    options = _core.CompositeOptions(tables.core(), unit_distance=0.05)
    works = [_core.raster_work(arrays, frame.core, deferred, footprints)]
    rgba, composite_stats = _core.stage3_composite(works, store, frame.core, options)
    return rgba, stats, composite_stats, deferred


@pytest.mark.parametrize("large", [100, 4])  # mostly stage 1; mostly deferred to stage 3
def test_skipping_transparent_elements_keeps_the_picture_bits(large):
    frame, tables, arrays, cells = scene()
    plain, plain_stats, plain_composited, plain_deferred = render_core(frame, tables, arrays, large, False)
    skipped, stats, composited, deferred = render_core(frame, tables, arrays, large, True)
    np.testing.assert_array_equal(skipped.view(np.uint32), plain.view(np.uint32))
    assert plain[..., 3].max() > 0.1  # something shows
    assert plain_stats["elements_transparent"] == 0
    assert stats["elements_transparent"] > 0.3 * cells
    # Transparent elements are neither sampled nor deferred (nor sent to other ranks).
    assert stats["elements_sampled"] + stats["elements_deferred"] + stats["elements_transparent"] == \
        plain_stats["elements_sampled"] + plain_stats["elements_deferred"]
    assert len(deferred) < len(plain_deferred) or large == 100
    assert stats["samples_written"] < plain_stats["samples_written"] or large == 4
    assert composited["samples_composited"] < plain_composited["samples_composited"]


def test_elements_with_nan_values_are_not_skipped():
    frame, tables, arrays, _ = scene(nan_nodes=40)
    plain, _, plain_composited, _ = render_core(frame, tables, arrays, 100, False)
    skipped, _, composited, _ = render_core(frame, tables, arrays, 100, True)
    np.testing.assert_array_equal(skipped.view(np.uint32), plain.view(np.uint32))
    assert composited["samples_nan"] == plain_composited["samples_nan"] > 0


def test_render_skips_transparent_elements_but_not_under_the_nearest_rule():
    d = demo_tets(target_tets=6000, seed=3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    lo, hi = mesh.field("density").values.min(), mesh.field("density").values.max()
    tf = TransferFunction(opacity=[(lo, 0.0), (lo + 0.6 * (hi - lo), 0.0), (hi, 0.8)])
    kw = dict(transfer_function=tf, width=W, height=H, samples=S)
    dropped = hybridvr.render(mesh, "density", **kw)
    assert dropped.stats["elements_transparent"] > 0
    nearest = hybridvr.render(mesh, "density", small_elements="nearest", **kw)
    assert nearest.stats["elements_transparent"] == 0  # the nearest rule must see every element
    parallel = hybridvr.render(mesh, "density", comm=hybridvr.parallel.SimulatedComm(3), **kw)
    np.testing.assert_array_equal(parallel.rgba.view(np.uint32), dropped.rgba.view(np.uint32))
    assert parallel.stats["elements_transparent"] == dropped.stats["elements_transparent"]


def test_a_fully_opaque_or_visible_table_skips_nothing():
    frame, tables, arrays, _ = scene()
    store = _core.SampleStore(W, H, S, 1)
    visible = np.full_like(tables.opacity_table, 0.01)
    _, stats, _ = _core.rasterize_stage1(store, arrays, frame.core, 100, False, visible, tables.opacity_domain, 0,
                                         0, skip_transparent=True)
    assert stats["elements_transparent"] == 0
