"""Which sub-sample rule gives the better image: small_elements="nearest" or "drop"?

Renders meshes whose cells are much smaller than a sample at a coarse resolution with
both rules, and compares each against a reference: the same scene rendered 8x finer in
x, y and depth (where nearly every cell contains samples), box-filtered down to the
coarse image. Reports PSNR (dB, higher is better) of .image() against the reference.

    python benchmarks/small_elements.py [--json benchmarks/results/small_elements.json]

Meshes:
- "fine watertight": demo_tets(~400 K tets) at 64x64 pixels and 48 samples, so cells
  are ~1/10 of a sample: inside the mesh every sample is contained by some cell and
  the rules can differ only at the boundary.
- "dust": 20 000 isolated tetrahedra, each ~0.4 of a coarse sample spacing across (~3 fine ones),
  scattered in a ball: thin/sparse features that no sample hits.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

import hybridvr
from hybridvr.demo import demo_tets


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def dust_mesh(count=20_000, size=0.015, seed=0):
    rng = np.random.default_rng(seed)
    centers = rng.normal(size=(count, 3))
    centers /= np.maximum(1.0, np.linalg.norm(centers, axis=1, keepdims=True))
    corners = np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], dtype=np.float64) * size
    points = (centers[:, None, :] + corners[None]).reshape(-1, 3)
    tets = np.arange(4 * count).reshape(count, 4)
    value = np.repeat(np.linalg.norm(centers, axis=1), 4)
    return hybridvr.UnstructuredMesh(points, {"tetra": tets}, point_data={"r": value})


def fine_mesh():
    d = demo_tets(target_tets=400_000)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


def compare(name, mesh, tf, width, samples, factor=8):
    camera = hybridvr.Camera.fit(mesh.bounds)
    common = dict(camera=camera, transfer_function=tf)
    fine = hybridvr.render(mesh, width=width * factor, height=width * factor, samples=samples * factor,
                           small_elements="drop", **common).image()
    reference = fine.reshape(width, factor, width, factor, 3).mean(axis=(1, 3))
    row = {"mesh": name, "cells": mesh.num_cells, "image": f"{width}x{width}x{samples}"}
    for rule in ("nearest", "drop"):
        result = hybridvr.render(mesh, width=width, height=width, samples=samples, small_elements=rule, **common)
        row[f"psnr_{rule}"] = psnr(result.image(), reference)
        row[f"samples_nearest_{rule}"] = int(result.stats["samples_nearest"])
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", default="benchmarks/results/small_elements.json")
    args = parser.parse_args(argv)
    rows = [
        compare("fine watertight", fine_mesh(),
                hybridvr.TransferFunction(colormap="inferno", opacity=[(0.0, 0.0), (0.25, 0.05), (1.0, 0.9)]), 64, 48),
        compare("dust", dust_mesh(), hybridvr.TransferFunction(colormap="viridis", opacity=[(0.0, 0.5), (1.0, 0.5)],
                                                               unit_distance=0.01), 64, 48),
    ]
    print("| mesh | cells | image | PSNR nearest (dB) | PSNR drop (dB) | samples filled by the rule |")
    print("|---|---:|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r['mesh']} | {r['cells']} | {r['image']} | {r['psnr_nearest']:.2f} | {r['psnr_drop']:.2f} "
              f"| {r['samples_nearest_nearest']} |")
    path = pathlib.Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
