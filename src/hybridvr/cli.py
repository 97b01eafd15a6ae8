"""The ``hybridvr`` command: ``demo [--kind K]``, ``render FILE`` (any format :func:`hybridvr.load`
reads, also under mpiexec, and from a ``--scene`` TOML file), ``info FILE``, ``simulate`` and
``movie [FILE] --orbit DEGREES | --path PATH.json`` (numbered PNGs, resumable, and an MP4).

Every bad option value (on the command line or in a scene file) is one line,
``hybridvr: error: ...``, and exit code 2; see docs/guide.md for the options.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import json
import math
import sys
from pathlib import Path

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

DEMO_KINDS = ("tets", "hexes", "grid", "curvilinear", "points")
SAMPLER_CHOICES = ("auto", "raster", "direct", "kernel")
KERNEL_CHOICES = ("paper", "inverse_square", "wendland")
SCALES = ("linear", "log")
#: The options of :func:`hybridvr.load`, passed on only when given.
READER_OPTIONS = ("dims", "dtype", "order", "spacing", "origin", "frame", "dataset", "format", "columns")

#: Values of the options a command line leaves out (before the command's own, below).
DEFAULTS = {
    "size": (1024, 1024), "samples": 1000, "camera": "outside", "azimuth": 0.0, "elevation": 0.0, "zoom": 1.0,
    "small_elements": "drop", "large_element_samples": 100, "background": (0.0, 0.0, 0.0), "transparent": False,
    "no_clobber": False, "force": False, "stats": False, "sampler": "auto", "kernel": "paper", "legend": False, "scale": "linear",
}
COMMAND_DEFAULTS = {
    "demo": {"kind": "tets", "background": (0.05, 0.05, 0.08), "output": "demo.png"},
    "render": {"output": "render.png"},
    "simulate": {"ranks": 16, "output": "simulate.png"},
    "info": {},
    "movie": {"output_dir": "frames", "fps": 24.0, "no_resume": False, "axis": "view_up"},
}


# --------------------------------------------------------------------------------------------
# Option values: each parser takes the command line's text or a scene file's TOML value.

class _Bad(Exception):
    """An option value that does not parse; the text says what was expected."""


def _real(value):
    """A finite float from a number or numeric text, else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            return None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _integer(value):
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            return None
    return None


def _items(value):
    """The items of "a,b,c" or of a TOML array."""
    if isinstance(value, str):
        return [v.strip() for v in value.split(",")]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def _numbers(count, what, kind=float):
    convert = _real if kind is float else _integer

    def parse(value):
        items = _items(value)
        numbers = [convert(v) for v in items]
        if len(items) not in ((count,) if isinstance(count, int) else count) or any(v is None for v in numbers):
            raise _Bad(f"expected {what}")
        return tuple(numbers)
    return parse


def _number(kind, rule=None, ok=lambda v: True):
    convert = _real if kind is float else _integer

    def parse(value):
        number = convert(value)
        if number is None or not ok(number):
            raise _Bad(f"expected {rule or ('an integer' if kind is int else 'a number')}")
        return number
    return parse


def _string(value):
    if not isinstance(value, str) or not value:
        raise _Bad("expected a non-empty string")
    return value


def _boolean(value):
    if not isinstance(value, bool):
        raise _Bad("expected true or false")
    return value


def _choice(*choices):
    def parse(value):
        if value not in choices:
            raise _Bad(f"expected one of {', '.join(choices)}")
        return value
    return parse


def _size(value):
    if isinstance(value, str):
        parts = value.lower().split("x")
    elif isinstance(value, (list, tuple)):
        parts = list(value)
    else:
        parts = []
    numbers = [_integer(v) for v in parts]
    if len(numbers) != 2 or None in numbers:
        raise _Bad("expected WIDTHxHEIGHT, e.g. 1024x768")
    return tuple(numbers)


def _range(value):
    lo, hi = _numbers(2, "LO,HI: two finite numbers, e.g. 0,1.5")(value)
    if not lo < hi:
        raise _Bad("expected LO < HI")
    return lo, hi


def _crop(value):
    box = _numbers(6, "xmin,xmax,ymin,ymax,zmin,zmax: six finite numbers")(value)
    for axis, lo, hi in zip("xyz", box[0::2], box[1::2]):
        if lo > hi:
            raise _Bad(f"expected {axis}min <= {axis}max, got {lo:g} > {hi:g}")
    return box


def _background(value):
    rgb = _numbers(3, "R,G,B: three numbers in [0, 1], e.g. 0.1,0.1,0.2")(value)
    if any(not 0 <= c <= 1 for c in rgb):
        raise _Bad("expected R,G,B components in [0, 1]")
    return rgb


def _opacity(value):
    """[(kind, x, alpha)] with kind '%' (a percentage of the range) or '=' (a data value)."""
    expected = 'expected "value:alpha,..." with values in data units or percentages, e.g. "10%:0,90%:0.8"'
    if isinstance(value, str):
        pairs = [item.split(":") for item in value.split(",")]
    elif isinstance(value, (list, tuple)):
        pairs = [list(item) if isinstance(item, (list, tuple)) else [item] for item in value]
    else:
        pairs = []
    if not pairs:
        raise _Bad(expected)
    points = []
    for pair in pairs:
        if len(pair) != 2:
            raise _Bad(expected)
        x, alpha = pair
        percent = isinstance(x, str) and x.strip().endswith("%")
        x = _real(x.strip()[:-1] if percent else x)
        alpha = _real(alpha)
        if x is None or alpha is None:
            raise _Bad(expected)
        if not 0 <= alpha <= 1:
            raise _Bad(f"expected opacities in [0, 1], got {alpha:g}")
        if percent and not 0 <= x <= 100:
            raise _Bad(f"expected percentages in [0, 100], got {x:g}%")
        points.append(("%" if percent else "=", x, alpha))
    return points


def _camera_value(value):
    if isinstance(value, dict):
        return value
    return _string(value)


def _format(value):
    from .io import FORMATS

    if value not in FORMATS:
        raise _Bad(f"unknown format; expected one of {', '.join(FORMATS)}")
    return value


def _columns(value):
    items = _items(value)
    if len(items) != 3 or not all(isinstance(v, str) and v for v in items):
        raise _Bad("expected the three position columns X,Y,Z, e.g. x_m,y_m,z_m")
    return tuple(items)


def _max_memory(value):
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise _Bad("expected a number of bytes such as 4GB or 512MB")
    return value


PARSERS = {
    "file": _string, "field": _string, "opacity_field": _string, "output": _string, "save_camera": _string,
    "size": _size, "samples": _number(int), "camera": _camera_value,
    "azimuth": _number(float), "elevation": _number(float), "zoom": _number(float),
    "colormap": _string, "opacity": _opacity, "range": _range, "scale": _choice(*SCALES),
    "unit_distance": _number(float, "a finite number > 0", lambda v: v > 0),
    "background": _background, "crop": _crop, "legend": _boolean, "transparent": _boolean,
    "no_clobber": _boolean, "force": _boolean, "stats": _boolean, "max_memory": _max_memory,
    "sampler": _choice(*SAMPLER_CHOICES), "kernel": _choice(*KERNEL_CHOICES),
    "small_elements": _choice("nearest", "drop"), "large_element_samples": _number(int),
    "threads": _number(int), "ranks": _number(int), "tets": _number(int), "kind": _choice(*DEMO_KINDS),
    "dims": _numbers((3, 4), "NX,NY,NZ (or NX,NY,NZ,K for K components): integers", int),
    "dtype": _string, "order": _choice("xyz", "zyx"), "spacing": _numbers(3, "SX,SY,SZ: three numbers"),
    "origin": _numbers(3, "OX,OY,OZ: three numbers"), "frame": _number(int), "dataset": _string,
    "format": _format, "columns": _columns,
    # hybridvr movie
    "demo": _choice(*DEMO_KINDS), "orbit": _number(float), "axis": _choice("view_up", "x", "y", "z"),
    "frames": _number(int, "an integer >= 1", lambda v: v >= 1), "path": _string,
    "interpolation": _choice("linear", "catmull-rom"), "output_dir": _string, "mp4": _string,
    "fps": _number(float, "a finite number > 0", lambda v: v > 0), "no_resume": _boolean,
}
#: Scene-file keys whose relative paths are relative to the scene file's folder.
PATH_KEYS = ("file", "camera", "colormap", "output", "save_camera")


def _show(value):
    return repr(value) if isinstance(value, str) else json.dumps(value) if isinstance(value, (list, dict)) \
        else str(value)


def _parse(key, value, where):
    try:
        return PARSERS.get(key, lambda v: v)(value)
    except _Bad as bad:
        raise errors.InvalidParameterError(f"{where(key)} {_show(value)}: {bad}") from None


def _option(key):
    return "--" + key.replace("_", "-")


def _read_scene(path, keys):
    """The scene file's settings (keys as option dests; relative paths made relative to its folder)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise errors.MissingDependencyError(
                f"--scene {path}: reading TOML scene files on Python < 3.11 needs the tomli package, "
                "which is not installed; install it with: pip install tomli") from None
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise errors.ReadError(f"{path}: no such file (--scene)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise errors.ReadError(f"{path}: cannot read the scene file ({exc})") from None
    try:
        scene = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise errors.ReadError(f"{path}: not a valid TOML scene file ({exc})") from None
    settings = {}
    for key, value in scene.items():
        name = key.replace("-", "_")
        if name not in keys:
            close = difflib.get_close_matches(name, keys, n=1)
            hint = f" (did you mean {close[0].replace('_', '-')!r}?)" if close else ""
            raise errors.InvalidParameterError(
                f"{path}: unknown key {key!r}{hint}; the keys are the long options of hybridvr render: "
                f"{', '.join(k.replace('_', '-') for k in sorted(keys))}")
        if name in PATH_KEYS and isinstance(value, str) and value not in ("outside", "inside"):
            if name != "colormap" or _preset_source(value) is not None:
                value = _relative_to(path.parent, value, name)
        settings[name] = _parse(name, value, lambda k: f"{path}: {k.replace('_', '-')} =")
    return settings


def _relative_to(folder, value, name):
    if name == "colormap":
        file, preset = _preset_source(value)
        joined = str(folder / file) if not Path(file).is_absolute() else file
        return joined if preset is None else f"{joined}:{preset}"
    return value if Path(value).is_absolute() else str(folder / value)


def _settings(args, parser):
    """The command's settings: built-in defaults < the --scene file < the command line."""
    command = args.command
    given = {k: v for k, v in vars(args).items() if v is not None and k not in ("command", "scene")}
    settings = {**DEFAULTS, **COMMAND_DEFAULTS[command]}
    scene = getattr(args, "scene", None)
    if scene is not None:
        keys = [a.dest for a in parser.subparser_actions["render"] if a.dest not in ("help", "scene")]
        settings.update(_read_scene(scene, keys))
    for key, value in given.items():
        settings[key] = _parse(key, value, _option)
    names = {a.dest for a in parser.subparser_actions[command]} - {"help"}
    return argparse.Namespace(command=command, **{k: settings.get(k) for k in names})


# --------------------------------------------------------------------------------------------
# The parser.

def _flag(p, name, help):
    p.add_argument(name, action=argparse.BooleanOptionalAction, default=None, help=help)


def _add_reader_options(p):
    g = p.add_argument_group("reader options (passed to hybridvr.load only when given)")
    from .io import FORMATS

    g.add_argument("--format", default=None, metavar="NAME",
                   help=f"read as this format instead of the one the extension says ({', '.join(FORMATS)})")
    g.add_argument("--dims", default=None, metavar="NX,NY,NZ", help=".raw: nodes per axis (checked for .npy)")
    g.add_argument("--dtype", default=None, help=".raw: value type, e.g. <f4 (checked for .npy)")
    g.add_argument("--order", default=None, metavar="xyz|zyx", help="array axis order of .npy/.raw/HDF5 volumes")
    g.add_argument("--spacing", default=None, metavar="SX,SY,SZ", help="grid spacing of array volumes")
    g.add_argument("--origin", default=None, metavar="OX,OY,OZ", help="first node of array volumes")
    g.add_argument("--frame", default=None, metavar="N", help="frame of a LAMMPS dump, XYZ or XDMF series "
                                                              "(negative: from the end)")
    g.add_argument("--dataset", default=None, metavar="PATH", help="HDF5 dataset or group, e.g. /fluid/rho")
    g.add_argument("--columns", default=None, metavar="X,Y,Z", help="CSV position columns")


def _add_view_options(p):
    p.add_argument("-o", "--output", default=None,
                   help="output PNG (RGB, or RGBA with --transparent) or .npy for the float RGBA array")
    p.add_argument("--size", default=None, metavar="WxH", help="image size (default 1024x1024)")
    p.add_argument("--samples", default=None, help="samples per ray (default 1000)")
    p.add_argument("--camera", default=None, metavar="outside|inside|FILE.json",
                   help="outside (fit the data, the default), inside (at the centre looking along +x), "
                        "or a camera .json file (as --save-camera writes)")
    p.add_argument("--save-camera", default=None, metavar="FILE.json",
                   help="write the camera used (after --azimuth/--elevation/--zoom) as JSON")
    p.add_argument("--azimuth", default=None, help="rotate the camera about view up (degrees)")
    p.add_argument("--elevation", default=None, help="rotate the camera up (degrees)")
    p.add_argument("--zoom", default=None, help="zoom factor (> 1 magnifies)")
    p.add_argument("--colormap", default=None, metavar="NAME|PRESET.json[:NAME]",
                   help="colormap name known to cmap (viridis, inferno, coolwarm, ...) or a ParaView preset "
                        "JSON file with RGBPoints (':NAME' picks one preset of several)")
    p.add_argument("--opacity", default=None, metavar="V:A,V:A,...",
                   help="opacity control points: data values or percentages of the opacity field's range, "
                        "e.g. '10%%:0,90%%:0.8' (default: a ramp from 0 to 1 over the range)")
    p.add_argument("--range", default=None, metavar="LO,HI",
                   help="where the colours lie (default: the colour field's range)")
    p.add_argument("--scale", default=None, metavar="linear|log",
                   help="log: map colour and opacity on log10 of the field (values must be > 0; NaN stay "
                        "transparent); --range and --opacity values stay in data units")
    p.add_argument("--unit-distance", default=None, metavar="D",
                   help="opacity unit distance in world units (default: 1/100 of the data's diagonal)")
    p.add_argument("--crop", default=None, metavar="XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX",
                   help="render only the data inside this box: cells whose centre is inside, points inside")
    _flag(p, "--legend", "draw a colour bar with the field's name and range at the right edge of the PNG")
    p.add_argument("--small-elements", choices=("nearest", "drop"), default=None,
                   help="sub-sample elements: write their nearest sample, or drop them (default)")
    p.add_argument("--large-element-samples", default=None,
                   help="screen-box samples above which an element is deferred to stage 3 (default 100)")
    p.add_argument("--threads", default=None, help="OpenMP threads (default: all cores)")
    p.add_argument("--background", default=None, metavar="R,G,B",
                   help="background colour, components in [0, 1] (default 0,0,0)")
    _flag(p, "--transparent", "write an RGBA PNG without background")
    p.add_argument("--no-clobber", action="store_const", const=True, default=None,
                   help="refuse to overwrite an existing output file")
    _flag(p, "--force", "allow more than 100000 samples per ray")
    p.add_argument("--max-memory", default=None, metavar="BYTES",
                   help="memory budget per rank, e.g. 4GB (default: 80%% of the available memory / ranks per node)")
    _flag(p, "--stats", "print the work counters as JSON")


def _add_sampler_options(p):
    p.add_argument("--sampler", choices=SAMPLER_CHOICES, default=None,
                   help="auto (the default: the data kind's own, i.e. raster for meshes and curvilinear grids, "
                        "direct for rectilinear grids, kernel for point clouds), raster (3D rasterization; "
                        "not for point clouds), direct (rectilinear grids only) or kernel (each point or element "
                        "spread over its radius)")
    p.add_argument("--kernel", choices=KERNEL_CHOICES, default=None,
                   help="weight function of the kernel sampler (default paper)")


def _add_field_options(p):
    p.add_argument("--field", default=None, help="colour field (name, name:magnitude, name:x; default: the first)")
    p.add_argument("--opacity-field", default=None, help="field that drives opacity (default: --field)")


class _Parser(argparse.ArgumentParser):
    subparser_actions: dict


def build_parser():
    parser = _Parser(prog="hybridvr", description="Hybrid sample-based volume renderer.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="render a built-in synthetic data set",
        description="Render a built-in deterministic data set (hybridvr.demo): a perturbed tet mesh of about "
                    "200 K tets (tets, the default), a perturbed hex mesh of 59 K hexes (hexes), a 64^3 uniform "
                    "grid (grid), all three of the same density field; a twisted curvilinear bulb (curvilinear); "
                    "or 100 K particles in four clusters (points).")
    demo.add_argument("--kind", choices=DEMO_KINDS, default=None, help="which data set (default tets; see above)")
    demo.add_argument("--tets", default=None, help="approximate number of tets, with --kind tets (default 200000)")
    _add_sampler_options(demo)
    _add_view_options(demo)
    render = sub.add_parser(
        "render", help="render a data file",
        description="Render a data file of any format hybridvr.load reads (VTK .vtu/.vtk, Gmsh, XDMF, Exodus, "
                    ".npy, .raw, hybridvr's .npz, HDF5, LAMMPS dumps, XYZ, CSV), or the scene a --scene TOML "
                    "file describes (its keys are these long options; the command line overrides them).")
    render.add_argument("file", nargs="?", default=None, help="input file (or file = ... in the --scene file)")
    render.add_argument("--scene", default=None, metavar="SCENE.toml",
                        help="read every option from this TOML file (keys as the long options, e.g. "
                             "size = \"800x600\"); options given here override it")
    _add_field_options(render)
    _add_sampler_options(render)
    _add_view_options(render)
    _add_reader_options(render)
    info = sub.add_parser(
        "info", help="describe a data file",
        description="Print a data file's kind, counts (points, cells per cell type, grid dims), bounds, fields "
                    "(centering, components, finite ranges), the reader's notes, and an upper bound of the "
                    "memory a render at --size/--samples needs.")
    info.add_argument("file", help="input file")
    info.add_argument("--field", default=None, help="the field name of a .npy/.raw volume (default: the file's stem)")
    info.add_argument("--size", default=None, metavar="WxH", help="image size of the estimate (default 1024x1024)")
    info.add_argument("--samples", default=None, help="samples per ray of the estimate (default 1000)")
    info.add_argument("--sampler", choices=SAMPLER_CHOICES, default=None, help="sampler of the estimate (default auto)")
    _add_reader_options(info)
    simulate = sub.add_parser(
        "simulate", help="render on P virtual ranks and print the per-rank work",
        description="Run the hybrid scheme on P simulated ranks in this process (SimulatedComm): print each "
                    "rank's work and traffic and the imbalance, and write the image (identical to a serial render).")
    simulate.add_argument("file", nargs="?", default=None, help="input file (default: the demo data set)")
    simulate.add_argument("--ranks", default=None, help="number of simulated ranks (default 16)")
    simulate.add_argument("--tets", default=None, help="demo data size when no file is given (default 200000)")
    _add_field_options(simulate)
    _add_sampler_options(simulate)
    _add_view_options(simulate)
    _add_reader_options(simulate)
    _add_movie_parser(sub)
    parser.subparser_actions = {name: p._actions for name, p in sub.choices.items()}
    return parser


# --------------------------------------------------------------------------------------------
# Data: reading, cropping, log scale.

def _launcher_comm():
    """MPIComm when started by mpiexec with more than one rank (else None)."""
    import os

    for variable in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE"):
        if int(os.environ.get(variable, "1") or 1) > 1:
            from .parallel import MPIComm

            return MPIComm()
    return None


def load_file(settings, comm=None):
    """The data set of ``settings.file`` through :func:`hybridvr.load`, with the reader options given
    (with `comm`, this rank's piece: ``load(..., comm=comm)``).

    ``--field`` names a .npy/.raw volume's field; for the other formats ``--field`` (and
    ``--opacity-field``) are the only fields read.
    """
    from .io import FORMATS, format_of, load

    if settings.file is None:
        raise errors.InvalidParameterError(f"{settings.command}: no input file; give FILE (or file = ... in the "
                                           "--scene file)")
    fmt = FORMATS[settings.format] if settings.format else format_of(settings.file)
    reader = {k: getattr(settings, k) for k in READER_OPTIONS if getattr(settings, k, None) is not None}
    field, opacity_field = settings.field, getattr(settings, "opacity_field", None)
    if fmt.name in ("npy", "raw"):
        field = None if field is None else field.partition(":")[0]
    elif field is not None:
        field = list(dict.fromkeys(f for f in (field, opacity_field) if f is not None))
    return load(settings.file, field=field, comm=comm, **reader)


def crop(data, box):
    """The part of `data` inside ``box = (xmin, xmax, ymin, ymax, zmin, zmax)`` (inclusive).

    An UnstructuredMesh keeps the cells whose centroid (the mean of their nodes) is
    inside, with the nodes they use; a CurvilinearGrid does the same and becomes an
    UnstructuredMesh of hexahedra (how it is rendered anyway); a RectilinearGrid keeps the
    block of cells whose centres are inside (a view, no copy); a PointCloud keeps the
    points inside (and their radii).

    Raises
    ------
    InvalidParameterError
        When nothing of the data is inside the box.

    Examples
    --------
    >>> import hybridvr
    >>> grid = hybridvr.RectilinearGrid.uniform((5, 5, 5))
    >>> crop(grid, (0, 2, 0, 4, 0, 4)).dims
    (3, 5, 5)
    """
    import numpy as np

    from .curvilinear import CurvilinearGrid
    from .io import _common
    from .mesh import UnstructuredMesh
    from .points import PointCloud
    from .rectilinear import RectilinearGrid

    lo, hi = np.asarray(box[0::2], dtype=np.float64), np.asarray(box[1::2], dtype=np.float64)
    notes = list(getattr(data, "read_notes", []))
    shown = ",".join(f"{v:g}" for v in box)

    def nothing(what):
        bounds = ", ".join(f"{a} {data.bounds[2 * i]:g}..{data.bounds[2 * i + 1]:g}" for i, a in enumerate("xyz"))
        return errors.InvalidParameterError(f"--crop {shown}: no {what} of the data lies inside (the data's bounds "
                                            f"are {bounds})")

    def inside(p):
        return np.all((p >= lo) & (p <= hi), axis=-1)

    if isinstance(data, RectilinearGrid):
        first, stop = [], []
        for a, axis in enumerate(data.axes):
            centre = 0.5 * (axis[:-1] + axis[1:])
            centres = np.flatnonzero((centre >= lo[a]) & (centre <= hi[a]))
            if centres.size == 0:
                raise nothing("cell centre")
            first.append(int(centres[0]))
            stop.append(int(centres[-1]) + 1)
        piece = data.block(first, stop)
        note = f"cropped to {shown}: cells {first} to {stop} (exclusive) of the grid's {data.num_cells}"
    elif isinstance(data, PointCloud):
        keep = inside(data.positions)
        if not keep.any():
            raise nothing("point")
        radius = data.radius[keep] if isinstance(data.radius, np.ndarray) else data.radius
        piece = PointCloud(data.positions[keep], {k: v[keep] for k, v in data.point_data.items()}, radius=radius,
                           radius_factor=data.radius_factor)
        note = f"cropped to {shown}: {int(keep.sum())} of {data.num_points} points"
    else:
        mesh = data.to_unstructured() if isinstance(data, CurvilinearGrid) else data
        sizes = np.diff(mesh.offsets)
        sums = np.add.reduceat(mesh.points[mesh.connectivity], mesh.offsets[:-1], axis=0)
        cells = np.flatnonzero(inside(sums / sizes[:, None]))
        if cells.size == 0:
            raise nothing("cell centroid")
        counts = sizes[cells]
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        index = np.repeat(mesh.offsets[cells] - offsets[:-1], counts) + np.arange(offsets[-1])
        nodes, connectivity = np.unique(mesh.connectivity[index], return_inverse=True)
        piece = UnstructuredMesh.from_vtk(mesh.points[nodes], connectivity.ravel(), offsets, mesh.cell_types[cells],
                                          point_data={k: v[nodes] for k, v in mesh.point_data.items()},
                                          cell_data={k: v[cells] for k, v in mesh.cell_data.items()})
        note = f"cropped to {shown}: {cells.size} of {mesh.num_cells} cells (those whose centroid is inside)"
    return _common.attach(piece, notes + [note])


def _log_fields(data, color_spec, opacity_spec):
    """Add log10 of the colour (and opacity) field to the data; the specs of the new fields."""
    import numpy as np

    specs = [color_spec] if opacity_spec in (None, color_spec) else [color_spec, opacity_spec]
    names = []
    for spec in specs:
        selected = data.field(spec)
        values = selected.values
        bad = values <= 0
        if bad.any():
            raise errors.FieldError(
                f"--scale log: field {spec!r} has {int(bad.sum())} value(s) <= 0 (the smallest is "
                f"{float(values[bad].min()):g}); log10 needs positive values (NaN is fine: it stays transparent)")
        name = f"log10({spec})"
        (data.point_data if selected.per_node else data.cell_data)[name] = np.log10(values)
        names.append(name)
    return names[0], None if opacity_spec is None else names[-1]


def _default_field(data, field):
    """`field`, or the name render() would pick (the first point field, else the first cell
    field; None when there is none, which render() reports), without computing values."""
    if field is not None:
        return field
    return next(iter(data.point_data), None) or next(iter(getattr(data, "cell_data", {})), None)


# --------------------------------------------------------------------------------------------
# Transfer function and camera.

def _preset_source(colormap):
    """(file, preset name or None) when `colormap` names a ParaView preset file, else None."""
    if not colormap:
        return None
    if Path(colormap).is_file() or colormap.lower().endswith(".json"):
        return colormap, None
    head, sep, name = colormap.rpartition(":")
    if sep and head.lower().endswith(".json") and name:
        return head, name
    return None


def _demo_transfer_function(kind, colormap, unit_distance=None):
    """Each demo's look: the bands of DEMO_OPACITY on the demo density (all kinds but points),
    or, for the points, DEMO_POINTS_OPACITY with the colormap spread over log10(density)."""
    import numpy as np

    from .transfer import TransferFunction

    if kind != "points":
        return TransferFunction(colormap=colormap or "turbo", range=(0.0, 0.8), opacity=DEMO_OPACITY,
                                unit_distance=unit_distance)
    exponents = np.linspace(*DEMO_POINTS_LOG_RANGE, 16)
    rgb = TransferFunction(colormap=colormap or "inferno", range=DEMO_POINTS_LOG_RANGE).color(exponents)
    colors = [(float(10.0**e), tuple(float(c) for c in row)) for e, row in zip(exponents, rgb)]
    return TransferFunction(colors=[(0.0, colors[0][1])] + colors, opacity=DEMO_POINTS_OPACITY,
                            unit_distance=unit_distance)


class _Ranges:
    """Finite (min, max) of the data's fields, computed once each when needed; with
    `comm`, `data` is this rank's piece and the ranges are reduced over all ranks (every
    rank asks for the same fields in the same order: the settings are the same)."""

    def __init__(self, data, comm=None):
        self.data, self.comm, self.cache = data, comm, {}

    def __call__(self, spec):
        if spec not in self.cache:
            field = self.data.field(spec)
            if self.comm is None:
                self.cache[spec] = field.finite_range()
            else:
                from .render import _finite_range_of

                lo, hi = _finite_range_of(field.values)
                lo, hi = self.comm.allreduce([lo], "min"), self.comm.allreduce([hi], "max")
                if lo > hi:
                    raise errors.FieldError(f"field {spec!r}: no finite value on any rank")
                self.cache[spec] = (lo, hi)
        return self.cache[spec]


def _global_bounds(piece, comm):
    """The bounds of the whole data set from every rank's piece."""
    import numpy as np

    lows = comm.allreduce([np.array(piece.bounds[0::2], dtype=np.float64)], "min")
    highs = comm.allreduce([np.array(piece.bounds[1::2], dtype=np.float64)], "max")
    return tuple(float(v) for pair in zip(lows, highs) for v in pair)


def _in_render_units(value, log, what):
    if not log:
        return value
    if value <= 0:
        raise errors.InvalidParameterError(f"{what}: {value:g} is not > 0; with --scale log values are data "
                                           "values placed at their log10")
    return math.log10(value)


def _transfer_function(s, ranges, color_spec, opacity_spec, demo_kind):
    from .transfer import TransferFunction

    log = s.scale == "log"
    preset = _preset_source(s.colormap)
    if demo_kind is not None and s.opacity is None and s.range is None and not log and preset is None:
        return _demo_transfer_function(demo_kind, s.colormap, unit_distance=s.unit_distance)
    color_range = None
    if s.range is not None:
        shown = ",".join(f"{v:g}" for v in s.range)
        color_range = tuple(_in_render_units(v, log, f"--range {shown}") for v in s.range)
    opacity = None
    if s.opacity is not None:
        opacity = []
        for kind, x, alpha in s.opacity:
            if kind == "%":
                lo, hi = ranges(opacity_spec or color_spec)
                x = lo + x / 100.0 * (hi - lo)
            else:
                x = _in_render_units(x, log, f"--opacity value {x:g}")
            if opacity and x < opacity[-1][0]:
                raise errors.InvalidParameterError(
                    f"--opacity: control points must be sorted by value; {x:g} comes after {opacity[-1][0]:g}"
                    + (" (in log10 units)" if log else ""))
            opacity.append((x, alpha))
    if preset is not None:
        path, name = preset
        if color_range is not None:  # --range: the preset's span goes there, whatever its units
            return TransferFunction.from_paraview(path, name, range=color_range, rescale=True, opacity=opacity,
                                                  unit_distance=s.unit_distance)
        return TransferFunction.from_paraview(path, name, range=ranges(color_spec), log=log, opacity=opacity,
                                              unit_distance=s.unit_distance)
    default = ("inferno" if demo_kind == "points" else "turbo") if demo_kind is not None else "viridis"
    return TransferFunction(colormap=s.colormap or default, range=color_range, opacity=opacity,
                            unit_distance=s.unit_distance)


def _camera(s, bounds):
    from .camera import Camera

    spec = s.camera
    if isinstance(spec, dict):
        try:
            camera = Camera.from_dict(spec)
        except errors.HybridVRError as exc:
            raise type(exc)(f"camera table of the scene file: {exc}") from None
    elif spec == "outside":
        camera = Camera.fit(bounds)
    elif spec == "inside":
        camera = Camera.inside(bounds)
    else:
        try:
            with open(spec) as f:
                data = json.load(f)
        except (OSError, json.JSONDecodeError) as exc:
            raise errors.ReadError(f"--camera {spec}: not 'outside', 'inside' or a readable camera JSON ({exc})") \
                from None
        try:
            camera = Camera.from_dict(data)
        except errors.HybridVRError as exc:
            raise type(exc)(f"--camera {spec}: {exc}") from None
    if s.azimuth:
        camera.azimuth(s.azimuth)
    if s.elevation:
        camera.elevation(s.elevation)
    if s.zoom != 1.0:
        camera.zoom(s.zoom)
    return camera


# --------------------------------------------------------------------------------------------
# Legend.

def _font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def draw_legend(image, colors, low, high, title):
    """Draw a colour bar into a copy of `image` ((H, W, 3) or (H, W, 4) uint8) at its right edge.

    The bar is about 4% of the width, `colors` ((n, 3) floats in [0, 1], low to high)
    running from the bottom to the top, the labels `low` and `high` at its ends on its
    left and `title` above it, in white with a black outline.

    Returns
    -------
    (image, x0)
        The new image, and the first column of the band drawn in (nothing left of it changed).

    Examples
    --------
    >>> import numpy as np
    >>> out, x0 = draw_legend(np.zeros((200, 300, 3), np.uint8), np.eye(3), "0", "1", "f")
    >>> bool(out[:, :x0].any()), bool(out[:, x0:].any()), x0 > 200
    (False, True, True)
    """
    import numpy as np
    from PIL import Image, ImageDraw

    height, width = image.shape[:2]
    channels = image.shape[2]
    margin = max(2, round(0.02 * width))
    bar = max(3, round(0.04 * width))
    font = _font(max(8, round(0.03 * height)))
    measure = ImageDraw.Draw(Image.new("L", (1, 1)))

    def box(text):
        return measure.textbbox((0, 0), text, font=font, stroke_width=1)

    x1 = width - margin
    x0 = max(0, x1 - bar)
    t = box(title)
    lo_box, hi_box = box(low), box(high)
    gap = max(2, margin // 2)
    y0 = margin + (t[3] - t[1]) + gap + (hi_box[3] - hi_box[1]) // 2 + 1
    y1 = height - margin - (lo_box[3] - lo_box[1]) // 2 - 1
    if y1 - y0 < 4:  # too small an image for a title: the bar alone
        y0, y1, title = margin, height - margin, ""
    out = np.array(image, copy=True)
    ramp = np.asarray(colors, dtype=np.float64)
    rows = ramp[np.round(np.linspace(len(ramp) - 1, 0, max(y1 - y0, 1))).astype(int)]
    out[y0:y1, x0:x1, :3] = np.round(np.clip(rows, 0, 1) * 255).astype(np.uint8)[:, None, :]
    if channels == 4:
        out[y0:y1, x0:x1, 3] = 255
    pil = Image.fromarray(out)
    draw = ImageDraw.Draw(pil)
    white, black = ((255, 255, 255, 255), (0, 0, 0, 255)) if channels == 4 else ((255, 255, 255), (0, 0, 0))
    left = max(0, x0 - 1)
    draw.rectangle([left, max(0, y0 - 1), min(width - 1, x1), min(height - 1, y1)], outline=(128,) * channels)
    texts = [(high, hi_box, x0 - gap, y0), (low, lo_box, x0 - gap, y1)]
    for text, (l, tt, r, b), right, centre in texts:
        x, y = right - r, centre - (tt + b) // 2
        draw.text((x, y), text, font=font, fill=white, stroke_width=1, stroke_fill=black)
        left = min(left, x + l)
    if title:
        x, y = x1 - t[2], margin - t[1]
        draw.text((x, y), title, font=font, fill=white, stroke_width=1, stroke_fill=black)
        left = min(left, x + t[0])
    return np.asarray(pil), max(0, int(left))


def _legend_label(value, log):
    return f"{10.0 ** value:.3g}" if log else f"{value:.4g}"


# --------------------------------------------------------------------------------------------
# Commands.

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


def _data(s):
    """(data, demo kind or None) of the command."""
    if s.command == "demo" or (s.command == "simulate" and s.file is None):
        kind = s.kind if s.command == "demo" else "tets"
        tets = s.tets if s.command == "demo" or s.tets is not None else 200_000
        return _demo_data(kind, tets), kind
    return load_file(s), None


def _run(s):
    import numpy as np

    from .parallel import SimulatedComm
    from .render import render
    from .result import check_output_path, write_atomically

    if s.command == "info":
        return _info(s)
    if s.command == "movie":
        return _movie(s)
    # Under mpiexec each rank reads only its piece of the file (hybridvr.load(comm=)),
    # except with --crop, which needs the whole data set on every rank.
    comm = None if s.command == "simulate" else _launcher_comm()
    per_rank = comm is not None and s.command == "render" and s.crop is None
    data, demo_kind = (load_file(s, comm), None) if per_rank else _data(s)
    if s.crop is not None:
        data = crop(data, s.crop)
    field = getattr(s, "field", None) or ("density" if demo_kind is not None else None)
    color_spec = title = _default_field(data, field)
    opacity_spec = getattr(s, "opacity_field", None)
    log = s.scale == "log"
    if log:
        color_spec, opacity_spec = _log_fields(data, color_spec, opacity_spec)
    ranges = _Ranges(data, comm if per_rank else None)
    tf = _transfer_function(s, ranges, color_spec, opacity_spec, demo_kind)
    camera = _camera(s, _global_bounds(data, comm) if per_rank else data.bounds)
    if demo_kind is not None and s.camera == "outside" and s.zoom == 1.0:
        camera.zoom(DEMO_ZOOM[demo_kind])  # the demo's features fill the frame better
    if s.command == "simulate":
        comm = SimulatedComm(s.ranks) if s.ranks >= 1 else None
        if comm is None:
            raise errors.InvalidParameterError(f"--ranks {s.ranks}: expected at least 1")
        # The pieces themselves for a curvilinear grid: with more ranks than cell layers its
        # split() gives UnstructuredMesh pieces, which render() takes as a list of that kind.
        from .curvilinear import CurvilinearGrid

        pieces = data.split(s.ranks) if isinstance(data, CurvilinearGrid) and s.ranks > 1 else data
    else:
        pieces = data if per_rank or comm is None else data.split(comm.size)[comm.rank]
    is_root = comm is None or comm.is_root()
    output = s.output
    overwrite = not s.no_clobber
    check_output_path(output, overwrite=overwrite)
    if s.legend and Path(output).suffix.lower() == ".npy":
        raise errors.InvalidParameterError(f"--legend: {output} is .npy, the float RGBA of the volume; "
                                           "the legend is drawn into PNG images only")
    if s.save_camera is not None:
        check_output_path(s.save_camera, overwrite=overwrite)
    if s.legend:  # before rendering: a field without finite values fails here, fast
        color_range = ranges(color_spec)
        domain = tf.tables(color_range, ranges(opacity_spec or color_spec), size=2).color_domain
        colors = tf.color(np.linspace(*domain, 256), color_range)
    width, height = s.size
    with _progress(f"rendering {width}x{height}x{s.samples}" if is_root else None) as progress:
        result = render(pieces, color_spec, opacity_field=opacity_spec, camera=camera,
                        transfer_function=tf, width=width, height=height, samples=s.samples,
                        small_elements=s.small_elements, large_element_samples=s.large_element_samples,
                        sampler=s.sampler, kernel=s.kernel,
                        background=s.background, threads=s.threads, progress=progress, comm=comm,
                        max_memory=s.max_memory, force=s.force)
    if not is_root:
        return
    if s.legend:
        from PIL import Image
        import io

        image = result.rgba8() if s.transparent else result.image()
        title += " (log scale)" if log else ""
        image, _ = draw_legend(image, colors, _legend_label(domain[0], log), _legend_label(domain[1], log), title)
        buffer = io.BytesIO()
        Image.fromarray(image).save(buffer, format="PNG")
        write_atomically(output, buffer.getvalue(), overwrite=overwrite)
    else:
        result.save(output, transparent=s.transparent, overwrite=overwrite)
    if s.save_camera is not None:
        text = json.dumps(result.camera.to_dict(), indent=2) + "\n"
        write_atomically(s.save_camera, text.encode(), overwrite=overwrite)
    if s.command == "simulate" or (s.stats and len(result.stats["ranks"]) > 1):
        print_rank_table(result.stats)
    if s.stats:
        print(json.dumps(result.stats, indent=2))
    print(f"wrote {output} ({width}x{height}, {sum(result.stats['seconds'].values()):.2f} s)", file=sys.stderr)


# --------------------------------------------------------------------------------------------
# info

def _bytes(n):
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def _arrays(data):
    """The numpy arrays a data set holds (coordinates, topology, fields)."""
    import numpy as np

    from .curvilinear import CurvilinearGrid
    from .mesh import UnstructuredMesh
    from .points import PointCloud

    if isinstance(data, UnstructuredMesh):
        arrays = [data.points, data.connectivity, data.offsets, data.cell_types]
    elif isinstance(data, CurvilinearGrid):
        arrays = [data.points]
    elif isinstance(data, PointCloud):
        arrays = [data.positions] + ([data.radius] if isinstance(data.radius, np.ndarray) else [])
    else:
        arrays = list(data.axes)
    return arrays + list(data.point_data.values()) + list(getattr(data, "cell_data", {}).values())


def memory_estimate(data, width, height, samples, sampler="auto"):
    """An upper bound of the bytes a serial render of `data` needs, as a dict of parts.

    ``store``: the sample store of stage 1 if every brick of the frame is allocated
    (width x height x samples, each rounded up to the 16-sample bricks, x channels x 4
    bytes: one channel per field, plus the weight total for the kernel sampler);
    ``data``: the data set's arrays; ``copies``: what the renderer derives from them
    (the field's values as float64, and the hexahedra of a rasterized grid).
    """
    import numpy as np

    from .curvilinear import CurvilinearGrid
    from .rectilinear import RectilinearGrid
    from .render import AUTO_SAMPLER

    sampler = AUTO_SAMPLER[type(data)] if sampler == "auto" else sampler
    channels = 1 + (sampler == "kernel")

    def up(n):
        return -(-n // 16) * 16

    store = up(width) * up(height) * up(samples) * channels * 4
    data_bytes = sum(int(a.nbytes) for a in _arrays(data))
    hexahedra = isinstance(data, CurvilinearGrid) or (isinstance(data, RectilinearGrid) and sampler != "direct")
    values = data.num_cells if not data.point_data and getattr(data, "cell_data", None) else data.num_points
    copies = 8 * values
    if hexahedra:
        # as hexahedra: points, connectivity, offsets, types, and the fields flattened
        fields = sum(int(np.asarray(v).nbytes) for v in (*data.point_data.values(), *data.cell_data.values()))
        copies += data.num_points * 24 + data.num_cells * (8 * 8 + 8 + 1) + fields
    return {"sampler": sampler, "channels": channels, "store": store, "data": data_bytes, "copies": copies,
            "hexahedra": hexahedra, "total": store + data_bytes + copies}


def describe(data, width=1024, height=1024, samples=1000, sampler="auto"):
    """What ``hybridvr info`` prints, as a dict: kind, counts, bounds, fields, notes, memory."""
    import numpy as np

    from .curvilinear import CurvilinearGrid
    from .mesh import CELL_BLOCKS, UnstructuredMesh
    from .points import PointCloud
    from .rectilinear import RectilinearGrid

    rows = [("kind", type(data).__name__)]
    if isinstance(data, (RectilinearGrid, CurvilinearGrid)):
        rows.append(("dims", " x ".join(map(str, data.dims)) + " nodes"))
    rows.append(("points", f"{data.num_points:,}"))
    if isinstance(data, UnstructuredMesh):
        names = {code: name for name, (code, _) in CELL_BLOCKS.items()}
        codes, counts = np.unique(data.cell_types, return_counts=True)
        per_type = ", ".join(f"{names[int(c)]}: {int(n):,}" for c, n in zip(codes, counts))
        rows.append(("cells", f"{data.num_cells:,} ({per_type})"))
    elif not isinstance(data, PointCloud):
        rows.append(("cells", f"{data.num_cells:,} (hexahedra)"))
    if isinstance(data, RectilinearGrid):
        steps = [np.diff(a) for a in data.axes]
        uniform = all(np.allclose(s, s[0], rtol=1e-9, atol=0) for s in steps)
        rows.append(("spacing", ", ".join(f"{s[0]:g}" for s in steps) if uniform else "non-uniform (rectilinear)"))
    if isinstance(data, PointCloud):
        radius = data.radius
        rows.append(("radius", f"estimated when rendering ({data.radius_factor:g} x the mean nearest-neighbour "
                               "distance)" if radius is None else f"{radius:g}" if np.isscalar(radius)
                     else f"per point, {float(np.min(radius)):g} to {float(np.max(radius)):g}"))
    b = data.bounds
    rows.append(("bounds", ", ".join(f"{a} {b[2 * i]:g} .. {b[2 * i + 1]:g}" for i, a in enumerate("xyz"))))
    item_ndim = 3 if isinstance(data, RectilinearGrid) else 1
    fields = []
    for centering, store in (("point", data.point_data), ("cell", getattr(data, "cell_data", {}))):
        for name, values in store.items():
            array = np.asarray(values)
            components = 1 if array.ndim == item_ndim else int(array.shape[-1])
            scalar = data.field(name).values
            finite = scalar[np.isfinite(scalar)]
            fields.append({"name": name, "centering": centering, "components": components,
                           "dtype": str(array.dtype), "min": float(finite.min()) if finite.size else None,
                           "max": float(finite.max()) if finite.size else None,
                           "nonfinite": int(scalar.size - finite.size)})
    memory = memory_estimate(data, width, height, samples, sampler)
    return {"rows": rows, "fields": fields, "notes": list(getattr(data, "read_notes", [])), "memory": memory,
            "size": (width, height, samples)}


def _memory_lines(report):
    m, (w, h, s) = report["memory"], report["size"]
    return [
        f"sample store, all bricks: {w} x {h} x {s} x {m['channels']} "
        f"channel{'s' * (m['channels'] > 1)} x 4 B = {_bytes(m['store'])}",
        f"data arrays: {_bytes(m['data'])}",
        f"renderer's copies (float64 field values{'; the grid as hexahedra' if m['hexahedra'] else ''}): "
        f"{_bytes(m['copies'])}",
        f"total: {_bytes(m['total'])}, an upper bound (--max-memory defers work to stage 3 instead)",
    ]


def _field_cells(f):
    low = "-" if f["min"] is None else f"{f['min']:.6g}"
    high = "-" if f["max"] is None else f"{f['max']:.6g}"
    components = str(f["components"]) + (" |v|" if f["components"] > 1 else "")
    return [f["name"], f["centering"], components, f["dtype"], low, high, str(f["nonfinite"])]


#: Columns of the fields table: a vector's components read "3 |v|", its range is its magnitude's.
FIELD_COLUMNS = ("name", "centering", "components", "dtype", "min", "max", "non-finite")


def print_info(path, fmt, report, file=None, rich=None):
    """Print `report` (from :func:`describe`): rich tables on a terminal, plain text otherwise."""
    file = file or sys.stdout
    rich = file.isatty() if rich is None else rich
    m = report["memory"]
    title = (f"memory estimate at {report['size'][0]}x{report['size'][1]}x{report['size'][2]}, sampler "
             f"{m['sampler']} (stage 1's store if every 16 x 16 x 16 brick is written)")
    if rich:
        from rich.console import Console
        from rich.table import Table

        console = Console(file=file)
        summary = Table(title=f"{path} ({fmt})", show_header=False)
        summary.add_column(style="bold")
        summary.add_column()
        for key, value in report["rows"]:
            summary.add_row(key, value)
        console.print(summary)
        if report["fields"]:
            table = Table(title="fields", caption="ranges: finite values (of the magnitude, |v|, for vectors)")
            short = {"centering": "at", "components": "comp", "non-finite": "NaN/inf"}
            for column in FIELD_COLUMNS:
                table.add_column(short.get(column, column), no_wrap=True,
                                 justify="right" if column in ("min", "max", "non-finite") else "left")
            for f in report["fields"]:
                table.add_row(*_field_cells(f))
            console.print(table)
        else:
            console.print("fields: none")
        if report["notes"]:
            console.print("reader notes:")
            for note in report["notes"]:
                console.print(f"  - {note}", markup=False)
        console.print(title + ":")
        for line in _memory_lines(report):
            console.print(f"  {line}", markup=False)
        return
    width = max([7] + [len(k) for k, _ in report["rows"]])
    print(f"{'file':<{width}}  {path} ({fmt})", file=file)
    for key, value in report["rows"]:
        print(f"{key:<{width}}  {value}", file=file)
    if report["fields"]:
        cells = [list(FIELD_COLUMNS)] + [_field_cells(f) for f in report["fields"]]
        widths = [max(len(row[i]) for row in cells) for i in range(len(FIELD_COLUMNS))]
        print("fields:", file=file)
        for row in cells:
            print("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip(), file=file)
    else:
        print("fields: none", file=file)
    if report["notes"]:
        print("reader notes:", file=file)
        for note in report["notes"]:
            print(f"  - {note}", file=file)
    print(title + ":", file=file)
    for line in _memory_lines(report):
        print(f"  {line}", file=file)


def _info(s):
    from .io import format_of

    data = load_file(s)
    fmt = s.format or format_of(s.file).name
    width, height = s.size
    from . import _validate
    from .camera import MAX_IMAGE_SIZE, MAX_SAMPLES

    width = _validate.int_in_range(width, "width", 1, MAX_IMAGE_SIZE)
    height = _validate.int_in_range(height, "height", 1, MAX_IMAGE_SIZE)
    samples = _validate.int_in_range(s.samples, "samples", 1, MAX_SAMPLES)
    print_info(s.file, fmt, describe(data, width, height, samples, s.sampler))


# --------------------------------------------------------------------------------------------
# movie

#: The view options of ``render`` that ``movie`` leaves out: its frames go to --output-dir (and
#: --mp4), each frame's camera comes from --orbit or --path, and resuming replaces --no-clobber.
MOVIE_SKIPS = ("-o", "--output", "--save-camera", "--legend", "--no-clobber", "--stats")
#: Frames of a --path when neither --frames nor the path file's "frames" says.
PATH_FRAMES = 120
#: Degrees per frame of an --orbit without --frames.
ORBIT_DEGREES_PER_FRAME = 3.0
#: Path file keys (besides a bare list of key frames).
PATH_KEYS_JSON = ("keyframes", "frames", "interpolation")


class _Without:
    """A parser that ignores the arguments named in `skip` (to reuse render's option groups)."""

    def __init__(self, parser, skip):
        self.parser, self.skip = parser, skip

    def add_argument(self, *names, **options):
        if not any(name in self.skip for name in names):
            return self.parser.add_argument(*names, **options)
        return None


def _add_movie_parser(sub):
    movie = sub.add_parser(
        "movie", help="render an orbit or a camera path to numbered PNGs and an MP4",
        description="Render a data file (or the demo data) along an orbit (--orbit DEGREES) or a camera path "
                    "(--path PATH.json, key frames that may fly into the data) to numbered PNGs in --output-dir, "
                    "then join them into an MP4 with --mp4 (imageio and imageio-ffmpeg: pip install "
                    "\"hybridvr[movie]\"). Frames already in the folder are not rendered again (--no-resume: "
                    "all are). Every frame uses the same transfer function over the whole data's field ranges.")
    movie.add_argument("file", nargs="?", default=None,
                       help="input file (default: the demo data set, --demo KIND; tets without --demo)")
    movie.add_argument("--demo", default=None, metavar="KIND",
                       help=f"render the built-in data set KIND ({', '.join(DEMO_KINDS)}) instead of a file")
    movie.add_argument("--tets", default=None, help="demo tets when no file is given (default 200000)")
    g = movie.add_argument_group("camera motion (give --orbit or --path)")
    g.add_argument("--orbit", default=None, metavar="DEGREES",
                   help="turn the camera (--camera, after --azimuth/--elevation/--zoom) DEGREES about the focal "
                        "point: frame i at i * DEGREES / FRAMES (360: a loop)")
    g.add_argument("--axis", default=None, metavar="view_up|x|y|z",
                   help="the orbit's axis through the focal point (default view_up: VTK's azimuth)")
    g.add_argument("--path", default=None, metavar="PATH.json",
                   help="camera key frames: a JSON list of cameras (as --save-camera writes, each with an optional "
                        "time \"t\"), or {\"keyframes\": [...], \"frames\": N, \"interpolation\": ...}")
    g.add_argument("--interpolation", default=None, metavar="linear|catmull-rom",
                   help="--path: straight lines between key frames (default) or a Catmull-Rom spline through them")
    g.add_argument("--frames", default=None, metavar="N",
                   help=f"number of frames (default: --orbit one per {ORBIT_DEGREES_PER_FRAME:g} degrees; --path "
                        f"the file's \"frames\", else {PATH_FRAMES})")
    o = movie.add_argument_group("output")
    o.add_argument("--output-dir", default=None, metavar="DIR",
                   help="folder of the numbered PNGs frame_00000.png, ... (default frames; created if missing)")
    o.add_argument("--mp4", default=None, metavar="OUT.mp4", help="also join the frames into this H.264 MP4")
    o.add_argument("--fps", default=None, help="frames per second of the MP4 (default 24)")
    o.add_argument("--no-resume", action="store_const", const=True, default=None,
                   help="render every frame again, also those already in --output-dir")
    _add_field_options(movie)
    _add_sampler_options(movie)
    _add_view_options(_Without(movie, MOVIE_SKIPS))
    _add_reader_options(movie)
    return movie


def _several_ranks():
    """True when started by an MPI launcher with more than one rank."""
    import os

    return any(int(os.environ.get(v, "1") or 1) > 1
               for v in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE"))


def _read_path_file(path):
    """(key frames, frames or None, interpolation or None) of a --path JSON file."""
    where = f"--path {path}"
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise errors.ReadError(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise errors.ReadError(f"{where}: cannot read the path file ({exc})") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise errors.ReadError(f"{where}: not valid JSON ({exc})") from None
    if isinstance(document, list):
        return document, None, None
    if not isinstance(document, dict) or "keyframes" not in document:
        raise errors.InvalidParameterError(
            f"{where}: expected a JSON list of camera key frames, or an object with \"keyframes\" (and optionally "
            "\"frames\", \"interpolation\")")
    unknown = sorted(set(document) - set(PATH_KEYS_JSON))
    if unknown:
        raise errors.InvalidParameterError(f"{where}: unknown key {unknown[0]!r}; the keys are "
                                           f"{', '.join(PATH_KEYS_JSON)}")
    frames, interpolation = document.get("frames"), document.get("interpolation")
    shown = lambda key: f"{where}: \"{key}\" ="  # noqa: E731
    if frames is not None:
        frames = _parse("frames", frames, shown)
    if interpolation is not None:
        interpolation = _parse("interpolation", interpolation, shown)
    return document["keyframes"], frames, interpolation


def _movie_cameras(s, data, demo_kind):
    from . import movie

    if s.orbit is not None:
        camera = _camera(s, data.bounds)
        if demo_kind is not None and s.camera == "outside" and s.zoom == 1.0:
            camera.zoom(DEMO_ZOOM[demo_kind])
        frames = s.frames or max(1, math.ceil(abs(s.orbit) / ORBIT_DEGREES_PER_FRAME))
        return movie.orbit_cameras(camera, frames, s.orbit, s.axis)
    keyframes, file_frames, file_interpolation = s.path_file
    frames = s.frames or file_frames or PATH_FRAMES
    try:
        return movie.path_cameras(keyframes, frames, interpolation=s.interpolation or file_interpolation or "linear")
    except errors.HybridVRError as exc:
        raise type(exc)(f"--path {s.path}: {exc}") from None


def _movie_manifest(s, cameras):
    """What the frames depend on, kept in the output folder: resuming with other settings is refused."""
    skip = {"command", "output_dir", "mp4", "fps", "no_resume", "threads", "max_memory", "orbit", "axis", "path",
            "path_file", "frames", "interpolation", "camera", "azimuth", "elevation", "zoom"}
    settings = {k: v for k, v in sorted(vars(s).items()) if k not in skip}
    if settings.get("file") is not None:
        settings["file"] = str(Path(settings["file"]).resolve())
    return {"hybridvr": "movie", "settings": settings, "cameras": [c.to_dict() for c in cameras]}


@contextlib.contextmanager
def _frame_progress(total):
    """A rich progress bar over the frames on a terminal; else one line per frame on stderr."""
    if not sys.stderr.isatty():
        def line(index, total, path, result):
            state = "already there" if result is None else f"{sum(result.stats['seconds'].values()):.2f} s"
            print(f"frame {index + 1}/{total}: {path} ({state})", file=sys.stderr, flush=True)
        yield line
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True)) as bar:
        task = bar.add_task("frames", total=total)

        def update(index, total, path, result):
            bar.update(task, advance=1, description=path.name + (" (already there)" if result is None else ""))
        yield update


def _movie(s):
    import time

    from . import movie

    if (s.orbit is None) == (s.path is None):
        raise errors.InvalidParameterError(
            "movie: give --orbit DEGREES (turn about the data) or --path PATH.json (camera key frames)"
            if s.orbit is None else "movie: --orbit and --path both given; give one of them")
    if s.path is not None:
        turned = [opt for opt, value, default in (("--camera", s.camera, "outside"), ("--azimuth", s.azimuth, 0.0),
                                                  ("--elevation", s.elevation, 0.0), ("--zoom", s.zoom, 1.0),
                                                  ("--axis", s.axis, "view_up")) if value != default]
        if turned:
            raise errors.InvalidParameterError(f"{turned[0]}: applies to --orbit only; with --path the key frames "
                                               "are the cameras")
    elif s.interpolation is not None:
        raise errors.InvalidParameterError("--interpolation: applies to --path only")
    if s.file is not None and s.demo is not None:
        raise errors.InvalidParameterError(f"--demo {s.demo}: give a FILE or --demo, not both")
    if _several_ranks():
        raise errors.InvalidParameterError("movie: renders in one process; run it without mpiexec (or render "
                                           "frames with hybridvr render under mpiexec)")
    if Path(s.output_dir).exists() and not Path(s.output_dir).is_dir():  # before reading the data
        raise errors.OutputError(f"{s.output_dir}: is a file, expected a folder for the frames")
    if s.mp4 is not None:
        movie.check_mp4_output(s.mp4)  # before the frames: a missing imageio is found at once
    s.path_file = _read_path_file(s.path) if s.path is not None else None
    if s.file is None:
        demo_kind = s.demo or "tets"
        if s.tets is not None and demo_kind != "tets":
            raise errors.InvalidParameterError(f"--tets {s.tets}: applies to the tets demo only, "
                                               f"not --demo {demo_kind}")
        data = _demo_data(demo_kind, s.tets)  # None: the default 200000 tets
    else:
        if s.tets is not None:
            raise errors.InvalidParameterError(f"--tets {s.tets}: applies to the demo data only, not to a FILE")
        data, demo_kind = load_file(s), None
    if s.crop is not None:
        data = crop(data, s.crop)
    field = s.field or ("density" if demo_kind is not None else None)
    color_spec = _default_field(data, field)
    opacity_spec = s.opacity_field
    if s.scale == "log":
        color_spec, opacity_spec = _log_fields(data, color_spec, opacity_spec)
    # One transfer function for every frame, over the whole data's ranges (render reduces the
    # field ranges over the data, not over what a frame's camera sees).
    tf = _transfer_function(s, _Ranges(data), color_spec, opacity_spec, demo_kind)
    cameras = _movie_cameras(s, data, demo_kind)
    width, height = s.size
    start = time.perf_counter()
    rendered = []
    with _frame_progress(len(cameras)) as progress:
        def count(index, total, path, result):
            rendered.append(result is not None)
            progress(index, total, path, result)

        paths = movie.render_movie(
            data, color_spec, cameras, s.output_dir, resume=not s.no_resume, progress=count,
            transparent=s.transparent, manifest=_movie_manifest(s, cameras), opacity_field=opacity_spec,
            transfer_function=tf, width=width, height=height, samples=s.samples, small_elements=s.small_elements,
            large_element_samples=s.large_element_samples, sampler=s.sampler, kernel=s.kernel,
            background=s.background, threads=s.threads, max_memory=s.max_memory, force=s.force)
    done = sum(rendered)
    print(f"wrote {len(paths)} frames to {s.output_dir} ({width}x{height}; {done} rendered, {len(paths) - done} "
          f"already there; {time.perf_counter() - start:.2f} s)", file=sys.stderr)
    if s.mp4 is not None:
        movie.write_mp4(paths, s.mp4, s.fps, background=s.background)
        print(f"wrote {s.mp4} ({len(paths)} frames at {s.fps:g} fps)", file=sys.stderr)


#: Options whose values may start with a minus sign ("--range -1,0" would look like an option).
SIGNED_OPTIONS = ("--range", "--crop", "--opacity", "--origin", "--azimuth", "--elevation", "--background", "--orbit",
                  "--frame", "--spacing")


def _join_signed_values(argv):
    """``--range -1,0`` as ``--range=-1,0``, so argparse does not take the value for an option."""
    out, argv = [], list(argv)
    i = 0
    while i < len(argv):
        token = argv[i]
        following = argv[i + 1] if i + 1 < len(argv) else ""
        if token in SIGNED_OPTIONS and following[:1] == "-" and following[1:2] in tuple("0123456789.") \
                and len(following) > 1:
            out.append(f"{token}={following}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def main(argv=None):
    """Entry point of the ``hybridvr`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(_join_signed_values(sys.argv[1:] if argv is None else argv))
    try:
        _run(_settings(args, parser))
    except errors.HybridVRError as exc:
        print(f"hybridvr: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("hybridvr: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
