"""The memory budget of a rank: ``max_memory`` in bytes, the memory available, and the
part of it stage 1's sample store may use (``render(max_memory=)``)."""

from __future__ import annotations

import numbers
import os

import numpy as np

from . import _core
from .errors import InvalidParameterError

_UNITS = {"": 1, "B": 1, "KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12,
          "KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}
#: Sample-store bytes per stored sample and channel, counting bricks about half full
#: (a brick holds SAMPLE_BYTES per sample slot and channel: the core's SampleStore).
STORE_BYTES_PER_SAMPLE = 2 * _core.SAMPLE_BYTES


def parse_bytes(value, name):
    """Bytes from an int or a string like "4GB", "512 MiB" (InvalidParameterError else).

    Examples
    --------
    >>> parse_bytes("1.5GB", "max_memory"), parse_bytes(4096, "max_memory")
    (1500000000, 4096)
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        number, unit = int(value), ""
    elif isinstance(value, str):
        text = value.strip().upper().replace(" ", "")
        digits = text.rstrip("KMGTIB")
        number, unit = digits, text[len(digits):]
        try:
            number = float(number)
        except ValueError:
            number = None
    else:
        number, unit = None, ""
    if number is None or unit not in _UNITS or not np.isfinite(number) or number <= 0:
        raise InvalidParameterError(f"{name} = {value!r}, expected a positive number of bytes such as 4GB or 512MB")
    return int(number * _UNITS[unit])


def available_memory():
    """Bytes of memory available to new allocations (MemAvailable), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def ranks_on_node(local_ranks):
    """Ranks sharing this node's memory: the MPI launcher's local size, or the ranks
    this process plays."""
    for key in ("MPI_LOCALNRANKS", "OMPI_COMM_WORLD_LOCAL_SIZE", "SLURM_NTASKS_PER_NODE"):
        value = os.environ.get(key, "")
        if value.isdigit() and int(value) > 0:
            return int(value)
    return local_ranks


def stage1_budget(max_memory, local_ranks, width, height, samples, channels):
    """Sample-store bytes stage 1 may use per rank (half the rank's budget), or None
    when even a dense store of the whole frame would fit (no need to look closer)."""
    if max_memory is None:
        available = available_memory()
        if available is None:
            return None
        max_memory = int(0.8 * available / ranks_on_node(local_ranks))
    budget = max_memory // 2
    dense = width * height * samples * channels * STORE_BYTES_PER_SAMPLE
    return None if dense <= budget else budget
