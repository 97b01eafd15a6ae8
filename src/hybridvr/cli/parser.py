"""The argparse parser of the ``hybridvr`` command: its subcommands and their option groups."""

from __future__ import annotations

import argparse

from .options import (CROP_MODES, DEMO_KINDS, KERNEL_CHOICES, ORBIT_DEGREES_PER_FRAME, PATH_FRAMES,
                      SAMPLE_INTERPOLATIONS, SAMPLER_CHOICES)


def _flag(p, name, help):
    p.add_argument(name, action=argparse.BooleanOptionalAction, default=None, help=help)


def _add_reader_options(p):
    g = p.add_argument_group("reader options (passed to hybridvr.load only when given)")
    from ..io import FORMATS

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
                   help="output image, its format from the extension: .png, .jpg/.jpeg, .tif/.tiff (RGB, or RGBA "
                        "with --transparent but for JPEG) or .npy for the float RGBA array")
    p.add_argument("--size", default=None, metavar="WxH", help="image size (default 1024x1024)")
    p.add_argument("--samples", default=None, help="samples per ray (default 1000)")
    p.add_argument("--camera", default=None, metavar="outside|inside|FILE.json",
                   help="outside (fit the data, the default), inside (at the centre looking along +x), "
                        "or a camera .json file (as --save-camera writes)")
    p.add_argument("--save-camera", default=None, metavar="FILE.json",
                   help="write the camera used (after --azimuth/--elevation/--zoom) as JSON")
    p.add_argument("--view", default=None, metavar="+x|-x|+y|-y|+z|-z|iso",
                   help="with --camera outside: look along this axis (ParaView's view direction buttons; view up "
                        "+z, or +y looking along z) or the diagonal (iso, the default)")
    p.add_argument("--view-up", default=None, metavar="X,Y,Z", help="the camera's up direction for --view")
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
                   help="render only what lies inside this box, cut exactly (see --crop-mode); the camera fits it")
    p.add_argument("--legend", nargs="?", const="outside", default=None, metavar="outside|inside",
                   help="draw a colour bar with the field's name and 5 ticks: outside the data (the image grows "
                        "to the right, the default) or inside (over the image's right edge)")
    p.add_argument("--no-legend", dest="legend", action="store_const", const=False, help="no colour bar")
    p.add_argument("--legend-title", default=None, metavar="TEXT", help="the legend's title (default: the field name)")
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
    _flag(p, "--stats", "print the work counters as JSON on stdout (and the per-rank table on stderr)")
    p.add_argument("--stats-json", default=None, metavar="FILE.json", help="write the work counters as JSON to FILE")
    p.add_argument("--quiet", "-q", action="store_const", const=True, default=None,
                   help="no progress bar or progress lines, no notes (warnings and errors still show)")


def _add_cut_and_label_options(p, movie=False):
    """Clip planes, the exact --crop, outline and axes, label volumes (issue 18)."""
    g = p.add_argument_group("clipping, outline and axes, label volumes")
    g.add_argument("--clip-plane", action="append", default=None, metavar="OX,OY,OZ,NX,NY,NZ",
                   help="keep the half-space the normal N points into from the plane through O (repeatable: the "
                        "intersection is kept); cuts exactly at the samples, as VTK's volume clipping planes")
    g.add_argument("--crop-mode", choices=CROP_MODES, default=None,
                   help="--crop: exact (the default: the box's six clip planes, a flat cut) or cells (keep the "
                        "cells whose centre is inside and the points inside)")
    _flag(g, "--outline", "draw the data's bounding box as lines, hidden by the volume in front of them")
    if not movie:
        _flag(g, "--axes", "draw an orientation triad (x red, y yellow, z green) in the lower-left corner")
        g.add_argument("--interpolation", choices=SAMPLE_INTERPOLATIONS, default=None,
                       help="linear (the default: trilinear in grid cells, the cells' own in meshes) or nearest "
                            "(the nearest node's value, never a blend: for label volumes)")
    g.add_argument("--categories", default=None, metavar="'1:bone,2:muscle'|LABELS.json",
                   help="colour the field as labels: one colour per listed label (tab10), others transparent; "
                        "a JSON file may give each label a name, color and opacity; the legend lists them")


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
    _add_cut_and_label_options(demo)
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
    _add_cut_and_label_options(render)
    _add_reader_options(render)
    info = sub.add_parser(
        "info", help="describe a data file",
        description="Print a data file's kind, counts (points, cells per cell type, grid dims), bounds, fields "
                    "(centering, components, finite ranges), the reader's notes, and an upper bound of the "
                    "memory a render at --size/--samples needs. For an Exodus II file also its element blocks, "
                    "node and element variables and time steps.")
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
    _add_cut_and_label_options(simulate)
    _add_reader_options(simulate)
    _add_movie_parser(sub)
    _add_view_parser(sub)
    parser.subparser_actions = {name: p._actions for name, p in sub.choices.items()}
    return parser


#: The view options of ``render`` that ``movie`` leaves out: its frames go to --output-dir (and
#: --mp4), each frame's camera comes from --orbit or --path, and resuming replaces --no-clobber.
MOVIE_SKIPS = ("-o", "--output", "--save-camera", "--legend", "--no-legend", "--legend-title", "--no-clobber",
               "--stats", "--stats-json", "--quiet")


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
    _add_cut_and_label_options(movie, movie=True)
    _add_reader_options(movie)
    return movie


#: The view options of ``render`` that ``view`` leaves out: its frames go to the page (and
#: "save" writes PNG, camera and scene files), samples are capped at the viewer's limit.
VIEW_SKIPS = ("-o", "--output", "--save-camera", "--legend", "--no-legend", "--legend-title", "--no-clobber",
              "--stats", "--stats-json", "--quiet", "--transparent", "--force")


def _add_view_parser(sub):
    view = sub.add_parser(
        "view", help="turn a data set around in a browser, with the render on the ranks",
        description="Serve an interactive view of a data file (or, without FILE, of the demo tet mesh) to a "
                    "browser: drag orbits, the wheel zooms, shift-drag pans; the page sets the field, colormap, "
                    "opacity curve, range, scale, samples, size and sampler, and \"save\" writes NAME.png, "
                    "NAME.camera.json and NAME.toml (for hybridvr render --scene) and a key frame to "
                    "viewer-path.json (for hybridvr movie --path). Prints the URL "
                    "http://127.0.0.1:PORT/?token=TOKEN on a line of its own. Under mpiexec rank 0 serves and "
                    "every rank renders its piece. Ends (exit status 130) when the last page closes or on "
                    "Ctrl-C. Needs aiohttp: pip install \"hybridvr[view]\". See docs/viewer.md.")
    view.add_argument("file", nargs="?", default=None, help="input file (default: the demo data set)")
    view.add_argument("--scene", default=None, metavar="SCENE.toml",
                      help="start from this scene file (as hybridvr render --scene reads it, e.g. one a save "
                           "wrote); options given here override it")
    view.add_argument("--tets", default=None, help="demo tets when no file is given (default 200000)")
    g = view.add_argument_group("server")
    g.add_argument("--port", default=None, metavar="N", help="port to listen on (default 0: a free one)")
    g.add_argument("--host", default=None, metavar="ADDRESS",
                   help="address to listen on (default 127.0.0.1; any other prints a warning: anyone who can "
                        "reach it and has the token sees the data. Prefer ssh -L, see docs/viewer.md)")
    g.add_argument("--no-browser", action="store_const", const=True, default=None,
                   help="do not open the URL in a browser")
    g.add_argument("--save-dir", default=None, metavar="DIR", help="where \"save\" writes (default: here)")
    g.add_argument("--close-grace", default=None, metavar="SECONDS",
                   help="seconds to wait after the last page closed before ending (default 3; a reload within "
                        "them keeps the view)")
    g.add_argument("--preview-grid", default=None, metavar="N",
                   help="previews while the mouse moves are rendered from the data resampled on a grid of N "
                        "nodes along its longest side (default auto: 64 for tet meshes of over 100000 tets; 0: off)")
    _add_field_options(view)
    _add_sampler_options(view)
    _add_view_options(_Without(view, VIEW_SKIPS))
    _add_reader_options(view)
    return view


#: Options whose values may start with a minus sign ("--range -1,0" would look like an option).
SIGNED_OPTIONS = ("--range", "--crop", "--clip-plane", "--opacity", "--origin", "--azimuth", "--elevation", "--background",
                  "--orbit", "--frame", "--spacing", "--size", "--view-up", "--view")


def _join_signed_values(argv):
    """``--range -1,0`` as ``--range=-1,0``, so argparse does not take the value for an option."""
    out, argv = [], list(argv)
    i = 0
    while i < len(argv):
        token = argv[i]
        following = argv[i + 1] if i + 1 < len(argv) else ""
        signed = following[:1] == "-" and len(following) > 1 and (following[1:2] in tuple("0123456789.")
                                                                  or (token == "--view" and following[1:] in "xyzXYZ"))
        if token in SIGNED_OPTIONS and signed:
            out.append(f"{token}={following}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out
