"""The ``hybridvr`` command: ``demo [--kind K]``, ``render FILE.npz`` (also under mpiexec) and ``simulate``."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys

from . import errors

EXIT_ERROR = 2
# Three translucent bands of the demo density: the halo, the shell and the blobs (tets, hexes, grid, curvilinear).
DEMO_OPACITY = [(0.0, 0.0), (0.04, 0.0), (0.07, 0.08), (0.1, 0.0), (0.2, 0.0), (0.3, 0.5), (0.36, 0.0),
                (0.5, 0.0), (0.62, 0.9), (1.0, 1.0)]
# The point clusters' density spans three decades (Plummer profiles): opacity rises over it
# and the colormap is laid out on log10(density) in [-3, 0].
DEMO_POINTS_OPACITY = [(0.0, 0.0), (0.0005, 0.0), (0.002, 0.03), (0.01, 0.08), (0.05, 0.2), (0.3, 0.5),
                       (1.0, 0.9)]
DEMO_POINTS_LOG_RANGE = (-3.0, 0.0)
#: Camera zoom of each demo (with --camera outside and no --zoom): the data fill the frame.
DEMO_ZOOM = {"tets": 1.3, "hexes": 1.3, "grid": 1.3, "curvilinear": 1.3, "points": 1.8}


def _size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1024x768") from None
    return w, h


def _rgb(text):
    try:
        rgb = tuple(float(v) for v in text.split(","))
    except ValueError:
        rgb = ()
    if len(rgb) != 3:
        raise argparse.ArgumentTypeError(f"--background {text!r}: expected R,G,B, e.g. 0.1,0.1,0.2")
    return rgb


def _add_view_options(p):
    p.add_argument("-o", "--output", default=None, help="output PNG (or .npy for the float rgba array)")
    p.add_argument("--size", type=_size, default=(1024, 1024), metavar="WxH", help="image size (default 1024x1024)")
    p.add_argument("--samples", type=int, default=1000, help="samples per ray (default 1000)")
    p.add_argument("--camera", default="outside",
                   help="outside (fit the data), inside (at the centre looking along +x), or a camera .json file")
    p.add_argument("--azimuth", type=float, default=0.0, help="rotate the camera about view up (degrees)")
    p.add_argument("--elevation", type=float, default=0.0, help="rotate the camera up (degrees)")
    p.add_argument("--zoom", type=float, default=1.0, help="zoom factor (> 1 magnifies)")
    p.add_argument("--colormap", default=None, help="colormap name (e.g. viridis, inferno, coolwarm)")
    p.add_argument("--small-elements", choices=("nearest", "drop"), default="drop",
                   help="sub-sample elements: write their nearest sample, or drop them")
    p.add_argument("--large-element-samples", type=int, default=100,
                   help="screen-box samples above which an element is deferred to stage 3 (default 100)")
    p.add_argument("--threads", type=int, default=None, help="OpenMP threads (default: all cores)")
    p.add_argument("--background", type=_rgb, default=(0.0, 0.0, 0.0), metavar="R,G,B",
                   help="background colour, components in [0, 1] (default 0,0,0)")
    p.add_argument("--transparent", action="store_true", help="write an RGBA PNG without background")
    p.add_argument("--no-clobber", action="store_true", help="refuse to overwrite an existing output file")
    p.add_argument("--max-memory", default=None, metavar="BYTES",
                   help="memory budget per rank, e.g. 4GB (default: 80%% of the available memory / ranks per node)")
    p.add_argument("--stats", action="store_true", help="print the work counters as JSON")


DEMO_KINDS = ("tets", "hexes", "grid", "curvilinear", "points")
SAMPLER_CHOICES = ("auto", "raster", "direct", "kernel")
KERNEL_CHOICES = ("paper", "inverse_square", "wendland")


def _add_sampler_options(p):
    p.add_argument("--sampler", choices=SAMPLER_CHOICES, default="auto",
                   help="auto (the default: the data kind's own, i.e. raster for meshes and curvilinear grids, "
                        "direct for rectilinear grids, kernel for point clouds), raster (3D rasterization; "
                        "not for point clouds), direct (rectilinear grids only) or kernel (each point or element "
                        "spread over its radius)")
    p.add_argument("--kernel", choices=KERNEL_CHOICES, default="paper",
                   help="weight function of the kernel sampler (default paper)")


def build_parser():
    parser = argparse.ArgumentParser(prog="hybridvr", description="Hybrid sample-based volume renderer.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="render a built-in synthetic data set",
        description="Render a built-in deterministic data set (hybridvr.demo): a perturbed tet mesh of about "
                    "200 K tets (tets, the default), a perturbed hex mesh of 59 K hexes (hexes), a 64^3 uniform "
                    "grid (grid), all three of the same density field; a twisted curvilinear bulb (curvilinear); "
                    "or 100 K particles in four clusters (points).")
    demo.add_argument("--kind", choices=DEMO_KINDS, default="tets",
                      help="which data set (default tets; see above)")
    demo.add_argument("--tets", type=int, default=None,
                      help="approximate number of tets, with --kind tets (default 200000)")
    _add_sampler_options(demo)
    _add_view_options(demo)
    demo.set_defaults(background=(0.05, 0.05, 0.08))
    demo.set_defaults(output="demo.png")
    render = sub.add_parser(
        "render", help="render an .npz data file",
        description="Render a data set stored in hybridvr's .npz layout (see hybridvr.npz): an unstructured mesh, "
                    "a rectilinear or curvilinear grid, or a point cloud, as the file's 'kind' says.")
    render.add_argument("file", help="input .npz file")
    render.add_argument("--field", default=None, help="colour field (name, name:magnitude, name:x)")
    render.add_argument("--opacity-field", default=None, help="field that drives opacity (default: --field)")
    _add_sampler_options(render)
    _add_view_options(render)
    simulate = sub.add_parser(
        "simulate", help="render on P virtual ranks and print the per-rank work",
        description="Run the hybrid scheme on P simulated ranks in this process (SimulatedComm): print each "
                    "rank's work and traffic and the imbalance, and write the image (identical to a serial render).")
    simulate.add_argument("file", nargs="?", default=None, help="input .npz file (default: the demo data set)")
    simulate.add_argument("--ranks", type=int, default=16, help="number of simulated ranks (default 16)")
    simulate.add_argument("--tets", type=int, default=200_000, help="demo data size when no file is given")
    simulate.add_argument("--field", default=None, help="colour field (name, name:magnitude, name:x)")
    simulate.add_argument("--opacity-field", default=None, help="field that drives opacity (default: --field)")
    _add_sampler_options(simulate)
    _add_view_options(simulate)
    simulate.set_defaults(output="simulate.png")
    return parser


def _launcher_comm():
    """MPIComm when started by mpiexec with more than one rank (else None)."""
    import os

    for variable in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE"):
        if int(os.environ.get(variable, "1") or 1) > 1:
            from .parallel import MPIComm

            return MPIComm()
    return None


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


def _camera(args, bounds):
    from .camera import Camera

    if args.camera == "outside":
        camera = Camera.fit(bounds)
    elif args.camera == "inside":
        camera = Camera.inside(bounds)
    else:
        try:
            with open(args.camera) as f:
                camera = Camera.from_dict(json.load(f))
        except (OSError, json.JSONDecodeError) as exc:
            raise errors.ReadError(f"--camera {args.camera}: not 'outside', 'inside' or a readable camera JSON ({exc})") from None
    if args.azimuth:
        camera.azimuth(args.azimuth)
    if args.elevation:
        camera.elevation(args.elevation)
    if args.zoom != 1.0:
        camera.zoom(args.zoom)
    return camera


@contextlib.contextmanager
def _progress(message):
    """A spinner on a terminal (renders take seconds); silent otherwise or without a message."""
    if message is None or not sys.stderr.isatty():
        yield lambda stage: None
        return
    from rich.console import Console

    with Console(stderr=True).status(message) as status:
        yield lambda stage: status.update(f"{message}: {stage}")


def _demo_data(kind, tets):
    """The built-in data set of ``hybridvr demo --kind KIND``."""
    from . import demo
    from .mesh import UnstructuredMesh

    if tets is not None and kind != "tets":
        raise errors.InvalidParameterError(f"--tets {tets}: applies to --kind tets only, not --kind {kind}")
    if kind in ("tets", "hexes"):
        d = demo.demo_tets(target_tets=200_000 if tets is None else tets) if kind == "tets" else demo.demo_hexes()
        block = "tetra" if kind == "tets" else "hexahedron"
        return UnstructuredMesh(d["points"], {block: d[block]}, point_data=d["point_data"], cell_data=d["cell_data"])
    return {"grid": demo.demo_grid, "curvilinear": demo.demo_curvilinear, "points": demo.demo_points}[kind]()


def _demo_transfer_function(kind, colormap):
    """Each demo's look: the bands of DEMO_OPACITY on the demo density (all kinds but points),
    or, for the points, DEMO_POINTS_OPACITY with the colormap spread over log10(density)."""
    import numpy as np

    from .transfer import TransferFunction

    if kind != "points":
        return TransferFunction(colormap=colormap or "turbo", range=(0.0, 0.8), opacity=DEMO_OPACITY)
    exponents = np.linspace(*DEMO_POINTS_LOG_RANGE, 16)
    rgb = TransferFunction(colormap=colormap or "inferno", range=DEMO_POINTS_LOG_RANGE).color(exponents)
    colors = [(float(10.0**e), tuple(float(c) for c in row)) for e, row in zip(exponents, rgb)]
    return TransferFunction(colors=[(0.0, colors[0][1])] + colors, opacity=DEMO_POINTS_OPACITY)


def _data(args):
    """(data, colour field, opacity field, transfer function, demo kind or None) of the command's data."""
    from .transfer import TransferFunction

    if args.command == "demo" or (args.command == "simulate" and args.file is None):
        kind = getattr(args, "kind", "tets")
        data = _demo_data(kind, args.tets)
        tf = _demo_transfer_function(kind, args.colormap)
        return data, getattr(args, "field", None) or "density", getattr(args, "opacity_field", None), tf, kind
    from .npz import load_npz

    data = load_npz(args.file)
    return data, args.field, args.opacity_field, TransferFunction(colormap=args.colormap or "viridis"), None


def _run(args):
    from .parallel import SimulatedComm
    from .render import render
    from .result import check_output_path

    mesh, field, opacity_field, tf, demo_kind = _data(args)
    camera = _camera(args, mesh.bounds)
    if demo_kind is not None and args.camera == "outside" and args.zoom == 1.0:
        camera.zoom(DEMO_ZOOM[demo_kind])  # the demo's features fill the frame better
    if args.command == "simulate":
        comm = SimulatedComm(args.ranks) if args.ranks >= 1 else None
        if comm is None:
            raise errors.InvalidParameterError(f"--ranks {args.ranks}: expected at least 1")
        # The pieces themselves for a curvilinear grid: with more ranks than cell layers its
        # split() gives UnstructuredMesh pieces, which render() takes as a list of that kind.
        from .curvilinear import CurvilinearGrid

        data = mesh.split(args.ranks) if isinstance(mesh, CurvilinearGrid) and args.ranks > 1 else mesh
    else:
        comm = _launcher_comm()
        data = mesh.split(comm.size)[comm.rank] if comm is not None else mesh
    is_root = comm is None or comm.is_root()
    output = args.output or "render.png"
    check_output_path(output, overwrite=not args.no_clobber)
    width, height = args.size
    with _progress(f"rendering {width}x{height}x{args.samples}" if is_root else None) as progress:
        result = render(data, field, opacity_field=opacity_field, camera=camera,
                        transfer_function=tf, width=width, height=height, samples=args.samples,
                        small_elements=args.small_elements, large_element_samples=args.large_element_samples,
                        sampler=args.sampler, kernel=args.kernel,
                        background=args.background, threads=args.threads, progress=progress, comm=comm,
                        max_memory=args.max_memory)
    if not is_root:
        return
    result.save(output, transparent=args.transparent, overwrite=not args.no_clobber)
    if args.command == "simulate" or (args.stats and len(result.stats["ranks"]) > 1):
        print_rank_table(result.stats)
    if args.stats:
        print(json.dumps(result.stats, indent=2))
    print(f"wrote {output} ({width}x{height}, {sum(result.stats['seconds'].values()):.2f} s)", file=sys.stderr)


def main(argv=None):
    """Entry point of the ``hybridvr`` command; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        _run(args)
    except errors.HybridVRError as exc:
        print(f"hybridvr: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("hybridvr: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
