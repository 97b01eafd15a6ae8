"""The data of a command: a file read through :func:`hybridvr.load` (under mpiexec, this rank's piece),
or a demo data set; ``--crop``, and the log10 fields of ``--scale log``.
"""

from __future__ import annotations

from .. import errors

#: The options of :func:`hybridvr.load`, passed on only when given.
READER_OPTIONS = ("dims", "dtype", "order", "spacing", "origin", "frame", "dataset", "format", "columns")


def _launcher_comm():
    """MPIComm when started by mpiexec with more than one rank (else None)."""
    import os

    for variable in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE"):
        if int(os.environ.get(variable, "1") or 1) > 1:
            from ..parallel import MPIComm

            return MPIComm()
    return None


def load_file(settings, comm=None):
    """The data set of ``settings.file`` through :func:`hybridvr.load`, with the reader options given
    (with `comm`, this rank's piece: ``load(..., comm=comm)``).

    ``--field`` names a .npy/.raw volume's field; for the other formats ``--field`` (and
    ``--opacity-field``) are the only fields read.
    """
    from ..io import FORMATS, format_of, load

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

    from ..curvilinear import CurvilinearGrid
    from ..io import _common
    from ..mesh import UnstructuredMesh
    from ..points import PointCloud
    from ..rectilinear import RectilinearGrid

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
        (data.point_data if selected.per_node else data.cell_data)[name] = np.log10(np.asarray(values, dtype=np.float64))
        names.append(name)
    return names[0], None if opacity_spec is None else names[-1]


def _default_field(data, field):
    """`field`, or the name render() would pick (:func:`hybridvr.mesh.default_field`: the
    first point field, else cell field, that is not an identifier or bookkeeping column;
    None when there is none, which render() reports), without computing values."""
    from ..mesh import default_field

    if field is not None:
        return field
    return default_field(data.point_data, getattr(data, "cell_data", {}))


def _demo_data(kind, tets):
    """The built-in data set of ``hybridvr demo --kind KIND``."""
    from .. import demo
    from ..mesh import UnstructuredMesh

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
