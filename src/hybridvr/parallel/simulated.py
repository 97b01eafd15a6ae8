"""SimulatedComm: P virtual ranks in one process, bulk-synchronous, for load-balance
studies at hundreds of ranks."""

from __future__ import annotations

from functools import reduce

from ..errors import InvalidParameterError
from .comm import REDUCTIONS, Comm


class SimulatedComm(Comm):
    """Plays ranks ``0 .. size-1`` in this process.

    Parameters
    ----------
    size : int
        Number of virtual ranks, >= 1.

    Examples
    --------
    >>> comm = SimulatedComm(3)
    >>> comm.allreduce([1, 2, 3])
    6
    >>> comm.alltoallv([[None, {"x": [1]}, None], [None] * 3, [None] * 3])[1][0]
    {'x': [1]}
    """

    def __init__(self, size):
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise InvalidParameterError(f"SimulatedComm: size = {size!r}, expected an integer >= 1")
        self.size = size
        self.local_ranks = list(range(size))

    def _check(self, values, what):
        if len(values) != self.size:
            raise ValueError(f"{what}: {len(values)} contributions for {self.size} simulated ranks")

    def allreduce(self, values, op="sum"):
        self._check(values, "allreduce")
        return reduce(REDUCTIONS[op], values)

    def allgather(self, values):
        self._check(values, "allgather")
        return list(values)

    def alltoallv(self, sends):
        self._check(sends, "alltoallv")
        return [[sends[p][q] for p in range(self.size)] for q in range(self.size)]

    def gather(self, values, root=0):
        self._check(values, "gather")
        return list(values)

    def __repr__(self):
        return f"SimulatedComm({self.size})"
