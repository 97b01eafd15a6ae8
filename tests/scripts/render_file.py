"""Run under mpiexec: each rank reads only its piece of FILE (hybridvr.io.load_pieces),
renders, and rank 0 saves the image and the pieces' sizes.

usage: render_file.py FILE OUT.npy
"""

import json
import resource
import sys

import numpy as np

import hybridvr
from hybridvr.io.pieces import load_pieces
from hybridvr.parallel import MPIComm

path, out = sys.argv[1], sys.argv[2]
comm = MPIComm()
(piece,) = load_pieces(path, comm)
result = hybridvr.render(piece, width=40, height=32, samples=40, comm=comm)
sizes = comm.comm.gather({"cells": piece.num_cells, "peak_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                          "notes": piece.read_notes}, root=0)
if comm.rank == 0:
    np.save(out, result.rgba)
    with open(out + ".json", "w") as f:
        json.dump(sizes, f)
comm.barrier()
