#!/usr/bin/env python3
"""Benchmark: hybridvr's direct grid sampler against VTK's fixed-point ray caster.

Renders a smooth analytic density on uniform n^3 grids with hybridvr
(``hybridvr.render(grid, "density", sampler="direct")`` on a
``RectilinearGrid.uniform``) and with VTK's ``vtkFixedPointVolumeRayCastMapper`` on a
``vtkImageData`` with the same origin, spacing and point scalars, from the same
camera (position, focal point, view up, view angle and hybridvr's near/far as the
clipping range), at the same image size, with the same sample distance
((far - near) / S) and the same transfer function.  Also renders a curvilinear grid
(``hybridvr.demo.demo_curvilinear``) with hybridvr's default sampler (rasterized as
hexahedra), outside camera, no VTK.  Prints a Markdown table and writes JSON + Markdown.

It follows benchmarks/bench_unstructured.py and imports its helpers: every measured
render runs in a fresh subprocess (``--worker``) so that peak RSS is per
configuration; hybridvr workers run a frozen copy of the package (``--freeze``); VTK
workers run under ``--vtk-python`` (a separate venv with vtk, numpy and pillow).
See docs/benchmarks.md, "Rectilinear grids".

Typical use (from the repository root)::

    python benchmarks/bench_grids.py                               # 128, 256, 512; outside + inside; curvilinear 200^3
    python benchmarks/bench_grids.py --sizes 64 --size 256x256 --samples 200 \\
        --curvilinear 40 --json /tmp/grids-quick.json                # quick (seconds)
    python benchmarks/bench_grids.py --table-from benchmarks/results/grids.json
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
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_unstructured as bu  # noqa: E402  (helpers shared with the unstructured benchmark)
from bench_unstructured import (  # noqa: E402
    COLOR_POINTS, COLORMAP, DEFAULT_CACHE, FIELD, FROZEN_ENV, OPACITY_FRACTIONS, UNIT_DISTANCE, VTK_INSTALL_HINT,
    core_build, find_vtk_python, fmt_seconds, freeze_hybridvr, import_frozen_hybridvr, load_png, log,
    machine_text, make_camera, parse_size, peak_rss_mb, psnr, python_sources_sha, save_png, stage_text,
    wait_quiet, write_json)

DEFAULT_JSON = HERE / "results" / "grids.json"
DEFAULT_IMAGES = Path("/tmp/bench_grids")
VTK_CLASS = "vtkFixedPointVolumeRayCastMapper"
PSNR_LOW = 30.0  # below this (dB) the row says the images differ a lot

# The grid: n^3 nodes on [-1, 1]^3.
ORIGIN = (-1.0, -1.0, -1.0)
EXTENT = 2.0
# The density: Gaussian blobs (centre x, y, z, sigma, height) plus a sinusoidal term
# WAVE_AMPLITUDE * (0.5 + 0.5 sin(a x + p) cos(b y) sin(c z + q)); roughly in [0, 1.1].
BLOBS = ((0.40, 0.30, 0.20, 0.22, 0.85),
         (-0.45, -0.20, 0.35, 0.28, 0.70),
         (0.10, -0.40, -0.45, 0.18, 1.00),
         (-0.30, 0.50, -0.30, 0.12, 0.60))
WAVE_AMPLITUDE = 0.15
WAVE = ((6.0, 0.3), (5.0, 0.0), (4.0, 0.7))  # (frequency, phase) along x, y, z
FIELD_CHUNK = 32  # z layers per float32 chunk

DTYPES = ("float64", "float32")


def spacing_of(n):
    return (EXTENT / (n - 1),) * 3


def density_field(n, dtype="float64", chunk=FIELD_CHUNK):
    """The benchmark's density on the n^3 uniform grid over [-1, 1]^3.

    Returns an (n, n, n) C-contiguous array indexed [k, j, i] (z slowest, x fastest:
    VTK's point order, and ``order="zyx"`` for hybridvr).  Every term is separable, so
    each chunk of `chunk` z layers is a few float32 outer products (memory: the output
    plus one float32 chunk).
    """
    coord = ORIGIN[0] + spacing_of(n)[0] * np.arange(n)  # the same on every axis
    out = np.empty((n, n, n), dtype=dtype)
    terms = []  # (height, z factor (n,), y-x plane (n, n)), float32
    for cx, cy, cz, sigma, height in BLOBS:
        gx, gy, gz = (np.exp(-((coord - c) ** 2) / (2.0 * sigma * sigma)).astype(np.float32)
                      for c in (cx, cy, cz))
        terms.append((np.float32(height), gz, np.outer(gy, gx)))
    (fx, px), (fy, py), (fz, pz) = WAVE
    wave_plane = np.outer(np.cos(fy * coord + py), np.sin(fx * coord + px)).astype(np.float32)
    wave_z = np.sin(fz * coord + pz).astype(np.float32)
    half = np.float32(0.5 * WAVE_AMPLITUDE)
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        slab = half * (1.0 + wave_z[k0:k1, None, None] * wave_plane[None])
        for height, gz, plane in terms:
            slab += (height * gz[k0:k1])[:, None, None] * plane[None]
        out[k0:k1] = slab
    return out


# ----------------------------------------------------------------------------- data

def field_path(cache, n, dtype):
    return Path(cache) / f"grid_density_{n}_{dtype}.npy"


def ensure_field(cache, n, dtype):
    """The cached density of the n^3 grid; built (once, in a subprocess, so this
    process stays small) if missing.  Both renderers load the same file, so they see
    the same bits whatever numpy each venv has."""
    path = field_path(cache, n, dtype)
    if not path.exists():
        import subprocess

        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", "field",
                        "--spec", json.dumps({"cache": str(cache), "n": n, "dtype": dtype})], check=True)
    return path


def worker_field(spec):
    n, dtype = spec["n"], spec["dtype"]
    path = field_path(spec["cache"], n, dtype)
    log(f"building the {n}^3 {dtype} density -> {path}")
    t0 = time.perf_counter()
    f = density_field(n, dtype)
    seconds = time.perf_counter() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npy")
    np.save(tmp, f)
    os.replace(tmp, path)
    meta = {"n": n, "dtype": dtype, "build_seconds": seconds, "range": [float(f.min()), float(f.max())]}
    write_json(path.with_suffix(".json"), meta)
    log(f"  {f.nbytes / 2**20:.0f} MiB in {seconds:.1f} s, range {meta['range'][0]:.3f}..{meta['range'][1]:.3f}")


def field_info(path):
    return json.loads(Path(path).with_suffix(".json").read_text())


# ----------------------------------------------------------------------------- workers

def run_worker(kind, spec, timeout, env=None, python=None):
    """``bench_unstructured.run_worker`` pointed at this script (it starts
    ``<its module's __file__> --worker KIND``)."""
    saved = bu.__file__
    bu.__file__ = str(Path(__file__).resolve())
    try:
        return bu.run_worker(kind, spec, timeout, env=env, python=python)
    finally:
        bu.__file__ = saved


def _opacity_points(value_range):
    """The speed issues' opacity: 0 at the minimum, 0.03 at 25 % of the range, 0.9 at the maximum."""
    lo, hi = value_range
    return [(lo + f * (hi - lo), a) for f, a in OPACITY_FRACTIONS]


def _scene_record(tf, camera, frame, bounds, unit_distance, value_range, size, samples):
    """The scene exactly as hybridvr rendered it, for the VTK worker (JSON)."""
    lo, hi = value_range
    colour_values = np.linspace(lo, hi, COLOR_POINTS)
    near, far = float(frame.near), float(frame.far)
    return {
        "camera": {"position": camera.position.tolist(), "focal_point": camera.focal_point.tolist(),
                   "view_up": camera.view_up.tolist(), "view_angle": float(camera.view_angle)},
        "clipping_range": [near, far],
        "sample_distance": (far - near) / samples,
        "size": list(size),
        "unit_distance": float(unit_distance),
        "density_range": [lo, hi],
        "colors": [[float(v), *map(float, c)] for v, c in zip(colour_values, tf.color(colour_values, (lo, hi)))],
        "opacity": [list(map(float, p)) for p in _opacity_points(value_range)],
        "bounds": list(bounds),
    }


def worker_hybridvr(spec):
    """Render one configuration with hybridvr; write the result JSON and the PNG."""
    if spec.get("memory_limit_gb"):
        limit = int(spec["memory_limit_gb"] * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    hybridvr = import_frozen_hybridvr()

    out = {"renderer": "hybridvr", "ok": False, "python": sys.executable,
           "hybridvr_version": hybridvr.__version__, "core_build": core_build(),
           "hybridvr_file": hybridvr.__file__}

    def flush():
        out["peak_rss_mb"] = peak_rss_mb()
        write_json(spec["result"], out)

    t0 = time.perf_counter()
    if spec["grid"] == "curvilinear":
        from hybridvr.demo import demo_curvilinear

        n = spec["n"]
        grid = demo_curvilinear((n, n, n))
        values = grid.point_data[FIELD]
        out["sampler"] = "auto (raster: hexahedra)"
    else:
        n = spec["n"]
        values = np.load(spec["field"])  # (n, n, n) [k, j, i], x fastest
        grid = hybridvr.RectilinearGrid.uniform((n, n, n), ORIGIN, spacing_of(n), point_data={FIELD: values},
                                                order="zyx")
        out["sampler"] = "direct"
    out["field_dtype"] = str(values.dtype)
    out["load_seconds"] = time.perf_counter() - t0
    out["rss_after_load_mb"] = peak_rss_mb()
    out["cells"], out["points"] = int(grid.num_cells), int(grid.num_points)
    out["dims"] = list(grid.dims)
    flush()  # a timeout still leaves the load time and size

    unit_distance = UNIT_DISTANCE
    lo, hi = float(np.min(values)), float(np.max(values))
    tf = hybridvr.TransferFunction(colormap=COLORMAP, opacity=_opacity_points((lo, hi)), unit_distance=unit_distance)
    camera = make_camera(hybridvr, grid.bounds, spec["camera"])
    width, height = spec["size"]
    sampler = "direct" if spec["grid"] == "rectilinear" else "auto"
    runs = []
    result = None
    for _ in range(spec["repeat"]):
        result = None  # free the previous frame's store first
        t = time.perf_counter()
        result = hybridvr.render(grid, FIELD, camera=camera, transfer_function=tf, width=width, height=height,
                                 samples=spec["samples"], sampler=sampler, threads=spec["threads"])
        wall = time.perf_counter() - t
        s = result.stats
        runs.append({"seconds": wall, "stages": dict(s["seconds"]),
                     "stages_total": float(s["seconds"]["total"]),
                     "samples": int(s["samples_stage1"] + s["samples_stage3"]),
                     "samples_stage1": int(s["samples_stage1"]),
                     "samples_stage3": int(s["samples_stage3"]),
                     "samples_composited": int(s.get("samples_composited", 0)),
                     "elements_sampled": int(s["elements_sampled"]),
                     "elements_deferred": int(s["elements_deferred"]),
                     "sample_store_peak_bytes": int(s["sample_store_peak_bytes"])})
        out["runs"] = runs
        flush()
    best = min(runs, key=lambda r: r["seconds"])
    frame = result.frame
    out["scene"] = _scene_record(tf, camera, frame, grid.bounds, unit_distance, (lo, hi),
                                 (width, height), spec["samples"])
    out.update(best)
    out["seconds_median"] = float(np.median([r["seconds"] for r in runs]))
    out["samples_per_second"] = best["samples"] / best["seconds"] if best["seconds"] > 0 else None
    if spec.get("png"):
        save_png(spec["png"], result.image())
    out["ok"] = True
    flush()


def worker_vtk(spec):
    """Render one configuration with vtkFixedPointVolumeRayCastMapper; the result JSON
    is rewritten after each Render() so a timeout still leaves the first render's time."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import vtk
    from vtk.util import numpy_support

    scene = spec["scene"]
    threads = spec["threads"]
    vtk.vtkMultiThreader.SetGlobalDefaultNumberOfThreads(threads)
    out = {"renderer": "vtk", "vtk_class": VTK_CLASS, "ok": False, "python": sys.executable,
           "vtk_version": vtk.vtkVersion.GetVTKVersion(), "renders": []}

    def flush():
        out["peak_rss_mb"] = peak_rss_mb()
        write_json(spec["result"], out)

    t0 = time.perf_counter()
    n = spec["n"]
    values = np.load(spec["field"])  # (n, n, n) [k, j, i]: x fastest, as vtkImageData wants
    image = vtk.vtkImageData()
    image.SetDimensions(n, n, n)
    image.SetOrigin(*ORIGIN)
    image.SetSpacing(*spacing_of(n))
    scalars = numpy_support.numpy_to_vtk(values.reshape(-1), deep=0)  # a view: `values` stays alive
    scalars.SetName(FIELD)
    image.GetPointData().SetScalars(scalars)
    out["field_dtype"] = str(values.dtype)
    out["cells"], out["points"] = int(image.GetNumberOfCells()), int(image.GetNumberOfPoints())
    out["dims"] = [n, n, n]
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

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetBlendModeToComposite()
    mapper.SetAutoAdjustSampleDistances(0)  # full resolution, not an interactive guess
    mapper.SetLockSampleDistanceToInputSpacing(0)
    mapper.SetSampleDistance(scene["sample_distance"])
    mapper.SetInteractiveSampleDistance(scene["sample_distance"])
    mapper.SetImageSampleDistance(1.0)
    mapper.SetNumberOfThreads(threads)
    out["sample_distance"] = mapper.GetSampleDistance()
    out["threads"] = mapper.GetNumberOfThreads()
    def summarize(out):
        out["seconds_first"] = out["renders"][0]
        # The time compared: the render after the first (median if several); the first
        # includes the mapper's setup (min-max volume, tables).
        out["seconds"] = float(np.median(out["renders"][1:])) if len(out["renders"]) > 1 else out["renders"][0]

    bu.time_vtk_renders(vtk, numpy_support, mapper, prop, scene, spec, out, flush, summarize)


# ----------------------------------------------------------------------------- table

def _note(note, more):
    return (note + "; " if note else "") + more


def grid_label(r):
    if r["grid"] == "curvilinear":
        n = r["n"]
        return f"curvilinear {n}^3"
    return f"uniform {r['n']}^3"


def markdown(report):
    meta = report["meta"]
    loads = [r["load"]["load1"] for r in report["results"] if "load" in r]
    builds = {r["core_build"]["sha256"] for r in report["results"] if r.get("core_build")}
    lines = [
        f"hybridvr vs VTK, rectilinear grids — {meta['date']} on {meta['machine']}",
        "",
        f"image {meta['size'][0]}x{meta['size'][1]}, {meta['samples']} samples per ray (VTK: sample distance "
        f"(far - near)/{meta['samples']}), {meta['threads']} threads; scalars {meta['dtype']} in both; hybridvr: "
        f"best of {meta['repeat']} render(s) per worker; VTK: the median of {meta['repeat']} Render() after "
        f"the first; 1-minute load average at the start of each measurement "
        f"{min(loads, default=0):.2f}-{max(loads, default=0):.2f} (threshold {meta['load_threshold']})",
        "",
        "hybridvr core build: " + ", ".join(sorted(
            {f"{r['core_build']['sha256']} ({r['core_build']['mtime']})"
             for r in report["results"] if r.get("core_build")}))
        + (f"; VTK {meta['vtk_version']} {VTK_CLASS} ({meta.get('vtk_window')} on {meta.get('gl_renderer')})"
           if meta.get("vtk_version") else "; VTK not run"),
        "",
        "| grid | cells | camera | renderer | seconds | VTK 1st Render s | stages s (hybridvr) | samples | "
        "composited | peak RSS MB | store peak MB | ratio VTK/hybridvr | PSNR dB | note |",
        "|---|---:|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in report["results"]:
        ok = r.get("ok")
        is_h = r["renderer"] == "hybridvr"
        seconds = fmt_seconds(r.get("seconds")) if ok else ("timeout" if r.get("timed_out") else "failed")
        note = r.get("note", "")
        if r.get("error"):
            note = _note(note, r["error"].splitlines()[0][:160])
        if not r.get("load", {}).get("quiet", True):
            note = _note(note, f"machine busy (load {r['load']['load1']})")
        if is_h and r.get("core_build") and len(builds) > 1:
            note = _note(note, f"core build {r['core_build']['sha256']}")
        if (r.get("other_cpu_share") or 0) > 0.05:
            note = _note(note, f"other processes used {100 * r['other_cpu_share']:.0f}% of the CPUs "
                               "during this worker")
        lines.append("| " + " | ".join([
            grid_label(r),
            f"{r['cells']:,}" if r.get("cells") else "",
            r["camera"],
            "hybridvr " + ("direct" if r["grid"] == "rectilinear" else "raster") if is_h else "VTK fixed-point",
            seconds,
            "" if is_h else fmt_seconds(r.get("seconds_first")),
            stage_text(r["stages"]) if is_h and ok else "",
            f"{r['samples']:.3g}" if is_h and ok else "",
            f"{r['samples_composited']:.3g}" if is_h and ok else "",
            f"{r['peak_rss_mb']:.0f}" if r.get("peak_rss_mb") else "",
            f"{r['sample_store_peak_bytes'] / 2**20:.0f}" if is_h and ok else "",
            f"{r['ratio']:.2f}x" if r.get("ratio") else "",
            ("inf" if r.get("psnr") == math.inf else f"{r['psnr']:.1f}") if r.get("psnr") is not None else "",
            note,
        ]) + " |")
    lines += ["", "seconds: hybridvr = wall time of render() (perf_counter; its stages from "
              "result.stats['seconds']), VTK = the Render() after the first (the first, with the mapper's "
              "setup, is the next column); ratio = VTK seconds / hybridvr seconds on the same grid and camera "
              "(the issue's target: >= 4); samples = samples written (stage 1 + stage 3), composited = "
              "samples_composited; PSNR of the VTK image against hybridvr's (8-bit RGB over black)."]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main

def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512], metavar="N",
                   help="uniform grids of N^3 nodes (default 128 256 512)")
    p.add_argument("--size", type=parse_size, default=(1024, 1024), help="image WIDTHxHEIGHT (1024x1024)")
    p.add_argument("--samples", type=int, default=1000, help="samples per ray S (1000)")
    p.add_argument("--cameras", nargs="+", choices=["outside", "inside"], default=["outside", "inside"])
    p.add_argument("--threads", type=int, default=2, help="threads for hybridvr and VTK (2)")
    p.add_argument("--repeat", type=int, default=1,
                   help="hybridvr renders per worker (best reported); VTK renders after the first (1)")
    p.add_argument("--dtype", choices=DTYPES, default="float64",
                   help="the grid scalars, for both renderers (float64; hybridvr's direct sampler reads "
                        "float64 and copies a float32 field to float64)")
    p.add_argument("--curvilinear", type=int, nargs="*", default=[200, 150, 100], metavar="N",
                   help="demo_curvilinear((N, N, N)) sizes to try in order, outside camera, hybridvr only, "
                        "until one renders within --curvilinear-timeout (default 200 150 100; none: skip)")
    p.add_argument("--curvilinear-timeout", type=float, default=120,
                   help="longest curvilinear render, s (120); the worker gets 60 s more to build the grid")
    p.add_argument("--vtk", action=argparse.BooleanOptionalAction, default=True,
                   help="also render with VTK (default on)")
    p.add_argument("--vtk-timeout", type=float, default=600, help="seconds per VTK worker (600)")
    p.add_argument("--vtk-python", help=f"interpreter with vtk (default: this one if it has vtk, "
                                        f"else {bu.DEFAULT_VTK_PYTHON})")
    p.add_argument("--timeout", type=float, default=900, help="seconds per hybridvr worker (900)")
    p.add_argument("--freeze", action=argparse.BooleanOptionalAction, default=True,
                   help="copy hybridvr (Python + compiled core) once at the start and run every "
                        "worker on that copy, so src/ edits during the run change nothing (on)")
    p.add_argument("--memory-limit-gb", type=float, default=20.0,
                   help="address-space limit of a hybridvr worker, 0 for none (20)")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON, help=f"output JSON ({DEFAULT_JSON})")
    p.add_argument("--markdown", type=Path, default=None,
                   help="the table as Markdown (default: the JSON's path with .md)")
    p.add_argument("--images", type=Path, default=DEFAULT_IMAGES, help=f"folder for the PNGs ({DEFAULT_IMAGES})")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help=f"field cache ({DEFAULT_CACHE})")
    p.add_argument("--load-threshold", type=float, default=0.5,
                   help="wait until the 1-minute load average is below this (0.5)")
    p.add_argument("--load-wait", type=float, default=60, help="longest wait for quiet, s (60)")
    p.add_argument("--table-from", type=Path, metavar="JSON",
                   help="only print the Markdown table of an earlier run's JSON")
    p.add_argument("--worker", choices=["hybridvr", "vtk", "field"], help=argparse.SUPPRESS)
    p.add_argument("--spec", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        spec = json.loads(args.spec if args.spec.lstrip().startswith("{")
                          else Path(args.spec).read_text())
        {"hybridvr": worker_hybridvr, "vtk": worker_vtk, "field": worker_field}[args.worker](spec)
        return 0

    markdown_path = args.markdown or args.json.with_suffix(".md")
    if args.table_from:
        table = markdown(json.loads(args.table_from.read_text()))
        print(table)
        if args.markdown:
            args.markdown.write_text(table + "\n")
        return 0
    if any(n < 2 for n in args.sizes) or any(n < 4 for n in args.curvilinear):
        p.error("--sizes need N >= 2, --curvilinear N >= 4")

    images = args.images
    images.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="hybridvr-bench-grids-"))
    vtk_python = None
    if args.vtk:
        vtk_python = find_vtk_python(args.vtk_python)
        if vtk_python is None:
            log(VTK_INSTALL_HINT)
            args.vtk = False
    import hybridvr

    frozen = freeze_hybridvr(work / "frozen") if args.freeze else None
    hybrid_env = {"OMP_NUM_THREADS": str(args.threads)}
    if frozen:
        hybrid_env[FROZEN_ENV] = str(frozen)
    vtk_env = {"VTK_DEFAULT_OPENGL_WINDOW": os.environ.get("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow"),
               "LP_NUM_THREADS": str(args.threads), "OMP_NUM_THREADS": str(args.threads)}

    width, height = args.size
    meta = {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine_text(), "cores": os.cpu_count(), "host": platform.node(),
        "python": sys.version.split()[0], "hybridvr_version": hybridvr.__version__,
        "vtk_python": vtk_python, "vtk_class": VTK_CLASS, "size": [width, height], "samples": args.samples,
        "threads": args.threads, "repeat": args.repeat, "dtype": args.dtype,
        "load_threshold": args.load_threshold, "frozen_hybridvr": bool(frozen),
        "hybridvr_python_sha": python_sources_sha((frozen / "hybridvr") if frozen
                                                  else Path(hybridvr.__file__).parent),
        "colormap": COLORMAP, "opacity_fractions": OPACITY_FRACTIONS, "unit_distance": UNIT_DISTANCE,
        "field": {"grid": f"uniform n^3 on [-1, 1]^3 (origin {list(ORIGIN)}, spacing 2/(n-1))",
                  "blobs (cx, cy, cz, sigma, height)": [list(b) for b in BLOBS],
                  "wave": f"{WAVE_AMPLITUDE} * (0.5 + 0.5 sin({WAVE[0][0]} x + {WAVE[0][1]}) "
                          f"cos({WAVE[1][0]} y + {WAVE[1][1]}) sin({WAVE[2][0]} z + {WAVE[2][1]}))",
                  "computed": f"float32 chunks of {FIELD_CHUNK} z layers, stored {args.dtype}"},
        "curvilinear": "hybridvr.demo.demo_curvilinear((N, N, N)), seed 0, default sampler",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    if not args.vtk:
        meta["vtk"] = "not run" if vtk_python is None else "disabled (--no-vtk)"
    report = {"meta": meta, "results": []}

    def record(r, base, note, load, png):
        scene = r.pop("scene", None)
        if scene:  # the hybridvr row keeps what VTK was handed
            r.update({k: scene[k] for k in ("clipping_range", "sample_distance", "unit_distance")})
        r.update({**base, "note": note, "load": load, "png": str(png) if png.exists() else None})
        report["results"].append(r)
        log(f"   -> {fmt_seconds(r.get('seconds'))} s (load {load['load1']:.2f})"
            + (f", ratio {r['ratio']:.2f}" if r.get("ratio") else "")
            + (f", PSNR {r['psnr']:.1f} dB" if r.get("psnr") else "")
            + (f"  [{r['error'].splitlines()[0][:200]}]" if r.get("error") else ""))
        for key, name in (("vtk_version", "vtk_version"), ("gl_renderer", "gl_renderer"),
                          ("window_class", "vtk_window")):
            if r.get(key):
                meta[name] = r[key]
        write_json(args.json, report)  # keep what we have if a later worker hangs

    for n in args.sizes:
        field = ensure_field(args.cache, n, args.dtype)
        info = field_info(field)
        for camera in args.cameras:
            base = {"grid": "rectilinear", "n": n, "camera": camera, "field_build_seconds": info["build_seconds"],
                    "density_range": info["range"]}
            tag = f"uniform{n}_{camera}"
            hybrid, scene = None, None
            for renderer in ["hybridvr"] + (["vtk"] if args.vtk else []):
                log(f"== uniform {n}^3, {camera}, {renderer}")
                load = wait_quiet(args.load_threshold, args.load_wait)
                png = images / f"grids_{tag}_{renderer}.png"
                png.unlink(missing_ok=True)
                spec = {"grid": "rectilinear", "n": n, "field": str(field), "camera": camera,
                        "size": [width, height], "samples": args.samples, "threads": args.threads,
                        "repeat": args.repeat, "png": str(png), "result": str(work / f"{tag}_{renderer}.json")}
                note = ""
                if renderer == "hybridvr":
                    spec["memory_limit_gb"] = args.memory_limit_gb or None
                    r = run_worker("hybridvr", spec, args.timeout, env=hybrid_env)
                    if r.get("ok"):
                        hybrid, scene = r, r["scene"]
                elif hybrid is None:
                    r = {"ok": False, "error": "no scene: the hybridvr render of this scene failed"}
                else:
                    spec["scene"] = scene
                    r = run_worker("vtk", spec, args.vtk_timeout, env=vtk_env, python=vtk_python)
                    r["sample_distance_hybridvr"] = scene["sample_distance"]
                    r["clipping_range"] = scene["clipping_range"]
                    if r.get("renders"):
                        r["ok"] = True
                        vtk_image = load_png(png) if png.exists() else None
                        if vtk_image is not None:
                            r["psnr"], r["mean_abs_diff"] = psnr(vtk_image, load_png(hybrid["png"]))
                            r["image_empty"] = bool(vtk_image.max() == 0)
                        if r.get("image_empty"):
                            note = _note(note, "VTK image is empty (all black): no ratio")
                        elif hybrid.get("seconds"):
                            r["ratio"] = r["seconds"] / hybrid["seconds"]
                            r["ratio_first"] = r["seconds_first"] / hybrid["seconds"]
                        if r.get("psnr") is not None and r["psnr"] < PSNR_LOW:
                            note = _note(note, f"images differ (PSNR < {PSNR_LOW:.0f} dB): see {images}")
                record(r, base, note, load, png)

    tried = []
    for n in args.curvilinear:
        log(f"== curvilinear {n}^3 nodes, outside, hybridvr (raster)")
        load = wait_quiet(args.load_threshold, args.load_wait)
        tag = f"curvilinear{n}_outside"
        png = images / f"grids_{tag}_hybridvr.png"
        png.unlink(missing_ok=True)
        spec = {"grid": "curvilinear", "n": n, "camera": "outside", "size": [width, height],
                "samples": args.samples, "threads": args.threads, "repeat": 1, "png": str(png),
                "result": str(work / f"{tag}_hybridvr.json"), "memory_limit_gb": args.memory_limit_gb or None}
        r = run_worker("hybridvr", spec, args.curvilinear_timeout + 60, env=hybrid_env)
        note = "default sampler (rasterized as hexahedra); no VTK comparison"
        too_slow = (r.get("timed_out") or not r.get("ok")
                    or (r.get("seconds") or 0) > args.curvilinear_timeout)
        if r.get("ok") and r["seconds"] > args.curvilinear_timeout:
            note = _note(note, f"over the {args.curvilinear_timeout:.0f} s limit")
        if tried:
            note = _note(note, "after " + ", ".join(tried))
        record(r, {"grid": "curvilinear", "n": n, "camera": "outside"}, note, load, png)
        if not too_slow:
            break
        why = ("timed out" if r.get("timed_out") else
               f"{r['seconds']:.0f} s" if r.get("ok") else "failed: " + (r.get("error") or "?").splitlines()[0][:80])
        tried.append(f"{n}^3 {why}")

    write_json(args.json, report)
    table = markdown(report)
    print(table)
    markdown_path.write_text(table + "\n")
    log(f"wrote {args.json} and {markdown_path}; images in {images}")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
