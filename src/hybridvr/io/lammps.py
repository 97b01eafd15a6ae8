"""LAMMPS text dumps (``dump atom`` / ``dump custom``) as :class:`~hybridvr.PointCloud`.

A dump is a sequence of frames, each::

    ITEM: TIMESTEP
    100
    ITEM: NUMBER OF ATOMS
    2
    ITEM: BOX BOUNDS pp pp pp          (triclinic: ITEM: BOX BOUNDS xy xz yz pp pp pp)
    0.0 10.0                           (triclinic: xlo_bound xhi_bound xy)
    0.0 10.0                           (           ylo_bound yhi_bound xz)
    0.0 10.0                           (           zlo_bound zhi_bound yz)
    ITEM: ATOMS id type x y z vx
    1 1 0.5 0.5 0.5 0.1
    2 1 1.5 0.5 0.5 0.2

(``ITEM: UNITS`` and ``ITEM: TIME`` sections, written by ``dump_modify units/time``,
may come before ``ITEM: TIMESTEP``.)

Positions come from the first complete triple of ``x y z`` (as written), ``xu yu zu``
(unwrapped), ``xs ys zs`` (scaled) or ``xsu ysu zsu`` (scaled, unwrapped). Scaled
coordinates are converted with the frame's box. For a triclinic box LAMMPS writes the
bounding box of the tilted cell and the tilt factors ``xy xz yz``; the cell is then::

    xlo = xlo_bound - min(0, xy, xz, xy + xz)    xhi = xhi_bound - max(0, xy, xz, xy + xz)
    ylo = ylo_bound - min(0, yz)                 yhi = yhi_bound - max(0, yz)
    zlo = zlo_bound                              zhi = zhi_bound

and a scaled position (s, t, u) is at::

    x = xlo + s (xhi - xlo) + t xy + u xz
    y = ylo + t (yhi - ylo) + u yz
    z = zlo + u (zhi - zlo)

Every other column becomes a field of the same name (float64), ``id`` and ``type``
included; a text column (e.g. ``element``) becomes integer codes into its sorted
labels, with a note. Atoms keep the file's order (LAMMPS does not sort them by id).
"""

from __future__ import annotations

import mmap
from pathlib import Path

import numpy as np

from ..errors import ReadError
from . import _common

__all__ = ["read_lammps", "COORDINATES"]

#: Candidate position columns, in order of preference, and whether they are scaled.
COORDINATES = ((("x", "y", "z"), False), (("xu", "yu", "zu"), False),
               (("xs", "ys", "zs"), True), (("xsu", "ysu", "zsu"), True))

_MARKER = b"ITEM: TIMESTEP"
_EXTRA_ITEMS = (b"ITEM: UNITS", b"ITEM: TIME")  # dump_modify units/time: one value line each


class _Source:
    """The file's bytes: memory-mapped when plain (only the chosen frame is copied),
    read whole when gzip-compressed."""

    def __init__(self, path):
        self.path = Path(path)
        self._map = None
        if _common.is_gzip(self.path):
            self.data = _common.read_bytes(self.path)
        else:
            if not self.path.is_file():
                raise ReadError(f"{self.path}: no such file")
            if self.path.stat().st_size == 0:
                raise ReadError(f"{self.path}: empty file, expected a LAMMPS dump (ITEM: TIMESTEP ...)")
            with open(self.path, "rb") as stream:
                self._map = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
            self.data = self._map

    def line_number(self, offset):
        """1-based line number of byte `offset`."""
        return int(np.count_nonzero(np.frombuffer(self.data, dtype=np.uint8, count=offset) == 10)) + 1

    def close(self):
        if self._map is not None:
            self._map.close()


def _frame_starts(source):
    """Byte offsets of every 'ITEM: TIMESTEP' that starts a line (C-level search)."""
    data, starts = source.data, []
    _common.expect_text(source.path, data[:4096], "a LAMMPS text dump (ITEM: TIMESTEP ...)")
    pos = data.find(_MARKER, 0)
    while pos >= 0:
        if pos == 0 or data[pos - 1:pos] == b"\n":
            starts.append(pos)
        pos = data.find(_MARKER, pos + 1)
    prefix = data[:starts[0]] if starts else data[:200]
    if not starts or not _only_extra_items(prefix):
        raise ReadError(f"{source.path}: does not start with 'ITEM: TIMESTEP', expected a LAMMPS text dump "
                        f"(starts with {bytes(data[:40])!r})")
    return starts


def _only_extra_items(text):
    """True when `text` is blank or only ITEM: UNITS / ITEM: TIME sections."""
    lines = [line.strip() for line in bytes(text).split(b"\n") if line.strip()]
    i = 0
    while i < len(lines):
        if lines[i] not in _EXTRA_ITEMS:
            return False
        i += 2
    return True


class _Cursor:
    """Reads the header lines of one frame, naming file lines in errors."""

    def __init__(self, source, start, block):
        self.source, self.start, self.block, self.pos = source, start, block, 0

    def where(self, pos=None):
        pos = self.pos if pos is None else pos
        return f"{self.source.path}: line {self.source.line_number(self.start + pos)}"

    def line(self, what):
        end = self.block.find(b"\n", self.pos)
        if end < 0 and self.pos >= len(self.block):
            raise ReadError(f"{self.where()}: the file ends, expected {what}")
        end = len(self.block) if end < 0 else end
        text = self.block[self.pos:end].strip()
        return text, min(end + 1, len(self.block))  # a last line without a newline ends at the end

    def take(self, what):
        text, self.pos = self.line(what)
        return text

    def numbers(self, count, what, kind=float):
        pos = self.pos
        tokens = self.take(what).split()
        try:
            values = [kind(t) for t in tokens]
        except ValueError:
            values = None
        if values is None or len(values) != count:
            raise ReadError(f"{self.where(pos)}: {b' '.join(tokens).decode('utf-8', 'replace')!r}, expected {what}")
        return values


def _box(cursor, flags):
    """(lo, hi, tilt) of the frame's cell: lo/hi of the (untilted) cell, tilt (xy, xz, yz)."""
    words = flags.split()
    if b"abc" in words or b"origin" in words:
        raise ReadError(f"{cursor.where()}: general triclinic boxes (BOX BOUNDS abc origin) are not supported yet")
    triclinic = words[:3] == [b"xy", b"xz", b"yz"]
    rows = [cursor.numbers(3 if triclinic else 2, "3 numbers (lo hi tilt)" if triclinic else "2 numbers (lo hi)")
            for _ in range(3)]
    lo = np.array([r[0] for r in rows])
    hi = np.array([r[1] for r in rows])
    tilt = np.array([r[2] for r in rows]) if triclinic else np.zeros(3)
    xy, xz, yz = tilt
    if triclinic:  # bounds of the tilted cell -> the cell itself
        lo = lo - [min(0.0, xy, xz, xy + xz), min(0.0, yz), 0.0]
        hi = hi - [max(0.0, xy, xz, xy + xz), max(0.0, yz), 0.0]
    return lo, hi, tilt


def scaled_to_box(scaled, lo, hi, tilt=(0.0, 0.0, 0.0)):
    """Positions of scaled (fractional) coordinates in a LAMMPS cell.

    Parameters
    ----------
    scaled : (N, 3) float ndarray
        (s, t, u) per atom.
    lo, hi : (3,) float
        The cell's lower and upper bounds (not the tilted bounding box).
    tilt : (3,) float
        xy, xz, yz.

    Examples
    --------
    >>> import numpy as np
    >>> scaled_to_box(np.array([[0.5, 1.0, 1.0]]), [0, 0, 0], [10, 10, 10], (1.0, 2.0, 3.0)).tolist()
    [[8.0, 13.0, 10.0]]
    """
    scaled = np.asarray(scaled, dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    xy, xz, yz = (float(v) for v in tilt)
    s, t, u = scaled[:, 0], scaled[:, 1], scaled[:, 2]
    length = hi - lo
    return np.stack([lo[0] + s * length[0] + t * xy + u * xz,
                     lo[1] + t * length[1] + u * yz,
                     lo[2] + u * length[2]], axis=1)


def _header(cursor):
    """Parse the frame's header up to ITEM: ATOMS; returns (timestep, N, box, names)."""
    timestep = count = box = None
    while True:
        pos = cursor.pos
        item = cursor.take("an ITEM: line")
        if item == _MARKER:
            timestep = cursor.numbers(1, "the timestep (an integer)", int)[0]
        elif item in _EXTRA_ITEMS:
            cursor.take("a value")
        elif item == b"ITEM: NUMBER OF ATOMS":
            count = cursor.numbers(1, "the number of atoms (an integer)", int)[0]
        elif item.startswith(b"ITEM: BOX BOUNDS"):
            box = _box(cursor, item[len(b"ITEM: BOX BOUNDS"):])
        elif item.startswith(b"ITEM: ATOMS"):
            names = item[len(b"ITEM: ATOMS"):].decode("utf-8", "replace").split()
            break
        else:
            raise ReadError(f"{cursor.where(pos)}: {item[:60].decode('utf-8', 'replace')!r}, expected an ITEM: line "
                            "(TIMESTEP, NUMBER OF ATOMS, BOX BOUNDS or ATOMS)")
    missing = [name for name, v in (("NUMBER OF ATOMS", count), ("BOX BOUNDS", box)) if v is None]
    if missing:
        raise ReadError(f"{cursor.where()}: ITEM: ATOMS before ITEM: {' and ITEM: '.join(missing)}")
    if count < 0:
        raise ReadError(f"{cursor.where()}: NUMBER OF ATOMS = {count}, expected >= 0")
    if len(set(names)) != len(names) or not names:
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ReadError(f"{cursor.where()}: ITEM: ATOMS names columns {names}, expected distinct names"
                        + (f" (repeated: {dup})" if dup else ""))
    return timestep, count, box, names


def _atoms_block(cursor, count):
    """The bytes of the `count` atom lines that follow, and what comes after them."""
    start = cursor.pos
    view = np.frombuffer(cursor.block, dtype=np.uint8, offset=start)
    newlines = np.flatnonzero(view == 10)
    if len(newlines) >= count:
        end = start + (int(newlines[count - 1]) + 1 if count else 0)
    else:
        end = len(cursor.block)  # the table is cut short: parse_table names the line
    return cursor.block[start:end], cursor.block[end:]


def read_lammps(path, *, frame=None, field=None):
    """Read one frame of a LAMMPS text dump as a point cloud.

    Parameters
    ----------
    path : path-like
        A ``.lammpstrj`` / ``.dump`` file, or the same with ``.gz``.
    frame : int, optional
        Frame index (default 0; negative counts from the end).
    field : str or list of str, optional
        Keep only these columns as fields (default: all but the positions).

    Returns
    -------
    PointCloud
        With ``read_notes`` saying which frame (and timestep) was read, which
        coordinates were used, and any text columns that were coded.

    Raises
    ------
    ReadError
        Naming the file and line: not a dump, a frame out of range (with the count),
        a line with the wrong number of columns or a non-number, a frame cut short,
        no position columns.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "melt.lammpstrj")
    >>> frame = ("ITEM: TIMESTEP\\n{}\\nITEM: NUMBER OF ATOMS\\n2\\nITEM: BOX BOUNDS pp pp pp\\n"
    ...          "0 2\\n0 2\\n0 2\\nITEM: ATOMS id type xs ys zs\\n1 1 0.25 0.5 0.5\\n2 2 0.75 0.5 0.5\\n")
    >>> _ = open(path, "w").write(frame.format(0) + frame.format(100))
    >>> cloud = read_lammps(path, frame=1)
    >>> cloud.positions.tolist(), sorted(cloud.point_data)
    ([[0.5, 1.0, 1.0], [1.5, 1.0, 1.0]], ['id', 'type'])
    >>> cloud.read_notes[0]
    'frame 1 of 2 (timestep 100)'
    """
    source = _Source(path)
    try:
        return _read(source, frame, field)
    finally:
        source.close()


def _read(source, frame, field):
    path = source.path
    specs = _common.wanted_fields(field)
    starts = _frame_starts(source)
    index = _common.frame_index(path, frame, len(starts))
    start = starts[index]
    stop = starts[index + 1] if index + 1 < len(starts) else len(source.data)
    cursor = _Cursor(source, start, bytes(source.data[start:stop]))
    timestep, count, (lo, hi, tilt), names = _header(cursor)
    notes = [f"frame {index} of {len(starts)} (timestep {timestep})"]
    if count == 0:
        raise ReadError(f"{path}: frame {index} (timestep {timestep}) has no atoms")
    block, rest = _atoms_block(cursor, count)
    first_line = source.line_number(start + cursor.pos)
    columns = _common.parse_table(path, block, names, first_line=first_line, rows=count)
    if not _only_extra_items(rest):
        line = first_line + count
        raise ReadError(f"{path}: line {line}: {bytes(rest).strip()[:40]!r} after the {count} atoms of frame "
                        f"{index}, expected the next 'ITEM: TIMESTEP' or the end of the file")
    positions = None
    for triple, scaled in COORDINATES:
        if all(c in columns for c in triple):
            if any(columns[c].dtype.kind == "U" for c in triple):
                raise ReadError(f"{path}: line {first_line}: position columns {' '.join(triple)} hold text")
            positions = np.stack([columns.pop(c) for c in triple], axis=1)
            if scaled:
                positions = scaled_to_box(positions, lo, hi, tilt)
                kind = "triclinic" if np.any(tilt) else "orthogonal"
                notes.append(f"positions from the scaled columns {' '.join(triple)} and the {kind} box")
            elif triple[0] != "x":
                notes.append(f"positions from the columns {' '.join(triple)}")
            break
    if positions is None:
        raise ReadError(f"{path}: line {first_line - 1}: no position columns (x y z, xu yu zu, xs ys zs or "
                        f"xsu ysu zsu) among {' '.join(names)}")
    return _common.point_cloud(path, positions, columns, specs, notes)

