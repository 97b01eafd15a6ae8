"""One frame: scene pass -> stage 1 -> stage 3 -> composite, as PAPER's hybrid scheme
runs it in a single process (the distributed version plugs into the same stages)."""

from __future__ import annotations

import contextlib
import numbers
import time

import numpy as np

from . import _core, _validate
from .camera import MAX_IMAGE_SIZE, MAX_SAMPLES, Camera
from .errors import InvalidParameterError
from .mesh import UnstructuredMesh
from .result import RenderResult
from .transfer import TransferFunction, default_unit_distance

SAMPLERS = ("auto", "raster")
SMALL_ELEMENT_RULES = ("nearest", "drop")


@contextlib.contextmanager
def _threads(n):
    if n is None:
        yield
        return
    before = _core.get_max_threads()
    _core.set_num_threads(_validate.int_in_range(n, "threads", 1, 4096))
    try:
        yield
    finally:
        _core.set_num_threads(before)


class _Stopwatch(dict):
    """Seconds per named stage; tells `progress` (if any) when a stage starts."""

    def __init__(self, progress=None):
        super().__init__()
        self._progress = progress

    @contextlib.contextmanager
    def stage(self, name):
        if self._progress is not None:
            self._progress(name)
        start = time.perf_counter()
        try:
            yield
        finally:
            self[name] = self.get(name, 0.0) + time.perf_counter() - start


def _check_background(background, background_image, background_depth, width, height):
    background = _validate.color3(background, "background")
    if background_image is not None:
        image = _validate.real_array(background_image, "background_image", error=InvalidParameterError)
        if image.shape != (height, width, 3):
            raise InvalidParameterError(f"background_image: shape {image.shape}, expected ({height}, {width}, 3)")
        image = image / 255.0 if image.dtype == np.uint8 else image.astype(np.float64)
        if not np.all(np.isfinite(image)) or image.min() < 0 or image.max() > 1:
            raise InvalidParameterError("background_image: values must be finite and in [0, 1] (or uint8)")
        background_image = image
    if background_depth is not None:
        depth = _validate.real_array(background_depth, "background_depth", error=InvalidParameterError)
        if depth.shape != (height, width):
            raise InvalidParameterError(f"background_depth: shape {depth.shape}, expected ({height}, {width})")
        if np.isnan(depth).any():
            raise InvalidParameterError("background_depth: NaN depth; use inf where there is no geometry")
        background_depth = np.ascontiguousarray(depth, dtype=np.float64)
    return background, background_image, background_depth


def render(data, field=None, *, camera=None, transfer_function=None, width=1024, height=1024, samples=1000,
           sampler="auto", opacity_field=None, background=(0.0, 0.0, 0.0), background_image=None,
           background_depth=None, large_element_samples=100, small_elements="drop", early_termination=0.995,
           threads=None, progress=None):
    """Volume-render `data` into a ``width x height`` image with `samples` per ray.

    Parameters
    ----------
    data : UnstructuredMesh
        The data set.
    field : str, optional
        Colour field: ``"name"``, or ``"name:magnitude"`` / ``"name:x"`` of a vector
        field. Default: the first point field, else the first cell field.
    camera : Camera, optional
        Default: ``Camera.fit(data.bounds)``, near/far hugging the data.
    transfer_function : TransferFunction, optional
        Default: viridis over the colour field's range and a linear opacity ramp.
    width, height : int
        Image size in pixels (1..32768).
    samples : int
        Samples per ray S (1..100000): depth slices uniform between near and far.
    sampler : {'auto', 'raster'}
        ``'raster'`` is 3D rasterization (PAPER "Sampler 1"); ``'auto'`` picks it
        for unstructured meshes.
    opacity_field : str, optional
        Field that drives opacity (default: `field`).
    background : (3,) float in [0, 1]
        Colour under the volume in :meth:`RenderResult.image`.
    background_image : (H, W, 3) ndarray, optional
        Per-pixel background (float in [0, 1] or uint8), e.g. from a surface render.
    background_depth : (H, W) ndarray, optional
        Distance along each ray to opaque geometry (inf: none); samples at or
        beyond it are dropped.
    large_element_samples : int
        An element whose screen box holds more sample points than this is large:
        deferred from stage 1 to stage 3 (the paper's ``a``, default 100).
    small_elements : {'drop', 'nearest'}
        What an element that contains no sample point does: nothing (``'drop'``, the
        default), or write its centroid's nearest sample where no element wrote
        (highest opacity, then lowest element id wins). ``'drop'`` measured closer
        to a supersampled reference on both a fine watertight mesh and on isolated
        sub-sample features (benchmarks/small_elements.py, docs/architecture.md):
        the nearest rule gives a sub-sample element a whole sample's opacity.
    early_termination : float
        A ray stops once its opacity reaches this (default 0.995).
    threads : int, optional
        OpenMP threads (default: OMP_NUM_THREADS or all cores).
    progress : callable, optional
        Called with the name of each stage as it starts (e.g. for a spinner).

    Returns
    -------
    RenderResult

    Examples
    --------
    >>> import hybridvr
    >>> from hybridvr.demo import demo_tets
    >>> d = demo_tets(target_tets=3000)
    >>> mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    >>> result = hybridvr.render(mesh, "density", width=64, height=48, samples=64)
    >>> result.rgba.shape, result.image().dtype
    ((48, 64, 4), dtype('uint8'))
    """
    if not isinstance(data, UnstructuredMesh):
        raise InvalidParameterError(f"data: {type(data).__name__} is not a data kind hybridvr renders (UnstructuredMesh)")
    width = _validate.int_in_range(width, "width", 1, MAX_IMAGE_SIZE)
    height = _validate.int_in_range(height, "height", 1, MAX_IMAGE_SIZE)
    samples = _validate.int_in_range(samples, "samples", 1, MAX_SAMPLES)
    _validate.choice(sampler, "sampler", SAMPLERS)
    _validate.choice(small_elements, "small_elements", SMALL_ELEMENT_RULES)
    large_element_samples = _validate.int_in_range(large_element_samples, "large_element_samples", 0, 2**62)
    if isinstance(early_termination, bool) or not isinstance(early_termination, numbers.Real) \
            or not 0 < early_termination <= 1:
        raise InvalidParameterError(f"early_termination = {early_termination!r}, expected 0 < early_termination <= 1")
    if camera is not None and not isinstance(camera, Camera):
        raise InvalidParameterError(f"camera: {type(camera).__name__}, expected a hybridvr.Camera")
    tf = transfer_function if transfer_function is not None else TransferFunction()
    if not isinstance(tf, TransferFunction):
        raise InvalidParameterError(f"transfer_function: {type(tf).__name__}, expected a hybridvr.TransferFunction")
    background, background_image, background_depth = _check_background(
        background, background_image, background_depth, width, height)

    seconds = _Stopwatch(progress)
    with seconds.stage("scene"):
        color = data.field(field)
        opacity = color if opacity_field is None or opacity_field == color.name else data.field(opacity_field)
        channels = [color] if opacity is color else [color, opacity]
        tables = tf.tables(color.finite_range(), opacity.finite_range())
        bounds = data.bounds
        camera = camera if camera is not None else Camera.fit(bounds)
        frame = camera.frame(bounds, width, height, samples)
        unit_distance = tf.unit_distance if tf.unit_distance is not None else default_unit_distance(bounds)
        mesh_arrays = _core.MeshArrays(
            np.ascontiguousarray(frame.world_to_camera(data.points)), data.points, data.connectivity, data.offsets,
            data.cell_types, [c.values for c in channels], [c.per_node for c in channels])
        core_frame = frame.as_core_dict()
        store = _core.SampleStore(width, height, samples, len(channels))

    opacity_channel = len(channels) - 1
    with _threads(threads):
        with seconds.stage("stage1"):
            deferred, stats1 = _core.rasterize_stage1(
                store, mesh_arrays, core_frame, large_element_samples, small_elements == "nearest",
                tables.opacity_table, tables.opacity_domain, opacity_channel, 0)
        with seconds.stage("stage3"):
            all_tiles = np.arange(store.num_tiles, dtype=np.int32)
            wrote, stats3 = _core.rasterize_stage3(store, mesh_arrays, core_frame, deferred, all_tiles)
            if small_elements == "nearest":
                # A deferred element can still contain no sample (a sliver with a big box).
                _core.add_nearest_candidates(store, mesh_arrays, core_frame, deferred[wrote == 0],
                                             tables.opacity_table, tables.opacity_domain, opacity_channel, 0)
        with seconds.stage("composite"):
            nearest_filled = store.resolve_candidates()
            rgba, composite_stats = _core.composite(
                store, core_frame, tables.color_table, tables.color_domain, tables.opacity_table,
                tables.opacity_domain, 0, opacity_channel, unit_distance, float(early_termination),
                background_depth)

    stats = {
        "elements_sampled": stats1["elements_sampled"],
        "elements_deferred": stats1["elements_deferred"],
        "elements_skipped_degenerate": stats1["elements_skipped_degenerate"],
        "elements_culled": stats1["elements_culled"],
        "samples_stage1": stats1["samples_written"],
        "samples_stage3": stats3["samples_written"],
        "samples_nearest": nearest_filled,
        "samples_overlapping": stats1["overlapping_writes"] + stats3["overlapping_writes"],
        "kernel_updates": 0,
        "samples_sent": 0, "samples_received": 0, "elements_sent": 0, "elements_received": 0,
        "bytes_sent": 0, "bytes_received": 0,
        "sample_store_peak_bytes": store.peak_bytes,
        "passes": 1,
        "samples_nan": composite_stats["samples_nan"],
        "samples_composited": composite_stats["samples_composited"],
        "seconds": {"scene": seconds.get("scene", 0.0), "stage1": seconds.get("stage1", 0.0), "partition": 0.0,
                    "exchange": 0.0, "stage3": seconds.get("stage3", 0.0),
                    "composite": seconds.get("composite", 0.0), "collect": 0.0},
        "ranks": [],
        "imbalance": {"stage1": 1.0, "post_exchange": 1.0},
    }
    return RenderResult(rgba, stats, background=background, background_image=background_image,
                        frame=frame, camera=camera)
