"""Meshes through meshio: VTK (``.vtu``, legacy ``.vtk``), Gmsh (``.msh``) and XDMF
(``.xdmf``, ``.xmf``). (Exodus II files have their own reader, :mod:`hybridvr.io.exodus`;
:func:`from_meshio` still converts a ``meshio.Mesh`` read from one.)

:func:`from_meshio` turns a ``meshio.Mesh`` into an :class:`~hybridvr.UnstructuredMesh`,
keeping the file's cell order and field names:

- ``tetra``, ``hexahedron``, ``pyramid`` are taken as they are (VTK node order);
  ``wedge`` is in meshio's (Gmsh's) node order and is turned to VTK's (nodes 1 and 2,
  4 and 5 swapped), so a ``.vtu`` file's connectivity comes back as stored.
- ``voxel`` (VTK_VOXEL, 11; meshio 5 itself drops these, so the reader registers them
  for the read) becomes a hexahedron with its nodes reordered 0, 1, 3, 2, 4, 5, 7, 6.
- Quadratic and other higher-order cells (``tetra10``, ``hexahedron20``/``24``/``27``,
  ``wedge12``/``15``/``18``, ``pyramid13``/``14``, Exodus's ``tetra8``/``14`` and
  ``hexahedron9``) are linearized on their corner nodes (their first 4, 8, 6 or 5).
- Lower-dimensional blocks (vertices, lines, triangles, quads: the boundary and
  physical groups of Gmsh and Exodus files) are skipped. Other 3-D cells (polyhedra,
  Lagrange cells) are a ReadError: they cannot be rendered yet.
- Cells whose ``vtkGhostType`` cell field is not 0 are dropped (ghost cells of a
  partitioned file), and the ``vtkGhostType`` fields are not kept.
- Points that no kept cell uses are dropped (they would move the bounds, and so the
  fitted camera), fields renumbered with them.
- Fields with more than one component axis (tensors, (N, 3, 3)) are flattened to
  (N, 9); non-numeric fields are skipped.

Each such change is a line in the result's ``read_notes``, as is every warning meshio
prints while reading. Legacy ``.vtk`` files holding a ``STRUCTURED_POINTS`` or
``RECTILINEAR_GRID`` data set are read as a :class:`~hybridvr.RectilinearGrid` (so
they render with the direct sampler), ``STRUCTURED_GRID`` as a
:class:`~hybridvr.CurvilinearGrid`.
"""

from __future__ import annotations

import contextlib
import io
import re
import tempfile
import threading
from pathlib import Path

import numpy as np

from ..curvilinear import CurvilinearGrid
from ..errors import HybridVRError, ReadError
from ..mesh import CELL_BLOCKS, UnstructuredMesh
from ..rectilinear import RectilinearGrid
from . import _common
from ._content import mismatch, vtk_xml_type
from ._optional import require

__all__ = ["from_meshio", "read_meshio", "LINEAR_CELLS", "CORNER_CELLS", "MESHIO_FORMATS"]

#: meshio cell type -> (hybridvr block, node order applied to the block's columns).
LINEAR_CELLS = {
    "tetra": ("tetra", None),
    "tetra4": ("tetra", None),  # Exodus TETRA4
    "hexahedron": ("hexahedron", None),
    "wedge": ("wedge", (0, 2, 1, 3, 5, 4)),  # meshio (Gmsh) order -> VTK order
    "pyramid": ("pyramid", None),
    "voxel": ("hexahedron", (0, 1, 3, 2, 4, 5, 7, 6)),
}

#: Higher-order meshio cell types -> the linear block of their corner nodes.
CORNER_CELLS = {
    "tetra8": "tetra", "tetra10": "tetra", "tetra14": "tetra",
    "hexahedron9": "hexahedron", "hexahedron20": "hexahedron", "hexahedron24": "hexahedron",
    "hexahedron27": "hexahedron",
    "wedge12": "wedge", "wedge15": "wedge", "wedge18": "wedge",
    "pyramid13": "pyramid", "pyramid14": "pyramid",
}

#: format name -> (meshio submodule, what the file must start with, description)
MESHIO_FORMATS = {
    "vtu": ("vtu", (b"<?xml", b"<VTKFile"), "a VTK XML unstructured grid (<VTKFile type=\"UnstructuredGrid\">)"),
    "vtk": ("vtk", (b"# vtk DataFile Version",), "a legacy VTK file ('# vtk DataFile Version ...')"),
    "gmsh": ("gmsh", (b"$MeshFormat", b"$Comments"), "a Gmsh mesh ($MeshFormat ...)"),
    "xdmf": ("xdmf", (b"<?xml", b"<Xdmf"), "an XDMF file (<Xdmf ...>)"),
}

_GHOST = "vtkGhostType"
_PATCH_LOCK = threading.Lock()
_STRUCTURED = (b"STRUCTURED_POINTS", b"RECTILINEAR_GRID", b"STRUCTURED_GRID")


# --------------------------------------------------------------------------------------
# meshio.Mesh -> UnstructuredMesh
# --------------------------------------------------------------------------------------
def _block_cells(where, i, block, notes, skipped):
    """(hybridvr block name, (M, k) int64 connectivity) of one meshio block, or None."""
    ctype = block.type
    if ctype in LINEAR_CELLS:
        name, order = LINEAR_CELLS[ctype]
        data = np.asarray(block.data)
        k = CELL_BLOCKS[name][1]
        if data.ndim != 2 or data.shape[1] != k:
            raise ReadError(f"{where}: cells[{i}] ({ctype}) has shape {data.shape}, expected (M, {k})")
        if ctype == "voxel":
            notes.append(f"{len(data)} voxel cells converted to hexahedra (nodes reordered 0,1,3,2,4,5,7,6)")
        return name, (data if order is None else data[:, list(order)])
    if ctype in CORNER_CELLS:
        name = CORNER_CELLS[ctype]
        k = CELL_BLOCKS[name][1]
        data = np.asarray(block.data)
        notes.append(f"{len(data)} {ctype} cells linearized on their {k} corner nodes")
        return name, data[:, :k]
    dim = getattr(block, "dim", None)
    if dim is not None and dim < 3:
        skipped[ctype] = skipped.get(ctype, 0) + len(block.data)
        return None
    supported = ", ".join([*LINEAR_CELLS, *CORNER_CELLS])
    raise ReadError(f"{where}: cells[{i}]: {len(block.data)} cells of type {ctype!r}, a kind of 3-D cell hybridvr "
                    f"cannot render yet (it reads {supported})")


def _numeric(where, kind, name, values, length, notes):
    """A field as an (length,) or (length, c) numeric array, or None (skipped, noted)."""
    array = np.asarray(values)
    if array.dtype.kind not in "biuf":
        notes.append(f"{kind} field {name!r} of dtype {array.dtype} skipped (not numeric)")
        return None
    if array.ndim == 0 or array.shape[0] != length:
        raise ReadError(f"{where}: {kind} field {name!r} has shape {array.shape}, expected {length} values "
                        f"(one per {kind})")
    if array.ndim > 2:
        notes.append(f"{kind} field {name!r} of shape {array.shape} flattened to {(length, -1)}")
        array = array.reshape(length, -1)
    if array.ndim == 2 and array.shape[1] == 1:  # a scalar stored with one component (VTK SCALARS ... 1)
        array = array[:, 0]
    return array


def _drop_ghosts(cell_fields, point_fields, notes):
    """Mask of the cells to keep after vtkGhostType (None: keep all); removes the
    ghost flag fields."""
    if _GHOST in point_fields:
        del point_fields[_GHOST]
        notes.append(f"point field {_GHOST!r} not kept")
    if _GHOST not in cell_fields:
        return None
    ghost = np.asarray(cell_fields.pop(_GHOST)).ravel()
    dropped = int(np.count_nonzero(ghost))
    notes.append(f"dropped {dropped} ghost cells ({_GHOST} != 0)" if dropped else
                 f"cell field {_GHOST!r} (no ghost cells) not kept")
    return ghost == 0 if dropped else None


def _volume_blocks(source, mesh, notes):
    """[(block name, (M, k) connectivity)] of the 3-D blocks and their indices in mesh.cells."""
    blocks, kept_index, skipped = [], [], {}
    for i, block in enumerate(mesh.cells):
        converted = _block_cells(source, i, block, notes, skipped)
        if converted is not None:
            blocks.append(converted)
            kept_index.append(i)
    for ctype, count in skipped.items():
        notes.append(f"skipped {count} {ctype} cells (lower-dimensional)")
    if not blocks:
        had = ", ".join(f"{b.type}: {len(b.data)}" for b in mesh.cells) or "no cells"
        raise ReadError(f"{source}: no 3-D cells to render (it has {had})")
    return blocks, kept_index


def _topology(blocks):
    """(cell_types uint8, nodes per cell int64, flat connectivity int64) of the blocks."""
    codes = {name: code for name, (code, _) in CELL_BLOCKS.items()}
    types = np.concatenate([np.full(len(c), codes[name], np.uint8) for name, c in blocks])
    widths = np.concatenate([np.full(len(c), CELL_BLOCKS[name][1], np.int64) for name, c in blocks])
    connectivity = np.concatenate([np.asarray(c, dtype=np.int64).ravel() for _, c in blocks])
    return types, widths, connectivity


def _numeric_fields(source, kind, fields, length, notes):
    checked = ((name, _numeric(source, kind, name, values, length, notes)) for name, values in fields.items())
    return {name: values for name, values in checked if values is not None}


def _compact(source, points, connectivity, point_fields, notes):
    """Drop the points no cell uses (renumbering the connectivity and point fields)."""
    bad = (connectivity < 0) | (connectivity >= len(points))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ReadError(f"{source}: connectivity[{j}] = {connectivity[j]}, but there are only {len(points)} points")
    used = np.zeros(len(points), dtype=bool)
    used[connectivity] = True
    if used.all():
        return points, connectivity, point_fields
    notes.append(f"dropped {int((~used).sum())} points that no 3-D cell uses")
    remap = np.cumsum(used) - 1
    return points[used], remap[connectivity], {k: v[used] for k, v in point_fields.items()}


def from_meshio(mesh, *, source="mesh", field=None):
    """An :class:`~hybridvr.UnstructuredMesh` from a ``meshio.Mesh`` (see the module's rules).

    Parameters
    ----------
    mesh : meshio.Mesh
    source : str
        Named in errors and notes (the file's path when reading one).
    field : str or list of str, optional
        Keep only these point/cell fields.

    Returns
    -------
    UnstructuredMesh
        With ``read_notes``: what was converted, linearized, skipped or dropped.

    Raises
    ------
    ReadError
        If the mesh has no 3-D cell, has 3-D cells of an unsupported kind, or arrays of
        the wrong shape (naming `source`).

    Examples
    --------
    >>> import meshio, numpy as np
    >>> points = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [5, 5, 5]])
    >>> m = meshio.Mesh(points, [("triangle", [[0, 1, 2]]), ("tetra10", [[0, 1, 2, 3] + [0] * 6])])
    >>> mesh = from_meshio(m)
    >>> mesh.num_cells, mesh.num_points
    (1, 4)
    >>> for note in mesh.read_notes:
    ...     print(note)
    1 tetra10 cells linearized on their 4 corner nodes
    skipped 1 triangle cells (lower-dimensional)
    dropped 1 points that no 3-D cell uses
    """
    notes = []
    specs = _common.wanted_fields(field)
    points = np.asarray(mesh.points)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ReadError(f"{source}: points of shape {points.shape}, expected (N, 3)")
    blocks, kept_index = _volume_blocks(source, mesh, notes)
    if points.shape[1] == 2:
        raise ReadError(f"{source}: 2-D points (N, 2) with 3-D cells")
    types, widths, connectivity = _topology(blocks)
    cell_fields = {}
    for name, per_block in mesh.cell_data.items():
        arrays = [np.asarray(per_block[i]) for i in kept_index]
        cell_fields[str(name)] = np.concatenate(arrays) if len(arrays) > 1 else arrays[0]
    point_fields = {str(k): v for k, v in mesh.point_data.items()}
    keep = _drop_ghosts(cell_fields, point_fields, notes)
    point_fields, cell_fields = _common.keep_fields(source, point_fields, specs, also=cell_fields)
    point_fields = _numeric_fields(source, "point", point_fields, len(points), notes)
    cell_fields = _numeric_fields(source, "cell", cell_fields, len(types), notes)
    if keep is not None:
        if not keep.any():
            raise ReadError(f"{source}: every 3-D cell is a ghost cell ({_GHOST} != 0)")
        connectivity = connectivity[np.repeat(keep, widths)]
        types, widths = types[keep], widths[keep]
        cell_fields = {k: v[keep] for k, v in cell_fields.items()}
    points, connectivity, point_fields = _compact(source, points, connectivity, point_fields, notes)
    offsets = np.concatenate([[0], np.cumsum(widths)])
    result = _common.content_errors(source, UnstructuredMesh.from_vtk, points, connectivity, offsets, types,
                                    point_data=point_fields, cell_data=cell_fields)
    return _common.attach(result, notes)


# --------------------------------------------------------------------------------------
# Reading files
# --------------------------------------------------------------------------------------
def _voxel_tables():
    """(table, key, value) entries that make meshio 5.x read VTK_VOXEL cells: its VTK
    type maps, node counts and dimensions (meshio 5 has no voxel and drops them, or
    fails on them in legacy 4.2 files). Empty where meshio's internals differ."""
    try:
        from meshio import _common as mcommon, _mesh as mmesh, _vtk_common as mvtk
        from meshio.vtk import _vtk_42 as mvtk42
        tables = [(mvtk.vtk_to_meshio_type, 11, "voxel"), (mcommon.num_nodes_per_cell, "voxel", 8),
                  (mmesh.topological_dimension, "voxel", 3)]
        numnodes = mvtk42.vtk_type_to_numnodes
        if isinstance(numnodes, np.ndarray) and len(numnodes) > 11 and numnodes[11] in (-1, 8):
            tables.append((numnodes, 11, 8))
        return tables
    except (ImportError, AttributeError):
        return []


#: VTK type codes of 3-D cells; meshio dropping one of these is an error, not a note.
_VTK_3D_TYPES = {10, 11, 12, 13, 14, 15, 16, 24, 25, 26, 27, 29, 31, 32, 33, 42, *range(64, 68), *range(71, 75),
                 *range(78, 82)}


@contextlib.contextmanager
def _meshio_reading(path, notes):
    """Register VTK_VOXEL with meshio for one read (see :func:`_voxel_tables`) and
    collect the warnings meshio prints (on stderr, through rich) into `notes`."""
    captured = io.StringIO()
    with _PATCH_LOCK:
        tables = _voxel_tables()
        saved = [(table, key, table[key] if isinstance(table, np.ndarray) or key in table else None)
                 for table, key, _ in tables]
        for table, key, value in tables:
            table[key] = value
        try:
            with contextlib.redirect_stderr(captured):
                yield
        finally:
            for table, key, old in saved:
                if old is None:
                    table.pop(key, None)
                else:
                    table[key] = old
    for line in captured.getvalue().splitlines():
        line = line.strip().removeprefix("Warning: ")
        if not line:
            continue
        dropped = re.search(r"cannot handle \(type (\d+)\)", line)
        if dropped and int(dropped.group(1)) in _VTK_3D_TYPES:
            raise ReadError(f"{path}: holds cells of VTK type {dropped.group(1)}, 3-D cells that cannot be read yet")
        notes.append(f"meshio: {line}")


@contextlib.contextmanager
def _plain_file(path):
    """`path`, or a decompressed temporary copy of a ``.gz`` file (same name without .gz)."""
    if not _common.is_gzip(path):
        yield path
        return
    data = _common.read_bytes(path)
    with tempfile.TemporaryDirectory(prefix="hybridvr-") as folder:
        copy = Path(folder) / Path(path).stem
        copy.write_bytes(data)
        yield copy


def _sniff(path, fmt):
    _, starts, what = MESHIO_FORMATS[fmt]
    head = _common.head(path, 4096)
    if not head:
        raise ReadError(f"{path}: empty file, expected {what}")
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    if not any(text.startswith(s) for s in starts):
        raise mismatch(path, head, what, reading=fmt)
    if fmt == "vtu" and vtk_xml_type(head) not in ("UnstructuredGrid", None):
        raise mismatch(path, head, what, reading=fmt)
    return head


def _legacy_structured(path, mesh, kind, dims, specs, notes):
    """A legacy VTK structured data set as a RectilinearGrid or CurvilinearGrid."""
    nx, ny, nz = dims
    if min(dims) < 2:
        raise ReadError(f"{path}: {kind} DIMENSIONS {nx} {ny} {nz} is not a volume (an axis of one node)")
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.shape != (nx * ny * nz, 3):
        raise ReadError(f"{path}: {points.shape[0]} points, expected {nx} x {ny} x {nz} = {nx * ny * nz}")
    point_data = {str(k): np.asarray(v) for k, v in mesh.point_data.items()}
    cell_data = {str(k): np.concatenate([np.asarray(a) for a in v]) for k, v in mesh.cell_data.items()}
    point_data, cell_data = _common.keep_fields(path, point_data, specs, also=cell_data)
    point_data = {k: v for k, v in ((k, _numeric(path, "point", k, v, nx * ny * nz, notes))
                                    for k, v in point_data.items()) if v is not None}
    cells = (nx - 1) * (ny - 1) * (nz - 1)
    cell_data = {k: v for k, v in ((k, _numeric(path, "cell", k, v, cells, notes))
                                   for k, v in cell_data.items()) if v is not None}
    if kind != "STRUCTURED_GRID":  # fields flat with x fastest, which RectilinearGrid takes as they are
        axes = points[:nx, 0], points[:nx * ny:nx, 1], points[::nx * ny, 2]
        return _common.content_errors(path, RectilinearGrid, *axes, point_data=point_data, cell_data=cell_data)

    def ijk(values, n):  # flat x fastest -> (ni, nj, nk[, c])
        return values.reshape(tuple(n[::-1]) + values.shape[1:]).swapaxes(0, 2)

    return _common.content_errors(path, CurvilinearGrid, ijk(points, dims),
                                  point_data={k: ijk(v, dims) for k, v in point_data.items()},
                                  cell_data={k: ijk(v, (nx - 1, ny - 1, nz - 1)) for k, v in cell_data.items()})


def _xdmf_series(meshio, path, frame, notes):
    """The chosen step of an XDMF temporal collection as a meshio.Mesh."""
    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        points, cells = reader.read_points_cells()
        index = _common.frame_index(path, frame, reader.num_steps)
        time, point_data, cell_data = reader.read_data(index)
    notes.append(f"frame {index} of {reader.num_steps} (time {time})")
    return meshio.Mesh(points, cells, point_data=point_data, cell_data=cell_data)


class _EndOfFileGuard(io.BufferedReader):
    """A binary file that raises ReadError once its reader keeps asking for lines past
    the end. meshio's Gmsh reader loops over counts read from the file (``for _ in
    range(num_real_tags): f.readline()``): a damaged count such as 10^14 would spin at
    the end of the file for hours instead of failing."""

    #: Lines asked for at the end of the file before it is a ReadError (meshio asks a few).
    LIMIT = 1000

    def __init__(self, path, source):
        super().__init__(io.FileIO(path, "rb"))
        self._source, self._past_end = source, 0

    def readline(self, size=-1):
        line = super().readline(size)
        if not line and size != 0:
            self._past_end += 1
            if self._past_end > self.LIMIT:
                raise ReadError(f"{self._source}: damaged or cut short: a count in the file promises more lines "
                                "than it has (the reader kept reading past its end)")
        return line


def _read_gmsh(meshio, path, plain):
    """meshio's Gmsh reader on a file guarded against reading past its end."""
    try:
        from meshio.gmsh.main import read_buffer
    except ImportError:  # another meshio layout: its plain reader
        return meshio.gmsh.read(str(plain))
    with _EndOfFileGuard(plain, path) as stream:
        return read_buffer(stream)


def _read_with_meshio(meshio, path, plain, fmt, frame, notes):
    module = getattr(meshio, MESHIO_FORMATS[fmt][0])
    if fmt == "xdmf" and b'CollectionType="Temporal"' in _common.head(plain, 1 << 16):
        return _xdmf_series(meshio, plain, frame, notes)
    _common.frame_index(path, frame, 1)
    if fmt == "gmsh":
        return _read_gmsh(meshio, path, plain)
    return module.read(str(plain))


def read_meshio(path, fmt, *, field=None, frame=None):
    """Read a mesh file with meshio and convert it (see :func:`from_meshio`).

    Parameters
    ----------
    path : path-like
        The file (``.vtu``, ``.vtk`` and ``.msh`` may be gzip-compressed, ``.gz``).
    fmt : {'vtu', 'vtk', 'gmsh', 'xdmf'}
    field : str or list of str, optional
        Keep only these fields.
    frame : int, optional
        The time step of an XDMF time series (default 0); other files have one frame.

    Returns
    -------
    UnstructuredMesh, or RectilinearGrid / CurvilinearGrid for legacy structured VTK

    Raises
    ------
    ReadError
        Naming the file: content that does not match `fmt`, a damaged or cut-short
        file, no 3-D cells, an unsupported kind of 3-D cell.
    MissingDependencyError
        If meshio (or, for XDMF, h5py) is missing.

    Examples
    --------
    >>> import meshio, numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "one.vtu")
    >>> meshio.write(path, meshio.Mesh(np.eye(4, 3), [("tetra", [[0, 1, 2, 3]])],
    ...                                point_data={"T": [1.0, 2.0, 3.0, 4.0]}))
    >>> read_meshio(path, "vtu")
    UnstructuredMesh(4 points, cells={'tetra': 1}, fields=['T'])
    """
    meshio = require("meshio", f"{fmt} files")
    if fmt == "xdmf":
        require("h5py", "XDMF files")  # meshio's XDMF reader imports it for XML data too
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    if _common.is_gzip(path) and fmt == "xdmf":
        raise ReadError(f"{path}: compressed {fmt} files are not supported (decompress it first)")
    head = _sniff(path, fmt)
    specs = _common.wanted_fields(field)
    notes = []
    structured = re.search(rb"DATASET\s+(\w+)", head) if fmt == "vtk" else None
    with _plain_file(path) as plain:
        try:
            with _meshio_reading(path, notes):
                mesh = _read_with_meshio(meshio, path, plain, fmt, frame, notes)
        except HybridVRError:
            raise
        except Exception as exc:  # meshio raises many kinds on damaged files (ReadError, ValueError, ...)
            detail = f"{type(exc).__name__}: {exc}" if str(exc).strip() else f"meshio's {type(exc).__name__}"
            raise ReadError(f"{path}: cannot be read as {MESHIO_FORMATS[fmt][2]}: damaged, cut short, or using "
                            f"a feature meshio does not read ({detail})") from exc
    if structured and structured.group(1).upper() in _STRUCTURED:
        kind = structured.group(1).upper().decode()
        found = re.search(rb"DIMENSIONS\s+(\d+)\s+(\d+)\s+(\d+)", head)
        if not found:
            raise ReadError(f"{path}: {kind} without DIMENSIONS in its header")
        dims = tuple(int(d) for d in found.groups())
        return _common.attach(_legacy_structured(path, mesh, kind, dims, specs, notes), notes)
    result = from_meshio(mesh, source=str(path), field=field)
    return _common.attach(result, notes + result.read_notes)
