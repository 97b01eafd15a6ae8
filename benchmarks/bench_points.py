#!/usr/bin/env python3
"""Benchmark: hybridvr's kernel sampler on point clouds, with the default radius estimate and without it.

Renders ``hybridvr.demo.demo_points(n, seed=0)`` clouds (four Plummer-like clusters with a
``density`` field; see src/hybridvr/demo.py) with ``hybridvr.render`` (``sampler="auto"``, the
kernel sampler for a PointCloud) in the look of ``hybridvr demo --kind points``: the opacity
points ``hybridvr.cli.DEMO_POINTS_OPACITY`` and the inferno colormap spread over log10(density)
in ``hybridvr.cli.DEMO_POINTS_LOG_RANGE``, built as the CLI builds it.  Cameras: ``outside``
(``hybridvr.Camera.fit(bounds)``, no zoom) and ``inside`` (``Camera.inside(bounds,
view_angle=60)``: at the centre of the cloud's box, looking across it along +x).

Each scene is rendered twice, each time in a fresh worker subprocess (``--worker``) so that
peak RSS is per configuration:

* radius ``estimated``: the cloud has ``radius=None``, so render() estimates the kernel radius
  (radius_factor x the mean nearest-neighbour distance of 10,000 probes, a k-d tree over all
  points), inside its ``scene`` stage;
* radius ``given``: the cloud has ``radius=`` the value the renderer estimated (computed by the
  renderer's own function in the estimated worker, after its render), so the image is the same
  (the table checks it: PSNR against the estimated row's PNG) and the difference in ``scene``
  is the cost of the estimate.

Recorded per configuration: the wall time of render() (perf_counter) and its stages
(result.stats["seconds"]), make_cloud seconds (loading the cached arrays + PointCloud(...), not
in the render time), kernel_updates, elements_deferred, samples_composited,
sample_store_peak_bytes, peak RSS of the worker, the compiled core's build and the share of the
CPUs other processes used meanwhile.  The clouds are cached as .npy (positions + density)
under --cache, so reruns skip building them.  Helpers (workers, freezing, load wait, JSON)
come from benchmarks/bench_unstructured.py, as in benchmarks/bench_grids.py.

The full run (from the repository root; writes benchmarks/results/points.json and points.md)::

    python benchmarks/bench_points.py --points 1000000 10000000 --size 1024x1024 --samples 1000 \\
        --threads 2 --json benchmarks/results/points.json

(the same as plain ``python benchmarks/bench_points.py``).  Quick (seconds)::

    python benchmarks/bench_points.py --points 20000 --size 128x128 --samples 128 \\
        --json /tmp/points-quick.json --images /tmp/bench_points_quick

Reprint a table::

    python benchmarks/bench_points.py --table-from benchmarks/results/points.json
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
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_unstructured as bu  # noqa: E402  (helpers shared with the unstructured benchmark)
from bench_unstructured import (  # noqa: E402
    DEFAULT_CACHE, FIELD, FROZEN_ENV, core_build, fmt_seconds, freeze_hybridvr, import_frozen_hybridvr,
    load_png, log, machine_text, parse_size, peak_rss_mb, psnr, python_sources_sha, save_png, stage_text,
    wait_quiet, write_json)

DEFAULT_JSON = HERE / "results" / "points.json"
DEFAULT_IMAGES = Path("/tmp/bench_points")
SEED = 0                   # demo_points(n, seed=SEED)
COLORMAP = "inferno"       # the CLI's colormap for --kind points (no --colormap)
COLOR_STEPS = 16           # colours over DEMO_POINTS_LOG_RANGE, as hybridvr.cli builds them
INSIDE_VIEW_ANGLE = 60.0
RADII = ("estimated", "given")


def _mb(nbytes):
    mb = nbytes / 2**20
    return f"{mb:.0f}" if mb >= 10 else f"{mb:.2g}"


def _note(note, more):
    return (note + "; " if note else "") + more


# ----------------------------------------------------------------------------- data

def cloud_paths(cache, n):
    stem = Path(cache) / f"demo_points_{n}_seed{SEED}"
    return {"positions": stem.with_name(stem.name + "_positions.npy"),
            "density": stem.with_name(stem.name + "_density.npy"),
            "meta": stem.with_name(stem.name + ".json")}


def ensure_cloud(cache, n):
    """The cached ``demo_points(n, seed=SEED)`` arrays; built (once, in a subprocess, so this
    process stays small) if missing."""
    paths = cloud_paths(cache, n)
    if not all(p.exists() for p in paths.values()):
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", "cloud",
                        "--spec", json.dumps({"cache": str(cache), "n": n})], check=True)
    return paths


def worker_cloud(spec):
    n = spec["n"]
    paths = cloud_paths(spec["cache"], n)
    hybridvr = import_frozen_hybridvr()  # noqa: F841  (the same code as the renders, if frozen)
    from hybridvr.demo import demo_points

    log(f"building demo_points({n}, seed={SEED}) -> {paths['positions'].parent}")
    t0 = time.perf_counter()
    cloud = demo_points(n, seed=SEED)
    seconds = time.perf_counter() - t0
    positions = np.ascontiguousarray(cloud.positions, dtype=np.float64)
    density = np.ascontiguousarray(cloud.point_data[FIELD], dtype=np.float64)
    paths["positions"].parent.mkdir(parents=True, exist_ok=True)
    for key, array in (("positions", positions), ("density", density)):
        tmp = paths[key].with_name(paths[key].name + ".tmp.npy")
        np.save(tmp, array)
        os.replace(tmp, paths[key])
    meta = {"generator": "hybridvr.demo.demo_points", "n": n, "seed": SEED, "build_seconds": seconds,
            "bounds": [float(b) for b in cloud.bounds],
            "density_range": [float(density.min()), float(density.max())]}
    write_json(paths["meta"], meta)  # last: its presence means the arrays are complete
    log(f"  {n:,} points in {seconds:.1f} s, density {meta['density_range'][0]:.3g}..{meta['density_range'][1]:.3g}")


def cloud_info(paths):
    return json.loads(Path(paths["meta"]).read_text())


# ----------------------------------------------------------------------------- scene

def points_transfer_function(hybridvr):
    """The look of ``hybridvr demo --kind points`` (hybridvr.cli._demo_transfer_function
    without --colormap), from the CLI's own constants."""
    from hybridvr.cli import DEMO_POINTS_LOG_RANGE, DEMO_POINTS_OPACITY

    exponents = np.linspace(*DEMO_POINTS_LOG_RANGE, COLOR_STEPS)
    rgb = hybridvr.TransferFunction(colormap=COLORMAP, range=DEMO_POINTS_LOG_RANGE).color(exponents)
    colors = [(float(10.0**e), tuple(float(c) for c in row)) for e, row in zip(exponents, rgb)]
    return hybridvr.TransferFunction(colors=[(0.0, colors[0][1])] + colors, opacity=DEMO_POINTS_OPACITY)


def make_camera(hybridvr, bounds, name):
    if name == "outside":
        return hybridvr.Camera.fit(bounds)  # direction (-1,-1,-1), view_up +z, 30 degrees
    if name == "inside":
        return hybridvr.Camera.inside(bounds, view_angle=INSIDE_VIEW_ANGLE)  # the box centre, along +x
    raise SystemExit(f"unknown camera {name!r}: expected outside or inside")


def renderer_radius(hybridvr, cloud):
    """The kernel radius render() estimates for `cloud` (radius=None), by the renderer's own
    function (hybridvr.render._default_point_radius, one piece, serial)."""
    import importlib

    from hybridvr.parallel import SerialComm

    render_module = importlib.import_module("hybridvr.render")  # the module (hybridvr.render is the function)

    return float(render_module._default_point_radius(SerialComm(), [cloud], np.zeros(1, dtype=np.int64)))


# ----------------------------------------------------------------------------- workers

def run_worker(kind, spec, timeout, env=None):
    """``bench_unstructured.run_worker`` pointed at this script (it starts
    ``<its module's __file__> --worker KIND``), as benchmarks/bench_grids.py does."""
    saved = bu.__file__
    bu.__file__ = str(Path(__file__).resolve())
    try:
        return bu.run_worker(kind, spec, timeout, env=env)
    finally:
        bu.__file__ = saved


def worker_render(spec):
    """Render one configuration; write the result JSON and the PNG."""
    if spec.get("memory_limit_gb"):
        limit = int(spec["memory_limit_gb"] * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    hybridvr = import_frozen_hybridvr()

    out = {"renderer": "hybridvr", "sampler": "kernel (auto)", "ok": False, "python": sys.executable,
           "hybridvr_version": hybridvr.__version__, "core_build": core_build(),
           "hybridvr_file": hybridvr.__file__}
    peak = None

    def flush():
        out["peak_rss_mb"] = peak if peak is not None else peak_rss_mb()
        write_json(spec["result"], out)

    t0 = time.perf_counter()
    positions = np.load(spec["positions"])
    density = np.load(spec["density"])
    radius = spec.get("radius_value") if spec["radius"] == "given" else None
    cloud = hybridvr.PointCloud(positions, {FIELD: density}, radius=radius)
    out["make_cloud_seconds"] = time.perf_counter() - t0
    out["rss_after_load_mb"] = peak_rss_mb()
    out["points"] = int(cloud.num_points)
    out["radius_factor"] = float(cloud.radius_factor)
    if radius is not None:
        out["radius_value"] = float(radius)
    flush()  # a timeout still leaves the load time and size

    tf = points_transfer_function(hybridvr)
    camera = make_camera(hybridvr, cloud.bounds, spec["camera"])
    width, height = spec["size"]
    runs = []
    result = None
    for _ in range(spec["repeat"]):
        result = None  # free the previous frame's store first
        t = time.perf_counter()
        result = hybridvr.render(cloud, FIELD, camera=camera, transfer_function=tf, width=width, height=height,
                                 samples=spec["samples"], threads=spec["threads"])
        wall = time.perf_counter() - t
        s = result.stats
        runs.append({"seconds": wall, "stages": dict(s["seconds"]),
                     "stages_total": float(s["seconds"]["total"]),
                     "samples": int(s["samples_stage1"] + s["samples_stage3"]),
                     "samples_stage1": int(s["samples_stage1"]),
                     "samples_stage3": int(s["samples_stage3"]),
                     "samples_composited": int(s.get("samples_composited", 0)),
                     "kernel_updates": int(s.get("kernel_updates", 0)),
                     "elements_sampled": int(s["elements_sampled"]),
                     "elements_deferred": int(s["elements_deferred"]),
                     "sample_store_peak_bytes": int(s["sample_store_peak_bytes"])})
        out["runs"] = runs
        flush()
    best = min(runs, key=lambda r: r["seconds"])
    out.update(best)
    out["seconds_median"] = float(np.median([r["seconds"] for r in runs]))
    frame = result.frame
    out["scene"] = {
        "camera": {"position": camera.position.tolist(), "focal_point": camera.focal_point.tolist(),
                   "view_up": camera.view_up.tolist(), "view_angle": float(camera.view_angle)},
        "clipping_range": [float(frame.near), float(frame.far)], "size": [width, height],
        "bounds": [float(b) for b in cloud.bounds],
        "density_range": [float(np.min(density)), float(np.max(density))],
    }
    if spec.get("png"):
        save_png(spec["png"], result.image())
    peak = peak_rss_mb()  # the render's peak, before the radius computation below
    result = None
    if radius is None:
        # The radius render() used (it is not in the result): the renderer's own estimate,
        # timed on its own; the "given" worker renders with exactly this value.
        t = time.perf_counter()
        out["radius_value"] = renderer_radius(hybridvr, cloud)
        out["estimate_seconds"] = time.perf_counter() - t
        out["rss_after_estimate_mb"] = peak_rss_mb()
    out["ok"] = True
    flush()


# ----------------------------------------------------------------------------- table

def markdown(report):
    meta = report["meta"]
    results = report["results"]
    loads = [r["load"]["load1"] for r in results if "load" in r]
    builds = {r["core_build"]["sha256"] for r in results if r.get("core_build")}
    lines = [
        f"hybridvr kernel sampler, demo point clouds — {meta['date']} on {meta['machine']}",
        "",
        f"hybridvr.demo.demo_points(n, seed={meta['cloud']['seed']}); image {meta['size'][0]}x{meta['size'][1]}, "
        f"{meta['samples']} samples per ray, {meta['threads']} threads; best of {meta['repeat']} render(s) per "
        f"worker; transfer function: the `hybridvr demo --kind points` look; cameras: outside = Camera.fit, "
        f"inside = Camera.inside(view_angle={meta.get('inside_view_angle', INSIDE_VIEW_ANGLE):g}); 1-minute load "
        f"average at the start of each measurement {min(loads, default=0):.2f}-{max(loads, default=0):.2f} "
        f"(threshold {meta['load_threshold']})",
        "",
        "hybridvr core build: " + ", ".join(sorted(
            {f"{r['core_build']['sha256']} ({r['core_build']['mtime']})" for r in results if r.get("core_build")})),
        "",
        "| points | camera | radius | radius value | make_cloud s | render s | stages s | estimate s | "
        "kernel updates | elements deferred | samples composited | store peak MB | peak RSS MB | "
        "PSNR vs estimated dB | note |",
        "|---:|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        ok = r.get("ok")
        seconds = fmt_seconds(r.get("seconds")) if ok else ("timeout" if r.get("timed_out") else "failed")
        note = r.get("note", "")
        if r.get("error"):
            note = _note(note, r["error"].splitlines()[0][:160])
        if not r.get("load", {}).get("quiet", True):
            note = _note(note, f"machine busy (load {r['load']['load1']})")
        if r.get("core_build") and len(builds) > 1:
            note = _note(note, f"core build {r['core_build']['sha256']}")
        if (r.get("other_cpu_share") or 0) > 0.05:
            note = _note(note, f"other processes used {100 * r['other_cpu_share']:.0f}% of the CPUs "
                               "during this worker")
        p = r.get("psnr_vs_estimated")
        lines.append("| " + " | ".join([
            f"{r.get('points', r['n']):,}",
            r["camera"],
            r["radius"],
            f"{r['radius_value']:.4g}" if r.get("radius_value") else "",
            fmt_seconds(r.get("make_cloud_seconds")) if r.get("make_cloud_seconds") is not None else "",
            seconds,
            stage_text(r["stages"]) if ok else "",
            fmt_seconds(r["estimate_seconds"]) if r.get("estimate_seconds") is not None else "",
            f"{r['kernel_updates']:.3g}" if ok else "",
            f"{r['elements_deferred']:,}" if ok else "",
            f"{r['samples_composited']:.3g}" if ok else "",
            _mb(r["sample_store_peak_bytes"]) if ok else "",
            f"{r['peak_rss_mb']:.0f}" if r.get("peak_rss_mb") else "",
            ("same image" if p == math.inf else f"{p:.1f}") if p is not None else "",
            note,
        ]) + " |")
    lines += ["", "render s = wall time of render() (perf_counter); stages from result.stats['seconds'] (scene "
              "includes the default radius estimate when the radius is estimated: a k-d tree over all points); "
              "make_cloud s = loading the cached arrays + PointCloud(...), not in render s; estimate s = the "
              "renderer's radius estimate timed on its own after the render (the value the given row uses); "
              "kernel updates, elements deferred, samples composited, store peak = result.stats "
              "(kernel_updates, elements_deferred, samples_composited, sample_store_peak_bytes); peak RSS = "
              "the worker's VmHWM up to the end of render(); PSNR of the given row's image against the "
              "estimated row's (8-bit RGB)."]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main

def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", type=int, nargs="+", default=[1_000_000, 10_000_000], metavar="N",
                   help="demo_points(N) sizes (default 1000000 10000000)")
    p.add_argument("--size", type=parse_size, default=(1024, 1024), help="image WIDTHxHEIGHT (1024x1024)")
    p.add_argument("--samples", type=int, default=1000, help="samples per ray S (1000)")
    p.add_argument("--cameras", nargs="+", choices=["outside", "inside"], default=["outside", "inside"])
    p.add_argument("--radii", nargs="+", choices=list(RADII), default=list(RADII),
                   help="estimated: radius=None (render() estimates it); given: radius = that estimate "
                        "(needs estimated first; default both)")
    p.add_argument("--threads", type=int, default=2, help="render threads (2)")
    p.add_argument("--repeat", type=int, default=1, help="renders per worker (best reported) (1)")
    p.add_argument("--timeout", type=float, default=1800, help="seconds per worker (1800)")
    p.add_argument("--freeze", action=argparse.BooleanOptionalAction, default=True,
                   help="copy hybridvr (Python + compiled core) once at the start and run every "
                        "worker on that copy, so src/ edits during the run change nothing (on)")
    p.add_argument("--memory-limit-gb", type=float, default=20.0,
                   help="address-space limit of a worker, 0 for none (20)")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON, help=f"output JSON ({DEFAULT_JSON})")
    p.add_argument("--markdown", type=Path, default=None,
                   help="the table as Markdown (default: the JSON's path with .md)")
    p.add_argument("--images", type=Path, default=DEFAULT_IMAGES, help=f"folder for the PNGs ({DEFAULT_IMAGES})")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help=f"point cloud cache ({DEFAULT_CACHE})")
    p.add_argument("--load-threshold", type=float, default=0.5,
                   help="wait until the 1-minute load average is below this (0.5)")
    p.add_argument("--load-wait", type=float, default=60, help="longest wait for quiet, s (60)")
    p.add_argument("--table-from", type=Path, metavar="JSON",
                   help="only print the Markdown table of an earlier run's JSON")
    p.add_argument("--worker", choices=["render", "cloud"], help=argparse.SUPPRESS)
    p.add_argument("--spec", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        spec = json.loads(args.spec if args.spec.lstrip().startswith("{")
                          else Path(args.spec).read_text())
        {"render": worker_render, "cloud": worker_cloud}[args.worker](spec)
        return 0

    if args.table_from:
        table = markdown(json.loads(args.table_from.read_text()))
        print(table)
        if args.markdown:
            args.markdown.write_text(table + "\n")
        return 0
    if any(n < 2 for n in args.points):
        p.error("--points need N >= 2 (a radius estimate needs a neighbour)")
    markdown_path = args.markdown or args.json.with_suffix(".md")

    images = args.images
    images.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="hybridvr-bench-points-"))
    import hybridvr

    frozen = freeze_hybridvr(work / "frozen") if args.freeze else None
    env = {"OMP_NUM_THREADS": str(args.threads)}
    if frozen:
        env[FROZEN_ENV] = str(frozen)
        os.environ[FROZEN_ENV] = str(frozen)  # the cloud builder too

    from hybridvr.cli import DEMO_POINTS_LOG_RANGE, DEMO_POINTS_OPACITY

    width, height = args.size
    meta = {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine_text(), "cores": os.cpu_count(), "host": platform.node(),
        "python": sys.version.split()[0], "hybridvr_version": hybridvr.__version__,
        "size": [width, height], "samples": args.samples, "threads": args.threads, "repeat": args.repeat,
        "load_threshold": args.load_threshold, "frozen_hybridvr": bool(frozen),
        "hybridvr_python_sha": python_sources_sha((frozen / "hybridvr") if frozen
                                                  else Path(hybridvr.__file__).parent),
        "sampler": "auto (kernel)",
        "transfer_function": {"as": "hybridvr demo --kind points", "colormap": COLORMAP,
                              "colors_over_log10_density": list(DEMO_POINTS_LOG_RANGE), "color_steps": COLOR_STEPS,
                              "opacity": [list(p) for p in DEMO_POINTS_OPACITY], "unit_distance": "default"},
        "cameras": {"outside": "Camera.fit(bounds)", "inside": f"Camera.inside(bounds, view_angle={INSIDE_VIEW_ANGLE:g})"},
        "inside_view_angle": INSIDE_VIEW_ANGLE,
        "cloud": {"generator": "hybridvr.demo.demo_points", "seed": SEED, "field": FIELD},
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    report = {"meta": meta, "results": []}

    for n in args.points:
        paths = ensure_cloud(args.cache, n)
        info = cloud_info(paths)
        for camera in args.cameras:
            base = {"n": n, "camera": camera, "cloud_build_seconds": info["build_seconds"],
                    "density_range": info["density_range"]}
            estimated = None
            for radius in args.radii:
                tag = f"{n}_{camera}_{radius}"
                log(f"== {n:,} points, {camera}, radius {radius}")
                png = images / f"points_{tag}.png"
                png.unlink(missing_ok=True)
                note = ""
                if radius == "given" and not (estimated and estimated.get("radius_value")):
                    load = {"load1": round(os.getloadavg()[0], 2), "waited_s": 0.0, "quiet": True}
                    r = {"ok": False, "error": "no radius: the estimated render of this scene did not run or failed"}
                else:
                    load = wait_quiet(args.load_threshold, args.load_wait)
                    spec = {"positions": str(paths["positions"]), "density": str(paths["density"]),
                            "camera": camera, "radius": radius, "size": [width, height], "samples": args.samples,
                            "threads": args.threads, "repeat": args.repeat, "png": str(png),
                            "result": str(work / f"{tag}.json"), "memory_limit_gb": args.memory_limit_gb or None}
                    if radius == "given":
                        spec["radius_value"] = estimated["radius_value"]
                    r = run_worker("render", spec, args.timeout, env=env)
                    if radius == "estimated" and r.get("ok"):
                        estimated = r
                    if radius == "given" and r.get("ok") and png.exists() and estimated.get("png"):
                        r["psnr_vs_estimated"], r["mean_abs_diff_vs_estimated"] = psnr(
                            load_png(png), load_png(estimated["png"]))
                        if r["psnr_vs_estimated"] != math.inf:
                            note = _note(note, "image differs from the estimated row's")
                r.update({**base, "radius": radius, "note": note, "load": load,
                          "png": str(png) if png.exists() else None})
                report["results"].append(r)
                log(f"   -> {fmt_seconds(r.get('seconds'))} s (load {load['load1']:.2f})"
                    + (f", radius {r['radius_value']:.4g}" if r.get("radius_value") else "")
                    + (f"  [{r['error'].splitlines()[0][:200]}]" if r.get("error") else ""))
                write_json(args.json, report)  # keep what we have if a later worker hangs

    write_json(args.json, report)
    table = markdown(report)
    print(table)
    markdown_path.parent.mkdir(parents=True, exist_ok=True)
    markdown_path.write_text(table + "\n")
    log(f"wrote {args.json} and {markdown_path}; images in {images}")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
