"""The memory estimates of issue 18, against measured peaks: ``hybridvr info``'s estimate
of a render's peak is within 2x of the peak resident memory (``ru_maxrss``, from
``os.wait4``) of ``hybridvr render`` at the same size; and ``render`` refuses to start,
in one line, when its estimate (the same function) exceeds the memory available."""

import os
import re
import subprocess
import sys

import meshio
import numpy as np
import pytest

from _cli import hybridvr, messages
from hybridvr.cli import main


def _peak_of(*argv):
    """(exit code, peak resident bytes, stderr) of ``hybridvr ARGV...`` run in a subprocess."""
    env = {**os.environ, "SKBUILD_EDITABLE_VERBOSE": "0", "OMP_NUM_THREADS": "2"}
    process = subprocess.Popen([sys.executable, "-m", "hybridvr.cli", *map(str, argv)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, env=env, text=True)
    err = process.stderr.read()
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return process.returncode, usage.ru_maxrss * 1024, err  # kB on Linux


_UNITS = {"B": 1, "kB": 1e3, "MB": 1e6, "GB": 1e9}


def _info_peak(*argv):
    result = hybridvr("info", *argv)
    assert result.returncode == 0, result.stderr
    number, unit = re.search(r"peak: about ([\d.]+) (B|kB|MB|GB)", result.stdout).groups()
    return float(number) * _UNITS[unit]


def _grid(folder):
    x, y, z = np.meshgrid(*(np.linspace(-1, 1, 64),) * 3, indexing="ij")
    path = folder / "rho.npy"
    np.save(path, np.exp(-3 * (x**2 + y**2 + z**2)).astype(np.float32))
    return path


def _tets(folder, n=36):
    """n^3 hexahedra of the unit cube, 6 tets each (about 280 K tets), written by meshio as .vtu."""
    axis = np.linspace(0, 1, n + 1)
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    i, j, k = (a.ravel() for a in np.meshgrid(*(np.arange(n),) * 3, indexing="ij"))

    def node(di, dj, dk):
        return ((i + di) * (n + 1) + (j + dj)) * (n + 1) + (k + dk)

    c = [node(0, 0, 0), node(1, 0, 0), node(1, 1, 0), node(0, 1, 0), node(0, 0, 1), node(1, 0, 1), node(1, 1, 1),
         node(0, 1, 1)]
    split = [(0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)]
    tets = np.concatenate([np.stack([c[a], c[b], c[d], c[e]], axis=1) for a, b, d, e in split])
    values = np.exp(-4 * ((points - 0.5) ** 2).sum(axis=1))
    path = folder / "tets.vtu"
    meshio.write(path, meshio.Mesh(points, [("tetra", tets)], point_data={"T": values}))
    return path


def _points(folder):
    from hybridvr import PointCloud
    from hybridvr.npz import save_npz

    rng = np.random.default_rng(5)
    positions = rng.normal(size=(200_000, 3))
    path = folder / "cloud.npz"
    save_npz(path, PointCloud(positions, {"m": np.exp(-(positions**2).sum(axis=1))}, radius=0.05))
    return path


@pytest.mark.parametrize("make, size, samples", [
    (_grid, "1024x1024", 40),  # the picture dominates
    (_tets, "160x120", 60),    # the mesh's per-cell arrays dominate
    (_points, "400x400", 40),  # a point cloud
], ids=["grid-picture", "tets-cells", "points"])
def test_infos_estimate_is_within_2x_of_the_measured_peak(tmp_path, make, size, samples):
    path = make(tmp_path)
    estimate = _info_peak(path, "--size", size, "--samples", samples)
    code, peak, err = _peak_of("render", path, "--size", size, "--samples", samples, "-q", "-o", tmp_path / "a.png")
    assert code == 0, err
    assert 0.5 <= estimate / peak <= 2.0, f"estimate {estimate / 1e6:.0f} MB, measured peak {peak / 1e6:.0f} MB"


def test_render_refuses_in_one_line_when_its_estimate_exceeds_max_memory(tmp_path):
    path = _grid(tmp_path)
    result = hybridvr("render", path, "--size", "6000x6000", "--samples", "10", "--max-memory", "1GB", "-o",
                      tmp_path / "a.png")
    assert result.returncode == 2
    [line] = messages(result.stderr)
    assert line.startswith("hybridvr: error: --size 6000x6000 --samples 10: the render needs about 4.")
    assert "(4.32 GB for the picture), more than the 1 GB --max-memory allows; try a smaller --size" in line
    assert not (tmp_path / "a.png").exists() and "stage 1" not in result.stderr  # refused before rendering
    # Its estimate decides: refused below it, rendered above it.
    small = ["render", path, "--size", "400x300", "--samples", "10", "-q", "-o", tmp_path / "b.png"]
    needs = float(re.search(r"needs about ([\d.]+) MB", messages(hybridvr(*small, "--max-memory", "1MB").stderr)[0])
                  .group(1)) * 1e6
    assert hybridvr(*small, "--max-memory", f"{int(needs * 0.9)}").returncode == 2
    assert hybridvr(*small, "--max-memory", f"{int(needs * 1.1)}").returncode == 0 and (tmp_path / "b.png").exists()


def test_render_refuses_a_picture_larger_than_the_memory_available(tmp_path, capsys, monkeypatch):
    import hybridvr._memory

    path = _grid(tmp_path)
    monkeypatch.setattr(hybridvr._memory, "available_memory", lambda: 2 * 10**9)  # a 2 GB machine
    assert main(["render", str(path), "--size", "20000x20000", "-o", str(tmp_path / "a.png")]) == 2
    [line] = messages(capsys.readouterr().err)
    assert "needs about 48" in line and "(48 GB for the picture), more than the 2 GB available" in line
    assert not (tmp_path / "a.png").exists()


def test_under_mpiexec_every_rank_refuses_together(mpiexec, tmp_path):
    path = _grid(tmp_path)
    result = hybridvr("render", path, "--size", "6000x6000", "--samples", "10", "--max-memory", "1GB", "-o",
                      tmp_path / "a.png", launcher=(mpiexec, "-n", "2"), env={"OMP_NUM_THREADS": "1"}, timeout=120)
    assert result.returncode == 2, result.stderr  # not a hang: no rank went on into the render alone
    errors = [line for line in messages(result.stderr) if line.startswith("hybridvr: error:")]
    assert errors and all("the render needs about 4." in line and "1 GB --max-memory allows" in line
                          for line in errors), result.stderr
    assert not (tmp_path / "a.png").exists()
