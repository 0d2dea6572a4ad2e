"""The interactive viewer: event semantics, and a real glfw window under Xvfb with a screenshot.

The window test needs the ``Xvfb`` binary (Debian package ``xvfb``; ``.ci/run`` installs it).
"""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from preint.errors import InputError
from slicer.io import image
from slicer.model.camera import Camera
from slicer.model.options import Sampling
from slicer.app.viewer import ViewState, parse_script


def make_state(**options):
    cam = Camera.fit((2.0, 2.0, 2.0), width=64, height=48, azimuth=10.0, elevation=5.0)
    base = dict(method="preint", slicing="3d", compositing="over", slices=None, rate=1.0)
    base.update(options)
    return ViewState((2.0, 2.0, 2.0), cam, Sampling(**base))


def test_drag_and_wheel():
    st = make_state()
    st.drag(50, -25)   # 0.4 degrees per pixel: the eye moves against the drag
    assert st.azimuth == pytest.approx(10 - 20) and st.elevation == pytest.approx(5 - 10)
    st.drag(0, 1000)   # elevation is clamped at the pole
    assert st.elevation == 90.0
    st.drag(-500, 0)   # azimuth wraps into [-180, 180)
    assert st.azimuth == pytest.approx(-10 + 200 - 360)
    st.wheel(2)
    assert st.zoom == pytest.approx(1.21)
    st.wheel(-1)
    assert st.zoom == pytest.approx(1.1)
    cam = st.camera()
    assert (cam.width, cam.height) == (64, 48)
    assert cam.view_height == pytest.approx(Camera.fit((2, 2, 2), width=64, height=48,
                                                        zoom=1.1, framing="sphere").view_height)


def test_keys():
    st = make_state()
    assert st.key("2") and st.sampling.slicing == "2d"
    assert st.key("3") and st.sampling.slicing == "3d"
    assert st.key("r") and st.sampling.method == "riemann"
    assert st.key("p") and st.sampling.method == "preint"
    seen = []
    for _ in range(5):
        st.key("c")
        seen.append(st.sampling.compositing)
    assert seen == ["under", "mip", "minip", "xray", "over"]
    st.key("+")
    assert st.sampling.rate == pytest.approx(1.25) and st.sampling.slices is None
    st = make_state(slices=64)
    st.key("+")
    assert st.sampling.slices == 80
    st.key("-")
    st.key("-")
    assert st.sampling.slices == 51
    assert "4 slabs/fragment" in st.describe()       # "auto"
    seen = []
    for _ in range(4):
        assert st.key("f")
        seen.append(st.sampling.slabs_per_fragment)
    assert seen == [8, 1, 2, 4]
    st.key("f")
    assert "8 slabs/fragment" in st.describe()
    assert not st.key("s") and st.screenshot_requested
    assert not st.key("q") and st.quit_requested
    assert not st.key("x")


def test_parse_script():
    assert parse_script("drag 3 -4; wheel 1.5;key C ;") == [
        ("drag", (3.0, -4.0)), ("wheel", (1.5,)), ("key", ("c",))]
    for bad in ("drag 1", "spin 3", "wheel x", "drag 1 inf"):
        with pytest.raises(InputError, match="--script"):
            parse_script(bad)


@pytest.fixture(scope="module")
def display():
    """A private X server (Xvfb picks a free display number and tells us on a pipe)."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb); .ci/run installs it")
    read, write = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write), "-screen", "0", "640x480x24",
                             "-nolisten", "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    assert number.isdigit(), "Xvfb did not report a display number"
    yield f":{number}"
    proc.terminate()
    proc.wait(timeout=10)


def test_window_screenshot_matches_offscreen_render(display, tmp_path):
    shot = tmp_path / "shot.png"
    env = dict(os.environ, DISPLAY=display)
    script = "drag 50 -25; wheel 2; key r; key 2"
    done = subprocess.run(
        [sys.executable, "-m", "slicer", "view", "--demo", "--no-panels", "--size", "96", "80", "--frames", "6",
         "--script", script, "--screenshot", str(shot), "--background", "0.05", "0.05", "0.1"],
        env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    # The state after the script, from the documented event semantics.
    assert "azimuth -20, elevation -10, zoom 1.21, riemann 2d over" in done.stdout
    with Image.open(shot) as im:
        assert im.size == (96, 80)
        got = np.asarray(im.convert("RGB")).astype(int)
    from slicer.app.demo import demo_scene
    from slicer.engine.renderer import Renderer, render

    volume, tf = demo_scene()
    # The viewer frames the bounding sphere (steady while orbiting; slicer.app.viewer.ViewState).
    cam = Camera.fit(volume.extent, width=96, height=80, azimuth=-20, elevation=-10, zoom=1.21,
                     framing="sphere")
    with Renderer() as renderer:
        rgba = render(volume, cam, tf, method="riemann", slicing="2d", rate=1.0, renderer=renderer).image
    expect = image.to_display(rgba, background=(0.05, 0.05, 0.1)).astype(int)
    background = image.to_display(np.zeros((1, 1, 4), np.float32), background=(0.05, 0.05, 0.1))
    # Non-trivial: a good part of the window shows the volume, with structure.
    covered = np.any(got != background[0, 0], axis=-1).mean()
    assert covered > 0.2 and got.std() > 10
    # Same pixels as the offscreen render: the window's shader encodes sRGB like to_display
    # (float32 on the GPU vs float64 here: at most one 8-bit step apart).
    assert np.abs(got - expect).max() <= 1


def test_view_without_display_is_a_clear_error(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-m", "slicer", "view", "--demo", "--frames", "1"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def _panel_viewer(display, monkeypatch, size=(360, 330)):
    pytest.importorskip("imgui_bundle")
    monkeypatch.setenv("DISPLAY", display)
    from preint.transfer import TransferFunction
    from slicer.model.options import Classification
    from slicer.io.synthetic import marschner_lobb
    from slicer.app.viewer import Viewer
    volume = marschner_lobb(25)
    tf = TransferFunction([0.0, 0.3, 0.5, 0.7, 1.0],
                          [[0.9, 0.3, 0.1], [0.9, 0.6, 0.2], [0.3, 0.8, 0.4], [0.2, 0.4, 1.0],
                           [1.0, 1.0, 1.0]], [0.0, 0.4, 0.3, 0.2, 0.5], domain=(0.0, 1.0))
    cam = Camera.fit(volume.extent, width=size[0], height=size[1], azimuth=30, elevation=20, zoom=1.6,
                     framing="sphere")      # the viewer frames the bounding sphere
    viewer = Viewer(volume, Classification(tf=tf, table_size=64, length_samples=8),
                    Sampling(slices=24), camera=cam, panels=True, zoom=1.6)
    assert viewer.state.camera() == cam
    return viewer, volume, tf, cam


def _volume_frame(viewer):
    """The viewer's last volume frame (float RGBA, row 0 at the top), read from its target."""
    w, h = viewer.state.width, viewer.state.height
    raw = np.frombuffer(viewer._texture.read(), dtype=np.float32).reshape(h, w, 4)
    return raw[::-1]


def test_panels_edit_a_tf_point_through_imgui_and_undo(display, monkeypatch):
    from preint.transfer import TransferFunction
    from slicer.model.options import Classification
    from slicer.engine.renderer import Renderer
    viewer, volume, tf, cam = _panel_viewer(display, monkeypatch)
    with viewer:
        for _ in range(3):
            viewer.draw()
        before_shot, before = viewer.screenshot(), _volume_frame(viewer).copy()
        editor = viewer.panels.editor
        cx, cy, cw, ch = editor.canvas
        from slicer.app.viewer_ui import TF_PANEL_HEIGHT
        assert cw > 100 and ch > 50 and cy > cam.height - TF_PANEL_HEIGHT   # the bottom panel's canvas
        x, y = (round(v) for v in editor.to_screen(3))               # whole pixels, as a mouse gives
        target_y = round(cy + 0.1 * ch)
        for event in [("mouse", (x, y)), ("down", (0,)), ("mouse", (x, (y + target_y) // 2)),
                      ("mouse", (x, target_y)), ("up", (0,))]:
            viewer.apply(event)
            viewer.draw()
        # The TF predicted from the canvas geometry alone: x is the scalar, y the opacity of
        # one unit distance (1 at the canvas top).
        scalar = (x - cx) / cw
        tau = -np.log((target_y - cy) / ch) / editor.unit_distance
        edited = viewer.state.classification.tf
        np.testing.assert_allclose(edited.scalars, [0.0, 0.3, 0.5, scalar, 1.0], rtol=0, atol=1e-12)
        assert abs(scalar - 0.7) < 1.5 / cw
        np.testing.assert_allclose(edited.extinction, [0.0, 0.4, 0.3, tau, 0.5], rtol=1e-9)
        after = _volume_frame(viewer)
        expect_tf = TransferFunction([0.0, 0.3, 0.5, scalar, 1.0], tf.colors, [0.0, 0.4, 0.3, tau, 0.5],
                                     domain=tf.domain)
        with Renderer() as offscreen:
            expect = offscreen.render(volume, cam, Classification(tf=expect_tf, table_size=64,
                                                                  length_samples=8),
                                      Sampling(slices=24)).image
        assert np.abs(after - expect).max() <= 1e-5
        assert after[..., 3].mean() > before[..., 3].mean() + 0.01    # more opaque, as the TF says
        viewer.apply(("undo", ()))
        viewer.draw()
        assert viewer.state.classification.tf == tf
        assert np.abs(_volume_frame(viewer) - before).max() <= 1e-6
        assert np.array_equal(viewer.screenshot(), before_shot)


def test_panels_delete_and_add_points_by_right_and_left_press(display, monkeypatch):
    viewer, volume, tf, cam = _panel_viewer(display, monkeypatch)
    with viewer:
        viewer.draw(), viewer.draw()
        editor = viewer.panels.editor
        x, y = editor.to_screen(2)
        for event in [("mouse", (x, y)), ("down", (1,)), ("up", (1,))]:
            viewer.apply(event)
            viewer.draw()
        assert list(viewer.state.classification.tf.scalars) == [0.0, 0.3, 0.7, 1.0]
        cx, cy, cw, ch = editor.canvas
        for event in [("mouse", (cx + 0.6 * cw, cy + 0.5 * ch)), ("down", (0,)), ("up", (0,))]:
            viewer.apply(event)
            viewer.draw()
        got = viewer.state.classification.tf
        assert len(got) == 5 and got.scalars[2] == pytest.approx(0.6, abs=1.5 / cw)
        assert got.extinction[2] == pytest.approx(np.log(2.0) / editor.unit_distance, rel=0.05)
        # Orbit drags outside the panels still turn the view.
        az = viewer.state.azimuth
        for event in [("mouse", (cam.width - 20, 60)), ("down", (0,)), ("mouse", (cam.width - 70, 60)),
                      ("up", (0,))]:
            viewer.apply(event)
            viewer.draw()
        assert viewer.state.azimuth == pytest.approx(az + 20)
