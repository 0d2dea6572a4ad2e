"""The viewer's Dear ImGui panels: the TF editor over the histogram, rendering options, readout.

Immediate mode: :meth:`ViewerUI.draw` runs once per window frame between
``imgui.new_frame()`` and ``imgui.render()``; it reads and changes the viewer's
:class:`slicer.app.viewer.ViewState` and :class:`slicer.app.tfedit.TFEditor` and returns
True when the volume must be rendered again.  Pointer events reach the TF canvas
only through ImGui's input (``io.add_mouse_*_event``), so scripted events and the
mouse take the same path.

Panels: "Rendering" (top left: method, slicing, compositing, slices or rate,
lighting, the iso value ("iso" compositing), jitter, the clip plane (as keys k, [ and ]), and the readout: frame time, slices, bake time, the share of
the live table updated, the scalar under the cursor) and "Transfer function"
(along the bottom: the canvas — log-count histogram in grey, the TF's colour
under the opacity curve, its points; left press adds or drags, right press
deletes —, the selected point's colour, presets, load/save in every TF format
:mod:`preint.tfio` reads, undo/redo and the unit distance).
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from preint.errors import InputError
from preint.presets import get_preset, list_presets
from preint.tfio import load_tf, save_tf
from preint.transfer import resolve_domain

from slicer.app.tfedit import TFEditor, histogram
from slicer.model.options import COMPOSITING, METHODS, SLICINGS
from slicer.planning.frameplan import resolve_sampling

__all__ = ["ViewerUI", "PanelHost", "editable_tf", "TF_PANEL_HEIGHT", "CANVAS_HEIGHT", "srgb_bytes"]

#: Height of the bottom TF panel and of its canvas, in window pixels.
TF_PANEL_HEIGHT = 218
CANVAS_HEIGHT = 90


def srgb_bytes(rgb):
    """Linear RGB (0..1) as sRGB bytes (the window shows ImGui's colours unconverted)."""
    x = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return tuple(int(round(255 * v)) for v in s)


class ViewerUI:
    """The panels of one viewer window.

    Parameters
    ----------
    state : slicer.app.viewer.ViewState
    editor : slicer.app.tfedit.TFEditor
    size : (width, height)
        The window's size in pixels (panels are laid out in it).
    """

    def __init__(self, state, editor, size):
        from imgui_bundle import imgui  # deferred: the view extra
        self.imgui, self.state, self.editor = imgui, state, editor
        self.width, self.height = size
        self.path = ""
        self.message = ""
        self.readout = {}
        self._preset = 0
        self.presets = sorted(list_presets())

    def draw(self):
        """Build this frame's panels; True when the volume must be rendered again."""
        version = self.editor.version
        options = self._options()
        self._rendering_panel()
        self._tf_panel()
        return self.editor.version != version or options != self._options()

    def _options(self):
        st = self.state
        return (st.sampling, st.classification, getattr(st, "clip_plane", None), getattr(st, "iso", None))

    # -- rendering options ------------------------------------------------------------------
    def _rendering_panel(self):
        imgui, st = self.imgui, self.state
        imgui.set_next_window_pos((0, 0), imgui.Cond_.first_use_ever.value)
        imgui.set_next_window_size((230, 0), imgui.Cond_.first_use_ever.value)
        imgui.begin("Rendering")
        s = st.sampling
        shown = resolve_sampling(s)     # the values drawn; a change sets only the field changed
        change = {}
        for label, field, items in (("method", "method", METHODS), ("slicing", "slicing", SLICINGS),
                                    ("compositing", "compositing", COMPOSITING)):
            changed, k = imgui.combo(label, items.index(getattr(shown, field)), list(items))
            if changed:
                change[field] = items[k]
        changed, slices = imgui.slider_int("slices (0: rate)", s.slices or 0, 0, 512)
        if changed:
            change["slices"] = slices or None
        if not s.slices:
            changed, rate = imgui.slider_float("rate", shown.rate, 0.25, 4.0)
            if changed:
                change["rate"] = max(rate, 0.01)
        changed, jitter = imgui.checkbox("jitter", s.jitter)
        if changed:
            change["jitter"] = jitter
        if change:
            st.sampling = replace(s, **change)
        changed, lit = imgui.checkbox("lighting", st.classification.lighting is not None)
        if changed:
            st.key("l")
        self._iso_controls()
        self._clip_controls()
        self._readout()
        imgui.end()

    def _iso_controls(self):
        """With "iso" compositing: a slider for the first iso value over the data range (keys , and .)."""
        imgui, st = self.imgui, self.state
        if not st.sampling.mode.iso or not hasattr(st, "isosurfaces"):
            return
        iso, rng = st.isosurfaces(), st.data_range()
        if iso is None or rng is None:
            return
        changed, value = imgui.slider_float("iso value", iso.values[0], rng[0], rng[1])
        if changed:
            st.set_iso_value(value)

    def _clip_controls(self):
        """The viewer's clip plane (keys k, [ and ]): facing the eye through the orbit centre."""
        imgui, st = self.imgui, self.state
        if not hasattr(st, "clip_plane"):
            return
        changed, _ = imgui.checkbox("clip plane", st.clip_plane is not None)
        if changed:
            st.key("k")
        if st.clip_plane is not None:
            imgui.same_line()
            if imgui.button("<"):
                st.key("[")
            imgui.same_line()
            if imgui.button(">"):
                st.key("]")

    def _readout(self):
        imgui, r = self.imgui, self.readout
        imgui.separator()
        imgui.text(f"frame {r.get('frame_ms', float('nan')):.1f} ms, {r.get('slices', '-')} slices")
        bake = r.get("bake_ms")
        part = r.get("updated_fraction")
        imgui.text("table cached" if bake is None else
                   f"bake {bake:.1f} ms" + ("" if part is None else f" ({100 * part:.0f}% updated)"))
        scalar = r.get("cursor_scalar")
        imgui.text("scalar under cursor: " + ("-" if scalar is None else f"{scalar:.6g}"))

    # -- the transfer function --------------------------------------------------------------
    def _tf_panel(self):
        imgui, ed = self.imgui, self.editor
        imgui.set_next_window_pos((0, self.height - TF_PANEL_HEIGHT), imgui.Cond_.always.value)
        imgui.set_next_window_size((self.width, TF_PANEL_HEIGHT), imgui.Cond_.always.value)
        imgui.begin("Transfer function")
        width = max(32.0, imgui.get_content_region_avail().x)
        imgui.invisible_button("tf_canvas", (width, CANVAS_HEIGHT),
                               imgui.ButtonFlags_.mouse_button_left.value
                               | imgui.ButtonFlags_.mouse_button_right.value)
        p0 = imgui.get_item_rect_min()
        ed.canvas = (p0.x, p0.y, width, float(CANVAS_HEIGHT))
        self._canvas_events(imgui.is_item_hovered())
        self._draw_canvas()
        lo, hi = ed.data_range
        imgui.text(f"{lo:.6g} .. {hi:.6g} (data units); opacity of {ed.unit_distance:g} world units")
        self._point_controls()
        self._file_controls()
        imgui.end()

    def _canvas_events(self, hovered):
        imgui, ed = self.imgui, self.editor
        x, y = imgui.get_mouse_pos()
        if hovered and imgui.is_mouse_clicked(0):
            ed.press(x, y, button=0)
        elif hovered and imgui.is_mouse_clicked(1):
            ed.press(x, y, button=1)
        elif ed.dragging and imgui.is_mouse_down(0):
            ed.drag_to(x, y)
        if ed.dragging and imgui.is_mouse_released(0):
            ed.release()

    def _draw_canvas(self):
        imgui, ed = self.imgui, self.editor
        dl = imgui.get_window_draw_list()
        x0, y0, w, h = ed.canvas
        dl.add_rect_filled((x0, y0), (x0 + w, y0 + h), imgui.IM_COL32(20, 20, 24, 255))
        heights = ed.log_counts()
        if heights is not None:
            bins = len(heights)
            for b, v in enumerate(heights):
                dl.add_rect_filled((x0 + w * b / bins, y0 + h * (1 - v)), (x0 + w * (b + 1) / bins, y0 + h),
                                   imgui.IM_COL32(90, 90, 90, 255))
        columns = 64
        s = ed.domain[0] + (np.arange(columns) + 0.5) / columns * (ed.domain[1] - ed.domain[0])
        colors, tau = ed.transfer_function().evaluate(s)
        for c in range(columns):
            alpha = ed.opacity(tau[c])
            r, g, b = srgb_bytes(colors[c])
            dl.add_rect_filled((x0 + w * c / columns, y0 + h * (1 - alpha)),
                               (x0 + w * (c + 1) / columns, y0 + h), imgui.IM_COL32(r, g, b, 150))
        points = [ed.to_screen(k) for k in range(len(ed.scalars))]
        for a, b in zip(points, points[1:]):
            dl.add_line(a, b, imgui.IM_COL32(255, 255, 255, 255), 1.5)
        for k, p in enumerate(points):
            r, g, b = srgb_bytes(ed.colors[k])
            dl.add_circle_filled(p, 5.0, imgui.IM_COL32(r, g, b, 255))
            ring = (255, 220, 0) if k == ed.selected else (255, 255, 255)
            dl.add_circle(p, 6.0, imgui.IM_COL32(*ring, 255), 0, 1.5)

    def _point_controls(self):
        imgui, ed = self.imgui, self.editor
        k = ed.selected
        if k is not None and k < len(ed.scalars):
            changed, rgb = imgui.color_edit3(f"point {k} colour", list(ed.colors[k]))
            if changed:
                ed.set_color(k, rgb)
            imgui.same_line()
        if imgui.button("undo"):
            ed.undo()
        imgui.same_line()
        if imgui.button("redo"):
            ed.redo()
        imgui.same_line()
        imgui.set_next_item_width(90)
        changed, unit = imgui.drag_float("unit distance", ed.unit_distance, 0.01, 1e-3, 1e3)
        if changed and unit > 0:
            ed.unit_distance = unit

    def _file_controls(self):
        imgui, ed = self.imgui, self.editor
        imgui.set_next_item_width(130)
        changed, self._preset = imgui.combo("##preset", self._preset, self.presets)
        imgui.same_line()
        if imgui.button("preset"):
            self._load(lambda: get_preset(self.presets[self._preset]))
        imgui.same_line()
        imgui.set_next_item_width(max(80.0, imgui.get_content_region_avail().x - 100))
        _, self.path = imgui.input_text("##path", self.path)
        imgui.same_line()
        if imgui.button("load"):
            self._load(lambda: load_tf(self.path))
        imgui.same_line()
        if imgui.button("save"):
            self.save(self.path)
        if self.message:
            imgui.text(self.message)

    def _load(self, make):
        try:
            tf = make()
            if tf.domain_units != "data":
                raise InputError(f"{tf.name or 'this TF'} has a percentile domain; resolve it to data "
                                 f"units first ({resolve_domain.__name__})")
            self.editor.load(tf)
            self.message = f"loaded {tf.name or tf.source or 'TF'}"
        except InputError as exc:
            self.message = str(exc)

    def save(self, path):
        """Write the edited TF to ``path`` (format from the suffix, :func:`preint.tfio.save_tf`)."""
        try:
            save_tf(self.editor.transfer_function(), path, force=True, unit_distance=self.editor.unit_distance)
            self.message = f"saved {path}"
        except InputError as exc:
            self.message = str(exc)


def editable_tf(volume, classification):
    """``(tf, data_range)``: the TF the editor edits (a percentile domain resolved to data
    units) and the scalars its domain spans in this volume."""
    tf = classification.tf
    if tf.domain_units == "percentile" and classification.scalar_range is None:
        # The volume's own resolution: cached per domain, block by block for lazy data.
        domain, _ = volume.resolve_range(None, tf.domain, domain_units="percentile")
        tf = tf.with_domain(*domain, units="data")
    (lo, hi), _ = volume.resolve_range(classification.scalar_range, tf.domain,
                                       domain_units=tf.domain_units)
    return tf, (float(lo), float(hi))


class PanelHost:
    """ImGui's context, input and drawing for one viewer window.

    Parameters
    ----------
    ctx : moderngl.Context
        The window's context.
    volume : slicer.model.volume.Volume
        For the histogram and the editable TF.
    state : slicer.app.viewer.ViewState
        Its classification's TF is replaced by the editor's on every edit.
    size : (width, height)
        Window size in pixels.
    """

    def __init__(self, ctx, volume, state, size):
        from imgui_bundle import imgui  # deferred: the view extra

        from slicer.app.imgui_gl import ImGuiGL  # deferred: imports moderngl
        self.imgui, self.state = imgui, state
        self.context = imgui.create_context()
        io = imgui.get_io()
        io.set_ini_filename("")                     # no imgui.ini next to the user's files
        io.display_size = size
        self.gl = ImGuiGL(ctx)
        tf, data_range = editable_tf(volume, state.classification)
        state.classification = replace(state.classification, tf=tf)
        counts, _ = histogram(volume.data, data_range)
        self.editor = TFEditor(tf, data_range=data_range, counts=counts)
        self.ui = ViewerUI(state, self.editor, size)
        self._time = None

    # -- input (glfw callbacks and scripts alike) -------------------------------------------
    @property
    def wants_mouse(self) -> bool:
        return bool(self.imgui.get_io().want_capture_mouse)

    @property
    def wants_keyboard(self) -> bool:
        return bool(self.imgui.get_io().want_capture_keyboard)

    def mouse_pos(self, x, y):
        self.imgui.get_io().add_mouse_pos_event(float(x), float(y))

    def mouse_button(self, button, down):
        self.imgui.get_io().add_mouse_button_event(int(button), bool(down))

    def wheel(self, dx, dy):
        self.imgui.get_io().add_mouse_wheel_event(float(dx), float(dy))

    def char(self, codepoint):
        self.imgui.get_io().add_input_character(int(codepoint))

    def key(self, name, down):
        """An editing key by name (``backspace``, ``enter``, ``left``, ``right``, ``delete``)."""
        key = getattr(self.imgui.Key, name, None)
        if key is not None:
            self.imgui.get_io().add_key_event(key, bool(down))

    # -- frames -----------------------------------------------------------------------------
    def build(self, readout):
        """This frame's panels (``readout``: the last frame's numbers); True if the volume changed."""
        imgui, io = self.imgui, self.imgui.get_io()
        now = time.perf_counter()
        io.delta_time = 1 / 60 if self._time is None else max(now - self._time, 1e-4)
        self._time = now
        self.ui.readout = readout
        version = self.editor.version
        imgui.new_frame()
        changed = self.ui.draw()
        imgui.render()
        if self.editor.version != version:
            self.state.classification = replace(self.state.classification,
                                                tf=self.editor.transfer_function())
        return changed

    def render(self, framebuffer_size):
        self.gl.render(self.imgui.get_draw_data(), framebuffer_size)

    def release(self):
        self.gl.release()
        self.imgui.destroy_context(self.context)
