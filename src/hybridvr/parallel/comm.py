"""The communicator interface the hybrid scheme is written against.

A process may play several ranks: ``local_ranks`` lists the ranks it plays (one for MPI
and the serial case, all P for :class:`SimulatedComm`). Every collective therefore takes
one contribution per local rank, as a list in ``local_ranks`` order, and the scheme is
written once: each stage runs for every local rank, then the collective moves data.
"""

from __future__ import annotations

import contextlib

import numpy as np

REDUCTIONS = {
    "sum": lambda a, b: a + b,
    "min": np.minimum,
    "max": np.maximum,
    "or": np.logical_or,
}


def message_bytes(message):
    """Bytes of the numpy arrays in a message (a dict of arrays, or None)."""
    if message is None:
        return 0
    return int(sum(np.asarray(v).nbytes for v in message.values()))


class Comm:
    """Collectives over `size` ranks, of which this process plays `local_ranks`.

    Methods
    -------
    allreduce(values, op)
        Combine one value per local rank over all ranks (op: 'sum', 'min', 'max', 'or';
        numpy arrays combine element-wise). Returns the result.
    allgather(values)
        Returns the list of every rank's value, in rank order.
    alltoallv(sends)
        ``sends[i][q]``: the message (dict of numpy arrays, or None) local rank
        ``local_ranks[i]`` sends to rank q. Returns ``received[i][p]``: the message rank
        p sent to local rank ``local_ranks[i]``.
    gather(values, root=0)
        The list of every rank's value on the process playing `root`, else None.
    barrier()
    failures_end_the_job()
        A context manager: under MPI an exception inside it prints one line naming the
        rank and ends every rank, so none waits forever in a collective (a no-op here).
    """

    size = 1
    local_ranks = [0]

    @property
    def rank(self):
        """This process's (first) rank."""
        return self.local_ranks[0]

    def is_root(self, root=0):
        return root in self.local_ranks

    def allreduce(self, values, op="sum"):
        raise NotImplementedError

    def allgather(self, values):
        raise NotImplementedError

    def alltoallv(self, sends):
        raise NotImplementedError

    def gather(self, values, root=0):
        raise NotImplementedError

    def barrier(self):
        pass

    def failures_end_the_job(self):
        return contextlib.nullcontext()
