"""MPIComm: the hybrid scheme over MPI (mpi4py), one rank per process.

Install with ``pip install "hybridvr[mpi]"`` (mpi4py and the MPICH wheel), or build
mpi4py against a cluster's MPI: ``MPICC=mpicc pip install --no-binary mpi4py mpi4py``.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys

import numpy as np

from ..errors import HybridVRError
from .comm import Comm

_OPS = {"sum": "SUM", "min": "MIN", "max": "MAX", "or": "LOR"}

#: Most bytes one rank receives in one round of the exchange. MPI counts and
#: displacements are C ints, so a rank must never receive 2 GiB or more at once; larger
#: exchanges travel in several rounds (HYBRIDVR_MPI_ROUND_BYTES overrides it, for tests).
ROUND_BYTES = int(os.environ.get("HYBRIDVR_MPI_ROUND_BYTES", 1 << 30))


class MPIComm(Comm):
    """Wraps an mpi4py communicator (default ``MPI.COMM_WORLD``).

    Arrays and numbers are reduced with buffer-based ``Allreduce`` (no per-rank copies);
    messages of the exchange (dicts of numpy arrays) and the gathered image travel through
    ``mpi4py.util.pkl5`` (pickle protocol 5: arrays go out of band, not copied into the
    pickle stream; 4x faster than plain ``alltoall`` for 230 MB here), split into rounds
    so that no rank receives :data:`ROUND_BYTES` or more at once.
    """

    def __init__(self, comm=None):
        try:
            from mpi4py import MPI
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise HybridVRError(f"MPIComm needs mpi4py and an MPI library: pip install 'hybridvr[mpi]' ({exc})") from None
        from mpi4py.util import pkl5

        self._MPI = MPI
        self.comm = comm if comm is not None else MPI.COMM_WORLD
        self._out_of_band = pkl5.Intracomm(self.comm)  # the same communicator, arrays out of band
        self.size = self.comm.Get_size()
        self.local_ranks = [self.comm.Get_rank()]
        if self.size > 1:
            _abort_on_uncaught_exceptions(MPI)

    def allreduce(self, values, op="sum"):
        value = values[0]
        array = np.asarray(value)
        if op == "or":
            array = array.astype(np.uint8)
        result = np.empty_like(array)
        self.comm.Allreduce(np.ascontiguousarray(array), result, op=getattr(self._MPI, _OPS[op]))
        if op == "or":
            result = result.astype(bool)
        return result if isinstance(value, np.ndarray) else result.item()

    def allgather(self, values):
        return self.comm.allgather(values[0])

    def alltoallv(self, sends):
        # Each message is cut into pieces of at most ROUND_BYTES / size bytes (rows of its
        # arrays); round k carries piece k of every message, so each rank receives less
        # than ROUND_BYTES per round whatever the others send.
        limit = max(1 << 10, ROUND_BYTES // self.size)
        pieces = [_cut(message, limit) for message in sends[0]]
        rounds = self.comm.allreduce(max((len(p) for p in pieces), default=0), op=self._MPI.MAX)
        received = [[] for _ in range(self.size)]
        for k in range(rounds):
            arrived = self._out_of_band.alltoall([p[k] if k < len(p) else None for p in pieces])
            for source, piece in enumerate(arrived):
                if piece is not None:
                    received[source].append(piece)
        return [[_join(parts) for parts in received]]

    def gather(self, values, root=0):
        return self._out_of_band.gather(values[0], root=root)

    def barrier(self):
        self.comm.Barrier()

    @contextlib.contextmanager
    def failures_end_the_job(self):
        """An exception on this rank prints its message and aborts every rank, so a job
        never hangs with the other ranks waiting in a collective (plain ``python``
        scripts included, not only ``python -m mpi4py``)."""
        try:
            yield
        except BaseException as exc:
            code = 130 if isinstance(exc, KeyboardInterrupt) else 1
            message = f"{type(exc).__name__}: {exc}"
            sys.stderr.write(f"hybridvr: rank {self.rank} of {self.size}: {message}\n")
            sys.stderr.flush()
            _abort(self.comm, code)

    def __repr__(self):
        return f"MPIComm(rank {self.rank} of {self.size})"


def _cut(message, limit):
    """A message (dict of arrays, or None) as a list of pieces of about `limit` bytes
    at most; [] for None.

    Arrays of one or more dimensions are cut into row ranges; piece k holds the k-th
    range of every array that has one. Anything else (0-d arrays, Python scalars,
    strings) is not cut: it travels once, as it is, in the first piece.
    """
    if message is None:
        return []
    rows_of = {key: value for key, value in message.items() if isinstance(value, np.ndarray) and value.ndim}
    share = max(1, limit // max(1, len(rows_of)))
    chunks = {}
    for key, array in rows_of.items():
        row_bytes = max(1, array.nbytes // max(1, len(array)))
        rows = max(1, share // row_bytes)
        count = max(1, math.ceil(len(array) / rows))
        chunks[key] = [array] if count == 1 else [array[i * rows:(i + 1) * rows] for i in range(count)]
    pieces = [{key: parts[k] for key, parts in chunks.items() if k < len(parts)}
              for k in range(max((len(parts) for parts in chunks.values()), default=1))]
    pieces[0].update((key, value) for key, value in message.items() if key not in rows_of)
    # Piece 0 lists the keys in the message's order, so the joined dict has that order too.
    pieces[0] = {key: pieces[0][key] for key in message}
    return pieces


def _join(parts):
    """The message _cut made `parts` of (None when nothing came): the row ranges of
    each cut array concatenated, every other entry as the first piece holds it."""
    if not parts:
        return None
    first, rest = parts[0], parts[1:]
    return {key: np.concatenate([first[key], *(p[key] for p in rest if key in p)])
            if any(key in p for p in rest) else first[key] for key in first}


def _abort(comm, code):
    """Ends every rank of `comm`. MPICH's Abort can return before the launcher kills this
    process; exiting at once keeps the caller from printing the error a second time."""
    comm.Abort(code)
    os._exit(code)


def _abort_on_uncaught_exceptions(MPI):
    """Under plain ``python`` an exception on one rank leaves the others waiting in a
    collective forever; this excepthook aborts the job instead (as ``python -m mpi4py``)."""
    if getattr(sys.excepthook, "_hybridvr_aborts", False):
        return
    previous = sys.excepthook

    def hook(kind, value, tb):
        previous(kind, value, tb)
        sys.stderr.flush()
        _abort(MPI.COMM_WORLD, 130 if issubclass(kind, KeyboardInterrupt) else 1)

    hook._hybridvr_aborts = True
    sys.excepthook = hook
