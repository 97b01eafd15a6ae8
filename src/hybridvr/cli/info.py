"""``hybridvr info``: what a data file holds, and an upper bound of the memory a render of it needs."""

from __future__ import annotations

import sys

from .. import _core
from .data import load_file


def _bytes(n):
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def _arrays(data):
    """The numpy arrays a data set holds (coordinates, topology, fields)."""
    import numpy as np

    from ..curvilinear import CurvilinearGrid
    from ..mesh import UnstructuredMesh
    from ..points import PointCloud

    if isinstance(data, UnstructuredMesh):
        arrays = [data.points, data.connectivity, data.offsets, data.cell_types]
    elif isinstance(data, CurvilinearGrid):
        arrays = [data.points]
    elif isinstance(data, PointCloud):
        arrays = [data.positions] + ([data.radius] if isinstance(data.radius, np.ndarray) else [])
    else:
        arrays = list(data.axes)
    return arrays + list(data.point_data.values()) + list(getattr(data, "cell_data", {}).values())


def memory_estimate(data, width, height, samples, sampler="auto"):
    """An upper bound of the bytes a serial render of `data` needs, as a dict of parts.

    ``store``: the sample store of stage 1 if every brick of the frame is allocated
    (width x height x samples, each rounded up to the 16 x 16 x 16-sample bricks, x
    channels x ``_core.SAMPLE_BYTES`` (a float32): one channel per field, plus the weight total for the kernel sampler);
    ``data``: the data set's arrays; ``copies``: what the renderer derives from them
    (the field's values as float64, and the hexahedra of a rasterized grid).
    """
    import numpy as np

    from ..curvilinear import CurvilinearGrid
    from ..rectilinear import RectilinearGrid
    from ..render import AUTO_SAMPLER

    sampler = AUTO_SAMPLER[type(data)] if sampler == "auto" else sampler
    channels = 1 + (sampler == "kernel")

    def up(n, size):
        return -(-n // size) * size

    tile, depth = _core.TILE_SIZE, _core.CHUNK_DEPTH
    store = up(width, tile) * up(height, tile) * up(samples, depth) * channels * _core.SAMPLE_BYTES
    data_bytes = sum(int(a.nbytes) for a in _arrays(data))
    hexahedra = isinstance(data, CurvilinearGrid) or (isinstance(data, RectilinearGrid) and sampler != "direct")
    values = data.num_cells if not data.point_data and getattr(data, "cell_data", None) else data.num_points
    copies = 8 * values
    if hexahedra:
        # as hexahedra: points, connectivity, offsets, types, and the fields flattened
        fields = sum(int(np.asarray(v).nbytes) for v in (*data.point_data.values(), *data.cell_data.values()))
        copies += data.num_points * 24 + data.num_cells * (8 * 8 + 8 + 1) + fields
    return {"sampler": sampler, "channels": channels, "store": store, "data": data_bytes, "copies": copies,
            "hexahedra": hexahedra, "total": store + data_bytes + copies}


def file_contents(path, fmt):
    """Lines on what the file holds beyond the data set read from it: for an Exodus II
    file its element blocks (skipped ones too), node and element variables and time
    steps (:func:`hybridvr.io.exodus.format_contents`), which one read of a time step
    does not show; [] for the other formats.

    Examples
    --------
    >>> import os, tempfile
    >>> from hybridvr.io.exodus import _write_example
    >>> path = os.path.join(tempfile.mkdtemp(), "one.exo")
    >>> _write_example(path)
    >>> for line in file_contents(path, "exodus"):
    ...     print(line)
    element blocks: 1
      block 1: TETRA, 1 elements (4 nodes each), read as tetra
    node variables: T
    element variables: none
    time steps: 2 (times 0, 0.5)
    >>> file_contents("mesh.vtu", "vtu")
    []
    """
    if fmt != "exodus":
        return []
    from ..io.exodus import exodus_contents, format_contents

    return format_contents(exodus_contents(path))


def describe(data, width=1024, height=1024, samples=1000, sampler="auto", contents=()):
    """What ``hybridvr info`` prints, as a dict: kind, counts, bounds, fields, notes, memory,
    and `contents` (lines from :func:`file_contents`)."""
    import numpy as np

    from ..curvilinear import CurvilinearGrid
    from ..mesh import CELL_BLOCKS, UnstructuredMesh
    from ..points import PointCloud
    from ..rectilinear import RectilinearGrid

    rows = [("kind", type(data).__name__)]
    if isinstance(data, (RectilinearGrid, CurvilinearGrid)):
        rows.append(("dims", " x ".join(map(str, data.dims)) + " nodes"))
    rows.append(("points", f"{data.num_points:,}"))
    if isinstance(data, UnstructuredMesh):
        names = {code: name for name, (code, _) in CELL_BLOCKS.items()}
        codes, counts = np.unique(data.cell_types, return_counts=True)
        per_type = ", ".join(f"{names[int(c)]}: {int(n):,}" for c, n in zip(codes, counts))
        rows.append(("cells", f"{data.num_cells:,} ({per_type})"))
    elif not isinstance(data, PointCloud):
        rows.append(("cells", f"{data.num_cells:,} (hexahedra)"))
    if isinstance(data, RectilinearGrid):
        steps = [np.diff(a) for a in data.axes]
        uniform = all(np.allclose(s, s[0], rtol=1e-9, atol=0) for s in steps)
        rows.append(("spacing", ", ".join(f"{s[0]:g}" for s in steps) if uniform else "non-uniform (rectilinear)"))
    if isinstance(data, PointCloud):
        radius = data.radius
        rows.append(("radius", f"estimated when rendering ({data.radius_factor:g} x the mean nearest-neighbour "
                               "distance)" if radius is None else f"{radius:g}" if np.isscalar(radius)
                     else f"per point, {float(np.min(radius)):g} to {float(np.max(radius)):g}"))
    b = data.bounds
    rows.append(("bounds", ", ".join(f"{a} {b[2 * i]:g} .. {b[2 * i + 1]:g}" for i, a in enumerate("xyz"))))
    item_ndim = 3 if isinstance(data, RectilinearGrid) else 1
    fields = []
    for centering, store in (("point", data.point_data), ("cell", getattr(data, "cell_data", {}))):
        for name, values in store.items():
            array = np.asarray(values)
            components = 1 if array.ndim == item_ndim else int(array.shape[-1])
            scalar = data.field(name).values
            finite = scalar[np.isfinite(scalar)]
            fields.append({"name": name, "centering": centering, "components": components,
                           "dtype": str(array.dtype), "min": float(finite.min()) if finite.size else None,
                           "max": float(finite.max()) if finite.size else None,
                           "nonfinite": int(scalar.size - finite.size)})
    memory = memory_estimate(data, width, height, samples, sampler)
    return {"rows": rows, "fields": fields, "notes": list(getattr(data, "read_notes", [])), "memory": memory,
            "size": (width, height, samples), "contents": list(contents)}


def _memory_lines(report):
    m, (w, h, s) = report["memory"], report["size"]
    return [
        f"sample store, all bricks: {w} x {h} x {s} x {m['channels']} "
        f"channel{'s' * (m['channels'] > 1)} x {_core.SAMPLE_BYTES} B = {_bytes(m['store'])}",
        f"data arrays: {_bytes(m['data'])}",
        f"renderer's copies (float64 field values{'; the grid as hexahedra' if m['hexahedra'] else ''}): "
        f"{_bytes(m['copies'])}",
        f"total: {_bytes(m['total'])}, an upper bound (--max-memory defers work to stage 3 instead)",
    ]


def _field_cells(f):
    low = "-" if f["min"] is None else f"{f['min']:.6g}"
    high = "-" if f["max"] is None else f"{f['max']:.6g}"
    components = str(f["components"]) + (" |v|" if f["components"] > 1 else "")
    return [f["name"], f["centering"], components, f["dtype"], low, high, str(f["nonfinite"])]


#: Columns of the fields table: a vector's components read "3 |v|", its range is its magnitude's.
FIELD_COLUMNS = ("name", "centering", "components", "dtype", "min", "max", "non-finite")


def print_info(path, fmt, report, file=None, rich=None):
    """Print `report` (from :func:`describe`): rich tables on a terminal, plain text otherwise."""
    file = file or sys.stdout
    rich = file.isatty() if rich is None else rich
    m = report["memory"]
    title = (f"memory estimate at {report['size'][0]}x{report['size'][1]}x{report['size'][2]}, sampler "
             f"{m['sampler']} (stage 1's store if every 16 x 16 x 16 brick is written)")
    if rich:
        from rich.console import Console
        from rich.table import Table

        console = Console(file=file)
        summary = Table(title=f"{path} ({fmt})", show_header=False)
        summary.add_column(style="bold")
        summary.add_column()
        for key, value in report["rows"]:
            summary.add_row(key, value)
        console.print(summary)
        if report.get("contents"):
            console.print("in the file:")
            for line in report["contents"]:
                console.print(f"  {line}", markup=False)
        if report["fields"]:
            table = Table(title="fields", caption="ranges: finite values (of the magnitude, |v|, for vectors)")
            short = {"centering": "at", "components": "comp", "non-finite": "NaN/inf"}
            for column in FIELD_COLUMNS:
                table.add_column(short.get(column, column), no_wrap=True,
                                 justify="right" if column in ("min", "max", "non-finite") else "left")
            for f in report["fields"]:
                table.add_row(*_field_cells(f))
            console.print(table)
        else:
            console.print("fields: none")
        if report["notes"]:
            console.print("reader notes:")
            for note in report["notes"]:
                console.print(f"  - {note}", markup=False)
        console.print(title + ":")
        for line in _memory_lines(report):
            console.print(f"  {line}", markup=False)
        return
    width = max([7] + [len(k) for k, _ in report["rows"]])
    print(f"{'file':<{width}}  {path} ({fmt})", file=file)
    for key, value in report["rows"]:
        print(f"{key:<{width}}  {value}", file=file)
    if report.get("contents"):
        print("in the file:", file=file)
        for line in report["contents"]:
            print(f"  {line}", file=file)
    if report["fields"]:
        cells = [list(FIELD_COLUMNS)] + [_field_cells(f) for f in report["fields"]]
        widths = [max(len(row[i]) for row in cells) for i in range(len(FIELD_COLUMNS))]
        print("fields:", file=file)
        for row in cells:
            print("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip(), file=file)
    else:
        print("fields: none", file=file)
    if report["notes"]:
        print("reader notes:", file=file)
        for note in report["notes"]:
            print(f"  - {note}", file=file)
    print(title + ":", file=file)
    for line in _memory_lines(report):
        print(f"  {line}", file=file)


def run_info(s):
    """Run ``hybridvr info`` with the settings `s`."""
    from ..io import format_of

    data = load_file(s)
    fmt = s.format or format_of(s.file).name
    width, height = s.size
    from .. import _validate
    from ..camera import MAX_IMAGE_SIZE, MAX_SAMPLES

    width = _validate.int_in_range(width, "width", 1, MAX_IMAGE_SIZE)
    height = _validate.int_in_range(height, "height", 1, MAX_IMAGE_SIZE)
    samples = _validate.int_in_range(s.samples, "samples", 1, MAX_SAMPLES)
    print_info(s.file, fmt, describe(data, width, height, samples, s.sampler, file_contents(s.file, fmt)))
