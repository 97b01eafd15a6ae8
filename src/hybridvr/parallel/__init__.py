"""Communicators for the hybrid scheme: SerialComm (default), SimulatedComm(P) and
MPIComm (mpi4py). ``hybridvr.render`` is written once against :class:`Comm`."""

from ..errors import InvalidParameterError
from .comm import Comm
from .serial import SerialComm
from .simulated import SimulatedComm

__all__ = ["Comm", "MPIComm", "SerialComm", "SimulatedComm", "as_comm"]


def __getattr__(name):
    if name == "MPIComm":  # imports mpi4py only when asked for
        from .mpi import MPIComm

        return MPIComm
    raise AttributeError(name)


def as_comm(comm):
    """`comm` as a :class:`Comm` (None means :class:`SerialComm`)."""
    if comm is None:
        return SerialComm()
    if isinstance(comm, Comm):
        return comm
    if type(comm).__module__.startswith("mpi4py"):
        from .mpi import MPIComm

        return MPIComm(comm)
    raise InvalidParameterError(f"comm: {type(comm).__name__}, expected a hybridvr.parallel.Comm (SerialComm, "
                                "SimulatedComm, MPIComm), an mpi4py communicator, or None")
