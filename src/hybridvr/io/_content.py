"""What a file holds, from its first bytes: for the error a reader raises when the content
does not match the extension, which names what the content is and the format that reads it.
"""

from __future__ import annotations

import re
import zlib

from ..errors import ReadError

#: VTK XML ``<VTKFile type=...>`` -> the hybridvr format (and extension) that reads it.
VTK_XML_FORMATS = {"ImageData": "vti", "RectilinearGrid": "vtr", "StructuredGrid": "vts", "PolyData": "vtp",
                   "UnstructuredGrid": "vtu", "PImageData": "pvti", "PRectilinearGrid": "pvtr",
                   "PStructuredGrid": "pvts", "PUnstructuredGrid": "pvtu", "vtkMultiBlockDataSet": "vtm",
                   "Collection": "pvd"}

_GZIP_MAGIC = b"\x1f\x8b"
_VTK_TYPE = re.compile(rb'<VTKFile\b[^>]*?\stype\s*=\s*"(\w+)"')
#: (test of (the first bytes, the same without a leading BOM or white space), what they
#: are, the format that reads them); the first that matches wins.
_SIGNATURES = (
    (lambda b, t: t.startswith(b"# vtk DataFile Version"), "a legacy VTK file ('# vtk DataFile Version')", "vtk"),
    (lambda b, t: t.startswith((b"$MeshFormat", b"$Comments")), "a Gmsh mesh ($MeshFormat)", "gmsh"),
    (lambda b, t: t.startswith(b"<Xdmf") or t.startswith(b"<?xml") and b"<Xdmf" in t, "an XDMF file (<Xdmf>)", "xdmf"),
    (lambda b, t: t.startswith(b"ITEM: TIMESTEP"), "a LAMMPS dump (ITEM: TIMESTEP)", "lammps"),
    (lambda b, t: b.startswith((b"CDF\x01", b"CDF\x02", b"CDF\x05")), "a netCDF file (Exodus II is netCDF)", "exodus"),
    (lambda b, t: b.startswith(b"\x89HDF\r\n\x1a\n"), "an HDF5 file", "hdf5"),
    (lambda b, t: b.startswith(b"\x93NUMPY"), "a NumPy .npy array", "npy"),
    (lambda b, t: b.startswith((b"PK\x03\x04", b"PK\x05\x06")), "a zip archive (as .npz files are)", "npz"),
    (lambda b, t: b[344:348] in (b"n+1\x00", b"ni1\x00") or b[4:12] == b"n+2\x00\r\n\x1a\n", "a NIfTI image", "nifti"),
    (lambda b, t: b.startswith(b"\x89PNG"), "a PNG image", None),
    (lambda b, t: b.startswith(b"\xff\xd8\xff"), "a JPEG image", None),
)


def vtk_xml_type(head):
    """The ``type`` attribute of the ``<VTKFile>`` element at the start of `head` (not
    ``header_type``), or None when `head` is not VTK XML.

    Examples
    --------
    >>> vtk_xml_type(b'<VTKFile header_type="UInt32" type="ImageData">')
    'ImageData'
    """
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    found = _VTK_TYPE.search(text) if text.startswith((b"<?xml", b"<VTKFile")) else None
    return found.group(1).decode() if found else None


def describe(head):
    """(what the bytes `head` are, in words; the format that reads them, or None).

    Examples
    --------
    >>> describe(b'<?xml version="1.0"?>\\n<VTKFile type="ImageData" header_type="UInt32">')
    ('a VTK XML ImageData file (<VTKFile type="ImageData">)', 'vti')
    >>> describe(b"\\x1f\\x8b\\x08\\x00")[0]
    'gzip-compressed data'
    """
    if head.startswith(_GZIP_MAGIC):
        try:
            inner = zlib.decompressobj(16 + zlib.MAX_WBITS).decompress(head)
        except zlib.error:
            inner = b""
        what, fmt = describe(inner) if inner else (None, None)
        return ("gzip-compressed data" + (f" ({what} inside)" if fmt else ""), fmt)
    kind = vtk_xml_type(head)
    if kind:
        return f'a VTK XML {kind} file (<VTKFile type="{kind}">)', VTK_XML_FORMATS.get(kind)
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    for test, what, fmt in _SIGNATURES:
        if test(head, text):
            return what, fmt
    if not text:
        return "empty", None
    start = text[:24]
    if b"\x00" in head[:512] or any(b > 127 for b in start):
        return f"binary data starting with {start!r}", None
    return f"text starting with {start.decode('ascii', 'replace')!r}", None


def mismatch(path, head, expected, reading=None):
    """The ReadError for a file whose content `head` is not `expected` (words, such as
    "an HDF5 file"): it names what the content is and how to read it (``format=``, the
    CLI's ``--format``).

    `reading` is the format being read (a suggestion to read the file as that same
    format would not help).
    """
    from . import FORMATS

    what, fmt = describe(head)
    message = f"{path}: not {expected}: the content is {what}"
    if head.startswith(_GZIP_MAGIC):
        gz = fmt and FORMATS[fmt].gzip
        hint = f"name it *{FORMATS[fmt].extensions[0]}.gz" if gz else "decompress it (gunzip)"
        return ReadError(f"{message}; compressed files are read when their name ends in .gz: {hint}")
    if fmt and fmt != reading:
        return ReadError(f"{message}; read it with --format {fmt} (format={fmt!r}), or rename it to "
                         f"{FORMATS[fmt].extensions[0]}")
    return ReadError(message)
