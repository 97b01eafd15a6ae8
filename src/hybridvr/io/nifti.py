"""NIfTI images (``.nii``, ``.nii.gz``; NIfTI-1 and NIfTI-2) through nibabel.

A 3-D image is a node field of a grid: each voxel's value sits at the voxel's centre
(as ParaView and 3D Slicer show NIfTI images), placed in world (scanner) coordinates
by the image's affine (nibabel's choice: the sform, else the qform, else one from the
voxel sizes).

- An axis-aligned affine (each voxel axis along one world axis) gives a uniform
  :class:`~hybridvr.RectilinearGrid`: spacing and origin from the affine (its steps
  are the header's voxel sizes, ``pixdim``, for images nibabel or scanners wrote; a
  note says when they differ). Voxel axes that run against their world axis
  (radiological ``-x``, say) are reversed, and axes that are permuted (a sagittal
  acquisition) are transposed, so the grid's x, y, z increase; the field is still a
  view of the file, and a note says what was done.
- An affine that rotates or shears the voxel axes gives a
  :class:`~hybridvr.CurvilinearGrid` of the voxel centres' world coordinates (a note).
- A 4-D image is a series of volumes: ``frame=`` picks one (default 0; negative counts
  from the end). A 5-D image (``nx, ny, nz, nt, k``, the NIfTI layout of vector
  images) is a vector field of k <= 16 components.
- ``scl_slope`` / ``scl_inter`` are applied as nibabel's ``dataobj`` applies them (a
  note gives them and the value type); integer images without scaling are converted to
  float64 in memory by the grid (a note).

Uncompressed ``.nii`` files are memory-mapped: the grid's field is a view of the file
(scaled images: of the block a rank asks for, scaled when read), so a block of it reads
only its own pages. A ``.nii.gz`` file is decompressed up to the end of the part read.
Requires nibabel (``pip install "hybridvr[medical]"``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..curvilinear import CurvilinearGrid
from ..errors import HybridVRError, ReadError
from ..rectilinear import RectilinearGrid, block_ranges
from . import _common, arrays
from ._content import mismatch
from ._optional import require

__all__ = ["read_nifti", "read_nifti_pieces"]

#: Largest relative off-axis term of the affine still read as axis-aligned (dropped, with a note).
AXIS_TOLERANCE = 1e-6

_NIFTI1_MAGIC = b"n+1\x00"
_NIFTI2_MAGIC = b"n+2\x00\r\n\x1a\n"


def _check_header(path):
    """1 or 2, the NIfTI version of `path`'s single-file header; else ReadError."""
    head = _common.head(path, 540)
    size = {int.from_bytes(head[:4], order) for order in ("little", "big")} if len(head) >= 4 else set()
    if 348 in size and head[344:348] == _NIFTI1_MAGIC:
        return 1
    if 540 in size and head[4:12] == _NIFTI2_MAGIC:
        return 2
    if 348 in size and head[344:348] == b"ni1\x00":
        raise ReadError(f"{path}: the header of a NIfTI-1 .hdr/.img pair (magic b'ni1\\x00'); hybridvr reads "
                        "single-file images (.nii, .nii.gz): convert it, e.g. nibabel.save(nibabel.load(hdr), "
                        "'image.nii')")
    raise mismatch(path, head, "a NIfTI-1 or NIfTI-2 file", reading="nifti")


def _field_name(path, field):
    """`field` (a str) names the image's field; a list of names (as the CLI passes) must
    ask for the default name, the file's name without ``.nii`` / ``.nii.gz``."""
    if isinstance(field, str):
        return arrays._field_name(path, field)
    name = Path(path).name
    for suffix in (".gz", ".nii"):
        name = name[:-len(suffix)] if name.lower().endswith(suffix) else name
    name = name or "values"
    _common.keep_fields(path, {name: None}, _common.wanted_fields(field))  # FieldError naming the file's field
    return name


class _Image:
    """What to read from a NIfTI file, from its header alone (no voxel read).

    Attributes: ``proxy`` (nibabel's dataobj), ``tail`` (the frame / component part
    of a slicer), ``dims`` (nodes along the grid's axes), ``perm`` / ``steps`` (the
    voxel axis of each world axis and its signed step; None when oblique), ``affine``.
    """

    def __init__(self, path, image, frame, notes):
        self.path, self.proxy, self.notes = path, image.dataobj, notes
        shape, dtype = tuple(int(n) for n in image.shape), image.get_data_dtype()
        if dtype.kind not in "biuf":
            raise ReadError(f"{path}: voxel type {dtype}, expected real numbers (RGB and complex images are not "
                            "volumes hybridvr renders)")
        if len(shape) not in (3, 4, 5) or min(shape[:3]) < 2:
            raise ReadError(f"{path}: image of shape {shape}; expected a volume of at least 2 voxels along each of "
                            "its 3 axes (3-D, 4-D: a series of volumes, 5-D: vectors)")
        frames = shape[3] if len(shape) > 3 else 1
        index = _common.frame_index(path, frame, frames)
        self.tail = () if len(shape) == 3 else (index,) if len(shape) == 4 else (index, slice(None))
        if frames > 1:
            step, unit = float(image.header.get_zooms()[3]), image.header.get_xyzt_units()[1]
            when = f" (t = {index * step:g} {unit})" if step > 0 and unit != "unknown" else ""
            notes.append(f"frame {index} of {frames}{when}")
        if len(shape) == 5:
            if not 1 <= shape[4] <= arrays.MAX_COMPONENTS:
                raise ReadError(f"{path}: 5-D image of shape {shape} has {shape[4]} components per voxel; a vector "
                                f"field has 1..{arrays.MAX_COMPONENTS}")
            notes.append(f"5-D image (intent {image.header.get_intent()[0]}): {shape[4]} components per voxel, "
                         "read as a vector field")
        self.compressed = _common.is_gzip(path)
        if not self.compressed:
            need = self.proxy.offset + int(np.prod(shape)) * dtype.itemsize
            have = Path(path).stat().st_size
            if have < need:
                raise ReadError(f"{path}: {have} bytes, but the header's {' x '.join(map(str, shape))} {dtype} image "
                                f"from byte {self.proxy.offset} needs {need}: the file is cut short")
        self.shape, self.dtype = shape, dtype
        self.scaled = not (self.proxy.slope == 1 and self.proxy.inter == 0)
        self._place(image)

    def _place(self, image):
        path, notes = self.path, self.notes
        affine = np.asarray(image.affine, dtype=np.float64)
        if affine.shape != (4, 4) or not np.isfinite(affine).all() or abs(np.linalg.det(affine[:3, :3])) == 0:
            raise ReadError(f"{path}: affine {np.round(affine, 6).tolist()} is not an invertible map of the "
                            "voxels to world coordinates")
        header = image.header
        sform, qform = int(header.get_sform(coded=True)[1]), int(header.get_qform(coded=True)[1])
        unit = header.get_xyzt_units()[0]
        unit = "" if unit == "unknown" else f", in {unit}"
        if sform > 0:
            notes.append(f"world coordinates from the sform ({header.get_value_label('sform_code')}){unit}")
        elif qform > 0:
            notes.append(f"world coordinates from the qform ({header.get_value_label('qform_code')}){unit}")
        else:
            notes.append(f"no sform or qform: world coordinates from nibabel's default affine (voxel sizes, "
                         f"centred, x reversed){unit}")
        self.affine = affine
        matrix = affine[:3, :3]
        big = np.abs(matrix) > AXIS_TOLERANCE * np.abs(matrix).max(axis=0)
        if (big.sum(axis=0) != 1).any() or (big.sum(axis=1) != 1).any():
            self.perm = self.steps = None
            self.dims = self.shape[:3]
            notes.append("the affine rotates or shears the voxel axes: read as a CurvilinearGrid of the voxel "
                         "centres' world coordinates")
            return
        self.perm = [int(np.flatnonzero(big[w])[0]) for w in range(3)]  # the voxel axis along world axis w
        self.steps = [float(matrix[w, self.perm[w]]) for w in range(3)]
        self.dims = tuple(self.shape[d] for d in self.perm)
        if (~big).any() and np.abs(matrix[~big]).max() > 0:
            notes.append(f"off-axis affine terms up to {np.abs(matrix[~big]).max():.3g} (below {AXIS_TOLERANCE:g} "
                         "of the voxel size) ignored")
        if self.perm != [0, 1, 2]:
            along = ", ".join("xyz"[self.perm.index(d)] for d in range(3))
            notes.append(f"voxel axes i, j, k lie along world {along}: transposed so the grid's axes are x, y, z")
        for w, (d, step) in enumerate(zip(self.perm, self.steps)):
            if step < 0:
                notes.append(f"voxel axis {'ijk'[d]} runs towards -{'xyz'[w]} (affine step {step:g}): reversed "
                             f"so that {'xyz'[w]} increases")
        zooms = [float(z) for z in header.get_zooms()[:3]]
        spacing = [abs(self.steps[self.perm.index(d)]) for d in range(3)]
        if not np.allclose(zooms, spacing, rtol=1e-5, atol=0):
            notes.append(f"voxel sizes from the affine, {tuple(spacing)} (i, j, k); the header's pixdim says "
                         f"{tuple(zooms)}")

    @property
    def rectilinear(self):
        return self.perm is not None

    def _values(self, voxels):
        """The scaled values at `voxels` (3 slices in voxel axes), frame chosen."""
        slicer = tuple(voxels) + self.tail
        if self.compressed:
            return self.proxy[slicer]  # nibabel decompresses up to the block's end and scales
        values = self.proxy.get_unscaled()[slicer]  # a view of the memory map: nothing read yet
        if self.scaled:  # as nibabel's ArrayProxy scales (reads only these pages)
            from nibabel.volumeutils import apply_read_scaling
            values = apply_read_scaling(values, np.asanyarray(self.proxy.slope), np.asanyarray(self.proxy.inter))
        return values

    def value_note(self, values):
        if self.scaled:
            return f"values scaled as nibabel does: stored {self.dtype} x scl_slope {self.proxy.slope:g} + " \
                   f"scl_inter {self.proxy.inter:g}, as {values.dtype}"
        if values.dtype.kind != "f":
            return f"{values.dtype} values are converted to float64 in memory"
        return None

    def grid(self, name, lo=None, hi=None):
        """The grid of the cells [lo, hi) (the grid's axes; default: all) and their nodes."""
        lo = (0, 0, 0) if lo is None else lo
        hi = tuple(n - 1 for n in self.dims) if hi is None else hi
        if not self.rectilinear:
            return self._curvilinear(name, lo, hi)
        voxels = [None] * 3
        for w, d in enumerate(self.perm):
            n = self.shape[d]
            voxels[d] = slice(n - 1 - hi[w], n - lo[w]) if self.steps[w] < 0 else slice(lo[w], hi[w] + 1)
        values = self._values(voxels)
        note = self.value_note(values)
        flips = tuple(slice(None, None, -1) if self.steps[self.perm.index(d)] < 0 else slice(None) for d in range(3))
        values = values[flips].transpose(self.perm + list(range(3, values.ndim)))
        origin = [self.affine[w, 3] + min(step, 0.0) * (self.dims[w] - 1) for w, step in enumerate(self.steps)]
        axes = RectilinearGrid.uniform(np.array(self.dims), origin=origin,
                                       spacing=[abs(s) for s in self.steps]).axes
        axes = [a[l:h + 1] for a, l, h in zip(axes, lo, hi)]
        return RectilinearGrid(*axes, point_data={name: values}), note

    def _curvilinear(self, name, lo, hi):
        voxels = [slice(l, h + 1) for l, h in zip(lo, hi)]
        values = self._values(voxels)
        i, j, k = (np.arange(s.start, s.stop, dtype=np.float64) for s in voxels)
        m, t = self.affine[:3, :3], self.affine[:3, 3]
        points = (t + i[:, None, None, None] * m[:, 0] + j[None, :, None, None] * m[:, 1]
                  + k[None, None, :, None] * m[:, 2])  # one formula per node: a block's nodes equal the whole's
        return _common.content_errors(self.path, CurvilinearGrid, points, {name: values}), self.value_note(values)


def _open(path, frame, notes):
    nib = require("nibabel", "NIfTI files")
    path = Path(path)
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    version = _check_header(path)
    try:  # the class of the header found (nibabel.load would go by the extension)
        from nibabel.fileholders import FileHolder
        image = (nib.Nifti1Image if version == 1 else nib.Nifti2Image).from_file_map(
            {"image": FileHolder(filename=str(path))}, mmap="r")
        return _Image(path, image, frame, notes)
    except HybridVRError:
        raise
    except Exception as exc:  # nibabel on a damaged header: ImageFileError, HeaderDataError, EOFError, ...
        raise ReadError(f"{path}: not a readable NIfTI file, damaged or cut short ({type(exc).__name__}: {exc})") \
            from None


def _read(image, name, lo=None, hi=None):
    try:
        grid, note = image.grid(name, lo, hi)
    except HybridVRError:
        raise
    except Exception as exc:  # a .nii.gz cut short or damaged: EOFError, zlib.error, OSError ...
        raise ReadError(f"{image.path}: the voxels cannot be read, damaged or cut short "
                        f"({type(exc).__name__}: {exc})") from None
    return grid, note


def read_nifti(path, *, field=None, frame=None):
    """Read a NIfTI image as a grid of node values (voxel centres) in world coordinates.

    Parameters
    ----------
    path : path-like
        A ``.nii`` or ``.nii.gz`` file (NIfTI-1 or NIfTI-2, one file).
    field : str or list of str, optional
        The field's name (default: the file's name without ``.nii`` / ``.nii.gz``); a
        list of names keeps the default name, and must ask for it (``"head:x"`` asks
        for ``head``).
    frame : int, optional
        The volume of a 4-D (or 5-D) image, default 0; negative counts from the end.

    Returns
    -------
    RectilinearGrid or CurvilinearGrid
        Uniform and increasing along x, y, z for an axis-aligned affine (its field a
        view of an uncompressed file, unless scaled); curvilinear for an oblique one.
        ``read_notes`` say where the coordinates come from and what was reversed,
        transposed, scaled or converted.

    Raises
    ------
    ReadError
        Naming the file: not a NIfTI file, a damaged or cut-short one, a frame out of
        range (with the count), an image that is not a volume (2-D, RGB, complex).
    FieldError
        A list `field` that does not ask for the image's one field.
    MissingDependencyError
        If nibabel is not installed.

    Examples
    --------
    >>> import nibabel, numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "head.nii")
    >>> affine = np.diag([-2.0, 2.0, 3.0, 1.0]); affine[:3, 3] = [10.0, -4.0, 0.0]
    >>> nibabel.save(nibabel.Nifti1Image(np.arange(24, dtype=np.float32).reshape(2, 3, 4), affine), path)
    >>> grid = read_nifti(path)
    >>> grid.bounds, grid.point_data["head"][0, 0, 0]
    ((8.0, 10.0, -4.0, 0.0, 0.0, 9.0), np.float32(12.0))
    >>> grid.read_notes[1]
    'voxel axis i runs towards -x (affine step -2): reversed so that x increases'
    """
    notes = []
    image = _open(path, frame, notes)
    grid, note = _read(image, _field_name(path, field))
    return _common.attach(grid, notes + [note] * (note is not None))


def read_nifti_pieces(path, size, ranks, *, field=None, frame=None):
    """The pieces ``read_nifti(path).split(size)`` gives for `ranks`, each read alone.

    A rectilinear image's piece is the rank's block of ``RectilinearGrid.split(size)``
    (:func:`~hybridvr.rectilinear.block_ranges`): a view of the memory-mapped file, or,
    for a scaled or compressed image, that block read and scaled. A curvilinear
    (oblique) image's piece is the rank's slab of ``CurvilinearGrid.split(size)``.

    Returns
    -------
    list or None
        One piece per rank, with ``read_notes`` saying which block it holds and the
        bytes read for it; None for an oblique image with more ranks than voxel layers
        (its pieces are not grids: read it whole and split it).

    Examples
    --------
    >>> import nibabel, numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "ct.nii")
    >>> nibabel.save(nibabel.Nifti1Image(np.zeros((9, 5, 5), np.int16), np.eye(4)), path)
    >>> [p.dims for p in read_nifti_pieces(path, 2, [0, 1])]
    [(5, 5, 5), (5, 5, 5)]
    >>> read_nifti_pieces(path, 2, [1])[0].read_notes[-1]
    'memory-mapped block x 4:9, y 0:5, z 0:5 (nodes): 250 bytes of 450 (55.6%) of the volume'
    """
    from .hdf5 import bytes_read

    pieces = []
    for rank in ranks:
        notes = []
        image = _open(path, frame, notes)
        if image.rectilinear:
            lo, hi = block_ranges(image.dims, size)[rank]
        else:
            ni = image.dims[0]
            if isinstance(size, (int, np.integer)) and not isinstance(size, bool) and ni - 1 < size:
                return None
            cells = int(np.prod([n - 1 for n in image.dims]))
            if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 1 <= size <= cells:
                block_ranges(image.dims, size)  # the error split(size) raises
            bounds = np.linspace(0, ni - 1, int(size) + 1).astype(np.int64)  # exactly CurvilinearGrid.split's
            lo, hi = (int(bounds[rank]), 0, 0), (int(bounds[rank + 1]), *(n - 1 for n in image.dims[1:]))
        before = bytes_read()
        piece, note = _read(image, _field_name(path, field), lo, hi)
        after = bytes_read()
        notes += [note] * (note is not None)
        nodes = [h + 1 - l for l, h in zip(lo, hi)]
        per_node = image.dtype.itemsize * (image.shape[4] if len(image.shape) == 5 else 1)
        got, whole = int(np.prod(nodes)) * per_node, int(np.prod(image.dims)) * per_node
        axes = "xyz" if image.rectilinear else "ijk"
        block = ", ".join(f"{a} {l}:{h + 1}" for a, l, h in zip(axes, lo, hi))
        what = "read" if image.compressed else "memory-mapped" if not image.scaled else "scaled the memory-mapped"
        notes.append(f"{what} block {block} (nodes): {got:,} bytes of {whole:,} ({100 * got / whole:.1f}%) of the "
                     "volume")
        if image.compressed and before is not None and after is not None:
            notes.append(f"{after - before:,} bytes of the compressed file read for it")
        pieces.append(_common.attach(piece, notes))
    return pieces
