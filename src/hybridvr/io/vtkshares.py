"""Per-rank reads of multi-piece VTK files (``.pvti``, ``.pvtr``, ``.pvts``, ``.pvtu``,
``.vtm``, ``.pvd``): each rank reads a contiguous run of the piece files, balanced by
their cells (:func:`read_rank_pieces`), with :mod:`hybridvr.io.vtkfiles`' index and
piece readers, so that a share is built as a whole read builds the same pieces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FieldError, HybridVRError, InvalidParameterError, MissingDependencyError, ReadError
from . import _common
from ._optional import require
from .vtkfiles import PIECE_FORMATS, NotUniform, _cells, read_index, read_share
from .vtkobjects import LowerDimensional

__all__ = ["read_rank_pieces", "balanced_runs"]


def balanced_runs(weights, parts):
    """`parts` contiguous runs ``(start, stop)`` of the items, each of at least one
    item, whose weight sums are as even as cutting in order allows.

    Examples
    --------
    >>> balanced_runs([1, 1, 1, 1, 1], 2)
    [(0, 2), (2, 5)]
    >>> balanced_runs([4, 1, 1, 1, 1], 2)
    [(0, 1), (1, 5)]
    """
    weights = np.asarray(weights, dtype=np.float64)
    n = len(weights)
    if not 1 <= parts <= n:
        raise ValueError(f"balanced_runs: {parts} runs of {n} items")
    total = np.concatenate([[0.0], np.cumsum(weights)])
    bounds = [0]
    for r in range(1, parts):
        target = total[-1] * r / parts
        cut = int(np.searchsorted(total, target))
        if cut > 0 and target - total[cut - 1] <= total[min(cut, n)] - target:
            cut -= 1  # the nearer of the two cuts around the target
        bounds.append(min(max(cut, bounds[-1] + 1), n - (parts - r)))
    return list(zip(bounds, bounds[1:] + [n]))


def _is_box(extents):
    """Whether pieces of these owned extents make one block of cells (no gap, no overlap)."""
    lo = [min(e[0][a] for e in extents) for a in range(3)]
    hi = [max(e[1][a] for e in extents) for a in range(3)]
    return sum(_cells(*e) for e in extents) == _cells(lo, hi)


def _boxes(extents):
    """box[a][b]: whether pieces a..b-1 make one block of cells, for every run."""
    box = []
    for a in range(len(extents)):
        lo, hi, total, row = list(extents[a][0]), list(extents[a][1]), 0, [False] * (len(extents) + 1)
        for b in range(a + 1, len(extents) + 1):
            lo = [min(u, v) for u, v in zip(lo, extents[b - 1][0])]
            hi = [max(u, v) for u, v in zip(hi, extents[b - 1][1])]
            total += _cells(*extents[b - 1])
            row[b] = total == _cells(lo, hi)
        box.append(row)
    return box


#: Beyond this many (pieces^2 x ranks) steps, structured pieces that the balanced cut
#: does not give as blocks are read by rank 0 instead of searching for other cuts.
_SEARCH_LIMIT = 2_000_000


def _block_runs(extents, weights, parts):
    """The contiguous runs, one per part, each making one block of cells, whose largest
    weight is smallest (dynamic programming); None if there are none."""
    n = len(extents)
    if n * n * parts > _SEARCH_LIMIT:
        return None
    box, total = _boxes(extents), np.concatenate([[0], np.cumsum(weights)])
    inf = float("inf")
    # best[p][j]: the smallest largest weight of j pieces cut into p runs; cut[p][j] the last run's start
    best = [[inf] * (n + 1) for _ in range(parts + 1)]
    cut = [[0] * (n + 1) for _ in range(parts + 1)]
    best[0][0] = 0.0
    for p in range(1, parts + 1):
        for j in range(p, n - (parts - p) + 1):
            for i in range(p - 1, j):
                if best[p - 1][i] < inf and box[i][j]:
                    cost = max(best[p - 1][i], float(total[j] - total[i]))
                    if cost < best[p][j]:
                        best[p][j], cut[p][j] = cost, i
    if best[parts][n] == inf:
        return None
    runs, j = [], n
    for p in range(parts, 0, -1):
        runs.append((cut[p][j], j))
        j = cut[p][j]
    return runs[::-1]


def _rank_runs(index, size):
    """The runs of pieces per rank (balanced by cells where the header tells them), or
    None when structured pieces cannot be cut into runs that each make one block."""
    weights = index.cells if index.cells is not None else [1] * len(index.files)
    runs = balanced_runs(weights, size)
    if index.extents is None:
        return runs
    if all(_is_box(index.extents[a:b]) for a, b in runs):
        return runs
    return _block_runs(index.extents, weights, size)


def _share_kind(index):
    """The kind every rank's share must be, as the whole file is (see merge)."""
    from . import FORMATS, format_of

    def cloud(file):
        if file.suffix.lower() == ".vtp":
            return True
        try:
            return FORMATS[format_of(file).name].returns == "PointCloud"
        except ReadError:
            return False

    return "cloud" if all(cloud(f) for f in index.files) else "mesh"


_ERRORS = {cls.__name__: cls for cls in (ReadError, FieldError, MissingDependencyError, InvalidParameterError)}


def _summary(data):
    """What every rank's share must agree on: the kind and the fields."""
    return type(data).__name__, tuple(sorted(data.point_data)), tuple(sorted(getattr(data, "cell_data", {})))


def read_rank_pieces(path, comm, *, field=None, frame=None, format=None, **others):
    """Each local rank's share of a multi-piece file, read from its own piece files only.

    Piece files go to ranks in file order, in contiguous runs balanced by the pieces'
    cell counts where the header tells them (``.pvti``, ``.pvtr``, ``.pvts``), else by
    their number. Collective: every rank calls it.

    Parameters
    ----------
    path : path-like
        A ``.pvtu``, ``.pvti``, ``.pvtr``, ``.pvts``, ``.vtm`` or ``.pvd`` file (a .pvd
        timestep of one multi-piece part reads that part's pieces).
    comm : hybridvr.parallel.Comm
    field, frame, format
        As for :func:`hybridvr.io.load`.
    **others
        Other options of :func:`hybridvr.io.load`: none applies (when one is given,
        None is returned and the ordinary read rejects it).

    Returns
    -------
    list or None
        One data set per local rank, with ``read_notes`` saying which pieces it read;
        None when rank 0 should read the file whole and split it instead: fewer pieces
        than ranks, or pieces that cannot give every rank the same kind of data as the
        whole file.

    Raises
    ------
    ReadError, FieldError
        On every rank, when any rank's pieces cannot be read.
    """
    if any(v is not None for v in others.values()) or comm.size == 1:
        return None
    from . import FORMATS, format_of

    path = Path(path)
    fmt = FORMATS[format].name if format in FORMATS else format_of(path).name
    if fmt not in PIECE_FORMATS:
        return None
    if fmt != "pvd":
        require("vtkmodules", f"{fmt} files")
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    index = read_index(path, fmt, frame)
    if fmt == "pvd" and len(index.files) == 1 and index.files[0].suffix.lower()[1:] in PIECE_FORMATS:
        shares = read_rank_pieces(index.files[0], comm, field=field)  # one timestep, one multi-piece part
        for share in shares or []:
            share.read_notes = [*index.notes, *share.read_notes]
        return shares
    runs = _rank_runs(index, comm.size) if len(index.files) >= comm.size else None
    if runs is None:
        return None
    kind = _share_kind(index) if fmt in ("vtm", "pvd") else None
    specs = _common.wanted_fields(field)
    shares, statuses = [], []
    for rank in comm.local_ranks:
        start, stop = runs[rank]
        names = ", ".join(f.name for f in index.files[start:stop])
        notes = [*index.notes, f"rank {rank} of {comm.size}: read pieces {start}..{stop - 1} of {len(index.files)} "
                               f"({names})"]
        try:
            share = read_share(index, range(start, stop), specs, field, notes, kind=kind, exact=True)
            statuses.append(("ok", *_summary(share)))
            shares.append(_common.attach(share, notes))
        except (NotUniform, LowerDimensional):
            statuses.append(("fallback",))
            shares.append(None)
        except HybridVRError as exc:
            statuses.append(("error", type(exc).__name__, str(exc)))
            shares.append(None)
    everyone = comm.allgather(statuses)
    for status in everyone:  # every rank raises the same error, none waits for the others
        if status[0] == "error":
            raise _ERRORS.get(status[1], ReadError)(status[2])
    if any(s[0] != "ok" for s in everyone) or len(set(everyone)) > 1:
        return None
    return shares
