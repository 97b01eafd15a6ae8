"""Optional packages the readers need, imported on first use."""

from __future__ import annotations

import importlib

from ..errors import MissingDependencyError

#: package -> the extra of hybridvr that installs it
EXTRAS = {"meshio": "io", "h5py": "io", "netCDF4": "exodus", "nibabel": "medical", "vtk": "vtk"}
#: module -> the package that installs it, where the names differ
PACKAGES = {"vtkmodules": "vtk"}


def require(name, what):
    """Import and return module `name`, or raise MissingDependencyError saying which
    extra installs it (`what` is what the package is needed for)."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        package = PACKAGES.get(name.partition(".")[0], name)
        extra = EXTRAS.get(package, "io")
        raise MissingDependencyError(
            f"reading {what} needs the {package} package, which is not installed ({exc}); "
            f'install it with: pip install "hybridvr[{extra}]"') from None
