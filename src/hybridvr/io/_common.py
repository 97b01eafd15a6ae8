"""Shared pieces of the readers: file access (gzip included), strict text tables,
field selection by name, and the notes a reader attaches to what it returns.

Every reader is a function ``read_X(path, **options) -> data`` that names `path` in
every error it raises; nothing here keeps state between calls.
"""

from __future__ import annotations

import gzip
import io
import re
import zlib
from pathlib import Path

import numpy as np

from ..errors import FieldError, InvalidMeshError, InvalidParameterError, ReadError
from ..mesh import missing_field
from ..points import PointCloud
from ._content import mismatch

#: The attribute every data set returned by :func:`hybridvr.io.load` carries.
NOTES_ATTRIBUTE = "read_notes"

_NUMBER = re.compile(rb"^[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|nan|inf|infinity)$", re.IGNORECASE)


def is_gzip(path):
    """True when `path` ends in ``.gz`` (any case)."""
    return Path(path).suffix.lower() == ".gz"


def read_bytes(path):
    """The whole content of `path` as bytes, decompressed when it ends in ``.gz``.

    Raises
    ------
    ReadError
        For a missing file, or a ``.gz`` file that is not gzip data or is cut short.
    """
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    if not is_gzip(path):
        return path.read_bytes()
    try:
        with gzip.open(path, "rb") as stream:
            return stream.read()
    except (OSError, EOFError, zlib.error) as exc:  # BadGzipFile is an OSError
        raise ReadError(f"{path}: not readable as gzip data ({exc})") from None


def head(path, size=4096):
    """The first `size` bytes of `path` (decompressed for ``.gz``), for sniffing."""
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    try:
        if is_gzip(path):
            with gzip.open(path, "rb") as stream:
                return stream.read(size)
        with open(path, "rb") as stream:
            return stream.read(size)
    except (OSError, EOFError, zlib.error) as exc:
        raise ReadError(f"{path}: not readable as gzip data ({exc})") from None


def expect_text(path, data, what):
    """Raise ReadError unless `data` (the start of a file) looks like text."""
    if b"\x00" in data[:4096]:
        raise mismatch(path, data[:4096], f"{what} (text)")
    try:
        data[:4096].decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < min(len(data), 4096) - 4:  # not just a character cut at the 4096th byte
            byte = data[exc.start]
            raise ReadError(f"{path}: not text (byte {exc.start} is 0x{byte:02x}), expected {what}") from None


def is_number(token):
    """True when the bytes `token` parse as a float the way numpy's loadtxt does."""
    return bool(_NUMBER.match(token.strip()))


def _split(line, delimiter):
    return line.split() if delimiter is None else [t.strip() for t in line.split(delimiter.encode())]


def _locate_bad_line(path, block, names, text_columns, first_line, delimiter):
    """Raise the ReadError for the first line of `block` that breaks the table's rules
    (the slow path, taken only once the fast parse has failed)."""
    last = block.count(b"\n")
    for i, line in enumerate(block.split(b"\n")):
        if i == last and not line.strip():
            break  # the trailing newline
        tokens = _split(line, delimiter)
        where = f"{path}: line {first_line + i}"
        if not line.strip():
            raise ReadError(f"{where} is blank, expected {len(names)} columns ({' '.join(names)})")
        if len(tokens) != len(names):
            raise ReadError(f"{where}: {len(tokens)} columns, expected {len(names)} ({' '.join(names)})")
        for j, token in enumerate(tokens):
            if j not in text_columns and not is_number(token):
                shown = token.decode("utf-8", "replace")
                raise ReadError(f"{where}: column {names[j]!r} = {shown!r}, expected a number")


def count_lines(block):
    """Lines in `block`, a final line without a newline included."""
    return block.count(b"\n") + (1 if block and not block.endswith(b"\n") else 0)


def parse_table(path, block, names, *, first_line, rows=None, delimiter=None):
    """A strict table of len(names) columns, one row per line, parsed with numpy.

    Parameters
    ----------
    path : path-like
        Named in errors.
    block : bytes
        The table's lines (a trailing newline is fine; no blank lines).
    names : list of str
        Column names; their count is the number of tokens every line must have.
    first_line : int
        The 1-based line number of the block's first line in the file.
    rows : int, optional
        The number of rows the file promises (a header count); checked.
    delimiter : str, optional
        None for whitespace, else e.g. ``","`` (no quoting).

    Returns
    -------
    dict of str to (N,) ndarray
        float64 for numeric columns; str for text columns (a column whose first
        value is not a number); any later non-number in a numeric column is an error.

    Raises
    ------
    ReadError
        Naming the line: a wrong number of columns, a non-number in a numeric column,
        a blank line, or fewer/more rows than promised.

    Notes
    -----
    The parse is :func:`numpy.loadtxt` on the whole block (no Python loop per line);
    only when it fails does a line-by-line scan find the line to name.
    """
    nlines = count_lines(block)
    if rows is not None and nlines != rows:
        where = "the file ends" if nlines < rows else "the table goes on"
        raise ReadError(f"{path}: expected {rows} rows from line {first_line}, found {nlines} ({where} at "
                        f"line {first_line + min(nlines, rows)})")
    if nlines == 0:
        return {name: np.zeros(0) for name in names}
    first = _split(block[:block.find(b"\n")] if b"\n" in block else block, delimiter)
    text_columns = {j for j, token in enumerate(first) if not is_number(token)} if len(first) == len(names) else set()
    numeric = [j for j in range(len(names)) if j not in text_columns]
    options = dict(ndmin=2, comments=None, delimiter=delimiter, encoding="utf-8")
    columns = {}
    try:
        if len(first) != len(names):
            raise ValueError("first line")
        if numeric:
            values = np.loadtxt(io.BytesIO(block), dtype=np.float64, usecols=numeric if text_columns else None,
                                **options)
            columns.update({names[j]: values[:, k] for k, j in enumerate(numeric)})
        if text_columns:
            ordered = sorted(text_columns)
            values = np.loadtxt(io.BytesIO(block), dtype=str, usecols=ordered, **options)
            columns.update({names[j]: values[:, k] for k, j in enumerate(ordered)})
        # usecols lets longer lines through: count the tokens (C-level) to catch them
        if text_columns:
            tokens = len(block.split()) if delimiter is None else block.count(delimiter.encode()) + nlines
            if tokens != nlines * len(names):
                raise ValueError("token count")
        if any(len(v) != nlines for v in columns.values()):
            raise ValueError("row count")  # loadtxt skipped blank lines
    except ValueError:
        _locate_bad_line(path, block, names, text_columns, first_line, delimiter)
        raise ReadError(f"{path}: the table of {len(names)} columns from line {first_line} cannot be parsed") from None
    return {name: columns[name] for name in names}


def coded(values):
    """(codes, labels): text values as float64 codes 0..k-1 into the sorted labels."""
    labels, codes = np.unique(values, return_inverse=True)
    return codes.astype(np.float64).ravel(), [str(v) for v in labels]


def wanted_fields(field):
    """None (all), or the set of field names `field` asks for (str or list of str).

    A spec ``"name:component"`` asks for field ``name`` (the component is chosen when
    rendering); a field whose own name has a colon is matched whole first.
    """
    if field is None:
        return None
    specs = [field] if isinstance(field, str) else field
    try:
        specs = list(specs)
    except TypeError:
        raise InvalidParameterError(f"field = {field!r}, expected a field name or a list of names") from None
    if not specs or not all(isinstance(s, str) for s in specs):
        raise InvalidParameterError(f"field = {field!r}, expected a field name or a list of names")
    return specs


def keep_fields(path, fields, specs, *, also=None):
    """The entries of `fields` that `specs` (from :func:`wanted_fields`) asks for.

    `also` is a second dict searched too (cell fields); returns the filtered pair.

    Raises
    ------
    FieldError
        Naming the file and the fields it has, when a requested field is missing.
    """
    also = {} if also is None else also
    if specs is None:
        return fields, also
    keep, keep_also = {}, {}
    for spec in specs:
        for name in (spec, spec.partition(":")[0]):
            if name in fields or name in also:
                if name in fields:
                    keep[name] = fields[name]
                if name in also:
                    keep_also[name] = also[name]
                break
        else:
            error = missing_field(spec, [*fields, *also], where="the file")
            raise FieldError(f"{path}: {error}")
    return keep, keep_also


def content_errors(path, build, *args, **kwargs):
    """Call ``build(*args, **kwargs)``; a malformed array becomes a ReadError naming `path`."""
    try:
        return build(*args, **kwargs)
    except (InvalidMeshError, InvalidParameterError) as exc:
        raise ReadError(f"{path}: {exc}") from exc


def point_cloud(path, positions, columns, specs, notes):
    """The PointCloud of a text table: every other column a field (text columns as codes,
    said in `notes`), only the fields `specs` asks for, with its read notes."""
    fields = {}
    for name, values in columns.items():
        if values.dtype.kind == "U":
            values, labels = coded(values)
            notes.append(f"text column {name!r} stored as codes 0..{len(labels) - 1} for {', '.join(labels)}")
        fields[name] = values
    fields, _ = keep_fields(path, fields, specs)
    return attach(content_errors(path, PointCloud, positions, fields), notes)


def attach(data, notes):
    """Set ``data.read_notes`` to the list `notes` and return `data`."""
    setattr(data, NOTES_ATTRIBUTE, list(notes))
    return data


def frame_index(path, frame, count):
    """`frame` (None = 0; negative counts from the end) as an index in [0, count)."""
    if frame is None:
        return 0
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
        raise InvalidParameterError(f"frame = {frame!r}, expected an integer frame index")
    index = int(frame) + count if frame < 0 else int(frame)
    if not 0 <= index < count:
        raise ReadError(f"{path}: frame {frame} out of range; the file has {count} frame{'s' * (count != 1)} "
                        f"(0..{count - 1})")
    return index
