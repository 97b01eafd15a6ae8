"""Exceptions raised by hybridvr.

Every error the library raises on bad input derives from :class:`HybridVRError`
(and from :class:`ValueError` where the problem is a bad value), and its message
follows the pattern ``where: what[index] = value, expected rule``, e.g.::

    cells['tetra'][1042, 3] = 9001, but there are only 800 points

The offending values are kept as attributes so programs can inspect them.
"""

from __future__ import annotations


class HybridVRError(Exception):
    """Base class of every error raised by hybridvr."""


class InvalidMeshError(HybridVRError, ValueError):
    """A data set (mesh, grid or point cloud) is malformed.

    Attributes
    ----------
    array : str or None
        Name of the offending array, e.g. ``"points"`` or ``"cells['tetra']"``.
    index : int, tuple or None
        First bad index in that array.
    value : object
        The bad value found there.
    """

    def __init__(self, message, *, array=None, index=None, value=None):
        super().__init__(message)
        self.array = array
        self.index = index
        self.value = value


class InvalidCameraError(HybridVRError, ValueError):
    """A camera is degenerate or has an out-of-range parameter."""


class InvalidTransferFunctionError(HybridVRError, ValueError):
    """Transfer-function control points are unsorted, out of [0, 1] or malformed."""


class InvalidParameterError(HybridVRError, ValueError):
    """A parameter of :func:`hybridvr.render` (or the CLI) is out of range."""


class FieldError(HybridVRError, ValueError):
    """A requested field is missing, has the wrong length, or has no finite value."""


class ReadError(HybridVRError, ValueError):
    """A file cannot be read or its content does not match its format."""


class MissingDependencyError(HybridVRError, ImportError):
    """An optional package that reading a format needs is not installed.

    The message names the package and the extra that installs it, e.g.
    ``pip install "hybridvr[io]"``.
    """


class OutputError(HybridVRError, OSError):
    """An output file cannot be written (missing folder, no permission, refusal to overwrite)."""


class TransferFunctionWarning(UserWarning):
    """The transfer function misses the data: its range or opacity points lie outside the
    field's range, or its opacity is 0 (or 1) over all of it. A warning, not an error:
    the picture is made, but it is likely not the one meant."""


class RenderCancelled(HybridVRError):
    """A render was cancelled on request (``hybridvr._core.request_cancel()``), e.g. by an
    interactive viewer whose newer event made the frame in progress stale."""
