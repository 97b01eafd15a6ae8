"""SerialComm: one rank, no communication (the default)."""

from __future__ import annotations

from .comm import Comm


class SerialComm(Comm):
    """The single-process communicator: every collective returns its only contribution."""

    size = 1
    local_ranks = [0]

    def allreduce(self, values, op="sum"):
        return values[0]

    def allgather(self, values):
        return list(values)

    def alltoallv(self, sends):
        return [list(sends[0])]

    def gather(self, values, root=0):
        return list(values)

    def __repr__(self):
        return "SerialComm()"
