"""Costs from the device in use: a short calibration, cached on disk per device.

A frame's time on a device is modelled as a linear sum (:meth:`CostTable.frame_cost`)::

    frame_s + planes · plane_s + fragments · (fragment_s + start_s)
            + slab_fragments · sample_s + uploaded_bytes · byte_s

``slab_fragments`` are the (pixel, slab) pairs integrated, ``fragments`` the fragments that
integrate them (``slab_fragments / slabs_per_fragment``), ``planes`` the polygons drawn;
``sample_s`` and ``start_s`` are the method's (pre-integrated: ``preint_sample_s`` per slab and
``preint_fragment_s`` per fragment for its first, front sample; Riemann: ``riemann_*``).
llvmpipe pays per sample what a GPU pays per byte: the same chooser weighs both with the
table of the device it runs on.

:func:`calibrate` measures the table with tiny real draws (``shaders/calibrate.glsl``:
planes drawn in one call and blended like the slab pass, fragments integrating a fixed number
of Riemann samples or pre-integrated slabs) and texture uploads, a fixed list of work
repeated in rounds while the budget lasts; each cost is the minimum over the rounds (the least
disturbed by other load).  :func:`load_costs` keeps one table per device key (GL renderer
string, GL version, llvmpipe's thread count) in ``$XDG_CACHE_HOME/preint-slicer/costs.json``
(``~/.cache`` without it) and calibrates only when the key is missing.  :func:`costs_for` is
what a chooser calls: an injected table wins (deterministic choices for tests and CI).
"""
from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import moderngl
import numpy as np

from preint.atomic import atomic_path
from preint.errors import InputError
from slicer.gl.glsl import compile_program, program_sources
from slicer.model.options import METHODS

__all__ = ["CostTable", "DeviceKey", "device_key", "calibrate", "load_costs", "costs_for",
           "cache_path", "CALIBRATION_VERSION"]

#: Bumped when the measured kernels change: tables of an older calibration are measured again.
CALIBRATION_VERSION = 1
#: The cache file under the user's cache directory.
CACHE_FILE = Path("preint-slicer") / "costs.json"
_SIZE = 256           # the target's edge (pixels): 16 of llvmpipe's 64-pixel tiles keep its threads busy
_FULL_PLANES = 8      # full-target planes per draw
_TINY = (64, 1024)    # 2x2-pixel planes per draw: the per-plane cost from their difference
_SLABS = (2, 10)      # samples per fragment: the per-sample cost from their difference
_UPLOADS = (32, 128)  # edges of the half-float 3D textures written: the per-byte cost
_ROUNDS = 5           # rounds of the whole list at most; the first always runs
_FLOOR = 1e-15        # a cost at or below timing noise: tiny and positive, never 0


@dataclass(frozen=True)
class DeviceKey:
    """What a cost table belongs to: the GL renderer string and version, llvmpipe's threads.

    ``threads`` is ``LP_NUM_THREADS`` (else ``os.cpu_count()``) on llvmpipe, None elsewhere.
    """

    renderer: str
    version: str
    threads: int | None

    def text(self):
        """The key as one string (the cache's key)."""
        return f"{self.renderer} | {self.version} | threads={self.threads}"


def device_key(ctx):
    """The :class:`DeviceKey` of a moderngl context."""
    with ctx:                          # glGetString answers only while the context is current
        info = dict(ctx.info)
    renderer = str(info.get("GL_RENDERER", "unknown"))
    threads = None
    if "llvmpipe" in renderer.lower():
        env = os.environ.get("LP_NUM_THREADS", "").strip()
        threads = int(env) if env.isdigit() else os.cpu_count()
    return DeviceKey(renderer, str(info.get("GL_VERSION", "unknown")), threads)


@dataclass(frozen=True)
class CostTable:
    """Seconds per unit of a frame's work on one device (the module docstring's model).

    Parameters
    ----------
    preint_sample_s, riemann_sample_s : float
        Per slab-fragment: one pre-integrated slab (volume fetch and table fetch), one
        Riemann sample (volume fetch and TF fetch).
    fragment_s : float
        Fixed cost of a fragment, whatever it integrates (rasterising, blending, its setup).
    plane_s : float
        Per plane (polygon) drawn, its few fragments aside.
    byte_s : float
        Per byte uploaded to a texture.
    key : DeviceKey
        The device measured (or a made-up one for an injected table).
    frame_s : float
        Fixed cost of a frame (submission, finish); the same for every candidate of a frame.
    preint_fragment_s, riemann_fragment_s : float
        A method's own cost per fragment beyond ``fragment_s``, whatever its slabs (a
        pre-integrated fragment's front sample, a loop's setup): what packing several slabs
        into a fragment saves besides ``fragment_s``.
    seconds : float
        How long the calibration took (0 for a table that was not measured).
    rounds : int
        Rounds of the calibration's work that the costs are the minimum of.

    Raises
    ------
    InputError
        Naming a cost that is not a finite number >= 0 (the five costs before ``key`` > 0).
    """

    preint_sample_s: float
    riemann_sample_s: float
    fragment_s: float
    plane_s: float
    byte_s: float
    key: DeviceKey
    frame_s: float = 0.0
    preint_fragment_s: float = 0.0
    riemann_fragment_s: float = 0.0
    seconds: float = 0.0
    rounds: int = 0

    def __post_init__(self):
        for name in ("preint_sample_s", "riemann_sample_s", "fragment_s", "plane_s", "byte_s",
                     "frame_s", "preint_fragment_s", "riemann_fragment_s", "seconds"):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            positive = name.endswith("sample_s") or name in ("fragment_s", "plane_s", "byte_s")
            if not ok or value < 0 or (positive and value == 0):
                bound = "above 0" if positive else ">= 0"
                raise InputError(f"{name}={value!r} must be a finite number of seconds {bound}")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.key, DeviceKey):
            raise InputError(f"key={self.key!r} must be a DeviceKey")

    def sample_s(self, method):
        """Seconds per slab-fragment of ``method`` ("preint" or "riemann")."""
        if method not in METHODS:
            raise InputError(f"method={method!r} is not known; choose one of {', '.join(map(repr, METHODS))}")
        return self.preint_sample_s if method == "preint" else self.riemann_sample_s

    def start_s(self, method):
        """Seconds per fragment of ``method`` beyond ``fragment_s`` (its first sample, its setup)."""
        self.sample_s(method)          # the method's check
        return self.preint_fragment_s if method == "preint" else self.riemann_fragment_s

    def frame_cost(self, *, method, slab_fragments, planes, slabs_per_fragment=1, uploaded_bytes=0):
        """The modelled time (seconds) of a frame's work.

        Parameters
        ----------
        method : {"preint", "riemann"}
        slab_fragments : float
            (pixel, slab) pairs integrated: covered pixels times slabs along their rays.
        planes : int
            Polygons drawn (slice planes, per brick when bricked).
        slabs_per_fragment : int
            Slabs each fragment integrates (``Sampling.slabs_per_fragment``).
        uploaded_bytes : int
            Texture bytes uploaded for the frame (0 when everything is resident).

        Returns
        -------
        float
            ``frame_s + planes·plane_s + slab_fragments/slabs_per_fragment·(fragment_s
            + start_s(method)) + slab_fragments·sample_s(method) + uploaded_bytes·byte_s``.
        """
        if slabs_per_fragment < 1:
            raise InputError(f"slabs_per_fragment={slabs_per_fragment!r} must be >= 1")
        return (self.frame_s + planes * self.plane_s
                + slab_fragments / slabs_per_fragment * (self.fragment_s + self.start_s(method))
                + slab_fragments * self.sample_s(method) + uploaded_bytes * self.byte_s)

    def as_dict(self):
        """The table as plain JSON-ready values."""
        return asdict(self)

    @classmethod
    def from_dict(cls, record):
        """The table of :meth:`as_dict`'s record; InputError when it is not one."""
        try:
            names = {f.name for f in fields(cls)}
            values = {k: v for k, v in record.items() if k in names}
            values["key"] = DeviceKey(**record["key"])
            return cls(**values)
        except (TypeError, KeyError, AttributeError) as exc:
            raise InputError(f"not a cost table ({type(exc).__name__}: {exc})") from None


# -- measuring ---------------------------------------------------------------------------------
def _planes(count, half_width):
    """``count`` axis-aligned squares of ``2·half_width`` in clip space, depths spread over [0, 1)."""
    quad = np.array([(-1, -1), (1, -1), (1, 1), (-1, -1), (1, 1), (-1, 1)], np.float32) * half_width
    depth = np.repeat(np.arange(count, dtype=np.float32) / count * 0.5, 6)
    xy = np.tile(quad, (count, 1))
    return np.column_stack([xy, depth]).astype(np.float32)


class _Bench:
    """The calibration's GL objects and its timed pieces of work (released by :meth:`release`)."""

    def __init__(self, ctx):
        self.ctx = ctx
        rng = np.random.default_rng(0)
        n = 64
        self.volume = ctx.texture3d((n, n, n), 1, rng.random((n, n, n), np.float32).astype("f2").tobytes(),
                                    dtype="f2")
        self.tf = ctx.texture((256, 1), 4, (rng.random((256, 4)) * 0.02).astype("f4").tobytes(), dtype="f4")
        self.table = ctx.texture3d((64, 64, 8), 4, (rng.random((8, 64, 64, 4)) * 0.02).astype("f2").tobytes(),
                                   dtype="f2")
        for t in (self.volume, self.tf, self.table):
            t.filter = moderngl.LINEAR, moderngl.LINEAR
        self.fbo = ctx.framebuffer([ctx.renderbuffer((_SIZE, _SIZE), 4, dtype="f4")])
        self.programs = {}
        for name, define in (("none", ()), ("riemann", ("SAMPLE_RIEMANN",)), ("preint", ("SAMPLE_PREINT",))):
            prog = compile_program(ctx, *program_sources("calibrate", define))
            for uniform, unit in (("u_volume", 0), ("u_tf", 1), ("u_table", 2)):
                if uniform in prog:
                    prog[uniform].value = unit
            if "u_step" in prog:
                prog["u_step"].value = 0.5 / _SLABS[-1]
            self.programs[name] = prog
        self.buffers = {"full": ctx.buffer(_planes(_FULL_PLANES, 1.0).tobytes()),
                        "tiny": ctx.buffer(_planes(_TINY[-1], 2.0 / _SIZE).tobytes())}
        self.vaos = {(p, b): ctx.vertex_array(prog, [(buf, "3f", "in_pos")])
                     for p, prog in self.programs.items() for b, buf in self.buffers.items()}
        self.uploads = {n: ctx.texture3d((n, n, n), 1, dtype="f2") for n in _UPLOADS}
        self.upload_data = {n: np.zeros((n, n, n), np.float16).tobytes() for n in _UPLOADS}

    def draw(self, program, planes, count, slabs=0):
        """Seconds to draw ``count`` planes of ``planes`` ("full"/"tiny") with ``program``, finished."""
        ctx = self.ctx
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0)
        self.volume.use(0)
        self.tf.use(1)
        self.table.use(2)
        prog = self.programs[program]
        if "u_slabs" in prog:
            prog["u_slabs"].value = slabs
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.finish()
        start = time.perf_counter()
        self.vaos[program, planes].render(moderngl.TRIANGLES, vertices=6 * count)
        ctx.finish()
        seconds = time.perf_counter() - start
        ctx.disable(moderngl.BLEND)
        return seconds

    def upload(self, edge):
        """Seconds to write a half-float ``edge``³ texture, finished."""
        self.ctx.finish()
        start = time.perf_counter()
        self.uploads[edge].write(self.upload_data[edge])
        self.ctx.finish()
        return time.perf_counter() - start

    def work(self):
        """The list of timed pieces: ``name -> callable``."""
        items = {f"tiny{c}": (lambda c=c: self.draw("none", "tiny", c)) for c in _TINY}
        items["full"] = lambda: self.draw("none", "full", _FULL_PLANES)
        for method in METHODS:
            for k in _SLABS:
                items[f"{method}{k}"] = lambda m=method, k=k: self.draw(m, "full", _FULL_PLANES, k)
        items.update({f"upload{n}": (lambda n=n: self.upload(n)) for n in _UPLOADS})
        return items

    def release(self):
        # moderngl re-binds the last used framebuffer later (a new framebuffer, the context's
        # exit), which fails once it is deleted: leave the context on the default framebuffer.
        self.ctx.detect_framebuffer(0).use()
        objects = (list(self.vaos.values()) + list(self.buffers.values()) + list(self.programs.values())
                   + list(self.uploads.values()) + [self.fbo, self.volume, self.tf, self.table])
        for obj in objects:
            obj.release()


def _costs(best):
    """The model's costs from the minimum times ``best`` (name -> seconds)."""
    frags = _SIZE * _SIZE
    # frame_s + P·plane_s + P·F·fragment_s for two counts of 2x2-pixel planes and the full planes.
    counts = [(c, 4 * c) for c in _TINY] + [(_FULL_PLANES, _FULL_PLANES * frags)]
    times = [best[f"tiny{c}"] for c in _TINY] + [best["full"]]
    system = np.array([[1.0, p, f] for p, f in counts])
    frame_s, plane_s, fragment_s = np.linalg.solve(system, np.array(times))
    drawn = _FULL_PLANES * frags
    samples = {m: (best[f"{m}{_SLABS[1]}"] - best[f"{m}{_SLABS[0]}"]) / (drawn * (_SLABS[1] - _SLABS[0]))
               for m in METHODS}
    # What is left of the fewer-slab draw after its samples and the plain fragments: the start.
    starts = {m: (best[f"{m}{_SLABS[0]}"] - best["full"]) / drawn - _SLABS[0] * samples[m] for m in METHODS}
    nbytes = [2 * n ** 3 for n in _UPLOADS]
    byte_s = (best[f"upload{_UPLOADS[1]}"] - best[f"upload{_UPLOADS[0]}"]) / (nbytes[1] - nbytes[0])
    floor = lambda v: max(float(v), _FLOOR)     # noqa: E731 - a difference under the noise
    return dict(preint_sample_s=floor(samples["preint"]), riemann_sample_s=floor(samples["riemann"]),
                fragment_s=floor(fragment_s), plane_s=floor(plane_s), byte_s=floor(byte_s),
                frame_s=max(float(frame_s), 0.0), preint_fragment_s=max(float(starts["preint"]), 0.0),
                riemann_fragment_s=max(float(starts["riemann"]), 0.0))


def calibrate(ctx, *, budget_s=2.0):
    """Measure the device's :class:`CostTable` with tiny real draws and uploads.

    Parameters
    ----------
    ctx : moderngl.Context
        The context frames will be drawn with (made current for the calibration).
    budget_s : float
        Wall-time bound (seconds): the fixed list of work runs once (compiling the three
        kernels first), then again in rounds (at most 5) while another round still fits.

    Returns
    -------
    CostTable
        Each cost from the minimum time of its pieces over the rounds; ``seconds`` the wall
        time spent, ``rounds`` the rounds run.
    """
    if not (isinstance(budget_s, (int, float)) and budget_s > 0):
        raise InputError(f"budget_s={budget_s!r} must be a positive number of seconds")
    start = time.perf_counter()
    with ctx:
        bench = _Bench(ctx)
        try:
            work = bench.work()
            for piece in work.values():      # warm up: llvmpipe compiles a variant at its first draw
                piece()
            best, rounds = {}, 0
            while rounds < _ROUNDS:
                round_start = time.perf_counter()
                for name, piece in work.items():
                    best[name] = min(best.get(name, math.inf), piece())
                rounds += 1
                spent = time.perf_counter() - start
                if spent + (time.perf_counter() - round_start) > budget_s:
                    break
        finally:
            bench.release()
    return CostTable(**_costs(best), key=device_key(ctx), seconds=time.perf_counter() - start,
                     rounds=rounds)


# -- the cache ---------------------------------------------------------------------------------
def cache_path(cache_dir=None):
    """The cost cache file: ``cache_dir/costs.json``, else under ``$XDG_CACHE_HOME`` or ``~/.cache``."""
    if cache_dir is not None:
        return Path(cache_dir) / CACHE_FILE.name
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / CACHE_FILE


def _read_cache(path):
    """The cache's ``{key text: record}``; ``{}`` for a missing file, a warning for a damaged one."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    except OSError as exc:
        warnings.warn(f"cost cache {str(path)!r} cannot be read ({exc}); measuring the device again",
                      stacklevel=3)
        return {}
    try:
        data = json.loads(text)
        if not isinstance(data, dict) or not isinstance(data.get("tables"), dict):
            raise ValueError("no 'tables' object")
        return data["tables"]
    except ValueError as exc:
        warnings.warn(f"cost cache {str(path)!r} is damaged ({exc}); measuring the device again "
                      "and rewriting it", stacklevel=3)
        return None


def _write_cache(path, tables):
    """Replace the cache file atomically; a cache that cannot be written is a warning, not an error."""
    text = json.dumps({"calibration_version": CALIBRATION_VERSION, "tables": tables}, indent=1, sort_keys=True)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path, force=True) as tmp:
            with open(tmp, "w", encoding="utf-8") as f:
                f.write(text + "\n")
    except (OSError, InputError) as exc:
        warnings.warn(f"cost cache {str(path)!r} cannot be written ({exc}); the device will be "
                      "measured again next time", stacklevel=3)


def load_costs(ctx, *, cache_dir=None, measure=calibrate):
    """The cached :class:`CostTable` of this device, calibrating (and caching) when missing.

    Parameters
    ----------
    ctx : moderngl.Context
    cache_dir : str or Path, optional
        Folder of the cache file (default ``$XDG_CACHE_HOME/preint-slicer``, ``~/.cache``
        without the variable).
    measure : callable
        ``measure(ctx) -> CostTable``, called only when the cache has no table for this
        device key (and calibration version); :func:`calibrate` by default.

    Returns
    -------
    CostTable

    Notes
    -----
    A damaged file (not JSON, not the cache's layout) or a damaged entry is ignored with a
    warning and rewritten; the file is replaced atomically (:func:`preint.atomic.atomic_path`),
    so a reader never sees half of it.
    """
    path = cache_path(cache_dir)
    key = device_key(ctx)
    tables = _read_cache(path)
    damaged = tables is None
    tables = {} if damaged else tables
    record = tables.get(key.text())
    if isinstance(record, dict) and record.get("calibration_version") == CALIBRATION_VERSION:
        try:
            return CostTable.from_dict(record["table"])
        except (InputError, KeyError, TypeError) as exc:
            warnings.warn(f"cost cache {str(path)!r} has a damaged entry for {key.text()!r} ({exc}); "
                          "measuring the device again", stacklevel=2)
    table = measure(ctx)
    tables[key.text()] = {"calibration_version": CALIBRATION_VERSION, "table": table.as_dict()}
    _write_cache(path, tables)
    return table


def costs_for(ctx, costs=None, *, cache_dir=None):
    """The table a chooser weighs: ``costs`` when given (deterministic), else :func:`load_costs`.

    Parameters
    ----------
    ctx : moderngl.Context or None
        Needed only without ``costs``.
    costs : CostTable, optional
        An injected table (tests, CI, a user's own measurements); the device is not consulted.
    cache_dir : str or Path, optional
        As in :func:`load_costs`.
    """
    if costs is not None:
        if not isinstance(costs, CostTable):
            raise InputError(f"costs={costs!r} must be a CostTable")
        return costs
    if ctx is None:
        raise InputError("costs_for needs a GL context or an injected CostTable (costs=...)")
    return load_costs(ctx, cache_dir=cache_dir)
