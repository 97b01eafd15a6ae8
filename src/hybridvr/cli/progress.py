"""Progress of a command's stages on stderr: on a terminal a rich progress bar (the frame's
percentage and time left, and a row per stage with its time), piped one line per stage;
``--quiet`` neither.

The renderer reports when each stage starts (``render(progress=)``), not how far a stage
has got, so the frame's percentage advances at stage ends, by each stage's usual share of
a frame's time (:data:`STAGE_SHARES`); the spinner and the stage's running time show that
a long stage is working.
"""

from __future__ import annotations

import contextlib
import sys
import time

#: What each stage does, as its progress line says it (the render stages as ``stats["seconds"]`` names them).
STAGE_TITLES = {
    "read": "reading the data", "demo": "making the demo data set", "scene": "field ranges, camera and element ids",
    "stage1": "stage 1: sampling the small elements", "partition": "partitioning the image",
    "exchange": "stage 2: exchanging samples", "stage3": "stage 3: sampling the large elements and compositing",
    "composite": "compositing", "collect": "collecting the image", "write": "writing the image",
}
#: A stage's usual share of a command's time (percent), by which the frame's bar advances
#: when the stage ends: sampling (stage 1) and stage 3 with compositing dominate.
STAGE_SHARES = {"read": 8, "demo": 8, "scene": 4, "stage1": 38, "partition": 2, "exchange": 4, "stage3": 36, "composite": 4,
                "collect": 2, "write": 2}


class _Lines:
    """Piped: one line per stage on stderr, with the time since the command started."""

    def __init__(self, title, file):
        self.title, self.file, self.start = title, file, time.perf_counter()

    def __call__(self, stage):
        elapsed = time.perf_counter() - self.start
        print(f"hybridvr: [{elapsed:6.1f} s] {self.title}: {STAGE_TITLES.get(stage, stage)}", file=self.file,
              flush=True)

    def done(self):
        pass


class _Bar:
    """On a terminal: the frame's bar (percentage, elapsed, time left) and a row per stage."""

    def __init__(self, progress, title):
        self.progress, self.stage, self.completed = progress, None, 0
        self.frame = progress.add_task(title, total=100)

    def _end_stage(self):
        if self.stage is not None:
            task, name = self.stage
            self.progress.update(task, total=1, completed=1)
            self.completed = min(99, self.completed + STAGE_SHARES.get(name, 0))
            self.progress.update(self.frame, completed=self.completed)

    def __call__(self, stage):
        self._end_stage()
        self.stage = (self.progress.add_task(f"  {STAGE_TITLES.get(stage, stage)}", total=None), stage)

    def done(self):
        self._end_stage()
        self.stage = None
        self.progress.update(self.frame, completed=100)


@contextlib.contextmanager
def stage_progress(title, *, enabled=True, file=None, terminal=None):
    """A callable ``report(stage)`` to call as each stage starts (it is ``render(progress=)``).

    `enabled` False (``--quiet``, or a rank other than the root): reports nothing. On a
    terminal (`terminal` None: whether `file`, default stderr, is one) a rich progress
    display; otherwise one line per stage.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> with stage_progress("rendering 64x64x100", file=out, terminal=False) as report:
    ...     report("stage1")
    >>> out.getvalue().startswith("hybridvr: [") and out.getvalue().endswith("stage 1: sampling the small elements\\n")
    True
    """
    file = sys.stderr if file is None else file
    if not enabled:
        yield lambda stage: None
        return
    terminal = file.isatty() if terminal is None else terminal
    if not terminal:
        yield _Lines(title, file)
        return
    from rich.console import Console
    from rich.progress import (BarColumn, Progress, SpinnerColumn, TaskProgressColumn, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(),
               TimeElapsedColumn(), TimeRemainingColumn())
    # Transient: the display goes when the command ends, leaving its result (or error) line alone.
    with Progress(*columns, console=Console(file=file), transient=True) as progress:
        bar = _Bar(progress, title)
        yield bar
        bar.done()
