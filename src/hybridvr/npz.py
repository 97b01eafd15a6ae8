"""The .npz layout ``hybridvr render`` reads, and its writer.

An unstructured mesh in one ``.npz`` file (``numpy.savez``):

``points``
    (N, 3) float coordinates.
``tetra``, ``hexahedron``, ``wedge``, ``pyramid``
    (M, k) integer cell blocks in VTK node order (any subset, at least one).
``point_data/NAME``
    (N,) or (N, c) node field NAME.
``cell_data/NAME``
    (M_total,) cell field NAME, cells numbered block by block in the order above.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from .errors import InvalidMeshError, ReadError
from .mesh import CELL_BLOCKS, UnstructuredMesh


def load_npz(path):
    """Read an :class:`UnstructuredMesh` stored in the layout above.

    Raises
    ------
    ReadError
        If the file is missing, is not an .npz archive, or lacks ``points`` or every
        cell block. Malformed arrays raise InvalidMeshError naming ``FILE: array``.

    Examples
    --------
    >>> import numpy as np, tempfile, os, hybridvr.npz as npz
    >>> path = os.path.join(tempfile.mkdtemp(), "one.npz")
    >>> np.savez(path, points=np.eye(4, 3), tetra=[[0, 1, 2, 3]], **{"point_data/f": np.arange(4.0)})
    >>> npz.load_npz(path).num_cells
    1
    """
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ReadError(f"{path}: not a readable .npz archive ({exc})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ReadError(f"{path}: holds a single array, expected an .npz archive of named arrays")
    with archive:
        keys = set(archive.files)
        if "points" not in keys:
            raise ReadError(f"{path}: no 'points' array (has {sorted(keys)})")
        cells = {name: archive[name] for name in CELL_BLOCKS if name in keys}
        if not cells:
            raise ReadError(f"{path}: no cell block; expected one of {', '.join(CELL_BLOCKS)}")
        point_data = {k.split("/", 1)[1]: archive[k] for k in archive.files if k.startswith("point_data/")}
        cell_data = {k.split("/", 1)[1]: archive[k] for k in archive.files if k.startswith("cell_data/")}
        try:
            return UnstructuredMesh(archive["points"], cells, point_data=point_data, cell_data=cell_data)
        except InvalidMeshError as exc:
            raise InvalidMeshError(f"{path}: {exc}", array=exc.array, index=exc.index, value=exc.value) from None


def save_npz(path, mesh):
    """Write `mesh` (an UnstructuredMesh) in the layout above."""
    arrays = {"points": mesh.points}
    for name, (code, k) in CELL_BLOCKS.items():
        selected = mesh.cell_types == code
        if selected.any():
            starts = mesh.offsets[:-1][selected]
            arrays[name] = mesh.connectivity[starts[:, None] + np.arange(k)]
    order = np.concatenate([np.flatnonzero(mesh.cell_types == code) for code, _ in CELL_BLOCKS.values()])
    arrays.update({f"point_data/{k}": v for k, v in mesh.point_data.items()})
    arrays.update({f"cell_data/{k}": np.asarray(v)[order] for k, v in mesh.cell_data.items()})
    np.savez(path, **arrays)
