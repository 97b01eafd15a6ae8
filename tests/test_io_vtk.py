"""Tests of the vtk-based readers (hybridvr.io.vtkfiles) and converter (hybridvr.io.from_vtk):
known synthetic data written by VTK's own writers comes back exactly and renders like
the in-memory data; multi-piece files are read per rank from each rank's own piece
files with the serial picture; VTK and PyVista objects render as their files do; and
damaged, mislabelled or incomplete files are ReadErrors naming the file."""

import doctest
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest
import pyvista as pv

import hybridvr
from hybridvr import io as hio
from hybridvr.curvilinear import CurvilinearGrid
from hybridvr.errors import FieldError, InvalidParameterError, MissingDependencyError, ReadError
from hybridvr.io import vtkfiles, vtkobjects, vtkshares
from hybridvr.io.pieces import load_pieces
from hybridvr.parallel import SimulatedComm
from hybridvr.points import PointCloud
from hybridvr.rectilinear import RectilinearGrid
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy
from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import (vtkCellArray, vtkImageData, vtkMultiBlockDataSet, vtkPolyData,
                                           vtkRectilinearGrid, vtkStructuredGrid, vtkUnstructuredGrid)
from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm, vtkStreamingDemandDrivenPipeline
from vtkmodules.vtkFiltersParallel import vtkExtractUnstructuredGridPiece
from vtkmodules.vtkIOParallelXML import (vtkXMLPImageDataWriter, vtkXMLPRectilinearGridWriter,
                                         vtkXMLPStructuredGridWriter, vtkXMLPUnstructuredGridWriter)
from vtkmodules.vtkIOXML import (vtkXMLImageDataWriter, vtkXMLMultiBlockDataWriter, vtkXMLPolyDataWriter,
                                 vtkXMLRectilinearGridWriter, vtkXMLStructuredGridWriter,
                                 vtkXMLUnstructuredGridWriter)

KW = dict(width=64, height=64, samples=64)
DIMS = (9, 5, 4)
ORIGIN, SPACING = (1.0, -2.0, 0.5), (0.5, 1.0, 2.0)
RNG_SEED = 11


# --------------------------------------------------------------------------------------
# Synthetic data, built with numpy and handed to VTK
# --------------------------------------------------------------------------------------
def _array(values, name):
    array = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
    array.SetName(name)
    return array


def _add_fields(data, point_fields, cell_fields):
    for name, values in point_fields.items():
        data.GetPointData().AddArray(_array(values, name))
    for name, values in cell_fields.items():
        data.GetCellData().AddArray(_array(values, name))
    return data


def _fields(n_points, n_cells, coordinates):
    """A scalar, a float32 scalar and a vector per point, a scalar per cell (x fastest)."""
    rng = np.random.default_rng(RNG_SEED)
    point = {"f": coordinates @ [1.0, 2.0, -0.5] + np.sin(coordinates[:, 0] * 3),
             "g": rng.random(n_points).astype(np.float32),
             "v": np.stack([coordinates[:, 0], -coordinates[:, 1], coordinates[:, 2] ** 2], axis=1)}
    cell = {"c": np.arange(n_cells, dtype=np.float64) * 0.25}
    return point, cell


def _ijk_points(dims, axes):
    """(N, 3) node coordinates, x fastest, of a tensor grid."""
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return np.stack([v.ravel(order="F") for v in (x, y, z)], axis=1)


def image_data():
    """(vtkImageData, the equal hybridvr RectilinearGrid)."""
    axes = [o + s * np.arange(n) for o, s, n in zip(ORIGIN, SPACING, DIMS)]
    cells = int(np.prod([d - 1 for d in DIMS]))
    point, cell = _fields(int(np.prod(DIMS)), cells, _ijk_points(DIMS, axes))
    image = vtkImageData()
    image.SetDimensions(*DIMS)
    image.SetOrigin(*ORIGIN)
    image.SetSpacing(*SPACING)
    _add_fields(image, point, cell)
    return image, RectilinearGrid.uniform(DIMS, ORIGIN, SPACING, point_data=point, cell_data=cell)


RECT_AXES = [np.array([0.0, 0.1, 0.5, 1.2, 2.0, 2.1]), np.array([-1.0, 0.0, 3.0, 3.5]), np.array([0.0, 0.25, 1.0])]


def rectilinear_data():
    dims = tuple(len(a) for a in RECT_AXES)
    point, cell = _fields(int(np.prod(dims)), int(np.prod([d - 1 for d in dims])), _ijk_points(dims, RECT_AXES))
    grid = vtkRectilinearGrid()
    grid.SetDimensions(*dims)
    grid.SetXCoordinates(_array(RECT_AXES[0], "x"))
    grid.SetYCoordinates(_array(RECT_AXES[1], "y"))
    grid.SetZCoordinates(_array(RECT_AXES[2], "z"))
    _add_fields(grid, point, cell)
    return grid, RectilinearGrid(*RECT_AXES, point_data=point, cell_data=cell)


def _to_c_order(values, dims):
    """A flat x-fastest field as CurvilinearGrid's (ni, nj, nk[, k]) array."""
    return values.reshape(tuple(dims[::-1]) + values.shape[1:]).swapaxes(0, 2)


def structured_data(dims=(6, 5, 4)):
    """A warped (body-fitted) grid: vtkStructuredGrid and the equal CurvilinearGrid."""
    flat = _ijk_points(dims, [np.arange(float(n)) for n in dims])
    warped = flat + 0.2 * np.stack([np.sin(flat[:, 1]), np.cos(flat[:, 2]), np.sin(flat[:, 0])], axis=1)
    point, cell = _fields(len(flat), int(np.prod([d - 1 for d in dims])), warped)
    grid = vtkStructuredGrid()
    grid.SetDimensions(*dims)
    points = vtkPoints()
    points.SetData(_array(warped, "Points"))
    grid.SetPoints(points)
    _add_fields(grid, point, cell)
    cells = tuple(d - 1 for d in dims)
    want = CurvilinearGrid(_to_c_order(warped, dims), point_data={k: _to_c_order(v, dims) for k, v in point.items()},
                           cell_data={k: _to_c_order(v, cells) for k, v in cell.items()})
    return grid, want


def _node(i, j, k):
    return i * 4 + j * 2 + k


def unstructured_data():
    """A 5 x 2 x 2 lattice of nodes: a hexahedron, two wedges, two pyramids and two tets
    (as tests/test_io.py builds them), a voxel, a quadratic tetra, a triangle (skipped)
    and one point no cell uses (dropped). Returns (vtkUnstructuredGrid, expected mesh)."""
    n = _node
    x, y, z = np.meshgrid(np.arange(5.0), np.arange(2.0), np.arange(2.0), indexing="ij")
    points = np.concatenate([np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1), [[9.0, 9.0, 9.0]]])
    cells = [
        (12, [n(0, 0, 0), n(1, 0, 0), n(1, 1, 0), n(0, 1, 0), n(0, 0, 1), n(1, 0, 1), n(1, 1, 1), n(0, 1, 1)]),
        (13, [n(1, 0, 0), n(1, 1, 0), n(1, 1, 1), n(2, 0, 0), n(2, 1, 0), n(2, 1, 1)]),
        (5, [n(0, 0, 0), n(1, 0, 0), n(1, 1, 0)]),
        (13, [n(1, 0, 0), n(1, 1, 1), n(1, 0, 1), n(2, 0, 0), n(2, 1, 1), n(2, 0, 1)]),
        (14, [n(2, 0, 0), n(2, 1, 0), n(2, 1, 1), n(2, 0, 1), n(3, 1, 1)]),
        (14, [n(2, 0, 0), n(2, 0, 1), n(3, 0, 1), n(3, 0, 0), n(3, 1, 1)]),
        (10, [n(2, 0, 0), n(3, 0, 0), n(3, 1, 0), n(3, 1, 1)]),
        (10, [n(2, 0, 0), n(3, 1, 0), n(2, 1, 0), n(3, 1, 1)]),
        (11, [n(3, 0, 0), n(4, 0, 0), n(3, 1, 0), n(4, 1, 0), n(3, 0, 1), n(4, 0, 1), n(3, 1, 1), n(4, 1, 1)]),
        (24, [n(3, 0, 0), n(4, 0, 0), n(4, 1, 0), n(4, 1, 1)] + [n(3, 0, 0)] * 6),
    ]
    point, _ = _fields(len(points), 0, points)
    cell = {"c": np.arange(len(cells), dtype=np.float64)}
    grid = vtkUnstructuredGrid()
    vtk_points = vtkPoints()
    vtk_points.SetData(_array(points, "Points"))
    grid.SetPoints(vtk_points)
    offsets = np.cumsum([0] + [len(c) for _, c in cells])
    cell_array = vtkCellArray()
    cell_array.SetData(numpy_to_vtkIdTypeArray(offsets.astype(np.int64), deep=True),
                       numpy_to_vtkIdTypeArray(np.concatenate([c for _, c in cells]).astype(np.int64), deep=True))
    grid.SetCells(_array(np.array([t for t, _ in cells], dtype=np.uint8), "types"), cell_array)
    _add_fields(grid, point, cell)
    kept = [i for i, (t, _) in enumerate(cells) if t != 5]
    linear = {11: (12, [0, 1, 3, 2, 4, 5, 7, 6]), 24: (10, [0, 1, 2, 3])}
    blocks = [(linear.get(t, (t, None))[0], np.array(c)[linear[t][1]] if t in linear else np.array(c))
              for t, c in (cells[i] for i in kept)]
    want = hybridvr.UnstructuredMesh.from_vtk(
        points[:-1], np.concatenate([c for _, c in blocks]), np.cumsum([0] + [len(c) for _, c in blocks]),
        [t for t, _ in blocks], point_data={k: v[:-1] for k, v in point.items()},
        cell_data={"c": cell["c"][kept]})
    return grid, want


def poly_data(n=50):
    rng = np.random.default_rng(RNG_SEED)
    positions = rng.random((n, 3))
    poly = vtkPolyData()
    points = vtkPoints()
    points.SetData(_array(positions, "Points"))
    poly.SetPoints(points)
    poly.GetPointData().AddArray(_array(positions[:, 0] * 2, "mass"))
    return poly, PointCloud(positions, {"mass": positions[:, 0] * 2})


WRITERS = {"vtkImageData": vtkXMLImageDataWriter, "vtkRectilinearGrid": vtkXMLRectilinearGridWriter,
           "vtkStructuredGrid": vtkXMLStructuredGridWriter, "vtkUnstructuredGrid": vtkXMLUnstructuredGridWriter,
           "vtkPolyData": vtkXMLPolyDataWriter, "vtkMultiBlockDataSet": vtkXMLMultiBlockDataWriter}
PARALLEL_WRITERS = {"vtkImageData": vtkXMLPImageDataWriter, "vtkRectilinearGrid": vtkXMLPRectilinearGridWriter,
                    "vtkStructuredGrid": vtkXMLPStructuredGridWriter,
                    "vtkUnstructuredGrid": vtkXMLPUnstructuredGridWriter}


def write(data, path, binary=True):
    writer = WRITERS[data.GetClassName()]()
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    if not binary:
        writer.SetDataModeToAscii()
    assert writer.Write() == 1
    return path


class PieceSource(VTKPythonAlgorithmBase):
    """Serves sub-extents of a structured data set, as a parallel simulation would: the
    parallel writers ask their input for each piece (with ghost layers)."""

    def __init__(self, data):
        super().__init__(nInputPorts=0, nOutputPorts=1, outputType=data.GetClassName())
        self.data = data

    def RequestInformation(self, request, in_info, out_info):
        info = out_info.GetInformationObject(0)
        info.Set(vtkStreamingDemandDrivenPipeline.WHOLE_EXTENT(), self.data.GetExtent(), 6)
        info.Set(vtkAlgorithm.CAN_PRODUCE_SUB_EXTENT(), 1)
        return 1

    def RequestData(self, request, in_info, out_info):
        out = self.GetOutputData(out_info, 0)
        out.ShallowCopy(self.data)
        out.Crop(out_info.GetInformationObject(0).Get(vtkStreamingDemandDrivenPipeline.UPDATE_EXTENT()))
        return 1


def write_pieces(data, path, pieces, ghost_level=0):
    """`data` as a .pvt* file of `pieces` piece files, written by VTK's parallel writer."""
    if data.IsA("vtkUnstructuredGrid"):
        source = vtkExtractUnstructuredGridPiece()
        source.SetInputData(data)
        source.SetCreateGhostCells(ghost_level > 0)
    else:
        source = PieceSource(data)
    writer = PARALLEL_WRITERS[data.GetClassName()]()
    writer.SetFileName(str(path))
    writer.SetInputConnection(source.GetOutputPort())
    writer.SetNumberOfPieces(pieces)
    writer.SetStartPiece(0)
    writer.SetEndPiece(pieces - 1)
    writer.SetGhostLevel(ghost_level)
    assert writer.Write() == 1
    return path


def hexahedra(data):
    """An unstructured grid of the cells of a structured vtk data set (VTK's own append)."""
    from vtkmodules.vtkFiltersCore import vtkAppendFilter

    append = vtkAppendFilter()
    append.SetInputData(data)
    append.Update()
    return append.GetOutput()


def image(data):
    return hybridvr.render(data, **KW).rgba


def assert_same_grid(got, want):
    assert type(got) is type(want)
    if isinstance(want, RectilinearGrid):
        for a, b in zip(got.axes, want.axes):
            np.testing.assert_array_equal(a, b)
    else:
        np.testing.assert_array_equal(got.points, want.points)
    for kind in ("point_data", "cell_data"):
        assert list(getattr(got, kind)) == list(getattr(want, kind))
        for name in getattr(want, kind):
            np.testing.assert_array_equal(getattr(got, kind)[name], getattr(want, kind)[name])


def assert_same_mesh(got, want):
    assert isinstance(got, hybridvr.UnstructuredMesh)
    for name in ("points", "connectivity", "offsets", "cell_types"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    for kind in ("point_data", "cell_data"):
        assert sorted(getattr(got, kind)) == sorted(getattr(want, kind))
        for name in getattr(want, kind):
            np.testing.assert_array_equal(getattr(got, kind)[name], getattr(want, kind)[name])


# --------------------------------------------------------------------------------------
# Single data sets
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("make, ext", [(image_data, ".vti"), (rectilinear_data, ".vtr"), (structured_data, ".vts")])
@pytest.mark.parametrize("binary", [True, False])
def test_structured_round_trip(tmp_path, make, ext, binary):
    data, want = make()
    got = hio.load(write(data, tmp_path / f"d{ext}", binary))
    assert_same_grid(got, want)
    assert got.read_notes == []
    assert got.point_data["v"].shape[-1] == 3  # vectors stay vectors
    assert np.array_equal(image(got), image(want))
    assert image(got)[..., 3].max() > 0


def test_image_extent_and_decreasing_axis(tmp_path):
    data, _ = image_data()
    data.SetExtent(2, 10, -1, 3, 0, 3)  # same dims: the first node has index (2, -1, 0)
    data.SetSpacing(0.5, -1.0, 2.0)
    got = hio.load(write(data, tmp_path / "e.vti"))
    np.testing.assert_array_equal(got.axes[0], ORIGIN[0] + 0.5 * np.arange(2, 11))
    np.testing.assert_array_equal(got.axes[1], (ORIGIN[1] - np.arange(-1, 4))[::-1])
    assert got.read_notes == ["image extent 2..10, -1..3, 0..3: its first node is origin + (2, -1, 0) x spacing",
                              "y coordinates decrease in the data: axis reversed, fields with it"]
    f = vtk_to_numpy(data.GetPointData().GetArray("f")).reshape(4, 5, 9)  # [k, j, i]
    np.testing.assert_array_equal(got.point_data["f"][3, :, 2], f[2, ::-1, 3])


def test_rotated_image_is_curvilinear(tmp_path):
    data, _ = image_data()
    angle = 0.3
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    data.SetDirectionMatrix(*rotation.ravel())
    got = hio.load(write(data, tmp_path / "r.vti"))
    assert isinstance(got, CurvilinearGrid)
    assert "read as a CurvilinearGrid" in got.read_notes[0]
    index = np.stack(np.meshgrid(*[np.arange(n) for n in DIMS], indexing="ij"), axis=-1)
    np.testing.assert_allclose(got.points, ORIGIN + (index * SPACING) @ rotation.T, rtol=0, atol=1e-12)
    for i in range(0, int(np.prod(DIMS)), 37):  # against VTK's own node positions
        ijk = np.unravel_index(i, DIMS, order="F")
        np.testing.assert_allclose(got.points[ijk], data.GetPoint(i), atol=1e-12)


def test_point_cloud_vtp(tmp_path):
    poly, want = poly_data()
    got = hio.load(write(poly, tmp_path / "p.vtp"))
    assert isinstance(got, PointCloud)
    np.testing.assert_array_equal(got.positions, want.positions)
    np.testing.assert_array_equal(got.point_data["mass"], want.point_data["mass"])


def test_unstructured_object_conversion():
    grid, want = unstructured_data()
    mesh = hio.from_vtk(grid)
    assert_same_mesh(mesh, want)
    assert mesh.read_notes == [
        "1 voxel cells converted to hexahedra (nodes reordered 0,1,3,2,4,5,7,6)",
        "1 vtkQuadraticTetra cells (VTK type 24) linearized on their 4 corner nodes",
        "skipped 1 vtkTriangle cells (lower-dimensional)",
        "dropped 1 points that no 3-D cell uses"]


def test_conversion_does_not_modify_the_object():
    grid, _ = unstructured_data()
    before = {grid.GetPointData().GetArrayName(i): vtk_to_numpy(grid.GetPointData().GetArray(i)).copy()
              for i in range(grid.GetPointData().GetNumberOfArrays())}
    points = vtk_to_numpy(grid.GetPoints().GetData()).copy()
    hio.from_vtk(grid, field="f")
    assert grid.GetNumberOfPoints() == len(points) and grid.GetNumberOfCells() == 10
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), points)
    for name, values in before.items():
        np.testing.assert_array_equal(vtk_to_numpy(grid.GetPointData().GetArray(name)), values)


def test_large_image_fields_are_views_of_the_vtk_arrays(tmp_path):
    data, _ = image_data()
    grid = hio.from_vtk(data)
    f = vtk_to_numpy(data.GetPointData().GetArray("f"))
    assert np.shares_memory(grid.point_data["f"], f)  # nothing copied


def test_ghost_cells_in_the_middle_become_hexahedra(tmp_path):
    data, want = image_data()
    ghost = np.zeros(data.GetNumberOfCells(), dtype=np.uint8)
    ghost[[5, 40]] = 1  # inner cells: not a boundary layer
    data.GetCellData().AddArray(_array(ghost, "vtkGhostType"))
    got = hio.load(write(data, tmp_path / "g.vti"))
    assert isinstance(got, hybridvr.UnstructuredMesh)
    assert got.num_cells == want.num_cells - 2
    assert "dropped 2 ghost cells (vtkGhostType != 0), which are not boundary layers: converted to hexahedra " \
           "to drop them" in got.read_notes
    expected = want.to_unstructured()
    np.testing.assert_array_equal(got.cell_data["c"], np.delete(expected.cell_data["c"], [5, 40]))
    assert "vtkGhostType" not in got.cell_data


def test_ghost_boundary_layer_is_cropped(tmp_path):
    data, want = image_data()
    ghost = np.zeros((3, 4, 8), dtype=np.uint8)  # cells [k, j, i]
    ghost[:, :, 0] = ghost[:, 3, :] = 1
    data.GetCellData().AddArray(_array(ghost.ravel(), "vtkGhostType"))
    got = hio.load(write(data, tmp_path / "g.vti"))
    assert isinstance(got, RectilinearGrid) and got.dims == (8, 4, 4)
    np.testing.assert_array_equal(got.point_data["f"], want.point_data["f"][1:, :4])
    assert any("cropped to the 7 x 3 x 3 block" in n for n in got.read_notes)


def test_field_selection(tmp_path):
    data, _ = image_data()
    path = write(data, tmp_path / "s.vti")
    got = hio.load(path, field=["v:x", "c"])
    assert list(got.point_data) == ["v"] and list(got.cell_data) == ["c"]
    with pytest.raises(FieldError, match=r"s\.vti: field 'T' not found; the file has 'f', 'g', 'v', 'c'"):
        hio.load(path, field="T")


# --------------------------------------------------------------------------------------
# Multi-piece files
# --------------------------------------------------------------------------------------
MULTI = {"pvti": image_data, "pvtr": rectilinear_data, "pvts": structured_data}


@pytest.mark.parametrize("ghost_level", [0, 1])
@pytest.mark.parametrize("fmt", ["pvti", "pvtr", "pvts"])
def test_structured_pieces_read_whole(tmp_path, fmt, ghost_level):
    data, want = MULTI[fmt]()
    path = write_pieces(data, tmp_path / f"p.{fmt}", 4, ghost_level)
    assert len(list(tmp_path.glob("p_*"))) == 4
    got = hio.load(path)
    assert_same_grid(got, want)
    assert np.array_equal(image(got), image(want))
    if ghost_level:
        assert any("ghost cells (vtkGhostType != 0) in boundary layers" in n for n in got.read_notes)


@pytest.mark.parametrize("ghost_level", [0, 1])
def test_unstructured_pieces_read_whole(tmp_path, ghost_level):
    data, want = image_data()
    path = write_pieces(hexahedra(data), tmp_path / "u.pvtu", 3, ghost_level)
    got = hio.load(path)
    assert isinstance(got, hybridvr.UnstructuredMesh) and got.num_cells == want.num_cells
    np.testing.assert_array_equal(np.sort(got.cell_data["c"]), np.sort(want.cell_data["c"].ravel()))
    assert np.array_equal(image(got), image(want.to_unstructured()))


def test_multiblock_of_mixed_blocks(tmp_path):
    grid, want_grid = rectilinear_data()
    mesh, want_mesh = unstructured_data()
    flat = vtkImageData()
    flat.SetDimensions(4, 4, 1)  # 2-D: skipped
    blocks = vtkMultiBlockDataSet()
    blocks.SetBlock(0, grid)
    blocks.SetBlock(1, None)
    inner = vtkMultiBlockDataSet()
    inner.SetBlock(0, mesh)
    inner.SetBlock(1, poly_data()[0])
    inner.SetBlock(2, flat)
    blocks.SetBlock(2, inner)
    path = write(blocks, tmp_path / "m.vtm")
    got = hio.load(path)
    hexes = want_grid.to_unstructured()
    n = hexes.num_points
    expected = hybridvr.UnstructuredMesh.from_vtk(
        np.concatenate([hexes.points, want_mesh.points]),
        np.concatenate([hexes.connectivity, want_mesh.connectivity + n]),
        np.concatenate([hexes.offsets, want_mesh.offsets[1:] + hexes.offsets[-1]]),
        np.concatenate([hexes.cell_types, want_mesh.cell_types]),
        point_data={k: np.concatenate([hexes.point_data[k], want_mesh.point_data[k]]) for k in "fgv"},
        cell_data={"c": np.concatenate([hexes.cell_data["c"], want_mesh.cell_data["c"]])})
    assert_same_mesh(got, expected)
    notes = "\n".join(got.read_notes)
    assert "block 1: empty, skipped" in notes
    assert "block 0 (m/m_0.vtr): RectilinearGrid of 30 cells converted to hexahedra, to be merged" in notes
    assert "a point cloud beside volume blocks, skipped" in notes
    assert "not a volume (an axis of one node), skipped" in notes
    assert np.array_equal(image(got), image(expected))
    assert np.array_equal(image(blocks), image(got))  # the object in memory: the same rules


def _pvd(path, entries):
    rows = "".join(f'    <DataSet timestep="{t}" group="" part="{p}" file="{f}"/>\n' for t, p, f in entries)
    path.write_text(f'<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n{rows}'
                    "  </Collection>\n</VTKFile>\n")
    return path


def test_pvd_time_series(tmp_path):
    (tmp_path / "series").mkdir()
    wants = []
    for step in range(3):
        data, want = image_data()
        values = vtk_to_numpy(data.GetPointData().GetArray("f"))
        values += step  # each timestep its own values
        write(data, tmp_path / "series" / f"t{step}.vti")
        wants.append(want.point_data["f"] + step)
    path = _pvd(tmp_path / "run.pvd", [(t * 0.5, 0, f"series/t{i}.vti") for i, t in enumerate(range(3))][::-1])
    for frame, index in ((None, 0), (1, 1), (-1, 2)):
        got = hio.load(path, frame=frame)
        np.testing.assert_array_equal(got.point_data["f"], wants[index])
        assert got.read_notes[0] == f"timestep {index} of 3 (time {index * 0.5:g}): 1 part"
    with pytest.raises(ReadError, match=r"run\.pvd: frame 3 out of range; the file has 3 frames \(0\.\.2\)"):
        hio.load(path, frame=3)


def test_pvd_parts_are_merged(tmp_path):
    grid, want_grid = rectilinear_data()
    write(grid, tmp_path / "a.vtr")
    points = np.array([[5.0, 0, 0], [6, 0, 0], [5, 1, 0], [5, 0, 1]])
    meshio.write(tmp_path / "b.vtu", meshio.Mesh(points, [("tetra", [[0, 1, 2, 3]])],
                                                 point_data={"f": [1.0, 2.0, 3.0, 4.0]}))
    got = hio.load(_pvd(tmp_path / "two.pvd", [(0, 0, "a.vtr"), (0, 1, "b.vtu")]))
    assert isinstance(got, hybridvr.UnstructuredMesh)
    assert got.num_cells == want_grid.num_cells + 1 and list(got.point_data) == ["f"]
    assert "timestep 0 of 1 (time 0): 2 parts" in got.read_notes
    assert any("not kept: not in every block" in n for n in got.read_notes)  # g, v, c are only in a.vtr


# --------------------------------------------------------------------------------------
# Per-rank reads
# --------------------------------------------------------------------------------------
@pytest.fixture
def opened(monkeypatch):
    """The piece files read_piece opens, in order."""
    files = []
    original = vtkfiles.read_piece

    def watch(index, i, specs, notes):
        files.append(index.files[i].name)
        return original(index, i, specs, notes)

    monkeypatch.setattr(vtkfiles, "read_piece", watch)
    return files


def _multi_file(tmp_path, kind):
    """(path, number of pieces) of a multi-piece file of each kind."""
    if kind == "pvtu":
        return write_pieces(hexahedra(image_data()[0]), tmp_path / "u.pvtu", 5, ghost_level=1), 5
    if kind in MULTI:
        return write_pieces(MULTI[kind]()[0], tmp_path / f"p.{kind}", 4, ghost_level=1), 4
    if kind == "vtm":
        blocks = vtkMultiBlockDataSet()
        for b, data in enumerate([structured_data()[0], unstructured_data()[0], hexahedra(image_data()[0])]):
            blocks.SetBlock(b, data)
        return write(blocks, tmp_path / "m.vtm"), 3
    if kind == "pvd":  # a timestep of one multi-piece part: its pieces
        write_pieces(hexahedra(image_data()[0]), tmp_path / "u.pvtu", 4)
        return _pvd(tmp_path / "s.pvd", [(0, 0, "u.pvtu")]), 4
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["pvtu", "pvti", "pvtr", "pvts", "vtm", "pvd"])
def test_each_rank_reads_only_its_pieces(tmp_path, kind, opened):
    path, count = _multi_file(tmp_path, kind)
    whole = hio.load(path)
    opened.clear()
    pieces = load_pieces(path, SimulatedComm(3))
    assert len(pieces) == 3
    assert sum(p.num_cells for p in pieces) == whole.num_cells
    assert all(type(p) is type(whole) for p in pieces)
    runs = []
    for rank, piece in enumerate(pieces):
        note = next(n for n in piece.read_notes if n.startswith(f"rank {rank} of 3: read pieces"))
        runs.append(note.split("(")[1].rstrip(")").split(", "))
    assert sorted(f for run in runs for f in run) == sorted(opened)
    assert opened == [f for run in runs for f in run]  # each file opened once, by its own rank, in order
    assert len(opened) == count
    assert np.array_equal(hybridvr.render(pieces, comm=SimulatedComm(3), **KW).rgba, image(whole))
    if kind == "pvtu":  # the shares, in rank order, are the whole mesh's cells in order
        np.testing.assert_array_equal(np.concatenate([p.cell_data["c"] for p in pieces]), whole.cell_data["c"])
        assert all(list(p.point_data) == ["v"] and not p.cell_data
                   for p in load_pieces(path, SimulatedComm(3), field="v:x"))


def test_pieces_balanced_by_cell_counts(tmp_path):
    # x slabs of 1, 1, 1 and 5 cells, written as pieces by hand: by cells, 2 ranks get
    # pieces 0..2 (3 slabs) and 3 (5 slabs); by count they would get 2 and 6 slabs.
    data, want = image_data()
    cuts = [0, 1, 2, 3, 8]
    rows = []
    for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
        piece = vtkImageData()
        piece.DeepCopy(data)
        piece.Crop([a, b, 0, 4, 0, 3])
        write(piece, tmp_path / f"s_{i}.vti")
        rows.append(f'<Piece Extent="{a} {b} 0 4 0 3" Source="s_{i}.vti"/>')
    path = tmp_path / "s.pvti"
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="PImageData" version="0.1">\n'
                    f'<PImageData WholeExtent="0 8 0 4 0 3" GhostLevel="0" Origin="{" ".join(map(str, ORIGIN))}" '
                    f'Spacing="{" ".join(map(str, SPACING))}">\n' + "\n".join(rows) + "\n</PImageData>\n</VTKFile>\n")
    assert vtkfiles.read_index(path, "pvti").cells == [12, 12, 12, 60]
    assert_same_grid(hio.load(path), want)
    pieces = hio.load(path, comm=SimulatedComm(2))
    assert [p.num_cells for p in pieces] == [36, 60]
    assert [p.dims for p in pieces] == [(4, 5, 4), (6, 5, 4)]
    assert np.array_equal(hybridvr.render(pieces, comm=SimulatedComm(2), **KW).rgba, image(want))
    assert vtkshares.balanced_runs([10, 1, 1, 1, 1, 10], 3) == [(0, 1), (1, 5), (5, 6)]


def test_fewer_pieces_than_ranks_reads_on_rank_0(tmp_path):
    data, want = image_data()
    path = write_pieces(hexahedra(data), tmp_path / "u.pvtu", 2)
    pieces = load_pieces(path, SimulatedComm(3))
    assert len(pieces) == 3 and all("received from rank 0" in p.read_notes[-1] for p in pieces)
    assert np.array_equal(hybridvr.render(pieces, comm=SimulatedComm(3), **KW).rgba, image(hio.load(path)))


def test_a_bad_piece_is_an_error_on_every_rank(tmp_path):
    path, _ = _multi_file(tmp_path, "pvtu")
    (tmp_path / "u_3.vtu").unlink()
    with pytest.raises(ReadError, match=r"u\.pvtu: piece 3 \(u_3\.vtu\): .*u_3\.vtu: no such file"):
        load_pieces(path, SimulatedComm(3))


def test_per_rank_reads_under_mpiexec(mpiexec, tmp_path):
    path, _ = _multi_file(tmp_path, "pvtu")
    out = tmp_path / "image.npy"
    script = Path(__file__).parent / "scripts" / "render_file.py"
    process = subprocess.Popen([mpiexec, "-n", "3", sys.executable, str(script), str(path), str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        _, err = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        _, err = process.communicate()
        pytest.fail(f"mpiexec -n 3 hung for 120 s:\n{err}")
    assert process.returncode == 0, err
    whole = hio.load(path)
    serial = hybridvr.render(whole, width=40, height=32, samples=40).rgba  # render_file.py's size
    assert np.load(out).tobytes() == serial.tobytes()
    ranks = json.loads(Path(str(out) + ".json").read_text())
    assert sum(r["cells"] for r in ranks) == whole.num_cells
    read = [next(n for n in r["notes"] if n.startswith(f"rank {i} of 3: read pieces")) for i, r in enumerate(ranks)]
    assert read == ["rank 0 of 3: read pieces 0..1 of 5 (u_0.vtu, u_1.vtu)",
                    "rank 1 of 3: read pieces 2..2 of 5 (u_2.vtu)",
                    "rank 2 of 3: read pieces 3..4 of 5 (u_3.vtu, u_4.vtu)"]


# --------------------------------------------------------------------------------------
# VTK, PyVista and meshio objects straight into render
# --------------------------------------------------------------------------------------
OBJECTS = {"vti": image_data, "vtr": rectilinear_data, "vts": structured_data, "vtp": poly_data}


@pytest.mark.parametrize("ext", list(OBJECTS))
def test_vtk_objects_render_as_their_files(tmp_path, ext):
    data, _ = OBJECTS[ext]()
    from_file = hio.load(write(data, tmp_path / f"d.{ext}"))
    assert np.array_equal(image(data), image(from_file))


def test_unstructured_and_multiblock_objects_render_as_their_files(tmp_path):
    grid, _ = unstructured_data()
    path = write_pieces(grid, tmp_path / "u.pvtu", 1)
    assert np.array_equal(image(grid), image(hio.load(path)))


def test_pyvista_objects(tmp_path):
    for make, ext in ((image_data, "vti"), (structured_data, "vts"), (unstructured_data, "pvtu")):
        data, _ = make()
        path = write_pieces(data, tmp_path / f"d.{ext}", 1) if ext == "pvtu" else write(data, tmp_path / f"d.{ext}")
        wrapped = pv.wrap(data)
        assert type(wrapped).__module__.startswith("pyvista")
        assert np.array_equal(image(wrapped), image(hio.load(path)))
    cube = pv.ImageData(dimensions=(4, 3, 5), spacing=(0.5, 1.0, 0.25), origin=(1.0, 0.0, 0.0))
    cube.point_data["rho"] = np.arange(cube.n_points, dtype=np.float64)
    want = RectilinearGrid.uniform((4, 3, 5), (1.0, 0.0, 0.0), (0.5, 1.0, 0.25),
                                   point_data={"rho": np.arange(60.0)})
    assert np.array_equal(image(cube), image(want))


def test_meshio_mesh_straight_into_render():
    points = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    mesh = meshio.Mesh(points, [("tetra", [[0, 1, 2, 3]])], point_data={"f": [0.0, 1.0, 2.0, 3.0]})
    assert np.array_equal(image(mesh), image(hio.from_meshio(mesh)))


def test_from_vtk_rejects_other_objects():
    with pytest.raises(InvalidParameterError, match=r"from_vtk: a dict, expected a VTK data object"):
        hio.from_vtk({})
    from vtkmodules.vtkCommonDataModel import vtkTable

    with pytest.raises(ReadError, match=r"vtkTable: a vtkTable, which hybridvr does not read"):
        hio.from_vtk(vtkTable())
    with pytest.raises(ReadError, match=r"vtkImageData: a 4 x 4 x 1 data set, not a volume"):
        flat = vtkImageData()
        flat.SetDimensions(4, 4, 1)
        hybridvr.render(flat)


# --------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("make, ext", [(image_data, ".vti"), (structured_data, ".vts")])
def test_truncated_files(tmp_path, make, ext, capfd):
    path = write(make()[0], tmp_path / f"t{ext}")
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 200):
        path.write_bytes(data[:cut])
        with pytest.raises(ReadError, match=rf"t\{ext}: "):
            hio.load(path)
    assert capfd.readouterr().err == ""  # VTK's own error output silenced


def test_truncated_pvtu_and_piece(tmp_path):
    path, _ = _multi_file(tmp_path, "pvtu")
    text = path.read_bytes()
    path.write_bytes(text[:len(text) // 2])
    with pytest.raises(ReadError, match=r"u\.pvtu: not well-formed XML"):
        hio.load(path)
    path.write_bytes(text)
    piece = tmp_path / "u_2.vtu"
    content = piece.read_bytes()
    piece.write_bytes(content[:-100])
    with pytest.raises(ReadError, match=r"u\.pvtu: piece 2 \(u_2\.vtu\): .*u_2\.vtu: cut short: the file does "
                                        r"not end with </VTKFile>"):
        hio.load(path)
    middle = content.index(b"<AppendedData") + 200  # damage the compressed data VTK inflates
    piece.write_bytes(content[:middle] + bytes(64) + content[middle + 64:])
    with pytest.raises(ReadError, match=r"u\.pvtu: piece 2 \(u_2\.vtu\): .*u_2\.vtu: cannot be read as a VTK XML "
                                        r"UnstructuredGrid file: damaged.*\(vtk: "):
        hio.load(path)


def test_declared_sizes_are_checked_before_vtk_allocates(tmp_path):
    # VTK allocates what a header declares and aborts the process (std::bad_alloc) when
    # it cannot: these must be ReadErrors, found before VTK reads.
    grid, _ = unstructured_data()
    good = write(grid, tmp_path / "g.vtu").read_bytes()
    count = re.search(rb'NumberOfPoints="(\d+)"', good).group(0)
    cases = {"points": good.replace(count, b'NumberOfPoints="99999999999"'),
             "shifted": good.replace(b'encoding="base64">\n   _', b'encoding="base64">\n   _AAAA')}  # headers misread
    ascii_text = write(grid, tmp_path / "a.vtu", binary=False).read_bytes()
    start = ascii_text.index(b'Name="offsets"')
    end = ascii_text.index(b"</DataArray>", start)
    cases["offsets"] = ascii_text[:end] + b" 99999999999\n" + ascii_text[end:]
    for name, content in cases.items():
        (tmp_path / f"{name}_0.vtu").write_bytes(content)
        index = tmp_path / f"{name}.pvtu"
        index.write_text(f'<?xml version="1.0"?>\n<VTKFile type="PUnstructuredGrid" version="0.1">\n'
                         f'<PUnstructuredGrid GhostLevel="0"><Piece Source="{name}_0.vtu"/></PUnstructuredGrid>\n'
                         "</VTKFile>\n")
        with pytest.raises(ReadError, match=rf"{name}\.pvtu: piece 0 \({name}_0\.vtu\): .*damaged"):
            hio.load(index)


def test_mutated_files_are_data_or_read_errors(tmp_path):
    """A small seeded mutation fuzz of the vtk formats (tests/test_fuzz.py's rule): each
    load gives data or a ReadError naming the file, and never ends the process."""
    rng = np.random.default_rng(RNG_SEED)
    bases = {".vti": write(image_data()[0], tmp_path / "b.vti").read_bytes(),
             ".vts": write(structured_data()[0], tmp_path / "b.vts", binary=False).read_bytes(),
             ".vtr": write(rectilinear_data()[0], tmp_path / "b.vtr").read_bytes(),
             ".vtp": write(poly_data()[0], tmp_path / "b.vtp", binary=False).read_bytes()}
    numbers = [b"0", b"-1", b"3", b"99999999999", b"4294967297", b"1e308", b"nan"]
    for trial in range(240):
        ext = list(bases)[trial % len(bases)]
        content = bytearray(bases[ext])
        kind = trial // len(bases) % 3
        if kind == 0:
            at = rng.integers(0, len(content), 6)
            content[at[0]:at[0] + 1] = b""
            for a in at[1:]:
                content[a] = rng.integers(0, 256)
        elif kind == 1:
            found = list(re.finditer(rb"\d+", bytes(content)))
            match = found[rng.integers(len(found))]
            content[match.start():match.end()] = numbers[rng.integers(len(numbers))]
        else:
            content = content[:rng.integers(len(content))]
        path = tmp_path / f"m{trial}{ext}"
        path.write_bytes(bytes(content))
        try:
            data = hio.load(path)
        except ReadError as exc:
            assert str(exc).startswith(str(path)), exc
        else:
            assert isinstance(data, (RectilinearGrid, CurvilinearGrid, PointCloud, hybridvr.UnstructuredMesh))


def test_missing_piece_file(tmp_path):
    path, _ = _multi_file(tmp_path, "pvti")
    (tmp_path / "p_1.vti").unlink()
    with pytest.raises(ReadError, match=r"p\.pvti: piece 1 \(p_1\.vti\): .*p_1\.vti: no such file"):
        hio.load(path)


@pytest.mark.parametrize("ext", [".vti", ".vtr", ".vts", ".vtp", ".pvti", ".pvtu", ".vtm", ".pvd"])
def test_garbage_and_empty_files(tmp_path, ext):
    rng = np.random.default_rng(RNG_SEED)
    for name, content in (("random", rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()), ("empty", b""),
                          ("xml", b'<?xml version="1.0"?>\n<VTKFile type="ImageData"><ImageData'),
                          ("text", b"hello\n" * 10)):
        path = tmp_path / f"{name}{ext}"
        path.write_bytes(content)
        with pytest.raises(ReadError) as info:
            hio.load(path)
        assert str(info.value).startswith(str(path)), info.value


def test_content_of_another_type(tmp_path):
    grid, _ = unstructured_data()
    path = write(grid, tmp_path / "mesh.vtu")
    shutil.copy(path, tmp_path / "fake.vti")
    with pytest.raises(ReadError, match=r"fake\.vti: not a VTK XML ImageData \(\.vti\) file: the content is a VTK XML "
                                        r"UnstructuredGrid file .*--format vtu \(format='vtu'\), or rename it to \.vtu$"):
        hio.load(tmp_path / "fake.vti")
    shutil.copy(path, tmp_path / "fake.pvtu")
    with pytest.raises(ReadError, match=r"fake\.pvtu: not a VTK XML PUnstructuredGrid \(\.pvtu\) file: the content is a VTK "
                                        r"XML UnstructuredGrid file"):
        hio.load(tmp_path / "fake.pvtu")


def test_missing_fields_in_pieces(tmp_path):
    path, _ = _multi_file(tmp_path, "pvtu")
    with pytest.raises(FieldError, match=r"u\.pvtu: piece 0 \(u_0\.vtu\): .*field 'T' not found"):
        hio.load(path, field="T")
    assert list(hio.load(path, field="g").point_data) == ["g"]


def test_pvd_with_a_missing_part(tmp_path):
    path = _pvd(tmp_path / "gone.pvd", [(0, 0, "nothere.vti")])
    with pytest.raises(ReadError, match=r"gone\.pvd: part 0 \(nothere\.vti\): .*nothere\.vti: no such file"):
        hio.load(path)


def test_missing_vtk_names_the_extra(tmp_path, monkeypatch):
    path = write(image_data()[0], tmp_path / "m.vti")
    monkeypatch.setitem(sys.modules, "vtkmodules", None)
    with pytest.raises(MissingDependencyError, match=r'vti files needs the vtk package.*pip install "hybridvr\[vtk\]"'):
        hio.load(path)


def test_import_does_not_import_vtk():
    code = "import hybridvr, hybridvr.io, sys; print(sorted(m for m in sys.modules if m.startswith('vtk')))"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "[]"


def test_formats_table_names_the_vtk_extra():
    for name in ("vti", "vtr", "vts", "vtp", "pvti", "pvtr", "pvts", "pvtu", "vtm", "pvd"):
        assert hio.FORMATS[name].extra == "vtk"
    assert hio.format_of("a.VTMB").name == "vtm" and hio.FORMATS["pvd"].options == ("frame",)


@pytest.mark.parametrize("module", [vtkobjects, vtkfiles, vtkshares])
def test_examples(module):
    failures, attempted = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert failures == 0 and attempted > 0
