"""Issue 18, "a scientist's first hour", through the command line as a user types it
(``python -m hybridvr.cli ...`` in a subprocess, stderr piped; a pseudo-terminal for the
progress bar): the default field, --view, the camera fit for the image's aspect, the
transfer-function warning, the legend, the output formats, progress, --stats, info's
percentiles and histograms, and the error messages. The memory estimates are in
tests/test_cli_memory.py."""

import json
import os
import pty
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from _cli import hybridvr, messages
from hybridvr.mesh import histogram_bars

SMALL = ("--size", "48x40", "--samples", "24")


@pytest.fixture
def blob(tmp_path):
    """rho.npy: a 12 x 12 x 12 volume (x fastest varying slowest, the .npy default order
    xyz) of a faint background and a dense blob at high y and low z."""
    x, y, z = np.meshgrid(*(np.linspace(0, 1, 12),) * 3, indexing="ij")
    rho = 0.01 + np.exp(-30 * ((x - 0.5) ** 2 + (y - 0.85) ** 2 + (z - 0.2) ** 2))
    path = tmp_path / "rho.npy"
    np.save(path, rho.astype(np.float32))
    return path


def _ok(result):
    assert result.returncode == 0, result.stderr
    return result


def _alpha(path):
    return np.load(path)[..., 3]


def _centroid(alpha):
    """(column, row) of the opacity's centre of mass, as fractions of the width and height."""
    rows, cols = np.indices(alpha.shape)
    total = alpha.sum()
    return float((cols * alpha).sum() / total / alpha.shape[1]), float((rows * alpha).sum() / total / alpha.shape[0])


def _one_error(result, *fragments, before_any_work=False):
    """Exit code 2 and one line ``hybridvr: error: ...`` with `fragments` on stderr: the
    only line, `before_any_work`; else besides the progress lines (stage by stage, piped)."""
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines() if before_any_work else messages(result.stderr)
    assert len(lines) == 1 and lines[0].startswith("hybridvr: error: "), lines
    for fragment in fragments:
        assert fragment in lines[0], lines
    return lines[0]


# ---------------------------------------------------------------------------------------------
# Defaults that show the data


def _lammps_dump(path):
    rng = np.random.default_rng(3)
    xyz = rng.random((60, 3)) * 10
    rows = "\n".join(f"{i + 1} {1 + i % 2} {x:.4f} {y:.4f} {z:.4f} {-3.5 + 0.01 * i:.4f}"
                     for i, (x, y, z) in enumerate(xyz))
    path.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n60\nITEM: BOX BOUNDS pp pp pp\n0 10\n0 10\n0 10\n"
                    f"ITEM: ATOMS id type x y z c_pe\n{rows}\n")
    return path


def test_the_default_field_skips_identifiers_and_says_which_on_stderr(tmp_path):
    dump = _lammps_dump(tmp_path / "atoms.lammpstrj")
    default = _ok(hybridvr("render", dump, *SMALL, "-o", tmp_path / "a.npy"))
    assert "hybridvr: rendering field 'c_pe' (choose with --field; the others: id, type)" in default.stderr
    named = _ok(hybridvr("render", dump, *SMALL, "--field", "c_pe", "-o", tmp_path / "b.npy"))
    assert "rendering field" not in named.stderr  # named: nothing to say
    assert np.load(tmp_path / "a.npy").tobytes() == np.load(tmp_path / "b.npy").tobytes()


@pytest.mark.parametrize("size", ["40x120", "120x40", "60x60"])
def test_the_fitted_camera_keeps_the_data_in_a_portrait_landscape_or_square_image(blob, tmp_path, size):
    # A cube of data: its bounding sphere fits the narrower view angle, so no opacity
    # reaches the image's border; and the data fill the narrower side well.
    _ok(hybridvr("render", blob, "--size", size, "--samples", "32", "--opacity", "0:0.3,1:0.3", "-o",
                 tmp_path / "a.npy"))
    alpha = _alpha(tmp_path / "a.npy")
    border = np.concatenate([alpha[0], alpha[-1], alpha[:, 0], alpha[:, -1]])
    assert border.max() == 0.0
    width, height = map(int, size.split("x"))
    if width < height:
        filled = np.flatnonzero(alpha.max(axis=0) > 0)
        assert filled.size > 0.6 * width  # the data span most of the narrow width
    else:
        filled = np.flatnonzero(alpha.max(axis=1) > 0)
        assert filled.size > 0.6 * height


@pytest.mark.parametrize("view, up, side", [
    # right = view direction x view up; the blob is at high y and low z, x = 0.5
    ("+x", None, "left"),     # looking along +x, up +z: right is -y, so high y is on the left
    ("-x", None, "right"),    # right is +y
    ("-x", "0,0,-1", "left"),  # turned upside down: right is -y
    ("+z", None, "right"),    # looking along +z, up +y (ParaView): right is -x; the blob is seen at the top
])
def test_view_along_an_axis_puts_the_blob_where_the_axes_say(blob, tmp_path, view, up, side):
    extra = ["--view-up", up] if up else []
    _ok(hybridvr("render", blob, *SMALL, "--view", view, *extra, "-o", tmp_path / "a.npy"))
    column, row = _centroid(_alpha(tmp_path / "a.npy"))
    if view == "+z":
        assert row < 0.4  # high y is up
    else:
        assert (column < 0.4) if side == "left" else (column > 0.6)
        assert (row > 0.55) if up is None else (row < 0.45)  # low z: below the middle, unless upside down


def test_view_iso_is_the_default_view_and_a_bad_view_is_one_line(blob, tmp_path):
    _ok(hybridvr("render", blob, *SMALL, "-o", tmp_path / "a.npy"))
    _ok(hybridvr("render", blob, *SMALL, "--view", "iso", "-o", tmp_path / "b.npy"))
    assert np.load(tmp_path / "a.npy").tobytes() == np.load(tmp_path / "b.npy").tobytes()
    _one_error(hybridvr("render", blob, "--view", "+w"), "--view '+w': expected one of +x, -x, +y, -y, +z, -z, iso",
               before_any_work=True)
    _one_error(hybridvr("render", blob, "--view", "+z", "--view-up", "0,0,2"), "parallel to the view direction +z")
    _one_error(hybridvr("render", blob, "--camera", "inside", "--view", "+x"), "--view", "--camera inside")


@pytest.mark.parametrize("options, problem", [
    (["--range", "5,6"], "the colour range 5 .. 6 misses field 'rho'"),
    (["--opacity", "3:0,4:1"], "the opacity points 3 .. 4 miss field 'rho'"),
    (["--opacity", "0:0,1:0"], "the opacity is 0 over all of field 'rho'"),
])
def test_a_transfer_function_that_misses_the_data_is_one_warning_line(blob, tmp_path, options, problem):
    rho = np.load(blob)
    span = f"(range {float(rho.min()):.6g} .. {float(rho.max()):.6g})"
    result = _ok(hybridvr("render", blob, *SMALL, *options, "-o", tmp_path / "a.png"))
    warnings = [line for line in result.stderr.splitlines() if "warning" in line.lower()]
    assert len(warnings) == 1 and warnings[0].startswith("hybridvr: warning: "), result.stderr
    assert problem in warnings[0] and span in warnings[0]
    assert (tmp_path / "a.png").exists()  # a warning, not an error
    assert messages(result.stderr) == warnings  # nothing else but progress lines and notes


def test_a_transfer_function_inside_the_data_gives_no_warning(blob, tmp_path):
    result = _ok(hybridvr("render", blob, *SMALL, "--opacity", "10%:0,90%:0.8", "-o", tmp_path / "a.png"))
    assert "warning" not in result.stderr


# ---------------------------------------------------------------------------------------------
# Legend


def _bar_rows(image, column):
    """The longest run of rows of `column` that are not black, white or the outline's grey: the bar."""
    pixels = image[:, column, :3].astype(int)
    coloured = (pixels.sum(axis=1) > 0) & ~(pixels == 255).all(axis=1) & ~(pixels == 128).all(axis=1)
    runs, start = [], None
    for row, c in enumerate([*coloured, False]):
        if c and start is None:
            start = row
        elif not c and start is not None:
            runs.append(np.arange(start, row))
            start = None
    return max(runs, key=len)


def test_the_legend_goes_outside_the_data_with_a_title_and_five_ticks(blob, tmp_path):
    argv = ["render", blob, "--size", "96x96", "--samples", "16"]
    _ok(hybridvr(*argv, "-o", tmp_path / "plain.png"))
    _ok(hybridvr(*argv, "--legend", "-o", tmp_path / "legend.png"))
    plain, legend = (np.asarray(Image.open(tmp_path / n)) for n in ("plain.png", "legend.png"))
    assert legend.shape[0] == 96 and legend.shape[1] > 96  # the canvas grew to the right
    assert legend[:, :96].tobytes() == plain.tobytes()  # the picture itself is untouched
    # The bar (4 pixels from the picture: margin 3, then 4 wide) runs viridis from the low end
    # (bottom) to the high end (top).
    rows = _bar_rows(legend, 96 + 3 + 1)
    assert rows.size > 30
    from hybridvr import TransferFunction

    rho = np.load(blob)
    low, high = TransferFunction().color(np.array([rho.min(), rho.max()]), (float(rho.min()), float(rho.max())))
    np.testing.assert_allclose(legend[rows[-1], 96 + 4, :3] / 255, low, atol=0.02)
    np.testing.assert_allclose(legend[rows[0], 96 + 4, :3] / 255, high, atol=0.02)
    # Five ticks: white marks in the column just right of the bar
    ticks = (legend[:, 96 + 3 + 4, :3] == 255).all(axis=1)
    starts = np.flatnonzero(ticks & ~np.concatenate([[False], ticks[:-1]]))
    assert len(starts) == 5 and starts[0] == rows[0] and abs(starts[-1] - rows[-1]) <= 1
    # --legend-title: only the title (above the bar) changes; the default is the field's name
    _ok(hybridvr(*argv, "--legend", "--legend-title", "rho", "-o", tmp_path / "named.png"))
    assert np.asarray(Image.open(tmp_path / "named.png")).tobytes() == legend.tobytes()
    _ok(hybridvr(*argv, "--legend", "--legend-title", "ρ [kg/m³]", "-o", tmp_path / "titled.png"))
    titled = np.asarray(Image.open(tmp_path / "titled.png"))
    width = min(titled.shape[1], legend.shape[1])
    differ = np.flatnonzero((titled[:, :width] != legend[:, :width]).any(axis=(1, 2)))
    assert differ.size and differ.max() < rows[0] - 3


def test_legend_inside_keeps_the_image_size_and_in_a_scene_file(blob, tmp_path):
    argv = ["render", blob, "--size", "96x96", "--samples", "16"]
    _ok(hybridvr(*argv, "-o", tmp_path / "plain.png"))
    _ok(hybridvr(*argv, "--legend", "inside", "-o", tmp_path / "inside.png"))
    plain, inside = (np.asarray(Image.open(tmp_path / n)) for n in ("plain.png", "inside.png"))
    assert inside.shape == plain.shape and (inside[:, :40] == plain[:, :40]).all() and (inside != plain).any()
    scene = tmp_path / "scene.toml"
    scene.write_text(f'file = "{blob.name}"\nsize = "96x96"\nsamples = 16\nlegend = "inside"\nview = "iso"\n'
                     'output = "scene.png"\nquiet = true\nstats_json = "stats.json"\n')
    result = _ok(hybridvr("render", "--scene", scene))
    assert result.stderr == "" and np.asarray(Image.open(tmp_path / "scene.png")).tobytes() == inside.tobytes()
    assert json.loads((tmp_path / "stats.json").read_text())["seconds"]["total"] > 0  # relative to the scene


# ---------------------------------------------------------------------------------------------
# Output formats


def test_the_output_format_comes_from_the_extension(blob, tmp_path):
    for name in ("a.png", "a.tif", "a.tiff", "a.jpg", "a.jpeg", "a.npy", "b.TIF"):
        _ok(hybridvr("render", blob, *SMALL, "-q", "-o", tmp_path / name))
    formats = {name: Image.open(tmp_path / name).format for name in ("a.png", "a.tif", "a.tiff", "a.jpg", "a.jpeg")}
    assert formats == {"a.png": "PNG", "a.tif": "TIFF", "a.tiff": "TIFF", "a.jpg": "JPEG", "a.jpeg": "JPEG"}
    png = np.asarray(Image.open(tmp_path / "a.png"))
    assert np.asarray(Image.open(tmp_path / "a.tif")).tobytes() == png.tobytes()  # lossless
    assert np.abs(np.asarray(Image.open(tmp_path / "a.jpg")).astype(int) - png).mean() < 3  # quality 95
    rgba = np.load(tmp_path / "a.npy").astype(np.float64)  # the float RGBA (straight alpha): over black, the PNG
    assert np.array_equal(np.round(np.clip(rgba[..., :3] * rgba[..., 3:], 0, 1) * 255).astype(np.uint8), png)
    _ok(hybridvr("render", blob, *SMALL, "-q", "--transparent", "-o", tmp_path / "t.tif"))
    assert Image.open(tmp_path / "t.tif").mode == "RGBA"
    _ok(hybridvr("render", blob, *SMALL, "-q", "--legend", "-o", tmp_path / "l.jpg"))
    assert Image.open(tmp_path / "l.jpg").format == "JPEG"


@pytest.mark.parametrize("output, message", [
    ("x.bmp", "x.bmp: unknown output extension .bmp; hybridvr writes .png, .jpg, .jpeg, .tif, .tiff, .npy"),
    ("picture", "picture: no file extension; hybridvr writes .png, .jpg, .jpeg, .tif, .tiff, .npy"),
])
def test_an_unknown_output_extension_is_one_line_before_any_work(tmp_path, output, message):
    # The input does not exist: the output is checked first, before reading anything.
    _one_error(hybridvr("render", tmp_path / "missing.vtu", "-o", tmp_path / output), message, before_any_work=True)
    _one_error(hybridvr("demo", "-o", tmp_path / output), message, before_any_work=True)
    assert not any(tmp_path.iterdir())


def test_a_transparent_jpeg_is_one_line(blob, tmp_path):
    _one_error(hybridvr("render", blob, "--transparent", "-o", tmp_path / "x.jpg"), "JPEG has no alpha channel",
               before_any_work=True)


# ---------------------------------------------------------------------------------------------
# Progress


STAGE_LINES = ["reading the data", "field ranges, camera and element ids", "stage 1: sampling the small elements",
               "partitioning the image", "stage 2: exchanging samples",
               "stage 3: sampling the large elements and compositing", "collecting the image", "writing the image"]


def test_progress_piped_is_one_line_per_stage_and_quiet_is_silent(blob, tmp_path):
    result = _ok(hybridvr("render", blob, *SMALL, "--field", "rho", "-o", tmp_path / "a.png"))
    lines = result.stderr.strip().splitlines()
    progress = [line for line in lines if line.startswith("hybridvr: [")]
    assert [line.split(": ", 2)[-1] for line in progress] == STAGE_LINES
    assert all(line.startswith("hybridvr: [") and " s] render 48x40x24: " in line for line in progress)
    seconds = [float(line.split("[")[1].split(" s]")[0]) for line in progress]
    assert seconds == sorted(seconds)
    assert lines[-1].startswith(f"hybridvr: wrote {tmp_path / 'a.png'} (48x40, ")
    quiet = _ok(hybridvr("render", blob, *SMALL, "--quiet", "-o", tmp_path / "b.png"))
    assert quiet.stderr == "" and quiet.stdout == ""


def test_progress_on_a_terminal_is_a_bar_with_percentage_and_time_left(blob, tmp_path):
    leader, follower = pty.openpty()
    env = {**os.environ, "SKBUILD_EDITABLE_VERBOSE": "0", "COLUMNS": "120", "TERM": "xterm"}
    process = subprocess.Popen([sys.executable, "-m", "hybridvr.cli", "render", str(blob), *SMALL, "-o",
                                str(tmp_path / "a.png")], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=follower, env=env)
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the terminal closed: the command ended
            break
        if not chunk:
            break
        chunks.append(chunk)
    assert process.wait(timeout=120) == 0
    os.close(leader)
    screen = b"".join(chunks).decode("utf-8", "replace")
    assert "render 48x40x24" in screen and "100%" in screen and "\x1b[" in screen  # rich's bar, drawn in place
    assert "stage 1: sampling the small elements" in screen and "0:00:00" in screen  # a stage row; elapsed, left
    assert "hybridvr: [" not in screen  # not the piped lines


# ---------------------------------------------------------------------------------------------
# --stats


def test_stats_json_alone_on_stdout_and_the_rank_table_on_stderr(blob, tmp_path):
    result = _ok(hybridvr("simulate", blob, *SMALL, "--ranks", "3", "--stats", "--stats-json", tmp_path / "s.json",
                          "-o", tmp_path / "a.png"))
    stats = json.loads(result.stdout)  # the JSON alone
    assert len(stats["ranks"]) == 3 and "3 ranks" in result.stderr and "post-exchange" in result.stderr
    assert json.loads((tmp_path / "s.json").read_text()) == stats
    seconds = stats["seconds"]
    stages = sum(v for k, v in seconds.items() if k != "total")
    assert seconds["total"] >= stages > 0 and seconds["total"] < stages + 1.0
    demo = _ok(hybridvr("demo", "--tets", "2000", *SMALL, "--stats", "-q", "-o", tmp_path / "d.png"))
    assert json.loads(demo.stdout)["seconds"]["total"] > 0 and demo.stderr == ""
    render = _ok(hybridvr("render", blob, *SMALL, "--stats", "-o", tmp_path / "r.png"))
    assert len(json.loads(render.stdout)["ranks"]) == 1 and "ranks" not in render.stderr  # one rank: no table


def test_stats_under_mpiexec_json_once_from_rank_0(mpiexec, blob, tmp_path):
    result = _ok(hybridvr("render", blob, *SMALL, "--stats", "--stats-json", tmp_path / "s.json", "-o",
                          tmp_path / "a.png", launcher=(mpiexec, "-n", "2"), env={"OMP_NUM_THREADS": "1"}))
    stats = json.loads(result.stdout)
    assert len(stats["ranks"]) == 2 and json.loads((tmp_path / "s.json").read_text()) == stats
    assert "2 ranks" in result.stderr and result.stderr.count("wrote ") == 1
    warned = _ok(hybridvr("render", blob, *SMALL, "--range", "5,6", "-o", tmp_path / "b.png",
                          launcher=(mpiexec, "-n", "2"), env={"OMP_NUM_THREADS": "1"}))
    assert warned.stderr.count("hybridvr: warning: the colour range 5 .. 6 misses") == 1  # once per job


# ---------------------------------------------------------------------------------------------
# info


def test_info_gives_each_fields_percentiles_and_a_histogram(blob):
    result = _ok(hybridvr("info", blob))
    rho = np.load(blob).astype(np.float64)
    row = next(line.split() for line in result.stdout.splitlines() if line.strip().startswith("rho "))
    expected = [f"{v:.4g}" for v in (rho.min(), *np.percentile(rho, [1, 50, 99]), rho.max())]
    assert row[:4] == ["rho", "point", "1", "float32"] and row[4:9] == expected and row[9] == "0"
    counts, _ = np.histogram(rho, bins=16, range=(rho.min(), rho.max()))
    assert histogram_bars(counts).strip() in result.stdout


# ---------------------------------------------------------------------------------------------
# Error messages


def test_a_renamed_vti_names_its_content_and_the_format_option(tmp_path):
    vtk = pytest.importorskip("vtk")
    image = vtk.vtkImageData()
    image.SetDimensions(4, 4, 4)
    values = vtk.vtkFloatArray()
    values.SetName("T")
    for i in range(64):
        values.InsertNextValue(float(i))
    image.GetPointData().AddArray(values)
    writer = vtk.vtkXMLImageDataWriter()
    writer.SetFileName(str(tmp_path / "grid.vtu"))  # an ImageData file with an UnstructuredGrid name
    writer.SetInputData(image)
    writer.Write()
    _one_error(hybridvr("render", tmp_path / "grid.vtu", "-o", tmp_path / "a.png"), "VTK XML ImageData",
               "--format vti")
    _ok(hybridvr("render", tmp_path / "grid.vtu", "--format", "vti", *SMALL, "-q", "-o", tmp_path / "a.png"))


def test_an_npz_of_another_program_and_a_misspelt_field(blob, tmp_path):
    np.savez(tmp_path / "other.npz", a=np.zeros(3), b=np.ones(2))
    _one_error(hybridvr("render", tmp_path / "other.npz"), "other.npz", "is not a hybridvr .npz file")
    dump = _lammps_dump(tmp_path / "atoms.lammpstrj")
    _one_error(hybridvr("render", dump, "--field", "c_ep", "-o", tmp_path / "a.png"), "did you mean 'c_pe'?")


@pytest.mark.parametrize("size", ["-5x5", "5x-5", "0x5", "5"])
def test_a_bad_size_is_one_line_not_a_usage_block(blob, tmp_path, size):
    _one_error(hybridvr("render", blob, "--size", size, "-o", tmp_path / "a.png"), f"--size '{size}': expected",
               before_any_work=True)


def test_a_file_right_after_legend_is_one_line_that_says_so(blob, tmp_path):
    _one_error(hybridvr("render", "--legend", blob, "-o", tmp_path / "a.png"), f"--legend '{blob}': expected inside "
               "or outside", "give FILE first", before_any_work=True)
    _one_error(hybridvr("render", blob, "--legend", "left"), "--legend 'left': expected inside or outside",
               before_any_work=True)
