"""Movies (issue 5, item 4): orbit and key-frame camera paths, render_movie (numbered PNGs,
resumable), write_mp4, and `hybridvr movie`. Renders are tiny (at most 32 x 32 x 32)."""

import doctest
import json
import os
import sys

import imageio.v2 as imageio
import imageio_ffmpeg  # noqa: F401 (the test extra; imageio's mp4 writer needs it)
import numpy as np
import pytest
from PIL import Image

import hybridvr
from hybridvr import Camera, movie
from hybridvr.cli import main
from hybridvr.demo import demo_tets
from hybridvr.errors import InvalidCameraError, InvalidParameterError, MissingDependencyError, OutputError

SMALL = ["--size", "24x20", "--samples", "16"]
RENDER = {"width": 24, "height": 20, "samples": 16}


@pytest.fixture
def mesh():
    d = demo_tets(n=5)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


@pytest.fixture
def grid_file(tmp_path):
    x, y, z = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 10), np.linspace(0, 1, 11), indexing="ij")
    rho = (0.05 + np.exp(-8 * ((x - 0.5) ** 2 + (y - 0.5) ** 2 + (z - 0.5) ** 2))).astype(np.float32)
    path = tmp_path / "rho.npy"
    np.save(path, rho)
    return path


def _one_line_error(capsys, *fragments):
    err = [line for line in capsys.readouterr().err.strip().splitlines()
           if not line.startswith(("wrote ", "frame "))]
    assert len(err) == 1 and err[0].startswith("hybridvr: error:"), err
    for fragment in fragments:
        assert fragment in err[0], err
    return err[0]


def _pngs(folder):
    return sorted(p.name for p in folder.glob("*.png"))


def test_docstring_examples():
    failures, attempted = doctest.testmod(movie, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert failures == 0 and attempted > 0


# ---------------------------------------------------------------------------------------------
# Orbits


def test_orbit_is_deterministic_and_leaves_the_camera_alone():
    start = Camera.fit((0, 2, 0, 1, 0, 1), direction=(1, -0.5, -0.3))
    before = start.to_dict()
    a = [c.to_dict() for c in movie.orbit_cameras(start, 7, 250)]
    b = [c.to_dict() for c in movie.orbit_cameras(start, 7, 250)]
    assert a == b and start.to_dict() == before and a[0] == before
    for c in movie.orbit_cameras(start, 7, 250):
        assert np.isclose(c.distance, start.distance, rtol=1e-13)
        np.testing.assert_array_equal(c.focal_point, start.focal_point)
        np.testing.assert_array_equal(c.view_up, start.view_up)  # azimuth: the view up stays
    # frame i is turned i * degrees / frames from the start, like Camera.azimuth
    third = start.copy().azimuth(3 * 250 / 7)
    np.testing.assert_allclose(movie.orbit_cameras(start, 7, 250)[3].position, third.position, rtol=0, atol=1e-12)


def test_orbit_of_360_degrees_returns_to_the_start():
    start = Camera((3.0, -1.0, 2.0), (0.5, 0.25, 0.0), view_up=(0, 0, 1))
    cameras = movie.orbit_cameras(start, 8, 360)
    positions = np.array([c.position for c in cameras])
    assert len({tuple(p) for p in positions}) == 8  # 8 distinct frames, 45 degrees apart
    # the frame after the last is the first: one more step of 45 degrees
    np.testing.assert_allclose(cameras[-1].copy().azimuth(45).position, start.position, rtol=0, atol=1e-12)
    # with the end point, the last frame is the start exactly
    closed = movie.orbit_cameras(start, 9, 360, endpoint=True)
    assert closed[-1].to_dict() == start.to_dict()
    np.testing.assert_allclose(closed[4].position, cameras[4].position, rtol=0, atol=1e-12)


def test_orbit_about_another_axis_turns_the_view_up():
    start = Camera((0, -5, 0), (0, 0, 0), view_up=(0, 0, 1))
    half = movie.orbit_cameras(start, 2, 360, axis="x")[1]  # 180 degrees about x
    np.testing.assert_allclose(half.position, [0, 5, 0], atol=1e-12)
    np.testing.assert_allclose(half.view_up, [0, 0, -1], atol=1e-12)
    tilted = movie.orbit_cameras(start, 4, 360, axis=np.array([0, 0, 2]))
    np.testing.assert_allclose(tilted[1].position, [5, 0, 0], atol=1e-12)


@pytest.mark.parametrize("args, message", [
    ((0,), "frames = 0, expected an integer >= 1"),
    ((2.5,), "frames = 2.5"),
    ((3, float("nan")), "degrees = nan, expected a finite number"),
    ((3, 90, "w"), "axis = 'w'"),
    ((3, 90, (0, 0, 0)), "not all zero"),
])
def test_bad_orbits(args, message):
    with pytest.raises(InvalidParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        movie.orbit_cameras(Camera((0, -5, 0), (0, 0, 0)), *args)


# ---------------------------------------------------------------------------------------------
# Key-frame paths

KEYS = [
    {"position": [0.0, -6.0, 1.0], "focal_point": [0.0, 0.0, 0.0], "view_up": [0.0, 0.0, 1.0], "view_angle": 30.0,
     "t": 0.0},
    {"position": [2.0, -2.0, 0.5], "focal_point": [0.0, 0.5, 0.0], "view_up": [0.0, 0.6, 0.8], "view_angle": 40.0,
     "t": 0.7},
    {"position": [0.1, 0.2, 0.1], "focal_point": [-1.0, 1.0, -0.5], "view_up": [1.0, 0.0, 0.0], "view_angle": 60.0,
     "t": 2.0},
]


@pytest.mark.parametrize("interpolation", ["linear", "catmull-rom"])
def test_path_hits_the_key_frames_exactly_at_their_times(interpolation):
    cameras = movie.path_cameras(KEYS, 21, interpolation=interpolation)  # times 0, 0.1, ..., 2.0
    assert len(cameras) == 21
    for index, key in zip((0, 7, 20), KEYS):
        expected = Camera.from_dict({k: v for k, v in key.items() if k != "t"}).to_dict()
        assert cameras[index].to_dict() == expected, index  # bit for bit, 0.7 = 7 * 2.0 / 20 or not
    assert movie.path_cameras(KEYS, 1)[0].to_dict() == cameras[0].to_dict()


def test_linear_path_between_key_frames():
    cameras = movie.path_cameras(KEYS, 21)
    s = 0.5 / 0.7  # t = 0.5 between the first two key frames
    np.testing.assert_allclose(cameras[5].position, (1 - s) * np.array(KEYS[0]["position"])
                               + s * np.array(KEYS[1]["position"]), rtol=1e-12)
    np.testing.assert_allclose(cameras[5].focal_point, [0, s * 0.5, 0], atol=1e-12)
    assert np.isclose(cameras[5].view_angle, 30 + s * 10)
    up = (1 - s) * np.array([0, 0, 1.0]) + s * np.array([0, 0.6, 0.8])  # normalized lerp of unit ups
    np.testing.assert_allclose(cameras[5].view_up, up / np.linalg.norm(up), rtol=1e-12)
    assert np.isclose(np.linalg.norm(cameras[5].view_up), 1.0)


def test_key_frames_without_times_are_evenly_spaced_and_catmull_rom_is_smooth():
    keys = [{k: v for k, v in key.items() if k != "t"} for key in KEYS]
    linear = movie.path_cameras(keys, 5)  # times 0, 0.25, 0.5, 0.75, 1: key frames at 0, 0.5, 1
    assert linear[2].to_dict() == Camera.from_dict(keys[1]).to_dict()
    smooth = movie.path_cameras(keys, 5, interpolation="catmull-rom")
    assert smooth[2].to_dict() == linear[2].to_dict()
    assert not np.allclose(smooth[1].position, linear[1].position)
    # the spline's velocity is continuous at the middle key frame: the steps either side differ
    # by O(step^2) (curvature), the straight lines' by O(step) (a kink)
    def kink(interpolation):
        p = np.array([c.position for c in movie.path_cameras(keys, 201, interpolation=interpolation)])
        return np.abs((p[101] - p[100]) - (p[100] - p[99])).max()
    assert kink("catmull-rom") < 0.05 * kink("linear")


@pytest.mark.parametrize("keys, error, message", [
    (KEYS[:1], InvalidParameterError, "keyframes: 1 key frame(s), expected at least 2"),
    ([KEYS[0], {"position": [1, 1, 1]}], InvalidParameterError, "keyframes[1]: data = "),
    ([KEYS[0], {k: v for k, v in KEYS[1].items() if k != "t"}], InvalidParameterError, "keyframes[1]: no \"t\""),
    ([KEYS[1], KEYS[0]], InvalidParameterError, "keyframes[1]: t = 0.0 after t = 0.7"),
    ([KEYS[0], dict(KEYS[1], t="late")], InvalidParameterError, "keyframes[1]: t = 'late'"),
    ([KEYS[0], dict(KEYS[1], view_angle=200)], InvalidCameraError, "keyframes[1]: view_angle = 200.0"),
    ("path.json", InvalidParameterError, "keyframes: str, expected a list"),
    ([{"position": [0, -5, 0], "focal_point": [0, 0, 0], "view_up": [0, 0, 1]},
      {"position": [0, -5, 0], "focal_point": [0, 0, 0], "view_up": [0, 0, -1]}], InvalidCameraError,
     "are opposite, their interpolation is zero"),
    ([{"position": [0, -5, 0], "focal_point": [0, 0, 0], "view_up": [0, 0, 1]},
      {"position": [0, -5, 0], "focal_point": [0, -5, 5], "view_up": [0, 1, 0]}], InvalidCameraError,
     "frame 1 (t = 0.5, between keyframes[0] and keyframes[1]): view_up"),
])
def test_bad_paths(keys, error, message):
    with pytest.raises(error) as info:
        movie.path_cameras(keys, 3)
    assert message in str(info.value)


# ---------------------------------------------------------------------------------------------
# render_movie


def _counting(monkeypatch):
    calls = []

    def counted(*args, **kwargs):
        calls.append(kwargs["camera"])
        return hybridvr.render(*args, **kwargs)
    monkeypatch.setattr(movie, "render", counted)
    return calls


def test_render_movie_writes_numbered_pngs_and_resumes(mesh, tmp_path, monkeypatch):
    calls = _counting(monkeypatch)
    cameras = movie.orbit_cameras(Camera.fit(mesh.bounds), 3, 120)
    folder = tmp_path / "out" / "frames"  # created with its parents
    seen = []
    paths = movie.render_movie(mesh, "density", cameras, folder, progress=lambda *a: seen.append(a), **RENDER)
    assert [p.name for p in paths] == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    assert _pngs(folder) == [p.name for p in paths] and len(calls) == 3
    assert [(i, n, p, r is not None) for i, n, p, r in seen] == [(i, 3, paths[i], True) for i in range(3)]
    for path, camera in zip(paths, cameras):  # each frame is the render of its camera
        with Image.open(path) as image:
            assert image.size == (24, 20) and image.mode == "RGB"
            assert np.asarray(image).tobytes() == hybridvr.render(mesh, "density", camera=camera,
                                                                  **RENDER).image().tobytes()
    stamps = {p: os.stat(p).st_mtime_ns for p in paths}
    paths[1].unlink()
    seen.clear()
    again = movie.render_movie(mesh, "density", cameras, folder, progress=lambda *a: seen.append(a), **RENDER)
    assert again == paths and len(calls) == 4 and calls[-1] is cameras[1]  # only the missing frame
    assert [r is None for *_, r in seen] == [True, False, True]
    assert all(os.stat(p).st_mtime_ns == stamps[p] for p in (paths[0], paths[2]))
    movie.render_movie(mesh, "density", cameras, folder, resume=False, **RENDER)
    assert len(calls) == 7  # every frame again
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_every_frame_has_the_same_transfer_function_and_ranges(mesh, tmp_path, monkeypatch):
    """The colour ranges are the whole data's: a camera inside the data (seeing part of it)
    gets the same ranges, tables and unit distance as one outside."""
    tf = hybridvr.TransferFunction(colormap="inferno")
    calls = _counting(monkeypatch)
    ranges = []
    original = hybridvr.TransferFunction.tables

    def recording(self, *args, **kwargs):
        assert self is tf
        ranges.append(args)
        return original(self, *args, **kwargs)
    monkeypatch.setattr(hybridvr.TransferFunction, "tables", recording)
    outside = Camera.fit(mesh.bounds)
    cameras = [outside, Camera.inside(mesh.bounds), Camera((0.2, 0.1, 0.0), (1.0, 1.0, 1.0))]
    movie.render_movie(mesh, "density", cameras, tmp_path, transfer_function=tf, **RENDER)
    assert len(calls) == 3 and len(ranges) == 3 and ranges[0] == ranges[1] == ranges[2]
    lo, hi = mesh.field("density").finite_range()
    assert ranges[0] == ((lo, hi), (lo, hi))


def test_fly_through_from_outside_into_the_data(mesh, tmp_path):
    outside = Camera.fit(mesh.bounds)
    keys = [dict(outside.to_dict(), t=0), {"position": [0.1, 0.05, 0.0], "focal_point": [-1.0, -1.0, -1.0], "t": 1},
            {"position": [-0.3, -0.3, -0.3], "focal_point": [-1.0, -1.2, -1.0], "view_up": [0, 0, 1], "t": 2}]
    cameras = movie.path_cameras(keys, 6, interpolation="catmull-rom")
    lo, hi = np.array(mesh.bounds[0::2]), np.array(mesh.bounds[1::2])
    inside = [bool(np.all((c.position > lo) & (c.position < hi))) for c in cameras]
    assert not inside[0] and inside[-1] and sum(inside) >= 2
    paths = movie.render_movie(mesh, "density", cameras, tmp_path / "fly", width=24, height=24, samples=24)
    assert len(paths) == 6
    for path in paths:
        with Image.open(path) as image:
            assert np.asarray(image).max() > 0  # from inside too, the data in front is drawn


def test_render_movie_errors(mesh, tmp_path):
    cameras = [Camera.fit(mesh.bounds)]
    with pytest.raises(InvalidParameterError, match="pattern = 'frame.png'"):
        movie.render_movie(mesh, "density", cameras, tmp_path, pattern="frame.png", **RENDER)
    with pytest.raises(InvalidParameterError, match="pattern = 'frame_{}.jpg'"):
        movie.render_movie(mesh, "density", cameras, tmp_path, pattern="frame_{}.jpg", **RENDER)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="is a file, expected a folder"):
        movie.render_movie(mesh, "density", cameras, tmp_path / "file", **RENDER)
    with pytest.raises(InvalidParameterError, match=r"cameras\[1\]: dict"):
        movie.render_movie(mesh, "density", [cameras[0], {}], tmp_path, **RENDER)
    away = Camera((5, 5, 5), (10, 10, 10))  # looks away from the data
    with pytest.raises(InvalidCameraError, match=r"frame 1 \(.*frame_00001.png\): .*looks away from the data"):
        movie.render_movie(mesh, "density", [cameras[0], away], tmp_path / "away", **RENDER)
    assert _pngs(tmp_path / "away") == ["frame_00000.png"]  # what was rendered stays, for resuming


def test_manifest_refuses_to_resume_another_movie(mesh, tmp_path, monkeypatch):
    calls = _counting(monkeypatch)
    cameras = movie.orbit_cameras(Camera.fit(mesh.bounds), 2, 90)
    movie.render_movie(mesh, "density", cameras, tmp_path, manifest={"samples": 16}, **RENDER)
    assert json.loads((tmp_path / movie.MANIFEST).read_text()) == {"samples": 16}
    movie.render_movie(mesh, "density", cameras, tmp_path, manifest={"samples": 16}, **RENDER)
    assert len(calls) == 2
    with pytest.raises(OutputError, match="its frames are of another movie .movie.json differs in samples"):
        movie.render_movie(mesh, "density", cameras, tmp_path, manifest={"samples": 8}, **RENDER)
    movie.render_movie(mesh, "density", cameras, tmp_path, manifest={"samples": 8}, resume=False, **RENDER)
    assert json.loads((tmp_path / movie.MANIFEST).read_text()) == {"samples": 8} and len(calls) == 4


# ---------------------------------------------------------------------------------------------
# MP4


def _frames(folder, sizes, mode="RGB"):
    folder.mkdir(exist_ok=True)
    paths = []
    for i, (w, h) in enumerate(sizes):
        value = (40 * i) % 256
        image = np.full((h, w, len(mode)), value, np.uint8)
        path = folder / f"f{i}.png"
        Image.fromarray(image, mode=mode).save(path)
        paths.append(path)
    return paths


def test_write_mp4(tmp_path):
    paths = _frames(tmp_path / "f", [(23, 17)] * 5)  # odd: padded to 24 x 18 for H.264
    out = movie.write_mp4(paths, tmp_path / "m.mp4", fps=10)
    assert out == tmp_path / "m.mp4" and out.stat().st_size > 0
    reader = imageio.get_reader(out)
    try:
        assert reader.count_frames() == 5 and tuple(reader.get_meta_data()["size"]) == (24, 18)
        assert np.isclose(reader.get_meta_data()["fps"], 10)
    finally:
        reader.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "m.mp4"]  # no temporary file left
    mixed = _frames(tmp_path / "g", [(24, 18), (24, 20)])
    with pytest.raises(InvalidParameterError, match="24x20 pixels, expected 24x18"):
        movie.write_mp4(mixed, tmp_path / "bad.mp4")
    assert not (tmp_path / "bad.mp4").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["f", "g", "m.mp4"]
    with pytest.raises(InvalidParameterError, match="fps = 0"):
        movie.write_mp4(paths, tmp_path / "z.mp4", fps=0)
    with pytest.raises(InvalidParameterError, match="no frames"):
        movie.write_mp4([], tmp_path / "z.mp4")


def test_write_mp4_without_imageio(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio", None)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.raises(MissingDependencyError, match=r'pip install "hybridvr\[movie\]"'):
        movie.write_mp4(_frames(tmp_path / "f", [(8, 8)]), tmp_path / "m.mp4")


# ---------------------------------------------------------------------------------------------
# hybridvr movie


def test_cli_orbit_writes_the_frames_and_resumes(grid_file, tmp_path, capsys):
    out = tmp_path / "frames"
    argv = ["movie", str(grid_file), "--orbit", "90", "--frames", "3", *SMALL, "--output-dir", str(out)]
    assert main(argv) == 0
    assert _pngs(out) == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    err = capsys.readouterr().err.splitlines()
    assert [line.split(":")[0] for line in err[:3]] == ["frame 1/3", "frame 2/3", "frame 3/3"]
    assert err[3].startswith(f"wrote 3 frames to {out} (24x20; 3 rendered, 0 already there")
    # the first frame is the render command's picture; the last is turned by 2 * 90 / 3 degrees
    assert main(["render", str(grid_file), *SMALL, "-o", str(tmp_path / "r.png")]) == 0
    assert main(["render", str(grid_file), *SMALL, "--azimuth", "60", "-o", str(tmp_path / "a.png")]) == 0
    capsys.readouterr()
    with Image.open(out / "frame_00000.png") as first, Image.open(tmp_path / "r.png") as still:
        assert np.asarray(first).tobytes() == np.asarray(still).tobytes()
    with Image.open(out / "frame_00002.png") as last, Image.open(tmp_path / "a.png") as turned:
        assert np.abs(np.asarray(last).astype(int) - np.asarray(turned)).max() <= 1
    (out / "frame_00001.png").unlink()
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "frame 1/3: " in err and "(already there)" in err and "1 rendered, 2 already there" in err
    assert main([*argv, "--no-resume"]) == 0
    assert "3 rendered, 0 already there" in capsys.readouterr().err
    # other settings into the same folder: refused, one line
    assert main([*argv, "--colormap", "inferno"]) == 2
    _one_line_error(capsys, "its frames are of another movie", "settings.colormap", "--no-resume")


def test_cli_path_file_and_demo_data(tmp_path, capsys):
    outside = Camera.fit((-1, 1, -1, 1, -1, 1))
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"frames": 4, "interpolation": "catmull-rom", "keyframes": [
        outside.to_dict(), {"position": [0.2, 0.1, 0.0], "focal_point": [-1, -1, -1], "view_angle": 50}]}))
    out = tmp_path / "fly"
    assert main(["movie", "--demo", "grid", "--path", str(path), *SMALL, "--output-dir", str(out)]) == 0
    assert len(_pngs(out)) == 4
    assert main(["movie", "--demo", "grid", "--path", str(path), "--frames", "2", *SMALL,
                 "--output-dir", str(tmp_path / "two")]) == 0
    assert len(_pngs(tmp_path / "two")) == 2
    # --orbit without --frames: one frame per 3 degrees
    assert main(["movie", "--demo", "grid", "--orbit", "-9", *SMALL, "--output-dir", str(tmp_path / "nine")]) == 0
    assert len(_pngs(tmp_path / "nine")) == 3
    # no FILE: the demo tets (as simulate does)
    assert main(["movie", "--tets", "3000", "--orbit", "30", "--frames", "2", *SMALL,
                 "--output-dir", str(tmp_path / "tets")]) == 0
    assert len(_pngs(tmp_path / "tets")) == 2
    capsys.readouterr()


def test_cli_mp4(grid_file, tmp_path, capsys):
    out = tmp_path / "m.mp4"
    assert main(["movie", str(grid_file), "--orbit", "360", "--frames", "3", *SMALL, "--output-dir",
                 str(tmp_path / "f"), "--mp4", str(out), "--fps", "12"]) == 0
    assert f"wrote {out} (3 frames at 12 fps)" in capsys.readouterr().err
    reader = imageio.get_reader(out)
    try:
        assert reader.count_frames() == 3 and tuple(reader.get_meta_data()["size"]) == (24, 20)
    finally:
        reader.close()


def test_cli_mp4_without_imageio_fails_before_rendering(grid_file, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio", None)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    assert main(["movie", str(grid_file), "--orbit", "90", "--frames", "2", *SMALL, "--output-dir",
                 str(tmp_path / "f"), "--mp4", str(tmp_path / "m.mp4")]) == 2
    _one_line_error(capsys, "needs the imageio and imageio-ffmpeg packages", 'pip install "hybridvr[movie]"')
    assert not (tmp_path / "f").exists()


def _path_file(tmp_path, content, name="path.json"):
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(path)


@pytest.mark.parametrize("option, message", [
    ([], "movie: give --orbit DEGREES (turn about the data) or --path PATH.json"),
    (["--frames", "3"], "movie: give --orbit DEGREES"),
    (["--orbit", "90", "--path", "p.json"], "movie: --orbit and --path both given"),
    (["--orbit", "90", "--frames", "0"], "--frames '0': expected an integer >= 1"),
    (["--orbit", "many"], "--orbit 'many': expected a number"),
    (["--orbit", "90", "--axis", "w"], "--axis 'w': expected one of view_up, x, y, z"),
    (["--orbit", "90", "--interpolation", "linear"], "--interpolation: applies to --path only"),
    (["--orbit", "90", "--fps", "0"], "--fps '0': expected a finite number > 0"),
    (["--orbit", "90", "--mp4", "movie.avi"], "movie.avi: expected a file name ending in .mp4"),
    (["--orbit", "90", "--mp4", "/no/such/folder/m.mp4"], "folder /no/such/folder does not exist"),
    (["--orbit", "90", "--demo", "grid"], "--demo grid: give a FILE or --demo, not both"),
    (["--orbit", "90", "--tets", "100"], "--tets 100: applies to the demo data only"),
    (["--path", "missing.json"], "missing.json: no such file"),
    (["--path", ("bad.json", "{not json")], "bad.json: not valid JSON"),
    (["--path", ("obj.json", {"frames": 3})], "obj.json: expected a JSON list of camera key frames"),
    (["--path", ("key.json", {"keyframes": [], "fps": 3})], "key.json: unknown key 'fps'"),
    (["--path", ("n.json", {"keyframes": [], "frames": 0})], "n.json: \"frames\" = 0: expected an integer >= 1"),
    (["--path", ("one.json", [{"position": [9, 0, 0], "focal_point": [0, 0, 0]}])],
     "one.json: keyframes: 1 key frame(s), expected at least 2"),
    (["--path", ("k.json", [{"position": [9, 0, 0], "focal_point": [0, 0, 0]}, {"position": [1, 2, 3]}])],
     "k.json: keyframes[1]: data = "),
    (["--path", ("p.json", [])], "p.json: keyframes: 0 key frame(s)"),
    (["--path", ("q.json", []), "--azimuth", "30"], "--azimuth: applies to --orbit only"),
])
def test_cli_errors_are_one_line_and_exit_2(option, message, grid_file, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    option = [_path_file(tmp_path, o[1], o[0]) if isinstance(o, tuple) else o for o in option]
    argv = ["movie", str(grid_file), *SMALL, *option, "--output-dir", str(tmp_path / "frames")]
    assert main(argv) == 2
    _one_line_error(capsys, message)
    assert not (tmp_path / "frames").exists() or not _pngs(tmp_path / "frames")


def test_cli_demo_errors(tmp_path, capsys):
    assert main(["movie", "--demo", "cubes", "--orbit", "90", *SMALL, "--output-dir", str(tmp_path)]) == 2
    _one_line_error(capsys, "--demo 'cubes': expected one of tets, hexes, grid, curvilinear, points")
    assert main(["movie", "--demo", "grid", "--tets", "9", "--orbit", "9", *SMALL, "--output-dir", str(tmp_path)]) == 2
    _one_line_error(capsys, "--tets 9: applies to the tets demo only, not --demo grid")


def test_cli_negative_orbit_and_help():
    from hybridvr import cli

    assert cli._join_signed_values(["movie", "--orbit", "-90"]) == ["movie", "--orbit=-90"]
    text = cli.build_parser()._subparsers._group_actions[0].choices["movie"].format_help()
    for option in ("--orbit", "--path", "--frames", "--output-dir", "--mp4", "--fps", "--no-resume", "--demo",
                   "--colormap", "--opacity", "--range", "--scale", "--size", "--samples", "--sampler", "--crop"):
        assert option in text, option
    options = {o for a in cli.build_parser().subparser_actions["movie"] for o in a.option_strings}
    assert {"--save-camera", "--legend", "--no-clobber", "--stats", "--output", "-o"}.isdisjoint(options)
