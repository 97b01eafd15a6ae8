"""Per-rank reads: each rank gets only its piece of a file.

- Array volumes (``.npy``, ``.raw``) are memory-mapped: each rank keeps views of its block
  of cells plus the shared node layer (``RectilinearGrid.split``), so only the pages of
  its own block are ever read from disk.
- HDF5 and NIfTI files are read per rank too (:data:`BLOCK_READERS`): each rank reads the
  hyperslab of its block (or, for an HDF5 point cloud, its rows) and nothing else; an
  Exodus II rank reads its element rows (``UnstructuredMesh.split``'s cell range, across
  element blocks) and the nodes they use.
- Multi-piece VTK files (``.pvtu``, ``.pvti``, ``.pvtr``, ``.pvts``, ``.vtm``, ``.pvd``)
  give each rank a contiguous run of their piece files, which it alone opens
  (:func:`hybridvr.io.vtkshares.read_rank_pieces`); these shares are not
  ``data.split(size)``'s pieces, but they cover the cells once, so the picture is the same.
- Every other format is a single file read by the root rank, split there in the data's
  own order (``data.split(size)``) and sent piece by piece, so no other rank ever holds
  the whole data set.

The pieces are exactly those ``render(data, comm=SimulatedComm(P))`` makes from the
whole data set, so the picture does not depend on how the data was read.
"""

from __future__ import annotations

import numpy as np

from .. import npz
from ..parallel import as_comm
from ..parallel.comm import message_bytes
from . import FORMATS, format_of, load
from .vtkfiles import PIECE_FORMATS
from .vtkshares import read_rank_pieces

#: Formats whose readers map the file instead of reading it.
MAPPED = ("npy", "raw")

#: Formats each rank reads its own piece of: name -> "module:function" taking
#: ``(path, size, ranks, **options)`` and returning the ranks' pieces (or None: read whole).
BLOCK_READERS = {"hdf5": "hdf5:read_hdf5_pieces", "nifti": "nifti:read_nifti_pieces",
                 "exodus": "exodus:read_exodus_pieces"}


class _Message(dict):
    """A received piece as the .npz readers take an archive (``files`` + ``[]``)."""

    @property
    def files(self):
        return list(self)


def _as_message(piece):
    """The arrays of a data piece, as the .npz layout stores them."""
    for kind, (cls, _, write) in npz._KINDS.items():
        if isinstance(piece, cls):
            return {"kind": np.array(kind), **write(piece)}
    raise TypeError(f"cannot send a {type(piece).__name__}")  # pragma: no cover - load() returns the kinds above


def _from_message(message, path):
    kind = str(message["kind"])
    return npz._KINDS[kind][1](_Message(message), path)


def load_pieces(path, comm, **options):
    """The pieces of the data in `path` for the ranks this process plays.

    Parameters
    ----------
    path : path-like
        Any file :func:`hybridvr.load` reads.
    comm : hybridvr.parallel.Comm or mpi4py communicator
        The ranks; every rank must call this (it is collective).
    **options
        Reader options, as for :func:`hybridvr.load`.

    Returns
    -------
    list
        One piece per local rank (``comm.local_ranks``): under MPI a list of one, for
        :class:`~hybridvr.parallel.SimulatedComm` all of them. Each piece has
        ``read_notes``, including how many bytes of arrays the rank received or
        mapped.

    Examples
    --------
    >>> import numpy as np, os, tempfile
    >>> from hybridvr.parallel import SimulatedComm
    >>> path = os.path.join(tempfile.mkdtemp(), "rho.npy")
    >>> np.save(path, np.arange(5 * 4 * 3, dtype=np.float32).reshape(5, 4, 3))
    >>> [p.dims for p in load_pieces(path, SimulatedComm(2))]
    [(3, 4, 3), (3, 4, 3)]
    """
    comm = as_comm(comm)
    # Under MPI a failing read (on the one rank that reads, say) must not leave the others
    # waiting in the exchange: it ends the job with one line naming the rank.
    with comm.failures_end_the_job():
        return _load_pieces(path, comm, options)


def _load_pieces(path, comm, options):
    size = comm.size
    fmt = FORMATS[options["format"]].name if options.get("format") in FORMATS else format_of(path).name
    if fmt in MAPPED:
        whole = load(path, **options)
        pieces = whole.split(size) if size > 1 else [whole]
        mine = [pieces[r] for r in comm.local_ranks]
        for piece in mine:
            piece.read_notes = [*getattr(whole, "read_notes", []),
                                f"memory-mapped block of {piece.num_cells} of {whole.num_cells} cells"]
        return mine
    if fmt in BLOCK_READERS:
        mine = _read_blocks(path, fmt, comm, options)
        if mine is not None:
            return mine
    if fmt in PIECE_FORMATS:
        mine = read_rank_pieces(path, comm, **options)
        if mine is not None:
            return mine
    # One rank reads; the pieces travel in the exchange's message format.
    sends = []
    for rank in comm.local_ranks:
        messages = [None] * size
        if rank == 0:
            whole = load(path, **options)
            notes = list(getattr(whole, "read_notes", []))
            pieces = whole.split(size) if size > 1 else [whole]
            messages = [{**_as_message(p), "read_notes": np.array(notes)} for p in pieces]
        sends.append(messages)
    received = comm.alltoallv(sends)
    mine = []
    for inbox in received:
        message = inbox[0]
        piece = _from_message({k: v for k, v in message.items() if k != "read_notes"}, path)
        piece.read_notes = [str(n) for n in message["read_notes"]] + [
            f"piece of {piece.num_cells} cells, {message_bytes(message)} bytes received from rank 0"]
        mine.append(piece)
    return mine


def _read_blocks(path, fmt, comm, options):
    """Each local rank's piece, read by the format's block reader (None: it reads whole).

    The options are checked as :func:`hybridvr.load` checks them."""
    import importlib
    import os
    from pathlib import Path

    from ..errors import InvalidParameterError
    from . import _common

    path = Path(os.fspath(path))
    takes = FORMATS[fmt].options
    given = {k: v for k, v in options.items() if v is not None and k not in ("field", "frame", "format")}
    unused = [name for name in given if name not in takes]
    if unused:
        names = ", ".join(f"{o}=" for o in ("field", *takes))
        raise InvalidParameterError(f"{', '.join(f'{n}=' for n in unused)} does not apply to {fmt} files "
                                    f"({path.name}); they take {names}")
    if "frame" in takes:
        given["frame"] = options.get("frame")
    else:
        _common.frame_index(path, options.get("frame"), 1)
    module, function = BLOCK_READERS[fmt].split(":")
    reader = getattr(importlib.import_module(f"{__package__}.{module}"), function)
    return reader(path, comm.size, list(comm.local_ranks), field=options.get("field"), **given)
