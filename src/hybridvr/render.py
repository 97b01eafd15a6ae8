"""One frame of PAPER's hybrid scheme, for every rank a process plays: scene pass ->
stage 1 -> image partition -> exchange -> stage 3 + composite -> collect (``_render``,
one call each; the steps of one rank are in hybridvr._scheme, its sampler's in
hybridvr._pieces). The same code runs serially, on simulated ranks and under MPI."""

from __future__ import annotations

import contextlib
import numbers
import time
import warnings

import numpy as np

from . import _core, _validate
from ._kernel import WEIGHTS
from ._pieces import GridPiece, KernelPiece, MeshPiece
from ._sampled_fields import infinity_stand_ins
from ._image_partition import image_partition
from ._memory import parse_bytes, stage1_budget
from ._scheme import RankFrame, Scene, assemble, exchange, nearest_stage3
from ._stats import collect_stats
from .clip import check_clip_planes, clip_slice_range
from .nearest import INTERPOLATIONS, nearest_interpolation
from .overlay import check_line_color, outline_segments, with_lines
from .camera import MAX_FORCED_SAMPLES, MAX_IMAGE_SIZE, MAX_SAMPLES, Camera
from .errors import FieldError, InvalidMeshError, InvalidParameterError, TransferFunctionWarning
from .parallel import as_comm
from .curvilinear import CurvilinearGrid
from .mesh import UnstructuredMesh
from .points import PointCloud, nearest_distances
from .rectilinear import RectilinearGrid
from .result import RenderResult
from .transfer import TransferFunction, default_unit_distance, misses_the_data

SAMPLERS = ("auto", "raster", "direct", "kernel")
DATA_KINDS = (UnstructuredMesh, RectilinearGrid, CurvilinearGrid, PointCloud)
#: The sampler ``sampler="auto"`` picks for each data kind.
AUTO_SAMPLER = {UnstructuredMesh: "raster", RectilinearGrid: "direct", CurvilinearGrid: "raster", PointCloud: "kernel"}
#: Probes of the default point radius (nearest-neighbour spacing), drawn with this seed.
RADIUS_PROBES, RADIUS_SEED = 10_000, 0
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

    def __init__(self, progress=None, started=None):
        super().__init__()
        self._progress = progress
        self.started = time.perf_counter() if started is None else started  # for the "total"

    @contextlib.contextmanager
    def stage(self, name):
        if self._progress is not None:
            self._progress(name)
        start = time.perf_counter()
        try:
            yield
        finally:
            self[name] = self.get(name, 0.0) + time.perf_counter() - start


def _foreign_data(data):
    """VTK / PyVista objects and meshio meshes (or lists of them) as hybridvr data, by
    the readers' rules; found by duck typing, so neither package is imported here."""
    if isinstance(data, (list, tuple)):
        return type(data)(_foreign_data(piece) for piece in data)
    module = type(data).__module__ or ""
    if module.startswith(("vtkmodules", "pyvista")) or hasattr(data, "GetClassName"):
        from .io.vtkobjects import from_vtk

        return from_vtk(data)
    if module.startswith("meshio"):
        from .io.meshes import from_meshio

        return from_meshio(data)
    return data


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
           threads=None, progress=None, comm=None, kernel="paper", kernel_epsilon=0.1, kernel_min_radius=None,
           kernel_boundary_weight=0.5, max_memory=None, force=False, clip_planes=None, outline=None,
           interpolation="linear"):
    """Volume-render `data` into a ``width x height`` image with `samples` per ray.

    Parameters
    ----------
    data : UnstructuredMesh, RectilinearGrid, CurvilinearGrid or PointCloud
        The data set (or, with a multi-rank `comm`, this rank's piece of it). VTK and
        PyVista data objects and ``meshio.Mesh`` objects are converted first, as
        :func:`hybridvr.io.from_vtk` and :func:`hybridvr.io.from_meshio` do.
    field : str, optional
        Colour field: ``"name"``, or ``"name:magnitude"`` / ``"name:x"`` of a vector
        field. Default: the first point field, else the first cell field.
    camera : Camera, optional
        Default: ``Camera.fit(data.bounds, aspect=width / height)`` (the whole data
        in view, as ParaView's Reset Camera), near/far hugging the data.
    transfer_function : TransferFunction, optional
        Default: viridis over the colour field's range and a linear opacity ramp. One
        that misses the data (its range or opacity points outside the field's range, or
        an opacity of 0 or 1 over all of it) gets a
        :class:`~hybridvr.errors.TransferFunctionWarning` (see
        :func:`hybridvr.transfer.misses_the_data`); the picture is made all the same.
    width, height : int
        Image size in pixels (1..32768).
    samples : int
        Samples per ray S (1..100000): depth slices uniform between near and far.
    sampler : {'auto', 'raster', 'direct', 'kernel'}
        ``'raster'`` is 3D rasterization (PAPER "Sampler 1"; grids rasterize as
        hexahedra); ``'direct'`` samples a RectilinearGrid directly (cell lookup and
        trilinear interpolation, bricks of cells as the work items); ``'kernel'``
        spreads each point (or element centre) over the samples within its radius
        (PAPER "Sampler 2"). ``'auto'``: direct for rectilinear grids, raster for
        unstructured and curvilinear data, kernel for point clouds.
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
    kernel : {'paper', 'inverse_square', 'wendland'}
        Weight function of the kernel sampler (DESIGN "Kernel-based sampling"), of
        D = distance / R: ``1/(D + e) - 1/(1 + e)``, ``1/max(D, 0.05)^2 - 1`` or
        ``(1 - D)^4 (4 D + 1)``, zero for D >= 1.
    kernel_epsilon : float
        The paper weight's e (default 0.1).
    kernel_min_radius : float, optional
        Floor of every kernel radius in world units (0: none). Default: 1.5 sample
        spacings at the point's depth, so the smallest point still reaches a sample.
    kernel_boundary_weight : float
        A kernel sample's opacity is scaled by min(1, sum(w) / (this x w(0))), which
        fades the cloud's edge instead of ending it at a hard sphere (0 disables).
    max_memory : int or str, optional
        Memory budget per rank in bytes (or "4GB", "512MB"). Default: 80% of the
        available memory divided by the ranks on the node. Stage 3 samples and
        composites depth window by window and frees each window, so its store stays
        small; when stage 1's samples (an estimate from the items' footprints) would
        not fit half the budget, more items are deferred to stage 3 instead
        (``stats["ranks"][r]["stage1_threshold"]``).
    force : bool
        Allow more than 100000 samples per ray (up to 2**24). Off by default, as such
        counts are usually a typo and cost time and memory in proportion.
    clip_planes : list of (origin, normal), optional
        Each plane keeps the half-space its normal points into (VTK's volume-mapper
        clipping planes); several keep their intersection. The cut is exact at the
        samples: a sample at p is composited only if ``(p - origin) . normal >= 0`` for
        every plane (see :mod:`hybridvr.clip`), whatever the data kind, sampler or ranks.
    outline : bool or (3,) float in [0, 1], optional
        Draw the data's bounding box as lines (True: white, or this colour) with depth:
        an edge in front of the volume hides it, one behind it is seen through it (see
        :mod:`hybridvr.overlay`; the lines join `background_image`/`background_depth`).
    interpolation : {'linear', 'nearest'}
        ``'nearest'``: every sample takes the value of its nearest node (its cell's, for
        cell fields), never a blend, for label volumes (with
        :func:`hybridvr.categories.categorical_transfer_function`). For rectilinear grids'
        node fields and the cell fields of every kind; see :mod:`hybridvr.nearest`.
    comm : hybridvr.parallel.Comm, optional
        Ranks to render with (default :class:`~hybridvr.parallel.SerialComm`). With
        ``SimulatedComm(P)`` the data set is split into P pieces (``data.split(P)``) or
        may be given as a list of P pieces; the image does not depend on P.

    Returns
    -------
    RenderResult
        On the root rank (None on the others under MPI).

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
    started = time.perf_counter()
    data = _foreign_data(data)
    width = _validate.int_in_range(width, "width", 1, MAX_IMAGE_SIZE)
    height = _validate.int_in_range(height, "height", 1, MAX_IMAGE_SIZE)
    if not isinstance(force, (bool, np.bool_)):
        raise InvalidParameterError(f"force = {force!r}, expected True or False")
    if not force and isinstance(samples, (int, np.integer)) and MAX_SAMPLES < samples <= MAX_FORCED_SAMPLES:
        raise InvalidParameterError(f"samples = {samples}, expected 1 <= samples <= {MAX_SAMPLES} "
                                    "(force=True allows more)")
    samples = _validate.int_in_range(samples, "samples", 1, MAX_FORCED_SAMPLES if force else MAX_SAMPLES)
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
    kernel_options = _check_kernel(kernel, kernel_epsilon, kernel_min_radius, kernel_boundary_weight)
    max_memory = parse_bytes(max_memory, "max_memory") if max_memory is not None else None
    background, background_image, background_depth = _check_background(
        background, background_image, background_depth, width, height)
    clip_planes = check_clip_planes(clip_planes)
    _validate.choice(interpolation, "interpolation", INTERPOLATIONS)
    if interpolation == "nearest":
        data = nearest_interpolation(data, field, opacity_field)
    outline = check_line_color(outline, "outline")

    comm = as_comm(comm)
    with comm.failures_end_the_job():
        return _render(data, comm, sampler=sampler, field=field, camera=camera, tf=tf, width=width, height=height, samples=samples,
                       opacity_field=opacity_field, background=background, background_image=background_image,
                       background_depth=background_depth, large_element_samples=large_element_samples,
                       small_elements=small_elements, early_termination=early_termination, threads=threads,
                       progress=progress, kernel_options=kernel_options, max_memory=max_memory,
                       clip_planes=clip_planes, outline=outline, started=started)


def _render(data, comm, *, sampler, field, camera, tf, width, height, samples, opacity_field, background, background_image,
            background_depth, large_element_samples, small_elements, early_termination, threads, progress,
            kernel_options, max_memory, clip_planes=(), outline=None, started=None):
    pieces, piece_sampler = _local_pieces(data, comm, sampler)
    seconds = _Stopwatch(progress, started)
    with seconds.stage("scene"):
        scene, first_ids, camera = _scene_pass(
            comm, pieces, field=field, opacity_field=opacity_field, tf=tf, camera=camera, width=width,
            height=height, samples=samples, large_element_samples=large_element_samples, piece_sampler=piece_sampler,
            kernel_options=kernel_options,
            nearest=small_elements == "nearest", early_termination=float(early_termination),
            background_depth=background_depth, clip_planes=clip_planes, outline=outline,
            background_image=background_image, background=background)
        background_image = scene.background_image
        ranks = [RankFrame(r, piece, scene, first_ids[r]) for r, piece in zip(comm.local_ranks, pieces)]

    with _threads(threads):
        with seconds.stage("stage1"):
            budget = stage1_budget(max_memory, len(ranks), width, height, samples, ranks[0].store.channels)
            for rank in ranks:
                rank.stage1(budget)
        with seconds.stage("partition"):
            owner_of_unit, own_units = image_partition(comm, ranks)
        with seconds.stage("exchange"):
            exchange(comm, ranks, owner_of_unit)
        if scene.fused:
            # Stage 3 fused with compositing: depth window by window, rays that are
            # done are not sampled further (the seconds go to "stage3").
            with seconds.stage("stage3"):
                blocks = [rank.stage3_and_composite(own_units[rank.rank]) for rank in ranks]
        else:  # the nearest rule: whole tiles (image_units), sampled, then composited
            with seconds.stage("stage3"):
                nearest_stage3(comm, ranks, own_units, owner_of_unit)
            with seconds.stage("composite"):
                blocks = [rank.composite(own_units[rank.rank]) for rank in ranks]
        with seconds.stage("collect"):
            gathered = comm.gather(blocks, root=0)
            units = ranks[0].units
            rgba = assemble(gathered, height, width, units.units_x, units.size) if comm.is_root() else None

    # Stage 3 fused with compositing goes through the store in depth windows (passes).
    passes = -(-samples // _core.STAGE3_WINDOW) if scene.fused else 1
    stats = collect_stats(comm, ranks, seconds, passes)
    nothing = stats["samples_stage1"] + stats["samples_stage3"] + stats["samples_nearest"] == 0
    if nothing and stats["elements_skipped_degenerate"]:  # the same on every rank (gathered): all raise
        total = comm.allreduce([piece.num_cells for piece in pieces], "sum")
        if stats["elements_skipped_degenerate"] >= total:
            raise InvalidMeshError(f"every one of the {total} cells is degenerate (zero volume: coplanar, "
                                   "collinear or repeated nodes), so there is nothing to render")
    if rgba is None:
        return None
    return RenderResult(rgba, stats, background=background, background_image=background_image,
                        frame=scene.frame, camera=camera, lines=scene.lines)


def _local_pieces(data, comm, sampler):
    """The pieces this process renders, one per local rank, ready for `sampler`
    (resolved from "auto"), and the piece-sampler class that samples them."""
    if isinstance(data, (list, tuple)):
        if len(data) != comm.size or not data or not all(type(p) is type(data[0]) for p in data):
            raise InvalidParameterError(
                f"data: a list of {len(data)} pieces for {comm.size} ranks; expected one piece per rank, all of one kind")
        kind, pieces = type(data[0]), [data[r] for r in comm.local_ranks]
    else:
        kind = type(data)
        if len(comm.local_ranks) == comm.size and comm.size > 1:  # the whole data set here: split it
            pieces = data.split(comm.size) if kind in DATA_KINDS else None
        else:  # serial, or under MPI each rank passes its own piece
            pieces = [data]
    if kind not in DATA_KINDS:
        names = ", ".join(k.__name__ for k in DATA_KINDS)
        raise InvalidParameterError(f"data: {kind.__name__} is not a data kind hybridvr renders ({names})")
    sampler = AUTO_SAMPLER[kind] if sampler == "auto" else sampler
    if sampler == "direct":
        if kind is not RectilinearGrid:
            raise InvalidParameterError(f"sampler='direct' samples RectilinearGrid data only, not {kind.__name__}; "
                                        "use sampler='raster' or 'auto'")
        return pieces, GridPiece
    if kind is PointCloud:
        if sampler != "kernel":
            raise InvalidParameterError(f"sampler={sampler!r} cannot sample a PointCloud (points have no cells); "
                                        "use sampler='kernel' or 'auto'")
        return pieces, KernelPiece
    # Grids are sampled as hexahedra, through the same code (a split may already have
    # made unstructured pieces of them).
    pieces = [p if isinstance(p, UnstructuredMesh) else p.to_unstructured() for p in pieces]
    return pieces, KernelPiece if sampler == "kernel" else MeshPiece


def _finite_range_of(values):
    """(min, max) over the finite values ((inf, -inf) if none), without copying when
    every value is finite (grids can be large)."""
    finite = np.isfinite(values)
    if finite.all():
        return (float(values.min()), float(values.max())) if values.size else (np.inf, -np.inf)
    values = values[finite]
    return (float(values.min()), float(values.max())) if values.size else (np.inf, -np.inf)


def _scene_pass(comm, pieces, *, field, opacity_field, tf, camera, width, height, samples, kernel_options,
                clip_planes=(), outline=None, background_image=None, background=(0.0, 0.0, 0.0), **options):
    """Everything data-dependent, reduced over all pieces before sampling (DESIGN
    "Determinism"): bounds, field ranges, element ids, camera, near/far, unit distance."""
    color = pieces[0].field(field)
    color_spec = color.name
    opacity_spec = color_spec if opacity_field is None or opacity_field == color_spec else opacity_field
    specs = (color_spec,) if opacity_spec == color_spec else (color_spec, opacity_spec)
    ranges = []
    for spec in specs:
        lows, highs = zip(*(_finite_range_of(piece.field(spec).values) for piece in pieces))
        lo, hi = comm.allreduce(list(lows), "min"), comm.allreduce(list(highs), "max")
        if lo > hi:
            total = comm.allreduce([piece.field(spec).values.size for piece in pieces], "sum")
            raise FieldError(f"field {spec!r}: no finite value in {total} values")
        ranges.append((lo, hi))
    piece_bounds = [np.array(piece.bounds) for piece in pieces]  # once: a pass over every coordinate
    lows = comm.allreduce([b[0::2] for b in piece_bounds], "min")
    highs = comm.allreduce([b[1::2] for b in piece_bounds], "max")
    bounds = tuple(float(v) for pair in zip(lows, highs) for v in pair)
    counts = comm.allgather([piece.num_cells for piece in pieces])
    first_ids = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    camera = camera if camera is not None else Camera.fit(bounds, aspect=width / height)
    frame = camera.frame(bounds, width, height, samples, force=True)  # samples checked by render
    if outline is not None:  # the box's lines join the background image and depth
        background_image, options["background_depth"], drawn = with_lines(
            frame, outline_segments(bounds), outline, background_image=background_image,
            background_depth=options["background_depth"], background=background)
    tables = tf.tables(ranges[0], ranges[-1])
    if comm.is_root():  # the ranges are global: one warning per job, not per rank
        for message in misses_the_data(tf, ranges[0], ranges[-1], field=color_spec, opacity_field=opacity_spec):
            warnings.warn(message, TransferFunctionWarning, stacklevel=4)  # at the caller of render()
    unit_distance = tf.unit_distance if tf.unit_distance is not None else default_unit_distance(bounds)
    reference = np.asarray(lows, dtype=np.float64)
    world_basis = np.ascontiguousarray(np.stack([frame.position - reference, frame.right, frame.up, frame.forward]))
    kernel = None
    if options["piece_sampler"] is KernelPiece:
        kernel = dict(kernel_options, offsets=tuple(0.5 * (lo + hi) for lo, hi in ranges))
        if isinstance(pieces[0], PointCloud):
            kernel["point_radius"] = _default_point_radius(comm, pieces, first_ids)
    scene = Scene(frame=frame, core_frame=frame.core, tables=tables, unit_distance=unit_distance,
                  field_specs=specs, bounds=bounds, reference=reference, world_basis=world_basis, kernel=kernel,
                  infinity_stand_ins=tuple(infinity_stand_ins(lo, hi) for lo, hi in ranges),
                  slice_range=clip_slice_range(frame, clip_planes), background_image=background_image,
                  lines=None if outline is None else drawn, **options)
    return scene, first_ids, camera


def _check_kernel(kernel, epsilon, min_radius, boundary_weight):
    """The kernel sampler's settings, checked, as the core takes them."""
    _validate.choice(kernel, "kernel", WEIGHTS)

    def real(value, name, positive):
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and np.isfinite(value) \
            and (value > 0 if positive else value >= 0)
        if not ok:
            raise InvalidParameterError(f"{name} = {value!r}, expected a finite number {'>' if positive else '>='} 0")
        return float(value)

    epsilon = real(epsilon, "kernel_epsilon", True)
    min_radius = -1.0 if min_radius is None else real(min_radius, "kernel_min_radius", False)
    boundary_weight = real(boundary_weight, "kernel_boundary_weight", False)
    return {"kernel": kernel, "epsilon": epsilon, "min_radius": min_radius,
            "fade_weight": boundary_weight * _core.kernel_weight_at_zero(kernel, epsilon)}


def _default_point_radius(comm, pieces, first_ids):
    """radius_factor x the mean nearest-neighbour distance of RADIUS_PROBES points drawn
    by global index, each distance min-reduced over every rank's piece: the same value
    for any number of ranks (DESIGN "Determinism"). None if every piece has a radius."""
    if not comm.allreduce([piece.radius is None for piece in pieces], "or"):
        return None
    sizes = comm.allgather([piece.num_points for piece in pieces])
    total = int(np.sum(sizes))
    if total < 2:
        raise InvalidMeshError("positions: a single point has no neighbour to estimate a radius from; give radius=",
                               array="positions")
    probes = np.arange(total) if total <= RADIUS_PROBES else \
        np.sort(np.random.default_rng(RADIUS_SEED).choice(total, RADIUS_PROBES, replace=False))
    local = [probes[(probes >= first_ids[r]) & (probes < first_ids[r] + piece.num_points)] - first_ids[r]
             for r, piece in zip(comm.local_ranks, pieces)]
    positions = np.concatenate(comm.allgather([piece.positions[i] for piece, i in zip(pieces, local)]))
    distances = []
    for r, piece in zip(comm.local_ranks, pieces):
        exclude = np.full(len(probes), -1, dtype=np.int64)
        mine = (probes >= first_ids[r]) & (probes < first_ids[r] + piece.num_points)
        exclude[mine] = probes[mine] - first_ids[r]
        distances.append(nearest_distances(piece.positions, positions, exclude=exclude))
    nearest = comm.allreduce(distances, "min")
    mean = float(nearest[np.isfinite(nearest)].mean())
    if not mean > 0:
        raise InvalidMeshError(f"positions: the {len(probes)} probed points all coincide with another point "
                               "(mean nearest distance 0); give radius=", array="positions")
    return pieces[0].radius_factor * mean
