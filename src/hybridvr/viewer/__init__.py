"""Interactive viewing: ``hybridvr view`` in a browser and :class:`Viewer` in Jupyter.

One view is a :class:`~.session.ViewSession`: the page's messages (mouse deltas, control
changes) change its :class:`~.state.ViewState`, and its render thread sends previews
while the mouse moves and the full frame once it rests, cancelling frames that a newer
event made stale. The transports around it are an aiohttp server (:func:`view`,
:mod:`.server`) and an anywidget widget (:class:`Viewer`). See docs/viewer.md.
"""

from .app import view
from .state import ViewState

__all__ = ["Viewer", "ViewState", "view"]


def __getattr__(name):
    if name == "Viewer":  # imports anywidget only when asked for
        from .widget import Viewer

        return Viewer
    raise AttributeError(name)
