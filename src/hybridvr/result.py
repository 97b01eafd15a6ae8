"""RenderResult: the picture a render produced, its counters, and how to save it."""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import OutputError


#: Image file extensions RenderResult.save writes -> the Pillow format; ``.npy`` is the
#: float32 rgba array itself.
IMAGE_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF", ".tiff": "TIFF"}
OUTPUT_EXTENSIONS = (*IMAGE_FORMATS, ".npy")
#: JPEG quality (Pillow's default, 75, blurs thin features of volume renders).
JPEG_QUALITY = 95


def output_format(path, *, transparent=False):
    """The format :meth:`RenderResult.save` writes to `path`, from its extension (any
    case): ``"PNG"``, ``"JPEG"``, ``"TIFF"`` or ``"NPY"``. Call it before rendering to
    fail early.

    Raises
    ------
    OutputError
        For an extension not in :data:`OUTPUT_EXTENSIONS` (or none), naming those that
        are, and for ``transparent=True`` with JPEG, which has no alpha channel.

    Examples
    --------
    >>> output_format("frames/f_0001.PNG"), output_format("a.tiff", transparent=True)
    ('PNG', 'TIFF')
    >>> output_format("picture.bmp")
    Traceback (most recent call last):
    ...
    hybridvr.errors.OutputError: picture.bmp: unknown output extension .bmp; hybridvr writes .png, .jpg, .jpeg, .tif, .tiff, .npy
    """
    suffix = Path(path).suffix
    fmt = "NPY" if suffix.lower() == ".npy" else IMAGE_FORMATS.get(suffix.lower())
    if fmt is None:
        shown = f"unknown output extension {suffix}" if suffix else "no file extension"
        raise OutputError(f"{path}: {shown}; hybridvr writes {', '.join(OUTPUT_EXTENSIONS)}")
    if transparent and fmt == "JPEG":
        raise OutputError(f"{path}: JPEG has no alpha channel for a transparent background; use .png or .tif")
    return fmt


def encode_image(array, fmt):
    """The bytes of the (H, W, 3) RGB or (H, W, 4) RGBA uint8 `array` as an image file
    of Pillow format `fmt` (``"PNG"``, ``"JPEG"`` or ``"TIFF"``)."""
    from PIL import Image

    buffer = io.BytesIO()
    options = {"quality": JPEG_QUALITY} if fmt == "JPEG" else {}
    Image.fromarray(np.ascontiguousarray(array)).save(buffer, format=fmt, **options)
    return buffer.getvalue()


def check_output_path(path, *, overwrite=True):
    """Fail early (before a long render) when `path` cannot be written.

    Raises
    ------
    OutputError
        If the folder does not exist or is not writable, or the file exists and
        `overwrite` is False.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{path}: folder {folder} is not writable")
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, expected a file name")
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: file exists (refusing to overwrite)")
    return path


def _default_file_mode():
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def write_atomically(path, data: bytes, *, overwrite=True):
    """Write `data` to `path` through a temporary file and a rename, so a crash never
    leaves a half-written file and an existing file is replaced only on success. With
    ``overwrite=False`` an existing file is never touched (OutputError), also when it
    appears while writing: the file is linked into place, which fails if it exists."""
    path = check_output_path(path, overwrite=overwrite)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        os.chmod(tmp, _default_file_mode())
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise OutputError(f"{path}: file exists (refusing to overwrite)") from None
            os.unlink(tmp)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class RenderResult:
    """One rendered frame.

    Attributes
    ----------
    rgba : (H, W, 4) float32 ndarray
        Colour (not premultiplied) and accumulated opacity, before the background.
    stats : dict
        Work counters (DESIGN "Stats"; `samples_nan` and `values_inf`: docs/architecture.md).
    background : (3,) float64 ndarray
    background_image : (H, W, 3) ndarray or None
    frame : ViewFrame
        The view actually used (camera, near/far, image size).
    lines : (H, W) bool ndarray or None
        Where `background_image` holds opaque lines (``render(outline=)``): they stay
        under the volume in :meth:`rgba8`, the transparent picture, too.
    """

    def __init__(self, rgba, stats, *, background, background_image=None, frame=None, camera=None, lines=None):
        self.rgba = rgba
        self.stats = stats
        self.background = np.asarray(background, dtype=np.float64)
        self.background_image = background_image
        self.frame = frame
        self.camera = camera
        self.lines = lines

    def image(self):
        """(H, W, 3) uint8 RGB: the volume over the background, no gamma.

        ``round(clip(C + (1 - A) * background, 0, 1) * 255)`` with C the premultiplied colour.
        """
        rgb = self.rgba[..., :3].astype(np.float64)
        alpha = self.rgba[..., 3:4].astype(np.float64)
        under = self.background_image if self.background_image is not None else self.background
        composed = rgb * alpha + (1.0 - alpha) * np.asarray(under, dtype=np.float64)
        return np.round(np.clip(composed, 0.0, 1.0) * 255.0).astype(np.uint8)

    def rgba8(self):
        """(H, W, 4) uint8 of the volume alone (straight alpha), for transparent PNGs;
        with `lines`, of the volume over them (they are opaque)."""
        rgba = self.rgba
        if self.lines is not None and self.lines.any():
            alpha = rgba[..., 3:4].astype(np.float64)
            line = self.lines[..., None]
            under = np.where(line, self.background_image, 0.0)
            out_alpha = np.where(line, 1.0, alpha)
            with np.errstate(invalid="ignore", divide="ignore"):
                color = np.where(out_alpha > 0, (rgba[..., :3] * alpha + (1.0 - alpha) * under) / out_alpha, 0.0)
            rgba = np.concatenate([color, out_alpha], axis=-1)
        return np.round(np.clip(rgba, 0.0, 1.0) * 255.0).astype(np.uint8)

    def png_bytes(self, *, transparent=False):
        return encode_image(self.rgba8() if transparent else self.image(), "PNG")

    def save(self, path, *, transparent=False, overwrite=True):
        """Write the picture in the format of the extension (:func:`output_format`):
        ``.png``, ``.tif``/``.tiff`` (RGB, or RGBA with ``transparent=True``),
        ``.jpg``/``.jpeg`` (RGB, quality 95), or ``.npy`` (the float32 rgba array);
        atomically (temporary file + rename). With ``overwrite=False`` an existing file
        is an OutputError and stays as it was.

        Raises
        ------
        OutputError
            For an extension not listed above (or none), before anything is written;
            for a folder that does not exist or is not writable.
        """
        path = Path(path)
        fmt = output_format(path, transparent=transparent)
        if fmt == "NPY":
            buffer = io.BytesIO()
            np.save(buffer, self.rgba)
            data = buffer.getvalue()
        else:
            data = encode_image(self.rgba8() if transparent else self.image(), fmt)
        write_atomically(path, data, overwrite=overwrite)
        return path

    def _repr_png_(self):
        return self.png_bytes()

    def __repr__(self):
        h, w = self.rgba.shape[:2]
        seconds = self.stats.get("seconds", {}).get("total", 0.0)
        return f"RenderResult({w}x{h}, {seconds:.3f} s)"
