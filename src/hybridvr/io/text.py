"""Point clouds in text tables: XYZ / extended XYZ and CSV, as
:class:`~hybridvr.PointCloud`.

**XYZ** is a sequence of frames, each: a line with the atom count N, a comment line,
then N lines ``element x y z [more columns]``. The element column becomes the field
``element`` (integer codes into the sorted element names, with a note; numbers stay
numbers); more columns become fields ``column5``, ``column6``, ... (numbered from 1,
as the file's columns). Files of three columns are just ``x y z``.

**Extended XYZ** (ASE, QUIP) says in the comment line what the columns are:
``Properties=species:S:1:pos:R:3:forces:R:3`` lists (name, type, count) triples, type
S (text), R (real), I (integer) or L (logical, ``T``/``F``). ``pos`` gives the
positions; every other property becomes a field of its name ((N, k) for k columns,
text as integer codes with a note, logical as 0/1).

**CSV** has a header line naming the columns, separated by commas (quotes around a
header name are dropped; no quoting inside values). Positions come from the columns
``x, y, z`` (any case), ParaView's ``Points:0, Points:1, Points:2``, or those named by
``columns=``. Every other numeric column becomes a field; text columns are skipped
with a note.

Parsing is :func:`numpy.loadtxt` on each block, strict: a line with the wrong number
of columns, or a non-number in a numeric column, is a ReadError naming the line.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InvalidParameterError, ReadError
from ..points import PointCloud
from . import _common

__all__ = ["read_xyz", "read_csv"]

_KEY_VALUE = re.compile(r'(\w+)\s*=\s*("[^"]*"|\{[^}]*\}|\S+)')
_PROPERTY_TYPES = {"S": "text", "R": "real", "I": "integer", "L": "logical"}


class _Lines:
    """Line starts of a byte buffer, found once with numpy (no loop per line)."""

    def __init__(self, data):
        self.data = data
        ends = np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == 10)
        if len(data) and not data.endswith(b"\n"):
            ends = np.append(ends, len(data))
        self.ends = ends
        self.starts = np.concatenate([[0], ends[:-1] + 1]) if len(ends) else np.zeros(0, np.int64)

    def __len__(self):
        return len(self.ends)

    def line(self, i):
        return self.data[int(self.starts[i]):int(self.ends[i])].strip()

    def block(self, first, stop):
        """Lines [first, stop) as bytes."""
        end = int(self.ends[stop - 1]) + 1 if stop > first else int(self.starts[first]) if first < len(self) else 0
        return self.data[int(self.starts[first]):end] if first < len(self) else b""


# --------------------------------------------------------------------------------------
# XYZ
# --------------------------------------------------------------------------------------
def _xyz_frames(path, lines):
    """[(first line index, atom count)] of every frame."""
    frames, i = [], 0
    while i < len(lines):
        count_line = lines.line(i)
        if not count_line:
            if not lines.block(i, len(lines)).strip():
                break  # trailing blank lines
            raise ReadError(f"{path}: line {i + 1} is blank, expected the atom count of frame {len(frames)}")
        token = count_line.split()[0] if count_line.split() else b""
        if not token.isdigit() or len(count_line.split()) != 1:
            raise ReadError(f"{path}: line {i + 1}: {count_line[:40].decode('utf-8', 'replace')!r}, expected the "
                            f"atom count of frame {len(frames)} (an integer alone on its line)")
        count = int(token)
        if i + 2 + count > len(lines):
            raise ReadError(f"{path}: frame {len(frames)} (line {i + 1}) has {count} atoms, but the file ends at "
                            f"line {len(lines)}, expected {i + 2 + count} lines")
        frames.append((i, count))
        i += 2 + count
    if not frames:
        raise ReadError(f"{path}: no frame, expected an XYZ file (a line with the atom count first)")
    return frames


def _properties(path, comment, line_number):
    """[(name, type letter, count)] from an extended-XYZ comment line, or None."""
    pairs = {k.lower(): v.strip('"') for k, v in _KEY_VALUE.findall(comment)}
    if "properties" not in pairs:
        return None
    parts = pairs["properties"].split(":")
    if len(parts) % 3 or not parts:
        raise ReadError(f"{path}: line {line_number}: Properties={pairs['properties']!r}, expected name:type:count "
                        "triples")
    props = []
    for name, kind, count in zip(parts[0::3], parts[1::3], parts[2::3]):
        if kind.upper() not in _PROPERTY_TYPES or not count.isdigit() or int(count) < 1:
            raise ReadError(f"{path}: line {line_number}: property {name}:{kind}:{count}, expected a type in "
                            f"S, R, I, L and a count >= 1")
        props.append((name, kind.upper(), int(count)))
    names = [p[0] for p in props]
    if "pos" not in names:
        raise ReadError(f"{path}: line {line_number}: Properties has no 'pos' (the positions), it has {names}")
    if dict(zip(names, [p[2] for p in props]))["pos"] != 3:
        raise ReadError(f"{path}: line {line_number}: property pos has {dict((p[0], p[2]) for p in props)['pos']} "
                        "columns, expected 3")
    return props


def _extended_fields(path, columns, props, notes, first_line):
    positions, fields = None, {}
    for name, kind, count in props:
        names = [name] if count == 1 else [f"{name}[{c}]" for c in range(count)]
        values = [columns[n] for n in names]
        if kind == "S":
            coded, labels = _common.coded(np.stack(values, axis=1) if count > 1 else values[0])
            notes.append(f"text property {name!r} stored as codes 0..{len(labels) - 1} for {', '.join(labels)}")
            fields[name] = coded.reshape(-1, count) if count > 1 else coded
            continue
        if kind == "L":
            bad = [v for v in values if v.dtype.kind != "U" or not np.isin(v, ("T", "F", "True", "False")).all()]
            if bad:
                raise ReadError(f"{path}: from line {first_line}: logical property {name!r} has values other than "
                                "T and F")
            values = [np.isin(v, ("T", "True")).astype(np.float64) for v in values]
        elif any(v.dtype.kind == "U" for v in values):
            raise ReadError(f"{path}: line {first_line}: property {name!r} ({_PROPERTY_TYPES[kind]}) holds text")
        array = np.stack(values, axis=1) if count > 1 else values[0]
        if name == "pos":
            positions = array
        else:
            fields[name] = array
    return positions, fields


def read_xyz(path, *, frame=None, field=None):
    """Read one frame of an XYZ or extended XYZ file as a point cloud.

    Parameters
    ----------
    path : path-like
        ``.xyz`` / ``.extxyz``, optionally ``.gz``.
    frame : int, optional
        Frame index (default 0; negative counts from the end).
    field : str or list of str, optional
        Keep only these fields.

    Returns
    -------
    PointCloud
        ``read_notes`` names the frame and any text column stored as codes.

    Raises
    ------
    ReadError
        Naming the file and line: a missing or bad atom count, a frame cut short, a
        line with the wrong number of columns or a non-number, a bad Properties=.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "water.xyz")
    >>> _ = open(path, "w").write("3\\nwater\\nO 0 0 0\\nH 0.76 0.59 0\\nH -0.76 0.59 0\\n")
    >>> cloud = read_xyz(path)
    >>> cloud.point_data["element"].tolist(), cloud.read_notes[1]
    ([1.0, 0.0, 0.0], "text column 'element' stored as codes 0..1 for H, O")
    """
    path = Path(path)
    data = _common.read_bytes(path)
    _common.expect_text(path, data, "an XYZ file")
    specs = _common.wanted_fields(field)
    lines = _Lines(data)
    frames = _xyz_frames(path, lines)
    index = _common.frame_index(path, frame, len(frames))
    first, count = frames[index]
    notes = [f"frame {index} of {len(frames)}"]
    if count == 0:
        raise ReadError(f"{path}: frame {index} (line {first + 1}) has no atoms")
    comment = lines.line(first + 1).decode("utf-8", "replace")
    block = lines.block(first + 2, first + 2 + count)
    props = _properties(path, comment, first + 2)
    if props is not None:
        names = [n if k == 1 else f"{n}[{c}]" for n, _, k in props for c in range(k)]
        columns = _common.parse_table(path, block, names, first_line=first + 3, rows=count)
        positions, columns = _extended_fields(path, columns, props, notes, first + 3)  # numeric already
    else:
        width = len(lines.line(first + 2).split())
        if width < 3:
            raise ReadError(f"{path}: line {first + 3}: {width} columns, expected element x y z [more]")
        names = (["x", "y", "z"] if width == 3 else ["element", "x", "y", "z"]) + \
            [f"column{j + 1}" for j in range(4, width)]
        columns = _common.parse_table(path, block, names, first_line=first + 3, rows=count)
        if any(columns[c].dtype.kind == "U" for c in "xyz"):
            raise ReadError(f"{path}: line {first + 3}: the x y z columns (2 to 4) hold text, expected numbers")
        positions = np.stack([columns.pop(c) for c in "xyz"], axis=1)
    return _common.point_cloud(path, positions, columns, specs, notes)


# --------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------
def _position_columns(path, names, columns):
    """The three header names that hold x, y, z."""
    if columns is not None:
        if isinstance(columns, dict):
            if set(columns) != {"x", "y", "z"}:
                raise InvalidParameterError(f"columns = {columns!r}, expected a dict with keys 'x', 'y', 'z' "
                                            "naming the position columns")
            chosen = [columns["x"], columns["y"], columns["z"]]
        elif isinstance(columns, str) or len(columns) != 3:
            raise InvalidParameterError(f"columns = {columns!r}, expected 3 column names (x, y, z) or a dict")
        else:
            chosen = list(columns)
        missing = [c for c in chosen if c not in names]
        if missing:
            raise ReadError(f"{path}: columns {missing} not in the header; it has {names}")
        return chosen
    lower = {n.lower(): n for n in names}
    for candidate in (("x", "y", "z"), ("points:0", "points:1", "points:2")):
        if all(c in lower for c in candidate):
            return [lower[c] for c in candidate]
    raise ReadError(f"{path}: line 1: no x, y, z (or Points:0..2) columns in the header {names}; "
                    "name them with columns=")


def read_csv(path, *, columns=None, field=None):
    """Read a CSV table with a header line as a point cloud.

    Parameters
    ----------
    path : path-like
        ``.csv``, optionally ``.csv.gz``.
    columns : dict or sequence of 3 str, optional
        The position columns: ``{"x": "X_m", "y": "Y_m", "z": "Z_m"}`` or
        ``("X_m", "Y_m", "Z_m")``. Default: ``x, y, z`` (any case) or ParaView's
        ``Points:0, Points:1, Points:2``.
    field : str or list of str, optional
        Keep only these fields.

    Returns
    -------
    PointCloud
        Every other numeric column is a field; ``read_notes`` lists skipped text columns.

    Raises
    ------
    ReadError
        Naming the file and line: no header, no position columns, a line with the
        wrong number of columns, a non-number in a numeric column, no rows.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "probe.csv")
    >>> _ = open(path, "w").write("x,y,z,T,name\\n0,0,0,300,a\\n1,0,0,310,b\\n")
    >>> cloud = read_csv(path)
    >>> cloud.point_data["T"].tolist(), cloud.read_notes
    ([300.0, 310.0], ["text column 'name' skipped"])
    """
    path = Path(path)
    data = _common.read_bytes(path)
    _common.expect_text(path, data, "a CSV file with a header line")
    specs = _common.wanted_fields(field)
    newline = data.find(b"\n")
    header = (data if newline < 0 else data[:newline]).decode("utf-8", "replace").strip().lstrip("\ufeff")
    names = [n.strip().strip('"').strip() for n in header.split(",")]
    if not header or any(not n for n in names):
        raise ReadError(f"{path}: line 1: {header[:60]!r}, expected a header naming every column (x,y,z,...)")
    if len(set(names)) != len(names):
        raise ReadError(f"{path}: line 1: repeated column names in {names}")
    if all(_common.is_number(n.encode()) for n in names):
        raise ReadError(f"{path}: line 1 is numbers {names[:4]}..., expected a header naming the columns")
    chosen = _position_columns(path, names, columns)
    body = data[newline + 1:] if newline >= 0 else b""
    body = body.rstrip() + b"\n" if body.strip() else b""  # blank lines at the end are fine
    table = _common.parse_table(path, body, names, first_line=2, delimiter=",")
    if len(table[names[0]]) == 0:
        raise ReadError(f"{path}: no rows after the header")
    if any(table[c].dtype.kind == "U" for c in chosen):
        raise ReadError(f"{path}: line 2: position columns {chosen} hold text, expected numbers")
    positions = np.stack([table.pop(c) for c in chosen], axis=1)
    notes, fields = [], {}
    for name, values in table.items():
        if values.dtype.kind == "U":
            notes.append(f"text column {name!r} skipped")
        else:
            fields[name] = values
    fields, _ = _common.keep_fields(path, fields, specs)
    return _common.attach(_common.content_errors(path, PointCloud, positions, fields), notes)
