"""The hybridvr command: demo (every kind), render of the .npz layout (every kind), samplers,
and one-line errors (the options of issue 5 are in test_cli_options.py)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from _cli import messages
from hybridvr import UnstructuredMesh
from hybridvr.cli import DEMO_KINDS, main
from hybridvr.demo import demo_curvilinear, demo_grid, demo_points, demo_tets
from hybridvr.npz import load_npz, save_npz


@pytest.fixture
def mesh_file(tmp_path):
    d = demo_tets(n=6)
    mesh = UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"], cell_data=d["cell_data"])
    path = tmp_path / "mesh.npz"
    save_npz(path, mesh)
    return path


def test_demo_writes_a_png(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--tets", "3000", "--size", "40x30", "--samples", "32", "-o", str(out), "--stats"]) == 0
    with Image.open(out) as image:
        assert image.size == (40, 30) and image.mode == "RGB"
        assert np.asarray(image).max() > 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["samples_stage1"] + stats["samples_stage3"] > 0


def test_demo_inside_camera_and_transparent(tmp_path):
    out = tmp_path / "inside.png"
    assert main(["demo", "--tets", "3000", "--size", "32x32", "--samples", "24", "--camera", "inside",
                 "--transparent", "-o", str(out)]) == 0
    with Image.open(out) as image:
        assert image.mode == "RGBA"


def test_render_npz_round_trip(mesh_file, tmp_path):
    mesh = load_npz(mesh_file)
    assert mesh.num_cells == 6 * 5**3 and set(mesh.point_data) == {"density"} and set(mesh.cell_data) == {"region"}
    out = tmp_path / "r.npy"
    assert main(["render", str(mesh_file), "--field", "region", "--size", "24x20", "--samples", "16",
                 "--azimuth", "30", "--elevation", "10", "--zoom", "1.5", "-o", str(out)]) == 0
    rgba = np.load(out)
    assert rgba.shape == (20, 24, 4) and rgba[..., 3].max() > 0


@pytest.mark.parametrize("kind", DEMO_KINDS)
def test_every_demo_kind_writes_a_visible_png(kind, tmp_path):
    out = tmp_path / f"{kind}.png"
    extra = ["--tets", "3000"] if kind == "tets" else []
    assert main(["demo", "--kind", kind, *extra, "--size", "40x30", "--samples", "24", "--transparent",
                 "-o", str(out)]) == 0
    with Image.open(out) as image:
        assert image.size == (40, 30) and image.mode == "RGBA"
        rgba = np.asarray(image)
    assert (rgba[..., 3] > 0).mean() > 0.05 and rgba[..., :3].max() > 50, f"{kind}: the picture is nearly blank"


def test_demo_is_deterministic(tmp_path):
    first, second = tmp_path / "a.npy", tmp_path / "b.npy"
    for out in (first, second):
        assert main(["demo", "--kind", "points", "--size", "24x24", "--samples", "16", "-o", str(out)]) == 0
    assert np.load(first).tobytes() == np.load(second).tobytes()


def _saved(kind, folder):
    """A small data set of each .npz kind, saved."""
    if kind == "unstructured":
        d = demo_tets(n=5)
        data = UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"],
                                cell_data=d["cell_data"])
    else:
        data = {"rectilinear": lambda: demo_grid(12), "curvilinear": lambda: demo_curvilinear((6, 12, 6)),
                "points": lambda: demo_points(3000)}[kind]()
    path = folder / f"{kind}.npz"
    save_npz(path, data)
    return path


@pytest.mark.parametrize("kind, options", [
    ("unstructured", []), ("unstructured", ["--sampler", "kernel", "--kernel", "wendland"]),
    ("rectilinear", []), ("rectilinear", ["--sampler", "raster", "--field", "region"]),
    ("rectilinear", ["--sampler", "kernel"]),
    ("curvilinear", []), ("curvilinear", ["--sampler", "kernel", "--kernel", "inverse_square"]),
    ("points", []), ("points", ["--sampler", "kernel", "--kernel", "wendland", "--field", "velocity:magnitude"]),
])
def test_render_every_npz_kind(kind, options, tmp_path):
    out = tmp_path / "r.npy"
    assert main(["render", str(_saved(kind, tmp_path)), *options, "--size", "24x20", "--samples", "16",
                 "-o", str(out)]) == 0
    rgba = np.load(out)
    assert rgba.shape == (20, 24, 4) and rgba[..., 3].max() > 0


@pytest.mark.parametrize("kind", ["rectilinear", "curvilinear", "points"])
def test_simulate_every_npz_kind_matches_serial(kind, tmp_path, capsys):
    path, serial, simulated = _saved(kind, tmp_path), tmp_path / "serial.npy", tmp_path / "sim.npy"
    common = ["--size", "24x20", "--samples", "16"]
    assert main(["render", str(path), *common, "-o", str(serial)]) == 0
    # 7 ranks: more than the curvilinear grid's 5 cell layers, so its pieces are unstructured.
    assert main(["simulate", str(path), "--ranks", "7", *common, "-o", str(simulated)]) == 0
    assert "7 ranks" in capsys.readouterr().err  # the per-rank table
    a, b = np.load(serial), np.load(simulated)
    if kind == "points":  # the ranks' kernel totals are added in another order: rounding only
        np.testing.assert_allclose(a, b, atol=1e-4)
    else:
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("argv, message", [
    (["render", "{unstructured}", "--sampler", "direct"],
     "sampler='direct' samples RectilinearGrid data only, not UnstructuredMesh"),
    (["render", "{curvilinear}", "--sampler", "direct"],
     "sampler='direct' samples RectilinearGrid data only, not CurvilinearGrid"),
    (["render", "{points}", "--sampler", "raster"], "sampler='raster' cannot sample a PointCloud"),
    (["render", "{points}", "--sampler", "direct"], "sampler='direct' samples RectilinearGrid data only"),
    (["demo", "--kind", "hexes", "--sampler", "direct"], "not UnstructuredMesh"),
    (["demo", "--kind", "points", "--sampler", "raster"], "cannot sample a PointCloud"),
    (["demo", "--kind", "grid", "--tets", "1000"], "--tets 1000: applies to --kind tets only, not --kind grid"),
])
def test_bad_sampler_or_kind_is_one_line_and_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    files = {kind: str(_saved(kind, tmp_path)) for kind in ("unstructured", "curvilinear", "points")
             if "{" + kind + "}" in argv}
    argv = [a.format(**files) if a.startswith("{") else a for a in argv] + ["--size", "8x8", "--samples", "4"]
    assert main(argv) == 2
    err = messages(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("hybridvr: error:") and message in err[0], err
    assert not (tmp_path / "demo.png").exists()


@pytest.mark.parametrize("option", [["--sampler", "bogus"], ["--kernel", "gauss"], ["--kind", "voxels"]])
def test_unknown_choices_are_usage_errors(option, capsys):
    with pytest.raises(SystemExit) as info:
        main(["demo", *option])
    assert info.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_camera_json(mesh_file, tmp_path):
    from hybridvr import Camera

    camera_file = tmp_path / "camera.json"
    camera_file.write_text(json.dumps(Camera((4, 0, 0), (0, 0, 0)).to_dict()))
    assert main(["render", str(mesh_file), "--camera", str(camera_file), "--size", "16x16", "--samples", "8",
                 "-o", str(tmp_path / "c.png")]) == 0


@pytest.mark.parametrize("argv, message", [
    (["render", "missing.npz"], "missing.npz: no such file"),
    (["render", "{mesh}", "--field", "nope"], "field 'nope' not found"),
    (["render", "{mesh}", "-o", "/no/such/folder/x.png"], "folder /no/such/folder does not exist"),
    (["render", "{mesh}", "--samples", "0"], "samples = 0"),
    (["render", "{mesh}", "--size", "0x10"], "--size '0x10': expected WIDTHxHEIGHT of positive integers"),
    (["render", "{mesh}", "--zoom", "-1"], "factor"),
    (["render", "{mesh}", "--camera", "nowhere.json"], "--camera nowhere.json"),
])
def test_errors_print_one_line_and_exit_nonzero(argv, message, mesh_file, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("{mesh}", str(mesh_file)) for a in argv]
    assert main(argv) == 2
    err = messages(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("hybridvr: error:") and message in err[0], err


def test_bad_file_content_is_a_read_error(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    assert main(["render", str(bad)]) == 2
    err = messages(capsys.readouterr().err)  # hybridvr.load's message, naming the file
    assert len(err) == 1 and "bad.npz: not an .npz archive" in err[0], err


def test_entry_point_help():
    result = subprocess.run([sys.executable, "-m", "hybridvr.cli", "demo", "--help"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0 and "--samples" in result.stdout
    for option in ("--kind", "--sampler", "--kernel", "curvilinear", "inverse_square"):
        assert option in result.stdout


def test_simulate_prints_the_rank_table_and_writes_the_serial_image(tmp_path, capsys, mesh_file):
    serial, simulated = tmp_path / "serial.npy", tmp_path / "sim.npy"
    common = ["--size", "32x24", "--samples", "24"]
    assert main(["render", str(mesh_file), *common, "-o", str(serial)]) == 0
    assert main(["simulate", str(mesh_file), "--ranks", "5", *common, "-o", str(simulated)]) == 0
    captured = capsys.readouterr()
    err = captured.err  # the per-rank table: stdout stays for --stats JSON
    assert "5 ranks" in err and "post-exchange" in err and "samples received" in err and not captured.out
    assert np.load(serial).tobytes() == np.load(simulated).tobytes()
    assert main(["simulate", "--ranks", "0", *common, "-o", str(simulated)]) == 2


def test_render_under_mpiexec(mpiexec, tmp_path, mesh_file):
    serial, parallel = tmp_path / "serial.npy", tmp_path / "parallel.npy"
    common = ["--size", "32x24", "--samples", "24"]
    assert main(["render", str(mesh_file), *common, "-o", str(serial)]) == 0
    result = subprocess.run([mpiexec, "-n", "3", sys.executable, "-m", "hybridvr.cli", "render", str(mesh_file),
                             *common, "-o", str(parallel), "--stats"], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr
    assert "3 ranks" in result.stderr and len(json.loads(result.stdout)["ranks"]) == 3  # the table; the JSON alone
    assert np.load(serial).tobytes() == np.load(parallel).tobytes()


def test_render_under_mpiexec_reads_per_rank_with_global_ranges_and_bounds(mpiexec, tmp_path):
    # Each rank memory-maps only its block of the volume; the opacity percentages and the
    # fitted camera must still come from the whole data set (reduced over the ranks).
    x, y, z = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 2, 10), np.linspace(0, 1, 11), indexing="ij")
    volume = tmp_path / "rho.npy"
    np.save(volume, (1.0 + x + y * z).astype(np.float32))
    serial, parallel = tmp_path / "serial.npy", tmp_path / "parallel.npy"
    common = ["--size", "32x24", "--samples", "24", "--opacity", "20%:0,80%:0.9", "--scale", "log"]
    assert main(["render", str(volume), *common, "-o", str(serial)]) == 0
    result = subprocess.run([mpiexec, "-n", "3", sys.executable, "-m", "hybridvr.cli", "render", str(volume),
                             *common, "-o", str(parallel), "--stats"], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr
    assert np.load(serial).tobytes() == np.load(parallel).tobytes()


def test_no_clobber_refuses_before_rendering_and_keeps_the_file(tmp_path, capsys):
    out = tmp_path / "keep.png"
    out.write_bytes(b"precious")
    argv = ["demo", "--tets", "3000", "--size", "16x16", "--samples", "8", "-o", str(out)]
    assert main([*argv, "--no-clobber"]) == 2
    err = capsys.readouterr().err
    assert "file exists (refusing to overwrite)" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == b"precious"
    assert main(argv) == 0 and out.read_bytes() != b"precious"  # without it, replaced


def test_max_memory_option(tmp_path, capsys):
    out = tmp_path / "m.png"
    assert main(["demo", "--tets", "3000", "--size", "24x24", "--samples", "16", "--max-memory", "1MB",
                 "-o", str(out), "--stats"]) == 0
    assert '"stage1_threshold"' in capsys.readouterr().out
    assert main(["demo", "--size", "8x8", "--samples", "8", "--max-memory", "lots", "-o", str(out)]) == 2
    assert "max_memory = 'lots'" in capsys.readouterr().err


def test_save_without_overwrite_never_replaces(tmp_path):
    from hybridvr.errors import OutputError
    from hybridvr.demo import demo_tets
    import hybridvr

    d = demo_tets(n=3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    result = hybridvr.render(mesh, width=8, height=8, samples=8)
    path = tmp_path / "a.npy"
    result.save(path, overwrite=False)
    before = path.read_bytes()
    with pytest.raises(OutputError, match="file exists"):
        result.save(path, overwrite=False)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["a.npy"]  # no temp left
