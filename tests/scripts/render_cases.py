"""Run under mpiexec: renders several cases in one launch (each rank its piece), and rank 0
saves each image and its stats, so one mpiexec start serves many comparisons.

usage: render_cases.py CASES.json OUT_FOLDER

CASES.json is a list of {"name", "path", "read", "options"}: "read" is "load" (each rank
reads its piece: hybridvr.load(path, comm=comm)) or "split" (every rank reads the whole
file and renders data.split(size)[rank]); "options" are render()'s keyword arguments.
"""

import json
import sys
from pathlib import Path

import numpy as np

import hybridvr
from hybridvr.parallel import MPIComm

cases, out = json.loads(Path(sys.argv[1]).read_text()), Path(sys.argv[2])
comm = MPIComm()
for case in cases:
    if case["read"] == "load":
        piece = hybridvr.load(case["path"], comm=comm)
    else:
        piece = hybridvr.load(case["path"]).split(comm.size)[comm.rank]
    result = hybridvr.render(piece, comm=comm, **case["options"])
    notes = comm.comm.gather(list(getattr(piece, "read_notes", [])), root=0)
    if comm.rank == 0:
        np.save(out / f"{case['name']}.npy", result.rgba)
        keys = ("samples_sent", "elements_sent", "bytes_sent", "samples_nearest")
        stats = {key: result.stats[key] for key in keys}
        (out / f"{case['name']}.json").write_text(json.dumps({"stats": stats, "notes": notes}))
    else:
        assert result is None
comm.barrier()
