"""Data kinds hybridvr renders. This module holds :class:`UnstructuredMesh`; field
selection (:func:`select_field`) is shared by every kind."""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass

import numpy as np

from . import _validate
from .errors import FieldError, InvalidMeshError

#: meshio block name -> (VTK cell type code, nodes per cell)
CELL_BLOCKS = {
    "tetra": (10, 4),
    "hexahedron": (12, 8),
    "wedge": (13, 6),
    "pyramid": (14, 5),
}
_NODES_OF_TYPE = {code: k for code, k in CELL_BLOCKS.values()}
_NAME_OF_TYPE = {code: name for name, (code, _) in CELL_BLOCKS.items()}


@dataclass(frozen=True)
class SelectedField:
    """One scalar field ready for sampling.

    Attributes
    ----------
    name : str
        The field's name as requested, e.g. ``"velocity:magnitude"``.
    values : (N,) float64 ndarray
        One value per node (``per_node``) or per cell (a grid's are shaped like its
        nodes or cells, and a float32 scalar field of a grid stays float32: no copy).
    per_node : bool
    """

    name: str
    values: np.ndarray
    per_node: bool

    def finite_range(self):
        """(min, max) over the finite values; FieldError if there is none."""
        finite = self.values[np.isfinite(self.values)]
        if finite.size == 0:
            raise FieldError(f"field {self.name!r}: no finite value in {self.values.size} values")
        return float(finite.min()), float(finite.max())


def _scalar_from(values, name, component, item_ndim=1, keep_float32=False):
    """A float64 view of a scalar field or of a vector field's component/magnitude
    (with `keep_float32`, a float32 scalar field as it is: widening it is exact, and
    the direct grid sampler reads float32 without the copy).

    The first `item_ndim` axes index the points or cells (1 for meshes and clouds, 3
    for grids); a vector field has one more axis, its components.
    """
    if values.ndim == item_ndim:
        if component is not None:
            raise FieldError(f"field {name!r} is a scalar; it has no component {component!r}")
        if keep_float32 and values.dtype == np.float32:
            return values
        return np.asarray(values, dtype=np.float64)
    k = values.shape[-1]
    if component in (None, "magnitude"):
        return np.linalg.norm(np.asarray(values, dtype=np.float64), axis=-1)
    index = {"x": 0, "y": 1, "z": 2}.get(component, component)
    try:
        index = int(index)
    except (TypeError, ValueError):
        raise FieldError(f"field {name!r}: component {component!r}, expected magnitude, x, y, z or 0..{k - 1}") from None
    if not 0 <= index < k:
        raise FieldError(f"field {name!r}: component {index} out of range, it has {k} components")
    return np.asarray(values[..., index], dtype=np.float64)


#: Names (lower case, without '_', '-', ' ' or ':') of identifier and bookkeeping columns:
#: LAMMPS (id, type, mol, proc, image flags ix iy iz), VTK (vtkGhostType, ...), Exodus
#: (ObjectId, GlobalNodeId, ...), meshio (gmsh:physical, medit:ref, ...), and the usual ones.
BOOKKEEPING_NAMES = frozenset("""
    id ids gid pid globalid index idx type types typeid mol molecule moleculeid proc procp1 rank processid
    element elements elem elementid elementids elementblockids block blockid blockids part partid object objectid
    cell cellid cellids point pointid pointids node nodeid nodeids globalnodeid globalelementid
    pedigreenodeid pedigreeelementid ix iy iz ghost ghosts ghosttype ghostlevel ghostlevels mask flag flags
    gmshphysical gmshgeometrical gmshdimtags mediref meditref tetgenref flac3dzone avsucdmaterial
""".split())
#: Suffixes of identifier names: "cell_id", "volume_ids", "GlobalNodeId", "vtkOriginalCellIds".
#: (Case-sensitive after a lower-case letter, so that "fluid" and "void" are not ids.)
_ID_SUFFIX = re.compile(r"(?:(?i:[_\s:.-]ids?)|[a-z](?:Id|Ids|ID|IDs))$")


def is_bookkeeping(name):
    """True when field `name` looks like an identifier or bookkeeping column (ids, types,
    ranks, block numbers, ghost flags, image flags), not a physical quantity.

    Examples
    --------
    >>> [n for n in ("id", "type", "vx", "c_pe", "vtkGhostType", "GlobalNodeId", "volume_id", "T") if is_bookkeeping(n)]
    ['id', 'type', 'vtkGhostType', 'GlobalNodeId', 'volume_id']
    """
    key = re.sub(r"[\s_:.-]", "", name).lower()
    if key in BOOKKEEPING_NAMES or key.startswith("vtk"):
        return True
    return bool(_ID_SUFFIX.search(name))


def default_field(point_data, cell_data=None):
    """The field rendered when none is named: the first point field, else the first cell
    field, that is not an identifier or bookkeeping column (:func:`is_bookkeeping`);
    when every field is one, the first field. None when there is no field.

    Examples
    --------
    >>> default_field({"id": [1, 2], "type": [1, 1], "vx": [0.0, 1.0], "c_pe": [-3.5, -3.4]})
    'vx'
    >>> default_field({"vtkOriginalCellIds": [0]}, {"T": [300.0]}), default_field({}, {"volume_id": [3]})
    ('T', 'volume_id')
    """
    names = [*point_data, *(cell_data or {})]
    physical = [name for name in names if not is_bookkeeping(name)]
    return (physical or names or [None])[0]


def missing_field(name, known, where="the data"):
    """The FieldError for field `name` that is not among the names `known`: it lists
    them, closest first ("did you mean 'T'?"), `where` naming what was searched.

    Examples
    --------
    >>> print(missing_field("temp", ["T", "Temp", "rho"]))
    field 'temp' not found (did you mean 'Temp'?); the data has 'T', 'Temp', 'rho'
    """
    by_lower = {}
    for candidate in known:
        by_lower.setdefault(candidate.lower(), candidate)
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=3, cutoff=0.6)
    if not close and len(name) <= 2:  # "t" for "T": too short for a ratio
        close = [n for n in by_lower if n == name.lower()]
    hint = f" (did you mean {' or '.join(repr(by_lower[c]) for c in close)}?)" if close else ""
    listed = ", ".join(map(repr, known)) or "no fields"
    return FieldError(f"field {name!r} not found{hint}; {where} has {listed}")


#: Percentiles :func:`field_summary` reports (with the minimum and maximum).
SUMMARY_PERCENTILES = (1, 50, 99)
#: Bar heights of :func:`histogram_bars`, empty to full.
_BARS = " ▁▂▃▄▅▆▇█"


def field_summary(values, bins=24):
    """What a user needs to choose opacity points: the finite values' minimum, 1st,
    50th and 99th percentiles (numpy's linear interpolation) and maximum, their count,
    the count of NaN/inf values, and a histogram of `bins` equal bins over [min, max].

    Returns
    -------
    dict
        ``min``, ``p1``, ``p50``, ``p99``, ``max`` (None without a finite value),
        ``finite``, ``nonfinite``, ``counts`` (bins,) and ``edges`` (bins + 1,).

    Examples
    --------
    >>> summary = field_summary([0.0, 1.0, 2.0, 3.0, float("nan")], bins=3)
    >>> summary["p50"], summary["nonfinite"], summary["counts"].tolist()
    (1.5, 1, [1, 1, 2])
    """
    values = np.asarray(values, dtype=np.float64).ravel()
    finite = values[np.isfinite(values)]
    summary = {"finite": int(finite.size), "nonfinite": int(values.size - finite.size)}
    if not finite.size:
        return {**summary, "min": None, **{f"p{q}": None for q in SUMMARY_PERCENTILES}, "max": None,
                "counts": np.zeros(bins, dtype=np.int64), "edges": None}
    lo, hi = float(finite.min()), float(finite.max())
    percentiles = np.percentile(finite, SUMMARY_PERCENTILES)
    counts, edges = np.histogram(finite, bins=bins, range=(lo, hi) if hi > lo else (lo - 0.5, lo + 0.5))
    return {**summary, "min": lo, **{f"p{q}": float(v) for q, v in zip(SUMMARY_PERCENTILES, percentiles)}, "max": hi,
            "counts": counts, "edges": edges}


def histogram_bars(counts):
    """A histogram as one line of bar characters, heights on a log scale (so that a
    tail of a few values still shows next to a peak of millions); a space is an empty bin.

    Examples
    --------
    >>> histogram_bars([0, 1, 10, 100, 1000])
    ' ▁▃▆█'
    """
    counts = np.asarray(counts, dtype=np.float64)
    top = np.log1p(counts.max()) if counts.size and counts.max() > 0 else 1.0
    heights = np.where(counts > 0, np.maximum(1, np.ceil(np.log1p(counts) / top * (len(_BARS) - 1))), 0)
    return "".join(_BARS[int(h)] for h in heights)


def select_field(point_data, cell_data, spec, item_ndim=1, keep_float32=False):
    """Find field `spec` ("name", "name:magnitude", "name:x", "name:1") among the data.

    ``spec=None`` takes :func:`default_field`'s (the first point field, else cell field,
    that is not an identifier or bookkeeping column). The first `item_ndim` axes of a
    field index its points or cells (3 for grids). With `keep_float32`, a float32
    scalar field is returned as it is (not widened to float64).

    Raises
    ------
    FieldError
        If the field does not exist (the message lists the fields there are).
    """
    if spec is None:
        spec = default_field(point_data, cell_data)
        if spec is None:
            raise FieldError("the data has no point or cell field to render")
    if not isinstance(spec, str):
        raise FieldError(f"field = {spec!r}, expected a field name (str)")
    name, _, component = spec.partition(":") if spec not in point_data and spec not in cell_data else (spec, "", "")
    component = component or None
    for data, per_node in ((point_data, True), (cell_data, False)):
        if name in data:
            return SelectedField(spec, _scalar_from(data[name], name, component, item_ndim, keep_float32), per_node)
    raise missing_field(name, [*point_data, *cell_data])


class UnstructuredMesh:
    """A mesh of tetrahedra, hexahedra, wedges and pyramids (VTK node order).

    Parameters
    ----------
    points : (N, 3) float ndarray
        Node coordinates.
    cells : dict of str to (M, k) int ndarray
        Blocks keyed by meshio names ``"tetra"`` (k=4), ``"hexahedron"`` (8),
        ``"wedge"`` (6), ``"pyramid"`` (5). Cells are numbered in block order.
    point_data : dict of str to (N,) or (N, c) ndarray, optional
        Node-centred fields, float32 or float64 (vectors render their magnitude).
    cell_data : dict of str to (M,) ndarray or list of per-block arrays, optional
        Cell-centred fields in cell order (or meshio's list of one array per block).

    Raises
    ------
    InvalidMeshError
        Naming the array and the first bad index and value: wrong shapes or dtypes,
        indices out of range, non-finite coordinates, field length mismatch, unknown
        cell type.

    Notes
    -----
    Degenerate (zero-volume) cells are skipped when rendering and counted in
    ``stats["elements_skipped_degenerate"]``; inverted cells render like the others.

    Examples
    --------
    >>> import numpy as np, hybridvr
    >>> pts = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> mesh = hybridvr.UnstructuredMesh(pts, {"tetra": [[0, 1, 2, 3]]},
    ...                                  point_data={"f": [0., 1, 2, 3]})
    >>> mesh.num_cells, mesh.bounds
    (1, (0.0, 1.0, 0.0, 1.0, 0.0, 1.0))
    """

    def __init__(self, points, cells, point_data=None, cell_data=None):
        self.points = _validate.points_array(points)
        if not isinstance(cells, dict) or not cells:
            raise InvalidMeshError(f"cells: expected a non-empty dict of block name -> (M, k) array, got {type(cells).__name__}")
        blocks, types = [], []
        for name, block in cells.items():
            if name not in CELL_BLOCKS:
                raise InvalidMeshError(
                    f"cells: unknown cell block {name!r}; expected one of {', '.join(CELL_BLOCKS)}", array="cells", value=name)
            code, k = CELL_BLOCKS[name]
            block = _validate.index_array(block, f"cells[{name!r}]", num_points=len(self.points), width=k)
            blocks.append(block.ravel())
            types.append(np.full(len(block), code, dtype=np.uint8))
        self._set_topology(np.concatenate(blocks), np.concatenate(types))
        self._set_fields(point_data, cell_data, block_sizes=[len(t) for t in types])

    @classmethod
    def from_vtk(cls, points, connectivity, offsets, cell_types, point_data=None, cell_data=None):
        """Build from the VTK / PyVista layout.

        Parameters
        ----------
        points : (N, 3) float ndarray
        connectivity : (K,) int ndarray
            Node indices of all cells, concatenated.
        offsets : (M + 1,) or (M,) int ndarray
            Start offsets with a trailing total (VTK 9, PyVista), or the end offsets of
            VTK XML files.
        cell_types : (M,) int ndarray
            VTK codes 10 (tetra), 12 (hexahedron), 13 (wedge), 14 (pyramid).
        point_data, cell_data : dict, optional
            As for the constructor; cell fields in cell order.

        Examples
        --------
        >>> import numpy as np, hybridvr
        >>> pts = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        >>> m = hybridvr.UnstructuredMesh.from_vtk(pts, [0, 1, 2, 3], [0, 4], [10])
        >>> m.cell_types.tolist()
        [10]
        """
        self = cls.__new__(cls)
        self.points = _validate.points_array(points)
        types = _validate.real_array(cell_types, "cell_types")
        if types.ndim != 1 or len(types) == 0 or not np.issubdtype(types.dtype, np.integer):
            raise InvalidMeshError(f"cell_types: shape {types.shape} dtype {types.dtype}, expected (M,) integers, M > 0")
        known = np.isin(types, list(_NODES_OF_TYPE))
        if not known.all():
            i = int(np.flatnonzero(~known)[0])
            raise InvalidMeshError(
                f"cell_types[{i}] = {types[i]}, expected a VTK code in 10 (tetra), 12 (hexahedron), 13 (wedge), 14 (pyramid)",
                array="cell_types", index=i, value=int(types[i]))
        types = types.astype(np.uint8)
        connectivity = _validate.index_array(connectivity, "connectivity", num_points=len(self.points))
        if connectivity.ndim != 1:
            raise InvalidMeshError(f"connectivity: shape {connectivity.shape}, expected (K,)")
        offsets = _validate.real_array(offsets, "offsets")
        if offsets.ndim != 1 or not np.issubdtype(offsets.dtype, np.integer):
            raise InvalidMeshError(f"offsets: shape {offsets.shape} dtype {offsets.dtype}, expected (M + 1,) integers")
        offsets = offsets.astype(np.int64)
        if len(offsets) == len(types):  # VTK XML: end offsets
            offsets = np.concatenate([[0], offsets])
        if len(offsets) != len(types) + 1 or offsets[0] != 0 or offsets[-1] != len(connectivity):
            raise InvalidMeshError(
                f"offsets: {len(offsets)} entries from {offsets[0]} to {offsets[-1]}, expected {len(types) + 1} "
                f"from 0 to len(connectivity) = {len(connectivity)}", array="offsets")
        sizes = np.diff(offsets)
        expected = np.vectorize(_NODES_OF_TYPE.get, otypes=[np.int64])(types)
        bad = sizes != expected
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidMeshError(
                f"offsets: cell {i} ({_NAME_OF_TYPE[int(types[i])]}) has {sizes[i]} nodes, expected {expected[i]}",
                array="offsets", index=i, value=int(sizes[i]))
        self._set_topology(connectivity, types, offsets)
        self._set_fields(point_data, cell_data, block_sizes=None)
        return self

    @classmethod
    def from_meshio(cls, mesh):
        """Build from a ``meshio.Mesh``, keeping its cell order (blocks concatenated).

        Blocks of other cell types (lines, triangles, quadratic cells) are rejected with
        InvalidMeshError naming the block; point and cell data are taken as they are.

        Examples
        --------
        >>> import meshio, numpy as np, hybridvr
        >>> m = meshio.Mesh(np.eye(4, 3), [("tetra", [[0, 1, 2, 3]])], cell_data={"id": [[7.0]]})
        >>> hybridvr.UnstructuredMesh.from_meshio(m).cell_data["id"].tolist()
        [7.0]
        """
        blocks = list(mesh.cells)
        for i, block in enumerate(blocks):
            if block.type not in CELL_BLOCKS:
                raise InvalidMeshError(f"cells[{i}]: block of type {block.type!r} is not one of {', '.join(CELL_BLOCKS)}",
                                       array="cells", index=i, value=block.type)
        connectivity = np.concatenate([np.asarray(b.data, dtype=np.int64).ravel() for b in blocks])
        types = np.concatenate([np.full(len(b.data), CELL_BLOCKS[b.type][0], dtype=np.uint8) for b in blocks])
        sizes = np.concatenate([np.full(len(b.data), CELL_BLOCKS[b.type][1], dtype=np.int64) for b in blocks])
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        cell_data = {name: np.concatenate([np.asarray(v) for v in values]) for name, values in mesh.cell_data.items()}
        return cls.from_vtk(mesh.points, connectivity, offsets, types, point_data=dict(mesh.point_data),
                            cell_data=cell_data)

    def _set_topology(self, connectivity, cell_types, offsets=None):
        self.connectivity = connectivity
        self.cell_types = cell_types
        if offsets is None:
            sizes = np.vectorize(_NODES_OF_TYPE.get, otypes=[np.int64])(cell_types) if len(cell_types) else np.zeros(0, np.int64)
            offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.offsets = offsets

    def _set_fields(self, point_data, cell_data, block_sizes):
        self.point_data = {}
        for name, values in (point_data or {}).items():
            self.point_data[str(name)] = _validate.field_array(
                values, f"point_data[{name!r}]", length=len(self.points), what="point")
        self.cell_data = {}
        for name, values in (cell_data or {}).items():
            if isinstance(values, (list, tuple)) and block_sizes is not None and len(values) == len(block_sizes) \
                    and all(np.ndim(v) >= 1 for v in values) and len(block_sizes) > 1:
                values = np.concatenate([np.asarray(v) for v in values])
            elif isinstance(values, (list, tuple)) and len(values) == 1 and np.ndim(values[0]) >= 1:
                values = values[0]
            self.cell_data[str(name)] = _validate.field_array(
                values, f"cell_data[{name!r}]", length=self.num_cells, what="cell")

    @property
    def num_points(self):
        return len(self.points)

    @property
    def num_cells(self):
        return len(self.cell_types)

    @property
    def bounds(self):
        """(xmin, xmax, ymin, ymax, zmin, zmax) of the points."""
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        return tuple(float(v) for pair in zip(lo, hi) for v in pair)

    def split(self, n):
        """`n` pieces with about equal cell counts, in the mesh's own cell order.

        Each piece carries only the nodes its cells use (renumbered) and the matching
        slices of every field, except that piece 0 also carries the nodes no cell uses:
        they count in the bounds and field ranges a render reduces over the pieces, as
        they do for the whole mesh, so the image does not depend on the number of
        pieces. Piece k holds cells ``bounds[k]:bounds[k + 1]`` with
        ``bounds = np.linspace(0, num_cells, n + 1).astype(int)``, so the pieces
        concatenated in order are the mesh (the paper does not repartition).

        Examples
        --------
        >>> import numpy as np, hybridvr
        >>> pts = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
        >>> mesh = hybridvr.UnstructuredMesh(pts, {"tetra": [[0, 1, 2, 3], [1, 2, 3, 4]]})
        >>> [p.num_cells for p in mesh.split(2)], mesh.split(2)[1].num_points
        ([1, 1], 4)
        """
        n = int(n)
        if not 1 <= n <= max(1, self.num_cells):
            raise InvalidMeshError(f"split: n = {n}, expected 1 <= n <= {self.num_cells} (the number of cells)")
        bounds = np.linspace(0, self.num_cells, n + 1).astype(np.int64)
        used = np.zeros(self.num_points, dtype=bool)
        used[self.connectivity] = True
        unused = np.flatnonzero(~used)
        return [self._piece(int(a), int(b), unused if k == 0 else None)
                for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))]

    def _piece(self, first, stop, extra_nodes=None):
        begin, end = self.offsets[first], self.offsets[stop]
        cell_nodes = self.connectivity[begin:end]
        nodes_in = cell_nodes if extra_nodes is None or not len(extra_nodes) else \
            np.concatenate([cell_nodes, extra_nodes])
        nodes, connectivity = np.unique(nodes_in, return_inverse=True)
        piece = UnstructuredMesh.__new__(UnstructuredMesh)
        piece.points = self.points[nodes]
        piece._set_topology(connectivity.astype(np.int64).ravel()[:len(cell_nodes)], self.cell_types[first:stop],
                            self.offsets[first:stop + 1] - begin)
        piece.point_data = {k: v[nodes] for k, v in self.point_data.items()}
        piece.cell_data = {k: v[first:stop] for k, v in self.cell_data.items()}
        return piece

    def field(self, spec=None):
        """The :class:`SelectedField` named by `spec` (see :func:`select_field`)."""
        return select_field(self.point_data, self.cell_data, spec)

    def __repr__(self):
        counts = {_NAME_OF_TYPE[c]: int(n) for c, n in zip(*np.unique(self.cell_types, return_counts=True))}
        fields = [*self.point_data, *self.cell_data]
        return f"UnstructuredMesh({self.num_points} points, cells={counts}, fields={fields})"
