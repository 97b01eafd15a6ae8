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

The budgets are those of the speed issue (compositing <= 1.5 ns, raster sampling <= 3 ns).
Prints a Markdown table and writes JSON (``benchmarks/results/per_sample.json``).

    python benchmarks/per_sample.py                  # default scene
    python benchmarks/per_sample.py --quick          # smaller, for a smoke run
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
    transfer = _core.TransferTables(tables.color_table, tables.color_domain, tables.opacity_table, tables.opacity_domain)
    options = _core.CompositeOptions(transfer, unit_distance=0.04, early_termination=1.0)
    if works is None:
        return _core.composite(store, frame.core, options)
    return _core.stage3_composite(works, store, frame.core, options)


def run(args):
    _core.set_num_threads(1)
    rows = []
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
    samples3 = int(s3["samples_written"])
    sampling3 = max(t3 - t_comp * samples3 / max(composited, 1), 0.0)
    rows.append({"phase": "raster stage 3 fused (sampling part)", "seconds": sampling3, "samples": samples3,
                 "ns_per_sample": 1e9 * sampling3 / max(samples3, 1), "budget_ns": 3.0,
                 "fused_seconds": t3, "ns_per_sample_all_in": 1e9 * t3 / max(samples3, 1)})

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
    p.add_argument("--quick", action="store_true", help="a small scene (smoke run)")
    p.add_argument("--json", default=str(HERE / "results" / "per_sample.json"))
    args = p.parse_args(argv)
    if args.quick:
        args.tets, args.size, args.samples, args.repeat = 20_000, 128, 200, 1
    rows = run(args)
    level = _core.simd_level() if hasattr(_core, "simd_level") else None
    meta = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cpu": platform.processor() or platform.machine(),
            "load_average": os.getloadavg()[0], "simd": level, "tets": args.tets, "size": args.size,
            "samples": args.samples, "threads": 1}
    print(f"per-sample costs, 1 thread, {args.tets} tets, {args.size}^2 x {args.samples}, simd {level}, "
          f"load {meta['load_average']:.2f}\n")
    print("| phase | seconds | samples | ns/sample | budget ns | ns/element |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        ns = "" if r["ns_per_sample"] is None else f"{r['ns_per_sample']:.2f}"
        budget = "" if r["budget_ns"] is None else f"{r['budget_ns']}"
        per_el = f"{r['ns_per_element']:.0f}" if "ns_per_element" in r else ""
        print(f"| {r['phase']} | {r['seconds']:.3f} | {r['samples']:.3g} | {ns} | {budget} | {per_el} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
