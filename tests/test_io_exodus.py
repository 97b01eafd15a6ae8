"""Exodus II files (hybridvr.io.exodus): files written here with netCDF4 following the
Exodus II specification (an independent writer: it shares no code with the reader),
one written by VTK's vtkExodusIIWriter and one by meshio, load as written: several
element blocks of different types, named blocks, node and element variables (a truth
table leaving some out), several time steps; each rank reads only its piece; the CLI
renders them, under mpiexec -n 3 byte for byte as in one process."""

import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path

import meshio
import netCDF4
import numpy as np
import pytest

import hybridvr
from hybridvr.cli import main
from hybridvr.errors import FieldError, ReadError
from hybridvr.io.exodus import exodus_contents, format_contents, read_exodus, read_exodus_pieces
from hybridvr.io.pieces import load_pieces
from hybridvr.parallel import SimulatedComm

RENDER = dict(width=40, height=32, samples=40)
TIMES = (0.0, 0.25, 1.0)
LEN_NAME = 33  # 32 characters and the terminating NUL, as the Exodus library writes names


# --------------------------------------------------------------------------------------
# An Exodus II writer following the specification (netCDF4 directly)
# --------------------------------------------------------------------------------------
def _text(variable, rows):
    for i, row in enumerate(rows):
        variable[i, :len(row)] = np.frombuffer(row.encode(), dtype="S1")


def write_exodus(path, coords, blocks, *, node_vars=None, elem_vars=None, times=TIMES,
                 fmt="NETCDF3_64BIT_OFFSET", coord_layout="separate", node_layout="separate", num_dim=3,
                 truth_table=True):
    """Write an Exodus II file as the specification lays it out.

    coords: (N, 3) array. blocks: dicts of ``id``, ``name``, ``type`` (the elem_type
    attribute), ``connect`` (1-based (m, k) node numbers). node_vars: name -> (steps, N)
    values. elem_vars: name -> {block id: (steps, m) values}; a block not listed has
    the variable switched off in the truth table ``elem_var_tab``.
    """
    node_vars, elem_vars = node_vars or {}, elem_vars or {}
    with netCDF4.Dataset(path, "w", format=fmt) as f:
        f.api_version, f.version = np.float32(8.03), np.float32(8.03)
        f.floating_point_word_size, f.file_size, f.title = np.int32(8), np.int32(1), "written by the test"
        f.createDimension("len_string", LEN_NAME)
        f.createDimension("len_name", LEN_NAME)
        f.createDimension("len_line", 81)
        f.createDimension("four", 4)
        f.createDimension("time_step", None)
        f.createDimension("num_dim", num_dim)
        f.createDimension("num_nodes", len(coords))
        f.createDimension("num_elem", sum(len(b["connect"]) for b in blocks))
        f.createDimension("num_el_blk", len(blocks))
        f.createVariable("time_whole", "f8", ("time_step",))[:] = np.asarray(times, dtype=np.float64)
        f.createVariable("eb_status", "i4", ("num_el_blk",))[:] = np.ones(len(blocks), np.int32)
        ids = f.createVariable("eb_prop1", "i4", ("num_el_blk",))
        ids.setncattr("name", "ID")
        ids[:] = [b["id"] for b in blocks]
        _text(f.createVariable("eb_names", "S1", ("num_el_blk", "len_name")), [b.get("name", "") for b in blocks])
        if coord_layout == "separate":
            for a, axis in zip(range(num_dim), "xyz"):
                f.createVariable(f"coord{axis}", "f8", ("num_nodes",))[:] = coords[:, a]
        else:
            f.createVariable("coord", "f8", ("num_dim", "num_nodes"))[:] = coords[:, :num_dim].T
        _text(f.createVariable("coor_names", "S1", ("num_dim", "len_name")), list("xyz"[:num_dim]))
        for b, block in enumerate(blocks, start=1):
            connect = np.asarray(block["connect"], dtype=np.int32)
            f.createDimension(f"num_el_in_blk{b}", connect.shape[0])
            f.createDimension(f"num_nod_per_el{b}", connect.shape[1])
            variable = f.createVariable(f"connect{b}", "i4", (f"num_el_in_blk{b}", f"num_nod_per_el{b}"))
            variable.elem_type = block["type"]
            variable[:] = connect
        if node_vars:
            f.createDimension("num_nod_var", len(node_vars))
            _text(f.createVariable("name_nod_var", "S1", ("num_nod_var", "len_name")), list(node_vars))
            if node_layout == "separate":
                for k, values in enumerate(node_vars.values(), start=1):
                    f.createVariable(f"vals_nod_var{k}", "f8", ("time_step", "num_nodes"))[:] = values
            else:  # the older layout, one array for all node variables
                f.createVariable("vals_nod_var", "f8", ("time_step", "num_nod_var", "num_nodes"))[:] = \
                    np.stack(list(node_vars.values()), axis=1)
        if elem_vars:
            f.createDimension("num_elem_var", len(elem_vars))
            _text(f.createVariable("name_elem_var", "S1", ("num_elem_var", "len_name")), list(elem_vars))
            truth = np.array([[block["id"] in per_block for per_block in elem_vars.values()] for block in blocks])
            if truth_table:
                f.createVariable("elem_var_tab", "i4", ("num_el_blk", "num_elem_var"))[:] = truth.astype(np.int32)
            for k, per_block in enumerate(elem_vars.values(), start=1):
                for b, block in enumerate(blocks, start=1):
                    if block["id"] in per_block:
                        f.createVariable(f"vals_elem_var{k}eb{b}", "f8",
                                         ("time_step", f"num_el_in_blk{b}"))[:] = per_block[block["id"]]


# --------------------------------------------------------------------------------------
# A multi-block file: a row of 5 unit cubes along x
# --------------------------------------------------------------------------------------
NX = 6  # lattice nodes along x; 2 along y and z


def _n(i, j, k):  # 0-based lattice node
    return i + NX * (j + 2 * k)


def _oriented_tet(points, tet):
    """`tet` with a positive volume as Exodus (and VTK) number tets."""
    p = points[list(tet)]
    return list(tet) if np.dot(np.cross(p[1] - p[0], p[2] - p[0]), p[3] - p[0]) > 0 else [tet[0], tet[2], tet[1], tet[3]]


def cube_row():
    """Coordinates and blocks (1-based, Exodus node order) of five cubes: cubes 0-1 two
    HEX8, cube 2 six TETRA, cube 3 two WEDGE6, cube 4 six PYRAMID5 around its centre,
    and a SHELL4 block (a boundary face and a node nothing else uses)."""
    x, y, z = np.meshgrid(np.arange(NX, dtype=float), [0.0, 1.0], [0.0, 1.0], indexing="ij")
    lattice = np.stack([x.ravel(order="F"), y.ravel(order="F"), z.ravel(order="F")], axis=1)
    centre, far = len(lattice), len(lattice) + 1
    points = np.vstack([lattice, [[4.5, 0.5, 0.5], [9.0, 9.0, 9.0]]])
    assert all(np.array_equal(points[_n(i, j, k)], [i, j, k]) for i in range(NX) for j in (0, 1) for k in (0, 1))

    def hex_nodes(i):
        return [_n(i, 0, 0), _n(i + 1, 0, 0), _n(i + 1, 1, 0), _n(i, 1, 0),
                _n(i, 0, 1), _n(i + 1, 0, 1), _n(i + 1, 1, 1), _n(i, 1, 1)]

    hexes = [hex_nodes(0), hex_nodes(1)]
    h = hex_nodes(2)  # Kuhn's 6 tets of a cube: paths from corner 0 to corner 6
    tets = [_oriented_tet(points, [h[0], a, b, h[6]]) for a, b in
            ((h[1], h[2]), (h[2], h[3]), (h[3], h[7]), (h[7], h[4]), (h[4], h[5]), (h[5], h[1]))]
    # wedges: triangles counter-clockwise seen from +z (Exodus order), bottom then top
    wedges = [[_n(3, 0, 0), _n(4, 0, 0), _n(4, 1, 0), _n(3, 0, 1), _n(4, 0, 1), _n(4, 1, 1)],
              [_n(3, 0, 0), _n(4, 1, 0), _n(3, 1, 0), _n(3, 0, 1), _n(4, 1, 1), _n(3, 1, 1)]]
    h = hex_nodes(4)
    faces = [h[0:4], h[4:8], [h[0], h[1], h[5], h[4]], [h[1], h[2], h[6], h[5]], [h[2], h[3], h[7], h[6]],
             [h[3], h[0], h[4], h[7]]]
    pyramids = []
    for face in faces:  # base counter-clockwise seen from the apex
        p = points[face]
        inward = np.dot(np.cross(p[1] - p[0], p[2] - p[0]), points[centre] - p[0]) > 0
        pyramids.append((face if inward else face[::-1]) + [centre])
    shell = [[_n(0, 0, 0), _n(0, 1, 0), _n(0, 1, 1), far]]
    blocks = [{"id": 10, "name": "steel", "type": "HEX8", "connect": np.array(hexes) + 1},
              {"id": 20, "name": "fluid", "type": "TETRA", "connect": np.array(tets) + 1},
              {"id": 30, "name": "", "type": "WEDGE6", "connect": np.array(wedges) + 1},
              {"id": 31, "name": "skin", "type": "SHELL4", "connect": np.array(shell) + 1},
              {"id": 40, "name": "tip", "type": "pyramid", "connect": np.array(pyramids) + 1}]
    return points, blocks


def row_variables(points, blocks):
    """Node variables T (linear in x, y, z and time) and P; element variables rho (every
    block) and stress (blocks 10 and 20 only), at the three TIMES."""
    t = np.asarray(TIMES)[:, None]
    node_vars = {"T": points @ [1.0, 2.0, 3.0] + 10 * t, "P": points[:, 0] * (1 + t) - points[:, 2]}
    rho, stress, start = {}, {}, 0
    for block in blocks:
        m = len(block["connect"])
        rho[block["id"]] = start + np.arange(m) + 100 * t
        if block["id"] in (10, 20):
            stress[block["id"]] = -(start + np.arange(m)) * (1 + t)
        start += m
    return node_vars, {"rho": rho, "stress": stress}


@pytest.fixture(scope="module")
def row_file(tmp_path_factory):
    points, blocks = cube_row()
    node_vars, elem_vars = row_variables(points, blocks)
    path = tmp_path_factory.mktemp("exodus") / "row.exo"
    write_exodus(path, points, blocks, node_vars=node_vars, elem_vars=elem_vars)
    return path


def expected_row(frame):
    """What reading the cube row at time step `frame` must give, from the writer's own
    arrays: the 3-D blocks' cells (wedges in VTK order), fields, NaN where not stored."""
    points, blocks = cube_row()
    node_vars, elem_vars = row_variables(points, blocks)
    volume = [b for b in blocks if b["type"] != "SHELL4"]
    cells = [(b["type"], np.asarray(b["connect"]) - 1) for b in volume]
    cell_values = {name: np.concatenate([per_block[b["id"]][frame] if b["id"] in per_block else
                                         np.full(len(b["connect"]), np.nan) for b in volume])
                   for name, per_block in elem_vars.items()}
    return points, cells, {k: v[frame] for k, v in node_vars.items()}, cell_values


def assert_same_mesh(got, want, fields=True):
    """The same points, cells and (with `fields`) fields, array for array."""
    for name in ("points", "connectivity", "offsets", "cell_types"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    for store in ("point_data", "cell_data") if fields else ():
        assert list(getattr(got, store)) == list(getattr(want, store))
        for name, values in getattr(want, store).items():
            np.testing.assert_array_equal(getattr(got, store)[name], values)


def cell_node_coordinates(mesh):
    """(M, k, 3) per cell kind: the coordinates of each cell's nodes, in file order."""
    return [mesh.points[mesh.connectivity[a:b]] for a, b in zip(mesh.offsets[:-1], mesh.offsets[1:])]


def test_several_blocks_variables_and_time_steps_load_as_written(row_file):
    points, cells, node_values, cell_values = expected_row(2)
    mesh = hybridvr.load(row_file, frame=2)
    assert isinstance(mesh, hybridvr.UnstructuredMesh)
    # the far node only the shell uses is dropped, every other node kept in file order
    np.testing.assert_array_equal(mesh.points, points[:-1])
    wedge_to_vtk = [0, 2, 1, 3, 5, 4]
    want = [row[wedge_to_vtk] if kind == "WEDGE6" else row for kind, rows in cells for row in rows]
    np.testing.assert_array_equal(mesh.connectivity, np.concatenate(want))
    codes = {"HEX8": 12, "TETRA": 10, "WEDGE6": 13, "pyramid": 14}
    np.testing.assert_array_equal(mesh.cell_types, np.concatenate([np.full(len(r), codes[k]) for k, r in cells]))
    for name, values in node_values.items():
        np.testing.assert_array_equal(mesh.point_data[name], values[:-1])
    for name, values in cell_values.items():
        np.testing.assert_array_equal(mesh.cell_data[name], values)  # NaN where the block has no values
    assert np.isnan(mesh.cell_data["stress"][-8:]).all() and not np.isnan(mesh.cell_data["rho"]).any()
    assert mesh.read_notes == [
        "skipped element block 31 ('skin'): 1 SHELL4 elements (lower-dimensional)",
        "frame 2 of 3 (time 1)",
        "element variable 'stress' is NaN in blocks 30, 40 (not stored there: the truth table leaves it out)",
        "dropped 1 nodes that no 3-D element uses"]


def test_cells_come_out_in_vtk_orientation(row_file):
    # VTK: a tet's node 3 lies on the side of (0, 1, 2) its right-hand normal points to;
    # a wedge's (0, 1, 2) normal points away from (3, 4, 5); a pyramid's base normal
    # towards the apex; a hexahedron's (0, 1, 2, 3) normal towards (4, 5, 6, 7).
    mesh = hybridvr.load(row_file)
    for code, cell in zip(mesh.cell_types, cell_node_coordinates(mesh)):
        normal = np.cross(cell[1] - cell[0], cell[2] - cell[0])
        other = {10: cell[3:], 12: cell[4:], 13: cell[3:], 14: cell[4:]}[int(code)].mean(axis=0) - cell[0]
        assert np.dot(normal, other) * (-1 if code == 13 else 1) > 0, (code, cell)


@pytest.mark.parametrize("frame, index", [(None, 0), (0, 0), (1, 1), (-1, 2), (-3, 0)])
def test_frame_picks_the_time_step(row_file, frame, index):
    _, _, node_values, cell_values = expected_row(index)
    mesh = hybridvr.load(row_file, frame=frame)
    np.testing.assert_array_equal(mesh.point_data["T"], node_values["T"][:-1])
    np.testing.assert_array_equal(mesh.cell_data["rho"], cell_values["rho"])
    assert f"frame {index} of 3 (time {TIMES[index]:g})" in mesh.read_notes


@pytest.mark.parametrize("frame", [3, -4])
def test_frame_out_of_range_is_a_read_error_with_the_count(row_file, frame):
    with pytest.raises(ReadError, match=rf"row\.exo: frame {frame} out of range; the file has 3 frames \(0\.\.2\)"):
        hybridvr.load(row_file, frame=frame)


def test_field_selection(row_file):
    mesh = hybridvr.load(row_file, field=["T", "stress"])
    assert list(mesh.point_data) == ["T"] and list(mesh.cell_data) == ["stress"]
    with pytest.raises(FieldError, match=r"row\.exo: field 'rhoo' not found \(did you mean 'rho'\?\); the file has "
                                         r"'T', 'P', 'rho', 'stress'"):
        hybridvr.load(row_file, field="rhoo")


@pytest.mark.parametrize("fmt", ["NETCDF3_CLASSIC", "NETCDF3_64BIT_DATA", "NETCDF4", "NETCDF4_CLASSIC"])
@pytest.mark.parametrize("coord_layout, node_layout, truth_table",
                         [("separate", "separate", True), ("combined", "combined", False)])
def test_netcdf_flavours_and_array_layouts_read_the_same(tmp_path, row_file, fmt, coord_layout, node_layout,
                                                         truth_table):
    points, blocks = cube_row()
    node_vars, elem_vars = row_variables(points, blocks)
    path = tmp_path / "row.e"
    write_exodus(path, points, blocks, node_vars=node_vars, elem_vars=elem_vars, fmt=fmt,
                 coord_layout=coord_layout, node_layout=node_layout, truth_table=truth_table)
    assert_same_mesh(hybridvr.load(path, frame=1), hybridvr.load(row_file, frame=1))


def test_higher_order_blocks_keep_their_corners(tmp_path):
    points, blocks = cube_row()
    extra = np.arange(20.0)[:, None] * [0.01, 0.02, 0.03] + 20  # mid-edge nodes (placed anywhere)
    coords = np.vstack([points, extra])
    mid = np.arange(len(points), len(coords)) + 1
    hexes, tets = blocks[0]["connect"], blocks[1]["connect"]
    quadratic = [{"id": 1, "name": "hex20", "type": "HEX20", "connect": np.hstack([hexes, np.tile(mid[:12], (2, 1))])},
                 {"id": 2, "name": "", "type": "TETRA10", "connect": np.hstack([tets, np.tile(mid[:6], (6, 1))])}]
    path = tmp_path / "quadratic.exo"
    write_exodus(path, coords, quadratic, times=())
    mesh = hybridvr.load(path)
    corners = np.concatenate([hexes.ravel(), tets.ravel()]) - 1  # renumbered: only these nodes are kept
    np.testing.assert_array_equal(mesh.points[mesh.connectivity], coords[corners])
    assert "element block 1: 2 HEX20 elements linearized on their 8 corner nodes" in mesh.read_notes
    assert "element block 2: 6 TETRA10 elements linearized on their 4 corner nodes" in mesh.read_notes
    assert "dropped 30 nodes that no 3-D element uses" in mesh.read_notes  # 46 nodes, the 16 corners kept


@pytest.mark.parametrize("etype, per, message", [
    ("NFACED", 4, r"element block 7 \('cells'\): 1 NFACED \(polyhedral\) elements, a kind of 3-D cell"),
    ("SUPERDUPER", 4, r"element block 7 \('cells'\): element type 'SUPERDUPER' \(4 nodes per element\) is not one"),
    ("HEX", 7, r"element block 7 \('cells'\): element type 'HEX' with 7 nodes per element; hexahedron elements have "
               r"8, 9, 16, 20, 27 nodes"),
])
def test_unsupported_element_types_name_the_block_and_type(tmp_path, etype, per, message):
    path = tmp_path / "odd.exo"
    write_exodus(path, np.eye(8, 3), [{"id": 7, "name": "cells", "type": etype, "connect": [list(range(1, per + 1))]}],
                 times=())
    with pytest.raises(ReadError, match=r"odd\.exo: " + message):
        hybridvr.load(path)


def test_files_without_volume_cells_2d_files_and_bad_node_numbers_are_read_errors(tmp_path):
    shells = tmp_path / "shells.exo"
    write_exodus(shells, np.eye(4, 3), [{"id": 5, "type": "SHELL4", "connect": [[1, 2, 3, 4]]}], times=())
    with pytest.raises(ReadError, match=r"shells\.exo: no 3-D elements to render \(block 5: 1 SHELL4\)"):
        hybridvr.load(shells)
    flat = tmp_path / "flat.exo"
    write_exodus(flat, np.eye(4, 3), [{"id": 1, "type": "QUAD4", "connect": [[1, 2, 3, 4]]}], num_dim=2, times=())
    with pytest.raises(ReadError, match=r"flat\.exo: a 2-D Exodus II file \(num_dim = 2\); hybridvr renders volumes"):
        hybridvr.load(flat)
    bad = tmp_path / "bad.exo"
    write_exodus(bad, np.eye(4, 3), [{"id": 1, "type": "TETRA", "connect": [[1, 2, 3, 4], [1, 2, 3, 5]]}], times=())
    with pytest.raises(ReadError, match=r"bad\.exo: connect1 \(element block 1\) row 1: node number 5, but the file "
                                        r"has nodes 1\.\.4"):
        hybridvr.load(bad)


CLASSIC = ["NETCDF3_CLASSIC", "NETCDF3_64BIT_OFFSET", "NETCDF3_64BIT_DATA"]


@pytest.mark.parametrize("fmt", [*CLASSIC, "NETCDF4"])
@pytest.mark.parametrize("keep", [0.02, 0.3, 0.7, 0.97, -1])
def test_cut_short_files_are_read_errors_naming_the_file(tmp_path, fmt, keep):
    # netCDF-C reads zeros past the end of a cut classic file: the reader must check
    points, blocks = cube_row()
    node_vars, elem_vars = row_variables(points, blocks)
    whole = tmp_path / "whole.exo"
    write_exodus(whole, points, blocks, node_vars=node_vars, elem_vars=elem_vars, fmt=fmt)
    data = whole.read_bytes()
    cut = tmp_path / "cut.exo"
    cut.write_bytes(data[:int(len(data) * keep) if keep > 0 else keep])  # -1: the last byte missing
    message = r"cut\.exo: cut short: (its netCDF header places data up to byte [\d,]+, but the file has [\d,]+ bytes|" \
              r"the file ends inside its netCDF header)" if fmt in CLASSIC else r"cut\.exo: cannot be opened as a " \
                                                                             r"netCDF file: damaged or cut short"
    with pytest.raises(ReadError, match=message):
        hybridvr.load(cut, frame=-1)


@pytest.mark.parametrize("fmt", ["NETCDF3_64BIT_OFFSET", "NETCDF4"])
def test_damaged_headers_are_read_errors_never_crashes(tmp_path, fmt):
    points, blocks = cube_row()
    node_vars, elem_vars = row_variables(points, blocks)
    whole = tmp_path / "whole.exo"
    write_exodus(whole, points, blocks, node_vars=node_vars, elem_vars=elem_vars, fmt=fmt)
    data = whole.read_bytes()
    rng = np.random.default_rng(11)
    damaged, errors = tmp_path / "damaged.exo", 0
    for _ in range(150):  # 3 random bytes of the first 3,000 (the header and the first arrays)
        copy = bytearray(data)
        for position in rng.integers(4, min(len(copy), 3000), size=3):
            copy[position] = int(rng.integers(0, 256))
        damaged.write_bytes(bytes(copy))
        try:
            hybridvr.load(damaged, frame=-1)  # damaged values can read fine: nothing to tell them by
        except ReadError as exc:
            assert str(exc).startswith(str(damaged))
            errors += 1
    assert errors > 0


def test_other_content_is_a_read_error(tmp_path):
    path = tmp_path / "text.exo"
    path.write_text("title: not an exodus file\n")
    with pytest.raises(ReadError, match=r"text\.exo: not an Exodus II file: it does not start as a netCDF file does"):
        hybridvr.load(path)
    other = tmp_path / "other.exo"
    with netCDF4.Dataset(other, "w") as f:
        f.createDimension("x", 3)
    with pytest.raises(ReadError, match=r"other\.exo: a netCDF file but not an Exodus II file \(no num_dim"):
        hybridvr.load(other)


def test_a_file_without_time_steps_loads_its_mesh(tmp_path):
    points, blocks = cube_row()
    path = tmp_path / "mesh.exii"
    write_exodus(path, points, blocks, node_vars={"T": np.zeros((0, len(points)))}, times=())
    mesh = hybridvr.load(path)
    assert mesh.num_cells == 2 + 6 + 2 + 6 and not mesh.point_data
    assert "the file has no time steps, so its variables have no values: none read" in mesh.read_notes
    with pytest.raises(ReadError, match=r"mesh\.exii: frame 1 out of range; the file has 1 frame \(0\.\.0\)"):
        hybridvr.load(path, frame=1)


def test_contents_list_blocks_variables_and_time_steps(row_file):
    contents = exodus_contents(row_file)
    assert [(b["id"], b["name"], b["type"], b["count"], b["read_as"]) for b in contents["blocks"]] == [
        (10, "steel", "HEX8", 2, "hexahedron"), (20, "fluid", "TETRA", 6, "tetra"), (30, "", "WEDGE6", 2, "wedge"),
        (31, "skin", "SHELL4", 1, None), (40, "tip", "pyramid", 6, "pyramid")]
    assert contents["node_variables"] == ["T", "P"]
    assert contents["element_variables"] == {"rho": [10, 20, 30, 31, 40], "stress": [10, 20]}
    assert contents["times"] == list(TIMES) and contents["nodes"] == 26
    assert format_contents(contents) == [
        "element blocks: 5",
        "  block 10 'steel': HEX8, 2 elements (8 nodes each), read as hexahedron",
        "  block 20 'fluid': TETRA, 6 elements (4 nodes each), read as tetra",
        "  block 30: WEDGE6, 2 elements (6 nodes each), read as wedge",
        "  block 31 'skin': SHELL4, 1 elements (4 nodes each), skipped",
        "  block 40 'tip': pyramid, 6 elements (5 nodes each), read as pyramid",
        "node variables: T, P",
        "element variables: rho, stress (blocks 10, 20)",
        "time steps: 3 (times 0, 0.25, 1)"]


# --------------------------------------------------------------------------------------
# Per-rank reads
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("ranks", [1, 2, 3, 5])
def test_each_rank_reads_the_piece_split_gives(row_file, ranks):
    whole = hybridvr.load(row_file, frame=1)
    pieces = load_pieces(row_file, SimulatedComm(ranks), frame=1)
    assert len(pieces) == ranks
    for got, want in zip(pieces, whole.split(ranks)):
        assert_same_mesh(got, want)
    bounds = np.linspace(0, 16, ranks + 1).astype(int)
    assert [p.read_notes[-1].split(" (")[0] for p in pieces] == [f"cells {a}:{b} of 16" for a, b in
                                                                 zip(bounds[:-1], bounds[1:])]
    serial = hybridvr.render(whole, "T", **RENDER)
    parallel = hybridvr.render(pieces, "T", comm=SimulatedComm(ranks), **RENDER)
    assert serial.rgba[..., 3].max() > 0 and np.array_equal(serial.rgba, parallel.rgba)


def test_a_rank_reads_only_its_rows(row_file):
    (piece,) = read_exodus_pieces(row_file, 4, [3])  # cells 12:16, the last 4 pyramids
    assert piece.read_notes[-1] == "cells 12:16 of 16 (blocks 40), 9 of 26 nodes"  # the side faces and apex
    assert set(piece.cell_types.tolist()) == {14}
    assert read_exodus_pieces(row_file, 17, [0]) is None  # more ranks than cells: read whole (and fail in split)


# --------------------------------------------------------------------------------------
# Other writers: VTK's vtkExodusIIWriter, meshio
# --------------------------------------------------------------------------------------
def test_a_file_written_by_vtk_exodus_writer(tmp_path):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import VTK_HEXAHEDRON, VTK_TETRA, VTK_WEDGE, vtkUnstructuredGrid
    from vtkmodules.vtkIOExodus import vtkExodusIIWriter

    mesh = hybridvr.load(_row_without_pyramids(tmp_path))
    grid = vtkUnstructuredGrid()
    points = vtkPoints()
    points.SetData(numpy_to_vtk(mesh.points, deep=True))
    grid.SetPoints(points)
    for code, (a, b) in zip(mesh.cell_types, zip(mesh.offsets[:-1], mesh.offsets[1:])):
        grid.InsertNextCell(int(code), int(b - a), [int(v) for v in mesh.connectivity[a:b]])
    assert {VTK_TETRA, VTK_HEXAHEDRON, VTK_WEDGE} == set(mesh.cell_types.tolist())
    heat = numpy_to_vtk(mesh.points @ [1.0, -2.0, 0.5], deep=True)
    heat.SetName("heat")
    grid.GetPointData().AddArray(heat)
    ident = numpy_to_vtk(np.arange(mesh.num_cells, dtype=np.float64) * 3, deep=True)
    ident.SetName("ident")
    grid.GetCellData().AddArray(ident)
    path = tmp_path / "vtk.exo"
    writer = vtkExodusIIWriter()  # vtkPExodusIIWriter once vtkIOParallelExodus is loaded (import vtk does)
    writer.SetFileName(str(path))
    writer.SetInputData(grid)
    writer.WriteAllTimeStepsOff()
    with serial_vtk_controller():
        writer.Write()
    got = hybridvr.load(path)
    # vtkExodusIIWriter makes one block per cell type: compare cell by cell through the
    # coordinates of each cell's nodes (node numbers may be renumbered). It stores a
    # wedge's nodes in VTK's order, not Exodus's, so its wedges come back mirrored.
    written = {tuple(map(tuple, c[WEDGE_MIRROR] if code == VTK_WEDGE else c)): (int(code), i) for i, (code, c) in
               enumerate(zip(mesh.cell_types, cell_node_coordinates(mesh)))}
    read = cell_node_coordinates(got)
    assert got.num_cells == mesh.num_cells and len(written) == mesh.num_cells
    for code, cell, value in zip(got.cell_types, read, got.cell_data["ident"]):
        want_code, i = written[tuple(map(tuple, cell))]
        assert int(code) == want_code and value == 3 * i
    np.testing.assert_array_equal(got.point_data["heat"], got.points @ [1.0, -2.0, 0.5])
    contents = exodus_contents(path)
    assert sorted(b["read_as"] for b in contents["blocks"]) == ["hexahedron", "tetra", "wedge"]


@contextlib.contextmanager
def serial_vtk_controller():
    """A one-process global controller for VTK's parallel writers (vtkPExodusIIWriter
    dereferences the global controller, which is None without MPI: a segfault)."""
    from vtkmodules.vtkParallelCore import vtkDummyController, vtkMultiProcessController

    if vtkMultiProcessController.GetGlobalController() is not None:
        yield
        return
    controller = vtkDummyController()
    vtkMultiProcessController.SetGlobalController(controller)
    try:
        yield
    finally:
        vtkMultiProcessController.SetGlobalController(None)


def _row_without_pyramids(tmp_path):
    points, blocks = cube_row()
    path = tmp_path / "no_pyramids.exo"
    write_exodus(path, points, [b for b in blocks if b["type"] not in ("pyramid", "SHELL4")], times=())
    return path


WEDGE_MIRROR = [0, 2, 1, 3, 5, 4]  # Exodus wedge order <-> VTK's: its own inverse


def test_a_file_read_by_vtk_exodus_reader_agrees(row_file):
    # VTK's own reader (as ParaView reads Exodus) on the spec-written file: the same
    # cells (node coordinates) and values, block by block. vtkExodusIIReader takes a
    # wedge's Exodus node order as VTK's, so its wedges are mirrored (inverted) where
    # ours are in VTK's orientation; both render the same picture.
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOExodus import vtkExodusIIReader

    reader = vtkExodusIIReader()
    reader.SetFileName(str(row_file))
    reader.UpdateInformation()
    for kind in (vtkExodusIIReader.NODAL, vtkExodusIIReader.ELEM_BLOCK):
        for i in range(reader.GetNumberOfObjectArrays(kind)):
            reader.SetObjectArrayStatus(kind, i, 1)
    reader.SetTimeStep(2)
    reader.Update()
    blocks = reader.GetOutput().GetBlock(0)
    cells, rho, temperature = [], [], {}
    for b in range(blocks.GetNumberOfBlocks()):
        grid = blocks.GetBlock(b)
        if grid is None or grid.GetNumberOfCells() == 0 or grid.GetCell(0).GetCellDimension() < 3:
            continue
        points = vtk_to_numpy(grid.GetPoints().GetData())
        for c in range(grid.GetNumberOfCells()):
            ids = grid.GetCell(c).GetPointIds()
            cells.append(points[[ids.GetId(j) for j in range(ids.GetNumberOfIds())]])
        rho.append(vtk_to_numpy(grid.GetCellData().GetArray("rho")))
        temperature.update({tuple(p): t for p, t in zip(points, vtk_to_numpy(grid.GetPointData().GetArray("T")))})
    mesh = hybridvr.load(row_file, frame=2)
    ours = cell_node_coordinates(mesh)
    assert len(cells) == len(ours)
    for theirs, mine in zip(cells, ours):
        np.testing.assert_array_equal(theirs, mine[WEDGE_MIRROR] if len(mine) == 6 else mine)
    np.testing.assert_array_equal(np.concatenate(rho), mesh.cell_data["rho"])
    assert {tuple(p): t for p, t in zip(mesh.points, mesh.point_data["T"])} == temperature
    mirrored = hybridvr.UnstructuredMesh.from_vtk(mesh.points, np.concatenate(
        [mesh.connectivity[a:b][WEDGE_MIRROR] if code == 13 else mesh.connectivity[a:b]
         for code, a, b in zip(mesh.cell_types, mesh.offsets[:-1], mesh.offsets[1:])]), mesh.offsets, mesh.cell_types,
        point_data=mesh.point_data)
    image = hybridvr.render(mesh, "T", **RENDER).rgba
    assert image[..., 3].max() > 0 and np.array_equal(image, hybridvr.render(mirrored, "T", **RENDER).rgba)


def test_a_file_written_by_meshio(tmp_path, row_file):
    points, blocks = cube_row()
    to_meshio = {"HEX8": "hexahedron", "TETRA": "tetra", "WEDGE6": "wedge", "pyramid": "pyramid"}
    cells = [(to_meshio[b["type"]], np.asarray(b["connect"]) - 1) for b in blocks if b["type"] in to_meshio]
    path = tmp_path / "meshio.exo"
    meshio.write(path, meshio.Mesh(points, cells, point_data={"T": points[:, 0] * 2}), file_format="exodus")
    mesh = hybridvr.load(path)
    assert_same_mesh(mesh, hybridvr.load(row_file), fields=False)  # meshio's wedge order is Exodus's
    np.testing.assert_array_equal(mesh.point_data["T"], mesh.points[:, 0] * 2)


SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.mark.skipif(not SHARED.is_dir(), reason="no ../shared/data (a fresh clone does not have it)")
def test_exodus_files_of_the_shared_data_load_and_render():
    files = [p for p in SHARED.iterdir() if p.suffix.lower() in (".e", ".exo", ".ex2", ".exii")]
    for path in files:  # none there today: the folder has VTK and LAMMPS files only
        mesh = hybridvr.load(path)
        assert mesh.num_cells > 0
        assert hybridvr.render(mesh, width=16, height=16, samples=8).rgba[..., 3].max() > 0


# --------------------------------------------------------------------------------------
# The CLI, serial and under mpiexec -n 3
# --------------------------------------------------------------------------------------
def test_cli_renders_a_time_step_of_a_field(row_file, tmp_path):
    common = ["--size", "32x24", "--samples", "24"]
    first, last = tmp_path / "first.npy", tmp_path / "last.npy"
    assert main(["render", str(row_file), "--field", "T", "--frame", "0", *common, "-o", str(first)]) == 0
    assert main(["render", str(row_file), "--field", "T", "--frame", "-1", *common, "-o", str(last)]) == 0
    want = hybridvr.render(hybridvr.load(row_file, frame=-1), "T", width=32, height=24, samples=24).rgba
    assert np.load(last).tobytes() == want.tobytes() and want[..., 3].max() > 0
    assert np.load(first).tobytes() != np.load(last).tobytes()


def test_cli_info_lists_blocks_variables_and_time_steps(row_file, capsys):
    assert main(["info", str(row_file), "--frame", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = lines.index("in the file:")
    assert lines[start + 1:start + 10] == [  # the writer's blocks, variables and TIMES
        "  element blocks: 5",
        "    block 10 'steel': HEX8, 2 elements (8 nodes each), read as hexahedron",
        "    block 20 'fluid': TETRA, 6 elements (4 nodes each), read as tetra",
        "    block 30: WEDGE6, 2 elements (6 nodes each), read as wedge",
        "    block 31 'skin': SHELL4, 1 elements (4 nodes each), skipped",
        "    block 40 'tip': pyramid, 6 elements (5 nodes each), read as pyramid",
        "  node variables: T, P",
        "  element variables: rho, stress (blocks 10, 20)",
        "  time steps: 3 (times 0, 0.25, 1)"]
    assert "cells    16 (tetra: 6, hexahedron: 2, wedge: 2, pyramid: 6)" in lines
    table = lines[lines.index("fields:") + 2:lines.index("reader notes:")]
    fields = {line.split()[0]: line.split()[1] for line in table}
    assert fields == {"T": "point", "P": "point", "rho": "cell", "stress": "cell"}
    assert "  - frame 1 of 3 (time 0.25)" in lines


def test_cli_info_of_a_2d_or_cut_short_file_is_one_line(tmp_path, row_file, capsys):
    flat = tmp_path / "flat.exo"
    write_exodus(flat, np.eye(4, 3), [{"id": 1, "type": "QUAD4", "connect": [[1, 2, 3, 4]]}], num_dim=2, times=())
    cut = tmp_path / "cut.exo"
    cut.write_bytes(row_file.read_bytes()[:-100])
    for path, message in ((flat, "a 2-D Exodus II file (num_dim = 2)"), (cut, "cut short")):
        assert main(["info", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(path) in err and message in err and "Traceback" not in err


def test_cli_render_under_mpiexec_equals_the_serial_image(row_file, tmp_path, mpiexec):
    serial, parallel = tmp_path / "serial.npy", tmp_path / "parallel.npy"
    common = ["--field", "rho", "--frame", "2", "--size", "32x24", "--samples", "24"]
    assert main(["render", str(row_file), *common, "-o", str(serial)]) == 0
    result = subprocess.run([mpiexec, "-n", "3", sys.executable, "-m", "hybridvr.cli", "render", str(row_file),
                             *common, "-o", str(parallel), "--stats"], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr
    assert "3 ranks" in result.stderr and len(json.loads(result.stdout)["ranks"]) == 3  # the table; the JSON alone
    image = np.load(serial)
    assert image[..., 3].max() > 0 and np.load(parallel).tobytes() == image.tobytes()
