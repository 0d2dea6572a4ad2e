"""Compositing modes as one table: what each mode reads, draws, blends and returns (no GL).

A mode is a :class:`Mode` row of :data:`MODES`; the layers read their part of it instead of
testing the mode's name: the options' checks and :data:`~slicer.model.options.COMPOSITING`
/ :data:`~slicer.model.options.CLASSIFYING`, the shader variant and blending
(:mod:`slicer.gl.passes`, the GL constants resolved there from the names here), the
drawing order, empty-brick and bound skipping and adaptive spacing
(:mod:`slicer.planning`), block compositing (:mod:`slicer.planning.blocks`), the finish of
the raw target (:func:`slicer.gl.passes.finish`, and the viewer's blit on the GPU), the
viewer's cycle and the CLI's choices and help.  A new mode is one :func:`register_mode`
call and, unless it reuses a built-in code path, its shader's ``main()``
(:attr:`Mode.fragment_main`).

The vocabularies below (:data:`FINISHES`, :data:`BLOCK_OPS`, ...) name what a row may say;
each layer implements the names it consumes, so a row only chooses among them.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from types import MappingProxyType

from preint.errors import InputError

__all__ = ["Mode", "MODES", "register_mode", "unregister_mode", "mode", "mode_names", "ModeNames",
           "ModeView", "spoken", "DEFAULT_CLEAR", "FINISHES", "BLOCK_OPS", "SKIP_RULES", "BOUNDS",
           "ADAPTIVE_RULES", "PIECES", "LIGHTINGS", "OVER_BLEND"]

#: Blending as moderngl names (``ctx.blend_func``, ``ctx.blend_equation``): premultiplied "over".
OVER_BLEND = (("ONE", "ONE_MINUS_SRC_ALPHA"), "FUNC_ADD")
#: ``(colour, index)`` clear values of the two render targets, unless a mode says otherwise.
DEFAULT_CLEAR = ((0.0,) * 4, (0.0,) * 4)
#: How the raw colour target becomes the frame's RGBA (:func:`slicer.gl.passes.finish`):
#: premultiplied RGBA as it is; grey = red where alpha > 0; grey = red / green where blue > 0.
FINISHES = ("rgba", "scalar", "mean")
#: How block images combine front to back (:func:`slicer.planning.blocks.composite`).
BLOCK_OPS = {"over": "over, front to back", "max": "maximum", "min": "minimum over covered blocks",
             "sum": "sum"}
#: Which bricks add nothing (:func:`slicer.planning.bricks.skip_mask`): none crossing an iso
#: value, zero extinction under the TF, the normalised scalar at the range's top or bottom.
SKIP_RULES = ("iso", "extinction", "top", "bottom")
#: Bound skipping (:mod:`slicer.gl.boundskip`): drawn by decreasing maxima or increasing minima.
BOUNDS = ("max", "min")
#: Per-brick slab multiples (:func:`slicer.planning.adaptive.brick_steps`): bricks with an
#: iso value at 1, the TF's error bound, the scalar's range, the error of its integral.
ADAPTIVE_RULES = ("iso", "extinction", "range", "integral")
#: What a node split cuts (``Sampling(split="nodes")``): pre-integrated pieces (the table's
#: length axis; pre-integration only) or pieces searched for iso hits.
PIECES = ("table", "hits")
#: Lighting: optional (``Classification.lighting``), or always (the default one when none is given).
LIGHTINGS = ("optional", "always")


@dataclass(frozen=True)
class Mode:
    """One compositing mode: every fact the layers read about it.

    Parameters
    ----------
    name : str
        ``Sampling(compositing=name)``, ``--compositing name``.
    summary : str
        What it shows, for the CLI's help ("name: summary").
    classifies : bool
        A transfer function (or table) classifies the scalar (True), or the normalised scalar
        ``t`` itself is composited (False: no TF needed; ``FrameInfo.method`` is None).
    define : str, optional
        The shader's ``#define`` naming its code path in ``shaders/slab.glsl`` (and the marking
        shaders); None: the method's, ``MODE_PREINT`` or ``MODE_RIEMANN``.  Unique per mode.
    blend : (planes, cap)
        Blending of the plane pass and of the cap pass, each ``(factors, equation)`` in
        moderngl's names (``(("ONE", "ONE_MINUS_SRC_ALPHA"), "FUNC_ADD")``; an equation may
        be a pair: colour, alpha); :mod:`slicer.gl.passes` resolves them.
    index_sign : float
        The index target's sign (-1: a ``MAX`` blend keeps the nearest plane).
    clear : ((4,) float, (4,) float)
        The colour and index targets' clear values.
    back_to_front : bool
        Planes and bricks are drawn back to front (else front to back).
    finish : str
        One of :data:`FINISHES`: how the raw target becomes RGBA.
    block : str, optional
        One of :data:`BLOCK_OPS`: how block images combine; None: no block compositing.
    skip : str, optional
        One of :data:`SKIP_RULES` (empty-brick skipping); None: no brick is skipped.
    empty_scalar : float, optional
        The scalar a streamed cap reads in a brick skipped as empty; None: such a segment
        adds nothing and is discarded.
    bound : str, optional
        One of :data:`BOUNDS`: bricked frames are drawn by bound (``skip_empty``); None: by
        visibility.
    adaptive : str, optional
        One of :data:`ADAPTIVE_RULES`; None: ``Sampling(adaptive=...)`` is refused.
    termination : str, optional
        Early ray termination applies, drawn as this mode (front to back: "over" is drawn as
        "under"); None: ``termination=True`` is refused.
    pieces : str, optional
        One of :data:`PIECES`: what ``split="nodes"`` cuts; None: the split does not apply.
    lighting : str, optional
        One of :data:`LIGHTINGS`; None: lighting is refused (the viewer drops it).
    iso : bool
        It draws the surfaces of ``Classification.iso`` (iso values, their hit search).
    cycle : bool
        The viewer's "c" key steps through it.
    bricks : bool
        It may be drawn in bricks (``bricks``, ``streaming``); False: refused.
    pack : bool
        Its shader integrates several slabs per fragment (``slabs_per_fragment`` > 1); False:
        refused, and "auto" is 1.
    fragment_main : str, optional
        GLSL replacing the ``main()`` of ``shaders/slab.glsl``'s fragment shader for this mode
        (the rest of the shader, ``value_at``, ``segment_cut``..., stays); None: the shader's own.
    """

    name: str
    summary: str
    classifies: bool
    define: str | None
    blend: tuple
    index_sign: float = 1.0
    clear: tuple = DEFAULT_CLEAR
    back_to_front: bool = True
    finish: str = "rgba"
    block: str | None = None
    skip: str | None = None
    empty_scalar: float | None = None
    bound: str | None = None
    adaptive: str | None = None
    termination: str | None = None
    pieces: str | None = None
    lighting: str | None = None
    iso: bool = False
    cycle: bool = True
    bricks: bool = True
    pack: bool = True
    fragment_main: str | None = None

    @property
    def grey(self) -> bool:
        """True where the frame is a grey scale of the normalised scalar (mip, minip, xray)."""
        return self.finish != "rgba"


_MIN_BLEND = (("ONE", "ONE"), ("MIN", "MAX"))
_MAX_BLEND = (("ONE", "ONE"), ("MAX", "MAX"))
_UNDER_BLEND = (("ONE_MINUS_DST_ALPHA", "ONE", "ONE_MINUS_DST_ALPHA", "ONE"), "FUNC_ADD")

_BUILT_IN = (
    Mode("over", "back-to-front", True, None, (OVER_BLEND, OVER_BLEND), block="over", skip="extinction",
         adaptive="extinction", termination="under", pieces="table", lighting="optional"),
    # Front to back; the cap, the nearest segment, goes in front with "over" blending.
    Mode("under", "front-to-back", True, None, (_UNDER_BLEND, OVER_BLEND), back_to_front=False,
         block="over", skip="extinction", adaptive="extinction", termination="under", pieces="table",
         lighting="optional"),
    Mode("mip", "maximum intensity", False, "MODE_MIP", (_MAX_BLEND, _MAX_BLEND), index_sign=-1.0,
         clear=((0.0,) * 4, (-1e9, -1e9, -1e9, 0.0)), finish="scalar", block="max", skip="bottom",
         empty_scalar=0.0, bound="max", adaptive="range"),
    Mode("minip", "minimum intensity", False, "MODE_MINIP", (_MIN_BLEND, _MIN_BLEND),
         clear=((1.0, 1.0, 1.0, 0.0), (1e9, 1e9, 1e9, 0.0)), finish="scalar", block="min", skip="top",
         empty_scalar=1.0, bound="min", adaptive="range"),
    # Adds through "over" with colour alpha 0, so that the index target (alpha 1) keeps the
    # last plane drawn, as in "over".
    Mode("xray", "attenuation only", False, "MODE_XRAY", (OVER_BLEND, OVER_BLEND), finish="mean",
         block="sum", skip="bottom", empty_scalar=0.0, adaptive="integral"),
    # Each segment's hits composited front to back in the shader, the segments back to front
    # by "over" (the nearest opaque hit covers the rest); "i" toggles it in the viewer.
    Mode("iso", "shaded surfaces at the --iso values", False, "MODE_ISO", (OVER_BLEND, OVER_BLEND),
         skip="iso", empty_scalar=0.0, adaptive="iso", pieces="hits", lighting="always", iso=True,
         cycle=False),
)

_MODES = {m.name: m for m in _BUILT_IN}
#: Every compositing mode by name, in the order they were registered (a read-only view).
MODES = MappingProxyType(_MODES)

_CHOICES = {"finish": FINISHES, "block": BLOCK_OPS, "skip": SKIP_RULES, "bound": BOUNDS,
            "adaptive": ADAPTIVE_RULES, "pieces": PIECES, "lighting": LIGHTINGS}


def register_mode(new):
    """Add a compositing mode to :data:`MODES` (after those there).

    Parameters
    ----------
    new : Mode

    Returns
    -------
    Mode
        ``new``.

    Raises
    ------
    ValueError
        For a name or shader define registered already, or a field outside its vocabulary
        (:data:`FINISHES`, :data:`BLOCK_OPS`, ...).
    """
    _check_mode(new)
    _MODES[new.name] = new
    return new


def unregister_mode(name):
    """Remove the mode ``name`` added by :func:`register_mode` (the built-in ones stay); return it."""
    if name not in _MODES or name in {m.name for m in _BUILT_IN}:
        added = [n for n in _MODES if n not in {m.name for m in _BUILT_IN}]
        raise ValueError(f"no compositing mode {name!r} was added by register_mode; added: "
                         f"{', '.join(added) or 'none'}")
    return _MODES.pop(name)


def _check_mode(new):
    if not isinstance(new, Mode):
        raise TypeError(f"register_mode needs a slicer.model.compositing.Mode, got {type(new).__name__}")
    if not (isinstance(new.name, str) and new.name.isidentifier()):
        raise ValueError(f"compositing mode name {new.name!r} must be a word (letters, digits, _)")
    if new.name in _MODES:
        raise ValueError(f"a compositing mode named {new.name!r} is registered already")
    taken = {m.define: m.name for m in _MODES.values() if m.define is not None}
    if new.define is None and not new.classifies:
        raise ValueError(f"mode {new.name!r} needs a shader define: only classifying modes use the "
                         "method's (MODE_PREINT / MODE_RIEMANN)")
    if new.define in taken:
        raise ValueError(f"shader define {new.define} of mode {new.name!r} is {taken[new.define]}'s already")
    for field in fields(Mode):
        allowed = _CHOICES.get(field.name)
        value = getattr(new, field.name)
        if allowed is not None and value is not None and value not in allowed:
            raise ValueError(f"{field.name}={value!r} of mode {new.name!r} is not known; choose one of "
                             f"{', '.join(map(repr, allowed))} or None")
    if new.finish is None:
        raise ValueError(f"mode {new.name!r} needs a finish, one of {', '.join(map(repr, FINISHES))}")
    if new.pieces == "table" and not new.classifies:
        raise ValueError(f"mode {new.name!r}: pre-integrated pieces need a classifying mode")
    if new.termination is not None and new.termination not in {*_MODES, new.name}:
        raise ValueError(f"mode {new.name!r} terminates as {new.termination!r}, which is not a mode")


def mode(name):
    """The :class:`Mode` named ``name``, else :class:`InputError` listing the modes."""
    try:
        return _MODES[name]
    except (KeyError, TypeError):
        raise InputError(f"compositing={name!r} is not known; choose one of "
                         f"{', '.join(map(repr, _MODES))}") from None


class ModeNames(Sequence):
    """The names of the registered modes that pass ``keep``, in order, read when used.

    A live tuple: registering or removing a mode changes it, so that names imported once
    (option choices, the CLI's, the viewer's cycle) follow the registry.  Compares equal to
    a tuple or list of the same names.
    """

    def __init__(self, keep=None):
        self._keep = keep

    def _names(self):
        return tuple(n for n, m in _MODES.items() if self._keep is None or self._keep(m))

    def __getitem__(self, index):
        return self._names()[index]

    def __len__(self):
        return len(self._names())

    def __eq__(self, other):
        if isinstance(other, (Sequence, ModeNames)) and not isinstance(other, str):
            return self._names() == tuple(other)
        return NotImplemented

    def __hash__(self):
        return hash(self._names())

    def __repr__(self):
        return repr(self._names())


class ModeView(Mapping):
    """``{name: fact(mode)}`` over the registered modes that pass ``keep``, read when used."""

    def __init__(self, fact, keep=None):
        self._fact, self._keep = fact, keep

    def _modes(self):
        return {n: m for n, m in _MODES.items() if self._keep is None or self._keep(m)}

    def __getitem__(self, name):
        return self._fact(self._modes()[name])

    def __iter__(self):
        return iter(self._modes())

    def __len__(self):
        return len(self._modes())

    def __repr__(self):
        return repr(dict(self))


def mode_names(keep=None):
    """:class:`ModeNames` of the modes passing ``keep`` (a predicate on :class:`Mode`; None: all)."""
    return ModeNames(keep)


def spoken(names, last="and", quote=False):
    """``"a, b and c"`` (``quote``: ``"'a', 'b' or 'c'"`` with ``last="or"``) for messages."""
    words = [repr(n) if quote else str(n) for n in names]
    if len(words) < 2:
        return "".join(words)
    return f"{', '.join(words[:-1])} {last} {words[-1]}"
