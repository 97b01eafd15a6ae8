"""Reading data files: :func:`load` picks the reader from the file's extension.

=====================================  ==========================  ==============================
extension                              reader                      returns
=====================================  ==========================  ==============================
``.vtu``, ``.vtk`` [.gz]               :func:`read_meshio`         UnstructuredMesh (legacy
                                                                   structured: RectilinearGrid,
                                                                   CurvilinearGrid)
``.msh`` [.gz]                         :func:`read_meshio`         UnstructuredMesh
``.xdmf``, ``.xmf``                    :func:`read_meshio`         UnstructuredMesh
``.e``, ``.exo``, ``.ex2``, ``.exii``  :func:`read_exodus`         UnstructuredMesh
``.vti``, ``.vtr``, ``.vts``           :func:`read_vtk`            RectilinearGrid, CurvilinearGrid
``.vtp``                               :func:`read_vtk`            PointCloud
``.pvti``, ``.pvtr``, ``.pvts``        :func:`read_vtk`            RectilinearGrid, CurvilinearGrid
``.pvtu``                              :func:`read_vtk`            UnstructuredMesh
``.vtm``, ``.vtmb``, ``.pvd``          :func:`read_vtk`            any kind (blocks / parts merged)
``.npy``                               :func:`read_npy`            RectilinearGrid (memory-mapped)
``.raw``, ``.bin``                     :func:`read_raw`            RectilinearGrid (memory-mapped)
``.npz``                               :func:`hybridvr.npz.load_npz`  any kind (its ``kind`` entry)
``.h5``, ``.hdf5``, ``.hdf``           :func:`read_hdf5`           RectilinearGrid or PointCloud
``.nii`` [.gz]                         :func:`read_nifti`          RectilinearGrid (oblique: Curvilinear)
``.lammpstrj``, ``.dump`` [.gz]        :func:`read_lammps`         PointCloud
``.xyz``, ``.extxyz`` [.gz]            :func:`read_xyz`            PointCloud
``.csv`` [.gz]                         :func:`read_csv`            PointCloud
=====================================  ==========================  ==============================

Every data set :func:`load` returns has a ``read_notes`` list: what the reader
converted, skipped or chose (a frame, linearized cells, dropped ghost cells ...).
Fields keep the names they have in the file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import InvalidMeshError, InvalidParameterError, ReadError
from . import _common
from ._content import mismatch
from .arrays import read_npy, read_raw
from .exodus import read_exodus
from .hdf5 import read_hdf5
from .lammps import read_lammps
from .meshes import from_meshio, read_meshio
from .nifti import read_nifti
from .text import read_csv, read_xyz
from .vtkfiles import VTK_FORMATS, read_vtk
from .vtkobjects import from_vtk

__all__ = ["FORMATS", "Format", "format_of", "from_meshio", "from_vtk", "load", "read_csv", "read_exodus", "read_hdf5",
           "read_lammps", "read_meshio", "read_nifti", "read_npy", "read_raw", "read_vtk", "read_xyz"]


@dataclass(frozen=True)
class Format:
    """One file format :func:`load` reads.

    Attributes
    ----------
    name : str
        As ``load(..., format=name)`` takes it.
    extensions : tuple of str
        Lower case, with the dot.
    returns : str
        The data kind(s) it gives.
    options : tuple of str
        The keyword options of :func:`load` it takes (besides ``field``).
    gzip : bool
        Whether ``<extension>.gz`` is read too.
    extra : str or None
        The ``pip install "hybridvr[extra]"`` that installs what it needs.
    """

    name: str
    extensions: tuple
    returns: str
    options: tuple = ()
    gzip: bool = False
    extra: str | None = None


#: format name -> Format, in the order of the table above.
FORMATS = {f.name: f for f in (
    Format("vtu", (".vtu",), "UnstructuredMesh", gzip=True, extra="io"),
    Format("vtk", (".vtk",), "UnstructuredMesh, RectilinearGrid or CurvilinearGrid", gzip=True, extra="io"),
    Format("gmsh", (".msh",), "UnstructuredMesh", gzip=True, extra="io"),
    Format("xdmf", (".xdmf", ".xmf"), "UnstructuredMesh", options=("frame",), extra="io"),
    Format("exodus", (".e", ".exo", ".ex2", ".exii"), "UnstructuredMesh", options=("frame",), extra="exodus"),
    Format("vti", (".vti",), "RectilinearGrid (rotated: CurvilinearGrid)", extra="vtk"),
    Format("vtr", (".vtr",), "RectilinearGrid", extra="vtk"),
    Format("vts", (".vts",), "CurvilinearGrid", extra="vtk"),
    Format("vtp", (".vtp",), "PointCloud", extra="vtk"),
    Format("pvti", (".pvti",), "RectilinearGrid (rotated: CurvilinearGrid)", extra="vtk"),
    Format("pvtr", (".pvtr",), "RectilinearGrid", extra="vtk"),
    Format("pvts", (".pvts",), "CurvilinearGrid", extra="vtk"),
    Format("pvtu", (".pvtu",), "UnstructuredMesh", extra="vtk"),
    Format("vtm", (".vtm", ".vtmb"), "any kind (blocks merged)", extra="vtk"),
    Format("pvd", (".pvd",), "any kind (parts merged)", options=("frame",), extra="vtk"),
    Format("npy", (".npy",), "RectilinearGrid", options=("dims", "dtype", "order", "spacing", "origin")),
    Format("raw", (".raw", ".bin"), "RectilinearGrid", options=("dims", "dtype", "order", "spacing", "origin")),
    Format("npz", (".npz",), "any kind"),
    Format("hdf5", (".h5", ".hdf5", ".hdf"), "RectilinearGrid or PointCloud",
           options=("dataset", "order", "spacing", "origin"), extra="io"),
    Format("nifti", (".nii",), "RectilinearGrid or CurvilinearGrid", options=("frame",), gzip=True, extra="medical"),
    Format("lammps", (".lammpstrj", ".dump"), "PointCloud", options=("frame",), gzip=True),
    Format("xyz", (".xyz", ".extxyz"), "PointCloud", options=("frame",), gzip=True),
    Format("csv", (".csv",), "PointCloud", options=("columns",), gzip=True),
)}

_BY_EXTENSION = {ext: f for f in FORMATS.values() for ext in f.extensions}


def format_of(path):
    """The :class:`Format` of `path`, from its extension (any case; ``.gz`` looked through).

    Raises
    ------
    ReadError
        For an extension no reader takes, or ``.gz`` on a format that is not read
        compressed.

    Examples
    --------
    >>> format_of("run/dump.melt.LAMMPSTRJ.gz").name
    'lammps'
    """
    path = Path(path)
    suffixes = [s.lower() for s in path.suffixes]
    compressed = bool(suffixes) and suffixes[-1] == ".gz"
    ext = (suffixes[-2] if len(suffixes) > 1 else "") if compressed else (suffixes[-1] if suffixes else "")
    known = ", ".join(_BY_EXTENSION)
    if ext not in _BY_EXTENSION:
        shown = "".join(path.suffixes[-2:] if compressed else path.suffixes[-1:]) or "(none)"
        raise ReadError(f"{path}: unknown file extension {shown}; hybridvr reads {known} "
                        "(or name the format with format=)")
    fmt = _BY_EXTENSION[ext]
    if compressed and not fmt.gzip:
        gz = ", ".join(e + ".gz" for f in FORMATS.values() if f.gzip for e in f.extensions)
        raise ReadError(f"{path}: compressed {fmt.name} files are not supported; compressed files read are {gz}")
    return fmt


def _filter_npz(path, data, field):
    specs = _common.wanted_fields(field)
    if specs is None:
        return data
    point_data = data.point_data
    cell_data = getattr(data, "cell_data", {})
    keep_points, keep_cells = _common.keep_fields(path, dict(point_data), specs, also=dict(cell_data))
    point_data.clear()
    point_data.update(keep_points)
    cell_data.clear()
    cell_data.update(keep_cells)
    return data


def _read_npz(path, field):
    from ..npz import load_npz
    head = _common.head(path, 4096)
    if not head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        raise mismatch(path, head, "an .npz archive (a zip archive, b'PK\\x03\\x04')", reading="npz")
    try:
        data = load_npz(path)
    except InvalidMeshError as exc:
        raise ReadError(str(exc)) from exc
    return _filter_npz(path, data, field)


def load(path, *, field=None, frame=None, dims=None, dtype=None, order=None, spacing=None, origin=None,
         columns=None, dataset=None, format=None, comm=None):
    """Read a data file into the data kind it holds, choosing the reader by extension.

    Parameters
    ----------
    path : path-like
        The file; its extension (any case, ``.gz`` looked through for text and mesh
        formats) picks the reader, see :data:`FORMATS`.
    field : str or list of str, optional
        For ``.npy`` / ``.raw`` (and one HDF5 volume): the name to give the array's
        field (default: the file's stem). For every other format: read only these
        fields (``"name:x"`` asks for ``name``); a missing one is a FieldError
        listing the file's fields. Default: every field, named as in the file.
    frame : int, optional
        The frame of a LAMMPS dump, multi-frame XYZ, XDMF time series, Exodus II file (its
        time step), 4-D NIfTI image or .pvd collection (default 0; negative counts from the
        end). Other files have one frame (0).
    dims : (nx, ny, nz) or (nx, ny, nz, k) ints
        ``.raw``: nodes along x, y, z (and k components); required. ``.npy``: checked.
    dtype : numpy dtype or str
        ``.raw``: the values' type, e.g. ``"<f4"``; required. ``.npy``: checked.
    order : {'xyz', 'zyx'}
        Array axis order of ``.npy``, ``.raw`` and HDF5 volumes: ``'xyz'`` is
        ``a[i, j, k]`` = node (x_i, y_j, z_k); ``'zyx'`` is ``a[k, j, i]``, x fastest
        in memory. Default ``'zyx'`` for ``.raw``, ``'xyz'`` for the others.
    spacing, origin : 3 floats
        Grid spacing and first node (x, y, z) of array volumes (defaults 1 and 0;
        HDF5 attributes ``spacing`` / ``origin`` when present).
    columns : dict or 3 str
        CSV position columns, e.g. ``{"x": "X_m", "y": "Y_m", "z": "Z_m"}``.
    dataset : str
        HDF5: the dataset or group to read, e.g. ``"/fluid/rho"``.
    format : str, optional
        A name from :data:`FORMATS` to use instead of the extension.
    comm : hybridvr.parallel.Comm or mpi4py communicator, optional
        Read only this rank's piece (collective: every rank calls it), as
        :func:`hybridvr.io.pieces.load_pieces` does: array volumes memory-map their
        block, HDF5 and NIfTI ranks read their own block (or rows), Exodus II ranks their
        own element rows and the nodes they use, multi-piece VTK
        files (.pvtu, .pvti, .vtm, .pvd ...) their own piece files, other files are
        read by rank 0 and scattered. Returns the piece, or
        the list of pieces for a :class:`~hybridvr.parallel.SimulatedComm`.

    Returns
    -------
    UnstructuredMesh, RectilinearGrid, CurvilinearGrid or PointCloud
        With a ``read_notes`` list of str saying what the reader converted,
        skipped or chose.

    Raises
    ------
    ReadError
        Naming the file: no such file, an unknown extension, content that does not
        match the extension, a damaged or cut-short file (with the line, for text),
        a frame out of range (with the count), nothing renderable in it.
    FieldError
        A requested field the file does not have.
    InvalidParameterError
        An option the format does not take, or a malformed option.
    MissingDependencyError
        The format needs a package that is not installed (the message says which
        ``pip install "hybridvr[...]"``).

    Examples
    --------
    >>> import numpy as np, os, tempfile, hybridvr.io
    >>> folder = tempfile.mkdtemp()
    >>> np.save(os.path.join(folder, "density.npy"), np.ones((3, 3, 3), np.float32))
    >>> hybridvr.io.load(os.path.join(folder, "density.npy"), spacing=(0.5, 0.5, 0.5))
    RectilinearGrid(dims=(3, 3, 3), bounds=(0.0, 1.0, 0.0, 1.0, 0.0, 1.0), fields=['density'])
    >>> path = os.path.join(folder, "atoms.csv")
    >>> _ = open(path, "w").write("x,y,z,charge\\n0,0,0,1\\n1,0,0,-1\\n")
    >>> hybridvr.io.load(path).point_data["charge"].tolist()
    [1.0, -1.0]
    """
    if comm is not None:
        from .pieces import load_pieces

        pieces = load_pieces(path, comm, field=field, frame=frame, dims=dims, dtype=dtype, order=order,
                             spacing=spacing, origin=origin, columns=columns, dataset=dataset, format=format)
        return pieces[0] if len(pieces) == 1 else pieces
    path = Path(os.fspath(path))
    if format is not None:
        if format not in FORMATS:
            raise InvalidParameterError(f"format = {format!r}, expected one of {', '.join(map(repr, FORMATS))}")
        fmt = FORMATS[format]
    else:
        fmt = format_of(path)
    given = {name: value for name, value in (("dims", dims), ("dtype", dtype), ("order", order),
                                              ("spacing", spacing), ("origin", origin), ("columns", columns),
                                              ("dataset", dataset)) if value is not None}
    unused = [name for name in given if name not in fmt.options]
    if unused:
        takes = ", ".join(f"{o}=" for o in ("field", *fmt.options))
        raise InvalidParameterError(f"{', '.join(f'{n}=' for n in unused)} does not apply to {fmt.name} files "
                                    f"({path.name}); they take {takes}")
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    if fmt.name == "exodus":
        return read_exodus(path, field=field, frame=frame)
    if fmt.name in ("vtu", "vtk", "gmsh", "xdmf"):
        return read_meshio(path, fmt.name, field=field, frame=frame)
    if fmt.name in VTK_FORMATS:
        return read_vtk(path, fmt.name, field=field, frame=frame)
    if fmt.name in ("lammps", "xyz"):
        reader = read_lammps if fmt.name == "lammps" else read_xyz
        return reader(path, frame=frame, field=field)
    if fmt.name == "nifti":
        return read_nifti(path, field=field, frame=frame)
    _common.frame_index(path, frame, 1)
    if fmt.name == "npy":
        return read_npy(path, field=field, **given)
    if fmt.name == "raw":
        return read_raw(path, field=field, **given)
    if fmt.name == "hdf5":
        return read_hdf5(path, field=field, **given)
    if fmt.name == "csv":
        return read_csv(path, field=field, **given)
    return _common.attach(_read_npz(path, field), [])
