"""The command line of issue 18's cuts, lines and labels, as a user types it:
--clip-plane (and in --scene files, and under mpiexec), the exact --crop and
--crop-mode cells, --outline and --axes, --interpolation nearest and --categories.

Renders are small (at most 64 x 64 x 96)."""

import json
import os
import signal
import subprocess
import sys

import meshio
import nibabel
import numpy as np
import pytest
from PIL import Image

from _cli import messages
import hybridvr
from hybridvr import Camera, cli
from hybridvr.cli import main
from hybridvr.clip import box_planes
from hybridvr.demo import demo_points

SMALL = ["--size", "32x28", "--samples", "48"]


def _one_line_error(capsys, *fragments):
    err = messages(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("hybridvr: error:"), err
    for fragment in fragments:
        assert fragment in err[0], err
    return err[0]


def _run(tmp_path, argv, name="out.npy", size=SMALL):
    out = tmp_path / name
    assert main([*argv, *size, "-o", str(out)]) == 0
    if out.suffix == ".npy":
        return np.load(out)
    with Image.open(out) as image:
        return np.asarray(image).copy()


@pytest.fixture
def volume(tmp_path):
    """A 13 x 12 x 11 .npy volume (nodes at integer coordinates)."""
    x, y, z = np.meshgrid(np.arange(13.0), np.arange(12.0), np.arange(11.0), indexing="ij")
    rho = (0.2 + np.exp(-((x - 6) ** 2 + (y - 5.5) ** 2 + (z - 5) ** 2) / 18)).astype(np.float32)
    path = tmp_path / "rho.npy"
    np.save(path, rho)
    return path


def _saved_camera(tmp_path, argv):
    camera = tmp_path / "camera.json"
    assert main([*argv, *SMALL, "-o", str(tmp_path / "c.npy"), "--save-camera", str(camera)]) == 0
    return camera


# ---------------------------------------------------------------------------------------------
# --clip-plane


def test_clip_planes_render_as_the_python_api(volume, tmp_path):
    argv = ["render", str(volume), "--clip-plane", "6,0,0,1,0,0", "--clip-plane", "-1,5,0,-0.2,-1,0.1"]
    got = _run(tmp_path, argv)
    camera = Camera.from_dict(json.loads(_saved_camera(tmp_path, argv).read_text()))
    want = hybridvr.render(hybridvr.load(volume), camera=camera, width=32, height=28, samples=48,
                           clip_planes=[((6, 0, 0), (1, 0, 0)), ((-1, 5, 0), (-0.2, -1, 0.1))])
    assert got.tobytes() == want.rgba.tobytes()
    whole = _run(tmp_path, ["render", str(volume)], "whole.npy")
    one = _run(tmp_path, ["render", str(volume), "--clip-plane", "6,0,0,1,0,0"], "one.npy")
    assert len({whole.tobytes(), one.tobytes(), got.tobytes()}) == 3
    assert got[..., 3].sum() < one[..., 3].sum() < whole[..., 3].sum()


def test_clip_planes_in_a_scene_file(volume, tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(f'file = "{volume.name}"\nclip-plane = [[6, 0, 0, 1, 0, 0], "-1,5,0,-0.2,-1,0.1"]\n')
    from_scene = _run(tmp_path, ["render", "--scene", str(scene)], "scene.npy")
    typed = _run(tmp_path, ["render", str(volume), "--clip-plane", "6,0,0,1,0,0", "--clip-plane",
                            "-1,5,0,-0.2,-1,0.1"], "typed.npy")
    assert from_scene.tobytes() == typed.tobytes()
    scene.write_text(f'file = "{volume.name}"\nclip-plane = [6, 0, 0, 1, 0, 0]\n')  # one plane
    assert _run(tmp_path, ["render", "--scene", str(scene)], "one.npy").tobytes() == \
        _run(tmp_path, ["render", str(volume), "--clip-plane", "6,0,0,1,0,0"], "typed1.npy").tobytes()


@pytest.mark.parametrize("option,message", [
    (["--clip-plane", "1,2,3"], "--clip-plane '1,2,3': expected OX,OY,OZ,NX,NY,NZ: six finite numbers"),
    (["--clip-plane", "0,0,0,0,0,0"], "expected a non-zero normal"),
    (["--clip-plane", "0,0,0,1,0,x"], "six finite numbers"),
    (["--crop-mode", "box"], "invalid choice: 'box'"),
])
def test_bad_clip_planes_are_one_line(volume, tmp_path, capsys, option, message):
    argv = ["render", str(volume), *option, *SMALL, "-o", str(tmp_path / "x.npy")]
    if option[0] == "--crop-mode":  # argparse's own choice check
        with pytest.raises(SystemExit):
            main(argv)
        assert message in capsys.readouterr().err
        return
    assert main(argv) == 2
    _one_line_error(capsys, message)


def _mpirun(mpiexec, ranks, argv, env=None):
    command = [mpiexec, "-n", str(ranks), sys.executable, "-m", "hybridvr.cli", *map(str, argv)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1", **(env or {})})
    try:
        _, err = process.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        pytest.fail(f"{' '.join(command)} hung")
    assert process.returncode == 0, err


def _hex_vtu(tmp_path):
    """A 6 x 5 x 4 hexahedron .vtu (meshio) with a node and a cell field."""
    grid = hybridvr.RectilinearGrid(np.arange(7.0), np.arange(6.0), np.arange(5.0))
    mesh = grid.to_unstructured()
    x = mesh.points
    hexes = mesh.connectivity.reshape(-1, 8)
    path = tmp_path / "hexes.vtu"
    meshio.write(path, meshio.Mesh(x, [("hexahedron", hexes)],
                                   point_data={"T": np.sin(x[:, 0]) + x[:, 1] * 0.3 + x[:, 2] * 0.1},
                                   cell_data={"label": [np.arange(len(hexes)) % 3 + 1.0]}))
    return path, x, hexes


@pytest.mark.parametrize("ranks", [2, 3])
def test_clip_planes_exact_crop_and_nearest_under_mpiexec_give_the_serial_bytes(mpiexec, volume, tmp_path, ranks):
    """Each rank reads its block (a nearest-node grid is made per block) or its piece."""
    vtu, _, _ = _hex_vtu(tmp_path)
    for data, extra in ((volume, ["--clip-plane", "6.3,0,0,1,0.2,0", "--crop", "0,11,1,9,-1,8"]),
                        (vtu, ["--clip-plane=-1,2.5,0,0.3,1,0.2", "--outline"]),
                        (volume, ["--interpolation", "nearest", "--categories", "0:low,1:high"])):
        argv = ["render", data, *extra, *SMALL]
        _mpirun(mpiexec, ranks, [*argv, "-o", tmp_path / "mpi.npy"], env={"HYBRIDVR_MPI_ROUND_BYTES": "4096"})
        assert main([*map(str, argv), "-o", str(tmp_path / "serial.npy")]) == 0
        assert np.load(tmp_path / "mpi.npy").tobytes() == np.load(tmp_path / "serial.npy").tobytes()


# ---------------------------------------------------------------------------------------------
# --crop: exact by default, --crop-mode cells the centroid rule


def test_exact_crop_is_the_six_planes_of_the_box_with_the_camera_on_it(volume, tmp_path):
    box = "2.5,9.5,1.5,8.5,-3,7.2"
    cropped = _run(tmp_path, ["render", str(volume), "--crop", box])
    camera = json.loads(_saved_camera(tmp_path, ["render", str(volume), "--crop", box]).read_text())
    np.testing.assert_allclose(camera["focal_point"], [6, 5, 3.6])  # the box's part of the data: z 0..7.2
    planes = [",".join(f"{v:g}" for v in (*o, *n)) for o, n in box_planes([float(v) for v in box.split(",")])]
    argv = ["render", str(volume), "--camera", str(tmp_path / "camera.json")]
    for plane in planes:
        argv += ["--clip-plane", plane]
    assert _run(tmp_path, argv, "planes.npy").tobytes() == cropped.tobytes()


def test_exact_crop_renders_like_the_mesh_cut_beforehand(tmp_path):
    """--crop at a layer of faces keeps exactly the cells inside: the same picture as a
    .vtu of only those cells, with the same camera and transfer function."""
    path, points, hexes = _hex_vtu(tmp_path)
    centres = points[hexes].mean(axis=1)
    inside = (centres[:, 0] > 2) & (centres[:, 1] < 4)
    nodes, connectivity = np.unique(hexes[inside], return_inverse=True)
    precut = tmp_path / "precut.vtu"
    meshio.write(precut, meshio.Mesh(points[nodes], [("hexahedron", connectivity.reshape(-1, 8))],
                                     point_data={"T": (np.sin(points[:, 0]) + points[:, 1] * 0.3
                                                       + points[:, 2] * 0.1)[nodes]}))
    look = ["--field", "T", "--range", "-1,2.5", "--opacity", "-1:0,2.5:0.6", "--unit-distance", "0.5"]
    cropped = _run(tmp_path, ["render", str(path), "--crop", "2,6,0,4,0,4", *look,
                              "--save-camera", str(tmp_path / "cam.json")], "crop.npy")
    whole = _run(tmp_path, ["render", str(precut), *look, "--camera", str(tmp_path / "cam.json")], "precut.npy")
    assert np.abs(cropped - whole).max() < 1e-5
    cells = _run(tmp_path, ["render", str(path), "--crop", "2,6,0,4,0,4", "--crop-mode", "cells", *look,
                            "--camera", str(tmp_path / "cam.json")], "cells.npy")
    assert np.abs(cells - whole).max() < 1e-5  # at a layer of faces both rules agree


def test_crop_mode_cells_keeps_the_cells_whose_centroid_is_inside(volume, tmp_path):
    box = (2.5, 9.5, 1.5, 8.5, -3, 7.2)
    shown = ",".join(f"{v:g}" for v in box)
    got = _run(tmp_path, ["render", str(volume), "--crop", shown, "--crop-mode", "cells"])
    piece = cli.crop(hybridvr.load(volume), box)
    assert piece.bounds == (2.0, 10.0, 1.0, 9.0, 0.0, 7.0)  # whole cells: a jagged cut of the box
    want = hybridvr.render(piece, camera=Camera.fit(piece.bounds), width=32, height=28, samples=48)
    assert got.tobytes() == want.rgba.tobytes()
    assert got.tobytes() != _run(tmp_path, ["render", str(volume), "--crop", shown], "exact.npy").tobytes()


# ---------------------------------------------------------------------------------------------
# --outline and --axes


def _project(camera_file, point, width, height):
    """Pixel (w, h) of world `point`, by DESIGN's perspective camera (an independent projection)."""
    c = json.loads(camera_file.read_text())
    eye, focal, up = (np.array(c[k], float) for k in ("position", "focal_point", "view_up"))
    f = (focal - eye) / np.linalg.norm(focal - eye)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(point, float) - eye
    t = np.tan(np.radians(c["view_angle"]) / 2)
    x, y = (d @ r) / (d @ f) / (t * width / height), (d @ u) / (d @ f) / t
    return int(np.floor((x + 1) / 2 * width)), int(np.floor((1 - y) / 2 * height))


def test_outline_in_front_hides_the_volume_and_behind_is_seen_through_it(tmp_path):
    """A constant box seen from its (max, max, max) corner: the edges at that corner are in
    front of the volume and show in the line colour; those at the (min, min, min) corner are
    behind all of it, so there the volume is composited over the line colour."""
    grid = hybridvr.RectilinearGrid(np.linspace(0, 2, 3), np.linspace(0, 2, 3), np.linspace(0, 2, 3),
                                    point_data={"c": np.full((3, 3, 3), 1.0)})
    path = tmp_path / "box.npz"
    from hybridvr.npz import save_npz

    save_npz(path, grid)
    size = ["--size", "64x64", "--samples", "96"]
    look = ["--opacity", "0:0.05,1:0.05", "--background", "0,0,0", "--colormap", "gray"]
    camera = _saved_camera(tmp_path, ["render", str(path), *look])
    lines = _run(tmp_path, ["render", str(path), *look, "--outline", "--camera", str(camera)], "o.png", size)
    plain = _run(tmp_path, ["render", str(path), *look, "--camera", str(camera)], "p.png", size)
    rgba = _run(tmp_path, ["render", str(path), *look, "--camera", str(camera)], "p.npy", size)
    front = [(1, 2, 2), (2, 1, 2), (2, 2, 1)]  # midpoints of the edges at (2, 2, 2)
    back = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]  # and at (0, 0, 0)
    for point in front:
        w, h = _project(camera, point, 64, 64)
        assert lines[h, w].tolist() == [255, 255, 255]
    for point in back:
        w, h = _project(camera, point, 64, 64)
        a = float(rgba[h, w, 3])
        assert 0.2 < a < 0.95
        want = np.round(np.clip(rgba[h, w, :3] * a + (1 - a) * 1.0, 0, 1) * 255)
        assert np.abs(lines[h, w].astype(float) - want).max() <= 1  # the volume over a white line
        assert (lines[h, w] > plain[h, w]).all()
    changed = np.any(lines != plain, axis=-1)
    assert 0.02 < changed.mean() < 0.3  # lines, not a filled picture


def test_outline_stays_under_the_volume_in_a_transparent_png(volume, tmp_path):
    png = _run(tmp_path, ["render", str(volume), "--outline", "--transparent"], "t.png")
    plain = _run(tmp_path, ["render", str(volume), "--transparent"], "p.png")
    lines = np.any(png != plain, axis=-1)
    assert lines.any() and (png[lines, 3] >= plain[lines, 3]).all() and (png[..., 3] == 255).sum() > 0


def test_axes_triad_in_the_lower_left_corner_points_along_the_world_axes(volume, tmp_path):
    camera = tmp_path / "top.json"  # looking down -z with y up: x points right, y up, z at the viewer
    camera.write_text(json.dumps({"position": [6, 5.5, 60], "focal_point": [6, 5.5, 5], "view_up": [0, 1, 0]}))
    size = ["--size", "120x100", "--samples", "16"]
    with_axes = _run(tmp_path, ["render", str(volume), "--camera", str(camera), "--axes"], "a.png", size)
    plain = _run(tmp_path, ["render", str(volume), "--camera", str(camera)], "p.png", size)
    rows, cols = np.nonzero(np.any(with_axes != plain, axis=-1))
    assert rows.min() >= 50 and cols.max() < 60  # the lower-left corner only
    red = np.all(with_axes == [255, 64, 64], axis=-1)
    yellow = np.all(with_axes == [255, 255, 64], axis=-1)
    assert red.any() and yellow.any()
    assert np.nonzero(red)[1].mean() > np.nonzero(yellow)[1].mean()  # x to the right of y
    assert np.nonzero(yellow)[0].mean() < np.nonzero(red)[0].mean()  # y above x


def test_axes_and_a_npy_output(volume, tmp_path, capsys):
    assert main(["render", str(volume), "--axes", *SMALL, "-o", str(tmp_path / "x.npy")]) == 2
    _one_line_error(capsys, "--axes: ", "drawn into images only (.png, .jpg, .tif)")


# ---------------------------------------------------------------------------------------------
# Label volumes: --interpolation nearest and --categories


@pytest.fixture
def labels(tmp_path):
    """A NIfTI label volume (nibabel): 0 around, a ball of 1 with a core of 2, a slab of 3."""
    x, y, z = np.meshgrid(np.arange(16), np.arange(14), np.arange(12), indexing="ij")
    label = np.zeros((16, 14, 12), np.int16)
    r2 = (x - 8) ** 2 + (y - 7) ** 2 + (z - 6) ** 2
    label[r2 < 30] = 1
    label[r2 < 8] = 2
    label[(x < 3) & (z < 8)] = 3
    path = tmp_path / "labels.nii.gz"
    nibabel.save(nibabel.Nifti1Image(label, np.eye(4)), path)
    return path, label


def test_nearest_labels_seen_from_above_are_the_top_label_of_each_column(labels, tmp_path):
    """Parallel projection straight down, clipped at z = 6.2: pixel (w, h) at world (x, y)
    shows the label of the first labelled node from z = 6 down in column (round(x),
    round(y)), in its colour exactly (opacity 1: the first sample is opaque)."""
    path, label = labels
    spec = tmp_path / "labels.json"
    colors = {1: [1, 0, 0], 2: [0, 1, 0], 3: [0, 0, 1]}
    spec.write_text(json.dumps({str(k): {"name": n, "color": colors[k], "opacity": 1.0}
                                for k, n in ((1, "bone"), (2, "muscle"), (3, "fat"))}))
    camera = tmp_path / "down.json"
    camera.write_text(json.dumps({"position": [7.5, 6.5, 40], "focal_point": [7.5, 6.5, 0], "view_up": [0, 1, 0],
                                  "parallel_projection": True, "parallel_scale": 7.0}))
    png = _run(tmp_path, ["render", str(path), "--interpolation", "nearest", "--categories", str(spec),
                          "--camera", str(camera), "--clip-plane", "0,0,6.2,0,0,-1"], "n.png",
               ["--size", "64x56", "--samples", "200"])
    w, h = np.meshgrid(np.arange(64), np.arange(56))
    x = 7.5 + (2 * (w + 0.5) / 64 - 1) * 7.0 * 64 / 56  # DESIGN's parallel rays
    y = 6.5 + (1 - 2 * (h + 0.5) / 56) * 7.0
    inside = (x >= 0) & (x <= 15) & (y >= 0) & (y <= 13)
    i, j = np.clip(np.round(x).astype(int), 0, 15), np.clip(np.round(y).astype(int), 0, 13)
    column = label[i, j, 6::-1]  # from the top: nodes above 6.5 are cut off
    first = np.argmax(column > 0, axis=-1)
    top = np.where(column.max(axis=-1) > 0, column[np.arange(56)[:, None], np.arange(64)[None], first], 0)
    top = np.where(inside, top, 0)
    palette = np.array([[0, 0, 0], [255, 0, 0], [0, 255, 0], [0, 0, 255]])
    np.testing.assert_array_equal(png, palette[top])
    assert set(np.unique(top)) == {0, 1, 2, 3}


def test_linear_interpolation_blends_labels_and_nearest_does_not(labels, tmp_path):
    path, _ = labels
    argv = ["render", str(path), "--categories", "1:bone,2:muscle,3:fat", "--clip-plane", "8,7,6,0,-1,0"]
    def colours(image):
        return {tuple(c) for c in image[..., :3].reshape(-1, 3)}
    opaque = ["--opacity", "0.4:0,0.5:1,3.5:1"]  # label 0 transparent, the others opaque
    nearest = _run(tmp_path, [*argv, *opaque, "--interpolation", "nearest"], "n.png")
    linear = _run(tmp_path, [*argv, *opaque], "l.png")
    from hybridvr.categories import categorical_transfer_function

    _, legend = categorical_transfer_function({1: "bone", 2: "muscle", 3: "fat"})
    allowed = {(0, 0, 0)} | {tuple(int(round(255 * c)) for c in rgb) for _, _, rgb in legend}
    assert colours(nearest) <= allowed and len(colours(nearest)) == 4
    assert nearest.tobytes() != linear.tobytes()


def test_categories_legend_lists_each_label(labels, tmp_path):
    path, _ = labels
    spec = tmp_path / "labels.json"
    spec.write_text(json.dumps({"1": {"name": "bone", "color": "#e0e0a0"}, "2": "muscle",
                                "3": {"name": "fat", "color": [0.9, 0.8, 0.1], "opacity": 0.2}}))
    png = _run(tmp_path, ["render", str(path), "--interpolation", "nearest", "--categories", str(spec),
                          "--legend"], "legend.png", ["--size", "96x96", "--samples", "32"])
    assert png.shape[1] > 96  # the legend's band beside the picture
    band = png[:, 96:].reshape(-1, 3)
    present = {tuple(c) for c in band}
    assert (0xE0, 0xE0, 0xA0) in present and (230, 204, 26) in present
    first_tab10 = tuple(int(round(255 * c)) for c in (0.12156863, 0.46666667, 0.70588235))
    assert first_tab10 in present  # muscle: the first palette colour


def test_categories_legend_inside_keeps_the_size_and_covers_only_the_right_edge(labels, tmp_path):
    """--legend inside with --categories: drawn over the picture's right edge as the colour
    bar is; the picture left of the legend is the one without it, byte for byte."""
    path, _ = labels
    argv = ["render", str(path), "--interpolation", "nearest", "--categories", "1:bone,2:muscle,3:fat"]
    size = ["--size", "200x96", "--samples", "32"]
    plain = _run(tmp_path, argv, "plain.png", size)
    inside = _run(tmp_path, [*argv, "--legend", "inside"], "inside.png", size)
    assert inside.shape == plain.shape == (96, 200, 3)
    changed = np.flatnonzero((inside != plain).any(axis=(0, 2)))
    assert changed.size and changed[0] >= 100  # only the right edge holds the legend
    present = {tuple(c) for c in inside[:, changed[0]:].reshape(-1, 3)}
    tab10 = [(0.12156863, 0.46666667, 0.70588235), (1.0, 0.49803922, 0.05490196), (0.17254902, 0.62745098, 0.17254902)]
    assert {tuple(int(round(255 * c)) for c in rgb) for rgb in tab10} <= present  # a swatch per label


@pytest.mark.parametrize("value,message", [
    ("1:bone,x:fat", "label 'x' is not an integer"),
    ("1:bone,1:fat", "label 1 given twice"),
    ("1:bone,2", "'2' is not LABEL:NAME"),
    ("missing.json", "missing.json: no such file (--categories)"),
])
def test_bad_categories_are_one_line(labels, tmp_path, capsys, value, message):
    path, _ = labels
    assert main(["render", str(path), "--categories", value, *SMALL, "-o", str(tmp_path / "x.png")]) == 2
    _one_line_error(capsys, message)


def test_nearest_for_other_kinds(tmp_path, capsys):
    vtu, _, _ = _hex_vtu(tmp_path)
    cell = _run(tmp_path, ["render", str(vtu), "--field", "label", "--interpolation", "nearest"], "c.npy")
    assert cell.tobytes() == _run(tmp_path, ["render", str(vtu), "--field", "label"], "l.npy").tobytes()
    assert main(["render", str(vtu), "--field", "T", "--interpolation", "nearest", *SMALL,
                 "-o", str(tmp_path / "x.npy")]) == 2
    _one_line_error(capsys, "'T' is a node field of a UnstructuredMesh", "rectilinear grids")
    points = tmp_path / "points.npz"
    from hybridvr.npz import save_npz

    save_npz(points, demo_points(500))
    assert main(["render", str(points), "--interpolation", "nearest", *SMALL, "-o", str(tmp_path / "y.npy")]) == 2
    _one_line_error(capsys, "a PointCloud has no nodes or cells")
    with pytest.raises(SystemExit):  # argparse: render's --interpolation is linear or nearest
        main(["render", str(vtu), "--interpolation", "catmull-rom", *SMALL, "-o", str(tmp_path / "z.npy")])


def test_outline_axes_categories_and_crop_mode_in_a_scene_file(labels, tmp_path):
    path, _ = labels
    scene = tmp_path / "scene.toml"
    scene.write_text(f'file = "{path.name}"\ninterpolation = "nearest"\ncategories = {{ 1 = "bone", 2 = "muscle" }}\n'
                     'outline = true\naxes = true\nlegend = true\ncrop = [0, 12, 0, 13, 0, 11]\n'
                     'crop-mode = "cells"\n')
    from_scene = _run(tmp_path, ["render", "--scene", str(scene)], "scene.png")
    typed = _run(tmp_path, ["render", str(path), "--interpolation", "nearest", "--categories", "1:bone,2:muscle",
                            "--outline", "--axes", "--legend", "--crop", "0,12,0,13,0,11", "--crop-mode", "cells"],
                 "typed.png")
    assert from_scene.tobytes() == typed.tobytes()
    scene.write_text(f'file = "{path.name}"\ncategories = {{ 1 = "bone", x = "fat" }}\n')
    assert main(["render", "--scene", str(scene), *SMALL, "-o", str(tmp_path / "x.png")]) == 2


def test_movie_frames_take_the_clip_planes_crop_and_outline(volume, tmp_path):
    cut = ["--clip-plane", "6.3,0,0,1,0.2,0", "--crop", "0,11,1,9,-1,8", "--crop-mode", "exact", "--outline"]
    assert main(["movie", str(volume), "--orbit", "90", "--frames", "2", *cut, *SMALL,
                 "--output-dir", str(tmp_path / "frames")]) == 0
    # The orbit's first frame has the camera render fits, near/far hugging the box.
    camera = _saved_camera(tmp_path, ["render", str(volume), *cut])
    frame = _run(tmp_path, ["render", str(volume), *cut, "--camera", str(camera)], "f.png")
    with Image.open(tmp_path / "frames" / "frame_00000.png") as image:
        assert np.asarray(image).tobytes() == frame.tobytes()
