#!/usr/bin/env python3
"""Benchmark: hybridvr view's latency, measured by a websocket client as a page sees it.

For each data set (the demo tet mesh of ``--tets`` tets) a viewer serves in this
process (``hybridvr.viewer.view``, in one process) and an aiohttp client plays the page:

- preview: an orbit event (a 5 px drag) -> its preview frame arrives (reduced size and
  samples: ``PREVIEW_SCALE`` of each; rendered from the stand-in grid of
  ``hybridvr.viewer.proxy`` where the viewer builds one, ``--preview-grid``);
- full after release: the "end" event (mouse released) -> the full frame arrives;
- preview during a full frame: an "end" starts a full frame, 0.1 s later an orbit event
  comes; the time from that event to its preview includes cancelling the full frame in
  progress (the core's cancel flag).

Times are from sending the event to having the PNG (render, PNG encoding, transfer),
the median and the maximum over ``--repeats``; beside them, the same preview and full
frames rendered by ``hybridvr.render`` alone in the same run, and the ratios (the
viewer's own cost: PNG encoding, the websocket, the scheduling); the preview of the mesh
itself (what a preview costs without the stand-in); the seconds to build the stand-in
(once, at start); and the process CPU seconds of each render alone (on a loaded machine
wall time overstates what an idle one takes; CPU seconds / threads bounds it from below).
The server's render seconds are in the JSON. Prints a Markdown table and writes JSON + Markdown (docs/benchmarks.md,
"Interactive viewing").

Typical use (from the repository root)::

    python benchmarks/bench_viewer.py                          # demo (200 K tets) and 1 M tets
    python benchmarks/bench_viewer.py --tets 20000 --repeats 3 --json /tmp/viewer-quick.json
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as _dt
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_unstructured import log, machine_text, wait_quiet, write_json  # noqa: E402

DEFAULT_JSON = HERE / "results" / "viewer.json"


def serve(data, size, samples, preview_grid):
    """A viewer of `data` in a background thread; (server, stop)."""
    from hybridvr.viewer import view

    ready, box = threading.Event(), {}

    def started(server):
        box["server"] = server
        ready.set()
    thread = threading.Thread(target=lambda: view(data, open_browser=False, ready=started, close_grace=None,
                                                  size=size, samples=samples, preview_grid=preview_grid,
                                                  out=sys.stderr), daemon=True)
    thread.start()
    ready.wait()
    server = box["server"]

    def stop():
        server.stop(0)
        thread.join()
    return server, stop


async def measure(server, repeats, size):
    import aiohttp

    async def next_frame(ws, quality):
        while True:
            message = await ws.receive()
            header = json.loads(message.data)
            if header["type"] == "frame":
                await ws.receive()  # the PNG
                if header["quality"] == quality:
                    return header
            elif header["type"] == "error":
                raise RuntimeError(header["message"])

    orbit = {"type": "interact", "action": "orbit", "dx": 5, "dy": 0, "width": size[0], "height": size[1]}
    rows = {"preview": [], "full_after_release": [], "preview_during_full": []}
    server_seconds = {"preview": [], "full": []}
    async with aiohttp.ClientSession() as http:
        async with http.ws_connect(f"http://127.0.0.1:{server.port}/ws?token={server.token}",
                                   max_msg_size=1 << 28) as ws:
            await next_frame(ws, "full")
            for _ in range(repeats):
                sent = time.perf_counter()
                await ws.send_str(json.dumps(orbit))
                header = await next_frame(ws, "preview")
                rows["preview"].append(time.perf_counter() - sent)
                server_seconds["preview"].append(header["render_seconds"])
                sent = time.perf_counter()
                await ws.send_str(json.dumps({"type": "end"}))
                header = await next_frame(ws, "full")
                rows["full_after_release"].append(time.perf_counter() - sent)
                server_seconds["full"].append(header["render_seconds"])
                # A full frame in progress, then a newer event.
                await ws.send_str(json.dumps(orbit))
                await next_frame(ws, "preview")
                await ws.send_str(json.dumps({"type": "end"}))
                await asyncio.sleep(0.1)
                sent = time.perf_counter()
                await ws.send_str(json.dumps(orbit))
                await next_frame(ws, "preview")
                rows["preview_during_full"].append(time.perf_counter() - sent)
                await ws.send_str(json.dumps({"type": "end"}))
                await next_frame(ws, "full")
    return rows, server_seconds


def summary(values):
    return {"median": round(statistics.median(values), 4), "max": round(max(values), 4),
            "all": [round(v, 4) for v in values]}


def run_case(tets, size, samples, repeats, preview_grid):
    import hybridvr
    from hybridvr.demo import demo_tets
    from hybridvr.parallel import SerialComm
    from hybridvr.viewer import proxy

    d = demo_tets(target_tets=tets)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    dims = proxy.wanted_dims(preview_grid, mesh, mesh.bounds, SerialComm())
    build_seconds = None
    if dims is not None:
        start = time.perf_counter()
        proxy.preview_grid(mesh, mesh.bounds, dims)
        build_seconds = round(time.perf_counter() - start, 3)
    server, stop = serve(mesh, size, samples, preview_grid)
    try:
        rows, seconds = asyncio.run(measure(server, repeats, size))
        cancelled = server.session.cancelled
        camera = server.session.state.camera.copy()
        grid = server.session.backend.proxy
    finally:
        stop()
    from hybridvr.viewer.session import PREVIEW_SCALE

    preview_size = [max(1, round(s * PREVIEW_SCALE)) for s in size]
    preview_samples = max(1, min(samples, max(16, round(samples * PREVIEW_SCALE))))
    # The same frames through hybridvr.render alone, in the same run: what the viewer adds.
    direct = {"preview": [], "full": [], "mesh_preview": []}
    cpu = {key: [] for key in direct}
    preview_data = mesh if grid is None else grid
    cases = (("preview", preview_data, preview_size, preview_samples), ("full", mesh, size, samples),
             ("mesh_preview", mesh, preview_size, preview_samples))
    for _ in range(repeats):
        for quality, data, (width, height), count in cases:
            start, start_cpu = time.perf_counter(), time.process_time()
            hybridvr.render(data, "density", camera=camera, width=width, height=height, samples=count)
            direct[quality].append(time.perf_counter() - start)
            cpu[quality].append(time.process_time() - start_cpu)
    return {"tets": int(mesh.num_cells), "size": list(size), "samples": samples, "preview_size": preview_size,
            "preview_samples": preview_samples, "preview_grid": None if grid is None else list(grid.dims),
            "preview_grid_build_seconds": build_seconds,
            "latency_seconds": {k: summary(v) for k, v in rows.items()},
            "server_render_seconds": {k: summary(v) for k, v in seconds.items()},
            "render_alone_seconds": {k: summary(v) for k, v in direct.items()},
            "render_alone_cpu_seconds": {k: summary(v) for k, v in cpu.items()}, "frames_cancelled": cancelled}


def markdown(results):
    load = results["load"]
    lines = [f"Viewer latency ({results['machine']}, OMP_NUM_THREADS={results['threads']}, "
             f"{results['repeats']} repeats, load average {load['load1']} at the start; median / max seconds "
             "from the event to the PNG at the client; render() alone: wall seconds, and in brackets the "
             "median CPU seconds of the process)", "",
             "| tets | full frame | preview (stand-in grid) | preview latency | full after release "
             "| preview during a full frame | render() alone: preview | render() alone: full "
             "| render() alone: preview of the mesh | stand-in build |",
             "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for case in results["cases"]:
        lat, alone, cpu = case["latency_seconds"], case["render_alone_seconds"], case["render_alone_cpu_seconds"]
        grid = "x".join(map(str, case["preview_grid"])) if case["preview_grid"] else "none"
        build = f"{case['preview_grid_build_seconds']:.2f} s" if case["preview_grid_build_seconds"] else "-"
        def cell(entry):
            return f"{entry['median']:.3f} / {entry['max']:.3f}"

        def alone_cell(key):
            return f"{cell(alone[key])} ({cpu[key]['median']:.3f})"
        lines.append(f"| {case['tets']:,} | {case['size'][0]}x{case['size'][1]}x{case['samples']} | "
                     f"{case['preview_size'][0]}x{case['preview_size'][1]}x{case['preview_samples']} ({grid}) | "
                     f"{cell(lat['preview'])} | {cell(lat['full_after_release'])} | {cell(lat['preview_during_full'])} | "
                     f"{alone_cell('preview')} | {alone_cell('full')} | {alone_cell('mesh_preview')} | {build} |")
    return "\n".join(lines) + "\n"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tets", default="200000,1000000", help="demo mesh sizes, comma-separated")
    p.add_argument("--size", default="512x512", help="full frame size (the viewer's default)")
    p.add_argument("--samples", type=int, default=256, help="full frame samples (the viewer's default)")
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--json", default=str(DEFAULT_JSON))
    p.add_argument("--quiet-load", type=float, default=1.0, help="wait for a load average below this")
    p.add_argument("--preview-grid", default="auto", help="the viewer's --preview-grid (auto, 0: off, or N)")
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    results = {"benchmark": "viewer", "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               "machine": machine_text(), "threads": os.environ.get("OMP_NUM_THREADS", "all"),
               "repeats": args.repeats, "load": wait_quiet(args.quiet_load, 300),
               "command": "python benchmarks/bench_viewer.py " + " ".join(sys.argv[1:]), "cases": []}
    for tets in (int(t) for t in args.tets.split(",")):
        log(f"{tets} tets ...")
        grid = args.preview_grid if args.preview_grid == "auto" else int(args.preview_grid)
        results["cases"].append(run_case(tets, size, args.samples, args.repeats, grid))
    table = markdown(results)
    print(table)
    write_json(args.json, results)
    Path(args.json).with_suffix(".md").write_text(table)


if __name__ == "__main__":
    main()
