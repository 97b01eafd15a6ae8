"""VTK XML files through the vtk package, whole (:func:`read_vtk`); one share per rank
is :func:`hybridvr.io.vtkshares.read_rank_pieces`, built from this module's index and
piece readers.

- Single data sets: ``.vti`` (ImageData), ``.vtr`` (RectilinearGrid), ``.vts``
  (StructuredGrid), ``.vtp`` (PolyData), read by VTK's XML readers and converted by
  :func:`hybridvr.io.vtkobjects.from_vtk`'s rules.
- Multi-piece files: ``.pvti``, ``.pvtr``, ``.pvts``, ``.pvtu`` list their piece files;
  ``.vtm`` / ``.vtmb`` (vtkMultiBlockDataSet) list their block files. hybridvr reads the
  index itself and each piece with the serial reader, so that a whole read and a
  per-rank read are built from the same pieces the same way: structured pieces (ghost
  layers cropped) are put together into one grid, other pieces are merged by
  :func:`hybridvr.io.vtkobjects.merge`.
- ``.pvd`` (ParaView collection): ``<DataSet timestep= part= file=>`` entries; `frame`
  picks a timestep and its parts, read by :func:`hybridvr.io.load`, are merged.

VTK readers report problems on VTK's output window and return an empty output instead
of raising: every read here captures that output (nothing reaches stderr) and turns
its first error into a ReadError naming the file; warnings become read notes.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import re
import threading
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FieldError, MissingDependencyError, ReadError
from . import _common
from ._content import VTK_XML_FORMATS, mismatch, vtk_xml_type
from ._optional import require
from ._vtkxml import check_sizes
from .vtkobjects import (GHOST, LowerDimensional, StructuredPatch, convert, crop_ghosts, merge, patch_data,
                         structured_patch)

__all__ = ["read_vtk", "read_rank_pieces", "balanced_runs", "VTK_FORMATS", "PIECE_FORMATS"]


def __getattr__(name):
    """read_rank_pieces and balanced_runs live in :mod:`hybridvr.io.vtkshares` (which
    imports this module) and stay importable from here."""
    if name in ("read_rank_pieces", "balanced_runs"):
        from . import vtkshares

        return getattr(vtkshares, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: format name -> the <VTKFile type=...> its files have
XML_TYPES = {"vti": "ImageData", "vtr": "RectilinearGrid", "vts": "StructuredGrid", "vtp": "PolyData",
             "vtu": "UnstructuredGrid", "pvti": "PImageData", "pvtr": "PRectilinearGrid",
             "pvts": "PStructuredGrid", "pvtu": "PUnstructuredGrid", "vtm": "vtkMultiBlockDataSet",
             "pvd": "Collection"}
#: Formats read here.
VTK_FORMATS = ("vti", "vtr", "vts", "vtp", "pvti", "pvtr", "pvts", "pvtu", "vtm", "pvd")
#: Formats made of several files, which per-rank reads split by file.
PIECE_FORMATS = ("pvti", "pvtr", "pvts", "pvtu", "vtm", "pvd")
STRUCTURED = ("pvti", "pvtr", "pvts")
#: XML data set type -> the VTK reader of such a file
READERS = {"ImageData": "vtkXMLImageDataReader", "RectilinearGrid": "vtkXMLRectilinearGridReader",
           "StructuredGrid": "vtkXMLStructuredGridReader", "UnstructuredGrid": "vtkXMLUnstructuredGridReader",
           "PolyData": "vtkXMLPolyDataReader"}
#: The extension of each XML type, to say which one a mislabelled file should have.
EXTENSION_OF = {kind: f".{fmt}" for kind, fmt in VTK_XML_FORMATS.items()}
#: Older names of the multiblock type that the same layout carries.
_MULTIBLOCK_TYPES = ("vtkMultiBlockDataSet", "vtkMultiGroupDataSet")

_OUTPUT_LOCK = threading.Lock()  # VTK's output window and logger are process-wide
_MESSAGE = re.compile(r"^(ERROR|WARNING|Warning|Generic Warning): In (?:.*?), line \d+\n(.*?)(?:\n\n|\Z)",
                      re.MULTILINE | re.DOTALL)


class NotUniform(Exception):
    """A rank's pieces cannot be read as the same kind of data as the whole file
    (structured pieces that do not make one block): rank 0 reads and splits instead."""


# --------------------------------------------------------------------------------------
# Running VTK's readers
# --------------------------------------------------------------------------------------
def _messages(text):
    """[(level, first line)] of the errors and warnings VTK wrote, without the
    'vtkClass (0x...): ' prefix."""
    found = []
    for level, body in _MESSAGE.findall(text):
        line = re.sub(r"^\w+ \(0x[0-9a-fA-F]+\): ", "", body.strip()).split("\n")[0].strip()
        found.append(("error" if level == "ERROR" else "warning", line))
    return found


@contextlib.contextmanager
def _captured_output(messages):
    """VTK's errors and warnings go into `messages` while the block runs, not to
    stderr (its output window and its logger both print there)."""
    core = importlib.import_module("vtkmodules.vtkCommonCore")
    with _OUTPUT_LOCK:
        window, previous = core.vtkStringOutputWindow(), core.vtkOutputWindow.GetInstance()
        verbosity = core.vtkLogger.GetCurrentVerbosityCutoff()
        core.vtkOutputWindow.SetInstance(window)
        core.vtkLogger.SetStderrVerbosity(core.vtkLogger.VERBOSITY_OFF)
        try:
            yield
        finally:
            core.vtkLogger.SetStderrVerbosity(verbosity)
            core.vtkOutputWindow.SetInstance(previous)
            messages.extend(_messages(window.GetOutput()))


def _run(step, path, what, notes):
    """Run one reader step (UpdateInformation or Update); an error VTK reports is a
    ReadError naming `path`, a warning a note."""
    messages = []
    with _captured_output(messages):
        step()
    errors = [text for level, text in messages if level == "error"]
    if errors:
        raise ReadError(f"{path}: cannot be read as {what}: damaged or cut short (vtk: {errors[0]})")
    notes.extend(f"vtk: {text}" for _, text in messages)


def _head(path):
    head = _common.head(path, 4096)
    if not head:
        raise ReadError(f"{path}: empty file, expected a VTK XML file (<VTKFile type=...>)")
    return head


def _sniff(path, expected):
    """The <VTKFile type=...> of `path`, which must be one of `expected`; anything else
    (not XML, another type) is a ReadError naming the file."""
    head = _head(path)
    kind = vtk_xml_type(head)
    if kind not in expected:
        wanted = " or ".join(f"{t} ({EXTENSION_OF[t]})" for t in expected if t in EXTENSION_OF)
        raise mismatch(path, head, f"a VTK XML {wanted} file", reading=VTK_XML_FORMATS.get(expected[0]))
    return kind


def _check_end(path):
    """A VTK XML file ends with </VTKFile>: one cut short after its data is not read
    as complete (VTK's reader takes it without a word)."""
    with open(path, "rb") as stream:
        stream.seek(max(path.stat().st_size - 256, 0))
        tail = stream.read()
    if b"</VTKFile>" not in tail:
        raise ReadError(f"{path}: cut short: the file does not end with </VTKFile>")


def _select_arrays(reader, path, specs):
    """Let the reader read only the arrays `specs` asks for (and the ghost flags)."""
    selections = (reader.GetPointDataArraySelection(), reader.GetCellDataArraySelection())
    names = [[s.GetArrayName(i) for i in range(s.GetNumberOfArrays())] for s in selections]
    fields = [{n: None for n in group if n != GHOST} for group in names]
    keep = _common.keep_fields(path, fields[0], specs, also=fields[1])
    for selection, group, wanted in zip(selections, names, keep):
        for name in group:
            if name != GHOST and name not in wanted:
                selection.DisableArray(name)


def read_xml_dataset(path, expected, specs, notes):
    """The VTK data object of one serial VTK XML file (`expected`: the XML types allowed)."""
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    kind = _sniff(path, expected)
    _check_end(path)
    check_sizes(path)  # VTK aborts the process on a size it cannot allocate
    xml = importlib.import_module("vtkmodules.vtkIOXML")
    reader = getattr(xml, READERS[kind])()
    reader.SetFileName(str(path))
    what = f"a VTK XML {kind} file"
    _run(reader.UpdateInformation, path, what, notes)
    if specs is not None:
        _select_arrays(reader, path, specs)
    _run(reader.Update, path, what, notes)
    data = reader.GetOutput()
    if data is None:
        raise ReadError(f"{path}: cannot be read as {what} (the reader gave no data)")
    return data


# --------------------------------------------------------------------------------------
# Index files: the pieces of .pvt* files, the blocks of .vtm files, the parts of .pvd files
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PieceIndex:
    """What a multi-piece file lists, read from it alone.

    Attributes
    ----------
    path : Path
        The index file.
    fmt : str
        Its format name (``'pvtu'``, ``'pvti'``, ``'vtm'``, ``'pvd'`` ...).
    files : list of Path
        One per piece (block, part), in file order.
    labels : list of str
        How notes and errors name each piece, e.g. ``"piece 2 (run_2.vti)"``.
    extents : list of (lo, hi) or None
        Structured pieces: the nodes each piece owns (its extent less the ghost layers
        inside the whole extent), from which the header tells their cell counts.
    notes : list of str
        What reading the index found (empty blocks, the timestep chosen).
    """

    path: Path
    fmt: str
    files: list
    labels: list
    extents: list | None = None
    notes: tuple = ()

    @property
    def cells(self):
        """Cells per piece from the header, or None when it does not tell them."""
        if self.extents is None:
            return None
        return [_cells(lo, hi) for lo, hi in self.extents]


def _cells(lo, hi):
    """Cells of the extent [lo, hi) (0 if it is empty along an axis)."""
    count = 1
    for l, h in zip(lo, hi):
        count *= max(h - l, 0)
    return count


def _xml_root(path, types):
    data = _common.read_bytes(path)
    _sniff(path, types)
    try:
        return ElementTree.fromstring(data)
    except ElementTree.ParseError as exc:
        raise ReadError(f"{path}: not well-formed XML ({exc})") from None


def _ints(path, element, name, count):
    text = element.get(name)
    try:
        values = [int(v) for v in text.split()]
    except (AttributeError, ValueError):
        values = []
    if len(values) != count:
        raise ReadError(f"{path}: <{element.tag} {name}={text!r}>, expected {count} integers")
    return values


def _piece_file(path, element, what):
    source = element.get("Source") or element.get("file")
    if not source:
        raise ReadError(f"{path}: a <{element.tag}> without a file name ({what})")
    return path.parent / source


def _parallel_index(path, fmt):
    kind = XML_TYPES[fmt]
    root = _xml_root(path, (kind,))
    grid = root.find(kind)
    if grid is None:
        raise ReadError(f"{path}: no <{kind}> element")
    pieces = grid.findall("Piece")
    if not pieces:
        raise ReadError(f"{path}: no <Piece> in <{kind}>")
    files = [_piece_file(path, p, f"piece {i}") for i, p in enumerate(pieces)]
    labels = [f"piece {i} ({p.get('Source')})" for i, p in enumerate(pieces)]
    if fmt not in STRUCTURED:
        return PieceIndex(path, fmt, files, labels)
    whole = _ints(path, grid, "WholeExtent", 6)
    ghost = _ints(path, grid, "GhostLevel", 1)[0] if grid.get("GhostLevel", "").strip() else 0
    extents = [_ints(path, piece, "Extent", 6) for piece in pieces]
    owned = extents if ghost == 0 else _owned_extents(whole, extents, ghost)
    if owned is None:  # the header does not tell which nodes each piece owns
        return PieceIndex(path, fmt, files, labels)
    return PieceIndex(path, fmt, files, labels, [(e[0::2], e[1::2]) for e in owned])


def _owned_extents(whole, extents, ghost):
    """The extents the pieces own, less their ghost layers, when the pieces are those
    VTK's parallel writers make (vtkExtentTranslator's split, grown by the ghost
    level and clipped to the whole extent: a ghost layer at the whole extent's
    boundary is clipped away, so the header alone cannot tell); else None."""
    execution = importlib.import_module("vtkmodules.vtkCommonExecutionModel")
    translator = execution.vtkExtentTranslator()
    owned = []
    for i, extent in enumerate(extents):
        grown, own = [0] * 6, [0] * 6
        mode = translator.GetSplitMode()
        translator.PieceToExtentThreadSafe(i, len(extents), ghost, list(whole), grown, mode, 0)
        translator.PieceToExtentThreadSafe(i, len(extents), 0, list(whole), own, mode, 0)
        if grown != list(extent):
            return None
        owned.append(own)
    return owned


def _multiblock_index(path):
    root = _xml_root(path, _MULTIBLOCK_TYPES)
    files, labels, notes, leaf = [], [], [], 0
    for element in root.iter():
        if element.tag != "DataSet":
            continue
        name = element.get("name")
        label = f"block {leaf}" + (f" ({name})" if name else "")
        leaf += 1
        if element.get("file"):
            files.append(_piece_file(path, element, label))
            labels.append(f"{label} ({element.get('file')})")
        else:
            notes.append(f"{label}: empty, skipped")
    if not files:
        raise ReadError(f"{path}: no block with a file (it has {leaf} empty blocks)")
    return PieceIndex(path, "vtm", files, labels, notes=tuple(notes))


def _number(path, entry, name, default):
    text = entry.get(name)
    if text is None or not text.strip():
        return default
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not math.isfinite(value):
        raise ReadError(f"{path}: <DataSet {name}={text!r}>, expected a finite number")
    return value


def _collection_index(path, frame):
    root = _xml_root(path, ("Collection",))
    entries = list(root.iter("DataSet"))
    if not entries:
        raise ReadError(f"{path}: no <DataSet> in the collection")
    steps = [_number(path, e, "timestep", 0.0) for e in entries]
    times = sorted(set(steps))
    index = _common.frame_index(path, frame, len(times))
    chosen = [e for e, t in zip(entries, steps) if t == times[index]]
    chosen.sort(key=lambda e: _number(path, e, "part", 0.0))  # stable: file order within a part number
    files = [_piece_file(path, e, f"timestep {times[index]}") for e in chosen]
    for file in files:
        if file.suffix.lower() == ".pvd":
            raise ReadError(f"{path}: part {file.name} is a .pvd collection itself (not supported)")
    labels = [f"part {e.get('part', i)} ({e.get('file')})" for i, e in enumerate(chosen)]
    note = f"timestep {index} of {len(times)} (time {times[index]:g}): {len(files)} part{'s' * (len(files) != 1)}"
    return PieceIndex(path, "pvd", files, labels, notes=(note,))


def read_index(path, fmt, frame=None):
    """The :class:`PieceIndex` of a multi-piece file (its pieces are not opened)."""
    if fmt == "pvd":
        return _collection_index(path, frame)
    _common.frame_index(path, frame, 1)
    return _multiblock_index(path) if fmt == "vtm" else _parallel_index(path, fmt)


# --------------------------------------------------------------------------------------
# Reading pieces
# --------------------------------------------------------------------------------------
@contextlib.contextmanager
def _about(index, label):
    """Errors reading a piece name the index file and the piece first."""
    try:
        yield
    except LowerDimensional:
        raise
    except MissingDependencyError:
        raise
    except (ReadError, FieldError) as exc:
        raise type(exc)(f"{index.path}: {label}: {exc}") from exc


def read_piece(index, i, specs, notes):
    """The VTK data object of piece `i` of a .pvt* or .vtm file (tests watch this to see
    which files a rank opens)."""
    expected = (XML_TYPES[index.fmt][1:],) if index.fmt.startswith("pvt") else tuple(READERS)
    return read_xml_dataset(index.files[i], expected, specs, notes)


def _piece_notes(label, notes):
    return [f"{label}: {n}" for n in notes]


def _read_blocks(index, which, specs, field, notes):
    """[(label, data)] of the pieces `which`, empty and lower-dimensional ones skipped."""
    from . import load  # the parts of a .pvd file may be any format load() reads

    blocks = []
    for i in which:
        label, own = index.labels[i], []
        try:
            with _about(index, label):
                if index.fmt == "pvd":
                    data = load(index.files[i], field=field)
                    own = list(getattr(data, "read_notes", []))
                else:
                    data = convert(read_piece(index, i, specs, own), str(index.files[i]), specs, own)
        except LowerDimensional as exc:
            notes.append(f"{label}: {exc.reason}, skipped")
            continue
        notes.extend(_piece_notes(label, own))
        blocks.append((label, data))
    return blocks


def assemble(patches, source, notes):
    """One patch of `patches` (index space, no ghosts) when they tile a box exactly;
    None when they do not (gaps, overlaps, or mixed kinds). Fields that not every
    patch has are left out (noted)."""
    if len(patches) == 1:
        return patches[0]
    if len({p.axes is None for p in patches}) > 1:
        return None
    lo = np.min([p.lo for p in patches], axis=0)
    hi = np.max([np.add(p.lo, p.dims) - 1 for p in patches], axis=0)
    dims = tuple(int(d) for d in hi - lo + 1)
    cells = tuple(d - 1 for d in dims)
    if sum(p.num_cells for p in patches) != int(np.prod(cells)):
        return None
    covered = np.zeros(cells, dtype=bool)
    places = []
    for p in patches:
        start = np.subtract(p.lo, lo)
        node = tuple(slice(s, s + d) for s, d in zip(start, p.dims))
        cell = tuple(slice(s, s + d - 1) for s, d in zip(start, p.dims))
        if covered[cell].any():
            return None
        covered[cell] = True
        places.append((node, cell))
    first = patches[0]

    def put(name, kind, shape, where):
        values = [getattr(p, kind)[name] for p in patches]
        extra = values[0].shape[3:]
        dtype = np.result_type(*values)
        # x fastest in memory, as VTK stores a whole grid
        out = np.empty(tuple(shape[::-1]) + extra, dtype).transpose((2, 1, 0) + tuple(range(3, 3 + len(extra))))
        for v, (node, cell) in zip(values, places):
            out[node if where == "node" else cell] = v
        return out

    def names(kind):
        every = dict.fromkeys(n for p in patches for n in getattr(p, kind))
        shared = [n for n in every if all(n in getattr(p, kind) for p in patches)
                  and len({getattr(p, kind)[n].shape[3:] for p in patches}) == 1]
        notes.extend(f"{kind.split('_')[0]} field {n!r} not kept: not in every piece with one shape"
                     for n in every if n not in shared)
        return shared

    point_data = {n: put(n, "point_data", dims, "node") for n in names("point_data")}
    cell_data = {n: put(n, "cell_data", cells, "cell") for n in names("cell_data")}
    if first.axes is not None:
        axes = [np.empty(d) for d in dims]
        for p, (node, _) in zip(patches, places):
            for a in range(3):
                axes[a][node[a]] = p.axes[a]
        for p, (node, _) in zip(patches, places):  # shared node layers: the pieces must agree
            for a in range(3):
                if not np.array_equal(axes[a][node[a]], p.axes[a]):
                    raise ReadError(f"{source}: the pieces disagree on the {'xyz'[a]} coordinates of shared nodes")
        return StructuredPatch(tuple(int(v) for v in lo), point_data, cell_data, axes=axes)
    points = np.empty(dims + (3,))
    for p, (node, _) in zip(patches, places):
        points[node] = p.points
    return StructuredPatch(tuple(int(v) for v in lo), point_data, cell_data, points=points)


def _read_structured(index, which, specs, notes, *, exact):
    """One grid of structured pieces `which`: ghost layers cropped and the pieces put
    together. When they do not make one block: NotUniform if `exact` (a per-rank
    read), else every piece as hexahedra, merged (noted)."""
    source = str(index.path)
    pieces = []
    for i in which:
        label, own = index.labels[i], []
        with _about(index, label):
            data = read_piece(index, i, specs, own)
            try:
                patch = structured_patch(data, str(index.files[i]), specs, own, piece=True)
            except LowerDimensional as exc:
                notes.append(f"{label}: {exc.reason}, skipped")
                continue
            cropped = crop_ghosts(patch, str(index.files[i]), own)
        notes.extend(_piece_notes(label, own))
        pieces.append((label, str(index.files[i]), patch, cropped))
    patches = [cropped for *_, cropped in pieces]
    if patches and all(p is not None for p in patches):
        whole = assemble(patches, source, notes)
        if whole is not None:
            return whole.increasing(notes).grid(source)
    if exact:
        raise NotUniform(source)
    grids = []
    for label, file, patch, cropped in pieces:
        own = []
        grid = cropped.increasing(own).grid(file) if cropped is not None else patch_data(patch, file, own)
        notes.extend(_piece_notes(label, own))
        grids.append((label, grid))
    if grids:
        notes.append("the pieces do not make one block of cells: merged as hexahedra")
    return merge(grids, source, notes, kind="mesh")


def read_share(index, which, specs, field, notes, *, kind=None, exact=False):
    """The data of pieces `which` of a multi-piece file (all of them: the whole file).

    `kind` (see :func:`~hybridvr.io.vtkobjects.merge`) and `exact` make a rank's share
    the same kind of data as the whole file is."""
    if index.fmt in STRUCTURED:
        return _read_structured(index, which, specs, notes, exact=exact)
    blocks = _read_blocks(index, which, specs, field, notes)
    if index.fmt == "pvtu":
        kind = "mesh"
    return merge(blocks, str(index.path), notes, kind=kind)


def read_vtk(path, fmt, *, field=None, frame=None):
    """Read a VTK XML file (or a .pvd collection) whole.

    Parameters
    ----------
    path : path-like
    fmt : {'vti', 'vtr', 'vts', 'vtp', 'pvti', 'pvtr', 'pvts', 'pvtu', 'vtm', 'pvd'}
    field : str or list of str, optional
        Keep only these fields (the readers read no other array).
    frame : int, optional
        The timestep of a .pvd collection (default 0; negative counts from the end);
        other files have one frame.

    Returns
    -------
    RectilinearGrid, CurvilinearGrid, UnstructuredMesh or PointCloud
        With ``read_notes``.

    Raises
    ------
    ReadError
        Naming the file (and the piece): content that does not match the extension, a
        damaged or cut-short file, a missing piece file, a frame out of range, nothing
        to render.
    FieldError
        A requested field the file does not have.
    MissingDependencyError
        If the vtk package is missing.

    Examples
    --------
    >>> import numpy as np, os, tempfile
    >>> from vtkmodules.vtkCommonDataModel import vtkImageData
    >>> from vtkmodules.vtkIOXML import vtkXMLImageDataWriter
    >>> from vtkmodules.util.numpy_support import numpy_to_vtk
    >>> image = vtkImageData(); image.SetDimensions(3, 3, 2); image.SetOrigin(1.0, 0.0, 0.0)
    >>> values = numpy_to_vtk(np.arange(18.0)); values.SetName("rho")
    >>> _ = image.GetPointData().AddArray(values)
    >>> path = os.path.join(tempfile.mkdtemp(), "rho.vti")
    >>> writer = vtkXMLImageDataWriter(); writer.SetFileName(path); writer.SetInputData(image)
    >>> writer.Write()
    1
    >>> read_vtk(path, "vti")
    RectilinearGrid(dims=(3, 3, 2), bounds=(1.0, 3.0, 0.0, 2.0, 0.0, 1.0), fields=['rho'])
    """
    path = Path(path)
    if fmt != "pvd":
        require("vtkmodules", f"{fmt} files")
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    specs = _common.wanted_fields(field)
    notes = []
    if fmt in PIECE_FORMATS:
        index = read_index(path, fmt, frame)
        notes.extend(index.notes)
        data = read_share(index, range(len(index.files)), specs, field, notes)
    else:
        _common.frame_index(path, frame, 1)
        data = convert(read_xml_dataset(path, (XML_TYPES[fmt],), specs, notes), str(path), specs, notes)
    return _common.attach(data, notes)
