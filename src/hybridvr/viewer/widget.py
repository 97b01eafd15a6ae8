"""``hybridvr.Viewer``: the viewer's page as a Jupyter widget (anywidget), with the same
session, camera conventions and controls as ``hybridvr view``; the frames travel as the
widget's binary message buffers instead of a websocket."""

from __future__ import annotations

import json
import re
from importlib import resources

from ..errors import MissingDependencyError
from .backend import Backend
from .session import ViewSession, default_state

try:
    import anywidget
except ImportError:  # pragma: no cover - depends on the install
    anywidget = None


def _static(name):
    return resources.files("hybridvr.viewer").joinpath("static", name).read_text()


def _widget_module():
    """The widget's ES module: the page's script, its controls, and a transport over the widget's messages."""
    body = re.search(r"<main>(.*)</main>", _static("index.html"), re.S).group(1)
    return _static("viewer.js") + f"""
const TEMPLATE = {json.dumps(body)};
export default {{
  render({{ model, el }}) {{
    el.innerHTML = "<main class='hybridvr-viewer'>" + TEMPLATE + "</main>";
    const transport = {{
      onmessage: null,
      start() {{
        model.on("msg:custom", (msg, buffers) => transport.onmessage(msg, buffers && buffers.length ? buffers[0] : null));
        model.send({{ type: "hello" }});
      }},
      send(msg) {{ model.send(msg); }},
      close() {{}},
    }};
    return hybridvrViewer(el, transport);
  }},
}};
"""


if anywidget is not None:
    class Viewer(anywidget.AnyWidget):
        """An interactive view of `data` in a notebook cell.

        Drag orbits (VTK's trackball camera), the wheel zooms, shift-drag or the right
        button pans; the controls beside the frame change the field, colormap, opacity
        points, range, scale, samples, size and sampler. What the user found comes back
        as :attr:`camera`, :attr:`transfer_function` and :attr:`result`, for
        :func:`hybridvr.render`.

        Parameters
        ----------
        data : UnstructuredMesh, RectilinearGrid, CurvilinearGrid or PointCloud
        field : str, optional
            Default: the first field.
        preview_grid : "auto", 0 or int
            The previews' stand-in grid, as :func:`hybridvr.viewer.view` takes it.
        **settings
            The first view: camera, colormap, opacity, range, scale, samples, size,
            sampler, opacity_field, background, unit_distance (as :class:`ViewState`).

        Examples
        --------
        >>> import hybridvr
        >>> from hybridvr.demo import demo_grid
        >>> viewer = hybridvr.Viewer(demo_grid(8), "density", size=(32, 32), samples=16)
        >>> frame = viewer.session.render_now()
        >>> viewer.result.image().shape, viewer.camera.view_angle
        ((32, 32, 3), 30.0)
        >>> viewer.close()
        """

        _esm = _widget_module()
        _css = _static("viewer.css")

        def __init__(self, data, field=None, *, size=(480, 480), samples=192, preview_grid="auto", **settings):
            super().__init__()
            backend = Backend(data, preview_grid)
            state = default_state(backend, field=field, size=size, samples=samples, **settings)
            self.session = ViewSession(backend, state, self._send_frame, self._send_message)
            self.on_msg(self._receive)

        def _receive(self, widget, content, buffers):
            self.session.handle(content)

        def _send_frame(self, frame):
            self.send(frame.header(), buffers=[frame.png])

        def _send_message(self, message):
            self.send(message)

        @property
        def camera(self):
            """A copy of the current camera."""
            return self.session.state.camera.copy()

        @property
        def transfer_function(self):
            """The current :class:`~hybridvr.TransferFunction` (in render units: with
            the log scale its points are log10 of the data values, for the field
            ``log10(FIELD)`` that :attr:`field` names)."""
            return self.session.state.transfer_function()

        @property
        def field(self):
            """The field :func:`hybridvr.render` takes for this view."""
            state = self.session.state
            return f"log10({state.field})" if state.log else state.field

        @property
        def result(self):
            """The RenderResult of the last full frame (None before the first)."""
            frame = self.session.last_full_frame
            return None if frame is None else frame.result

        def close(self):
            self.session.close()
            super().close()
else:  # pragma: no cover - depends on the install
    class Viewer:
        """Needs anywidget: ``pip install "hybridvr[view]"``."""

        def __init__(self, *args, **kwargs):
            raise MissingDependencyError('hybridvr.Viewer needs anywidget: pip install "hybridvr[view]"')
