"""slicer.app.notebook: the jupyter_rfb widget's events and frames, and the example notebook run top to bottom."""
import base64
import io
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jupyter_rfb")
pytest.importorskip("ipywidgets")

from preint.presets import get_preset  # noqa: E402
from slicer.io.image import to_display  # noqa: E402
from slicer.engine.renderer import render  # noqa: E402
from slicer.io.synthetic import marschner_lobb  # noqa: E402
from slicer.app.viewer import DRAG_DEGREES_PER_PIXEL, ZOOM_PER_WHEEL_STEP  # noqa: E402

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "notebooks" / "quickstart.ipynb"


@pytest.fixture(scope="module")
def app():
    from slicer.app.notebook import show
    return show(marschner_lobb(17), "spikes", size=(40, 30), slices=12)


def expected(app, **options):
    view = app.view
    cls, s = view.state.frame_options()
    opts = dict(method=s.method, slices=s.slices, **options)
    return to_display(render(view.volume, view.state.camera(), cls.tf, **opts).image)


def test_frames_equal_offscreen_renders_and_events_orbit_and_zoom(app):
    view = app.view
    frame = view.get_frame()
    assert frame.shape == (30, 40, 3) and frame.dtype == np.uint8 and frame.std() > 1
    assert np.array_equal(frame, expected(app))
    az, el = view.state.azimuth, view.state.elevation
    for event in ({"event_type": "pointer_down", "button": 1, "x": 5, "y": 5},
                  {"event_type": "pointer_move", "x": 15, "y": 0},
                  {"event_type": "pointer_up", "x": 15, "y": 0},
                  {"event_type": "pointer_move", "x": 30, "y": 30}):     # released: no orbit
        view.handle_event(event)
    assert view.state.azimuth == pytest.approx(az - 10 * DRAG_DEGREES_PER_PIXEL)
    assert view.state.elevation == pytest.approx(el - 5 * DRAG_DEGREES_PER_PIXEL)
    zoom = view.state.zoom
    view.handle_event({"event_type": "wheel", "dx": 0, "dy": -200, "x": 5, "y": 5})
    assert view.state.zoom == pytest.approx(zoom * ZOOM_PER_WHEEL_STEP ** 2)
    turned = view.get_frame()
    assert not np.array_equal(turned, frame) and np.array_equal(turned, expected(app))
    view.handle_event({"event_type": "resize", "width": 36, "height": 28, "pixel_ratio": 1})
    assert view.get_frame().shape == (28, 36, 3)
    view.handle_event({"event_type": "resize", "width": 40, "height": 30, "pixel_ratio": 1})


def test_controls_change_preset_method_and_slices(app):
    view = app.view
    app.method.value = "riemann"
    app.slices.value = 24
    assert (view.state.sampling.method, view.state.sampling.slices) == ("riemann", 24)
    assert np.array_equal(view.get_frame(), expected(app))
    app.preset.value = "ramp"
    assert view.state.classification.tf == get_preset("ramp")
    assert np.array_equal(view.get_frame(), expected(app))
    app.slices.value = 0                                   # one per voxel
    assert view.state.sampling.slices is None
    app.method.value = "preint"


def test_snapshot_is_a_png_of_the_view(app):
    from PIL import Image
    shot = app.view.snapshot()
    with Image.open(io.BytesIO(shot.data)) as im:
        assert im.size == (40, 30)
        assert np.array_equal(np.asarray(im.convert("RGB")), app.view.get_frame())


def _pngs(nb):
    from PIL import Image
    sizes = []
    for cell in nb.cells:
        for out in cell.get("outputs") or []:
            data = out.get("data", {})
            if "image/png" in data:
                with Image.open(io.BytesIO(base64.b64decode(data["image/png"]))) as im:
                    sizes.append((im.size, np.asarray(im.convert("RGB")).std()))
    return sizes


def test_example_notebook_runs_and_keeps_png_snapshots(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    stored = nbformat.read(NOTEBOOK, as_version=4)
    assert len(_pngs(stored)) == 4                      # the committed notebook shows its views
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell["outputs"] = []
    root = str(NOTEBOOK.parents[2])                     # import this checkout's slicer
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": root}}).execute()
    pngs = _pngs(nb)
    assert len(pngs) == 4 and all(size == (160, 120) and std > 1 for size, std in pngs)
    printed = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs") or [])
    assert "azimuth 14, elevation 28" in printed        # 30 - 40 * 0.4, 20 + 20 * 0.4
