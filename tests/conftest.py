"""Shared pytest fixtures.

`mpiexec`: the path of the MPI launcher, for tests that run a job under ``mpiexec``. Only
those tests skip, one by one and with the reason shown by ``-ra``, where the ``mpi`` extra
(mpi4py and an MPI) is not installed. Everything else in the ``test`` extra is imported
unconditionally by the test modules: a test dependency that goes missing or breaks is a
failure, never a skip. Where mpi4py is installed but no ``mpiexec`` can be found, the
installation is broken and the tests that need it fail (CI installs ``.[test,mpi]``).
"""
import importlib.util
import shutil
import sys
from pathlib import Path

import pytest
from hypothesis import settings

#: The launcher next to this Python (the ``mpich`` wheel's), else the first on PATH.
_BESIDE_PYTHON = Path(sys.executable).parent / "mpiexec"


def find_mpiexec():
    """The mpiexec to use, or None."""
    if _BESIDE_PYTHON.exists():
        return str(_BESIDE_PYTHON)
    return shutil.which("mpiexec")


@pytest.fixture(scope="session")
def mpiexec():
    """Path of ``mpiexec``; skips the test when the ``mpi`` extra is not installed."""
    # find_spec, not import: an mpi4py that is installed but fails to import must fail
    # the tests that use it (they import it under mpiexec), not skip them.
    if importlib.util.find_spec("mpi4py") is None:
        pytest.skip("needs mpi4py and an MPI: pip install -e '.[test,mpi]'")
    path = find_mpiexec()
    if path is None:
        pytest.fail("mpi4py is installed but no mpiexec was found beside Python or on PATH")
    return path


# Every hypothesis test draws the same examples on every run (a failure reproduces), also
# one that forgets its own @settings(derandomize=True).
settings.register_profile("hybridvr", derandomize=True, database=None, print_blob=True)
settings.load_profile("hybridvr")
