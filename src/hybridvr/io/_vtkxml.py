"""Checks of the sizes a VTK XML data file declares, made before VTK reads it.

VTK's XML readers allocate what a file declares (a piece's point and cell counts, the
sizes in the header of each binary or compressed array) and, when that allocation
cannot be made, end the whole process with ``std::bad_alloc`` instead of reporting an
error. A damaged header is therefore caught here first, as a ReadError naming the file.
Cell offsets, whose last value sizes the connectivity VTK allocates, are checked when
written as text; in binary arrays they are VTK's to check.
"""

from __future__ import annotations

import base64
import binascii
import mmap
import os
import re
import struct

from ..errors import ReadError

#: Bytes per value of the VTK XML array types.
TYPE_SIZES = {"Int8": 1, "UInt8": 1, "Int16": 2, "UInt16": 2, "Int32": 4, "UInt32": 4, "Int64": 8, "UInt64": 8,
              "Float32": 4, "Float64": 8, "Char": 1, "Bit": 1, "String": 1, "IdType": 8}
#: Largest ratio of declared array bytes to file bytes taken for compressed files
#: (zlib's own limit is about 1032:1, LZ4's 255:1; LZMA packs long runs tighter).
MAX_RATIO = 1 << 16
#: ... and for uncompressed ones (an ASCII value of 8 bytes is at least "0 ").
MAX_RATIO_PLAIN = 8
#: Largest count a header may declare.
MAX_COUNT = 1 << 40

_TAG = re.compile(rb"<(Piece|DataArray|AppendedData)\b([^>]*)>")
_ATTRIBUTE = re.compile(rb'(\w+)\s*=\s*"([^"]*)"')
_COUNTS = ("NumberOfPoints", "NumberOfCells", "NumberOfVerts", "NumberOfLines", "NumberOfStrips", "NumberOfPolys")


def _memory():
    """Physical memory in bytes (None where the system does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _attributes(raw):
    return {k.decode(): v.decode("utf-8", "replace") for k, v in _ATTRIBUTE.findall(raw)}


def _count(path, tag, name, text):
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_COUNT:
        raise ReadError(f"{path}: <{tag} {name}=\"{text}\">, expected a count from 0 to {MAX_COUNT}")
    return value


def _piece_tuples(path, attributes):
    """The most values an array of this piece can have: its largest count."""
    counts = [_count(path, "Piece", name, attributes[name]) for name in _COUNTS if name in attributes]
    if "Extent" in attributes:
        try:
            lo, hi = (list(map(int, attributes["Extent"].split()))[i::2] for i in (0, 1))
        except ValueError:
            lo = hi = []
        if len(lo) != 3 or len(hi) != 3 or any(h < l - 1 for l, h in zip(lo, hi)):
            raise ReadError(f"{path}: <Piece Extent=\"{attributes['Extent']}\">, expected 6 integers lo hi per axis")
        nodes = 1
        for l, h in zip(lo, hi):
            nodes *= h - l + 1
        counts.append(_count(path, "Piece", "Extent", str(nodes)))
    return max(counts, default=0)


def _header_words(path, view, at, words, word, encoded):
    """The first `words` header words of a binary array starting at byte `at`."""
    size = words * word
    try:
        if encoded:  # base64: the header is encoded on its own, from a 3-byte boundary
            chars = 4 * -(-size // 3)
            raw = base64.b64decode(bytes(view[at:at + chars]) + b"==", validate=False)[:size]
        else:
            raw = bytes(view[at:at + size])
    except (binascii.Error, ValueError):
        raw = b""
    if len(raw) < size:
        raise ReadError(f"{path}: damaged: a binary array's header at byte {at} is cut short or not base64")
    return struct.unpack(f"<{words}{'Q' if word == 8 else 'I'}", raw)


def _check_array(path, view, at, word, compressed, encoded, limit):
    """Raise ReadError unless the binary array at byte `at` declares sizes that fit."""
    left = len(view) - at
    if left <= 0:
        raise ReadError(f"{path}: damaged: a binary array starts at byte {at}, past the end of the file")
    if not compressed:
        (nbytes,) = _header_words(path, view, at, 1, word, encoded)
        if nbytes > (left * 3 // 4 if encoded else left):
            raise ReadError(f"{path}: damaged: a binary array declares {nbytes} bytes, more than the file has left")
        return
    blocks, block_size, last = _header_words(path, view, at, 3, word, encoded)
    total = (blocks - 1) * block_size + (last or block_size) if blocks else 0
    if blocks * word > left or last > block_size or max(block_size, total) > limit:
        raise ReadError(f"{path}: damaged: a compressed array's header declares {blocks} blocks of {block_size} "
                        f"bytes, which the file of {len(view)} bytes cannot hold")


def _check_ascii_offsets(path, view, start, limit):
    """Cell offsets written as text: the last one sizes the connectivity VTK allocates."""
    end = view.find(b"</DataArray>", start)
    end = len(view) if end < 0 else end
    tokens = bytes(view[max(start, end - 64):end]).split()  # the last offset is the one VTK allocates by
    try:
        last = abs(float(tokens[-1])) if tokens else 0.0
    except ValueError:
        return  # not a number: VTK's reader says so
    if last * 8 > limit:
        raise ReadError(f"{path}: damaged: a cell offset of {last:.0f} is more than the file can hold")


def check_sizes(path):
    """Raise ReadError naming `path` when its header declares arrays too large for the
    file or for memory, or binary arrays whose headers do not fit in the file."""
    with open(path, "rb") as stream:
        if os.fstat(stream.fileno()).st_size == 0:
            return
        with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as view:
            _check_view(path, view)


def _check_view(path, view):
    head = bytes(view[:4096])
    found = re.search(rb"<VTKFile\b([^>]*)>", head)
    attributes = _attributes(found.group(1)) if found else {}
    word = 8 if attributes.get("header_type") == "UInt64" else 4
    compressed = bool(attributes.get("compressor"))
    memory = _memory()
    capacity = len(view) * (MAX_RATIO if compressed else MAX_RATIO_PLAIN)
    limit = min(capacity, memory // 2) if memory else capacity
    tuples, declared, appended = 0, 0, []
    for match in _TAG.finditer(view):
        tag, values = match.group(1).decode(), _attributes(match.group(2))
        if tag == "AppendedData":
            body = view.find(b"_", match.end())
            if body < 0:
                raise ReadError(f"{path}: damaged: <AppendedData> without its '_' marker")
            encoded = values.get("encoding", "base64") == "base64"
            for offset in appended:
                _check_array(path, view, body + 1 + offset, word, compressed, encoded, limit)
            break  # the rest is binary data
        if tag == "Piece":
            tuples = _piece_tuples(path, values)
            continue
        components = _count(path, "DataArray", "NumberOfComponents", values.get("NumberOfComponents", "1"))
        declared += tuples * max(components, 1) * TYPE_SIZES.get(values.get("type"), 8)
        if declared > limit:
            raise ReadError(f"{path}: damaged: its header declares arrays of {declared} bytes, more than the file "
                            f"({len(view)} bytes) can hold or memory allows")
        if values.get("format") == "appended":
            appended.append(_count(path, "DataArray", "offset", values.get("offset", "0")))
        elif values.get("Name") == "offsets" and values.get("format", "ascii") == "ascii":
            _check_ascii_offsets(path, view, match.end(), limit)
        elif values.get("format") == "binary":
            start = match.end()
            while start < len(view) and view[start:start + 1].isspace():
                start += 1
            _check_array(path, view, start, word, compressed, True, limit)
