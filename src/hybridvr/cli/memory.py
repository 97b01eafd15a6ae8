"""The memory a render needs: the estimate ``hybridvr info`` prints and ``render`` checks
before it starts (it refuses, in one line, when the estimate exceeds what is available).

The estimate is of what a render adds to the process that holds the data (the picture,
the renderer's per-element arrays and copies of the field, the sample store), with
per-pixel and per-element costs measured on the demo data sets (serial renders,
``ru_maxrss`` of the process; tests/test_cli_memory.py checks it against measured peaks):

- the picture: :data:`IMAGE_BYTES_PER_PIXEL` (the composited tiles, the assembled float32
  RGBA, the 8-bit image and its encoding);
- per element: :data:`CELL_BYTES` per cell of a mesh (footprints, classification, work
  lists) and :data:`NODE_BYTES` per node (camera and world coordinates); a point cloud's
  :data:`POINT_BYTES` per point; a grid sampled directly, its bricks (negligible);
- the field as float64, and the hexahedra of a rasterized grid;
- the sample store: stage 1 writes the small elements' samples (about half the data's
  screen box, at :data:`~hybridvr._memory.STORE_BYTES_PER_SAMPLE` per sample and channel),
  capped by stage 1's budget (it defers to stage 3 beyond it); stage 3 samples tile by tile
  in depth windows, which is negligible.
"""

from __future__ import annotations

import resource

from .. import errors

#: Bytes per pixel of the picture (measured: 115 at 2048 x 2048, serial, written as PNG).
IMAGE_BYTES_PER_PIXEL = 120
#: Bytes per cell of a rasterized mesh (measured: about 108 for a million tets) and per node.
CELL_BYTES = 110
NODE_BYTES = 48
#: Bytes per point of a point cloud (kernel points, radii, the k-d tree of the radius estimate).
POINT_BYTES = 100
#: The fraction of its screen box (pixels x slices) that a data set fills.
BOX_FILL = 0.5


def _bytes(n):
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def process_bytes():
    """(resident bytes of this process now, its peak so far)."""
    try:
        with open("/proc/self/statm") as f:
            now = int(f.read().split()[1]) * resource.getpagesize()
    except (OSError, IndexError, ValueError):
        now = 0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    return now, max(now, peak)


def _screen_box(data, width, height, samples, camera):
    """(pixels, slices) of the data's bounding box on the screen, clipped to the frame."""
    import itertools

    import numpy as np

    from ..camera import Camera

    bounds = data.bounds
    camera = camera if camera is not None else Camera.fit(bounds, aspect=width / height)
    frame = camera.frame(bounds, width, height, samples, force=True)
    corners = np.array(list(itertools.product(bounds[0:2], bounds[2:4], bounds[4:6])), dtype=np.float64)
    camera_points = frame.world_to_camera(corners)
    if frame.perspective and (camera_points[:, 2] <= 0).any():  # the camera is inside the box: all of it
        return width * height, samples
    screen = frame.camera_to_screen(camera_points)
    x0, x1 = np.clip([screen[:, 0].min(), screen[:, 0].max() + 1], 0, width)
    y0, y1 = np.clip([screen[:, 1].min(), screen[:, 1].max() + 1], 0, height)
    d0, d1 = np.clip([screen[:, 2].min(), screen[:, 2].max() + 1], 0, samples)
    return float((x1 - x0) * (y1 - y0)), float(d1 - d0)


def render_estimate(data, width, height, samples, *, sampler="auto", camera=None, large_element_samples=100,
                    max_memory=None, ranks=1):
    """The bytes a render of `data` adds to the process that holds it, as a dict of parts
    (``image``, ``elements``, ``copies``, ``store``, ``total``) and the ``sampler``.

    Examples
    --------
    >>> import hybridvr
    >>> grid = hybridvr.RectilinearGrid.uniform((9, 9, 9), point_data={"f": range(729)})
    >>> estimate = render_estimate(grid, 1000, 500, 100)
    >>> estimate["image"] == 1000 * 500 * IMAGE_BYTES_PER_PIXEL, estimate["sampler"]
    (True, 'direct')
    """
    import numpy as np

    from .._memory import STORE_BYTES_PER_SAMPLE, stage1_budget
    from ..curvilinear import CurvilinearGrid
    from ..points import PointCloud
    from ..rectilinear import RectilinearGrid
    from ..render import AUTO_SAMPLER

    sampler = AUTO_SAMPLER[type(data)] if sampler == "auto" else sampler
    channels = 1 + (sampler == "kernel")
    image = width * height * IMAGE_BYTES_PER_PIXEL
    hexahedra = isinstance(data, CurvilinearGrid) or (isinstance(data, RectilinearGrid) and sampler != "direct")
    cell_data = getattr(data, "cell_data", {})
    values = data.num_cells if not data.point_data and cell_data else data.num_points
    copies = 8 * values
    if hexahedra:  # points, connectivity, offsets, types, and the fields flattened
        fields = sum(int(np.asarray(v).nbytes) for v in (*data.point_data.values(), *cell_data.values()))
        copies += data.num_points * 24 + data.num_cells * (8 * 8 + 8 + 1) + fields
    if isinstance(data, PointCloud):
        items, elements = data.num_points, data.num_points * POINT_BYTES
    elif isinstance(data, RectilinearGrid) and sampler == "direct":
        items, elements = max(1, data.num_cells // 16**3), 0  # bricks of cells
    else:
        items, elements = data.num_cells, data.num_cells * CELL_BYTES + data.num_points * NODE_BYTES
    pixels, slices = _screen_box(data, width, height, samples, camera)
    filled = BOX_FILL * pixels * slices
    store = 0.0
    if items and filled / items <= large_element_samples:  # small elements: stage 1 samples them
        store = filled * STORE_BYTES_PER_SAMPLE * channels
        budget = stage1_budget(max_memory, ranks, width, height, samples, channels)
        store = min(store, budget) if budget is not None else store
    parts = {"image": int(image), "elements": int(elements), "copies": int(copies), "store": int(store)}
    return {**parts, "total": sum(parts.values()), "sampler": sampler, "hexahedra": hexahedra}


def estimate_lines(estimate, now, peak):
    """The lines ``hybridvr info`` prints of `estimate`, for a process of `now` bytes (peak `peak`)."""
    e = estimate
    return [
        f"peak: about {_bytes(max(peak, now + e['total']))} (this process holds {_bytes(now)} with the data; "
        f"a render adds about {_bytes(e['total'])})",
        f"the picture: {_bytes(e['image'])} ({IMAGE_BYTES_PER_PIXEL} B per pixel)",
        f"per-element arrays: {_bytes(e['elements'])}",
        f"float64 field values{'; the grid as hexahedra' if e['hexahedra'] else ''}: {_bytes(e['copies'])}",
        f"sample store: {_bytes(e['store'])}",
    ]


def check_memory(s, data, comm):
    """Refuse (InvalidParameterError, one line) a render whose estimate exceeds the memory
    available to this rank (MemAvailable over the ranks on the node) or ``--max-memory``."""
    from .._memory import available_memory, parse_bytes, ranks_on_node

    width, height = s.size
    local = s.ranks if s.command == "simulate" else 1
    ranks = ranks_on_node(1) if comm is not None and s.command != "simulate" else 1
    budget = parse_bytes(s.max_memory, "max_memory") if s.max_memory is not None else None
    available = available_memory()
    limit, what = None, None
    if available is not None:
        limit, what = available // ranks, "available" + (f" to each of the {ranks} ranks on this node" if ranks > 1
                                                           else "")
    if budget is not None and (limit is None or budget < limit):
        limit, what = budget, "--max-memory allows"
    try:
        estimate = render_estimate(data, width, height, s.samples, sampler=s.sampler,
                                   large_element_samples=s.large_element_samples, max_memory=budget, ranks=local)
    except errors.HybridVRError:
        return  # a bad size or sample count: render() says what is wrong with it
    total = estimate["total"]
    if comm is not None and s.command != "simulate":  # every rank refuses, or none (a lone refusal would hang)
        total = comm.allreduce([total], "max")
        limit = comm.allreduce([limit if limit is not None else -1], "min")
        limit = None if limit < 0 else limit
    if limit is not None and total > limit:
        biggest = max(("image", "elements", "copies", "store"), key=estimate.get)
        hint = {"image": "a smaller --size", "store": "fewer --samples", "elements": "--crop, or more ranks under mpiexec",
                "copies": "--crop"}[biggest]
        raise errors.InvalidParameterError(
            f"--size {width}x{height} --samples {s.samples}: the render needs about {_bytes(total)} "
            f"({_bytes(estimate['image'])} for the picture), more than the {_bytes(limit)} {what}; try {hint}")
