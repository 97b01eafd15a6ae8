"""HDF5 files (``.h5``, ``.hdf5``) through h5py: a volume as a uniform
:class:`~hybridvr.RectilinearGrid`, or particles as a :class:`~hybridvr.PointCloud`.

The convention, in the group ``dataset=`` names (default: the file's root group; a
``dataset=`` that names a dataset reads that dataset, with its siblings as below):

Point cloud
    The group has an (N, 3) dataset named ``positions`` (or ``position``, ``pos``,
    ``coordinates``, ``coords``, ``points``, ``xyz``; any case). Every other dataset of
    the group shaped (N,) or (N, k) is a field of the same name; the others are skipped
    with a note.
Grid
    Otherwise the group's 3-D datasets (or 4-D, with a last axis of components) that
    share one shape are node fields of a uniform grid, named as the datasets
    (``dataset=`` picks one). Attributes ``spacing`` and ``origin`` (3 numbers, x y z)
    on the dataset or else on its group place the grid (``spacing=`` / ``origin=``
    override them, with a note); ``order`` is as for ``.npy`` (default ``"xyz"``:
    ``data[i, j, k]`` is node (x_i, y_j, z_k)).

Subgroups are not searched: name one with ``dataset="/group"``. Requires h5py
(``pip install "hybridvr[io]"``).

The layout (which datasets, what shape, where) is found from the file's metadata before
any array is read, so :func:`read_hdf5_pieces` can read one rank's piece alone: the
hyperslab of its grid block, or its rows of a point cloud.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from ..errors import HybridVRError, InvalidParameterError, ReadError
from ..points import PointCloud
from ..rectilinear import RectilinearGrid, block_ranges
from . import _common, arrays
from ._content import mismatch
from ._optional import require

__all__ = ["read_hdf5", "read_hdf5_pieces", "POSITION_NAMES"]

#: Names (lower case) of the dataset that holds a point cloud's positions.
POSITION_NAMES = ("positions", "position", "pos", "coordinates", "coords", "points", "xyz")

_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def _describe(group):
    import h5py
    items = []
    for name, item in group.items():
        if isinstance(item, h5py.Dataset):
            items.append(f"{name} {item.shape} {item.dtype}")
        else:
            items.append(f"{name}/ (group)")
    return ", ".join(items) or "nothing"


def _triple(path, owner, key):
    if key not in owner.attrs:
        return None
    value = np.asarray(owner.attrs[key])
    if value.shape != (3,) or value.dtype.kind not in "iuf" or not np.isfinite(value).all() \
            or (key == "spacing" and (value <= 0).any()):
        rule = "3 finite numbers > 0" if key == "spacing" else "3 finite numbers"
        raise ReadError(f"{path}: {owner.name} attribute {key!r} = {value.tolist()!r}, expected {rule} (x, y, z)")
    return tuple(float(v) for v in value)


def _placement(path, datasets, key, given, notes):
    """`key` ("spacing" / "origin") from the datasets' attributes (which must agree),
    else from their group's; `given` overrides both."""
    found = {(d.name, value) for d in datasets for value in [_triple(path, d, key)] if value is not None}
    if len({value for _, value in found}) > 1:
        raise ReadError(f"{path}: the volumes disagree on their {key!r} attribute "
                        f"({', '.join(f'{n} {v}' for n, v in sorted(found))}); choose one with dataset=")
    stored = next(iter(found))[1] if found else _triple(path, datasets[0].parent, key)
    if given is not None:
        if stored is not None:
            notes.append(f"{key}= {tuple(given)} given; the file's {key} {stored} is not used")
        return given
    return stored


def _cloud(path, group, positions, specs, notes):
    """The layout of a point cloud: its positions and the datasets of its fields."""
    import h5py
    n = positions.shape[0]
    fields = {}
    for name, item in group.items():
        if item.name == positions.name:
            continue
        if isinstance(item, h5py.Dataset) and item.ndim in (1, 2) and item.shape[0] == n \
                and item.dtype.kind in "biuf":
            fields[name] = item.name
        else:
            what = "a group" if not isinstance(item, h5py.Dataset) else f"shape {item.shape} dtype {item.dtype}"
            notes.append(f"{item.name} ({what}) is not a per-point field of the {n} points: skipped")
    fields, _ = _common.keep_fields(path, fields, specs)
    return _Layout("cloud", positions.name, fields, n=n)


def _volume_datasets(group, chosen):
    import h5py
    if chosen is not None:
        return [chosen]
    volumes = [item for item in group.values() if isinstance(item, h5py.Dataset) and item.ndim in (3, 4)
               and item.dtype.kind in "biuf"]
    return volumes


def _grid(path, group, chosen, specs, options, notes):
    """The layout of a grid: its volume datasets, dims, order and placement."""
    volumes = _volume_datasets(group, chosen)
    if not volumes:
        raise ReadError(f"{path}: {group.name} has no (N, 3) positions dataset (named one of "
                        f"{', '.join(POSITION_NAMES)}) and no 3-D dataset; it holds {_describe(group)}")
    shapes = {v.shape for v in volumes}
    if len(shapes) > 1:
        raise ReadError(f"{path}: {group.name} holds 3-D datasets of different shapes "
                        f"({', '.join(f'{v.name} {v.shape}' for v in volumes)}); choose one with dataset=")
    first = volumes[0]
    order = arrays._order(options.get("order"), "xyz")
    dims = arrays._node_dims(path, first.shape, order)
    spacing = _placement(path, volumes, "spacing", options.get("spacing"), notes)
    origin = _placement(path, volumes, "origin", options.get("origin"), notes)
    if chosen is not None:
        name = options.get("field") if isinstance(options.get("field"), str) else Path(first.name).name
        fields = {name: first.name}
    else:
        fields = {Path(v.name).name: v.name for v in volumes}
        fields, _ = _common.keep_fields(path, fields, specs)
    if any(group.file[v].dtype.kind != "f" for v in fields.values()):
        notes.append("integer volumes are converted to float64 in memory")
    return _Layout("grid", None, fields, dims=dims, order=order,
                   origin=(0.0, 0.0, 0.0) if origin is None else origin,
                   spacing=(1.0, 1.0, 1.0) if spacing is None else spacing)


class _Layout:
    """What to read from the file, found from its metadata alone (no array read)."""

    def __init__(self, kind, positions, fields, *, n=None, dims=None, order=None, origin=None, spacing=None):
        self.kind, self.positions, self.fields, self.n = kind, positions, fields, n
        self.dims, self.order, self.origin, self.spacing = dims, order, origin, spacing


def _layout(path, handle, dataset, specs, options, notes):
    import h5py
    target = handle if dataset is None else _lookup(path, handle, dataset)
    if isinstance(target, h5py.Dataset):
        group, chosen = target.parent, target
        if chosen.ndim == 2 and chosen.shape[1] == 3:
            return _cloud(path, group, chosen, specs, notes)
        if chosen.ndim not in (3, 4):
            raise ReadError(f"{path}: dataset {chosen.name} has shape {chosen.shape}; expected a volume "
                            "(3-D, or 4-D with components) or (N, 3) positions")
        return _grid(path, group, chosen, None, options, notes)
    group = target
    positions = next((item for name, item in group.items() if name.lower() in POSITION_NAMES
                      and isinstance(item, h5py.Dataset) and item.ndim == 2 and item.shape[1] == 3), None)
    if positions is not None:
        return _cloud(path, group, positions, specs, notes)
    return _grid(path, group, None, specs, options, notes)


def _read(path, handle, layout, part=None):
    """The data `layout` describes: all of it, or rows ``part = (a, b)`` of a cloud, or
    the cells ``part = (lo, hi)`` of a grid (with their nodes)."""
    if layout.kind == "cloud":
        rows = slice(None) if part is None else slice(*part)
        fields = {name: handle[d][rows] for name, d in layout.fields.items()}
        return _common.content_errors(path, PointCloud, handle[layout.positions][rows], fields)
    axes = RectilinearGrid.uniform(np.array(layout.dims), origin=layout.origin, spacing=layout.spacing).axes
    if part is None:
        fields = {name: handle[d][()] for name, d in layout.fields.items()}
    else:
        nodes = tuple(slice(lo, hi + 1) for lo, hi in zip(*part))
        axes = tuple(a[s] for a, s in zip(axes, nodes))
        stored = nodes if layout.order == "xyz" else nodes[::-1]
        fields = {name: handle[d][stored] for name, d in layout.fields.items()}  # the hyperslab only
    return RectilinearGrid(*axes, point_data=fields, order=layout.order)


@contextlib.contextmanager
def _opened(path):
    """The open h5py.File of `path` (checked to be HDF5); damage becomes a ReadError."""
    h5py = require("h5py", "HDF5 files")
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    head = _common.head(path, 4096)
    if not head.startswith(_HDF5_MAGIC) and not h5py.is_hdf5(str(path)):
        raise mismatch(path, head, f"an HDF5 file ({_HDF5_MAGIC!r})", reading="hdf5")
    try:
        with h5py.File(path, "r") as handle:
            yield handle
    except HybridVRError:
        raise
    except Exception as exc:  # h5py on a damaged file: OSError, KeyError, ..., or objects that are None
        raise ReadError(f"{path}: not a readable HDF5 file, damaged or cut short ({type(exc).__name__}: {exc})") \
            from None


def read_hdf5(path, *, dataset=None, field=None, order=None, spacing=None, origin=None):
    """Read a volume or a point cloud from an HDF5 file (see the module's convention).

    Parameters
    ----------
    path : path-like
    dataset : str, optional
        Path inside the file of the dataset or group to read (default: the root).
    field : str or list of str, optional
        Keep only these fields; with a `dataset` that names a volume, the name to give
        its field (default: the dataset's name).
    order : {'xyz', 'zyx'}, optional
        Axis order of volume datasets (default ``'xyz'``).
    spacing, origin : 3 floats, optional
        Override the file's ``spacing`` / ``origin`` attributes (default 1 and 0).

    Returns
    -------
    RectilinearGrid or PointCloud

    Raises
    ------
    ReadError
        Naming the file: not HDF5 or damaged, no such `dataset`, nothing that follows
        the convention (listing what the group holds).
    MissingDependencyError
        If h5py is not installed.

    Examples
    --------
    >>> import h5py, numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "sim.h5")
    >>> with h5py.File(path, "w") as f:
    ...     f["positions"] = np.eye(3)
    ...     f["mass"] = [1.0, 2.0, 3.0]
    >>> read_hdf5(path).point_data["mass"].tolist()
    [1.0, 2.0, 3.0]
    >>> with h5py.File(path, "w") as f:
    ...     f["rho"] = np.zeros((4, 3, 2))
    ...     f["rho"].attrs["spacing"] = [0.5, 0.5, 1.0]
    >>> read_hdf5(path).bounds
    (0.0, 1.5, 0.0, 1.0, 0.0, 1.0)
    """
    path = Path(path)
    specs = _common.wanted_fields(field)
    options = dict(order=order, spacing=spacing, origin=origin, field=field)
    notes = []
    with _opened(path) as handle:
        layout = _layout(path, handle, dataset, specs, options, notes)
        return _common.attach(_read(path, handle, layout), notes)


def read_hdf5_pieces(path, size, ranks, *, dataset=None, field=None, order=None, spacing=None, origin=None):
    """The pieces of :func:`read_hdf5`'s data for `ranks` of `size`, each read alone.

    A grid's piece is the hyperslab of every volume dataset holding the rank's block of
    ``RectilinearGrid.split(size)`` (its cells and their nodes, see
    :func:`~hybridvr.rectilinear.block_ranges`); a point cloud's is the rows
    ``bounds[r]:bounds[r + 1]`` of every dataset, ``bounds`` as ``PointCloud.split``
    has them. No rank reads more than its piece (and the chunks it overlaps, for chunked
    datasets), and the pieces equal ``read_hdf5(path).split(size)``.

    Parameters
    ----------
    path : path-like
    size : int
        The number of ranks.
    ranks : list of int
        The ranks whose pieces to read.
    dataset, field, order, spacing, origin
        As for :func:`read_hdf5`.

    Returns
    -------
    list of RectilinearGrid or PointCloud
        One per rank, with ``read_notes``: the reader's notes, then which block or rows
        the rank read and how many bytes (also the bytes the process read from files
        while reading it, on Linux).

    Examples
    --------
    >>> import h5py, numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "rho.h5")
    >>> with h5py.File(path, "w") as f:
    ...     f["rho"] = np.zeros((9, 5, 5), np.float32)
    >>> [p.dims for p in read_hdf5_pieces(path, 2, [0, 1])]
    [(5, 5, 5), (5, 5, 5)]
    >>> read_hdf5_pieces(path, 2, [1])[0].read_notes[0]
    'read block x 4:9, y 0:5, z 0:5 (nodes) of 1 dataset(s): 500 bytes of 900 (55.6%)'
    """
    path = Path(path)
    specs = _common.wanted_fields(field)
    options = dict(order=order, spacing=spacing, origin=origin, field=field)
    pieces = []
    for rank in ranks:
        notes = []
        with _opened(path) as handle:  # one opening per rank: no chunk cached from another rank's read
            layout = _layout(path, handle, dataset, specs, options, notes)
            part = _part(path, handle, layout, size, rank)
            before = bytes_read()
            piece = _read(path, handle, layout, part)
            after = bytes_read()
            notes.append(_part_note(handle, layout, part))
            if before is not None and after is not None:
                notes.append(f"{after - before:,} bytes read from the file for it")
        pieces.append(_common.attach(piece, notes))
    return pieces


def bytes_read():
    """Bytes this process has read through read system calls so far (``rchar`` of
    ``/proc/self/io``), or None where there is no such file."""
    try:
        with open("/proc/self/io", "rb") as stream:
            for line in stream:
                if line.startswith(b"rchar:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _part(path, handle, layout, size, rank):
    """Rank `rank`'s rows (cloud) or cell block (grid) of `size` pieces."""
    if layout.kind == "grid":
        return block_ranges(layout.dims, size)[rank]
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 1 <= size <= layout.n:
        _read(path, handle, layout).split(size)  # raises what split(size) of the whole would
    bounds = np.linspace(0, layout.n, int(size) + 1).astype(np.int64)  # exactly PointCloud.split's
    return int(bounds[rank]), int(bounds[rank + 1])


def _part_note(handle, layout, part):
    datasets = [handle[d] for d in [layout.positions, *layout.fields.values()] if d is not None]
    whole = sum(d.size * d.dtype.itemsize for d in datasets)
    if layout.kind == "cloud":
        a, b = part
        got = sum((b - a) * (d.size // max(d.shape[0], 1)) * d.dtype.itemsize for d in datasets)
        return f"read rows {a}:{b} of {layout.n} of {len(datasets)} dataset(s): {got:,} bytes of {whole:,} " \
               f"({100 * got / max(whole, 1):.1f}%)"
    lo, hi = part
    nodes = [h + 1 - l for l, h in zip(lo, hi)]
    got = sum(int(np.prod(nodes)) * (d.size // int(np.prod(layout.dims))) * d.dtype.itemsize for d in datasets)
    block = ", ".join(f"{axis} {l}:{h + 1}" for axis, l, h in zip("xyz", lo, hi))
    note = f"read block {block} (nodes) of {len(datasets)} dataset(s): {got:,} bytes of {whole:,} " \
           f"({100 * got / max(whole, 1):.1f}%)"
    chunked = [d for d in datasets if d.chunks is not None]
    if chunked:
        touched, total = 0, 0
        for d in chunked:
            stored = [slice(l, h + 1) for l, h in zip(lo, hi)]
            stored = (stored if layout.order == "xyz" else stored[::-1]) + [slice(0, n) for n in d.shape[3:]]
            touched += int(np.prod([-(-s.stop // c) - s.start // c for s, c in zip(stored, d.chunks)]))
            total += int(np.prod([-(-n // c) for n, c in zip(d.shape, d.chunks)]))
        note += f", from {touched} of {total} chunks"
    return note


def _lookup(path, handle, dataset):
    if not isinstance(dataset, str) or not dataset:
        raise InvalidParameterError(f"dataset = {dataset!r}, expected a path inside the file such as '/fluid/rho'")
    if dataset not in handle:
        raise ReadError(f"{path}: no dataset or group {dataset!r}; the root holds {_describe(handle)}")
    return handle[dataset]
