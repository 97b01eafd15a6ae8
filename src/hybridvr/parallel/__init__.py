"""Communicators for the hybrid scheme: SerialComm (default) and SimulatedComm(P).

An MPI communicator (mpi4py) is the subject of a later piece of work; the scheme in
``hybridvr.render`` is written against :class:`Comm` so it plugs in unchanged.
"""

from ..errors import InvalidParameterError
from .comm import Comm
from .serial import SerialComm
from .simulated import SimulatedComm

__all__ = ["Comm", "SerialComm", "SimulatedComm", "as_comm"]


def as_comm(comm):
    """`comm` as a :class:`Comm` (None means :class:`SerialComm`)."""
    if comm is None:
        return SerialComm()
    if isinstance(comm, Comm):
        return comm
    raise InvalidParameterError(f"comm: {type(comm).__name__}, expected a hybridvr.parallel.Comm (SerialComm, "
                                "SimulatedComm) or None")
