"""hybridvr view in a real browser: headless Chromium (Debian's chromium and
chromium-driver) driven by Selenium loads the page, waits for a frame, drags, zooms and
types a bad value. CI installs Chromium (.ci/run); there, a missing browser fails the
test instead of skipping it."""

import json
import os
import shutil
import urllib.request

import numpy as np
import pytest

from hybridvr import Camera

from _viewer import png_array, running_viewer, small_mesh

SIZE = (160, 120)


def _browser_paths():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if chromium and driver:
        return chromium, driver
    message = "headless Chromium is not installed: apt-get install -y chromium chromium-driver"
    if os.environ.get("CI") == "true":
        pytest.fail(message + " (CI must run the browser test; .ci/run installs it)")
    pytest.skip(message)


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium, driver = _browser_paths()
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                     "--window-size=900,700", "--force-device-scale-factor=1"):
        options.add_argument(argument)
    chrome = webdriver.Chrome(service=Service(executable_path=driver), options=options)
    chrome.set_page_load_timeout(60)
    yield chrome
    chrome.quit()


def _served(server):
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/state?token={server.token}", timeout=30) as r:
        return json.loads(r.read())


def _wait_for_full_frame(browser, after_id=0):
    from selenium.webdriver.support.ui import WebDriverWait

    def shown(driver):
        frame = driver.find_element("id", "frame")
        frame_id = frame.get_attribute("data-frame-id")
        ok = frame.get_attribute("data-quality") == "full" and frame_id is not None and int(frame_id) > after_id
        return int(frame_id) if ok else False
    return WebDriverWait(browser, 120, poll_frequency=0.1).until(shown)


def _picture(browser):
    """The frame as the page shows it (RGB pixels of the <img> element)."""
    return png_array(browser.find_element("id", "frame").screenshot_as_png)[..., :3]


def test_drag_orbits_like_vtk_and_the_wheel_zooms(browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin

    from vtkmodules.vtkRenderingCore import vtkCamera

    # A view up orthogonal to the view direction: then the page's moves (however the
    # browser groups them into events) add up to one rotation, as in VTK.
    start = Camera((0.3, -4.0, 0.2), (0.3, 0.0, 0.2), view_up=(0, 0, 1))
    with running_viewer(small_mesh(), size=SIZE, samples=32, camera=start) as (server, _):
        browser.get(server.url)
        first = _wait_for_full_frame(browser)
        before_picture, before = _picture(browser), Camera.from_dict(_served(server)["state"]["camera"])
        frame = browser.find_element("id", "frame")
        assert (frame.size["width"], frame.size["height"]) == SIZE
        drag = ActionChains(browser).move_to_element(frame).click_and_hold()
        for _ in range(4):
            drag = drag.move_by_offset(10, 0)
        drag.release().perform()
        second = _wait_for_full_frame(browser, first)
        after = Camera.from_dict(_served(server)["state"]["camera"])
        # vtkInteractorStyleTrackballCamera::Rotate: 40 px right on a 160 px wide view.
        reference = vtkCamera()
        reference.SetPosition(*before.position)
        reference.SetFocalPoint(*before.focal_point)
        reference.SetViewUp(*before.view_up)
        reference.Azimuth(40 * (-20.0 / SIZE[0]) * 10.0)
        reference.OrthogonalizeViewUp()
        np.testing.assert_allclose(after.position, reference.GetPosition(), atol=1e-9)
        np.testing.assert_allclose(after.focal_point, before.focal_point, atol=1e-12)
        after_picture = _picture(browser)
        assert after_picture.shape == before_picture.shape
        assert np.abs(after_picture.astype(int) - before_picture.astype(int)).mean() > 1.0

        ActionChains(browser).scroll_from_origin(ScrollOrigin.from_element(frame), 0, 100).perform()  # back: out
        _wait_for_full_frame(browser, second)
        zoomed = Camera.from_dict(_served(server)["state"]["camera"])
        assert zoomed.distance == pytest.approx(after.distance * 1.1**2, rel=1e-9)


def test_bad_input_is_shown_on_the_page(browser):
    from selenium.webdriver.support.ui import WebDriverWait

    with running_viewer(small_mesh(), size=SIZE, samples=32) as (server, _):
        browser.get(server.url)
        first = _wait_for_full_frame(browser)
        box = browser.find_element("id", "opacity")
        box.clear()
        box.send_keys("0:0,zero:1\n")
        browser.execute_script("arguments[0].dispatchEvent(new Event('change'))", box)
        message = browser.find_element("id", "message")
        WebDriverWait(browser, 60).until(lambda d: message.is_displayed() and "opacity" in message.text)
        assert "point 1" in message.text
        samples = browser.find_element("id", "samples")
        samples.clear()
        samples.send_keys("16")
        browser.execute_script("arguments[0].dispatchEvent(new Event('change'))", samples)
        _wait_for_full_frame(browser, first)  # the server goes on
        assert _served(server)["state"]["samples"] == 16


def _wait_for_state(server, check, timeout=60):
    """The served state once `check(state)` holds."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = _served(server)["state"]
        if check(state):
            return state
        time.sleep(0.1)
    raise AssertionError(f"the state did not change as expected: {state}")


def _type(browser, element_id, text):
    """Type `text` over a text box's content, as a user does (focus, select all, type,
    enter: the change event)."""
    from selenium.webdriver.common.keys import Keys

    box = browser.find_element("id", element_id)
    box.click()
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(text)
    browser.execute_script("arguments[0].dispatchEvent(new Event('change'))", box)


def test_every_control_reaches_the_server_and_save_writes_the_files(browser, tmp_path):
    import tomllib

    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.support.ui import Select

    mesh = small_mesh()
    with running_viewer(mesh, size=SIZE, samples=32, save_dir=tmp_path) as (server, _):
        browser.get(server.url)
        shown = _wait_for_full_frame(browser)
        # The opacity editor: a click at (x, y) of the 280 x 120 canvas (6 px padding) adds
        # the point (value at x over the histogram's range, opacity at y).
        lo, hi = (float(v) for v in (mesh.field("density").values.min(), mesh.field("density").values.max()))
        editor = browser.find_element("id", "opacity-editor")
        ActionChains(browser).move_to_element_with_offset(editor, 134 - 140, 60 - 60).click().perform()
        state = _wait_for_state(server, lambda s: s["opacity"] is not None)
        value, alpha = lo + (134 - 6) / 268 * (hi - lo), (120 - 6 - 60) / 108
        assert [p[0] for p in state["opacity"]] == pytest.approx([lo, value, hi], abs=(hi - lo) / 268)
        assert [p[1] for p in state["opacity"]] == pytest.approx([0.0, alpha, 1.0], abs=1 / 108)
        shown = _wait_for_full_frame(browser, shown)
        Select(browser.find_element("id", "colormap")).select_by_visible_text("magma")
        _wait_for_state(server, lambda s: s["colormap"] == "magma")
        Select(browser.find_element("id", "field")).select_by_visible_text("region")
        _wait_for_state(server, lambda s: s["field"] == "region" and s["opacity"] is None)
        Select(browser.find_element("id", "field")).select_by_visible_text("density")
        _wait_for_state(server, lambda s: s["field"] == "density")
        shown = _wait_for_full_frame(browser, shown)  # the summary of density is back on the page
        _type(browser, "range-hi", "0.7")  # the other end: the field's
        _wait_for_state(server, lambda s: s["range"] == pytest.approx([lo, 0.7]))
        _type(browser, "range-lo", "0.1")
        _wait_for_state(server, lambda s: s["range"] == [0.1, 0.7])
        Select(browser.find_element("id", "scale")).select_by_visible_text("log")
        _wait_for_state(server, lambda s: s["scale"] == "log")
        Select(browser.find_element("id", "sampler")).select_by_visible_text("kernel")
        _wait_for_state(server, lambda s: s["sampler"] == "kernel")
        _type(browser, "samples", "20")
        _type(browser, "width", "120")
        _type(browser, "height", "90")
        state = _wait_for_state(server, lambda s: s["size"] == [120, 90] and s["samples"] == 20)
        shown = _wait_for_full_frame(browser, shown)
        frame = browser.find_element("id", "frame")
        assert (frame.size["width"], frame.size["height"]) == (120, 90)
        browser.find_element("id", "reset").click()
        camera = Camera.from_dict(state["camera"])
        fitted = Camera.fit(mesh.bounds, direction=camera.direction_of_projection, view_up=camera.view_up)
        _wait_for_state(server, lambda s: np.allclose(s["camera"]["position"], fitted.position, atol=1e-9))
        _type(browser, "save-name", "clicked")
        browser.find_element("id", "save").click()
        from selenium.webdriver.support.ui import WebDriverWait

        message = browser.find_element("id", "message")
        WebDriverWait(browser, 120).until(lambda d: message.is_displayed() and "saved" in message.text)
    scene = tomllib.loads((tmp_path / "clicked.toml").read_text())
    assert (scene["colormap"], scene["scale"], scene["sampler"], scene["size"], scene["samples"]) == \
        ("magma", "log", "kernel", "120x90", 20)
    assert scene["range"] == [0.1, 0.7] and scene["camera"] == "clicked.camera.json"
    assert png_array((tmp_path / "clicked.png").read_bytes()).shape == (90, 120, 3)
    saved = Camera.from_dict(json.loads((tmp_path / "clicked.camera.json").read_text()))
    np.testing.assert_allclose(saved.position, fitted.position, atol=1e-9)


# The widget's JavaScript in the same browser: its ES module rendered into a page with a
# stand-in for anywidget's model that carries messages to and from the Python widget.
MOCK_MODEL = """
const [source, done] = [arguments[0], arguments[arguments.length - 1]];
window.outbox = [];
const listeners = [];
window.model = {
  send: (msg) => window.outbox.push(msg),
  on: (name, callback) => { if (name === "msg:custom") listeners.push(callback); },
};
window.deliver = (msg, base64) => {
  const buffers = base64 ? [new DataView(Uint8Array.from(atob(base64), (c) => c.charCodeAt(0)).buffer)] : [];
  for (const callback of listeners) callback(msg, buffers);
};
const url = URL.createObjectURL(new Blob([source], { type: "text/javascript" }));
import(url).then((module) => {
  const el = document.createElement("div");
  document.body.append(el);
  module.default.render({ model: window.model, el });
  done("ok");
}).catch((error) => done(String(error)));
"""


def test_the_widget_script_talks_to_the_python_widget(browser):
    import base64
    import time

    import hybridvr
    from selenium.webdriver.common.action_chains import ActionChains

    from test_viewer_widget import Recording

    viewer = hybridvr.Viewer(small_mesh(), "density", size=SIZE, samples=16,
                             camera=Camera((0.3, -4.0, 0.2), (0.3, 0.0, 0.2), view_up=(0, 0, 1)))
    try:
        recording = Recording(viewer)
        browser.get("about:blank")
        assert browser.execute_async_script(MOCK_MODEL, viewer._esm) == "ok"
        delivered = 0

        def pump():
            """Page -> Python (the outbox), Python -> page (what the widget sent)."""
            nonlocal delivered
            for message in browser.execute_script("return window.outbox.splice(0)"):
                viewer._receive(viewer, message, [])
            with recording.arrived:
                pending = recording.sent[delivered:]
                delivered = len(recording.sent)
            for content, buffers in pending:
                data = base64.b64encode(bytes(buffers[0])).decode() if buffers else None
                browser.execute_script("window.deliver(arguments[0], arguments[1])", content, data)

        def shown_full(after):
            for _ in range(600):
                pump()
                frame = browser.find_element("css selector", "#frame")
                frame_id = frame.get_attribute("data-frame-id")
                if frame.get_attribute("data-quality") == "full" and frame_id and int(frame_id) > after:
                    return int(frame_id)
                time.sleep(0.1)
            raise AssertionError("no full frame shown")

        first = shown_full(0)
        assert browser.find_element("css selector", "#field").get_attribute("value") == "density"
        before = viewer.camera
        frame = browser.find_element("css selector", "#frame")
        ActionChains(browser).move_to_element(frame).click_and_hold().move_by_offset(20, 0).release().perform()
        shown_full(first)
        from hybridvr.viewer import interaction

        expected = interaction.orbit(before.copy(), 20, 0, *SIZE)
        np.testing.assert_allclose(viewer.camera.position, expected.position, atol=1e-9)
    finally:
        viewer.close()
