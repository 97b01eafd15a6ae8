"""Exodus II files (``.e``, ``.exo``, ``.ex2``, ``.exii``), read with netCDF4 following the
Exodus II specification (Sjaardema et al., Sandia, "EXODUS: A Finite Element Data Model").

An Exodus II file is a netCDF file (classic, 64-bit offset, CDF-5 or netCDF-4/HDF5) with
these parts, all of which the reader takes by their names in the specification:

- ``num_dim`` (must be 3: a 2-D file is a ReadError), ``num_nodes``, and the node
  coordinates ``coordx``, ``coordy``, ``coordz`` (or one ``coord`` (num_dim, num_nodes));
- element blocks ``b = 1 .. num_el_blk``: ``connect{b}`` (num_el_in_blk{b},
  num_nod_per_el{b}), 1-based node numbers, with its ``elem_type`` attribute; block
  ids ``eb_prop1``, names ``eb_names``, ``eb_status`` (0: a null block);
- node variables: names ``name_nod_var``, values ``vals_nod_var{k}`` (time_step,
  num_nodes), or the older ``vals_nod_var`` (time_step, num_nod_var, num_nodes);
- element variables: names ``name_elem_var``, values ``vals_elem_var{k}eb{b}``
  (time_step, num_el_in_blk{b}) for the blocks the truth table ``elem_var_tab``
  (num_el_blk, num_elem_var) marks;
- time values ``time_whole`` (time_step); ``frame=`` picks the time step.

What becomes of the file in an :class:`~hybridvr.UnstructuredMesh`:

- The blocks of 3-D elements, in file order, are the cells in that order. Element types
  are matched as the Exodus library matches them, on their first three letters (any
  case) and node count: ``TETRA``/``TET4``, ``HEX``/``HEX8``, ``WEDGE``/``WEDGE6``,
  ``PYRAMID``/``PYRAMID5``; higher-order elements (``TETRA10``, ``HEX20``, ``HEX27``,
  ``WEDGE15``, ``PYRAMID13`` ...) keep their corner nodes (Exodus numbers the corners
  first). Wedges are turned from Exodus's node order to VTK's (nodes 2 and 3, 5 and 6
  swapped): Exodus's first triangle runs counter-clockwise seen from the second, VTK's
  clockwise.
- Blocks of lower-dimensional elements (``SHELL``, ``QUAD``, ``TRI``, ``BEAM``,
  ``BAR``, ``TRUSS``, ``SPHERE`` ...) are skipped with a note; a 3-D kind the renderer
  has no code for (``NFACED`` polyhedra) or an unknown type is a ReadError naming the
  block and its type.
- Node variables are point fields, element variables cell fields, named as in the
  file; a block the truth table leaves without a variable gets NaN in it (noted).
  Sets, global variables and the id maps are not read (``info`` lists them).
- Nodes no 3-D element uses are dropped, as the other mesh readers drop them.

Because the blocks' connectivity, the coordinates and every variable are separate
arrays of known layout, :func:`read_exodus_pieces` reads one rank's piece alone: the
element rows of its cell range (``UnstructuredMesh.split``'s ranges, which may span
blocks) and the nodes those rows use (read in runs of nearby node numbers), so
the pieces equal ``read_exodus(path).split(size)``. :func:`exodus_contents` describes a
file (blocks, variables, time steps) without reading its arrays, for ``hybridvr info``.

One concept in one module (over 600 lines): the Exodus II layout, which the whole read,
the per-rank read and the contents listing all walk.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field as _field
from pathlib import Path

import numpy as np

from ..errors import HybridVRError, ReadError
from ..mesh import CELL_BLOCKS, UnstructuredMesh
from . import _common
from ._optional import require

__all__ = ["read_exodus", "read_exodus_pieces", "exodus_contents", "format_contents", "EXODUS_MAGIC"]

#: The first bytes of the netCDF flavours an Exodus II file can be stored in.
EXODUS_MAGIC = (b"CDF\x01", b"CDF\x02", b"CDF\x05", b"\x89HDF\r\n\x1a\n")

#: First three letters of a 3-D Exodus element type -> (hybridvr block, corner order
#: applied to the connectivity's first columns, allowed node counts).
VOLUME_TYPES = {
    "TET": ("tetra", (0, 1, 2, 3), (4, 5, 8, 10, 11, 14, 15)),
    "HEX": ("hexahedron", (0, 1, 2, 3, 4, 5, 6, 7), (8, 9, 16, 20, 27)),
    "WED": ("wedge", (0, 2, 1, 3, 5, 4), (6, 12, 15, 16, 18, 20, 21, 24, 52)),
    "PYR": ("pyramid", (0, 1, 2, 3, 4), (5, 13, 14, 18, 19)),
}

#: First letters of lower-dimensional element types (skipped, with a note).
SURFACE_TYPES = ("SHE", "QUA", "TRI", "BEA", "BAR", "TRU", "SPH", "CIR", "EDG", "NSI", "POI", "POL", "ROD")

#: Node numbers closer than this are read in one slice (fewer reads for a few unused rows).
NODE_RUN_GAP = 4096


@dataclass
class _Block:
    """One element block as the file describes it."""

    number: int  # 1-based position: the b of connect{b}, vals_elem_var{k}eb{b}
    id: int
    name: str
    type: str
    count: int
    nodes_per_element: int
    kind: str | None = None  # hybridvr block, None: skipped
    order: tuple = ()
    first: int = 0  # index of its first cell among the kept cells


@dataclass
class _Layout:
    """What the reader knows of a file before reading any array."""

    path: Path
    title: str
    num_nodes: int
    blocks: list
    node_vars: list  # names, file order
    elem_vars: list
    truth: np.ndarray  # (num_el_blk, num_elem_var) bool
    times: np.ndarray
    counts: dict = _field(default_factory=dict)  # sets, global variables: name -> count
    notes: list = _field(default_factory=list)

    @property
    def kept(self):
        return [b for b in self.blocks if b.kind is not None]

    @property
    def num_cells(self):
        return sum(b.count for b in self.kept)


# --------------------------------------------------------------------------------------
# Opening and describing
# --------------------------------------------------------------------------------------
#: netCDF classic external type code -> bytes per value (the netCDF classic format spec).
_NC_TYPE_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 4, 6: 8, 7: 1, 8: 2, 9: 4, 10: 8, 11: 8}


def _classic_size(path):
    """The bytes a netCDF classic / 64-bit offset / CDF-5 file must have for every
    variable its header places (each variable's begin offset plus its data), from
    the header as the netCDF classic format specification lays it out.

    netCDF-C reads zeros past the end of a cut-short classic file instead of failing,
    so the reader compares this with the file's size. None: not a classic file.
    """
    import struct

    with open(path, "rb") as stream:
        magic = stream.read(4)
        if magic[:3] != b"CDF" or len(magic) < 4 or magic[3] not in (1, 2, 5):
            return None
        version = magic[3]
        count_format, begin_format = (">q", ">q") if version == 5 else (">i", ">q" if version == 2 else ">i")

        def read(fmt):
            raw = stream.read(struct.calcsize(fmt))
            if len(raw) < struct.calcsize(fmt):
                raise ReadError(f"{path}: cut short: the file ends inside its netCDF header")
            return struct.unpack(fmt, raw)[0]

        limit = os.fstat(stream.fileno()).st_size

        def count():
            n = read(count_format)
            if not 0 <= n <= limit:  # no count of the file can exceed its size
                raise damaged(f"a count of {n} in a file of {limit:,} bytes")
            return n

        def damaged(what):
            return ReadError(f"{path}: damaged netCDF header ({what})")

        def nc_type():
            code = read(">i")
            if code not in _NC_TYPE_SIZES:
                raise damaged(f"external type {code}, expected 1..{max(_NC_TYPE_SIZES)}")
            return _NC_TYPE_SIZES[code]

        def skip_padded(n):
            stream.seek((n + 3) // 4 * 4, 1)

        def name():
            skip_padded(count())

        def attributes():
            read(">i")  # tag: NC_ATTRIBUTE or ABSENT
            for _ in range(count()):
                name()
                size = nc_type()
                skip_padded(count() * size)

        numrecs = read(count_format)  # 0xFFFFFFFF (-1 read signed): written while streaming
        read(">i")  # NC_DIMENSION or ABSENT
        lengths = []
        for _ in range(count()):
            name()
            lengths.append(count())
        attributes()
        read(">i")  # NC_VARIABLE or ABSENT
        variables = []
        for _ in range(count()):
            name()
            dims = [count() for _ in range(count())]
            if any(d >= len(lengths) for d in dims):
                raise damaged(f"a variable of dimension {max(dims)}, but there are {len(lengths)} dimensions")
            attributes()
            size = nc_type()
            vsize = count() if version == 5 else read(">I")
            begin = read(begin_format)
            record = bool(dims) and lengths[dims[0]] == 0  # the unlimited dimension has length 0 in the header
            shape = [lengths[d] for d in dims[1:]] if record else [lengths[d] for d in dims]
            variables.append((record, begin, vsize, size * int(np.prod(shape, dtype=np.int64))))
    records = [v for v in variables if v[0]]
    record_size = records[0][3] if len(records) == 1 else sum(v[2] for v in records)  # one: no padding
    needed = 0
    for record, begin, _, nbytes in variables:
        if record and numrecs <= 0:
            continue
        needed = max(needed, begin + (numrecs - 1) * record_size + nbytes if record else begin + nbytes)
    return needed


@contextlib.contextmanager
def _opened(path):
    """The netCDF4.Dataset of `path`, raw arrays (no masking, bytes for text); any
    failure of netCDF4 on a damaged file becomes a ReadError naming it."""
    netCDF4 = require("netCDF4", "Exodus II files")
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    if _common.is_gzip(path):
        raise ReadError(f"{path}: compressed Exodus files are not supported (decompress it first)")
    head = _common.head(path, 8)
    if not head:
        raise ReadError(f"{path}: empty file, expected an Exodus II file (netCDF)")
    if not any(head.startswith(m) for m in EXODUS_MAGIC):
        raise ReadError(f"{path}: not an Exodus II file: it does not start as a netCDF file does (starts with "
                        f"{head!r}; expected {' or '.join(repr(m) for m in EXODUS_MAGIC)})")
    needed, size = _classic_size(path), path.stat().st_size
    if needed is not None and size < needed:
        raise ReadError(f"{path}: cut short: its netCDF header places data up to byte {needed:,}, but the file has "
                        f"{size:,} bytes")
    try:
        handle = netCDF4.Dataset(str(path), "r")
    except (OSError, RuntimeError, ValueError) as exc:
        raise ReadError(f"{path}: cannot be opened as a netCDF file: damaged or cut short ({exc})") from None
    try:
        handle.set_auto_maskandscale(False)
        handle.set_auto_chartostring(False)
        yield handle
    except HybridVRError:
        raise
    except (OSError, RuntimeError, ValueError, IndexError, KeyError) as exc:
        raise ReadError(f"{path}: damaged or cut short: reading it failed ({type(exc).__name__}: {exc})") from None
    finally:
        handle.close()


def _dim(handle, name, default=0):
    return len(handle.dimensions[name]) if name in handle.dimensions else default


def _text_rows(handle, name, count):
    """The `count` strings of the char variable `name` (fixed-width rows), or Nones."""
    if name not in handle.variables:
        return [None] * count
    rows = np.asarray(handle.variables[name][:])
    if rows.ndim == 1:
        rows = rows[None, :]
    text = [b"".join(r.tolist()).split(b"\0")[0].decode("utf-8", "replace").strip() for r in rows.astype("S1")]
    return (text + [None] * count)[:count]


def _names(path, handle, variable, count, what):
    names = _text_rows(handle, variable, count)
    names = [n or f"{what}_{k + 1}" for k, n in enumerate(names)]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ReadError(f"{path}: {variable} names {', '.join(map(repr, twice))} more than once")
    return names


def _element_kind(path, block):
    """(hybridvr block or None, corner order) of `block`; ReadError for a 3-D type
    without code here."""
    prefix = block.type.upper()[:3]
    where = f"{path}: element block {block.id}{f' ({block.name!r})' if block.name else ''}"
    if prefix in VOLUME_TYPES:
        kind, order, counts = VOLUME_TYPES[prefix]
        if block.nodes_per_element not in counts:
            raise ReadError(f"{where}: element type {block.type!r} with {block.nodes_per_element} nodes per element; "
                            f"{kind} elements have {', '.join(map(str, counts))} nodes")
        return kind, order
    if prefix in SURFACE_TYPES or (prefix == "" and block.count == 0):
        return None, ()
    if prefix == "NFA":
        raise ReadError(f"{where}: {block.count} NFACED (polyhedral) elements, a kind of 3-D cell hybridvr cannot "
                        "render yet (it reads TETRA, HEX, WEDGE and PYRAMID blocks, higher-order ones included)")
    raise ReadError(f"{where}: element type {block.type!r} ({block.nodes_per_element} nodes per element) is not "
                    "one hybridvr knows (it reads TETRA, HEX, WEDGE and PYRAMID blocks, higher-order ones included, "
                    "and skips SHELL, QUAD, TRI, BEAM, BAR, TRUSS, SPHERE blocks)")


def _layout(path, handle):
    """The :class:`_Layout` of an open file (header only; checks what it can)."""
    path = Path(path)
    if "num_dim" not in handle.dimensions:
        raise ReadError(f"{path}: a netCDF file but not an Exodus II file (no num_dim dimension; it has dimensions "
                        f"{', '.join(handle.dimensions) or 'none'})")
    num_dim = _dim(handle, "num_dim")
    if num_dim != 3:
        raise ReadError(f"{path}: a {num_dim}-D Exodus II file (num_dim = {num_dim}); hybridvr renders volumes, "
                        "3-D files only")
    num_nodes = _dim(handle, "num_nodes")
    if num_nodes == 0:
        raise ReadError(f"{path}: an Exodus II file without nodes (num_nodes is 0 or missing)")
    if not (all(f"coord{a}" in handle.variables for a in "xyz") or "coord" in handle.variables):
        raise ReadError(f"{path}: no node coordinates (neither coordx, coordy, coordz nor coord)")
    num_blocks = _dim(handle, "num_el_blk")
    ids = np.asarray(handle.variables["eb_prop1"][:]).ravel() if "eb_prop1" in handle.variables else \
        np.arange(1, num_blocks + 1)
    status = np.asarray(handle.variables["eb_status"][:]).ravel() if "eb_status" in handle.variables else \
        np.ones(num_blocks, int)
    names = _text_rows(handle, "eb_names", num_blocks)
    blocks, notes, first = [], [], 0
    for b in range(1, num_blocks + 1):
        connect = handle.variables.get(f"connect{b}")
        count = _dim(handle, f"num_el_in_blk{b}")
        per = _dim(handle, f"num_nod_per_el{b}")
        etype = str(getattr(connect, "elem_type", "")) if connect is not None else ""
        block = _Block(b, int(ids[b - 1]) if b <= len(ids) else b, names[b - 1] or "", etype, count, per)
        if count == 0 or (b <= len(status) and status[b - 1] == 0):
            block.count = 0
            blocks.append(block)
            continue
        if connect is None:
            raise ReadError(f"{path}: element block {block.id} has {count} elements but no connect{b} variable")
        if connect.shape != (count, per):
            raise ReadError(f"{path}: connect{b} has shape {connect.shape}, expected ({count}, {per})")
        block.kind, block.order = _element_kind(path, block)
        if block.kind is None:
            notes.append(f"skipped element block {block.id}{f' ({block.name!r})' if block.name else ''}: "
                         f"{count} {etype} elements (lower-dimensional)")
        else:
            block.first, first = first, first + count
            if per != CELL_BLOCKS[block.kind][1]:
                notes.append(f"element block {block.id}: {count} {etype} elements linearized on their "
                             f"{CELL_BLOCKS[block.kind][1]} corner nodes")
        blocks.append(block)
    node_vars = _names(path, handle, "name_nod_var", _dim(handle, "num_nod_var"), "node_variable")
    elem_vars = _names(path, handle, "name_elem_var", _dim(handle, "num_elem_var"), "element_variable")
    if "elem_var_tab" in handle.variables:
        truth = np.asarray(handle.variables["elem_var_tab"][:]).reshape(num_blocks, len(elem_vars)) != 0
    else:  # no truth table: a block has the variables stored for it
        truth = np.array([[f"vals_elem_var{k + 1}eb{b + 1}" in handle.variables for k in range(len(elem_vars))]
                          for b in range(num_blocks)], dtype=bool).reshape(num_blocks, len(elem_vars))
    steps = _dim(handle, "time_step")
    times = np.asarray(handle.variables["time_whole"][:steps], dtype=np.float64) if "time_whole" in \
        handle.variables else np.arange(steps, dtype=np.float64)
    counts = {"node sets": _dim(handle, "num_node_sets"), "side sets": _dim(handle, "num_side_sets"),
              "element sets": _dim(handle, "num_elem_sets"), "global variables": _dim(handle, "num_glo_var")}
    title = str(getattr(handle, "title", ""))
    return _Layout(path, title, num_nodes, blocks, node_vars, elem_vars, truth, times, counts, notes)


def exodus_contents(path):
    """What an Exodus II file holds, from its header (no array is read): for
    ``hybridvr info``.

    Returns
    -------
    dict
        ``title``; ``nodes``; ``blocks``: one dict per element block (``id``, ``name``,
        ``type``, ``count``, ``nodes_per_element``, ``read_as``: the hybridvr block, or
        None when skipped); ``node_variables``; ``element_variables``: name -> the ids of
        the blocks that have it; ``times``: the time values, one per time step;
        ``sets``: counts of node sets, side sets, element sets, global variables.

    Raises
    ------
    ReadError
        As :func:`read_exodus` does for a file it cannot read.

    Examples
    --------
    >>> import os, tempfile
    >>> from hybridvr.io.exodus import exodus_contents, format_contents
    >>> path = os.path.join(tempfile.mkdtemp(), "one.exo")
    >>> _write_example(path)
    >>> contents = exodus_contents(path)
    >>> contents["blocks"][0]["type"], contents["node_variables"], len(contents["times"])
    ('TETRA', ['T'], 2)
    >>> print(format_contents(contents)[0])
    element blocks: 1
    """
    with _opened(path) as handle:
        layout = _layout(path, handle)
    blocks = [{"id": b.id, "name": b.name, "type": b.type, "count": b.count, "nodes_per_element": b.nodes_per_element,
               "read_as": b.kind} for b in layout.blocks]
    by_block = {v: [b.id for b in layout.blocks if layout.truth[b.number - 1, k]]
                for k, v in enumerate(layout.elem_vars)}
    return {"title": layout.title, "nodes": layout.num_nodes, "blocks": blocks, "node_variables": list(layout.node_vars),
            "element_variables": by_block, "times": layout.times.tolist(), "sets": dict(layout.counts)}


def format_contents(contents):
    """The lines ``hybridvr info`` prints for :func:`exodus_contents`'s dict."""
    lines = [f"element blocks: {len(contents['blocks'])}"]
    for b in contents["blocks"]:
        read = f"read as {b['read_as']}" if b["read_as"] else "skipped" if b["count"] else "empty"
        name = f" {b['name']!r}" if b["name"] else ""
        lines.append(f"  block {b['id']}{name}: {b['type'] or '-'}, {b['count']:,} elements "
                     f"({b['nodes_per_element']} nodes each), {read}")
    lines.append(f"node variables: {', '.join(contents['node_variables']) or 'none'}")
    ids = [b["id"] for b in contents["blocks"]]
    element = [name if blocks == ids else f"{name} (blocks {', '.join(map(str, blocks)) or 'none'})"
               for name, blocks in contents["element_variables"].items()]
    lines.append(f"element variables: {', '.join(element) or 'none'}")
    times = contents["times"]
    shown = ", ".join(f"{t:g}" for t in times[:8]) + (", ..." if len(times) > 8 else "")
    lines.append(f"time steps: {len(times)}" + (f" (times {shown})" if times else ""))
    others = [f"{n} {what}" for what, n in contents["sets"].items() if n]
    if others:
        lines.append(f"not read: {', '.join(others)}")
    return lines


# --------------------------------------------------------------------------------------
# Reading arrays
# --------------------------------------------------------------------------------------
def _runs(ids, gap=NODE_RUN_GAP):
    """Slices [lo, hi) covering the sorted `ids`, split where two are more than `gap` apart."""
    if not len(ids):
        return []
    cuts = np.flatnonzero(np.diff(ids) > gap) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [len(ids)]])
    return [(int(ids[a]), int(ids[b - 1]) + 1) for a, b in zip(starts, stops)]


def _node_rows(variable, ids, lead=()):
    """``variable[lead..., ids]`` for sorted node indices, read in runs of nearby rows."""
    parts = []
    for lo, hi in _runs(ids):
        chunk = np.asarray(variable[(*lead, slice(lo, hi))])
        parts.append(chunk[ids[(ids >= lo) & (ids < hi)] - lo])
    return np.concatenate(parts) if parts else np.zeros(0)


def _cell_range(layout, handle, start, stop):
    """[(block, (m, k) 0-based corner connectivity, lo, hi)] of kept cells [start, stop)."""
    parts = []
    for block in layout.kept:
        lo, hi = max(start - block.first, 0), min(stop - block.first, block.count)
        if lo >= hi:
            continue
        k = len(block.order)
        rows = np.asarray(handle.variables[f"connect{block.number}"][lo:hi, :k], dtype=np.int64)
        if rows.size and (rows.min() < 1 or rows.max() > layout.num_nodes):
            i, j = (int(v) for v in np.argwhere((rows < 1) | (rows > layout.num_nodes))[0])
            raise ReadError(f"{layout.path}: connect{block.number} (element block {block.id}) row {lo + i}: node "
                            f"number {rows[i, j]}, but the file has nodes 1..{layout.num_nodes}")
        if block.order != tuple(range(k)):
            rows = rows[:, list(block.order)]
        rows -= 1
        parts.append((block, rows, lo, hi))
    return parts


def _node_values(layout, handle, name, step, ids):
    k = layout.node_vars.index(name) + 1
    if f"vals_nod_var{k}" in handle.variables:
        return _node_rows(handle.variables[f"vals_nod_var{k}"], ids, (step,))
    if "vals_nod_var" in handle.variables:  # the older layout: one (time_step, num_nod_var, num_nodes) array
        return _node_rows(handle.variables["vals_nod_var"], ids, (step, k - 1))
    raise ReadError(f"{layout.path}: node variable {name!r} has no values (neither vals_nod_var{k} nor vals_nod_var)")


def _element_values(layout, handle, name, step, parts, notes):
    k = layout.elem_vars.index(name) + 1
    values, lacking = [], []
    for block, rows, lo, hi in parts:
        variable = handle.variables.get(f"vals_elem_var{k}eb{block.number}")
        if not layout.truth[block.number - 1, k - 1] or variable is None:
            values.append(np.full(hi - lo, np.nan))
            lacking.append(str(block.id))
        else:
            values.append(np.asarray(variable[step, lo:hi]))
    if lacking:
        notes.append(f"element variable {name!r} is NaN in block{'s' * (len(lacking) > 1)} {', '.join(lacking)} "
                     "(not stored there: the truth table leaves it out)")
    return np.concatenate(values)


def _frame(layout, frame, notes):
    """The time step index `frame` asks for, or None for a file without time steps."""
    steps = len(layout.times)
    index = _common.frame_index(layout.path, frame, max(steps, 1))
    if steps:
        notes.append(f"frame {index} of {steps} (time {layout.times[index]:g})")
        return index
    if layout.node_vars or layout.elem_vars:
        notes.append("the file has no time steps, so its variables have no values: none read")
    return None


def _read_piece(layout, handle, start, stop, specs, frame, notes):
    """The UnstructuredMesh of kept cells [start, stop) and the nodes they use."""
    step = _frame(layout, frame, notes)
    node_vars = layout.node_vars if step is not None else []
    elem_vars = layout.elem_vars if step is not None else []
    wanted_nodes, wanted_elems = _common.keep_fields(layout.path, dict.fromkeys(node_vars), specs,
                                                     also=dict.fromkeys(elem_vars))
    parts = _cell_range(layout, handle, start, stop)
    connectivity = np.concatenate([rows.ravel() for _, rows, _, _ in parts])
    used = np.zeros(layout.num_nodes, dtype=bool)  # np.unique's ids and inverse, without its sort
    used[connectivity] = True
    if used.all():
        ids, local = np.arange(layout.num_nodes), connectivity
    else:
        ids, local = np.flatnonzero(used), (np.cumsum(used) - 1)[connectivity]
    if "coord" in handle.variables:
        points = np.stack([_node_rows(handle.variables["coord"], ids, (a,)) for a in range(3)], axis=1)
    else:
        points = np.stack([_node_rows(handle.variables[f"coord{a}"], ids) for a in "xyz"], axis=1)
    point_data = {name: _node_values(layout, handle, name, step, ids) for name in wanted_nodes}
    cell_data = {name: _element_values(layout, handle, name, step, parts, notes) for name in wanted_elems}
    codes = {name: code for name, (code, _) in CELL_BLOCKS.items()}
    types = np.concatenate([np.full(len(rows), codes[b.kind], np.uint8) for b, rows, _, _ in parts])
    widths = np.concatenate([np.full(len(rows), rows.shape[1], np.int64) for _, rows, _, _ in parts])
    offsets = np.concatenate([[0], np.cumsum(widths)])
    return _common.content_errors(layout.path, UnstructuredMesh.from_vtk, points.astype(np.float64),
                                  local.astype(np.int64, copy=False), offsets, types, point_data=point_data,
                                  cell_data=cell_data)


def _require_cells(layout):
    if not layout.num_cells:
        had = ", ".join(f"block {b.id}: {b.count} {b.type or 'empty'}" for b in layout.blocks) or "no element blocks"
        raise ReadError(f"{layout.path}: no 3-D elements to render ({had})")


def read_exodus(path, *, field=None, frame=None):
    """Read an Exodus II file's 3-D element blocks and variables at one time step.

    Parameters
    ----------
    path : path-like
    field : str or list of str, optional
        Read only these variables (node or element); default every one.
    frame : int, optional
        The time step (default 0; negative counts from the end).

    Returns
    -------
    UnstructuredMesh
        Node variables as point fields, element variables as cell fields, with
        ``read_notes`` (the time step and its time, skipped blocks, linearized blocks,
        NaN-filled blocks, dropped nodes).

    Raises
    ------
    ReadError
        Naming the file: not netCDF, damaged or cut short, not 3-D, no 3-D elements, an
        element type it cannot render (naming the block), a node number out of range,
        a frame out of range (with the count).
    FieldError
        A requested variable the file does not have.
    MissingDependencyError
        If netCDF4 is missing (``pip install "hybridvr[exodus]"``).

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "one.exo")
    >>> _write_example(path)
    >>> mesh = read_exodus(path, frame=-1)
    >>> mesh
    UnstructuredMesh(4 points, cells={'tetra': 1}, fields=['T'])
    >>> mesh.point_data["T"].tolist(), mesh.read_notes
    ([10.0, 11.0, 12.0, 13.0], ['frame 1 of 2 (time 0.5)'])
    """
    notes = []
    specs = _common.wanted_fields(field)
    with _opened(path) as handle:
        layout = _layout(path, handle)
        notes += layout.notes
        _require_cells(layout)
        mesh = _read_piece(layout, handle, 0, layout.num_cells, specs, frame, notes)
    if mesh.num_points < layout.num_nodes:
        notes.append(f"dropped {layout.num_nodes - mesh.num_points} nodes that no 3-D element uses")
    return _common.attach(mesh, notes)


def read_exodus_pieces(path, size, ranks, *, field=None, frame=None):
    """The pieces ``read_exodus(path).split(size)`` gives for `ranks`, each read alone.

    Rank r's piece is the kept cells ``bounds[r]:bounds[r + 1]``, ``bounds`` as
    :meth:`UnstructuredMesh.split` has them: the rank reads those rows of the blocks'
    ``connect`` arrays and element variables, and the coordinates and node variables
    of the nodes they use (contiguous runs of node numbers), nothing else.

    Returns
    -------
    list of UnstructuredMesh, or None
        One per rank in `ranks`, with ``read_notes``: the reader's notes, the bytes
        the process read from files meanwhile (Linux: ``rchar`` of ``/proc/self/io``),
        then the cells and nodes the rank read. None when there are more ranks than cells
        (the caller reads the file whole, and splitting it says what is wrong).

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "one.exo")
    >>> _write_example(path, cells=3)
    >>> [p.num_cells for p in read_exodus_pieces(path, 2, [0, 1])]
    [1, 2]
    >>> read_exodus_pieces(path, 2, [1])[0].read_notes[-1]
    'cells 1:3 of 3 (blocks 1), 5 of 6 nodes'
    """
    from .hdf5 import bytes_read

    specs = _common.wanted_fields(field)
    pieces = []
    for rank in ranks:
        with _opened(path) as handle:  # one opening per rank, as under MPI: nothing cached from another rank
            layout = _layout(path, handle)
            _require_cells(layout)
            if size > layout.num_cells:
                return None
            bounds = np.linspace(0, layout.num_cells, size + 1).astype(np.int64)
            notes = list(layout.notes)
            start, stop = int(bounds[rank]), int(bounds[rank + 1])
            before = bytes_read()
            piece = _read_piece(layout, handle, start, stop, specs, frame, notes)
            after = bytes_read()
        blocks = [str(b.id) for b in layout.kept if b.first < stop and b.first + b.count > start]
        if before is not None and after is not None:
            notes.append(f"{after - before:,} bytes read from the file for it (of {layout.path.stat().st_size:,})")
        notes.append(f"cells {start}:{stop} of {layout.num_cells} (blocks {', '.join(blocks)}), "
                     f"{piece.num_points} of {layout.num_nodes} nodes")
        pieces.append(_common.attach(piece, notes))
    return pieces


def _write_example(path, cells=1):
    """Write a small Exodus II file with netCDF4 (for the examples): `cells` tets in
    one block, node i at (i, i^2, i^3), node variable ``T`` at 2 time steps (0 and 0.5),
    values 10 * step + node."""
    import netCDF4

    nodes = cells + 3
    with netCDF4.Dataset(path, "w", format="NETCDF3_64BIT_OFFSET") as f:
        f.api_version, f.version, f.floating_point_word_size = np.float32(8.0), np.float32(8.0), np.int32(8)
        for name, n in (("len_name", 33), ("time_step", None), ("num_dim", 3), ("num_nodes", nodes),
                        ("num_elem", cells), ("num_el_blk", 1), ("num_el_in_blk1", cells), ("num_nod_per_el1", 4),
                        ("num_nod_var", 1)):
            f.createDimension(name, n)
        t = np.arange(nodes, dtype=np.float64)  # on the moment curve: any 4 nodes span a tet
        for a, power in zip("xyz", (1, 2, 3)):
            f.createVariable(f"coord{a}", "f8", ("num_nodes",))[:] = t ** power
        connect = f.createVariable("connect1", "i4", ("num_el_in_blk1", "num_nod_per_el1"))
        connect.elem_type = "TETRA"
        connect[:] = np.arange(cells)[:, None] + np.arange(1, 5)[None, :]
        f.createVariable("eb_prop1", "i4", ("num_el_blk",))[:] = [1]
        f.createVariable("name_nod_var", "S1", ("num_nod_var", "len_name"))[0, :1] = [b"T"]
        f.createVariable("time_whole", "f8", ("time_step",))[:] = [0.0, 0.5]
        f.createVariable("vals_nod_var1", "f8", ("time_step", "num_nodes"))[:] = \
            10 * np.arange(2)[:, None] + np.arange(nodes)[None, :]
