#!/usr/bin/env python3
"""Benchmark: hybridvr against VTK on a perturbed tetrahedral mesh, same scene.

Renders ``hybridvr.demo.demo_tets`` meshes with hybridvr and with VTK's
unstructured-grid volume mappers (ray cast, projected tetrahedra, optionally
ZSweep) from the same camera, with the same image size and the same transfer
function, prints a Markdown table and writes JSON.

Every measured render runs in a fresh subprocess (``--worker``) so that peak
RSS is per configuration.  hybridvr workers run under this interpreter (the
project's venv); VTK workers run under ``--vtk-python`` (a separate venv with
``vtk``, ``numpy`` and ``pillow``; no hybridvr needed there), so VTK never has
to be installed into the project's venv.  See docs/benchmarks.md.

Typical use (from the repository root)::

    python benchmarks/bench_unstructured.py                      # 1 M tets, outside + inside
    python benchmarks/bench_unstructured.py --tets 1000000 10000000 --no-vtk
    python benchmarks/bench_unstructured.py --size 256x256 --samples 200 --tets 20000  # quick
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_JSON = HERE / "results" / "unstructured.json"
DEFAULT_CACHE = Path("/tmp/hybridvr-bench-cache")
DEFAULT_VTK_PYTHON = Path("/tmp/bench-venv/bin/python")

# The scene: one transfer function for every renderer (DESIGN "Transfer function").
COLORMAP = "inferno"
# The speed issue's scene: opacity 0 at the field's minimum, 0.03 at 25 % of its range,
# 0.9 at its maximum (fractions of the range, made values per mesh), unit distance 0.04.
OPACITY_FRACTIONS = [(0.0, 0.0), (0.25, 0.03), (1.0, 0.9)]
UNIT_DISTANCE = 0.04
# The inside camera: in the mesh near its -x face, looking along +x with a 60 degree view angle.
INSIDE_CAMERA = dict(position=(-0.6, 0.05, 0.02), focal_point=(0.4, 0.05, 0.02), view_up=(0.0, 0.0, 1.0),
                     view_angle=60.0, clipping_range=(0.01, 2.0))
COLOR_POINTS = 32          # points of the colormap handed to vtkColorTransferFunction
FIELD = "density"
SEED, JITTER = 0, 0.3      # demo_tets defaults, recorded in the JSON

MAPPERS = {
    "raycast": "vtkUnstructuredGridVolumeRayCastMapper",
    "projected": "vtkProjectedTetrahedraMapper",
    "zsweep": "vtkUnstructuredGridVolumeZSweepMapper",
}
VTK_INSTALL_HINT = (
    "VTK is not available for the comparison. Set up a separate benchmark venv and point "
    "--vtk-python at it:\n"
    "    python3 -m venv /tmp/bench-venv && /tmp/bench-venv/bin/pip install vtk numpy pillow\n"
    "  (offscreen rendering uses EGL from Mesa: VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow,\n"
    "   set by this script; on a machine without libEGL: apt-get install libegl1 libegl-mesa0)")


def log(*parts):
    print(*parts, file=sys.stderr, flush=True)


def peak_rss_mb():
    """Peak resident set of this process in MiB.

    VmHWM from /proc/self/status: the high-water mark of this program's own
    memory.  ``getrusage(RUSAGE_SELF).ru_maxrss`` is not used where VmHWM
    exists, because Linux carries it across fork + exec: a worker would report
    at least its parent's RSS at the fork.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def core_build():
    """Which build of the compiled core this process loaded: file, mtime, sha256 prefix
    (the editable install rebuilds on import when src/ changed, so record it per run)."""
    import hashlib

    from hybridvr import _core

    path = Path(_core.__file__)
    return {"file": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()[:12],
            "mtime": _dt.datetime.fromtimestamp(path.stat().st_mtime).astimezone()
            .isoformat(timespec="seconds")}


def cpu_busy_seconds():
    """CPU seconds spent busy by the whole machine so far (all cores, /proc/stat)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return None
    user, nice, system, idle, iowait, irq, softirq, steal = (int(v) for v in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def children_cpu_seconds():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def write_json(path, data):
    """Write JSON atomically (temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def save_png(path, rgb):
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    Image.fromarray(np.ascontiguousarray(rgb), mode="RGB").save(tmp, format="PNG")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- data

def cache_path(cache, target):
    return Path(cache) / f"demo_tets_{target}_seed{SEED}_jitter{JITTER}.npz"


def ensure_mesh(cache, target):
    """The cached ``demo_tets(target_tets=target)`` arrays; built (once, in a
    subprocess, so this process stays small) if missing."""
    path = cache_path(cache, target)
    if not path.exists():
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", "mesh",
                        "--spec", json.dumps({"cache": str(cache), "target": target})], check=True)
    return path


def worker_mesh(spec):
    path = cache_path(spec["cache"], spec["target"])
    target = spec["target"]
    from hybridvr.demo import demo_tets

    log(f"building demo_tets(target_tets={target}) -> {path}")
    t0 = time.perf_counter()
    d = demo_tets(target_tets=target, seed=SEED, jitter=JITTER)
    seconds = time.perf_counter() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, points=d["points"], tetra=d["tetra"], density=d["point_data"][FIELD],
             build_seconds=seconds)
    os.replace(tmp, path)
    log(f"  {len(d['tetra']):,} tets, {len(d['points']):,} points in {seconds:.1f} s")


def mesh_info(path):
    with np.load(path) as z:
        return {"tets": int(z["tetra"].shape[0]), "points": int(z["points"].shape[0]),
                "build_seconds": float(z["build_seconds"]),
                "density_range": [float(z["density"].min()), float(z["density"].max())]}


# ----------------------------------------------------------------------------- load

def wait_quiet(threshold, max_wait, poll=20.0):
    """Wait until the 1-minute load average is below `threshold` (at most `max_wait` s)."""
    t0 = time.monotonic()
    load = os.getloadavg()[0]
    while load >= threshold and time.monotonic() - t0 < max_wait:
        log(f"  load average {load:.2f} >= {threshold}: waiting (waited {time.monotonic() - t0:.0f} s)")
        time.sleep(poll)
        load = os.getloadavg()[0]
    return {"load1": round(load, 2), "waited_s": round(time.monotonic() - t0, 1),
            "quiet": load < threshold}


# ----------------------------------------------------------------------------- workers

FROZEN_ENV = "HYBRIDVR_BENCH_FROZEN"


def freeze_hybridvr(folder):
    """Copy the hybridvr package as imported now (Python files + the compiled core) to
    `folder`, so every worker of this run uses the same code even while src/ changes
    (the editable install rebuilds on import).  Returns the folder to put on sys.path."""
    import hybridvr
    from hybridvr import _core

    target = Path(folder) / "hybridvr"
    shutil.copytree(Path(hybridvr.__file__).parent, target,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy2(_core.__file__, target / Path(_core.__file__).name)
    return Path(folder)


def python_sources_sha(package_dir):
    """sha256 prefix over the package's .py files (names and contents)."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted(Path(package_dir).rglob("*.py")):
        digest.update(str(path.relative_to(package_dir)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:12]


def import_frozen_hybridvr():
    """Import hybridvr from the frozen copy named by $HYBRIDVR_BENCH_FROZEN, if set."""
    folder = os.environ.get(FROZEN_ENV)
    if folder:
        # The editable install's import hook would redirect to src/ (and rebuild): drop it.
        sys.meta_path[:] = [f for f in sys.meta_path
                            if not type(f).__module__.startswith("_editable_skbc_")]
        sys.path.insert(0, folder)
    import hybridvr

    if folder and not Path(hybridvr.__file__).resolve().is_relative_to(Path(folder).resolve()):
        raise SystemExit(f"hybridvr came from {hybridvr.__file__}, not the frozen copy {folder}")
    return hybridvr


def make_camera(hybridvr, bounds, name):
    if name == "outside":
        return hybridvr.Camera.fit(bounds)  # direction (-1,-1,-1), view_up +z, 30 degrees
    if name == "inside":
        return hybridvr.Camera(**INSIDE_CAMERA)
    raise SystemExit(f"unknown camera {name!r}: expected outside or inside")


def worker_hybridvr(spec):
    """Render one configuration with hybridvr; write the result JSON and the PNG."""
    if spec.get("memory_limit_gb"):
        limit = int(spec["memory_limit_gb"] * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    hybridvr = import_frozen_hybridvr()

    out = {"renderer": "hybridvr", "ok": False, "python": sys.executable,
           "hybridvr_version": hybridvr.__version__, "core_build": core_build(),
           "hybridvr_file": hybridvr.__file__}
    t0 = time.perf_counter()
    with np.load(spec["mesh"]) as z:
        points, tetra, density = z["points"], z["tetra"], z["density"]
    mesh = hybridvr.UnstructuredMesh(points, {"tetra": tetra}, point_data={FIELD: density})
    out["load_seconds"] = time.perf_counter() - t0
    out["rss_after_load_mb"] = peak_rss_mb()
    lo, hi = float(density.min()), float(density.max())
    opacity = [(lo + f * (hi - lo), a) for f, a in OPACITY_FRACTIONS]
    tf = hybridvr.TransferFunction(colormap=COLORMAP, opacity=opacity, unit_distance=UNIT_DISTANCE)
    camera = make_camera(hybridvr, mesh.bounds, spec["camera"])
    width, height = spec["size"]
    runs = []
    result = None
    for _ in range(spec["repeat"]):
        result = None  # free the previous frame's store first
        t = time.perf_counter()
        result = hybridvr.render(mesh, FIELD, camera=camera, transfer_function=tf, width=width,
                                 height=height, samples=spec["samples"], threads=spec["threads"])
        wall = time.perf_counter() - t
        s = result.stats
        runs.append({"seconds": wall, "stages": dict(s["seconds"]),
                     "samples": int(s["samples_stage1"] + s["samples_stage3"]),
                     "samples_stage1": int(s["samples_stage1"]),
                     "samples_stage3": int(s["samples_stage3"]),
                     "samples_nearest": int(s.get("samples_nearest", 0)),
                     "samples_composited": int(s.get("samples_composited", 0)),
                     "elements_sampled": int(s["elements_sampled"]),
                     "elements_deferred": int(s["elements_deferred"]),
                     "sample_store_peak_bytes": int(s["sample_store_peak_bytes"])})
    best = min(runs, key=lambda r: r["seconds"])
    frame = result.frame
    # The scene, exactly as hybridvr used it, for the VTK worker.
    colour_values = np.linspace(lo, hi, COLOR_POINTS)
    out["scene"] = {
        "camera": {"position": camera.position.tolist(), "focal_point": camera.focal_point.tolist(),
                   "view_up": camera.view_up.tolist(), "view_angle": float(camera.view_angle)},
        "clipping_range": [float(frame.near), float(frame.far)],
        "size": [width, height],
        "unit_distance": UNIT_DISTANCE,
        "density_range": [lo, hi],
        "colors": [[float(v), *map(float, c)] for v, c in zip(colour_values,
                                                            tf.color(colour_values, (lo, hi)))],
        "opacity": [list(map(float, p)) for p in opacity],
        "bounds": list(mesh.bounds),
    }
    out.update(best)
    out["runs"] = runs
    out["seconds_median"] = float(np.median([r["seconds"] for r in runs]))
    out["samples_per_second"] = best["samples"] / best["seconds"] if best["seconds"] > 0 else None
    out["tets"], out["points"] = int(len(tetra)), int(len(points))
    if spec.get("png"):
        save_png(spec["png"], result.image())
    out["peak_rss_mb"] = peak_rss_mb()
    out["ok"] = True
    write_json(spec["result"], out)


def _vtk_grid(vtk, numpy_support, points, tetra, density):
    grid = vtk.vtkUnstructuredGrid()
    vpoints = vtk.vtkPoints()
    vpoints.SetData(numpy_support.numpy_to_vtk(np.ascontiguousarray(points, dtype=np.float64), deep=1))
    grid.SetPoints(vpoints)
    n = len(tetra)
    offsets = numpy_support.numpy_to_vtk(np.arange(0, 4 * n + 1, 4, dtype=np.int64), deep=1,
                                         array_type=vtk.VTK_ID_TYPE)
    conn = numpy_support.numpy_to_vtk(np.ascontiguousarray(tetra.ravel(), dtype=np.int64), deep=1,
                                      array_type=vtk.VTK_ID_TYPE)
    cells = vtk.vtkCellArray()
    cells.SetData(offsets, conn)
    grid.SetCells(vtk.VTK_TETRA, cells)
    scalars = numpy_support.numpy_to_vtk(np.ascontiguousarray(density, dtype=np.float64), deep=1)
    scalars.SetName(FIELD)
    grid.GetPointData().SetScalars(scalars)
    return grid


def _vtk_image(vtk, numpy_support, window):
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    grab.Update()
    image = grab.GetOutput()
    w, h, _ = image.GetDimensions()
    rgb = numpy_support.vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, -1)[:, :, :3]
    return rgb[::-1].copy()  # VTK's rows start at the bottom


def worker_vtk(spec):
    """Render one configuration with a VTK mapper; the result JSON is rewritten after
    each Render() so a timeout still leaves the first render's time."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import vtk
    from vtk.util import numpy_support

    scene = spec["scene"]
    out = {"renderer": spec["mapper"], "vtk_class": MAPPERS[spec["mapper"]], "ok": False,
           "python": sys.executable, "vtk_version": vtk.vtkVersion.GetVTKVersion(), "renders": []}

    def flush():
        out["peak_rss_mb"] = peak_rss_mb()
        write_json(spec["result"], out)

    t0 = time.perf_counter()
    with np.load(spec["mesh"]) as z:
        points, tetra, density = z["points"], z["tetra"], z["density"]
    grid = _vtk_grid(vtk, numpy_support, points, tetra, density)
    out["tets"], out["points"] = int(grid.GetNumberOfCells()), int(grid.GetNumberOfPoints())
    del points, tetra
    out["load_seconds"] = time.perf_counter() - t0

    ctf = vtk.vtkColorTransferFunction()
    for v, r, g, b in scene["colors"]:
        ctf.AddRGBPoint(v, r, g, b)
    otf = vtk.vtkPiecewiseFunction()
    for v, a in scene["opacity"]:
        otf.AddPoint(v, a)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(scene["unit_distance"])
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()

    mapper = getattr(vtk, MAPPERS[spec["mapper"]])()
    mapper.SetInputData(grid)
    mapper.SetScalarModeToUsePointData()
    if spec["mapper"] in ("raycast", "zsweep"):
        mapper.SetAutoAdjustSampleDistances(0)  # full resolution, not an interactive guess
        mapper.SetImageSampleDistance(1.0)
    if spec["mapper"] == "raycast":
        mapper.SetNumberOfThreads(spec["threads"])
    def summarize(out):
        out["seconds"] = out["renders"][0]
        out["seconds_second"] = (float(np.median(out["renders"][1:])) if len(out["renders"]) > 1 else None)

    time_vtk_renders(vtk, numpy_support, mapper, prop, scene, spec, out, flush, summarize)


def time_vtk_renders(vtk, numpy_support, mapper, prop, scene, spec, out, flush, summarize):
    """Renders `mapper` with `prop` from the scene's camera 1 + spec["repeat"] times,
    appending each Render() time to out["renders"] and calling summarize(out) and
    flush() after each (so a timed-out worker still reports what it measured)."""
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)

    renderer = vtk.vtkRenderer()
    renderer.SetBackground(0.0, 0.0, 0.0)
    renderer.AddVolume(volume)
    cam = scene["camera"]
    camera = vtk.vtkCamera()
    camera.SetPosition(*cam["position"])
    camera.SetFocalPoint(*cam["focal_point"])
    camera.SetViewUp(*cam["view_up"])
    camera.SetViewAngle(cam["view_angle"])
    camera.OrthogonalizeViewUp()
    camera.SetClippingRange(*scene["clipping_range"])
    renderer.SetActiveCamera(camera)

    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(*scene["size"])
    window.SetMultiSamples(0)
    window.AddRenderer(renderer)
    out["window_class"] = window.GetClassName()
    flush()
    for i in range(1 + spec["repeat"]):
        camera.SetClippingRange(*scene["clipping_range"])  # keep hybridvr's near/far
        t = time.perf_counter()
        window.Render()
        out["renders"].append(time.perf_counter() - t)
        if i == 0:
            caps = window.ReportCapabilities() or ""
            out["gl_renderer"] = next((ln.split(":", 1)[1].strip() for ln in caps.splitlines()
                                       if "renderer string" in ln.lower()), None)
            if spec.get("png"):
                save_png(spec["png"], _vtk_image(vtk, numpy_support, window))
        summarize(out)
        out["ok"] = True
        flush()


def run_worker(argv, spec, timeout, env=None, python=None):
    """Run a worker subprocess; returns its result dict (partial on timeout)."""
    result = Path(spec["result"])
    if result.exists():
        result.unlink()
    spec_file = result.with_suffix(".spec.json")
    write_json(spec_file, spec)
    cmd = [str(python or sys.executable), str(Path(__file__).resolve()), "--worker", argv,
           "--spec", str(spec_file)]
    t0 = time.perf_counter()
    busy0, own0 = cpu_busy_seconds(), children_cpu_seconds()
    proc = subprocess.Popen(cmd, env={**os.environ, **(env or {})}, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    timed_out = False
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, signal.SIGKILL)  # the worker's own process group only
        output, _ = proc.communicate()
    wall = time.perf_counter() - t0
    busy1, own1 = cpu_busy_seconds(), children_cpu_seconds()
    load_after = round(os.getloadavg()[0], 2)
    data = json.loads(result.read_text()) if result.exists() else {}
    data["load_after"] = load_after
    data["worker_cpu_seconds"] = own1 - own0
    if busy0 is not None and wall > 0:
        # CPU time the rest of the machine used while the worker ran (other people's
        # tests): a share of all cores; a few percent is the system's own noise.
        other = max(0.0, (busy1 - busy0) - (own1 - own0))
        data["other_cpu_share"] = round(other / (wall * (os.cpu_count() or 1)), 3)
    data.setdefault("ok", False)
    data["worker_wall_seconds"] = wall
    data["returncode"] = proc.returncode
    if timed_out:
        data["timed_out"] = True
        data["error"] = f"timed out after {timeout} s"
    elif proc.returncode != 0:
        data["ok"] = False
        tail = "\n".join(output.strip().splitlines()[-8:])
        data["error"] = (f"worker exited with {proc.returncode}"
                         + (" (killed: out of memory?)" if proc.returncode == -9 else "")
                         + (f": {tail}" if tail else ""))
    if output.strip():
        data["log_tail"] = output.strip().splitlines()[-20:]
    return data


# ----------------------------------------------------------------------------- compare

def psnr(a, b):
    """PSNR in dB of two uint8 RGB images, with the mean absolute difference (0-255)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return None, None
    mse = float(np.mean((a - b) ** 2))
    return (math.inf if mse == 0 else 10.0 * math.log10(255.0**2 / mse)), float(np.mean(np.abs(a - b)))


def load_png(path):
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


# ----------------------------------------------------------------------------- plan

def find_vtk_python(requested):
    """An interpreter that can import vtk, or None."""
    candidates = [requested] if requested else [sys.executable, str(DEFAULT_VTK_PYTHON)]
    for python in candidates:
        if python and Path(python).exists():
            ok = subprocess.run([python, "-c", "import vtk, numpy, PIL"], capture_output=True,
                                timeout=120).returncode == 0
            if ok:
                return python
    return None


def plan(args):
    """Scenes (tets target, camera) and the renderers to run on each, deduplicated."""
    scenes = {}

    def add(target, camera, renderer, note=""):
        scenes.setdefault((target, camera), {})
        scenes[(target, camera)].setdefault(renderer, note)

    limits = {"projected": args.vtk_projected_max_tets, "raycast": args.vtk_max_tets,
              "zsweep": args.vtk_max_tets}
    for target, cameras, vtk in args.tets:
        for camera in cameras or args.cameras:
            add(target, camera, "hybridvr")
            if not (args.vtk and vtk):
                continue
            for mapper in args.vtk_mappers:
                if target <= limits[mapper]:
                    add(target, camera, mapper)
                elif args.vtk_small_mesh:
                    small = limits[mapper]
                    add(small, camera, "hybridvr",
                        f"like-for-like baseline for VTK {mapper} (on a {small:,}-target mesh)")
                    add(small, camera, mapper, f"VTK {mapper} on the smaller {small:,}-target mesh "
                        f"instead of {target:,} (--vtk-max-tets)")
    return scenes


def fmt_seconds(x):
    if x is None:
        return "—"
    return f"{x:.3f}" if x < 10 else f"{x:.1f}"


def stage_text(stages):
    names = [("scene", "scene"), ("stage1", "s1"), ("stage3", "s3"), ("composite", "comp"),
             ("partition", "part"), ("exchange", "xchg"), ("collect", "coll")]
    return " / ".join(f"{short} {stages[k]:.2f}" for k, short in names
                      if k in stages and (stages[k] > 0.0005 or k in ("stage1", "stage3", "composite")))


def markdown(report):
    meta = report["meta"]
    loads = [r["load"]["load1"] for r in report["results"] if "load" in r]
    builds = {r["core_build"]["sha256"] for r in report["results"] if r.get("core_build")}
    lines = [
        f"hybridvr vs VTK, unstructured tets — {meta['date']} on {meta['machine']}",
        "",
        f"image {meta['size'][0]}x{meta['size'][1]}, {meta['samples']} samples per ray (hybridvr), "
        f"{meta['threads']} threads; hybridvr: best of {meta['repeat']} render(s) per worker; VTK: "
        f"first Render() and the median of {meta['repeat']} more; 1-minute load average at the start "
        f"of each measurement {min(loads, default=0):.2f}-{max(loads, default=0):.2f} "
        f"(threshold {meta['load_threshold']})",
        "",
        "hybridvr core build: " + ", ".join(sorted(
            {f"{r['core_build']['sha256']} ({r['core_build']['mtime']})"
             for r in report["results"] if r.get("core_build")}))
        + (f"; VTK {meta['vtk_version']} with {meta.get('vtk_window')} on {meta.get('gl_renderer')}"
           if meta.get("vtk_version") else "; VTK not run"),
        "",
        "| tets | camera | renderer | seconds | VTK 2nd Render s | stages s (hybridvr) | samples | "
        "samples/s | peak RSS MB | store peak MB | ratio VTK/hybridvr | PSNR dB | note |",
        "|---:|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in report["results"]:
        ok = r.get("ok")
        seconds = fmt_seconds(r.get("seconds")) if ok else ("timeout" if r.get("timed_out") else "failed")
        if r.get("timed_out") and r.get("renders"):
            seconds = fmt_seconds(r["seconds"])
        is_h = r["renderer"] == "hybridvr"
        note = r.get("note", "")
        if r.get("error"):
            note = (note + "; " if note else "") + r["error"].splitlines()[0][:160]
        if not r.get("load", {}).get("quiet", True):
            note = (note + "; " if note else "") + f"machine busy (load {r['load']['load1']})"
        if is_h and r.get("core_build") and len(builds) > 1:
            note = (note + "; " if note else "") + f"core build {r['core_build']['sha256']}"
        if (r.get("other_cpu_share") or 0) > 0.05:
            note = ((note + "; " if note else "") + f"other processes used "
                    f"{100 * r['other_cpu_share']:.0f}% of the CPUs during this worker")
        lines.append("| " + " | ".join([
            f"{r.get('tets', r['target']):,}",
            r["camera"],
            r["renderer"] if is_h else f"VTK {r['renderer']}",
            seconds,
            "" if is_h else fmt_seconds(r.get("seconds_second")),
            stage_text(r["stages"]) if is_h and ok else "",
            f"{r['samples']:.3g}" if is_h and ok else "",
            f"{r['samples_per_second']:.3g}" if is_h and ok and r.get("samples_per_second") else "",
            f"{r['peak_rss_mb']:.0f}" if r.get("peak_rss_mb") else "",
            f"{r['sample_store_peak_bytes'] / 2**20:.0f}" if is_h and ok else "",
            f"{r['ratio']:.1f}x" if r.get("ratio") else "",
            ("inf" if r.get("psnr") == math.inf else f"{r['psnr']:.1f}") if r.get("psnr") is not None else "",
            note,
        ]) + " |")
    lines += ["", "seconds: hybridvr = wall time of render() (perf_counter), VTK = the first "
              "Render() (includes the mapper's setup); ratio = VTK seconds / hybridvr seconds on the "
              "same mesh and camera; PSNR of the VTK image against hybridvr's (a sanity check that "
              "the scenes match; the samplers differ)."]
    return "\n".join(lines)


def machine_text():
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return f"{os.cpu_count()} cores ({cpu}), {mem:.0f} GiB RAM, {platform.system()} {platform.release()}"


def parse_tets(text):
    """``N[:camera,camera][:novtk]`` -> (N, cameras or None, vtk?)."""
    head, *rest = text.split(":")
    try:
        target = int(head.replace("_", ""))
    except ValueError:
        target = 0
    cameras, vtk = None, True
    for part in rest:
        if part == "novtk":
            vtk = False
        elif part and set(part.split(",")) <= {"outside", "inside"}:
            cameras = part.split(",")
        else:
            target = 0
    if target < 1:
        raise argparse.ArgumentTypeError(
            f"--tets {text!r}: expected N[:outside,inside][:novtk], e.g. 1000000 or 10000000:outside:novtk")
    return target, cameras, vtk


def parse_size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1024x1024")
    return w, h


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tets", type=parse_tets, nargs="+", default=[(1_000_000, None, True)],
                   metavar="N[:CAMERAS][:novtk]",
                   help="target tet counts of demo_tets meshes (default 1000000); an entry may "
                        "name its own cameras and skip VTK, e.g. 10000000:outside:novtk")
    p.add_argument("--size", type=parse_size, default=(1024, 1024), help="WIDTHxHEIGHT (1024x1024)")
    p.add_argument("--samples", type=int, default=1000, help="hybridvr samples per ray (1000)")
    p.add_argument("--cameras", nargs="+", choices=["outside", "inside"], default=["outside", "inside"])
    p.add_argument("--threads", type=int, default=2, help="threads for hybridvr and VTK (2)")
    p.add_argument("--repeat", type=int, default=1,
                   help="hybridvr renders per worker (best reported); VTK renders after the first (1)")
    p.add_argument("--vtk", action=argparse.BooleanOptionalAction, default=True,
                   help="also render with VTK (default on)")
    p.add_argument("--vtk-mappers", nargs="+", choices=list(MAPPERS), default=["projected", "raycast"])
    p.add_argument("--vtk-max-tets", type=int, default=200_000,
                   help="largest mesh VTK's ray cast (and ZSweep) mapper gets; bigger meshes are "
                        "replaced by a demo_tets mesh of this target size (200000)")
    p.add_argument("--vtk-projected-max-tets", type=int, default=2_000_000,
                   help="same for vtkProjectedTetrahedraMapper (2000000)")
    p.add_argument("--vtk-small-mesh", action=argparse.BooleanOptionalAction, default=True,
                   help="run skipped VTK mappers on the smaller mesh (default on)")
    p.add_argument("--vtk-timeout", type=float, default=300, help="seconds per VTK worker (300)")
    p.add_argument("--vtk-python", help=f"interpreter with vtk (default: this one if it has vtk, "
                                        f"else {DEFAULT_VTK_PYTHON})")
    p.add_argument("--timeout", type=float, default=1800, help="seconds per hybridvr worker (1800)")
    p.add_argument("--freeze", action=argparse.BooleanOptionalAction, default=True,
                   help="copy hybridvr (Python + compiled core) once at the start and run every "
                        "worker on that copy, so src/ edits during the run change nothing (on)")
    p.add_argument("--memory-limit-gb", type=float, default=20.0,
                   help="address-space limit of a hybridvr worker, 0 for none (20)")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON, help=f"output JSON ({DEFAULT_JSON})")
    p.add_argument("--images", type=Path, default=None,
                   help="folder for the PNGs (default: the JSON's folder)")
    p.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help=f"mesh cache ({DEFAULT_CACHE})")
    p.add_argument("--load-threshold", type=float, default=0.5,
                   help="wait until the 1-minute load average is below this (0.5)")
    p.add_argument("--load-wait", type=float, default=600, help="longest wait for quiet, s (600)")
    p.add_argument("--table-from", type=Path, metavar="JSON",
                   help="only print the Markdown table of an earlier run's JSON")
    p.add_argument("--worker", choices=["hybridvr", "vtk", "mesh"], help=argparse.SUPPRESS)
    p.add_argument("--spec", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        spec = json.loads(args.spec if args.spec.lstrip().startswith("{")
                          else Path(args.spec).read_text())
        {"hybridvr": worker_hybridvr, "vtk": worker_vtk, "mesh": worker_mesh}[args.worker](spec)
        return 0

    if args.table_from:
        table = markdown(json.loads(args.table_from.read_text()))
        print(table)
        if args.markdown:
            args.markdown.write_text(table + "\n")
        return 0

    images = args.images or args.json.parent
    images.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="hybridvr-bench-"))
    vtk_python = None
    if args.vtk:
        vtk_python = find_vtk_python(args.vtk_python)
        if vtk_python is None:
            log(VTK_INSTALL_HINT)
            args.vtk = False
    scenes = plan(args)
    import hybridvr

    frozen = freeze_hybridvr(work / "frozen") if args.freeze else None
    hybrid_env = {"OMP_NUM_THREADS": str(args.threads)}
    if frozen:
        hybrid_env[FROZEN_ENV] = str(frozen)

    width, height = args.size
    meta = {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine_text(), "cores": os.cpu_count(), "host": platform.node(),
        "python": sys.version.split()[0], "hybridvr_version": hybridvr.__version__,
        "vtk_python": vtk_python, "size": [width, height], "samples": args.samples,
        "threads": args.threads, "repeat": args.repeat, "load_threshold": args.load_threshold,
        "frozen_hybridvr": bool(frozen),
        "hybridvr_python_sha": python_sources_sha((frozen / "hybridvr") if frozen
                                                  else Path(hybridvr.__file__).parent),
        "colormap": COLORMAP, "opacity_fractions": OPACITY_FRACTIONS, "unit_distance": UNIT_DISTANCE,
        "inside_camera": INSIDE_CAMERA,
        "mesh": {"generator": "hybridvr.demo.demo_tets", "seed": SEED, "jitter": JITTER},
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    report = {"meta": meta, "results": []}
    vtk_env = {"VTK_DEFAULT_OPENGL_WINDOW": os.environ.get("VTK_DEFAULT_OPENGL_WINDOW",
                                                           "vtkEGLRenderWindow"),
               "LP_NUM_THREADS": str(args.threads), "OMP_NUM_THREADS": str(args.threads)}
    if not args.vtk:
        meta["vtk"] = "not run" if vtk_python is None else "disabled (--no-vtk)"

    for (target, camera), renderers in scenes.items():  # full scenes, each followed by its smaller one
        mesh = ensure_mesh(args.cache, target)
        info = mesh_info(mesh)
        base = {"target": target, "tets": info["tets"], "points": info["points"], "camera": camera}
        tag = f"{target}_{camera}"
        scene = None
        hybrid = None
        for renderer, note in sorted(renderers.items(), key=lambda kv: kv[0] != "hybridvr"):
            log(f"== {info['tets']:,} tets, {camera}, {renderer}")
            load = wait_quiet(args.load_threshold, args.load_wait)
            png = images / f"unstructured_{tag}_{renderer}.png"
            spec = {"mesh": str(mesh), "camera": camera, "size": [width, height],
                    "samples": args.samples, "threads": args.threads, "repeat": args.repeat,
                    "png": str(png), "result": str(work / f"{tag}_{renderer}.json")}
            if renderer == "hybridvr":
                spec["memory_limit_gb"] = args.memory_limit_gb or None
                r = run_worker("hybridvr", spec, args.timeout, env=hybrid_env)
                if r.get("ok"):
                    scene, hybrid = r["scene"], r
            else:
                if scene is None:
                    r = {"ok": False, "error": "no scene: the hybridvr render of this scene failed"}
                else:
                    spec["scene"], spec["mapper"] = scene, renderer
                    r = run_worker("vtk", spec, args.vtk_timeout, env=vtk_env, python=vtk_python)
                    if r.get("renders"):
                        r["ok"] = True
                        if png.exists() and hybrid:
                            vtk_image = load_png(png)
                            r["psnr"], r["mean_abs_diff"] = psnr(
                                vtk_image, load_png(images / f"unstructured_{tag}_hybridvr.png"))
                            r["image_empty"] = bool(vtk_image.max() == 0)
                        if hybrid and hybrid.get("seconds"):
                            r["ratio_against_tets"] = hybrid["tets"]
                            if r.get("image_empty"):  # no picture, no comparison
                                note = ((note + "; " if note else "")
                                        + "VTK image is empty (all black): no ratio")
                            else:
                                r["ratio"] = r["seconds"] / hybrid["seconds"]
            r.pop("scene", None) if renderer != "hybridvr" else None
            r.update({**base, "renderer": renderer, "note": note, "load": load,
                      "png": str(png) if png.exists() else None})
            if not r.get("ok"):
                png.unlink(missing_ok=True) if not r.get("renders") else None
            report["results"].append(r)
            log(f"   -> {fmt_seconds(r.get('seconds'))} s (load {load['load1']:.2f})"
                + (f", ratio {r['ratio']:.1f}" if r.get("ratio") else "")
                + (f", PSNR {r['psnr']:.1f} dB" if r.get("psnr") else "")
                + (f"  [{r['error'].splitlines()[0][:200]}]" if r.get("error") else ""))
            if r.get("vtk_version"):
                meta["vtk_version"] = r["vtk_version"]
            if r.get("gl_renderer"):
                meta["gl_renderer"] = r["gl_renderer"]
            if r.get("window_class"):
                meta["vtk_window"] = r["window_class"]
            write_json(args.json, report)  # keep what we have if a later worker hangs

    write_json(args.json, report)
    table = markdown(report)
    print(table)
    if args.markdown:
        args.markdown.write_text(table + "\n")
    log(f"wrote {args.json}")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
