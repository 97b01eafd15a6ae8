"""Where the viewer's frames are rendered: in this process (:class:`Backend`), or on every
rank of an MPI job (:class:`MPIBackend` on rank 0, :func:`follow` on the others).

Every operation is a command ``(name, arguments)`` that each rank runs on its own piece
with the same collective calls in the same order (DESIGN "Comm interface"); under MPI,
rank 0 broadcasts the command first. So the page's camera and transfer-function changes
reach every rank, and every rank renders its piece.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from ..errors import FieldError, HybridVRError, RenderCancelled
from ..parallel.mpi import MPIComm
from ..render import _finite_range_of, render

#: Bins of the histogram under the opacity editor.
HISTOGRAM_BINS = 64
#: Seconds between two polls of a rank waiting for rank 0's next command (so Ctrl-C
#: reaches it: a rank blocked inside MPI_Bcast would not see the signal).
POLL_SECONDS = 0.002


def _bounds(piece, comm):
    lows = comm.allreduce([np.array(piece.bounds[0::2], dtype=np.float64)], "min")
    highs = comm.allreduce([np.array(piece.bounds[1::2], dtype=np.float64)], "max")
    return tuple(float(v) for pair in zip(lows, highs) for v in pair)


def _specs(piece, comm, field, opacity_field, log):
    """(colour spec, opacity spec) the renderer takes: with `log`, fields log10(spec) added
    to the piece (once), after a collective check that every value is > 0 (or NaN)."""
    if not log:
        return field, opacity_field
    names = []
    for spec in dict.fromkeys(s for s in (field, opacity_field) if s is not None):
        name = f"log10({spec})"
        selected = piece.field(spec)
        store = piece.point_data if selected.per_node else piece.cell_data
        bad = 0 if name in store else int(np.count_nonzero(selected.values <= 0))
        bad = comm.allreduce([bad], "sum")
        if bad:
            raise FieldError(f"scale log: field {spec!r} has {bad} value(s) <= 0; log10 needs positive values "
                             "(NaN is fine: it stays transparent)")
        if name not in store:
            with np.errstate(invalid="ignore"):
                store[name] = np.log10(np.asarray(selected.values, dtype=np.float64))  # grids' float32 too
        names.append(name)
    return names[0], (None if opacity_field is None else names[-1])


def field_summary(piece, comm, field, log, bins=HISTOGRAM_BINS):
    """The global finite range of `field` (in data units) and a histogram of its values
    (of log10 of them with `log`) for the opacity editor."""
    spec, _ = _specs(piece, comm, field, None, log)
    values = piece.field(spec).values
    lo, hi = _finite_range_of(values)
    lo, hi = comm.allreduce([lo], "min"), comm.allreduce([hi], "max")
    if lo > hi:
        raise FieldError(f"field {field!r}: no finite value")
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
    finite = values[np.isfinite(values)] if not np.isfinite(values).all() else values
    counts = comm.allreduce([np.histogram(finite, bins=edges)[0].astype(np.int64)], "sum")
    data_range = (10.0**lo, 10.0**hi) if log else (lo, hi)
    return {"field": field, "log": bool(log), "range": [float(v) for v in data_range],
            "edges": [float(e) for e in edges], "counts": [int(c) for c in counts]}


def render_frame(piece, comm, params, progress=None):
    """One frame of `params` (a dict: field, opacity_field, scale, transfer_function,
    camera, width, height, samples, sampler, background, options: more render()
    arguments); the RenderResult on rank 0."""
    log = params["scale"] == "log"
    color, opacity = _specs(piece, comm, params["field"], params["opacity_field"], log)
    return render(piece, color, opacity_field=opacity, camera=params["camera"],
                  transfer_function=params["transfer_function"], width=params["width"], height=params["height"],
                  samples=params["samples"], sampler=params["sampler"], background=params["background"],
                  progress=progress, comm=comm if comm.size > 1 else None, **params.get("options", {}))


COMMANDS = {"summary": field_summary, "render": render_frame}


def _stand_in(piece, comm, bounds, setting):
    """The previews' grid (:mod:`.proxy`) on rank 0, None elsewhere or without one (collective)."""
    from . import proxy

    dims = proxy.wanted_dims(setting, piece, bounds, comm)
    if dims is None:
        return None
    grid = proxy.preview_grid(piece, bounds, dims, comm)
    return grid if comm.rank == 0 else None


def render_preview(grid, params, progress=None):
    """A preview of `params` from the stand-in `grid`, in this process (the direct sampler:
    the page's sampler is the full frame's)."""
    from ..parallel import SerialComm

    options = {k: v for k, v in params.get("options", {}).items() if k == "threads"}
    return render_frame(grid, SerialComm(), {**params, "sampler": "auto", "options": options}, progress)


class Backend:
    """Runs the viewer's commands on `data` in this process.

    `cancel_inside_stages`: a cancellation may stop the core mid-stage (through
    ``_core.request_cancel``); true only in one process, where no other rank waits in a
    collective for this one.

    `preview_grid`: "auto", 0 or a node count: previews rendered from the data resampled
    on a grid (:mod:`.proxy`; "auto": tet meshes of over AUTO_MIN_TETS tets); the grid is
    ``self.proxy`` (None: previews render the data itself).
    """

    cancel_inside_stages = True

    def __init__(self, data, preview_grid="auto"):
        from ..parallel import SerialComm

        self.piece, self.comm = data, SerialComm()
        self.bounds = _bounds(data, self.comm)
        self.fields = (*data.point_data, *getattr(data, "cell_data", {}))
        self.proxy = _stand_in(data, self.comm, self.bounds, preview_grid)

    def check_field(self, spec):
        """FieldError unless this process's piece has field `spec`."""
        self.piece.field(spec)

    def run(self, name, *args, cancelled=None):
        """The result of command `name` (`cancelled()` is asked at each stage start of a render)."""
        progress = None
        if name in ("render", "preview"):
            progress = self._stage_check(cancelled)
        if name == "preview":
            return render_preview(self.proxy, *args, progress=progress)
        return COMMANDS[name](self.piece, self.comm, *args, **({"progress": progress} if progress else {}))

    def _stage_check(self, cancelled):
        if cancelled is None:
            return None

        def check(stage):
            if cancelled():
                raise RenderCancelled(f"the render was cancelled before stage {stage!r}")
        return check

    def close(self):
        """Ends the other ranks' command loops (nothing to do in one process)."""


class ViewerMPIComm(MPIComm):
    """The MPIComm of the viewer's renders: a failure still ends the job (never a hang),
    except RenderCancelled, which every rank raises at the same stage boundary."""

    @contextlib.contextmanager
    def failures_end_the_job(self):
        try:
            yield
        except RenderCancelled:
            raise
        except BaseException:
            with super().failures_end_the_job():
                raise


def _collective_check(comm, cancelled):
    """A render's progress callback under MPI: at each stage start every rank learns
    (one allreduce) whether rank 0 wants the frame cancelled, and all stop together."""
    def check(stage):
        asked = bool(cancelled()) if cancelled is not None else False
        if comm.allreduce([asked], "or"):
            raise RenderCancelled(f"the render was cancelled before stage {stage!r}")
    return check


class MPIBackend(Backend):
    """Rank 0's side of a viewer under mpiexec: each command is broadcast, then run here
    as on every other rank (those run :func:`follow`). All MPI calls come from the one
    thread that calls :meth:`run` (the viewer's render thread)."""

    cancel_inside_stages = False

    def __init__(self, piece, comm, preview_grid="auto"):
        self.piece, self.comm = piece, ViewerMPIComm(comm.comm)
        self.bounds = _bounds(piece, self.comm)
        self.fields = (*piece.point_data, *getattr(piece, "cell_data", {}))
        self.proxy = _stand_in(piece, self.comm, self.bounds, preview_grid)  # as follow() does
        self._closed = False

    def _broadcast(self, command):
        self.comm.comm.Ibarrier().Wait()
        self.comm.comm.bcast(command, root=0)

    def run(self, name, *args, cancelled=None):
        if name == "preview":  # the stand-in is rank 0's alone: no other rank takes part
            return render_preview(self.proxy, *args, progress=self._stage_check(cancelled))
        self._broadcast((name, args))
        progress = {"progress": _collective_check(self.comm, cancelled)} if name == "render" else {}
        return COMMANDS[name](self.piece, self.comm, *args, **progress)

    def close(self):
        if not self._closed:
            self._closed = True
            self._broadcast(("quit", ()))


def follow(piece, comm, preview_grid="auto"):
    """The command loop of ranks other than 0: run rank 0's commands on this rank's piece
    until it says "quit" (`preview_grid` as rank 0's MPIBackend got it). Bad input that every rank meets alike (a missing field, log of
    values <= 0, a cancelled frame) is rank 0's to report; the loop goes on."""
    comm = ViewerMPIComm(comm.comm)
    bounds = _bounds(piece, comm)  # the collectives of MPIBackend.__init__
    _stand_in(piece, comm, bounds, preview_grid)
    while True:
        request = comm.comm.Ibarrier()
        while not request.Test():
            time.sleep(POLL_SECONDS)
        name, args = comm.comm.bcast(None, root=0)
        if name == "quit":
            return
        progress = {"progress": _collective_check(comm, None)} if name == "render" else {}
        try:
            COMMANDS[name](piece, comm, *args, **progress)
        except HybridVRError:
            pass
