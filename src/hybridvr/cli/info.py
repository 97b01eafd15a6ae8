"""``hybridvr info``: what a data file holds, and an upper bound of the memory a render of it needs."""

from __future__ import annotations

import sys

from .data import load_file


def memory_estimate(data, width, height, samples, sampler="auto"):
    """What a render of `data` at `width` x `height` x `samples` adds to the memory of
    the process holding the data (:func:`hybridvr.cli.memory.render_estimate`), and the
    peak it comes to from this process's use now (``now``, ``peak``)."""
    from .memory import process_bytes, render_estimate

    estimate = render_estimate(data, width, height, samples, sampler=sampler)
    now, peak = process_bytes()
    return {**estimate, "now": now, "peak": max(peak, now + estimate["total"])}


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
    from ..mesh import CELL_BLOCKS, UnstructuredMesh, field_summary, histogram_bars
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
            summary = field_summary(data.field(name).values, bins=HISTOGRAM_BINS)
            fields.append({"name": name, "centering": centering, "components": components, "dtype": str(array.dtype),
                           **{k: summary[k] for k in ("min", "p1", "p50", "p99", "max", "nonfinite")},
                           "histogram": histogram_bars(summary["counts"])})
    memory = memory_estimate(data, width, height, samples, sampler)
    return {"rows": rows, "fields": fields, "notes": list(getattr(data, "read_notes", [])), "memory": memory,
            "size": (width, height, samples), "contents": list(contents)}


def _memory_lines(report):
    from .memory import estimate_lines

    m = report["memory"]
    return estimate_lines(m, m["now"], m["peak"])


def _number(value):
    return "-" if value is None else f"{value:.4g}"


def _field_cells(f):
    components = str(f["components"]) + (" |v|" if f["components"] > 1 else "")
    return [f["name"], f["centering"], components, f["dtype"], *(_number(f[k]) for k in ("min", "p1", "p50", "p99",
                                                                                          "max")),
            str(f["nonfinite"]), f["histogram"]]


#: Columns of the fields table: a vector's components read "3 |v|", its values are its magnitude's;
#: the histogram has HISTOGRAM_BINS equal bins from min to max, bar heights on a log scale.
FIELD_COLUMNS = ("name", "centering", "components", "dtype", "min", "p1", "p50", "p99", "max", "non-finite",
                 "histogram")
HISTOGRAM_BINS = 16
_NUMERIC = ("min", "p1", "p50", "p99", "max", "non-finite")


def print_info(path, fmt, report, file=None, rich=None):
    """Print `report` (from :func:`describe`): rich tables on a terminal, plain text otherwise."""
    file = file or sys.stdout
    rich = file.isatty() if rich is None else rich
    m = report["memory"]
    title = (f"memory of a render at {report['size'][0]}x{report['size'][1]}x{report['size'][2]}, sampler "
             f"{m['sampler']} (an estimate; hybridvr render refuses to start when it exceeds the memory available)")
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
            # Two tables, so that each fits a terminal of 80 columns: what the fields are, and their values.
            short = {"centering": "at", "components": "comp", "non-finite": "NaN/inf"}
            groups = (("fields", None, ("name", "centering", "components", "dtype", "non-finite")),
                      ("values", "finite values (of the magnitude, |v|, for vectors); the histogram spans min to max, "
                                 "its bars on a log scale", ("name", "min", "p1", "p50", "p99", "max", "histogram")))
            for name, caption, columns in groups:
                table = Table(title=name, caption=caption, box=None, header_style="bold")
                for column in columns:
                    table.add_column(short.get(column, column), no_wrap=True,
                                     justify="right" if column in _NUMERIC else "left")
                for f in report["fields"]:
                    cells = dict(zip(FIELD_COLUMNS, _field_cells(f)))
                    table.add_row(*(cells[c] for c in columns))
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
