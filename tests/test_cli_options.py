"""The command line of issue 5: render any format through hybridvr.load with its reader
options, the view options (camera files, colormaps and ParaView presets, opacity, range,
log scale, unit distance, background, crop, legend), `hybridvr info` and --scene files.

Renders are tiny (at most 32 x 32 x 16)."""

import io
import json
import sys

import h5py
import meshio
import numpy as np
import pytest
from PIL import Image

from _cli import messages
import hybridvr
from hybridvr import cli
from hybridvr.cli import main
from hybridvr.demo import demo_curvilinear, demo_grid, demo_points, demo_tets
from hybridvr.errors import InvalidParameterError, InvalidTransferFunctionError, ReadError
from hybridvr.npz import save_npz
from hybridvr.transfer import TransferFunction

SMALL = ["--size", "24x20", "--samples", "16"]


def _toml_reader():
    try:
        import tomllib  # noqa: F401
    except ModuleNotFoundError:
        try:
            import tomli  # noqa: F401
        except ModuleNotFoundError:
            return False
    return True


#: Scene files need tomllib (Python 3.11) or tomli (test_scene_without_tomllib_or_tomli checks the error).
needs_toml = pytest.mark.skipif(not _toml_reader(), reason="Python 3.10 without tomli")


@pytest.fixture
def grid_file(tmp_path):
    """A 9 x 10 x 11 .npy volume of positive values (x fastest varying slowest: order xyz)."""
    x, y, z = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 10), np.linspace(0, 1, 11), indexing="ij")
    rho = (0.05 + np.exp(-8 * ((x - 0.5) ** 2 + (y - 0.5) ** 2 + (z - 0.5) ** 2))).astype(np.float32)
    path = tmp_path / "rho.npy"
    np.save(path, rho)
    return path


@pytest.fixture
def vtu_file(tmp_path):
    """A mixed .vtu (meshio): 2 hexahedra split from a box and 5 tets of another."""
    cube = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    points = np.concatenate([cube, cube + [1, 0, 0], cube + [2, 0, 0]])
    hexes = np.array([list(range(8)), list(range(8, 16))])
    b = 16
    tets = np.array([[0, 1, 3, 4], [1, 2, 3, 6], [1, 4, 5, 6], [3, 4, 6, 7], [1, 3, 4, 6]]) + b
    temperature = points[:, 0] + 0.5
    mesh = meshio.Mesh(points, [("hexahedron", hexes), ("tetra", tets)], point_data={"T": temperature},
                       cell_data={"id": [np.array([1.0, 2.0]), np.arange(5.0)]})
    path = tmp_path / "mixed.vtu"
    meshio.write(path, mesh)
    return path


def _one_line_error(capsys, *fragments):
    err = messages(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("hybridvr: error:"), err
    for fragment in fragments:
        assert fragment in err[0], err
    return err[0]


def _npy(tmp_path, argv, name="out.npy"):
    out = tmp_path / name
    assert main([*argv, *SMALL, "-o", str(out)]) == 0
    return np.load(out)


def _png(tmp_path, argv, name="out.png"):
    out = tmp_path / name
    assert main([*argv, *SMALL, "-o", str(out)]) == 0
    with Image.open(out) as image:
        return np.asarray(image).copy(), image.mode


# ---------------------------------------------------------------------------------------------
# Reading through hybridvr.load, with the reader options


def test_render_npy_equals_the_python_api(grid_file, tmp_path):
    rgba = _npy(tmp_path, ["render", str(grid_file)])
    direct = hybridvr.render(hybridvr.load(grid_file), width=24, height=20, samples=16)
    assert rgba.tobytes() == direct.rgba.tobytes() and rgba[..., 3].max() > 0


def test_render_vtu_through_meshio(vtu_file, tmp_path):
    rgba = _npy(tmp_path, ["render", str(vtu_file), "--field", "T"])
    assert rgba[..., 3].max() > 0
    cells = _npy(tmp_path, ["render", str(vtu_file), "--field", "id"], "cells.npy")
    assert cells.tobytes() != rgba.tobytes()


def test_raw_reader_options(grid_file, tmp_path, capsys):
    rho = np.load(grid_file)
    raw = tmp_path / "rho.raw"
    rho.transpose(2, 1, 0).astype("<f4").tofile(raw)  # x fastest: order zyx
    argv = ["render", str(raw), "--dims", "9,10,11", "--dtype", "<f4", "--order", "zyx"]
    assert _npy(tmp_path, argv, "raw.npy").tobytes() == _npy(tmp_path, ["render", str(grid_file)]).tobytes()
    assert main(["info", str(raw), "--dims", "9,10,11", "--dtype", "<f4", "--spacing", "0.5,0.5,0.5",
                 "--origin", "1,2,3"]) == 0
    out = capsys.readouterr().out
    assert "dims     9 x 10 x 11 nodes" in out and "x 1 .. 5, y 2 .. 6.5, z 3 .. 8" in out


def test_format_option_reads_an_odd_extension(grid_file, tmp_path, capsys):
    odd = tmp_path / "volume.dat"
    odd.write_bytes(grid_file.read_bytes())
    assert main(["info", str(odd), "--format", "npy"]) == 0
    assert "RectilinearGrid" in capsys.readouterr().out
    assert main(["render", str(odd), *SMALL, "--format", "nifty"]) == 2
    _one_line_error(capsys, "--format 'nifty': unknown format; expected one of vtu, vtk")
    assert main(["render", str(odd), *SMALL]) == 2
    _one_line_error(capsys, "unknown file extension .dat")


def test_frame_of_a_lammps_dump(tmp_path, capsys):
    dump = tmp_path / "melt.lammpstrj"
    frames = []
    rng = np.random.default_rng(1)
    for step in (0, 100):
        xyz = rng.random((40, 3)) * 10
        rows = "\n".join(f"{i + 1} 1 {x:.4f} {y:.4f} {z:.4f} {step + i}" for i, (x, y, z) in enumerate(xyz))
        frames.append(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n40\nITEM: BOX BOUNDS pp pp pp\n"
                      f"0 10\n0 10\n0 10\nITEM: ATOMS id type x y z c_pe\n{rows}\n")
    dump.write_text("".join(frames))
    first = _npy(tmp_path, ["render", str(dump), "--field", "c_pe"], "f0.npy")
    last = _npy(tmp_path, ["render", str(dump), "--field", "c_pe", "--frame", "-1"], "f1.npy")
    assert first[..., 3].max() > 0 and first.tobytes() != last.tobytes()
    assert main(["info", str(dump), "--frame", "1"]) == 0
    out = capsys.readouterr().out
    assert "PointCloud" in out and "points   40" in out and "c_pe" in out and "timestep 100" in out
    assert main(["render", str(dump), *SMALL, "--frame", "5"]) == 2
    _one_line_error(capsys, "frame 5 out of range")


def test_dataset_and_columns_options(tmp_path, capsys):
    path = tmp_path / "run.h5"
    with h5py.File(path, "w") as f:
        f["/fluid/rho"] = np.random.default_rng(0).random((5, 6, 7))
        f["/other"] = np.zeros((3, 3, 3))
    assert main(["info", str(path), "--dataset", "/fluid/rho"]) == 0
    assert "dims     5 x 6 x 7 nodes" in capsys.readouterr().out
    csv = tmp_path / "atoms.csv"
    rows = "\n".join(f"{i},{i % 3},{i % 5},{float(i)}" for i in range(30))
    csv.write_text("X_m,Y_m,Z_m,q\n" + rows + "\n")
    assert _npy(tmp_path, ["render", str(csv), "--columns", "X_m,Y_m,Z_m", "--field", "q"])[..., 3].max() > 0


def test_reader_option_that_does_not_apply(vtu_file, capsys):
    assert main(["render", str(vtu_file), *SMALL, "--dims", "2,2,2"]) == 2
    _one_line_error(capsys, "dims= does not apply to vtu files")
    assert main(["render", str(vtu_file), *SMALL, "--dims", "2,2"]) == 2
    _one_line_error(capsys, "--dims '2,2': expected NX,NY,NZ")
    assert main(["render", str(vtu_file), *SMALL, "--order", "yxz"]) == 2
    _one_line_error(capsys, "--order 'yxz': expected one of xyz, zyx")


def test_npz_still_renders(tmp_path):
    path = tmp_path / "points.npz"
    save_npz(path, demo_points(2000))
    assert _npy(tmp_path, ["render", str(path)])[..., 3].max() > 0


# ---------------------------------------------------------------------------------------------
# Camera


def test_save_camera_then_camera_file_gives_the_same_picture(grid_file, tmp_path):
    camera = tmp_path / "view.json"
    turned = _npy(tmp_path, ["render", str(grid_file), "--azimuth", "40", "--elevation", "20", "--zoom", "1.4",
                             "--save-camera", str(camera)], "a.npy")
    saved = json.loads(camera.read_text())
    assert set(saved) >= {"position", "focal_point", "view_up", "view_angle"}
    again = _npy(tmp_path, ["render", str(grid_file), "--camera", str(camera)], "b.npy")
    assert turned.tobytes() == again.tobytes()
    assert again.tobytes() != _npy(tmp_path, ["render", str(grid_file)], "c.npy").tobytes()


def test_camera_inside_and_bad_camera_files(grid_file, tmp_path, capsys):
    assert _npy(tmp_path, ["render", str(grid_file), "--camera", "inside"])[..., 3].max() > 0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"position": [0, 0, 1]}))
    assert main(["render", str(grid_file), *SMALL, "--camera", str(bad)]) == 2
    _one_line_error(capsys, f"--camera {bad}:", "focal_point")


# ---------------------------------------------------------------------------------------------
# Transfer function: colormap, ParaView presets, opacity, range, scale, unit distance


def _preset(tmp_path, presets, name="preset.json"):
    path = tmp_path / name
    path.write_text(json.dumps(presets))
    return path


COOL_TO_WARM = {"ColorSpace": "Diverging", "Name": "Cool to Warm", "NanColor": [1, 1, 0],
                "RGBPoints": [0, 0.23, 0.299, 0.754, 0.5, 0.865, 0.865, 0.865, 1, 0.706, 0.016, 0.15]}


def test_colormap_name_and_unknown_name(grid_file, tmp_path, capsys):
    viridis = _npy(tmp_path, ["render", str(grid_file)], "v.npy")
    inferno = _npy(tmp_path, ["render", str(grid_file), "--colormap", "inferno"], "i.npy")
    assert viridis.tobytes() != inferno.tobytes()
    assert main(["render", str(grid_file), *SMALL, "--colormap", "viridiss"]) == 2
    _one_line_error(capsys, "unknown colormap name", "did you mean 'viridis'")


def test_normalized_paraview_preset_lies_over_the_field_range(grid_file, tmp_path):
    preset = _preset(tmp_path, [COOL_TO_WARM])
    picture = _npy(tmp_path, ["render", str(grid_file), "--colormap", str(preset)], "p.npy")
    lo, hi = hybridvr.load(grid_file).field("rho").finite_range()
    x = lambda t: lo + t * (hi - lo)  # noqa: E731
    points = COOL_TO_WARM["RGBPoints"]
    tf = TransferFunction(colors=[(x(points[i]), tuple(points[i + 1:i + 4])) for i in range(0, 12, 4)])
    direct = hybridvr.render(hybridvr.load(grid_file), transfer_function=tf, width=24, height=20, samples=16)
    assert picture.tobytes() == direct.rgba.tobytes()


def test_paraview_preset_in_data_units_with_opacity_points_and_a_name(grid_file, tmp_path):
    lo, hi = hybridvr.load(grid_file).field("rho").finite_range()
    mid = 0.5 * (lo + hi)
    exported = {"Name": "exported", "RGBPoints": [lo, 0, 0, 1, hi, 1, 0, 0],
                "Points": [lo, 0.0, 0.5, 0.0, mid, 0.1, 0.5, 0.0, hi, 0.9, 0.5, 0.0]}
    preset = _preset(tmp_path, [COOL_TO_WARM, exported])
    picture = _npy(tmp_path, ["render", str(grid_file), "--colormap", f"{preset}:exported"], "p.npy")
    tf = TransferFunction(colors=[(lo, (0, 0, 1)), (hi, (1, 0, 0))], opacity=[(lo, 0.0), (mid, 0.1), (hi, 0.9)])
    direct = hybridvr.render(hybridvr.load(grid_file), transfer_function=tf, width=24, height=20, samples=16)
    assert picture.tobytes() == direct.rgba.tobytes()


@pytest.mark.parametrize("content, message", [
    ([{"Name": "cats", "IndexedColors": [1, 0, 0, 0, 1, 0]}], "has no 'RGBPoints'"),
    ({"Name": "odd", "RGBPoints": [0, 1, 0]}, "RGBPoints: 3 numbers, expected a non-empty list of x, r, g, b"),
    ({"Name": "hot", "RGBPoints": [0, 1, 0, 0, 1, 2.0, 0, 0]}, "colour components must be in [0, 1]"),
    ({"Name": "back", "RGBPoints": [1, 1, 0, 0, 0, 0, 0, 1]}, "must be sorted"),
    ("not json", "not a ParaView preset JSON file"),
])
def test_bad_paraview_presets_are_one_line(content, message, grid_file, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    assert main(["render", str(grid_file), *SMALL, "--colormap", str(path)]) == 2
    _one_line_error(capsys, "bad.json", message)


def test_missing_preset_name(grid_file, tmp_path, capsys):
    preset = _preset(tmp_path, [COOL_TO_WARM])
    assert main(["render", str(grid_file), *SMALL, "--colormap", f"{preset}:Jet"]) == 2
    _one_line_error(capsys, "no preset named 'Jet'; it has 'Cool to Warm'")


def test_from_paraview_api(tmp_path):
    preset = _preset(tmp_path, [COOL_TO_WARM])
    tf = TransferFunction.from_paraview(preset)  # normalized, no range: a colormap over the field range
    assert tf.range is None and tf.colors is None
    np.testing.assert_allclose(tf.color([2.0, 3.0, 4.0], (2.0, 4.0)),
                               [[0.23, 0.299, 0.754], [0.865, 0.865, 0.865], [0.706, 0.016, 0.15]])
    placed = TransferFunction.from_paraview(preset, range=(-5, 5))
    assert placed.colors[1] == (0.0, (0.865, 0.865, 0.865))
    as_written = TransferFunction.from_paraview(COOL_TO_WARM, rescale=False)
    assert as_written.colors[-1][0] == 1.0
    with pytest.raises(InvalidParameterError, match="used as written"):
        TransferFunction.from_paraview(COOL_TO_WARM, rescale=False, range=(0, 2))
    logged = TransferFunction.from_paraview({"RGBPoints": [1, 0, 0, 0, 100, 1, 1, 1]}, log=True)
    assert [x for x, _ in logged.colors] == [0.0, 2.0]
    with pytest.raises(InvalidTransferFunctionError, match="log=True needs positive values"):
        TransferFunction.from_paraview({"RGBPoints": [-1, 0, 0, 0, 3, 1, 1, 1]}, log=True)
    with pytest.raises(InvalidTransferFunctionError, match="pass range="):
        TransferFunction.from_paraview({"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0]})
    with pytest.raises(ReadError, match="cannot read the ParaView preset"):
        TransferFunction.from_paraview(tmp_path / "missing.json")


def test_opacity_percentages_equal_the_data_values(grid_file, tmp_path):
    lo, hi = hybridvr.load(grid_file).field("rho").finite_range()
    percent = _npy(tmp_path, ["render", str(grid_file), "--opacity", "10%:0,90%:0.8"], "p.npy")
    values = f"{lo + 0.1 * (hi - lo)!r}:0,{lo + 0.9 * (hi - lo)!r}:0.8"
    assert percent.tobytes() == _npy(tmp_path, ["render", str(grid_file), "--opacity", values], "v.npy").tobytes()
    assert percent.tobytes() != _npy(tmp_path, ["render", str(grid_file)], "d.npy").tobytes()


@pytest.mark.parametrize("option, message", [
    (["--opacity", "x:y"], "--opacity 'x:y': expected \"value:alpha,...\""),
    (["--opacity", "0.1:1.5"], "expected opacities in [0, 1]"),
    (["--opacity", "150%:1"], "percentages in [0, 100]"),
    (["--opacity", "0.9:0,0.1:1"], "--opacity: control points must be sorted by value"),
    (["--range", "5,1"], "--range '5,1': expected LO < HI"),
    (["--range", "1"], "--range '1': expected LO,HI"),
    (["--scale", "sqrt"], "--scale 'sqrt': expected one of linear, log"),
    (["--unit-distance", "0"], "--unit-distance '0': expected a finite number > 0"),
    (["--background", "1,2,3"], "--background '1,2,3': expected R,G,B components in [0, 1]"),
    (["--crop", "0,1,0,1,0"], "--crop '0,1,0,1,0': expected xmin,xmax,ymin,ymax,zmin,zmax"),
    (["--crop", "0,1,2,1,0,1"], "expected ymin <= ymax"),
    (["--crop", "50,60,0,1,0,1"], "--crop 50,60,0,1,0,1: no part of the data lies inside (the data's bounds are x 0..8"),
    (["--crop", "50,60,0,1,0,1", "--crop-mode", "cells"], "no cell centre of the data lies inside"),
    (["--size", "big"], "--size 'big': expected WIDTHxHEIGHT"),
    (["--samples", "many"], "--samples 'many': expected an integer"),
    (["--azimuth", "-x"], "expected one argument"),
])
def test_bad_option_values_are_one_line_and_exit_2(option, message, grid_file, capsys, tmp_path):
    argv = ["render", str(grid_file), *SMALL, *option, "-o", str(tmp_path / "x.png")]
    if message == "expected one argument":  # what argparse itself rejects: usage line and exit 2
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2 and message in capsys.readouterr().err
        return
    assert main(argv) == 2
    _one_line_error(capsys, message)
    assert not (tmp_path / "x.png").exists()


def test_negative_values_after_an_option(grid_file, tmp_path):
    """--range -1,0 is a value, not an option (argparse alone would refuse it)."""
    a = _npy(tmp_path, ["render", str(grid_file), "--range", "-1,0.5", "--crop", "-1,4,-1,9,-1,10"], "a.npy")
    b = _npy(tmp_path, ["render", str(grid_file), "--range=-1,0.5", "--crop=-1,4,-1,9,-1,10"], "b.npy")
    assert a.tobytes() == b.tobytes()


def test_missing_field_of_a_mesh_file(vtu_file, capsys):
    assert main(["render", str(vtu_file), *SMALL, "--field", "nope"]) == 2
    _one_line_error(capsys, "mixed.vtu: field 'nope' not found; the file has 'T', 'id'")


def test_range_moves_the_colours(grid_file, tmp_path):
    default = _npy(tmp_path, ["render", str(grid_file)], "a.npy")
    lo, hi = hybridvr.load(grid_file).field("rho").finite_range()
    same = _npy(tmp_path, ["render", str(grid_file), "--range", f"{lo!r},{hi!r}"], "b.npy")
    assert default.tobytes() == same.tobytes()
    other = _npy(tmp_path, ["render", str(grid_file), "--range", "0,3"], "c.npy")
    assert other.tobytes() != default.tobytes()
    np.testing.assert_array_equal(other[..., 3], default[..., 3])  # the range moves colours, not opacity


def test_log_scale_renders_log10_of_the_field(grid_file, tmp_path):
    logged = tmp_path / "logrho.npy"
    np.save(logged, np.log10(np.load(grid_file).astype(np.float64)))
    picture = _npy(tmp_path, ["render", str(grid_file), "--scale", "log"], "a.npy")
    assert picture.tobytes() == _npy(tmp_path, ["render", str(logged)], "b.npy").tobytes()
    # --range and --opacity are data values under --scale log, placed at their log10
    argv = ["--range", "0.1,1", "--opacity", "0.1:0,1:0.5"]
    a = _npy(tmp_path, ["render", str(grid_file), "--scale", "log", *argv], "c.npy")
    b = _npy(tmp_path, ["render", str(logged), "--range", "-1,0", "--opacity", "-1:0,0:0.5"], "d.npy")
    assert a.tobytes() == b.tobytes()


def test_log_scale_of_a_field_with_negative_values(tmp_path, capsys):
    path = tmp_path / "signed.npy"
    np.save(path, np.linspace(-1, 1, 27).reshape(3, 3, 3))
    assert main(["render", str(path), *SMALL, "--scale", "log"]) == 2
    _one_line_error(capsys, "--scale log: field 'signed' has 14 value(s) <= 0 (the smallest is -1)")
    assert main(["render", str(path), *SMALL, "--scale", "log", "--range", "0,1"]) == 2  # checked first: the field
    _one_line_error(capsys, "log10 needs positive values")


def test_log_scale_with_a_bad_range(grid_file, capsys):
    assert main(["render", str(grid_file), *SMALL, "--scale", "log", "--range", "0,1"]) == 2
    _one_line_error(capsys, "--range 0,1: 0 is not > 0")


def test_unit_distance_and_opacity_field(vtu_file, tmp_path):
    default = _npy(tmp_path, ["render", str(vtu_file), "--field", "T"], "a.npy")
    thick = _npy(tmp_path, ["render", str(vtu_file), "--field", "T", "--unit-distance", "0.001"], "b.npy")
    assert thick[..., 3].mean() > default[..., 3].mean()
    by_id = _npy(tmp_path, ["render", str(vtu_file), "--field", "T", "--opacity-field", "id"], "c.npy")
    assert by_id.tobytes() != default.tobytes()


def test_background_transparent_and_output_kinds(grid_file, tmp_path, capsys):
    rgb, mode = _png(tmp_path, ["render", str(grid_file), "--background", "0,0,1", "--stats"], "a.png")
    assert mode == "RGB" and tuple(rgb[0, 0]) == (0, 0, 255)
    assert json.loads(capsys.readouterr().out)["samples_composited"] > 0
    rgba, mode = _png(tmp_path, ["render", str(grid_file), "--background", "0,0,1", "--transparent"], "b.png")
    assert mode == "RGBA" and tuple(rgba[0, 0]) == (0, 0, 0, 0)
    assert _npy(tmp_path, ["render", str(grid_file)]).dtype == np.float32


# ---------------------------------------------------------------------------------------------
# Crop


def _cropped_bounds(tmp_path, argv):
    """The focal point of the camera the render fitted (the centre of the rendered bounds)."""
    camera = tmp_path / "cam.json"
    assert main([*argv, *SMALL, "-o", str(tmp_path / "c.npy"), "--save-camera", str(camera)]) == 0
    return np.array(json.loads(camera.read_text())["focal_point"])


def test_crop_changes_the_bounds_the_camera_fits(grid_file, vtu_file, tmp_path):
    np.testing.assert_allclose(_cropped_bounds(tmp_path, ["render", str(grid_file)]), [4, 4.5, 5])
    centre = _cropped_bounds(tmp_path, ["render", str(grid_file), "--crop", "0,4,0,9,0,10"])
    np.testing.assert_allclose(centre, [2, 4.5, 5])  # cells 0..3 along x have their centres inside
    centre = _cropped_bounds(tmp_path, ["render", str(vtu_file), "--crop", "0,2,0,1,0,1"])
    np.testing.assert_allclose(centre, [1, 0.5, 0.5])  # the two hexahedra, not the tets at x 2..3


@pytest.mark.parametrize("kind", ["unstructured", "rectilinear", "curvilinear", "points"])
def test_crop_of_every_kind(kind):
    data = {"unstructured": lambda: _tets(), "rectilinear": lambda: demo_grid(12),
            "curvilinear": lambda: demo_curvilinear((6, 12, 6)), "points": lambda: demo_points(3000)}[kind]()
    b = data.bounds
    box = (b[0], 0.5 * (b[0] + b[1]), b[2], b[3], b[4], b[5])
    piece = cli.crop(data, box)
    assert piece.num_cells < data.num_cells and piece.bounds[1] < b[1]
    assert any("cropped to" in note for note in piece.read_notes)
    if kind == "points":
        assert piece.bounds[1] <= box[1]
    assert hybridvr.render(piece, width=16, height=16, samples=8).rgba[..., 3].max() > 0


def _tets():
    d = demo_tets(n=5)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"],
                                     cell_data=d["cell_data"])


def test_crop_keeps_the_cells_whose_centroid_is_inside():
    mesh = _tets()
    box = (-0.2, 0.3, -1, 1, -1, 1)
    piece = cli.crop(mesh, box)
    centroids = np.array([mesh.points[mesh.connectivity[a:b]].mean(axis=0)
                          for a, b in zip(mesh.offsets[:-1], mesh.offsets[1:])])
    inside = (centroids[:, 0] >= -0.2) & (centroids[:, 0] <= 0.3)
    assert piece.num_cells == int(inside.sum())
    np.testing.assert_array_equal(piece.cell_data["region"], mesh.cell_data["region"][inside])


def test_demo_crop(tmp_path):
    whole = _npy(tmp_path, ["demo", "--kind", "grid"], "a.npy")
    half = _npy(tmp_path, ["demo", "--kind", "grid", "--crop", "-1,0,-1,1,-1,1"], "b.npy")
    assert half.tobytes() != whole.tobytes() and half[..., 3].max() > 0


# ---------------------------------------------------------------------------------------------
# Legend


def test_legend_inside_changes_only_the_right_edge_band(grid_file, tmp_path):
    argv = ["render", str(grid_file), "--size", "96x96", "--samples", "16"]
    plain, with_legend = tmp_path / "a.png", tmp_path / "b.png"
    assert main([*argv, "-o", str(plain)]) == 0
    assert main([*argv, "--legend", "inside", "-o", str(with_legend)]) == 0
    a, b = (np.asarray(Image.open(p)) for p in (plain, with_legend))
    lo, hi = hybridvr.load(grid_file).field("rho").finite_range()
    colors = TransferFunction().color(np.linspace(lo, hi, 256), (lo, hi))
    expected, x0 = cli.draw_legend(a, colors, cli.tick_labels((lo, hi)), "rho", inside=True)
    assert b.shape == a.shape and b.tobytes() == expected.tobytes()  # the render with the legend drawn on it
    columns = np.flatnonzero((a != b).any(axis=(0, 2)))
    assert columns.min() >= x0 > 0 and (a[:, :x0] == b[:, :x0]).all()
    # transparent output: the bar is opaque
    assert main([*argv, "--legend", "inside", "--transparent", "-o", str(tmp_path / "c.png")]) == 0
    rgba = np.asarray(Image.open(tmp_path / "c.png"))
    assert rgba.shape[2] == 4 and (rgba[40:60, x0 + 4, 3] == 255).all()


def test_draw_legend_band_and_colours():
    image = np.full((200, 300, 3), 40, np.uint8)
    colors = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    out, x0 = cli.draw_legend(image, colors, cli.tick_labels((0.1, 9.9)), "density", background=(0.2, 0.2, 0.2))
    assert x0 == 300 and out.shape[0] == 200 and out.shape[1] > 300 and (out[:, :300] == 40).all()
    assert (out[:, 300:301] == 51).all()  # the band's edge: the background, 0.2 * 255
    bar = out[:, 300 + 4 + 2]  # a column inside the bar (margin 4, bar 6 wide): red at the top, blue at the bottom
    red, blue = (np.flatnonzero((bar == c).all(axis=1)) for c in ((255, 0, 0), (0, 0, 255)))
    assert red.size > 50 and blue.size > 50 and red.max() < blue.min()


def test_legend_into_npy_is_an_error(grid_file, tmp_path, capsys):
    assert main(["render", str(grid_file), *SMALL, "--legend", "-o", str(tmp_path / "x.npy")]) == 2
    _one_line_error(capsys, "--legend:", "drawn into images only (.png, .jpg, .tif)")


# ---------------------------------------------------------------------------------------------
# info


def test_info_counts_of_a_vtu(vtu_file, capsys):
    assert main(["info", str(vtu_file), "--size", "100x50", "--samples", "20"]) == 0
    out = capsys.readouterr().out
    assert "kind     UnstructuredMesh" in out
    assert "points   24" in out and "cells    7 (tetra: 5, hexahedron: 2)" in out
    assert "bounds   x 0 .. 3, y 0 .. 1, z 0 .. 1" in out
    lines = {line.split()[0]: line.split() for line in out.splitlines()[1:] if line.startswith("  ")}
    written = meshio.read(vtu_file)
    T = np.asarray(written.point_data["T"], dtype=np.float64)
    numbers = [f"{v:.4g}" for v in (T.min(), *np.percentile(T, [1, 50, 99]), T.max())]
    assert lines["T"][:10] == ["T", "point", "1", "float64", *numbers, "0"]
    ids = np.concatenate([np.asarray(block, dtype=np.float64) for block in written.cell_data["id"]])
    counts, _ = np.histogram(ids, bins=cli.HISTOGRAM_BINS, range=(ids.min(), ids.max()))
    assert lines["id"][:2] == ["id", "cell"] and lines["id"][4] == "0" and lines["id"][8] == "4"
    assert hybridvr.mesh.histogram_bars(counts) in out  # the id's histogram: bins of the written cell ids
    assert f"the picture: {100 * 50 * cli.IMAGE_BYTES_PER_PIXEL / 1e3:.3g} kB" in out and "peak: about" in out


def test_info_of_a_npy_grid_and_its_memory_estimate(grid_file, capsys):
    assert main(["info", str(grid_file), "--spacing", "0.5,0.5,0.5"]) == 0
    out = capsys.readouterr().out
    assert "dims     9 x 10 x 11 nodes" in out and "points   990" in out and "cells    720" in out
    assert "spacing  0.5, 0.5, 0.5" in out and "rho   point      1           float32" in out
    estimate = cli.memory_estimate(hybridvr.load(grid_file), 64, 48, 40)
    assert estimate["image"] == 64 * 48 * cli.IMAGE_BYTES_PER_PIXEL and estimate["sampler"] == "direct"
    assert estimate["copies"] == 990 * 8 and estimate["peak"] >= estimate["now"] + estimate["total"]
    raster = cli.memory_estimate(hybridvr.load(grid_file), 64, 48, 40, sampler="raster")
    assert raster["hexahedra"] and raster["copies"] > estimate["copies"] and raster["elements"] == 720 * 110 + 990 * 48
    kernel = cli.memory_estimate(hybridvr.load(grid_file), 64, 48, 40, sampler="kernel")
    assert kernel["sampler"] == "kernel"


def test_info_rich_table_and_notes(tmp_path):
    path = tmp_path / "atoms.xyz"
    path.write_text("2\nframe 0\nH 0 0 0\nO 1 1 1\n2\nframe 1\nH 0 0 1\nO 1 1 2\n")
    data = hybridvr.load(path, frame=1)
    report = cli.describe(data, 32, 32, 16)
    assert report["notes"] == data.read_notes and report["notes"]
    buffer = io.StringIO()
    cli.print_info(str(path), "xyz", report, file=buffer, rich=True)
    text = buffer.getvalue()
    assert "PointCloud" in text and "reader notes" in text and "memory of a render at 32x32x16" in text
    assert "p99" in text and "histogram" in text


def test_info_errors(tmp_path, capsys):
    assert main(["info", str(tmp_path / "none.vtu")]) == 2
    _one_line_error(capsys, "none.vtu: no such file")


# ---------------------------------------------------------------------------------------------
# Scene files


@needs_toml
def test_scene_file_and_command_line_overrides(grid_file, tmp_path, capsys):
    folder = tmp_path / "scenes"
    folder.mkdir()
    (folder / "view.json").write_text(json.dumps(hybridvr.Camera.fit((0, 8, 0, 9, 0, 10),
                                                                     direction=(1, -1, -0.5)).to_dict()))
    _preset(folder, [COOL_TO_WARM], "ctw.json")
    scene = folder / "scene.toml"
    scene.write_text(f"""
file = {json.dumps(str(grid_file))}
field = "rho"
size = "24x20"
samples = 16
camera = "view.json"       # relative to the scene file
colormap = "ctw.json"
opacity = [["10%", 0.0], ["90%", 0.8]]
range = [0.1, 1.0]
scale = "log"
unit-distance = 0.05
background = [0.1, 0.1, 0.2]
output = "scene.npy"
""")
    assert main(["render", "--scene", str(scene)]) == 0
    from_scene = np.load(folder / "scene.npy")
    same = ["render", str(grid_file), "--field", "rho", *SMALL, "--camera", str(folder / "view.json"),
            "--colormap", str(folder / "ctw.json"), "--opacity", "10%:0,90%:0.8", "--range", "0.1,1",
            "--scale", "log", "--unit-distance", "0.05", "--background", "0.1,0.1,0.2", "-o", str(tmp_path / "cli.npy")]
    assert main(same) == 0
    assert from_scene.tobytes() == np.load(tmp_path / "cli.npy").tobytes()
    # the command line overrides the scene
    assert main(["render", "--scene", str(scene), "--scale", "linear", "--range", "0,2", "--size", "16x12",
                 "-o", str(tmp_path / "o.npy")]) == 0
    overridden = np.load(tmp_path / "o.npy")
    assert overridden.shape == (12, 16, 4)
    capsys.readouterr()


@needs_toml
def test_scene_camera_table_booleans_and_legend(grid_file, tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(f"""
file = {json.dumps(str(grid_file))}
size = [32, 32]
samples = 16
legend = true
transparent = true
output = "s.png"
[camera]
position = [20.0, 4.5, 5.0]
focal_point = [4.0, 4.5, 5.0]
view_up = [0.0, 0.0, 1.0]
""")
    assert main(["render", "--scene", str(scene)]) == 0
    with Image.open(tmp_path / "s.png") as image:
        assert image.mode == "RGBA"
    assert main(["render", "--scene", str(scene), "--no-transparent", "-o", str(tmp_path / "t.png")]) == 0
    with Image.open(tmp_path / "t.png") as image:
        assert image.mode == "RGB"


@needs_toml
@pytest.mark.parametrize("text, message", [
    ('sise = "8x8"', "scene.toml: unknown key 'sise' (did you mean 'size'?)"),
    ('size = "8y8"', "scene.toml: size = '8y8': expected WIDTHxHEIGHT"),
    ('legend = "yes"', "scene.toml: legend = 'yes': expected inside or outside (or, in a scene file, true or false)"),
    ("crop = [0, 1, 0, 1, 0]", "scene.toml: crop = [0, 1, 0, 1, 0]: expected xmin,xmax"),
    ("size = ", "scene.toml: not a valid TOML scene file"),
    ('samples = 8', "render: no input file"),
])
def test_bad_scene_files_are_one_line(text, message, tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(text + "\n")
    assert main(["render", "--scene", str(scene)]) == 2
    _one_line_error(capsys, message)


@needs_toml
def test_missing_scene_file(tmp_path, capsys):
    assert main(["render", "--scene", str(tmp_path / "no.toml")]) == 2
    _one_line_error(capsys, "no.toml: no such file")


def test_scene_without_tomllib_or_tomli(tmp_path, capsys, monkeypatch):
    scene = tmp_path / "scene.toml"
    scene.write_text("samples = 8\n")
    monkeypatch.setitem(sys.modules, "tomllib", None)  # as on Python 3.10 without tomli
    monkeypatch.setitem(sys.modules, "tomli", None)
    assert main(["render", "--scene", str(scene)]) == 2
    _one_line_error(capsys, "needs the tomli package", "pip install tomli")


def test_help_lists_the_new_options():
    text = cli.build_parser()._subparsers._group_actions[0].choices["render"].format_help()
    for option in ("--scene", "--opacity", "--range", "--scale", "--crop", "--legend", "--save-camera",
                   "--unit-distance", "--dims", "--dtype", "--order", "--spacing", "--origin", "--frame",
                   "--dataset", "--format"):
        assert option in text, option


def test_force_allows_more_than_100000_samples(tmp_path, capsys):
    out = tmp_path / "deep.png"
    argv = ["demo", "--size", "4x4", "--samples", "100001", "-o", str(out)]
    assert main(argv) == 2
    assert "force" in capsys.readouterr().err and not out.exists()
    assert main([*argv, "--force"]) == 0
    assert out.exists()
