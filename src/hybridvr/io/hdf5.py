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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import HybridVRError, InvalidParameterError, ReadError
from ..points import PointCloud
from ..rectilinear import RectilinearGrid
from . import _common, arrays
from ._optional import require

__all__ = ["read_hdf5", "POSITION_NAMES"]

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
    import h5py
    n = positions.shape[0]
    fields = {}
    for name, item in group.items():
        if item.name == positions.name:
            continue
        if isinstance(item, h5py.Dataset) and item.ndim in (1, 2) and item.shape[0] == n \
                and item.dtype.kind in "biuf":
            fields[name] = item[()]
        else:
            what = "a group" if not isinstance(item, h5py.Dataset) else f"shape {item.shape} dtype {item.dtype}"
            notes.append(f"{item.name} ({what}) is not a per-point field of the {n} points: skipped")
    fields, _ = _common.keep_fields(path, fields, specs)
    return _common.content_errors(path, PointCloud, positions[()], fields)


def _volume_datasets(group, chosen):
    import h5py
    if chosen is not None:
        return [chosen]
    volumes = [item for item in group.values() if isinstance(item, h5py.Dataset) and item.ndim in (3, 4)
               and item.dtype.kind in "biuf"]
    return volumes


def _grid(path, group, chosen, specs, options, notes):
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
        fields = {name: first[()]}
    else:
        fields = {Path(v.name).name: v for v in volumes}
        fields, _ = _common.keep_fields(path, fields, specs)
        fields = {k: v[()] for k, v in fields.items()}
    if any(v.dtype.kind != "f" for v in fields.values()):
        notes.append("integer volumes are converted to float64 in memory")
    return RectilinearGrid.uniform(np.array(dims), origin=(0.0, 0.0, 0.0) if origin is None else origin,
                                   spacing=(1.0, 1.0, 1.0) if spacing is None else spacing, point_data=fields,
                                   order=order)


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
    h5py = require("h5py", "HDF5 files")
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    head = _common.head(path, 8)
    if head != _HDF5_MAGIC and not h5py.is_hdf5(str(path)):
        raise ReadError(f"{path}: not an HDF5 file (starts with {head!r}, expected {_HDF5_MAGIC!r})")
    specs = _common.wanted_fields(field)
    options = dict(order=order, spacing=spacing, origin=origin, field=field)
    notes = []
    try:
        with h5py.File(path, "r") as handle:
            target = handle if dataset is None else _lookup(path, handle, dataset)
            if isinstance(target, h5py.Dataset):
                group, chosen = target.parent, target
                if chosen.ndim == 2 and chosen.shape[1] == 3:
                    return _common.attach(_cloud(path, group, chosen, specs, notes), notes)
                if chosen.ndim not in (3, 4):
                    raise ReadError(f"{path}: dataset {chosen.name} has shape {chosen.shape}; expected a volume "
                                    "(3-D, or 4-D with components) or (N, 3) positions")
                return _common.attach(_grid(path, group, chosen, None, options, notes), notes)
            group = target
            positions = next((item for name, item in group.items() if name.lower() in POSITION_NAMES
                              and isinstance(item, h5py.Dataset) and item.ndim == 2 and item.shape[1] == 3), None)
            if positions is not None:
                return _common.attach(_cloud(path, group, positions, specs, notes), notes)
            return _common.attach(_grid(path, group, None, specs, options, notes), notes)
    except HybridVRError:
        raise
    except Exception as exc:  # h5py on a damaged file: OSError, KeyError, ..., or objects that are None
        raise ReadError(f"{path}: not a readable HDF5 file, damaged or cut short ({type(exc).__name__}: {exc})") \
            from None


def _lookup(path, handle, dataset):
    if not isinstance(dataset, str) or not dataset:
        raise InvalidParameterError(f"dataset = {dataset!r}, expected a path inside the file such as '/fluid/rho'")
    if dataset not in handle:
        raise ReadError(f"{path}: no dataset or group {dataset!r}; the root holds {_describe(handle)}")
    return handle[dataset]
