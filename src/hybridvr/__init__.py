"""hybridvr: a parallel hybrid sample-based volume renderer (Childs, Duchaineau, Ma 2006).

The flat public API::

    import hybridvr
    mesh = hybridvr.UnstructuredMesh(points, {"tetra": tets}, point_data={"T": t})
    result = hybridvr.render(mesh, "T", width=800, height=600, samples=500)
    result.save("T.png")
"""

from . import errors
from .camera import Camera, ViewFrame
from .curvilinear import CurvilinearGrid
from .io import load
from .mesh import UnstructuredMesh
from .points import PointCloud
from .rectilinear import RectilinearGrid
from .render import render
from .result import RenderResult
from .transfer import TransferFunction

__version__ = "0.1.0"

__all__ = ["Camera", "CurvilinearGrid", "PointCloud", "load", "RectilinearGrid", "RenderResult", "TransferFunction",
           "UnstructuredMesh", "ViewFrame", "Viewer", "errors", "render"]


def __getattr__(name):
    if name == "Viewer":  # the Jupyter widget: imports anywidget only when asked for
        from .viewer.widget import Viewer

        return Viewer
    raise AttributeError(f"module 'hybridvr' has no attribute {name!r}")
