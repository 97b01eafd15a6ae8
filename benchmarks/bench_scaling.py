#!/usr/bin/env python3
"""Benchmark: the hybrid scheme's balance at 25-400 ranks (the paper's Table 1 shape),
and the real-MPI speed-up on this machine.

1. **SimulatedComm(P)** plays P ranks in one process (docs/parallel.md) on
   ``demo_tets`` (rasterized) and ``demo_points`` (kernel sampler), camera outside and
   inside, and reports each stage's work per rank from ``stats["ranks"]`` (counters, not
   seconds: one process plays every rank, so its seconds are sums):

   - stage 1: ``samples_stage1 + elements_sampled`` (DESIGN "Stats");
   - exchange: ``bytes_sent + bytes_received`` per rank;
   - post-exchange (stage 3 and compositing): ``samples_kept + samples_received +
     samples_stage3``;
   - **predicted parallel efficiency** E = (mean W1 + mean W3) / (max W1 + max W3) over
     ranks, W1 and W3 the stage-1 and post-exchange work: the serial work over P times
     the bulk-synchronous time, if a stage-1 unit (a sample written or an element
     sampled) and a post-exchange unit (a sample sampled, kept or received, and
     composited) cost the same and the exchange is free (its bytes are listed instead);
   - ``tile bound``: the heaviest tile's predicted work over the mean part's, the best
     max/mean any partition into whole 16 x 16 tiles can reach when it is above 1.

2. **MPI**: ``mpiexec -n 1`` vs ``-n 2``, one thread per rank (OMP_NUM_THREADS=1), each
   rank loading the whole mesh and rendering ``mesh.split(size)[rank]``: seconds per
   stage (rank 0's, and the slowest rank's render) and the speed-up of the render's wall
   time (after a barrier, the slowest rank's).

Every configuration runs in a fresh worker subprocess; results go to JSON (rewritten
after each) and a Markdown table. Typical use (from the repository root)::

    python benchmarks/bench_scaling.py                       # the full run (about an hour here)
    python benchmarks/bench_scaling.py --ranks 25 --tets 20000 --points 20000 --size 256x256 \\
        --samples 200 --mpi-tets 20000 --json /tmp/scaling-quick.json --markdown /tmp/scaling-quick.md
    python benchmarks/bench_scaling.py --table-from benchmarks/results/scaling.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_points  # noqa: E402  (the cached demo_points clouds)
import bench_unstructured as bu  # noqa: E402  (cached demo_tets meshes, JSON, machine info)

DEFAULT_JSON = HERE / "results" / "scaling.json"
DEFAULT_MARKDOWN = HERE / "results" / "scaling.md"
FIELD = "density"
MPIEXEC = shutil.which("mpiexec") or str(Path(sys.executable).parent / "mpiexec")


def log(*parts):
    print(*parts, file=sys.stderr, flush=True)


def load_data(spec):
    import hybridvr

    if spec["sampler"] == "raster":
        with np.load(spec["mesh"]) as z:
            return hybridvr.UnstructuredMesh(z["points"], {"tetra": z["tetra"]}, point_data={FIELD: z["density"]})
    positions = np.load(spec["positions"])
    return hybridvr.PointCloud(positions, point_data={FIELD: np.load(spec["density"])})


def camera_for(hybridvr, bounds, name):
    return hybridvr.Camera.fit(bounds) if name == "outside" else hybridvr.Camera.inside(bounds)


# ----------------------------------------------------------------------------- workers

def worker_simulate(spec):
    """One SimulatedComm render; per-rank work counters and their summary."""
    import hybridvr
    from hybridvr.parallel import SimulatedComm, partition

    out = {"ok": False, "core_build": bu.core_build()}
    data = load_data(spec)
    camera = camera_for(hybridvr, data.bounds, spec["camera"])
    weights = {}
    cut = partition.partition_tiles

    def spy(w, parts):  # the predicted work per tile, for the tile bound
        weights["w"] = np.asarray(w, dtype=np.float64)
        return cut(w, parts)

    partition.partition_tiles = spy
    width, height = spec["size"]
    t0 = time.perf_counter()
    result = hybridvr.render(data, FIELD, camera=camera, width=width, height=height, samples=spec["samples"],
                             comm=SimulatedComm(spec["ranks"]))
    out["wall_seconds"] = time.perf_counter() - t0
    s = result.stats
    ranks = s["ranks"]

    def column(f):
        return np.array([f(r) for r in ranks], dtype=np.float64)

    w1 = column(lambda r: r["samples_stage1"] + r["elements_sampled"])
    w3 = column(lambda r: r["samples_kept"] + r["samples_received"] + r["samples_stage3"])
    traffic = column(lambda r: r["bytes_sent"] + r["bytes_received"])
    w = weights.get("w")
    out.update({
        "ok": True, "items": int(s["elements_sampled"] + s["elements_deferred"] + s["elements_culled"]),
        "stage1_max": float(w1.max()), "stage1_mean": float(w1.mean()),
        "post_max": float(w3.max()), "post_mean": float(w3.mean()),
        "post_exchange_imbalance": float(s["imbalance"]["post_exchange"]),
        "predicted_imbalance": float(s["imbalance"]["predicted"]),
        "stage1_imbalance": float(s["imbalance"]["stage1"]),
        "efficiency": float((w1.mean() + w3.mean()) / (w1.max() + w3.max())),
        "bytes_max": float(traffic.max()), "bytes_mean": float(traffic.mean()),
        "elements_sent_max": int(column(lambda r: r["elements_sent"]).max()),
        "elements_received_max": int(column(lambda r: r["elements_received"]).max()),
        "samples_stage1": int(s["samples_stage1"]), "samples_stage3": int(s["samples_stage3"]),
        "samples_sent": int(s["samples_sent"]), "elements_deferred": int(s["elements_deferred"]),
        "tile_bound": float(w.max() / (w.sum() / spec["ranks"])) if w is not None and w.sum() > 0 else None,
        "seconds": dict(s["seconds"]), "peak_rss_mb": bu.peak_rss_mb(),
    })
    bu.write_json(spec["result"], out)


def worker_mpi(spec):
    """Under mpiexec: every rank loads the mesh, renders its piece; rank 0 writes."""
    import hybridvr
    from hybridvr.parallel import MPIComm

    comm = MPIComm()
    data = load_data(spec)
    camera = camera_for(hybridvr, data.bounds, spec["camera"])
    piece = data.split(comm.size)[comm.rank] if comm.size > 1 else data
    width, height = spec["size"]
    runs = []
    for _ in range(spec["repeat"]):
        comm.barrier()
        t0 = time.perf_counter()
        result = hybridvr.render(piece, FIELD, camera=camera, width=width, height=height, samples=spec["samples"],
                                 comm=comm, threads=spec["threads"])
        wall = time.perf_counter() - t0
        walls = comm.comm.allgather(wall)
        own = comm.comm.allgather(dict(result.stats["seconds"]) if result is not None else None)
        if comm.rank == 0:
            seconds = result.stats["seconds"]
            slowest = {k: max(o[k] for o in own if o is not None) for k in seconds} if all(own) else None
            runs.append({"seconds": max(walls), "stages": dict(seconds), "stages_slowest": slowest,
                         "imbalance": result.stats["imbalance"],
                         "samples": int(result.stats["samples_stage1"] + result.stats["samples_stage3"])})
        result = None
    if comm.rank == 0:
        best = min(runs, key=lambda r: r["seconds"])
        bu.write_json(spec["result"], {"ok": True, "ranks": comm.size, "threads": spec["threads"], **best, "runs": runs,
                                       "core_build": bu.core_build(), "peak_rss_mb_rank0": bu.peak_rss_mb()})
    comm.barrier()


def run_worker(argv, spec, timeout):
    """A worker subprocess of this script; returns its result dict."""
    result = Path(spec["result"])
    result.unlink(missing_ok=True)
    spec_file = result.with_suffix(".spec.json")
    bu.write_json(spec_file, spec)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", argv, "--spec", str(spec_file)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the worker's own process group only
        output, _ = proc.communicate()
        return {"ok": False, "error": f"timed out after {timeout} s"}
    data = json.loads(result.read_text()) if result.exists() else {"ok": False}
    data["worker_wall_seconds"] = time.perf_counter() - t0
    data["load_after"] = round(os.getloadavg()[0], 2)
    if proc.returncode != 0:
        data["ok"] = False
        data["error"] = f"worker exited with {proc.returncode}: " + "\n".join(output.strip().splitlines()[-6:])
    return data


def run_mpi(spec, ranks, timeout):
    result = Path(spec["result"])
    result.unlink(missing_ok=True)
    spec_file = result.with_suffix(".spec.json")
    bu.write_json(spec_file, spec)
    cmd = [MPIEXEC, "-n", str(ranks), sys.executable, str(Path(__file__).resolve()), "--worker", "mpi",
           "--spec", str(spec_file)]
    env = {**os.environ, "OMP_NUM_THREADS": str(spec["threads"])}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the job's own process group only
        output, _ = proc.communicate()
        return {"ok": False, "error": f"timed out after {timeout} s"}
    data = json.loads(result.read_text()) if result.exists() else {"ok": False}
    data["job_wall_seconds"] = time.perf_counter() - t0
    if proc.returncode != 0:
        data["ok"] = False
        data["error"] = f"mpiexec exited with {proc.returncode}: " + "\n".join(output.strip().splitlines()[-6:])
    return data


# ----------------------------------------------------------------------------- tables

def fmt(x, digits=3):
    if x is None:
        return ""
    if isinstance(x, float) and abs(x) >= 1e4:
        return f"{x:.3g}"
    return f"{x:.{digits}f}" if isinstance(x, float) else f"{x:,}"


def markdown(report):
    meta = report["meta"]
    earlier = meta.get("simulated_run")
    lines = [f"hybridvr scaling — {meta['date']} on {meta['machine']}", "",
             f"image {meta['size'][0]}x{meta['size'][1]}, {meta['samples']} samples per ray; "
             f"core build {meta.get('core_sha', '?')}"
             + (f"; SimulatedComm rows from the run of {earlier['date']}" if earlier else ""), "",
             "SimulatedComm (work counters per rank; W1 = stage 1, W3 = post-exchange):", "",
             "| sampler | items | camera | ranks | max W1 | max W3 | mean W3 | post-exchange max/mean "
             "| predicted max/mean | tile bound | efficiency | MB/rank max | MB/rank mean | elements recv max "
             "| wall s |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in report["simulated"]:
        if not r.get("ok"):
            lines.append(f"| {r['sampler']} |  | {r['camera']} | {r['ranks']} | failed: {r.get('error', '?')[:80]} "
                         "|  |  |  |  |  |  |  |  |  |  |")
            continue
        lines.append(
            f"| {r['sampler']} | {r['items']:,} | {r['camera']} | {r['ranks']} | {r['stage1_max']:.3g} "
            f"| {r['post_max']:.3g} | {r['post_mean']:.3g} | {r['post_exchange_imbalance']:.3f} "
            f"| {r['predicted_imbalance']:.3f} | {fmt(r['tile_bound'], 2)} | {r['efficiency']:.3f} "
            f"| {r['bytes_max'] / 1e6:.1f} | {r['bytes_mean'] / 1e6:.1f} | {r['elements_received_max']:,} "
            f"| {r['wall_seconds']:.0f} |")
    if report.get("mpi"):
        lines += ["", "MPI on this machine (mpiexec; seconds of the slowest rank's render, stages of rank 0 / "
                  "the slowest rank; speed-up over 1 rank x 1 thread):", "",
                  "| camera | ranks x threads | render s | scene | stage 1 | partition | exchange | stage 3 | collect "
                  "| post-exchange max/mean | speed-up |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in report["mpi"]:
            if not r.get("ok"):
                lines.append(f"| {r['camera']} | {r['ranks']} | failed: {r.get('error', '?')[:80]} "
                             "|  |  |  |  |  |  |  |  |")
                continue
            st, slow = r["stages"], r.get("stages_slowest") or r["stages"]

            def both(k):
                return f"{st[k]:.2f} / {slow[k]:.2f}" if r["ranks"] > 1 else f"{st[k]:.2f}"

            lines.append(f"| {r['camera']} | {r['ranks']} x {r.get('threads', 1)} | {r['seconds']:.2f} "
                         f"| {both('scene')} | {both('stage1')} "
                         f"| {both('partition')} | {both('exchange')} | {both('stage3')} | {both('collect')} "
                         f"| {r['imbalance']['post_exchange']:.3f} | {fmt(r.get('speedup'), 2)} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main

def parse_size(text):
    w, h = text.lower().split("x")
    return int(w), int(h)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ranks", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    p.add_argument("--samplers", nargs="+", default=["raster", "kernel"], choices=["raster", "kernel"])
    p.add_argument("--cameras", nargs="+", default=["outside", "inside"], choices=["outside", "inside"])
    p.add_argument("--tets", type=int, default=1_000_000, help="demo_tets(target_tets=N) for the raster rows")
    p.add_argument("--points", type=int, default=1_000_000, help="demo_points(N) for the kernel rows")
    p.add_argument("--size", type=parse_size, default=(1024, 1024))
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--mpi-tets", type=int, default=1_000_000, help="mesh of the MPI speed-up (0: skip it)")
    p.add_argument("--mpi-cameras", nargs="+", default=["outside", "inside"], choices=["outside", "inside"])
    p.add_argument("--repeat", type=int, default=2, help="MPI renders per job (the fastest is reported)")
    p.add_argument("--cache", type=Path, default=bu.DEFAULT_CACHE)
    p.add_argument("--json", type=Path, default=DEFAULT_JSON)
    p.add_argument("--markdown", type=Path, default=DEFAULT_MARKDOWN)
    p.add_argument("--timeout", type=float, default=3600, help="seconds per worker")
    p.add_argument("--table-from", type=Path, help="print the table of an earlier JSON and exit")
    p.add_argument("--only-mpi", action="store_true",
                   help="run the MPI part only, keeping the SimulatedComm rows of --json")
    p.add_argument("--worker", choices=["simulate", "mpi"], help=argparse.SUPPRESS)
    p.add_argument("--spec", help=argparse.SUPPRESS)
    args = p.parse_args()

    if args.worker:
        spec = json.loads(Path(args.spec).read_text())
        (worker_simulate if args.worker == "simulate" else worker_mpi)(spec)
        return 0
    if args.table_from:
        print(markdown(json.loads(args.table_from.read_text())))
        return 0

    import hybridvr

    work = Path(tempfile.mkdtemp(prefix="hybridvr-scaling-"))
    width, height = args.size
    meta = {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"), "machine": bu.machine_text(),
            "size": [width, height], "samples": args.samples, "hybridvr_version": hybridvr.__version__,
            "core_sha": bu.core_build()["sha256"], "command": " ".join([Path(sys.executable).name, *sys.argv]),
            "data": {"raster": f"hybridvr.demo.demo_tets(target_tets={args.tets}, seed={bu.SEED}, jitter={bu.JITTER})",
                     "kernel": f"hybridvr.demo.demo_points({args.points}, seed={bench_points.SEED})"}}
    report = {"meta": meta, "simulated": [], "mpi": []}
    if args.only_mpi:
        earlier = json.loads(args.json.read_text())
        report["simulated"] = earlier["simulated"]
        meta["simulated_run"] = {k: earlier["meta"].get(k) for k in ("date", "core_sha", "command")}
        args.samplers = []
    sources = {}
    if "raster" in args.samplers or args.mpi_tets:
        sources["raster"] = {"mesh": str(bu.ensure_mesh(args.cache, args.tets))}
    if "kernel" in args.samplers:
        paths = bench_points.ensure_cloud(args.cache, args.points)
        sources["kernel"] = {"positions": str(paths["positions"]), "density": str(paths["density"])}

    for sampler in args.samplers:
        for camera in args.cameras:
            for ranks in args.ranks:
                log(f"== SimulatedComm({ranks}), {sampler}, {camera}")
                spec = {**sources[sampler], "sampler": sampler, "camera": camera, "ranks": ranks,
                        "size": [width, height], "samples": args.samples,
                        "result": str(work / f"sim_{sampler}_{camera}_{ranks}.json")}
                r = run_worker("simulate", spec, args.timeout)
                r.update(sampler=sampler, camera=camera, ranks=ranks)
                report["simulated"].append(r)
                log(f"   post-exchange {r.get('post_exchange_imbalance', float('nan')):.3f}, "
                    f"efficiency {r.get('efficiency', float('nan')):.3f}, {r.get('wall_seconds', 0):.0f} s"
                    + (f"  [{r['error'][:200]}]" if r.get("error") else ""))
                bu.write_json(args.json, report)

    if args.mpi_tets:
        mesh = str(bu.ensure_mesh(args.cache, args.mpi_tets))
        for camera in args.mpi_cameras:
            base = None
            # 1 x 1 is the baseline, 2 x 1 the measurement, 1 x 2 (threads) this machine's ceiling.
            for ranks, threads in ((1, 1), (2, 1), (1, 2)):
                log(f"== mpiexec -n {ranks}, {camera}, {args.mpi_tets} tets, {threads} thread(s) per rank")
                spec = {"mesh": mesh, "sampler": "raster", "camera": camera, "size": [width, height],
                        "samples": args.samples, "repeat": args.repeat, "threads": threads,
                        "result": str(work / f"mpi_{camera}_{ranks}x{threads}.json")}
                r = run_mpi(spec, ranks, args.timeout)
                r.update(camera=camera, ranks=ranks, threads=threads, tets=args.mpi_tets)
                if r.get("ok") and ranks == 1 and threads == 1:
                    base = r["seconds"]
                if r.get("ok") and base:
                    r["speedup"] = base / r["seconds"]
                report["mpi"].append(r)
                log(f"   {r.get('seconds', float('nan')):.2f} s" + (f", speed-up {r['speedup']:.2f}" if r.get("speedup")
                                                                     else "")
                    + (f"  [{r['error'][:300]}]" if r.get("error") else ""))
                bu.write_json(args.json, report)

    bu.write_json(args.json, report)
    table = markdown(report)
    print(table)
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(table + "\n")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
