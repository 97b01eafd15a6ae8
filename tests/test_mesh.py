"""Tests of hybridvr.UnstructuredMesh: validation messages, the VTK layout, fields."""

import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_tets
from hybridvr.errors import FieldError, HybridVRError, InvalidMeshError

TET_POINTS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TET = [[0, 1, 2, 3]]


def cube_and_roof():
    """A unit cube (points 0-7, VTK hex order) with an apex (8) above its top face."""
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                       [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1], [0.5, 0.5, 2.0]], float)
    cells = {"tetra": np.array([[0, 1, 3, 4]]),
             "hexahedron": np.array([[0, 1, 2, 3, 4, 5, 6, 7]]),
             "pyramid": np.array([[4, 5, 6, 7, 8]])}
    return points, cells


def small_mesh(**fields):
    d = demo_tets(3)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, **fields), d


# --- points ----------------------------------------------------------------------------------


@pytest.mark.parametrize("points, shape", [
    (np.zeros((4, 2)), r"\(4, 2\)"),
    (np.zeros(12), r"\(12,\)"),
    (np.zeros((2, 2, 3)), r"\(2, 2, 3\)"),
])
def test_points_wrong_shape(points, shape):
    with pytest.raises(InvalidMeshError, match=rf"^points: shape {shape}, expected \(N, 3\)$") as info:
        hybridvr.UnstructuredMesh(points, {"tetra": TET})
    assert info.value.array == "points"


def test_points_empty():
    with pytest.raises(InvalidMeshError, match=r"^points: no points$"):
        hybridvr.UnstructuredMesh(np.zeros((0, 3)), {"tetra": TET})


@pytest.mark.parametrize("bad, shown", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_points_not_finite(bad, shown):
    points = TET_POINTS.copy()
    points[2, 1] = bad
    with pytest.raises(InvalidMeshError, match=rf"^points\[2, 1\] = {shown}, expected a finite coordinate$") as info:
        hybridvr.UnstructuredMesh(points, {"tetra": TET})
    assert info.value.array == "points"
    assert info.value.index == (2, 1)
    # The first bad entry is reported, in C order.
    points[3, 0] = np.nan
    points[1, 2] = np.inf
    with pytest.raises(InvalidMeshError, match=r"^points\[1, 2\] = inf"):
        hybridvr.UnstructuredMesh(points, {"tetra": TET})


def test_points_not_numeric():
    with pytest.raises(InvalidMeshError, match=r"^points: dtype <U\d+ is not numeric$"):
        hybridvr.UnstructuredMesh([["a", "b", "c"]] * 4, {"tetra": TET})
    with pytest.raises(InvalidMeshError, match=r"^points: dtype object is not numeric$"):
        hybridvr.UnstructuredMesh(np.array([[0, 0, None]] * 4, dtype=object), {"tetra": TET})
    with pytest.raises(InvalidMeshError, match=r"^points: dtype complex128 is complex"):
        hybridvr.UnstructuredMesh(TET_POINTS + 0j, {"tetra": TET})
    with pytest.raises(InvalidMeshError, match=r"^points: cannot be read as a numeric array"):
        hybridvr.UnstructuredMesh([[0, 0, 0], [1, 0]], {"tetra": TET})


def test_errors_are_value_errors():
    with pytest.raises(ValueError, match=r"points") as info:
        hybridvr.UnstructuredMesh(np.zeros((4, 2)), {"tetra": TET})
    assert isinstance(info.value, HybridVRError)


# --- cells -----------------------------------------------------------------------------------


@pytest.mark.parametrize("cells", [{}, [[0, 1, 2, 3]], None])
def test_cells_not_a_dict(cells):
    with pytest.raises(InvalidMeshError, match=r"^cells: expected a non-empty dict"):
        hybridvr.UnstructuredMesh(TET_POINTS, cells)


def test_cells_unknown_block():
    with pytest.raises(InvalidMeshError, match=r"^cells: unknown cell block 'triangle'; expected one of "
                                                r"tetra, hexahedron, wedge, pyramid$") as info:
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET, "triangle": [[0, 1, 2]]})
    assert info.value.value == "triangle"


@pytest.mark.parametrize("name, block, shape, k", [
    ("tetra", [[0, 1, 2]], r"\(1, 3\)", 4),
    ("tetra", [0, 1, 2, 3], r"\(4,\)", 4),
    ("hexahedron", [[0, 1, 2, 3]], r"\(1, 4\)", 8),
    ("wedge", [[0, 1, 2, 3, 0]], r"\(1, 5\)", 6),
    ("pyramid", [[0, 1, 2, 3]], r"\(1, 4\)", 5),
])
def test_cells_wrong_width(name, block, shape, k):
    with pytest.raises(InvalidMeshError, match=rf"^cells\['{name}'\]: shape {shape}, expected \(M, {k}\)$"):
        hybridvr.UnstructuredMesh(TET_POINTS, {name: block})


def test_cells_float_indices():
    with pytest.raises(InvalidMeshError, match=r"^cells\['tetra'\]: dtype float64, expected integer node indices$"):
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": [[0.0, 1.0, 2.0, 2.5]]})
    with pytest.raises(InvalidMeshError, match=r"^cells\['tetra'\]: dtype float64, expected integer node indices$"):
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": [[0.0, 1.0, 2.0, np.nan]]})
    # Floats holding whole numbers are accepted as indices.
    mesh = hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": np.array([[3.0, 1.0, 2.0, 0.0]])})
    assert mesh.connectivity.dtype == np.int64
    assert mesh.connectivity.tolist() == [3, 1, 2, 0]


@pytest.mark.parametrize("block, where, value", [
    ([[0, 1, 2, 9]], "0, 3", 9),
    ([[0, 1, 2, 3], [0, 1, -1, 3]], "1, 2", -1),
    ([[0, 1, 2, 3], [4, 1, 2, 3]], "1, 0", 4),
])
def test_cells_index_out_of_range(block, where, value):
    with pytest.raises(InvalidMeshError,
                       match=rf"^cells\['tetra'\]\[{where}\] = {value}, but there are only 4 points$") as info:
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": np.array(block, dtype=np.int32)})
    assert info.value.value == value
    assert info.value.index == tuple(int(i) for i in where.split(", "))


def test_blocks_in_order():
    points, cells = cube_and_roof()
    mesh = hybridvr.UnstructuredMesh(points, cells)
    assert mesh.num_cells == 3 and mesh.num_points == 9
    assert mesh.cell_types.tolist() == [10, 12, 14]
    assert mesh.offsets.tolist() == [0, 4, 12, 17]
    assert mesh.connectivity.tolist() == [0, 1, 3, 4, *range(8), 4, 5, 6, 7, 8]
    assert mesh.bounds == (0.0, 1.0, 0.0, 1.0, 0.0, 2.0)


# --- from_vtk --------------------------------------------------------------------------------


def two_tets_vtk():
    points = np.vstack([TET_POINTS, [[1.0, 1.0, 1.0]]])
    return points, np.array([0, 1, 2, 3, 1, 2, 3, 4]), np.array([0, 4, 8]), np.array([10, 10])


def test_from_vtk_matches_constructor():
    points, cells = cube_and_roof()
    conn = np.concatenate([c.ravel() for c in cells.values()])
    a = hybridvr.UnstructuredMesh(points, cells)
    for offsets in ([0, 4, 12, 17], [4, 12, 17]):
        b = hybridvr.UnstructuredMesh.from_vtk(points, conn, offsets, np.array([10, 12, 14], np.uint8))
        assert b.offsets.tolist() == a.offsets.tolist()
        assert b.connectivity.tolist() == a.connectivity.tolist()
        assert b.cell_types.tolist() == a.cell_types.tolist()


def test_from_vtk_unknown_type():
    points, conn, offsets, _ = two_tets_vtk()
    with pytest.raises(InvalidMeshError, match=r"^cell_types\[1\] = 7, expected a VTK code in 10 \(tetra\)") as info:
        hybridvr.UnstructuredMesh.from_vtk(points, conn, offsets, [10, 7])
    assert (info.value.array, info.value.index, info.value.value) == ("cell_types", 1, 7)
    with pytest.raises(InvalidMeshError, match=r"^cell_types: shape \(2,\) dtype float64, expected \(M,\) integers"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, offsets, [10.0, 10.0])
    with pytest.raises(InvalidMeshError, match=r"^cell_types: shape \(0,\)"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, offsets, np.zeros(0, np.int64))


def test_from_vtk_offsets_inconsistent():
    points, conn, _, types = two_tets_vtk()
    with pytest.raises(InvalidMeshError, match=r"^offsets: 3 entries from 0 to 7, expected 3 from 0 to "
                                                r"len\(connectivity\) = 8$"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, [0, 4, 7], types)
    with pytest.raises(InvalidMeshError, match=r"^offsets: 3 entries from 1 to 8"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, [1, 4, 8], types)
    with pytest.raises(InvalidMeshError, match=r"^offsets: 4 entries from 0 to 8, expected 3"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, [0, 4, 6, 8], types)
    with pytest.raises(InvalidMeshError, match=r"^offsets: cell 0 \(tetra\) has 3 nodes, expected 4$") as info:
        hybridvr.UnstructuredMesh.from_vtk(points, conn, [0, 3, 8], types)
    assert (info.value.index, info.value.value) == (0, 3)
    with pytest.raises(InvalidMeshError, match=r"^offsets: cell 1 \(hexahedron\) has 4 nodes, expected 8$"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, [0, 4, 8], [10, 12])
    with pytest.raises(InvalidMeshError, match=r"^offsets: shape \(3,\) dtype float64, expected"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, [0.0, 4.0, 8.0], types)


def test_from_vtk_connectivity_out_of_range():
    points, conn, offsets, types = two_tets_vtk()
    conn = conn.copy()
    conn[6] = 5
    with pytest.raises(InvalidMeshError, match=r"^connectivity\[6\] = 5, but there are only 5 points$"):
        hybridvr.UnstructuredMesh.from_vtk(points, conn, offsets, types)
    with pytest.raises(InvalidMeshError, match=r"^connectivity: shape \(2, 4\), expected \(K,\)$"):
        hybridvr.UnstructuredMesh.from_vtk(points, two_tets_vtk()[1].reshape(2, 4), offsets, types)


# --- fields ----------------------------------------------------------------------------------


def test_point_data_length_mismatch():
    with pytest.raises(InvalidMeshError, match=r"^point_data\['f'\]: shape \(3,\), expected \(4,\) or \(4, k\): "
                                                r"one value per point$") as info:
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET}, point_data={"f": [1.0, 2.0, 3.0]})
    assert info.value.array == "point_data['f']"
    with pytest.raises(InvalidMeshError, match=r"^point_data\['v'\]: shape \(4, 3, 1\)"):
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET}, point_data={"v": np.zeros((4, 3, 1))})
    with pytest.raises(InvalidMeshError, match=r"^point_data\['s'\]: dtype <U1 is not numeric$"):
        hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET}, point_data={"s": list("abcd")})


def test_cell_data_length_mismatch():
    points, cells = cube_and_roof()
    with pytest.raises(InvalidMeshError, match=r"^cell_data\['c'\]: shape \(2,\), expected \(3,\) or \(3, k\): "
                                                r"one value per cell$"):
        hybridvr.UnstructuredMesh(points, cells, cell_data={"c": np.array([1.0, 2.0])})
    # A meshio-style list whose blocks do not add up is a length error as well.
    with pytest.raises(InvalidMeshError, match=r"^cell_data\['c'\]: shape \(4,\), expected \(3,\)"):
        hybridvr.UnstructuredMesh(points, cells, cell_data={"c": [np.ones(1), np.ones(2), np.ones(1)]})
    with pytest.raises(InvalidMeshError, match=r"^cell_data\['c'\]: shape \(2,\), expected \(3,\)"):
        hybridvr.UnstructuredMesh.from_vtk(points, np.concatenate([c.ravel() for c in cells.values()]),
                                           [0, 4, 12, 17], [10, 12, 14], cell_data={"c": [1.0, 2.0]})


def test_cell_data_meshio_lists():
    points, cells = cube_and_roof()
    mesh = hybridvr.UnstructuredMesh(points, cells, cell_data={
        "c": [np.array([1.0]), np.array([2.0]), np.array([3.0])],
        "v": [np.array([[1.0, 0, 0]]), np.array([[0, 2.0, 0]]), np.array([[0, 0, 3.0]])],
        "flat": np.array([4.0, 5.0, 6.0]),
    })
    assert mesh.cell_data["c"].tolist() == [1.0, 2.0, 3.0]
    assert mesh.cell_data["v"].shape == (3, 3)
    assert mesh.field("v").values.tolist() == [1.0, 2.0, 3.0]
    assert mesh.cell_data["flat"].tolist() == [4.0, 5.0, 6.0]
    # One block: meshio gives a list of one array.
    one = hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET}, cell_data={"c": [np.array([7.0])]})
    assert one.cell_data["c"].tolist() == [7.0]
    vtk = hybridvr.UnstructuredMesh.from_vtk(TET_POINTS, [0, 1, 2, 3], [0, 4], [10], cell_data={"c": [np.array([8.0])]})
    assert vtk.cell_data["c"].tolist() == [8.0]
    assert not vtk.field("c").per_node


def test_field_default_is_first_point_field():
    mesh, d = small_mesh(point_data={"b": np.arange(27.0), "a": np.ones(27)},
                         cell_data={"region": demo_tets(3)["cell_data"]["region"]})
    field = mesh.field()
    assert (field.name, field.per_node) == ("b", True)
    np.testing.assert_array_equal(field.values, np.arange(27.0))
    assert mesh.field("region").per_node is False
    np.testing.assert_array_equal(mesh.field("region").values, d["cell_data"]["region"])


def test_field_falls_back_to_cell_field():
    d = demo_tets(3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, cell_data=d["cell_data"])
    field = mesh.field()
    assert (field.name, field.per_node) == ("region", False)
    assert field.values.shape == (mesh.num_cells,)
    empty = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]})
    with pytest.raises(FieldError, match=r"^the data has no point or cell field to render$"):
        empty.field()


def test_field_vector_magnitude_and_components():
    rng = np.random.default_rng(11)
    v = rng.normal(size=(4, 3))
    mesh = hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET}, point_data={"v": v, "s": np.arange(4.0)})
    magnitude = np.linalg.norm(v, axis=1)
    np.testing.assert_allclose(mesh.field("v").values, magnitude, rtol=1e-15)
    np.testing.assert_allclose(mesh.field("v:magnitude").values, magnitude, rtol=1e-15)
    for spec, column in (("v:x", 0), ("v:y", 1), ("v:z", 2), ("v:0", 0), ("v:2", 2)):
        field = mesh.field(spec)
        assert field.name == spec
        np.testing.assert_array_equal(field.values, v[:, column])
    with pytest.raises(FieldError, match=r"^field 'v': component 3 out of range, it has 3 components$"):
        mesh.field("v:3")
    with pytest.raises(FieldError, match=r"^field 'v': component 'w', expected magnitude, x, y, z or 0..2$"):
        mesh.field("v:w")
    with pytest.raises(FieldError, match=r"^field 's' is a scalar; it has no component 'x'$"):
        mesh.field("s:x")


def test_field_name_with_colon_is_taken_whole():
    mesh = hybridvr.UnstructuredMesh(TET_POINTS, {"tetra": TET}, point_data={"T:K": np.arange(4.0)})
    np.testing.assert_array_equal(mesh.field("T:K").values, np.arange(4.0))


def test_missing_field_lists_fields():
    points, cells = cube_and_roof()
    mesh = hybridvr.UnstructuredMesh(points, cells, point_data={"a": np.zeros(9), "b": np.ones(9)},
                                     cell_data={"c": np.zeros(3)})
    with pytest.raises(FieldError, match=r"^field 'nope' not found; the data has 'a', 'b', 'c'$"):
        mesh.field("nope")
    with pytest.raises(FieldError, match=r"^field 'nope' not found; the data has 'a', 'b', 'c'$"):
        mesh.field("nope:x")
    with pytest.raises(FieldError, match=r"^field = 3, expected a field name \(str\)$"):
        mesh.field(3)


def test_missing_field_in_render():
    mesh, _ = small_mesh(point_data={"a": np.arange(27.0)})
    with pytest.raises(FieldError, match=r"^field 'b' not found; the data has 'a'$"):
        hybridvr.render(mesh, "b", width=8, height=6, samples=8)
    with pytest.raises(FieldError, match=r"^field 'b' not found; the data has 'a'$"):
        hybridvr.render(mesh, "a", opacity_field="b", width=8, height=6, samples=8)


def test_all_nan_field_is_an_error():
    mesh, _ = small_mesh(point_data={"f": np.full(27, np.nan)})
    with pytest.raises(FieldError, match=r"^field 'f': no finite value in 27 values$"):
        hybridvr.render(mesh, width=8, height=6, samples=8)


def test_inputs_are_not_modified():
    d = demo_tets(4)
    points = d["points"].astype(np.float32)
    tetra = d["tetra"].astype(np.int32)
    rng = np.random.default_rng(5)
    density = d["point_data"]["density"].copy()
    density[rng.choice(len(density), 3, replace=False)] = np.nan
    region = d["cell_data"]["region"].astype(np.float32)
    velocity = rng.normal(size=(len(points), 3))
    originals = [a.copy() for a in (points, tetra, density, region, velocity)]
    mesh = hybridvr.UnstructuredMesh(points, {"tetra": tetra}, point_data={"density": density, "velocity": velocity},
                                     cell_data={"region": region})
    depth = np.full((12, 16), 4.0)
    depth_before = depth.copy()
    background = np.zeros((12, 16, 3), np.uint8)
    for field, opacity in (("density", None), ("velocity:y", "region")):
        hybridvr.render(mesh, field, opacity_field=opacity, width=16, height=12, samples=24,
                        background_depth=depth, background_image=background)
    for before, after in zip(originals, (points, tetra, density, region, velocity)):
        np.testing.assert_array_equal(after, before)
        assert after.dtype == before.dtype
    np.testing.assert_array_equal(depth, depth_before)
    assert not background.any()
    np.testing.assert_array_equal(mesh.points, originals[0].astype(np.float64))
    np.testing.assert_array_equal(mesh.point_data["density"], originals[2])


def test_float32_and_float64_fields():
    d = demo_tets(5)
    density = d["point_data"]["density"]
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]},
                                     point_data={"f64": density, "f32": density.astype(np.float32),
                                                 "i": np.round(density * 100).astype(np.int32)},
                                     cell_data={"c32": d["cell_data"]["region"].astype(np.float32)})
    assert mesh.point_data["f32"].dtype == np.float32
    assert mesh.point_data["f64"].dtype == np.float64
    assert mesh.point_data["i"].dtype == np.float64
    assert mesh.field("f32").values.dtype == np.float64
    tf = hybridvr.TransferFunction(range=(0.0, 1.2), opacity=[(0.0, 0.0), (1.2, 0.8)], unit_distance=0.05)
    images = {}
    for name in ("f64", "f32"):
        result = hybridvr.render(mesh, name, transfer_function=tf, width=32, height=24, samples=48)
        assert result.rgba.dtype == np.float32
        assert result.rgba[..., 3].max() > 0.3
        images[name] = result.image().astype(int)
    assert np.abs(images["f64"] - images["f32"]).max() <= 1
    result = hybridvr.render(mesh, "f64", opacity_field="c32", width=32, height=24, samples=48)
    assert result.rgba[..., 3].max() > 0


def test_non_contiguous_inputs_render_the_same():
    d = demo_tets(5)
    density = d["point_data"]["density"]
    kw = dict(width=32, height=24, samples=40)
    base = hybridvr.render(hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]},
                                                     point_data={"f": density}), **kw)
    wide = np.stack([np.zeros_like(density), density, np.ones_like(density)], axis=1)
    mesh = hybridvr.UnstructuredMesh(np.asfortranarray(d["points"]), {"tetra": np.asfortranarray(d["tetra"])},
                                     point_data={"f": wide[:, 1]})
    assert hybridvr.render(mesh, **kw).rgba.tobytes() == base.rgba.tobytes()
