"""``python -m hybridvr.viewer [FILE] [--port N] [--host H] [--no-browser] [--field F] ...``:
the viewer without the ``hybridvr`` command (``hybridvr view`` takes every render option)."""

import argparse
import sys

from ..errors import HybridVRError
from .app import view


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m hybridvr.viewer", description=__doc__)
    p.add_argument("file", nargs="?", default=None, help="data file (default: the demo data set)")
    p.add_argument("--port", type=int, default=0, help="port (default 0: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument("--field", default=None)
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--size", default=None, metavar="WxH")
    p.add_argument("--close-grace", type=float, default=3.0, help="seconds after the last page closed")
    args = p.parse_args(argv)
    comm = None
    try:
        import os

        if int(os.environ.get("PMI_SIZE", "1") or 1) > 1:
            from ..parallel import MPIComm

            comm = MPIComm()
        data = None
        if args.file is not None:
            from ..io import load

            data = load(args.file, comm=comm)
        size = tuple(int(v) for v in args.size.lower().split("x")) if args.size else None
        return view(data, comm=comm, host=args.host, port=args.port, open_browser=not args.no_browser,
                    source_file=args.file, close_grace=args.close_grace, field=args.field, samples=args.samples,
                    size=size)
    except HybridVRError as exc:
        print(f"hybridvr: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hybridvr: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
