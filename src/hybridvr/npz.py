"""The .npz layout ``hybridvr render`` reads, and its writer.

One data set per ``.npz`` file (``numpy.savez``). An optional 0-d string entry ``kind``
says which; without it the file is an unstructured mesh (the original layout).

``kind = "unstructured"`` (the default)

``points``
    (N, 3) float coordinates.
``tetra``, ``hexahedron``, ``wedge``, ``pyramid``
    (M, k) integer cell blocks in VTK node order (any subset, at least one).
``point_data/NAME``
    (N,) or (N, c) node field NAME.
``cell_data/NAME``
    (M_total,) cell field NAME, cells numbered block by block in the order above.

``kind = "curvilinear"`` (:class:`~hybridvr.curvilinear.CurvilinearGrid`)

``points``
    (ni, nj, nk, 3) float node coordinates.
``point_data/NAME``, ``cell_data/NAME``
    Fields shaped (ni, nj, nk)[, c] / (ni-1, nj-1, nk-1)[, c], or flat in C order.

``kind = "points"`` (:class:`~hybridvr.points.PointCloud`)

``positions``
    (N, 3) float coordinates.
``point_data/NAME``
    (N,) or (N, c) field NAME.
``radius`` (optional)
    0-d (one radius for all) or (N,) positive radii; absent: estimated when rendering.
``radius_factor`` (optional)
    0-d float, default 2.0.

``kind = "rectilinear"`` (:class:`~hybridvr.rectilinear.RectilinearGrid`)

``x``, ``y``, ``z``
    (nx,), (ny,), (nz,) strictly increasing float node coordinates of each axis.
``point_data/NAME``
    (nx, ny, nz) or (nx, ny, nz, c) node field NAME, indexed [i, j, k] = (x, y, z),
    or flat with x fastest (VTK image data order).
``cell_data/NAME``
    (nx-1, ny-1, nz-1)[, c] cell field NAME, or flat with x fastest.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from .curvilinear import CurvilinearGrid
from .errors import InvalidMeshError, InvalidParameterError, ReadError
from .mesh import CELL_BLOCKS, UnstructuredMesh
from .points import PointCloud
from .rectilinear import RectilinearGrid


class _Members:
    """The arrays of an open NpzFile, read on demand; a damaged member (bad CRC, cut-short
    or garbled .npy header, unsupported compression, ...) is a ReadError naming it."""

    def __init__(self, archive, path):
        self._archive, self._path = archive, path
        self.files = archive.files

    def __getitem__(self, key):
        try:
            return self._archive[key]
        except Exception as exc:  # zipfile, zlib and numpy's header parser raise many kinds
            raise ReadError(f"{self._path}: entry {key!r} cannot be read, the archive is damaged "
                            f"({type(exc).__name__}: {exc})") from None


def _fields(archive, prefix):
    return {k.split("/", 1)[1]: archive[k] for k in archive.files if k.startswith(prefix)}


def _require(archive, path, kind, key):
    if key not in archive.files:
        raise ReadError(f"{path}: kind {kind!r} needs a {key!r} array (has {sorted(archive.files)})")
    return archive[key]


def _read_unstructured(archive, path):
    points = _require(archive, path, "unstructured", "points")
    cells = {name: archive[name] for name in CELL_BLOCKS if name in archive.files}
    if not cells:
        raise ReadError(f"{path}: no cell block; expected one of {', '.join(CELL_BLOCKS)}")
    return UnstructuredMesh(points, cells, point_data=_fields(archive, "point_data/"),
                            cell_data=_fields(archive, "cell_data/"))


def _read_curvilinear(archive, path):
    points = _require(archive, path, "curvilinear", "points")
    return CurvilinearGrid(points, point_data=_fields(archive, "point_data/"), cell_data=_fields(archive, "cell_data/"))


def _read_points(archive, path):
    positions = _require(archive, path, "points", "positions")
    radius = archive["radius"] if "radius" in archive.files else None
    factor = {}
    if "radius_factor" in archive.files:
        value = archive["radius_factor"]
        if value.ndim != 0 or not np.issubdtype(value.dtype, np.number):
            raise ReadError(f"{path}: 'radius_factor' has shape {value.shape} dtype {value.dtype}, expected a 0-d number")
        factor["radius_factor"] = value.item()
    return PointCloud(positions, _fields(archive, "point_data/"), radius, **factor)


def _read_rectilinear(archive, path):
    axes = [_require(archive, path, "rectilinear", key) for key in ("x", "y", "z")]
    return RectilinearGrid(*axes, point_data=_fields(archive, "point_data/"), cell_data=_fields(archive, "cell_data/"))


def _write_unstructured(mesh):
    arrays = {"points": mesh.points}
    for name, (code, k) in CELL_BLOCKS.items():
        selected = mesh.cell_types == code
        if selected.any():
            starts = mesh.offsets[:-1][selected]
            arrays[name] = mesh.connectivity[starts[:, None] + np.arange(k)]
    order = np.concatenate([np.flatnonzero(mesh.cell_types == code) for code, _ in CELL_BLOCKS.values()])
    arrays.update({f"point_data/{k}": v for k, v in mesh.point_data.items()})
    arrays.update({f"cell_data/{k}": np.asarray(v)[order] for k, v in mesh.cell_data.items()})
    return arrays


def _write_curvilinear(grid):
    dims = grid.dims
    cells = tuple(d - 1 for d in dims)
    arrays = {"kind": np.array("curvilinear"), "points": grid.points}
    arrays.update({f"point_data/{k}": v.reshape(dims + v.shape[1:]) for k, v in grid.point_data.items()})
    arrays.update({f"cell_data/{k}": v.reshape(cells + v.shape[1:]) for k, v in grid.cell_data.items()})
    return arrays


def _write_points(cloud):
    arrays = {"kind": np.array("points"), "positions": cloud.positions,
              "radius_factor": np.array(cloud.radius_factor)}
    if cloud.radius is not None:
        arrays["radius"] = np.asarray(cloud.radius, dtype=np.float64)
    arrays.update({f"point_data/{k}": v for k, v in cloud.point_data.items()})
    return arrays


def _write_rectilinear(grid):
    # Fields are (nx, ny, nz[, c]) views, possibly transposed; numpy.savez writes them in that index order.
    arrays = {"kind": np.array("rectilinear"), "x": grid.axes[0], "y": grid.axes[1], "z": grid.axes[2]}
    arrays.update({f"point_data/{k}": v for k, v in grid.point_data.items()})
    arrays.update({f"cell_data/{k}": v for k, v in grid.cell_data.items()})
    return arrays


#: kind -> (class, reader, writer).
_KINDS = {
    "unstructured": (UnstructuredMesh, _read_unstructured, _write_unstructured),
    "curvilinear": (CurvilinearGrid, _read_curvilinear, _write_curvilinear),
    "points": (PointCloud, _read_points, _write_points),
    "rectilinear": (RectilinearGrid, _read_rectilinear, _write_rectilinear),
}


def _kind(archive, path):
    if "kind" not in archive.files:
        if "points" not in archive.files:  # neither layout: some other program's archive
            names = sorted(archive.files)
            shown = ", ".join(map(repr, names[:8])) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
            raise ReadError(f"{path} is not a hybridvr .npz file: it has no 'kind' entry and no 'points' array "
                            f"(it holds {shown or 'no arrays'}); the layout is described in hybridvr.npz")
        return "unstructured"
    value = archive["kind"]
    if value.ndim != 0 or value.dtype.kind not in "US":
        raise ReadError(f"{path}: 'kind' has shape {value.shape} dtype {value.dtype}, expected a 0-d string")
    kind = value.item()
    kind = kind.decode("ascii", "replace") if isinstance(kind, bytes) else kind
    if kind not in _KINDS:
        raise ReadError(f"{path}: 'kind' = {kind!r}, expected one of {', '.join(map(repr, _KINDS))}")
    return kind


def load_npz(path):
    """Read the data set stored in the layout above.

    Returns
    -------
    UnstructuredMesh, CurvilinearGrid, PointCloud or RectilinearGrid
        As the file's ``kind`` says (UnstructuredMesh when it has none).

    Raises
    ------
    ReadError
        If the file is missing, is not an .npz archive, is not one in this layout
        (neither ``kind`` nor ``points``), has an unknown ``kind`` or lacks an array its
        kind needs (naming the file and the key). Malformed
        arrays raise InvalidMeshError naming ``FILE: array``.

    Examples
    --------
    >>> import numpy as np, tempfile, os, hybridvr.npz as npz
    >>> path = os.path.join(tempfile.mkdtemp(), "one.npz")
    >>> np.savez(path, points=np.eye(4, 3), tetra=[[0, 1, 2, 3]], **{"point_data/f": np.arange(4.0)})
    >>> npz.load_npz(path).num_cells
    1
    >>> np.savez(path, kind="points", positions=np.eye(3), radius=0.5)
    >>> npz.load_npz(path)
    PointCloud(3 points, radius=0.5, radius_factor=2, fields=[])
    >>> np.savez(path, kind="rectilinear", x=[0.0, 1.0], y=[0.0, 1.0], z=[0.0, 0.5, 2.0],
    ...          **{"point_data/f": np.zeros((2, 2, 3))})
    >>> npz.load_npz(path)
    RectilinearGrid(dims=(2, 2, 3), bounds=(0.0, 1.0, 0.0, 1.0, 0.0, 2.0), fields=['f'])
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
        archive = _Members(archive, path)
        _, reader, _ = _KINDS[_kind(archive, path)]
        try:
            return reader(archive, path)
        except InvalidMeshError as exc:
            raise InvalidMeshError(f"{path}: {exc}", array=exc.array, index=exc.index, value=exc.value) from None
        except InvalidParameterError as exc:  # e.g. a stored radius_factor out of range
            raise ReadError(f"{path}: {exc}") from None


def save_npz(path, data):
    """Write `data` (UnstructuredMesh, CurvilinearGrid, PointCloud or RectilinearGrid) in the layout above.

    Unstructured meshes are written without ``kind`` (the original layout); the other
    kinds with it.

    Raises
    ------
    InvalidParameterError
        If `data` is not one of those kinds.

    Examples
    --------
    >>> import numpy as np, tempfile, os, hybridvr.npz as npz
    >>> from hybridvr.demo import demo_curvilinear
    >>> path = os.path.join(tempfile.mkdtemp(), "grid.npz")
    >>> npz.save_npz(path, demo_curvilinear((3, 5, 2)))
    >>> npz.load_npz(path).dims
    (3, 5, 2)
    >>> from hybridvr.demo import demo_grid
    >>> npz.save_npz(path, demo_grid(4))
    >>> npz.load_npz(path).point_data["density"].shape
    (4, 4, 4)
    """
    for cls, _, writer in _KINDS.values():
        if isinstance(data, cls):
            np.savez(path, **writer(data))
            return
    kinds = ", ".join(cls.__name__ for cls, _, _ in _KINDS.values())
    raise InvalidParameterError(f"data: {type(data).__name__} is not a kind the .npz layout stores ({kinds})")
