"""Helpers of the command-line tests: the hybridvr command run as a user types it, and its
stderr without the progress lines and notes (``hybridvr: [ 0.1 s] ...``, ``hybridvr: wrote ...``)."""

import os
import subprocess
import sys


#: How the progress lines and the notes of a command begin.
NOTES = ("hybridvr: [", "hybridvr: rendering field ", "hybridvr: wrote ")


def messages(err):
    """The lines of `err` that are not progress lines or notes: errors, warnings, anything else."""
    return [line for line in err.strip().splitlines() if not line.startswith(NOTES)]


def hybridvr(*argv, cwd=None, env=None, timeout=300, launcher=()):
    """``hybridvr ARGV...`` in a subprocess (``python -m hybridvr.cli``, the entry point's
    module), stderr piped; `launcher` goes in front (e.g. ``mpiexec -n 2``)."""
    environment = {**os.environ, "SKBUILD_EDITABLE_VERBOSE": "0", **(env or {})}  # an editable install's rebuild
    return subprocess.run([*launcher, sys.executable, "-m", "hybridvr.cli", *map(str, argv)], cwd=cwd,
                          env=environment, capture_output=True, text=True, timeout=timeout)
