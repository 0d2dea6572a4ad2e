"""Interactive viewer: a glfw window showing :class:`slicer.engine.renderer.Renderer` frames.

The renderer draws into its own float framebuffer and leaves the frame there
(``Renderer.render(..., read=False)``: no read-back); the viewer draws that texture with one
full-window triangle (``shaders/viewer_blit.glsl``), finishing the scalar modes as the renderer
does, compositing over the background and sRGB-encoding exactly as
:func:`slicer.io.image.to_display` does, so a screenshot equals a saved render of the same view.

Controls: drag orbits (azimuth/elevation), the wheel zooms, ``2``/``3`` pick 2D/3D slicing,
``p``/``r`` pre-integrated/Riemann, ``c`` cycles compositing, ``+``/``-`` change the slice count,
``l`` toggles Blinn-Phong lighting (over/under only; elsewhere it is skipped),
``i`` toggles isosurfaces (``compositing="iso"``, 3D slicing; one surface in the middle of the
data range unless iso values were given), ``,``/``.`` move the iso values down/up by
:data:`ISO_STEP` of the data range,
``j`` toggles stochastic jittering, ``f`` steps the slabs per fragment (1, 2, 4, 8: the same
image, fewer fragments; docs/slabs.md), ``k`` toggles a clip plane facing the eye through the orbit
centre (it cuts away the near half), ``[``/``]`` move that plane towards/away from the eye,
``v`` steps through the named views (:data:`VIEW_CYCLE`: anterior, left, posterior, right,
superior, inferior; the patient frame, azimuth about the superior axis), ``a`` returns to the
anterior view, ``s`` saves a screenshot, ``q``/Esc closes.  The title shows the frame time.
Zooming in far enough (perspective) flies into the volume: drawing starts at the near plane.

:class:`ViewState` holds the interactive state without any GL, so scripted event sequences
(``--script``) and tests drive exactly what the mouse and keys drive.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import replace

import numpy as np

from preint.atomic import check_writable
from preint.errors import InputError

from slicer.app.picking import scalar_at_pixel
from slicer.app.viewer_ui import PanelHost
from slicer.io.image import save_png_pixels
from slicer.model.camera import PATIENT_FRAME, VIEWS, Camera
from slicer.model.compositing import ModeView, mode_names
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Clipping, Isosurfaces, Sampling
from slicer.planning.frameplan import resolve_sampling, resolve_slabs_per_fragment

__all__ = ["ViewState", "Viewer", "run_viewer", "parse_script",
           "DRAG_DEGREES_PER_PIXEL", "ZOOM_PER_WHEEL_STEP", "SLICE_STEP", "CLIP_STEP", "VIEW_CYCLE",
           "ISO_STEP"]

#: Orbit speed: a drag across 100 pixels turns the view 40 degrees.
DRAG_DEGREES_PER_PIXEL = 0.4
#: Each wheel step magnifies by this factor (negative steps shrink).
ZOOM_PER_WHEEL_STEP = 1.1
#: ``[``/``]`` move the viewer's clip plane by this fraction of the volume's diagonal.
CLIP_STEP = 0.025
#: ``+`` multiplies the slice count (or rate) by this, ``-`` divides by it.
SLICE_STEP = 1.25
#: ``f`` steps through these slabs per fragment (Sampling.slabs_per_fragment).
PACK_CYCLE = (1, 2, 4, 8)
#: "c" steps through the modes in this order, those whose row says ``cycle`` ("iso" has its own
#: key, "i"; a live view of :data:`slicer.model.compositing.MODES`).
COMPOSITING_CYCLE = mode_names(lambda m: m.cycle)
#: ``,``/``.`` move the iso values by this fraction of the data range.
ISO_STEP = 0.01
#: "v" steps through the named views in this order (slicer.model.camera.VIEWS).
VIEW_CYCLE = ("anterior", "left", "posterior", "right", "superior", "inferior")
#: The blit shader's ``u_mode`` per finish (slicer.gl.passes.FINISHES, on the GPU).
BLIT_FINISHES = {"rgba": 0, "scalar": 1, "mean": 2}
#: How the blit shader finishes the renderer's raw target, per mode (from its row's finish).
BLIT_MODES = ModeView(lambda m: BLIT_FINISHES[m.finish])


class ViewState:
    """What the viewer shows: the orbit camera and the frame's option objects.

    Parameters
    ----------
    extent : (3,) float
        The volume's extent in world units (the camera is refitted to it on zoom).
    camera : Camera
        The starting view; its azimuth, elevation, roll, projection, fov, size, target and
        orbit frame are kept (the framing is the bounding sphere's: steady while orbiting).
    sampling : slicer.model.options.Sampling
        Method, slicing, compositing, slices/rate, jitter; keys change it with
        :func:`dataclasses.replace`.
    classification : slicer.model.options.Classification, optional
        TF, table options, lighting ("l" toggles it), iso values (kept as :attr:`iso`,
        drawn with ``compositing="iso"``).
    zoom : float
        The starting magnification relative to :meth:`Camera.fit`.
    data_range : (lo, hi) or callable returning it, optional
        The data's range in its units: where ``,``/``.`` move the iso values and the
        default surface lies (called only when needed).
    """

    def __init__(self, extent, camera, sampling=Sampling(), classification=Classification(), *,
                 zoom=1.0, data_range=None):
        self.extent = np.asarray(extent, dtype=np.float64)
        self.width, self.height = camera.width, camera.height
        self.azimuth, self.elevation, self.roll = camera.azimuth, camera.elevation, camera.roll
        self.projection, self.fov, self.target = camera.projection, camera.fov, camera.target
        self.frame, self.view = camera.frame, None
        self.zoom = float(zoom)
        self.sampling, self.classification = sampling, replace(classification, iso=None)
        #: The isosurfaces of "iso" frames (None: made from the data range when first needed).
        self.iso = classification.iso
        self._data_range = data_range
        self._before_iso = "over" if sampling.compositing == "iso" else sampling.compositing
        # What "l" switches on: the given lighting, else the defaults.
        self._lighting = classification.lighting or Lighting()
        #: The "k" clip plane ``(nx, ny, nz, d)`` (world, keeps ``n . p >= d``), or None.
        self.clip_plane = None
        self.screenshot_requested = False
        self.quit_requested = False

    def camera(self) -> Camera:
        """The camera for the current state (refitted to the volume at the current zoom)."""
        return Camera.fit(self.extent, width=self.width, height=self.height, azimuth=self.azimuth,
                          elevation=self.elevation, roll=self.roll, projection=self.projection,
                          fov=self.fov, zoom=self.zoom, target=self.target, frame=self.frame,
                          framing="sphere")

    # -- events -----------------------------------------------------------------------------
    def drag(self, dx, dy):
        """Mouse drag by ``(dx, dy)`` window pixels (y down): the eye moves against the drag.

        Dragging right turns the volume right (azimuth decreases); dragging down shows more
        of its top (elevation increases, clamped to +-90 degrees).
        """
        self.azimuth = (self.azimuth - DRAG_DEGREES_PER_PIXEL * dx + 180.0) % 360.0 - 180.0
        self.elevation = min(90.0, max(-90.0, self.elevation + DRAG_DEGREES_PER_PIXEL * dy))
        self.view = None

    def show_view(self, name):
        """Jump to a named view (:data:`slicer.model.camera.VIEWS`): the patient frame, roll 0."""
        self.frame, self.view, self.roll = PATIENT_FRAME, name, 0.0
        self.azimuth, self.elevation = VIEWS[name]

    def wheel(self, steps):
        """Wheel ``steps`` (positive: zoom in by ``ZOOM_PER_WHEEL_STEP`` per step)."""
        self.zoom *= ZOOM_PER_WHEEL_STEP ** steps

    def _sampling_change(self, name):
        """The :class:`Sampling` fields key ``name`` changes, or None."""
        s = self.sampling
        if name in ("2", "3"):
            return {"slicing": name + "d"}
        if name in ("p", "r"):
            return {"method": "preint" if name == "p" else "riemann"}
        if name == "c":
            i = COMPOSITING_CYCLE.index(s.compositing) if s.compositing in COMPOSITING_CYCLE else -1
            return {"compositing": COMPOSITING_CYCLE[(i + 1) % len(COMPOSITING_CYCLE)]}
        if name == "i":
            if s.compositing == "iso":
                return {"compositing": self._before_iso}
            self._before_iso = s.compositing
            return {"compositing": "iso", "slicing": "3d"}
        if name in ("+", "=", "-"):
            factor = SLICE_STEP if name != "-" else 1.0 / SLICE_STEP
            if s.slices:
                return {"slices": max(1, int(round(s.slices * factor)))}
            return {"rate": resolve_sampling(s).rate * factor}     # from the rate drawn ("auto" resolved)
        if name == "j":
            return {"jitter": not s.jitter}
        if name == "f" and s.adaptive is None:
            # Slabs per fragment: the same image, fewer fragments (docs/slabs.md).
            n = resolve_slabs_per_fragment(s)       # the viewer's renderer runs its own main
            i = PACK_CYCLE.index(n) if n in PACK_CYCLE else -1
            return {"slabs_per_fragment": PACK_CYCLE[(i + 1) % len(PACK_CYCLE)]}
        return None

    def _clip_key(self, name):
        """``k`` toggles the clip plane facing the eye through the orbit centre; ``[``/``]`` move it."""
        if name == "k":
            if self.clip_plane is not None:
                self.clip_plane = None
            else:
                normal = self.camera().view_direction           # keeps what lies beyond
                self.clip_plane = Clipping.plane(point=self.target, normal=normal)
            return True
        if self.clip_plane is None:
            return False
        step = CLIP_STEP * float(np.linalg.norm(self.extent)) * (1.0 if name == "]" else -1.0)
        self.clip_plane = self.clip_plane[:3] + (self.clip_plane[3] + step,)
        return True

    def data_range(self):
        """``(lo, hi)`` of the data (data units), or None when the viewer was given none."""
        if callable(self._data_range):
            self._data_range = tuple(float(v) for v in self._data_range())
        return self._data_range

    def isosurfaces(self):
        """The surfaces "iso" draws: the given ones, else one in the middle of the data range."""
        if self.iso is None and self.data_range() is not None:
            lo, hi = self.data_range()
            self.iso = Isosurfaces(values=[0.5 * (lo + hi)])
        return self.iso

    def set_iso_value(self, value, index=0):
        """Put surface ``index`` at ``value`` (data units, clamped to the data range)."""
        iso = self.isosurfaces()
        if iso is None:
            return False
        if self.data_range() is not None:
            lo, hi = self.data_range()
            value = min(max(float(value), lo), hi)
        values = list(iso.values)
        if value == values[index] or value in values:
            return False
        values[index] = value
        self.iso = replace(iso, values=values)
        return True

    def move_iso(self, fraction):
        """Move every iso value by ``fraction`` of the data range (none if one would leave it)."""
        iso, rng = self.isosurfaces(), self.data_range()
        if iso is None or rng is None:
            return False
        step = fraction * (rng[1] - rng[0])
        values = [v + step for v in iso.values]
        if not all(rng[0] <= v <= rng[1] for v in values):
            return False
        self.iso = replace(iso, values=values)
        return True

    def key(self, name):
        """A key press by name (``"2"``, ``"3"``, ``"p"``, ``"r"``, ``"c"``, ``"i"``, ``","``, ``"."``,
        ``"+"``, ``"-"``, ``"l"``, ``"j"``, ``"f"``, ``"k"``, ``"["``, ``"]"``, ``"v"``, ``"a"``, ``"s"``,
        ``"q"``, ``"escape"``); returns True when it changed what is drawn."""
        change = self._sampling_change(name)
        if change is not None:
            self.sampling = replace(self.sampling, **change)
        elif name in ("k", "[", "]"):
            return self._clip_key(name)
        elif name in (",", "."):
            return self.move_iso((1.0 if name == "." else -1.0) * ISO_STEP)
        elif name == "l":
            self.classification = replace(
                self.classification, lighting=None if self.classification.lighting else self._lighting)
        elif name in ("v", "a"):
            at = VIEW_CYCLE.index(self.view) + 1 if self.view in VIEW_CYCLE else 0
            self.show_view("anterior" if name == "a" else VIEW_CYCLE[at % len(VIEW_CYCLE)])
        elif name == "s":
            self.screenshot_requested = True
            return False
        elif name in ("q", "escape"):
            self.quit_requested = True
            return False
        else:
            return False
        return True

    def apply(self, event):
        """Apply one parsed script event ``(kind, args)``; see :func:`parse_script`."""
        kind, args = event
        if kind == "drag":
            self.drag(*args)
        elif kind == "wheel":
            self.wheel(*args)
        else:
            self.key(*args)

    def frame_options(self):
        """``(classification, sampling)`` to render: lighting dropped where it does not apply."""
        c, s = self.classification, self.sampling
        if s.mode.iso:
            # Surfaces need 3D slicing; no lighting: the default one.
            c, s = replace(c, iso=self.isosurfaces()), replace(s, slicing="3d")
        elif c.lighting is not None and s.mode.lighting is None:
            c = replace(c, lighting=None)
        if self.clip_plane is not None:
            given = s.clipping or Clipping()
            planes = given.planes[:5] + (self.clip_plane,)  # the key's plane replaces a 6th
            s = replace(s, clipping=replace(given, planes=planes))
        return c, s

    def describe(self):
        """One line: view angles, zoom and renderer options (the values drawn: "auto" resolved)."""
        s = resolve_sampling(self.sampling)
        count = f"{s.slices} slices" if s.slices else f"rate {s.rate:.3g}"
        extra = "".join(f", {name}" for name, on in (("lit", self.frame_options()[0].lighting),
                                                     ("jitter", s.jitter)) if on)
        n = resolve_slabs_per_fragment(s)
        if n > 1:
            extra += f", {n} slabs/fragment"
        if self.clip_plane is not None:
            extra += f", clip {_fmt_plane(self.clip_plane)}"
        if s.mode.iso and self.iso is not None:
            extra += ", iso " + ", ".join(f"{v:.6g}" for v in self.iso.values)
        view = f"{self.view} view, " if self.view else ""
        return (f"{view}azimuth {self.azimuth:.6g}, elevation {self.elevation:.6g}, zoom {self.zoom:.6g}, "
                f"{s.method} {s.slicing} {s.compositing}, {count}{extra}")


def _fmt_plane(plane):
    return "(" + ", ".join(f"{v:.3g}" for v in plane[:3]) + f") . p >= {plane[3]:.4g}"


def parse_script(text):
    """Parse ``"drag DX DY; wheel N; key K"`` into a list of ``(kind, args)`` events.

    Pointer events for the panels: ``mouse X Y`` (move to window pixel, y down),
    ``down [B]``/``up [B]`` (button 0 left, 1 right), and ``undo`` (the TF editor's).

    Raises
    ------
    InputError
        Naming the first event that is not understood.
    """
    events = []
    for raw in (text or "").split(";"):
        words = raw.split()
        if not words:
            continue
        kind, args = words[0].lower(), words[1:]
        try:
            if kind == "drag" and len(args) == 2:
                events.append(("drag", (float(args[0]), float(args[1]))))
                continue
            if kind == "wheel" and len(args) == 1:
                events.append(("wheel", (float(args[0]),)))
                continue
            if kind == "mouse" and len(args) == 2:
                events.append(("mouse", (float(args[0]), float(args[1]))))
                continue
            if kind in ("down", "up") and len(args) <= 1 and (not args or args[0] in ("0", "1")):
                events.append((kind, (int(args[0]) if args else 0,)))
                continue
        except ValueError:
            pass
        if kind == "undo" and not args:
            events.append(("undo", ()))
            continue
        if kind == "key" and len(args) == 1:
            events.append(("key", (args[0].lower(),)))
            continue
        raise InputError(f"--script event {raw.strip()!r} is not understood; write 'drag DX DY', "
                         f"'wheel N', 'key K', 'mouse X Y', 'down [0|1]', 'up [0|1]' or 'undo', "
                         f"separated by ';'")
    for kind, args in events:
        if not all(math.isfinite(a) for a in args if isinstance(a, float)):
            raise InputError(f"--script event {kind} {args} needs finite numbers")
    return events


_GLFW_ERRORS = []


def _import_glfw():
    try:
        import glfw  # deferred: the view extra
    except ImportError:
        raise InputError("the viewer needs glfw; install it with `pip install preint-slicer[view]` "
                         "(or `pip install glfw`)") from None
    # Keep glfw's errors for our one-sentence messages instead of Python warnings on stderr.
    glfw.ERROR_REPORTING = "ignore"
    glfw.set_error_callback(lambda code, text: _GLFW_ERRORS.append(
        text.decode(errors="replace") if isinstance(text, bytes) else str(text)))
    return glfw


def _glfw_reason():
    return f" (glfw: {_GLFW_ERRORS[-1].rstrip('.')})" if _GLFW_ERRORS else ""


class Viewer:
    """A window that shows a volume and reacts to mouse and keys.

    Parameters
    ----------
    volume : slicer.model.volume.Volume
    classification : slicer.model.options.Classification
        The TF and its options.
    sampling : slicer.model.options.Sampling
    camera : Camera
        The starting view; its size is the window size in pixels.
    background : (3,) float
        Linear RGB behind the volume.
    visible : bool
        Show the window (False keeps it hidden, e.g. for scripted screenshots).
    panels : bool
        Dear ImGui panels (:mod:`slicer.app.viewer_ui`: the TF editor, options, readout);
        needs imgui-bundle (the ``view`` extra).  With panels the renderer keeps a
        live table (``Renderer(live_tables=True)``): TF edits re-bake only what they change.
    """

    def __init__(self, volume, classification, sampling=Sampling(), *, camera,
                 background=(0.0, 0.0, 0.0), zoom=1.0, visible=True, panels=False):
        glfw = self._glfw = _import_glfw()
        # deferred: moderngl and Numba load only when a window opens, not for `slicer --help`
        from slicer.gl.context import ContextError, create_window_context
        from slicer.gl.glsl import program_sources  # deferred: imports moderngl
        from slicer.engine.renderer import Renderer  # deferred: imports moderngl and Numba

        self.volume = volume
        self.state = ViewState(volume.extent, camera, sampling, classification, zoom=zoom,
                               data_range=lambda: volume.data_range)
        self.background = tuple(float(c) for c in background)
        if not glfw.init():
            raise ContextError(f"could not open a window{_glfw_reason()}; set DISPLAY to a running "
                               f"X server, or run under a virtual one (e.g. `xvfb-run slicer "
                               f"view ...`)")
        self._window = None
        try:
            glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
            glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
            glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
            glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
            glfw.window_hint(glfw.VISIBLE, bool(visible))
            glfw.window_hint(glfw.RESIZABLE, False)
            self._window = glfw.create_window(camera.width, camera.height, "slicer", None, None)
            if not self._window:
                raise ContextError(f"glfw could not open a window with an OpenGL 3.3 core context"
                                   f"{_glfw_reason()}; install Mesa (`apt-get install "
                                   f"libgl1-mesa-dri`) or a GPU driver")
            glfw.make_context_current(self._window)
            glfw.swap_interval(0)
            self.ctx = create_window_context()
            self.renderer = Renderer(ctx=self.ctx, live_tables=bool(panels))
            vertex, fragment = program_sources("viewer_blit")
            self._program = self.ctx.program(vertex_shader=vertex, fragment_shader=fragment)
            self._vao = self.ctx.vertex_array(self._program, [])
            self.panels = _panel_host(self.ctx, volume, self.state, camera) if panels else None
        except BaseException:
            self._close_window()
            raise
        self._last_cursor = None
        self._cursor_pos = (0.0, 0.0)
        self._frame_info = None
        self.readout = {}
        self.frame_ms = float("nan")
        self.frames_drawn = 0
        self._dirty = True
        glfw.set_cursor_pos_callback(self._window, self._on_cursor)
        glfw.set_mouse_button_callback(self._window, self._on_button)
        glfw.set_scroll_callback(self._window, self._on_scroll)
        glfw.set_char_callback(self._window, self._on_char)
        glfw.set_key_callback(self._window, self._on_key)

    # -- input: glfw callbacks and script events take the same path --------------------------
    def pointer_button(self, button, down):
        """Mouse button ``button`` (0 left, 1 right) pressed or released at the cursor."""
        if self.panels is not None:
            self.panels.mouse_button(button, down)
            if down and self.panels.wants_mouse:
                return
        if button == 0:
            self._last_cursor = self._cursor_pos if down else None

    def pointer_move(self, x, y):
        """The cursor moved to window pixel ``(x, y)`` (y down): orbits while the left button is held."""
        self._cursor_pos = (float(x), float(y))
        if self.panels is not None:
            self.panels.mouse_pos(x, y)
        if self._last_cursor is not None:
            x0, y0 = self._last_cursor
            self._last_cursor = (x, y)
            self.state.drag(x - x0, y - y0)
            self._dirty = True
        elif self.panels is not None and not self.panels.wants_mouse:
            self._pick(x, y)

    def _on_button(self, window, button, action, mods):
        self._cursor_pos = self._glfw.get_cursor_pos(window)
        self.pointer_button(button, action == self._glfw.PRESS)

    def _on_cursor(self, window, x, y):
        self.pointer_move(x, y)

    def _on_scroll(self, window, dx, dy):
        if self.panels is not None:
            self.panels.wheel(dx, dy)
            if self.panels.wants_mouse:
                return
        self.state.wheel(dy)
        self._dirty = True

    def _on_char(self, window, codepoint):
        if self.panels is not None:
            self.panels.char(codepoint)
            if self.panels.wants_keyboard:
                return
        # Characters (not key codes) so that '+' works on every keyboard layout.
        self._dirty |= self.state.key(chr(codepoint).lower())

    def _on_key(self, window, key, scancode, action, mods):
        glfw = self._glfw
        if self.panels is not None and action in (glfw.PRESS, glfw.RELEASE):
            names = {glfw.KEY_BACKSPACE: "backspace", glfw.KEY_ENTER: "enter", glfw.KEY_LEFT: "left_arrow",
                     glfw.KEY_RIGHT: "right_arrow", glfw.KEY_DELETE: "delete"}
            if key in names:
                self.panels.key(names[key], action == glfw.PRESS)
        if action != glfw.PRESS:
            return
        # Printable keys (keypad included) arrive through the char callback.
        if key == glfw.KEY_ESCAPE:
            self.state.key("escape")

    def _pick(self, x, y):
        info = self._frame_info
        if info is None or not self.state.sampling.classifies:
            return
        self.readout["cursor_scalar"] = scalar_at_pixel(
            self.volume, self.state.camera(), x, y, tf=self.state.classification.tf,
            scalar_range=info.scalar_range)

    # -- drawing ----------------------------------------------------------------------------
    def draw(self):
        """Render the current state and show it; returns the frame time in milliseconds.

        With panels, the panels are built first (an edit shows in this frame), and the
        volume is rendered again only when something changed (its target is kept).
        """
        glfw, ctx = self._glfw, self.ctx
        if self.panels is not None and self.panels.build(self.readout):
            self._dirty = True
        if self._dirty or self._frame_info is None or self.panels is None:
            self._render_volume()
        info = self._frame_info
        ctx.screen.use()
        fb_width, fb_height = glfw.get_framebuffer_size(self._window)
        ctx.viewport = (0, 0, fb_width, fb_height)
        ctx.disable(ctx.BLEND | ctx.DEPTH_TEST)
        self._texture.use(location=0)
        self._program["u_image"].value = 0
        self._program["u_mode"].value = BLIT_MODES[info.compositing]
        self._program["u_background"].value = self.background
        self._vao.render(ctx.TRIANGLES, vertices=3)
        if self.panels is not None:
            self.panels.render((fb_width, fb_height))
        ctx.finish()
        self.frames_drawn += 1
        slices = info.slices
        glfw.set_window_title(self._window, f"slicer - {self.volume.name} - {self.state.describe()}"
                                            f" ({slices} slices) - {self.frame_ms:.1f} ms")
        return self.frame_ms

    def _render_volume(self):
        t0 = time.perf_counter()
        frame = self.renderer.render(self.volume, self.state.camera(), *self.state.frame_options(),
                                     read=False)
        self.ctx.finish()
        self.frame_ms = 1000.0 * (time.perf_counter() - t0)
        self._frame_info, self._texture = frame.info, frame.texture
        info = frame.info
        self._dirty = False
        table = info.table
        self.readout.update(frame_ms=self.frame_ms, slices=info.slices,
                            bake_ms=None if table is None else table.bake_ms,
                            updated_fraction=None if table is None else table.updated_fraction)

    def screenshot(self):
        """The window's current pixels, ``(H, W, 3)`` uint8 sRGB, row 0 at the top."""
        width, height = self._glfw.get_framebuffer_size(self._window)
        data = self.ctx.screen.read(viewport=(0, 0, width, height), components=3)
        return np.frombuffer(data, dtype=np.uint8).reshape(height, width, 3)[::-1].copy()

    def save_screenshot(self, path, *, force=False):
        return save_png_pixels(path, self.screenshot(), force=force)

    # -- loops ------------------------------------------------------------------------------
    def run(self, *, frames=None, script=None, screenshot=None, force=False, out=sys.stdout):
        """Show frames until the window closes (or ``frames`` were drawn).

        Parameters
        ----------
        frames : int, optional
            Draw this many frames and return (scripted use).  Script events are applied one
            per frame, before it is drawn; at least ``len(script) + 1`` frames are drawn so
            the last event is seen.
        script : str or list, optional
            Events (see :func:`parse_script`).
        screenshot : str or Path, optional
            Where ``s`` saves; with ``frames``, also written after the last frame.
        """
        glfw = self._glfw
        events = parse_script(script) if isinstance(script, str) else list(script or [])
        if frames is not None:
            frames = max(int(frames), len(events) + 1)
        shots = 0
        while not glfw.window_should_close(self._window) and not self.state.quit_requested:
            if events:
                self.apply(events.pop(0))
            if self._dirty or frames is not None or self.panels is not None:
                self.draw()
                glfw.swap_buffers(self._window)
            if self.state.screenshot_requested:
                self.state.screenshot_requested = False
                target = screenshot or f"slicer-screenshot-{shots:03d}.png"
                shots += 1
                # Read the buffer we just showed: after the swap the front buffer holds it, so
                # draw again into the back buffer first.
                self.draw()
                self.save_screenshot(target, force=True if screenshot is None else force)
                glfw.swap_buffers(self._window)
                print(f"screenshot {target}", file=out)
            if frames is not None and self.frames_drawn >= frames:
                break
            if frames is None:
                glfw.wait_events_timeout(0.05)
            else:
                glfw.poll_events()
        if frames is not None and screenshot is not None:
            self.draw()
            self.save_screenshot(screenshot, force=force)
        print(f"view     {self.state.describe()}\n"
              f"frames   {self.frames_drawn}, last {self.frame_ms:.1f} ms"
              + (f"\nwrote    {screenshot}" if frames is not None and screenshot else ""), file=out)
        return 0

    def apply(self, event):
        """One parsed script event: pointer events go through :meth:`pointer_move` and
        :meth:`pointer_button` (and so through ImGui's input), the others to the state."""
        kind, args = event
        if kind == "mouse":
            self.pointer_move(*args)
        elif kind in ("down", "up"):
            self.pointer_button(int(args[0]), kind == "down")
        elif kind == "undo":
            if self.panels is not None:
                self._dirty |= self.panels.editor.undo()
                self.state.classification = replace(self.state.classification,
                                                    tf=self.panels.editor.transfer_function())
        else:
            self.state.apply(event)
            self._dirty = True

    def _close_window(self):
        glfw = self._glfw
        if self._window:
            glfw.destroy_window(self._window)
            self._window = None
        glfw.terminate()

    def close(self):
        """Release GL resources, close the window and end glfw."""
        for name in ("_vao", "_program"):
            obj = getattr(self, name, None)
            if obj is not None:
                obj.release()
                setattr(self, name, None)
        if getattr(self, "panels", None) is not None:
            self.panels.release()
            self.panels = None
        renderer = getattr(self, "renderer", None)
        if renderer is not None:
            renderer.release()
            self.renderer = None
        self._close_window()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _panel_host(ctx, volume, state, camera):
    try:
        import imgui_bundle  # noqa: F401  # deferred: the view extra, optional
    except ImportError:
        raise InputError("the viewer's panels need imgui-bundle; install it with `pip install "
                         "preint-slicer[view]`, or pass --no-panels") from None
    return PanelHost(ctx, volume, state, (camera.width, camera.height))


def run_viewer(volume, classification, sampling, *, camera, background=(0.0, 0.0, 0.0), zoom=1.0,
               **run):
    """Open a :class:`Viewer`, run it (``run``: :meth:`Viewer.run`'s options) and close it.

    The CLI's ``slicer view``.  Returns 0.
    """
    frames, script = run.get("frames"), run.get("script")
    screenshot, force = run.get("screenshot"), run.get("force", False)
    panels = run.get("panels", False)
    events = parse_script(script)  # validate before opening a window
    if screenshot is not None and frames is not None:
        check_writable(screenshot, force=force)
    # Always a visible window: an unmapped window's pixels are undefined, so screenshots of
    # scripted runs (under Xvfb in the tests) need it shown.
    with Viewer(volume, classification, sampling, camera=camera, background=background,
                zoom=zoom, panels=panels) as viewer:
        return viewer.run(frames=frames, script=events, screenshot=screenshot, force=force)
