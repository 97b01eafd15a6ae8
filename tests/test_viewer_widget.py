"""hybridvr.Viewer, the Jupyter widget, on its Python side: messages from the page in,
frames (a header and the PNG as a binary buffer) out, and what the user found back."""

import threading

import anywidget  # noqa: F401 (in the test extra: a plain import, missing = failure, not a skip)
import numpy as np

import hybridvr
from hybridvr import Camera
from hybridvr.viewer import interaction

from _viewer import png_array, small_mesh


class Recording:
    """Replaces the widget's send(): what it would send to the notebook."""

    def __init__(self, viewer):
        self.sent, self.arrived = [], threading.Condition()
        viewer.send = self.send

    def send(self, content, buffers=None):
        with self.arrived:
            self.sent.append((content, buffers))
            self.arrived.notify_all()

    def next_frame(self, where=lambda h: True, start=0):
        with self.arrived:
            assert self.arrived.wait_for(lambda: self._find(where, start) is not None, timeout=120)
            return self._find(where, start)

    def _find(self, where, start):
        for index, (content, buffers) in enumerate(self.sent[start:], start):
            if content["type"] == "frame" and where(content):
                return index, content, buffers
        return None


def test_events_in_frames_out_and_what_the_user_found():
    mesh = small_mesh()
    viewer = hybridvr.Viewer(mesh, "density", size=(40, 30), samples=16)
    try:
        recording = Recording(viewer)
        viewer._receive(viewer, {"type": "hello"}, [])
        index, header, buffers = recording.next_frame(lambda h: h["quality"] == "full")
        assert png_array(bytes(buffers[0])).shape == (30, 40, 3)
        before = Camera.from_dict(header["camera"])
        messages = [c["type"] for c, _ in recording.sent]
        assert "state" in messages and "summary" in messages
        viewer._receive(viewer, {"type": "interact", "action": "pan", "dx": 8, "dy": 3, "width": 40, "height": 30}, [])
        viewer._receive(viewer, {"type": "end"}, [])
        _, moved, buffers = recording.next_frame(lambda h: h["quality"] == "full", index + 1)
        expected = interaction.pan(before.copy(), 8, 3, 40, 30)
        np.testing.assert_allclose(viewer.camera.focal_point, expected.focal_point, atol=1e-12)
        viewer._receive(viewer, {"type": "set", "changes": {"opacity": [[0.2, 0.0], [0.8, 0.9]]}}, [])
        _, header, buffers = recording.next_frame(lambda h: h["id"] > moved["id"] and h["quality"] == "full")
        again = hybridvr.render(mesh, viewer.field, camera=viewer.camera, transfer_function=viewer.transfer_function,
                                width=40, height=30, samples=16)
        np.testing.assert_array_equal(again.image(), viewer.result.image())
        np.testing.assert_array_equal(again.image(), png_array(bytes(buffers[0])))
        viewer._receive(viewer, {"type": "set", "changes": {"samples": 0}}, [])
        with recording.arrived:
            assert recording.arrived.wait_for(lambda: any(c["type"] == "error" for c, _ in recording.sent), 60)
        error = next(c for c, _ in recording.sent if c["type"] == "error")
        assert "samples = 0, expected an integer from 1 to 10000" in error["message"]
    finally:
        viewer.close()


def test_the_widget_module_carries_the_page():
    from hybridvr.viewer.widget import Viewer

    assert "export default" in Viewer._esm and 'id=\\"frame\\"' in Viewer._esm
    assert "hybridvrViewer(el, transport)" in Viewer._esm
