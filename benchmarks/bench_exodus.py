#!/usr/bin/env python3
"""Benchmark: reading an Exodus II file with hybridvr.io.read_exodus, VTK's
vtkExodusIIReader (as ParaView reads it) and meshio (with hybridvr's conversion of
its mesh, ``from_meshio``: hybridvr's Exodus path before), and each rank's share of a
per-rank read (hybridvr.io.exodus.read_exodus_pieces).

The file: an n x n x n lattice of unit cubes, the first half of the cubes hexahedra, the
rest cut into two wedges each (two element blocks, written by VTK's vtkExodusIIWriter,
which writes one block per cell type through the Exodus library), a node variable
``T`` and an element variable ``id``, one time step. Each reader reads the whole mesh
and both variables; the table gives the best wall time of ``--repeat`` reads (each in
this process, after one read that warms the page cache) and, for the per-rank read,
the bytes each rank's read took from the file (``rchar`` of /proc/self/io) and its time.

Typical use (from the repository root)::

    python benchmarks/bench_exodus.py                          # n = 40, 80
    python benchmarks/bench_exodus.py --sizes 20 --ranks 2     # quick
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_JSON = HERE / "results" / "exodus.json"


def write_lattice(path, n):
    """The n^3 lattice file (see the module docstring), written by vtkExodusIIWriter."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import VTK_HEXAHEDRON, VTK_WEDGE, vtkCellArray, vtkUnstructuredGrid
    from vtkmodules.vtkIOExodus import vtkExodusIIWriter

    axis = np.arange(n + 1, dtype=np.float64)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    points = np.stack([x.ravel(order="F"), y.ravel(order="F"), z.ravel(order="F")], axis=1)
    i, j, k = (a.ravel(order="F") for a in np.meshgrid(*[np.arange(n)] * 3, indexing="ij"))
    node = lambda a, b, c: a + (n + 1) * (b + (n + 1) * c)  # noqa: E731
    corners = np.stack([node(i, j, k), node(i + 1, j, k), node(i + 1, j + 1, k), node(i, j + 1, k),
                        node(i, j, k + 1), node(i + 1, j, k + 1), node(i + 1, j + 1, k + 1), node(i, j + 1, k + 1)],
                       axis=1)
    half = len(corners) // 2
    hexes = corners[:half]
    c = corners[half:]  # each cube two VTK wedges: triangles (0, 3, 1) / (1, 3, 2) bottom, the same on top
    wedges = np.concatenate([c[:, [0, 3, 1, 4, 7, 5]], c[:, [1, 3, 2, 5, 7, 6]]])
    cells = [(VTK_HEXAHEDRON, hexes), (VTK_WEDGE, wedges)]
    grid = vtkUnstructuredGrid()
    vtk_points = vtkPoints()
    vtk_points.SetData(numpy_to_vtk(points, deep=True))
    grid.SetPoints(vtk_points)
    types = np.concatenate([np.full(len(conn), code, np.uint8) for code, conn in cells])
    offsets = np.concatenate([[0], np.cumsum([conn.shape[1] for _, conn in cells for _ in range(len(conn))])])
    connectivity = np.concatenate([conn.ravel() for _, conn in cells])
    array = vtkCellArray()
    array.SetData(numpy_to_vtkIdTypeArray(offsets.astype(np.int64), deep=True),
                  numpy_to_vtkIdTypeArray(connectivity.astype(np.int64), deep=True))
    grid.SetCells(numpy_to_vtk(types, deep=True, array_type=3), array)  # 3: VTK_UNSIGNED_CHAR
    for data, name, values in ((grid.GetPointData(), "T", points @ [1.0, 2.0, 3.0]),
                               (grid.GetCellData(), "id", np.arange(len(types), dtype=np.float64))):
        vtk_array = numpy_to_vtk(values, deep=True)
        vtk_array.SetName(name)
        data.AddArray(vtk_array)
    writer = vtkExodusIIWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(grid)
    writer.WriteAllTimeStepsOff()
    writer.Write()
    return len(points), len(types)


def best_of(repeat, read):
    read()  # warm the page cache
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = read()
        times.append(time.perf_counter() - start)
    return min(times), result


def read_vtk(path):
    from vtkmodules.vtkIOExodus import vtkExodusIIReader

    reader = vtkExodusIIReader()
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    for kind in (vtkExodusIIReader.NODAL, vtkExodusIIReader.ELEM_BLOCK):
        for i in range(reader.GetNumberOfObjectArrays(kind)):
            reader.SetObjectArrayStatus(kind, i, 1)
    reader.Update()
    return reader.GetOutput()


def read_meshio(path):
    """meshio's read and hybridvr's conversion of it (hybridvr's Exodus path before
    read_exodus), or what made it fail."""
    import meshio

    from hybridvr.io import from_meshio

    try:
        return from_meshio(meshio.read(str(path), file_format="exodus"))
    except Exception as exc:  # report meshio's failure in the table
        return f"fails: {type(exc).__name__}: {exc}"


def measure(n, ranks, repeat, folder):
    from hybridvr.io.exodus import read_exodus, read_exodus_pieces

    path = Path(folder) / f"lattice{n}.exo"
    nodes, cells = write_lattice(path, n)
    row = {"n": n, "nodes": nodes, "cells": cells, "file_bytes": path.stat().st_size}
    row["hybridvr_s"], mesh = best_of(repeat, lambda: read_exodus(path))
    assert mesh.num_cells == cells and set(mesh.point_data) == {"T"} and set(mesh.cell_data) == {"id"}
    row["vtk_s"], _ = best_of(repeat, lambda: read_vtk(path))
    row["meshio_s"], result = best_of(repeat, lambda: read_meshio(path))
    if isinstance(result, str):
        row["meshio_s"], row["meshio"] = None, result[:200]
    shares = []
    for rank in range(ranks):
        start = time.perf_counter()
        (piece,) = read_exodus_pieces(path, ranks, [rank])
        seconds = time.perf_counter() - start
        read = next((note for note in piece.read_notes if "bytes read" in note), "")
        shares.append({"rank": rank, "seconds": seconds, "cells": piece.num_cells,
                       "bytes_read": int(read.split(" bytes")[0].replace(",", "")) if read else None})
    row["ranks"] = shares
    return row


def table(rows, ranks):
    lines = ["| n | nodes | cells | file | hybridvr | vtkExodusIIReader | ratio VTK / hybridvr | meshio + from_meshio | "
             f"per rank of {ranks}: bytes read (of the file), seconds |", "|---" * 9 + "|"]
    for r in rows:
        meshio = f"{r['meshio_s']:.3f} s" if r["meshio_s"] is not None else r["meshio"].split(":")[0] + \
            f" ({r['meshio'].split(':')[1].strip()})"
        shares = "; ".join(f"{s['bytes_read'] / r['file_bytes']:.0%} {s['seconds']:.3f} s" for s in r["ranks"]
                           if s["bytes_read"] is not None)
        lines.append(f"| {r['n']} | {r['nodes']:,} | {r['cells']:,} | {r['file_bytes'] / 1e6:.1f} MB | "
                     f"{r['hybridvr_s']:.3f} s | {r['vtk_s']:.3f} s | {r['vtk_s'] / r['hybridvr_s']:.2f} | {meshio} | "
                     f"{shares} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[40, 80], help="lattice cubes per axis")
    parser.add_argument("--ranks", type=int, default=4, help="ranks of the per-rank read")
    parser.add_argument("--repeat", type=int, default=3, help="reads per reader (the best is reported)")
    parser.add_argument("--json", type=Path, default=DEFAULT_JSON)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        rows = [measure(n, args.ranks, args.repeat, folder) for n in args.sizes]
    markdown = table(rows, args.ranks)
    print(markdown)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"machine": platform.platform(), "processor": platform.processor(),
                                     "command": "python benchmarks/bench_exodus.py " + " ".join(argv or []),
                                     "rows": rows}, indent=1))
    args.json.with_suffix(".md").write_text(markdown + "\n")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
