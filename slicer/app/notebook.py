"""Jupyter: :func:`show` a volume as a widget you orbit and zoom with the mouse.

The view is a ``jupyter_rfb.RemoteFrameBuffer`` (the remote frame buffer pygfx
and vispy use): the kernel renders each frame headless (EGL, :mod:`slicer.gl.context`)
and sends it as an image; pointer and wheel events come back as dicts to
:meth:`VolumeView.handle_event`, which moves a :class:`slicer.app.viewer.ViewState`
exactly as the desktop viewer does (drag orbits, wheel zooms).  :func:`show` puts
ipywidgets controls above it: preset, method and slice count.  Needs the
``notebook`` extra (jupyter_rfb, ipywidgets).

``view.snapshot()`` renders the current view now and returns it as a PNG display
object, so executed notebooks keep pictures of their views in their outputs
(also headless, with no browser attached).
"""
from __future__ import annotations

import io
from dataclasses import replace

from PIL import Image as PILImage

from preint.errors import InputError
from preint.presets import get_preset, list_presets

from slicer.app.viewer import ViewState
from slicer.io.image import to_display
from slicer.model.camera import Camera
from slicer.model.options import METHODS, split_options
from slicer.planning.frameplan import resolve_sampling

__all__ = ["show", "VolumeView", "WHEEL_PIXELS_PER_STEP"]

#: Browser wheel deltas are pixels; this many make one zoom step of the viewer.
WHEEL_PIXELS_PER_STEP = 100.0


try:
    from jupyter_rfb import RemoteFrameBuffer as _RFB
except ImportError:     # the notebook extra is optional: VolumeView refuses to be made
    _RFB = None


def _need_rfb():
    if _RFB is None:
        raise InputError("slicer.app.notebook needs jupyter_rfb and ipywidgets; install them with "
                         "`pip install preint-slicer[notebook]`")


class VolumeView(_RFB or object):
    """A remote frame buffer showing one volume (see the module docstring)."""

    def __init__(self, volume, classification, sampling, *, size, background, renderer=None):
        _need_rfb()
        super().__init__(css_width=f"{size[0]}px", css_height=f"{size[1]}px")
        from slicer.engine.renderer import Renderer  # deferred: loads moderngl and Numba
        cam = Camera.fit(volume.extent, width=size[0], height=size[1], azimuth=30.0,
                         elevation=20.0, target=tuple(volume.center))
        self.volume, self.background = volume, background
        self.state = ViewState(volume.extent, cam, sampling, classification)
        self.renderer = renderer or Renderer(live_tables=True)
        self._drag_from = None
        self.last_info = None

    def handle_event(self, event):
        """A jupyter_rfb event dict: pointer_down/move/up (button 1) orbit, wheel zooms, resize."""
        kind = event.get("event_type")
        if kind == "pointer_down" and event.get("button") == 1:
            self._drag_from = (event["x"], event["y"])
        elif kind == "pointer_move" and self._drag_from is not None:
            x0, y0 = self._drag_from
            self._drag_from = (event["x"], event["y"])
            self.state.drag(event["x"] - x0, event["y"] - y0)
            self.request_draw()
        elif kind == "pointer_up":
            self._drag_from = None
        elif kind == "wheel":
            self.state.wheel(-event.get("dy", 0.0) / WHEEL_PIXELS_PER_STEP)
            self.request_draw()
        elif kind == "resize":
            w, h = int(round(event["width"])), int(round(event["height"]))
            if w > 0 and h > 0 and (w, h) != (self.state.width, self.state.height):
                self.state.width, self.state.height = w, h
                self.request_draw()

    def get_frame(self):
        """The current view as ``(H, W, 3)`` uint8 sRGB over the background."""
        frame = self.renderer.render(self.volume, self.state.camera(), *self.state.frame_options())
        self.last_info = frame.info
        return to_display(frame.image, background=self.background)

    def snapshot(self, pixel_ratio=None):
        """Render now; a PNG display object of the view (works without a browser)."""
        from IPython.display import Image  # deferred: the notebook extra
        pixels = self.get_frame()
        self._rfb_last_frame = pixels
        buf = io.BytesIO()
        PILImage.fromarray(pixels).save(buf, format="PNG")
        return Image(data=buf.getvalue(), format="png")

    def set_options(self, *, tf=None, method=None, slices=None):
        """Change the TF, method or slice count (``slices=0``: one per voxel) and redraw."""
        st = self.state
        if tf is not None:
            st.classification = replace(st.classification, tf=tf)
        if method is not None:
            st.sampling = replace(st.sampling, method=method)
        if slices is not None:
            st.sampling = replace(st.sampling, slices=int(slices) or None)
        self.request_draw()

    def close(self, *args, **kwargs):
        self.renderer.release()
        super().close(*args, **kwargs)


def show(volume, tf, *, size=(320, 240), background=(0.0, 0.0, 0.0), presets=None, **options):
    """A widget showing ``volume`` with ``tf``: orbit by dragging, zoom with the wheel.

    Parameters
    ----------
    volume : slicer.model.volume.Volume
    tf : preint.transfer.TransferFunction or str
        A TF or a preset name.
    size : (width, height)
        The view in pixels.
    background : sequence of 3 float
        Linear RGB behind the volume.
    presets : sequence of str, optional
        The preset menu (default: every preset).
    options
        Render options (:class:`slicer.Sampling` / :class:`slicer.Classification` fields).

    Returns
    -------
    ipywidgets.VBox
        Controls (preset, method, slices) above the view; ``.view`` is the
        :class:`VolumeView` (``.view.snapshot()`` for a picture).
    """
    _need_rfb()
    import ipywidgets  # deferred: the notebook extra
    names = sorted(presets or list_presets())
    start = tf if isinstance(tf, str) else None
    tf = get_preset(tf) if isinstance(tf, str) else tf
    classification, sampling = split_options(tf, **options)
    view = VolumeView(volume, classification, sampling, size=tuple(int(v) for v in size),
                      background=tuple(float(c) for c in background))
    preset = ipywidgets.Dropdown(options=["(given)"] + names, value=start if start in names else "(given)",
                                 description="preset")
    method = ipywidgets.Dropdown(options=list(METHODS), value=resolve_sampling(sampling).method,
                                 description="method")       # the method drawn ("auto" resolved)
    slices = ipywidgets.IntSlider(value=sampling.slices or 0, min=0, max=512, step=8,
                                  description="slices", tooltip="0: one per voxel")
    preset.observe(lambda ch: ch["new"] != "(given)" and view.set_options(tf=get_preset(ch["new"])),
                   names="value")
    method.observe(lambda ch: view.set_options(method=ch["new"]), names="value")
    slices.observe(lambda ch: view.set_options(slices=ch["new"]), names="value")
    box = ipywidgets.VBox([ipywidgets.HBox([preset, method, slices]), view])
    box.view, box.preset, box.method, box.slices = view, preset, method, slices
    return box
