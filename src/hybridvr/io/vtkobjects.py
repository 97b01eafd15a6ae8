"""VTK and PyVista data objects as hybridvr data: :func:`from_vtk`.

The rules (the same for objects in memory and for the VTK XML files of
:mod:`hybridvr.io.vtkfiles`, which are read into such objects first):

- ``vtkImageData`` becomes a :class:`~hybridvr.RectilinearGrid` with the image's
  origin, spacing and extent (node ``(i, j, k)`` of the extent at ``origin + (i, j, k)
  * spacing``); one with a direction matrix other than the identity (a rotated image)
  becomes a :class:`~hybridvr.CurvilinearGrid` of its node positions.
  ``vtkRectilinearGrid`` becomes a RectilinearGrid of its axes, ``vtkStructuredGrid``
  a CurvilinearGrid. An axis that decreases (negative spacing) is reversed, fields
  with it. A structured data set with an axis of one node is lower-dimensional.
- ``vtkUnstructuredGrid`` becomes an :class:`~hybridvr.UnstructuredMesh`, keeping the
  cell order: voxels become hexahedra, quadratic cells are linearized on their
  corners, lower-dimensional cells are skipped, other 3-D cells (polyhedra, prisms,
  Lagrange and Bezier cells) are a ReadError; points no kept cell uses are dropped.
- ``vtkPolyData`` becomes a :class:`~hybridvr.PointCloud` of its points and point
  fields (its cells, lines or triangles, are not volumes).
- Composite objects (``vtkMultiBlockDataSet``, ``vtkPartitionedDataSet`` ...) are
  flattened and their blocks merged by :func:`merge`.

One concept in one module (over 600 lines): these conversion rules, which the objects
in memory and the XML files share.
- Ghosts: cells whose ``vtkGhostType`` is not 0, and cells with a hidden point
  (``vtkGhostType`` bit 2), are never sampled. A structured data set whose ghost
  cells form boundary layers (the pieces of a partitioned file) is cropped to the
  block of the other cells; otherwise it becomes hexahedra and the ghost cells are
  dropped. Points of a point cloud whose ``vtkGhostType`` is not 0 are dropped. The
  ``vtkGhostType`` arrays are not kept as fields.
- Fields keep their names; one component is a scalar, more a vector (or a flattened
  tensor). Non-numeric arrays (strings, bits) are skipped.

Every change is a line of the result's ``read_notes``. The object given is not
modified: fields are read-only uses of its arrays (views where no conversion is needed).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, replace

import numpy as np

from ..curvilinear import CurvilinearGrid
from ..errors import InvalidParameterError, ReadError
from ..mesh import UnstructuredMesh
from ..points import PointCloud
from ..rectilinear import RectilinearGrid
from . import _common
from ._optional import require
from .meshes import _compact

__all__ = ["from_vtk", "merge", "StructuredPatch", "structured_patch", "crop_ghosts", "patch_data"]

GHOST = "vtkGhostType"
#: vtkGhostType bit of a hidden (blanked) point: the cells using it are not drawn.
HIDDEN_POINT = 2
VTK_BIT = 1

#: VTK cell type -> (the linear VTK type it is rendered as, the nodes of the cell taken, in order)
CELL_TYPES = {
    10: (10, (0, 1, 2, 3)),                     # tetra
    12: (12, tuple(range(8))),                  # hexahedron
    13: (13, tuple(range(6))),                  # wedge
    14: (14, tuple(range(5))),                  # pyramid
    11: (12, (0, 1, 3, 2, 4, 5, 7, 6)),         # voxel: a hexahedron with x, y-ordered nodes
    24: (10, (0, 1, 2, 3)),                     # quadratic tetra
    25: (12, tuple(range(8))),                  # quadratic hexahedron
    26: (13, tuple(range(6))),                  # quadratic wedge
    27: (14, tuple(range(5))),                  # quadratic pyramid
    29: (12, tuple(range(8))),                  # triquadratic hexahedron
    31: (13, tuple(range(6))),                  # quadratic-linear wedge
    32: (13, tuple(range(6))),                  # biquadratic-quadratic wedge
    33: (12, tuple(range(8))),                  # biquadratic-quadratic hexahedron
    37: (14, tuple(range(5))),                  # triquadratic pyramid
}
#: Nodes per cell of the types above (VTK fixes them).
CELL_NODES = {10: 4, 12: 8, 13: 6, 14: 5, 11: 8, 24: 10, 25: 20, 26: 15, 27: 13, 29: 27, 31: 12, 32: 18, 33: 24,
              37: 19}


class LowerDimensional(ReadError):
    """A data object with nothing to render as a volume (empty, 2-D, only surface
    cells); a composite object skips such a block (``reason`` says why)."""

    def __init__(self, source, reason):
        super().__init__(f"{source}: {reason}")
        self.reason = reason


def _vtk():
    """(numpy_support, vtkCommonDataModel), importing vtk on first use."""
    require("vtkmodules", "VTK data")
    return (importlib.import_module("vtkmodules.util.numpy_support"),
            importlib.import_module("vtkmodules.vtkCommonDataModel"))


def _type_info(code):
    """(class name, dimension) of VTK cell type `code`; (None, None) for a code VTK does not know."""
    model = _vtk()[1]
    utilities = getattr(model, "vtkCellTypeUtilities", None) or model.vtkCellTypes  # vtk >= 9.6 moved them
    name = utilities.GetClassNameFromTypeId(int(code))
    if name == "UnknownClass":  # (GetDimension would print an error)
        return None, None
    return name, utilities.GetDimension(int(code))


# --------------------------------------------------------------------------------------
# Arrays
# --------------------------------------------------------------------------------------
def _attribute_arrays(attributes, count, kind, source, notes):
    """(fields, ghost) of a vtkPointData / vtkCellData: name -> (count,) or (count, k)
    numpy view of the array, and the vtkGhostType values (or None)."""
    numpy_support = _vtk()[0]
    fields, ghost = {}, None
    for i in range(attributes.GetNumberOfArrays()):
        array, name = attributes.GetArray(i), attributes.GetArrayName(i)
        if array is None or array.GetDataType() == VTK_BIT:  # string and bit arrays
            notes.append(f"{kind} field {name!r} skipped (not numeric)")
            continue
        if not name:
            name = f"{kind}_array_{i}"
            notes.append(f"an unnamed {kind} array is the field {name!r}")
        values = numpy_support.vtk_to_numpy(array)
        if len(values) != count:
            raise ReadError(f"{source}: {kind} field {name!r} has {len(values)} values, expected {count} "
                            f"(one per {kind})")
        if values.ndim == 2 and values.shape[1] == 1:
            values = values[:, 0]
        if name == GHOST:
            ghost = values.ravel()
        else:
            fields[name] = values
    return fields, ghost


def _fields(data, source, specs, notes):
    """(point fields, cell fields, point ghost, cell ghost) of a vtkDataSet, only the
    fields `specs` asks for."""
    points, point_ghost = _attribute_arrays(data.GetPointData(), data.GetNumberOfPoints(), "point", source, notes)
    cells, cell_ghost = _attribute_arrays(data.GetCellData(), data.GetNumberOfCells(), "cell", source, notes)
    points, cells = _common.keep_fields(source, points, specs, also=cells)
    if point_ghost is not None:
        notes.append(f"point field {GHOST!r} not kept")
    return points, cells, point_ghost, cell_ghost


def _points(data, source):
    """(N, 3) view of a vtkPointSet's points (float32 or float64)."""
    points = data.GetPoints()
    if points is None or points.GetNumberOfPoints() == 0:
        raise LowerDimensional(source, "no points")
    return _vtk()[0].vtk_to_numpy(points.GetData()).reshape(-1, 3)


# --------------------------------------------------------------------------------------
# Structured data: image, rectilinear and structured grids
# --------------------------------------------------------------------------------------
def _on_grid(values, dims):
    """A flat field with x fastest (VTK's order) as an (nx, ny, nz[, k]) view."""
    nx, ny, nz = dims
    extra = values.shape[1:]
    return values.reshape((nz, ny, nx) + extra).transpose((2, 1, 0) + tuple(range(3, 3 + len(extra))))


@dataclass(frozen=True)
class StructuredPatch:
    """A structured data set in index space, before it becomes a grid: patches of one
    data set (the pieces of a ``.pvti`` file) are cropped and put together here.

    Attributes
    ----------
    lo : (3,) tuple of int
        Index of the first node in the whole data set (its VTK extent's start).
    point_data, cell_data : dict of str to ndarray
        (nx, ny, nz[, k]) node fields and (nx-1, ny-1, nz-1[, k]) cell fields.
    axes : list of 3 (n,) ndarray, or None
        Node coordinates per axis (image and rectilinear data).
    points : (nx, ny, nz, 3) ndarray, or None
        Node positions (structured grids and rotated images).
    keep : (nx-1, ny-1, nz-1) bool ndarray, or None
        The cells that are not ghosts (None: all of them).
    """

    lo: tuple
    point_data: dict
    cell_data: dict
    axes: list | None = None
    points: np.ndarray | None = None
    keep: np.ndarray | None = None

    @property
    def dims(self):
        return tuple(len(a) for a in self.axes) if self.axes is not None else tuple(self.points.shape[:3])

    @property
    def num_cells(self):
        return int(np.prod([d - 1 for d in self.dims]))

    def crop(self, lo, hi):
        """The cells ``[lo, hi)`` (per axis, local indices) as a patch of their own."""
        nodes = tuple(slice(a, b + 1) for a, b in zip(lo, hi))
        cells = tuple(slice(a, b) for a, b in zip(lo, hi))
        return StructuredPatch(
            lo=tuple(int(s + a) for s, a in zip(self.lo, lo)),
            point_data={k: v[nodes] for k, v in self.point_data.items()},
            cell_data={k: v[cells] for k, v in self.cell_data.items()},
            axes=None if self.axes is None else [a[s] for a, s in zip(self.axes, nodes)],
            points=None if self.points is None else self.points[nodes],
            keep=None if self.keep is None else self.keep[cells])

    def increasing(self, notes):
        """The patch with every decreasing axis reversed (fields too), as grids need."""
        if self.axes is None:
            return self
        flips = [a for a, axis in enumerate(self.axes) if axis[-1] < axis[0]]
        if not flips:
            return self
        for a in flips:
            notes.append(f"{'xyz'[a]} coordinates decrease in the data: axis reversed, fields with it")

        def flip(v):
            return v[tuple(slice(None, None, -1) if a in flips else slice(None) for a in range(3))]

        return replace(self, axes=[a[::-1] if i in flips else a for i, a in enumerate(self.axes)],
                       point_data={k: flip(v) for k, v in self.point_data.items()},
                       cell_data={k: flip(v) for k, v in self.cell_data.items()},
                       keep=None if self.keep is None else flip(self.keep))

    def grid(self, source):
        """The RectilinearGrid (axes) or CurvilinearGrid (points) of the patch, all its cells."""
        if self.axes is not None:
            return _common.content_errors(source, RectilinearGrid, *self.axes, point_data=self.point_data,
                                          cell_data=self.cell_data)
        return _common.content_errors(source, CurvilinearGrid, self.points, point_data=self.point_data,
                                      cell_data=self.cell_data)


def _ghost_mask(dims, point_ghost, cell_ghost):
    """(nx-1, ny-1, nz-1) bool of the cells to keep, or None when all are kept."""
    keep = None
    if cell_ghost is not None and cell_ghost.any():
        keep = _on_grid(cell_ghost, tuple(d - 1 for d in dims)) == 0
    if point_ghost is not None and (point_ghost & HIDDEN_POINT).any():
        hidden = _on_grid((point_ghost & HIDDEN_POINT) != 0, dims)
        touched = np.zeros(tuple(d - 1 for d in dims), dtype=bool)
        for di in (0, 1):
            for dj in (0, 1):
                for dk in (0, 1):
                    touched |= hidden[di:di + dims[0] - 1, dj:dj + dims[1] - 1, dk:dk + dims[2] - 1]
        keep = ~touched if keep is None else keep & ~touched
    return keep


def _direction(image):
    matrix = image.GetDirectionMatrix()
    return np.array([[matrix.GetElement(i, j) for j in range(3)] for i in range(3)])


def structured_patch(data, source, specs, notes, *, piece=False):
    """The :class:`StructuredPatch` of a vtkImageData, vtkRectilinearGrid or
    vtkStructuredGrid, with the fields `specs` asks for (an image whose extent does not
    start at 0 is noted, unless it is a `piece` of a larger one).

    Raises
    ------
    LowerDimensional
        For an axis of one node (a 2-D data set) or an empty one.
    """
    extent = data.GetExtent()  # (GetDimensions() takes an argument for some classes)
    dims = tuple(int(extent[2 * a + 1] - extent[2 * a] + 1) for a in range(3))
    if min(dims) < 2:
        what = "empty" if min(dims) < 1 else f"a {dims[0]} x {dims[1]} x {dims[2]} data set, not a volume (an axis " \
                                             "of one node)"
        raise LowerDimensional(source, what)
    lo = tuple(int(e) for e in extent[0::2])
    point_fields, cell_fields, point_ghost, cell_ghost = _fields(data, source, specs, notes)
    cells = tuple(d - 1 for d in dims)
    patch = dict(lo=lo, point_data={k: _on_grid(v, dims) for k, v in point_fields.items()},
                 cell_data={k: _on_grid(v, cells) for k, v in cell_fields.items()},
                 keep=_ghost_mask(dims, point_ghost, cell_ghost))
    if data.IsA("vtkImageData"):
        origin, spacing = np.array(data.GetOrigin()), np.array(data.GetSpacing())
        index = [np.arange(extent[2 * a], extent[2 * a + 1] + 1) for a in range(3)]
        direction = _direction(data)
        if any(lo) and not piece:
            shown = ", ".join(f"{extent[2 * a]}..{extent[2 * a + 1]}" for a in range(3))
            notes.append(f"image extent {shown}: its first node is origin + {lo} x spacing")
        with np.errstate(over="ignore", invalid="ignore"):  # absurd origins: the grid's finite check says so
            if np.array_equal(direction, np.eye(3)):
                return StructuredPatch(axes=[origin[a] + spacing[a] * index[a] for a in range(3)], **patch)
            notes.append(f"image data with direction matrix {direction.tolist()} (rotated): read as a "
                         "CurvilinearGrid")
            ijk = np.stack(np.meshgrid(*index, indexing="ij"), axis=-1) * spacing
            return StructuredPatch(points=origin + ijk @ direction.T, **patch)
    if data.IsA("vtkRectilinearGrid"):
        numpy_support = _vtk()[0]
        axes = [numpy_support.vtk_to_numpy(c).ravel() for c in
                (data.GetXCoordinates(), data.GetYCoordinates(), data.GetZCoordinates())]
        for a, (axis, n) in enumerate(zip(axes, dims)):
            if len(axis) != n:
                raise ReadError(f"{source}: {len(axis)} {'xyz'[a]} coordinates, expected {n} (the extent's nodes)")
        return StructuredPatch(axes=axes, **patch)
    points = _points(data, source)
    if len(points) != int(np.prod(dims)):
        raise ReadError(f"{source}: {len(points)} points, expected {dims[0]} x {dims[1]} x {dims[2]}")
    return StructuredPatch(points=_on_grid(points, dims), **patch)


def crop_ghosts(patch, source, notes):
    """`patch` without its ghost cells when they are boundary layers (cropped to the
    block of the other cells, noted), or None when they are not."""
    keep = patch.keep
    if keep is None or keep.all():
        return replace(patch, keep=None)
    ghosts = int(keep.size - np.count_nonzero(keep))
    if ghosts == keep.size:
        raise ReadError(f"{source}: every cell is a ghost cell ({GHOST} != 0, or a hidden point)")
    used = [np.flatnonzero(keep.any(axis=tuple(b for b in range(3) if b != a))) for a in range(3)]
    lo, hi = [int(u[0]) for u in used], [int(u[-1]) + 1 for u in used]
    if int(np.prod(np.subtract(hi, lo))) != keep.size - ghosts:  # holes, or ghosts inside
        return None
    shown = " x ".join(str(b - a) for a, b in zip(lo, hi))
    notes.append(f"dropped {ghosts} ghost cells ({GHOST} != 0) in boundary layers: cropped to the {shown} block "
                 "of the other cells")
    return replace(patch.crop(lo, hi), keep=None)


def patch_data(patch, source, notes):
    """The grid of a patch with its ghost cells dropped: the patch cropped to the block
    of its other cells when the ghosts are boundary layers, else hexahedra."""
    cropped = crop_ghosts(patch, source, notes)
    if cropped is not None:
        return cropped.increasing(notes).grid(source)
    ghosts = int(patch.keep.size - np.count_nonzero(patch.keep))
    notes.append(f"dropped {ghosts} ghost cells ({GHOST} != 0), which are not boundary layers: converted to "
                 "hexahedra to drop them")
    patch = patch.increasing(notes)
    mesh = patch.grid(source).to_unstructured()
    # RectilinearGrid numbers its hexahedra with x fastest, CurvilinearGrid in C order.
    return drop_cells(mesh, patch.keep.ravel(order="F" if patch.axes is not None else "C"), source, notes)


def drop_cells(mesh, keep, source, notes):
    """`mesh` with only the cells `keep` (bool per cell) and the points they use."""
    sizes = np.diff(mesh.offsets)
    connectivity = mesh.connectivity[np.repeat(keep, sizes)]
    offsets = np.concatenate([[0], np.cumsum(sizes[keep])])
    points, connectivity, point_data = _compact(source, mesh.points, connectivity, mesh.point_data, notes)
    return _common.content_errors(source, UnstructuredMesh.from_vtk, points, connectivity, offsets,
                                  mesh.cell_types[keep], point_data=point_data,
                                  cell_data={k: v[keep] for k, v in mesh.cell_data.items()})


# --------------------------------------------------------------------------------------
# Unstructured grids and point sets
# --------------------------------------------------------------------------------------
def _cell_types(grid):
    """The per-cell types array: GetCellTypes() from vtk 9.6, GetCellTypesArray() before."""
    try:
        types = grid.GetCellTypes()
    except TypeError:  # vtk < 9.6: GetCellTypes(vtkCellTypes) fills the distinct types
        types = None
    if types is None or not hasattr(types, "GetNumberOfTuples"):
        types = grid.GetCellTypesArray()
    return _vtk()[0].vtk_to_numpy(types).ravel()


def _solid_cells(source, types, notes):
    """Bool mask of the cells to render; lower-dimensional ones noted, unsupported 3-D
    ones a ReadError."""
    codes, counts = np.unique(types, return_counts=True)
    skipped = []
    for code, count in zip(codes.tolist(), counts.tolist()):
        name, dim = _type_info(code)
        if name is None:
            raise ReadError(f"{source}: {count} cells of VTK type {code}, which is not a VTK cell type")
        if code in CELL_TYPES:
            if code == 11:
                notes.append(f"{count} voxel cells converted to hexahedra (nodes reordered 0,1,3,2,4,5,7,6)")
            elif CELL_TYPES[code][0] != code:
                notes.append(f"{count} {name} cells (VTK type {code}) linearized on their "
                             f"{len(CELL_TYPES[code][1])} corner nodes")
        elif dim == 3:
            raise ReadError(f"{source}: {count} cells of VTK type {code} ({name}), a kind of 3-D cell hybridvr "
                            "cannot render yet (it reads tetrahedra, hexahedra, wedges, pyramids, voxels and their "
                            "quadratic forms)")
        else:
            skipped.append(f"{count} {name}")
    if skipped and len(skipped) == len(codes):
        raise LowerDimensional(source, f"no 3-D cells (it has {', '.join(skipped)} cells)")
    for text in skipped:
        notes.append(f"skipped {text} cells (lower-dimensional)")
    return np.isin(types, list(CELL_TYPES))


def _linear_topology(source, connectivity, offsets, types, kept):
    """(connectivity, offsets, types) of cells `kept` as the linear cells they render as."""
    types = types[kept]
    starts, sizes = offsets[kept], offsets[kept + 1] - offsets[kept]
    widths = np.empty(len(kept), dtype=np.int64)
    linear = np.empty(len(kept), dtype=np.uint8)
    groups = {}
    for code in np.unique(types).tolist():
        cells = np.flatnonzero(types == code)
        bad = sizes[cells] != CELL_NODES[code]
        if bad.any():
            i = int(cells[np.flatnonzero(bad)[0]])
            raise ReadError(f"{source}: cell {int(kept[i])} (VTK type {code}) has {sizes[i]} nodes, expected "
                            f"{CELL_NODES[code]}")
        target, take = CELL_TYPES[code]
        widths[cells], linear[cells] = len(take), target
        groups[code] = (cells, np.array(take, dtype=np.int64))
    new_offsets = np.concatenate([[0], np.cumsum(widths)])
    out = np.empty(int(new_offsets[-1]), dtype=np.int64)
    for cells, take in groups.values():  # one gather per cell type, cells stay in their order
        out[new_offsets[cells][:, None] + np.arange(len(take))] = connectivity[starts[cells][:, None] + take]
    return out, new_offsets, linear


def _unstructured(grid, source, specs, notes):
    points = _points(grid, source)
    if grid.GetNumberOfCells() == 0:
        raise LowerDimensional(source, f"no cells ({len(points)} points)")
    numpy_support = _vtk()[0]
    cells = grid.GetCells()
    offsets = numpy_support.vtk_to_numpy(cells.GetOffsetsArray()).astype(np.int64, copy=False)
    connectivity = numpy_support.vtk_to_numpy(cells.GetConnectivityArray()).astype(np.int64, copy=False)
    types = _cell_types(grid)
    if len(offsets) != len(types) + 1 or offsets[0] != 0 or offsets[-1] != len(connectivity):
        raise ReadError(f"{source}: cell offsets ({len(offsets)} from {offsets[0]} to {offsets[-1]}) do not match "
                        f"{len(types)} cells of {len(connectivity)} node indices")
    keep = _solid_cells(source, types, notes)
    point_fields, cell_fields, point_ghost, cell_ghost = _fields(grid, source, specs, notes)
    if cell_ghost is not None:
        ghost = (cell_ghost != 0) & keep
        notes.append(f"dropped {int(ghost.sum())} ghost cells ({GHOST} != 0)" if ghost.any() else
                     f"cell field {GHOST!r} (no ghost cells) not kept")
        keep &= cell_ghost == 0
    if point_ghost is not None and (point_ghost & HIDDEN_POINT).any():
        bad = np.logical_or.reduceat((point_ghost[connectivity] & HIDDEN_POINT) != 0, offsets[:-1]) & keep
        notes.append(f"dropped {int(bad.sum())} cells with a hidden point ({GHOST} bit {HIDDEN_POINT})")
        keep &= ~bad
    if not keep.any():
        raise ReadError(f"{source}: every 3-D cell is a ghost cell ({GHOST} != 0)")
    kept = np.flatnonzero(keep)
    connectivity, offsets, types = _linear_topology(source, connectivity, offsets, types, kept)
    points, connectivity, point_fields = _compact(source, points, connectivity, point_fields, notes)
    return _common.content_errors(source, UnstructuredMesh.from_vtk, points, connectivity, offsets, types,
                                  point_data=point_fields, cell_data={k: v[kept] for k, v in cell_fields.items()})


def _cloud(poly, source, specs, notes):
    points = _points(poly, source)
    point_fields, cell_fields, point_ghost, _ = _fields(poly, source, specs, notes)
    if cell_fields:
        notes.append(f"cell fields {', '.join(map(repr, cell_fields))} not kept: a point cloud has point fields only")
    if point_ghost is not None and point_ghost.any():
        keep = point_ghost == 0
        notes.append(f"dropped {int((~keep).sum())} ghost points ({GHOST} != 0)")
        points, point_fields = points[keep], {k: v[keep] for k, v in point_fields.items()}
        if not len(points):
            raise ReadError(f"{source}: every point is a ghost point ({GHOST} != 0)")
    return _common.content_errors(source, PointCloud, points, point_fields)


# --------------------------------------------------------------------------------------
# Composite objects and merging
# --------------------------------------------------------------------------------------
def _leaves(tree):
    """[(label, data object or None)] of a vtkDataObjectTree's leaves, in order."""
    meta_name = _vtk()[1].vtkCompositeDataSet.NAME()
    iterator = tree.NewIterator()
    iterator.SkipEmptyNodesOff()
    iterator.VisitOnlyLeavesOn()
    iterator.InitTraversal()
    leaves = []
    while not iterator.IsDoneWithTraversal():
        meta = iterator.GetCurrentMetaData() if iterator.HasCurrentMetaData() else None
        name = meta.Get(meta_name) if meta is not None and meta.Has(meta_name) else None
        label = f"block {len(leaves)}" + (f" ({name})" if name else "")  # leaves counted as a .vtm file's
        leaves.append((label, iterator.GetCurrentDataObject()))
        iterator.GoToNextItem()
    return leaves


def _tree(tree, source, specs, notes):
    blocks = []
    for label, leaf in _leaves(tree):
        if leaf is None:
            notes.append(f"{label}: empty, skipped")
            continue
        leaf_notes = []
        try:
            data = convert(leaf, f"{source} {label}", specs, leaf_notes)
        except LowerDimensional as exc:
            notes.append(f"{label}: {exc.reason}, skipped")
            continue
        notes.extend(f"{label}: {n}" for n in leaf_notes)
        blocks.append((label, data))
    return merge(blocks, source, notes)


def _common_fields(blocks, attribute, notes):
    """The field names every block has (with one shape per value), noting the others."""
    names = [list(getattr(d, attribute)) for _, d in blocks]
    shared = [n for n in names[0] if all(n in other for other in names[1:])]
    shared = [n for n in shared if len({getattr(d, attribute)[n].shape[1:] for _, d in blocks}) == 1]
    for n in dict.fromkeys(x for group in names for x in group):
        if n not in shared:
            notes.append(f"{attribute.replace('_data', '')} field {n!r} not kept: not in every block with one shape")
    return shared


def _concatenate_meshes(blocks, source, notes):
    meshes = [d for _, d in blocks]
    point_names = _common_fields(blocks, "point_data", notes)
    cell_names = _common_fields(blocks, "cell_data", notes)
    bases = np.cumsum([0] + [m.num_points for m in meshes[:-1]])
    ends = np.cumsum([0] + [len(m.connectivity) for m in meshes])
    connectivity = np.concatenate([m.connectivity + b for m, b in zip(meshes, bases)])
    offsets = np.concatenate([[0]] + [m.offsets[1:] + e for m, e in zip(meshes, ends[:-1])])
    return _common.content_errors(
        source, UnstructuredMesh.from_vtk, np.concatenate([m.points for m in meshes]), connectivity, offsets,
        np.concatenate([m.cell_types for m in meshes]),
        point_data={n: np.concatenate([m.point_data[n] for m in meshes]) for n in point_names},
        cell_data={n: np.concatenate([m.cell_data[n] for m in meshes]) for n in cell_names})


def merge(blocks, source, notes, *, kind=None):
    """One data set from the blocks of a composite data set or of a multi-piece file.

    Parameters
    ----------
    blocks : list of (str, data)
        Labelled hybridvr data sets, in order (empty blocks already left out).
    source : str
        Named in errors.
    notes : list of str
        Gets a line per conversion or skipped block.
    kind : {'single', 'mesh', 'cloud'}, optional
        What the blocks make. Default: the one block itself; a PointCloud when every
        block is one; else an UnstructuredMesh. Per-rank reads pass the kind of the
        whole file, so that every rank's share is the same kind of data.

    Returns
    -------
    UnstructuredMesh, RectilinearGrid, CurvilinearGrid or PointCloud
        Meshes are concatenated in block order (points are not merged between blocks);
        structured blocks become hexahedra first and point clouds beside volume blocks
        are skipped (noted). Only the fields every block has are kept.

    Examples
    --------
    >>> import hybridvr
    >>> grid = hybridvr.RectilinearGrid.uniform((2, 2, 2), point_data={"f": [0.0] * 8})
    >>> notes = []
    >>> merge([("a", grid), ("b", grid)], "two", notes).num_cells
    2
    >>> for note in notes:
    ...     print(note)
    a: RectilinearGrid of 1 cells converted to hexahedra, to be merged
    b: RectilinearGrid of 1 cells converted to hexahedra, to be merged
    """
    if not blocks:
        raise LowerDimensional(source, "nothing to render: every block is empty or lower-dimensional")
    clouds = [isinstance(d, PointCloud) for _, d in blocks]
    if kind is None:
        kind = "single" if len(blocks) == 1 else "cloud" if all(clouds) else "mesh"
    if kind == "single":
        return blocks[0][1]
    if kind == "cloud":
        if not all(clouds):
            raise ReadError(f"{source}: point cloud blocks and volume blocks in one share")
        names = _common_fields(blocks, "point_data", notes)
        return _common.content_errors(source, PointCloud, np.concatenate([d.positions for _, d in blocks]),
                                      {n: np.concatenate([d.point_data[n] for _, d in blocks]) for n in names})
    meshes = []
    for (label, data), cloud in zip(blocks, clouds):
        if cloud:
            notes.append(f"{label}: a point cloud beside volume blocks, skipped (lower-dimensional)")
            continue
        if not isinstance(data, UnstructuredMesh):
            notes.append(f"{label}: {type(data).__name__} of {data.num_cells} cells converted to hexahedra, to be "
                         "merged")
            data = data.to_unstructured()
        meshes.append((label, data))
    if not meshes:
        raise ReadError(f"{source}: no volume block among the point cloud blocks of this share")
    return meshes[0][1] if len(meshes) == 1 else _concatenate_meshes(meshes, source, notes)


# --------------------------------------------------------------------------------------
# The public converter
# --------------------------------------------------------------------------------------
def convert(data, source, specs, notes):
    """hybridvr data from any VTK data object (see the module's rules); `notes` gets the
    changes. Raises LowerDimensional for nothing to render, ReadError, FieldError."""
    if data.IsA("vtkDataObjectTree"):
        return _tree(data, source, specs, notes)
    if data.IsA("vtkImageData") or data.IsA("vtkRectilinearGrid") or data.IsA("vtkStructuredGrid"):
        return patch_data(structured_patch(data, source, specs, notes), source, notes)
    if data.IsA("vtkUnstructuredGrid"):
        return _unstructured(data, source, specs, notes)
    if data.IsA("vtkPolyData"):
        return _cloud(data, source, specs, notes)
    raise ReadError(f"{source}: a {data.GetClassName()}, which hybridvr does not read (it reads vtkImageData, "
                    "vtkRectilinearGrid, vtkStructuredGrid, vtkUnstructuredGrid, vtkPolyData and composite data "
                    "sets of them)")


def from_vtk(data, *, source=None, field=None):
    """hybridvr data from a VTK data object (PyVista objects are ones too).

    Parameters
    ----------
    data : vtkDataObject
        ``vtkImageData``, ``vtkRectilinearGrid``, ``vtkStructuredGrid``,
        ``vtkUnstructuredGrid``, ``vtkPolyData``, or a composite data set of them
        (``vtkMultiBlockDataSet``, ``vtkPartitionedDataSet``), or the PyVista classes
        built on them (``pyvista.ImageData``, ``pyvista.UnstructuredGrid``,
        ``pyvista.MultiBlock`` ...). Not modified.
    source : str, optional
        Named in errors and notes (default: the VTK class name).
    field : str or list of str, optional
        Keep only these point/cell fields (``"name:x"`` asks for ``name``).

    Returns
    -------
    RectilinearGrid, CurvilinearGrid, UnstructuredMesh or PointCloud
        As the module's rules say, with ``read_notes`` listing what was converted,
        dropped or skipped.

    Raises
    ------
    InvalidParameterError
        If `data` is not a VTK object.
    ReadError
        Naming `source`: nothing to render (empty, 2-D, surface cells only), a kind of
        cell or data object hybridvr does not read, arrays of the wrong size.
    FieldError
        A requested field the data does not have.

    Examples
    --------
    >>> from vtkmodules.vtkCommonDataModel import vtkImageData
    >>> image = vtkImageData()
    >>> image.SetDimensions(4, 3, 2); image.SetSpacing(0.5, 1.0, 2.0)
    >>> from_vtk(image)
    RectilinearGrid(dims=(4, 3, 2), bounds=(0.0, 1.5, 0.0, 2.0, 0.0, 2.0), fields=[])
    """
    if not (hasattr(data, "IsA") and hasattr(data, "GetClassName")):
        raise InvalidParameterError(f"from_vtk: a {type(data).__name__}, expected a VTK data object")
    _vtk()
    source = data.GetClassName() if source is None else str(source)
    notes = []
    result = convert(data, source, _common.wanted_fields(field), notes)
    return _common.attach(result, notes)
