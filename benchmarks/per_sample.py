#!/usr/bin/env python3
"""Per-sample microbenchmark: nanoseconds per sample per thread of each inner loop.

Each phase runs on one thread (``_core.set_num_threads(1)``) on a scene that keeps the
loop busy, and is timed as the best of ``--repeat`` runs in CPU seconds of the process
(so a busy machine inflates the numbers less than wall time would):

- ``composite``: classification + front-to-back blending of a full sample store (a
  tet mesh sampled in stage 1 first, then ``_core.composite`` alone), per sample composited;
- ``raster stage 1``: ``_core.rasterize_stage1`` with every element small, per sample written
  (the per-element setup is reported apart: the same call on a mesh of the same elements
  seen from so far away that each owns about one sample);
- ``raster stage 3``: the fused stage 3 (``composite(..., works=[raster_work])``) minus the
  compositing of the same samples, per sample written;
- ``direct stage 1``: ``_core.direct_stage1`` with every brick small on a grid like the
  speed issue's (``--grid`` n^3 nodes on [-1, 1]^3, two Gaussian blobs and a sine term,
  ``--grid-dtype``, outside camera), per sample written;
- ``direct stage 3``: the fused stage 3 with ``direct_work`` minus the compositing of the
  same samples, per sample written;
- ``direct stage 1, zero opacity below 40 %``: the same stage 1 with transparent bricks
  skipped (``--no-skip``: not), per sample the grid holds (the skipped bricks are the saving);

The budgets are those of the speed issues (compositing <= 1.5 ns, raster sampling <= 3 ns,
direct path <= 2 ns). ``--phases`` picks the raster phases, the direct ones or both.
Prints a Markdown table and writes JSON (``benchmarks/results/per_sample.json``).

    python benchmarks/per_sample.py                  # default scene
    python benchmarks/per_sample.py --quick          # smaller, for a smoke run
    python benchmarks/per_sample.py --phases direct --size 384 --grid 128
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import hybridvr
from hybridvr import _core
from hybridvr.demo import demo_tets
from hybridvr.transfer import TransferFunction

HERE = Path(__file__).resolve().parent


def best_seconds(f, repeat):
    """Best of `repeat` calls in CPU seconds of this process: the phases run on one
    thread, so this is their time on a core, without the waits of a busy machine."""
    best = float("inf")
    result = None
    for _ in range(repeat):
        t = time.process_time()
        result = f()
        best = min(best, time.process_time() - t)
    return best, result


def scene(tets, size, samples, shrink=1.0):
    """The demo mesh in a frame fitted to [-1, 1]^3; shrink > 1 scales the mesh down in
    that frame (so each element owns fewer samples)."""
    d = demo_tets(target_tets=tets, seed=0)
    mesh = hybridvr.UnstructuredMesh(d["points"] / shrink, {"tetra": d["tetra"]}, point_data=d["point_data"])
    bounds = (-1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
    values = d["point_data"]["density"]
    lo, hi = float(values.min()), float(values.max())
    # A faint transfer function (no early termination): every sample is composited.
    tf = TransferFunction(colormap="inferno", opacity=[(lo, 0.0), (lo + 0.25 * (hi - lo), 0.01), (hi, 0.05)])
    tables = tf.tables((lo, hi), (lo, hi))
    frame = hybridvr.Camera.fit(bounds).frame(bounds, size, size, samples)
    arrays = _core.MeshArrays(frame.world_to_camera(mesh.points), mesh.points, mesh.connectivity, mesh.offsets,
                              mesh.cell_types, [np.ascontiguousarray(values, dtype=float)], [True])
    return frame, tables, arrays, mesh.num_cells


def composite(store, frame, tables, works=None):
    options = _core.CompositeOptions(tables.core(), unit_distance=0.04, early_termination=1.0)
    if works is None:
        return _core.composite(store, frame.core, options)
    return _core.stage3_composite(works, store, frame.core, options)


def grid_density(n, dtype):
    """The speed issue's field on n^3 nodes over [-1, 1]^3, indexed [k, j, i]: two
    Gaussian blobs plus a sine term (bench_grids.py's kind of density, smaller)."""
    c = np.linspace(-1.0, 1.0, n)
    z, y, x = c[:, None, None], c[None, :, None], c[None, None, :]
    blobs = np.exp(-((x - 0.4) ** 2 + (y - 0.3) ** 2 + (z - 0.2) ** 2) / (2 * 0.22 ** 2)) + \
        0.7 * np.exp(-((x + 0.45) ** 2 + (y + 0.2) ** 2 + (z - 0.35) ** 2) / (2 * 0.28 ** 2))
    wave = 0.075 * (1.0 + np.sin(6.0 * x + 0.3) * np.cos(5.0 * y) * np.sin(4.0 * z + 0.7))
    return (blobs + wave).astype(dtype)


def grid_scene(n, dtype, size, samples):
    """The grid of grid_density as the direct sampler sees it (render's reference point
    and basis), from the outside camera."""
    values = grid_density(n, dtype)
    grid = hybridvr.RectilinearGrid.uniform((n, n, n), (-1.0, -1.0, -1.0), (2.0 / (n - 1),) * 3,
                                            point_data={"density": values}, order="zyx")
    bounds = grid.bounds
    frame = hybridvr.Camera.fit(bounds).frame(bounds, size, size, samples)
    reference = np.asarray(bounds[0::2], dtype=np.float64)
    basis = np.ascontiguousarray(np.stack([frame.position - reference, frame.right, frame.up, frame.forward]))
    axes = [np.ascontiguousarray(a - r) for a, r in zip(grid.axes, reference)]
    field = grid.point_data["density"]
    arrays = _core.GridArrays(*axes, [field], [True], [True, True, True])
    return frame, basis, arrays, field


def grid_tables(field, fractions):
    lo, hi = float(field.min()), float(field.max())
    tf = TransferFunction(colormap="inferno", opacity=[(lo + f * (hi - lo), a) for f, a in fractions])
    return tf.tables((lo, hi), (lo, hi))


def run_direct(args):
    rows = []
    frame, basis, grid, field = grid_scene(args.grid, args.grid_dtype, args.size, args.samples)
    # Faint (no early termination, every sample composited), and nowhere exactly zero.
    faint = grid_tables(field, [(0.0, 0.002), (0.25, 0.01), (1.0, 0.05)])

    def stage1(tables, skip=False):
        store = _core.SampleStore(frame.width, frame.height, frame.samples, 1)
        _, stats = _core.direct_stage1(store, grid, frame.core, basis, 2**62, tables.opacity_table,
                                       tables.opacity_domain, 0, skip_transparent=skip)
        return store, stats

    t1, (store, stats1) = best_seconds(lambda: stage1(faint), args.repeat)
    written = int(stats1["samples_written"])
    t_comp, (_, cstats) = best_seconds(lambda: composite(store, frame, faint), args.repeat)
    composited = int(cstats["samples_composited"])
    del store
    rows.append({"phase": f"direct stage 1 ({args.grid}^3 {args.grid_dtype}, all bricks small)", "seconds": t1,
                 "samples": written, "ns_per_sample": 1e9 * t1 / max(written, 1), "budget_ns": 2.0,
                 "elements": int(stats1["elements_sampled"])})

    def stage3():
        store = _core.SampleStore(frame.width, frame.height, frame.samples, 1)
        return composite(store, frame, faint, works=[_core.direct_work([grid], [None], frame.core, basis)])

    t3, (_, s3) = best_seconds(stage3, args.repeat)
    rows.append(fused_sampling_row("direct stage 3 fused (sampling part)", t3, s3, t_comp, composited, 2.0))

    # Zero opacity over the lower 40 % of the range (the issue's own opacity, 0 at the
    # minimum only, leaves no brick transparent), then up to 0.9.
    issue = grid_tables(field, [(0.0, 0.0), (0.4, 0.0), (1.0, 0.9)])
    t_issue, (store, s_issue) = best_seconds(lambda: stage1(issue, not args.no_skip), args.repeat)
    del store
    rows.append({"phase": "direct stage 1, zero opacity below 40 % (per sample of the grid)", "seconds": t_issue,
                 "samples": int(s_issue["samples_written"]), "ns_per_sample": 1e9 * t_issue / max(written, 1),
                 "budget_ns": 2.0, "elements": int(s_issue["elements_sampled"]),
                 "elements_transparent": int(s_issue.get("elements_transparent", 0))})
    return rows


def fused_sampling_row(phase, fused_seconds, stats, composite_seconds, composited, budget_ns):
    """A fused stage 3's sampling part: its seconds less the compositing of as many
    samples, at the rate the compositing phase measured alone."""
    samples = int(stats["samples_written"])
    sampling = max(fused_seconds - composite_seconds * samples / max(composited, 1), 0.0)
    return {"phase": phase, "seconds": sampling, "samples": samples, "ns_per_sample": 1e9 * sampling / max(samples, 1),
            "budget_ns": budget_ns, "fused_seconds": fused_seconds,
            "ns_per_sample_all_in": 1e9 * fused_seconds / max(samples, 1)}


def run(args):
    _core.set_num_threads(1)
    rows = []
    if args.phases in ("direct", "all"):
        rows += run_direct(args)
    if args.phases == "direct":
        return rows
    frame, tables, arrays, cells = scene(args.tets, args.size, args.samples)
    everything = np.arange(cells, dtype=np.int64)

    def stage1():
        store = _core.SampleStore(frame.width, frame.height, frame.samples, 1)
        _, stats, _ = _core.rasterize_stage1(store, arrays, frame.core, 2**62, False, tables.opacity_table,
                                             tables.opacity_domain, 0, 0)
        return store, stats

    t1, (store, stats1) = best_seconds(stage1, args.repeat)
    written = int(stats1["samples_written"])
    t_comp, (_, cstats) = best_seconds(lambda: composite(store, frame, tables), args.repeat)
    composited = int(cstats["samples_composited"])
    rows.append({"phase": "composite", "seconds": t_comp, "samples": composited,
                 "ns_per_sample": 1e9 * t_comp / max(composited, 1), "budget_ns": 1.5})
    rows.append({"phase": "raster stage 1 (all elements small)", "seconds": t1, "samples": written,
                 "ns_per_sample": 1e9 * t1 / max(written, 1), "budget_ns": 3.0,
                 "elements": cells, "ns_per_element": 1e9 * t1 / cells})
    del store

    def stage3():
        store = _core.SampleStore(frame.width, frame.height, frame.samples, 1)
        return composite(store, frame, tables, works=[_core.raster_work(arrays, frame.core, everything)])

    t3, (_, s3) = best_seconds(stage3, args.repeat)
    rows.append(fused_sampling_row("raster stage 3 fused (sampling part)", t3, s3, t_comp, composited, 3.0))

    # Per-element setup: the same mesh seen from far away (about a sample per element).
    far_frame, _, far_arrays, _ = scene(args.tets, args.size, args.samples, shrink=12.0)

    def setup():
        store = _core.SampleStore(far_frame.width, far_frame.height, far_frame.samples, 1)
        _, stats, _ = _core.rasterize_stage1(store, far_arrays, far_frame.core, 2**62, False,
                                             tables.opacity_table, tables.opacity_domain, 0, 0)
        return stats

    t_setup, s_setup = best_seconds(setup, args.repeat)
    rows.append({"phase": "raster per-element setup (far view)", "seconds": t_setup,
                 "samples": int(s_setup["samples_written"]), "elements": cells,
                 "ns_per_element": 1e9 * t_setup / cells, "ns_per_sample": None, "budget_ns": None})
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tets", type=int, default=200_000)
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--grid", type=int, default=128, help="nodes per axis of the direct path's grid")
    p.add_argument("--grid-dtype", default="float32", choices=("float32", "float64"))
    p.add_argument("--no-skip", action="store_true", help="direct stage 1, zero opacity below 40 %%: no transparent-brick skipping")
    p.add_argument("--phases", default="all", choices=("raster", "direct", "all"))
    p.add_argument("--quick", action="store_true", help="a small scene (smoke run)")
    p.add_argument("--json", default=str(HERE / "results" / "per_sample.json"))
    args = p.parse_args(argv)
    if args.quick:
        args.tets, args.size, args.samples, args.repeat, args.grid = 20_000, 128, 200, 1, 32
    rows = run(args)
    level = _core.simd_level() if hasattr(_core, "simd_level") else None
    meta = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cpu": platform.processor() or platform.machine(),
            "load_average": os.getloadavg()[0], "simd": level, "tets": args.tets, "size": args.size,
            "samples": args.samples, "grid": args.grid,
            "grid_dtype": args.grid_dtype, "threads": 1}
    print(f"per-sample costs, 1 thread, {args.tets} tets, {args.size}^2 x {args.samples}, simd {level}, "
          f"load {meta['load_average']:.2f}\n")
    print("| phase | seconds | samples | ns/sample | budget ns | ns/element |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        ns = "" if r["ns_per_sample"] is None else f"{r['ns_per_sample']:.2f}"
        budget = "" if r["budget_ns"] is None else f"{r['budget_ns']}"
        per_el = f"{r['ns_per_element']:.0f}" if "ns_per_element" in r else ""
        if "elements_transparent" in r:
            per_el = f"{r['elements_transparent']} of {r['elements'] + r['elements_transparent']} bricks transparent"
        print(f"| {r['phase']} | {r['seconds']:.3f} | {r['samples']:.3g} | {ns} | {budget} | {per_el} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
