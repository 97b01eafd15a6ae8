"""The per-rank work table of ``hybridvr simulate`` and ``--stats`` under several ranks."""

from __future__ import annotations

import sys

RANK_COLUMNS = ("elements_sampled", "elements_deferred", "samples_stage1", "samples_kept", "samples_received",
                "samples_stage3", "samples_sent", "elements_sent", "bytes_sent", "sample_store_peak_bytes")


def print_rank_table(stats, file=None):
    """The per-rank work and traffic, and the imbalance, as a table (rich)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{len(stats['ranks'])} ranks")
    table.add_column("rank", justify="right")
    for column in RANK_COLUMNS:
        table.add_column(column.replace("_", " "), justify="right")
    for rank, row in enumerate(stats["ranks"]):
        table.add_row(str(rank), *(f"{row[c]:,}" for c in RANK_COLUMNS))
    console = Console(file=file or sys.stdout, width=200)
    console.print(table)
    imbalance = stats["imbalance"]
    console.print(f"imbalance (max/mean work): stage 1 {imbalance['stage1']:.3f}, "
                  f"post-exchange {imbalance['post_exchange']:.3f}")
