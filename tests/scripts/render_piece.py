"""Run under mpiexec: each rank renders its piece; rank 0 saves the image and stats.

usage: render_piece.py OUT.npy SMALL_ELEMENTS [FAIL_RANK [inside|outside]]
FAIL_RANK >= 0 makes that rank ask for a field that does not exist; FAIL_RANK = -2 makes
rank 1 raise outside render, after the communicator exists.
"""

import json
import sys

import numpy as np

import hybridvr
from hybridvr.demo import demo_tets
from hybridvr.parallel import MPIComm

out, small_elements = sys.argv[1], sys.argv[2]
fail_rank = int(sys.argv[3]) if len(sys.argv) > 3 else -1
camera_kind = sys.argv[4] if len(sys.argv) > 4 else "outside"
comm = MPIComm()
if fail_rank == -2 and comm.rank == 1:
    raise RuntimeError("rank 1 fails outside render")
d = demo_tets(n=9)
mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
camera = (hybridvr.Camera.inside if camera_kind == "inside" else hybridvr.Camera.fit)(mesh.bounds)
piece = mesh.split(comm.size)[comm.rank]
field = "nope" if comm.rank == fail_rank else "density"
result = hybridvr.render(piece, field, camera=camera, width=48, height=40, samples=48, comm=comm,
                         small_elements=small_elements)
if comm.rank == 0:
    np.save(out, result.rgba)
    with open(out + ".json", "w") as f:
        json.dump(result.stats, f)
else:
    assert result is None
comm.barrier()
