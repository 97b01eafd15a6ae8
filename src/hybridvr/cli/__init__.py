"""The ``hybridvr`` command: ``demo [--kind K]``, ``render FILE`` (any format :func:`hybridvr.load`
reads, also under mpiexec, and from a ``--scene`` TOML file), ``info FILE``, ``simulate`` and
``movie [FILE] --orbit DEGREES | --path PATH.json`` (numbered PNGs, resumable, and an MP4) and
``view [FILE]`` (an interactive view in a browser, :mod:`hybridvr.viewer`).

Every bad option value (on the command line or in a scene file) is one line,
``hybridvr: error: ...``, and exit code 2; see docs/guide.md for the options.

One module per concern:

================== ==========================================================================
options            defaults and the parser of each option value (command line or TOML)
scene              ``--scene`` files; the settings: defaults < scene file < command line
parser             the argparse parser of every subcommand
data               reading (``hybridvr.load``, a rank's piece under mpiexec), demo data, ``--crop``,
                   ``--scale log`` fields
transfer_function  the transfer function of ``--colormap/--opacity/--range/--scale``; the demos' looks
view               the camera of ``--camera/--view/--view-up/--azimuth/--elevation/--zoom``
legend             the colour bar of ``--legend``: title, 5 ticks, outside the data or inside
rank_table         the per-rank work table (``simulate``, ``--stats``), on stderr
progress           the progress of a command's stages on stderr (a rich bar on a terminal, else lines)
memory             the memory a render needs: ``info``'s estimate, ``render``'s check before it starts
info               ``hybridvr info``: counts, bounds, per-field percentiles and histograms, memory
movie_command      ``hybridvr movie``
render_command     ``hybridvr demo``, ``render`` and ``simulate``
view_command       ``hybridvr view`` (the settings as :func:`hybridvr.viewer.view` takes them)
================== ==========================================================================
"""

from __future__ import annotations

import sys

from .. import errors
from .data import READER_OPTIONS, crop, load_file
from .info import FIELD_COLUMNS, HISTOGRAM_BINS, describe, memory_estimate, print_info, run_info
from .legend import TICKS, draw_legend, tick_labels
from .memory import IMAGE_BYTES_PER_PIXEL, render_estimate
from .movie_command import run_movie
from .options import (COMMAND_DEFAULTS, DEFAULTS, DEMO_KINDS, EXIT_ERROR, KERNEL_CHOICES, ORBIT_DEGREES_PER_FRAME,
                      PARSERS, PATH_FRAMES, SAMPLER_CHOICES, SCALES)
from .parser import MOVIE_SKIPS, SIGNED_OPTIONS, VIEW_SKIPS, _join_signed_values, build_parser
from .rank_table import RANK_COLUMNS, print_rank_table
from .render_command import run_render
from .scene import PATH_KEYS, _settings
from .transfer_function import DEMO_OPACITY, DEMO_POINTS_LOG_RANGE, DEMO_POINTS_OPACITY, _demo_transfer_function
from .view import DEMO_ZOOM
from .view_command import run_view

__all__ = ["COMMAND_DEFAULTS", "DEFAULTS", "DEMO_KINDS", "DEMO_OPACITY", "DEMO_POINTS_LOG_RANGE", "HISTOGRAM_BINS",
           "IMAGE_BYTES_PER_PIXEL", "TICKS", "render_estimate", "tick_labels",
           "DEMO_POINTS_OPACITY", "DEMO_ZOOM", "EXIT_ERROR", "FIELD_COLUMNS", "KERNEL_CHOICES", "MOVIE_SKIPS",
           "ORBIT_DEGREES_PER_FRAME", "PARSERS", "PATH_FRAMES", "PATH_KEYS", "RANK_COLUMNS", "READER_OPTIONS",
           "SAMPLER_CHOICES", "SCALES", "SIGNED_OPTIONS", "VIEW_SKIPS", "build_parser", "crop", "describe",
           "draw_legend", "load_file", "main", "memory_estimate", "print_info", "print_rank_table", "_demo_transfer_function",
           "_join_signed_values"]

#: The function that runs each subcommand with its settings.
COMMANDS = {"demo": run_render, "render": run_render, "simulate": run_render, "info": run_info, "movie": run_movie,
            "view": run_view}


def main(argv=None):
    """Entry point of the ``hybridvr`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(_join_signed_values(sys.argv[1:] if argv is None else argv))
    try:
        settings = _settings(args, parser)
        code = COMMANDS[settings.command](settings)
    except errors.HybridVRError as exc:
        print(f"hybridvr: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("hybridvr: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout piped into a command that stopped reading (| head): not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes
        return 1
    return code or 0
