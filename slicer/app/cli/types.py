"""Argument types of the ``slicer`` command line: one number parser for every numeric option.

A :class:`Number` reads its text as Python's ``int()`` or ``float()`` would, then checks its
bounds in order; the first that fails names the text and the bound ("'0' must be >= 1").
argparse prints that as ``slicer render: argument --size: '0' must be >= 1``.
"""
from __future__ import annotations

import argparse
import math
import re

__all__ = ["Number", "NEGATIVE_NUMBER", "WHOLE", "COUNT", "SLABS_PER_FRAGMENT", "SAMPLES_OR_AUTO",
           "REAL", "FINITE", "POSITIVE", "NONNEGATIVE", "FOV", "UNIT", "rgb", "channel"]

#: Tokens that are negative numbers, not options: -1, -1.5, -.5, -1e3, -2.5E-4 (not -inf or
#: -nan, which stay options as in argparse).
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


class Number:
    """A number option's type: parsed, then its bounds checked.

    Parameters
    ----------
    kind : int or float
        How the text is read (``int()``: whole numbers only; ``float()``).
    *bounds : (callable, str)
        ``(test, reason)`` pairs checked in order on the value; the first ``test`` that is
        false fails with "'TEXT' reason".
    words : tuple of str
        Words taken as they are instead of a number (``"auto"``).
    finite : bool
        Floats only: refuse inf and nan ("must be finite") before the bounds.
    invalid : str, optional
        The message, formatted with the text, when it is not a number at all (default:
        "'TEXT' is not a whole number" or "'TEXT' is not a number").
    """

    def __init__(self, kind, *bounds, words=(), finite=True, invalid=None):
        self.kind, self.bounds, self.words, self.finite = kind, bounds, tuple(words), finite
        self.invalid = invalid or ("{!r} is not a whole number" if kind is int else "{!r} is not a number")

    def parse(self, text):
        """The value of ``text`` (or ``text`` itself, one of ``words``); ValueError says why not."""
        if text in self.words:
            return text
        try:
            value = self.kind(text)
        except ValueError:
            raise ValueError(self.invalid.format(text)) from None
        if self.finite and self.kind is float and not math.isfinite(value):
            raise ValueError(f"{text!r} must be finite")
        for test, reason in self.bounds:
            if not test(value):
                raise ValueError(f"{text!r} {reason}")
        return value

    def __call__(self, text):
        """argparse's ``type=``: :meth:`parse`, its reason as argparse's message."""
        try:
            return self.parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None


_AT_LEAST_ONE = (lambda v: v >= 1, "must be >= 1")

#: Any whole number, worded as argparse words ``type=int`` (--time, --seed, --loop, ...).
WHOLE = Number(int, invalid="invalid int value: {!r}")
#: A whole number >= 1 (--slices, --frames, --size, --workers, ...).
COUNT = Number(int, _AT_LEAST_ONE)
#: --slabs-per-fragment: a whole number >= 1 or "auto".
SLABS_PER_FRAGMENT = Number(int, _AT_LEAST_ONE, words=("auto",))
#: --table-size and --length-samples: samples of the TF (>= 2) or "auto".
SAMPLES_OR_AUTO = Number(int, _AT_LEAST_ONE, (lambda v: v >= 2, "must be >= 2 (samples of the TF)"),
                         words=("auto",))
#: Any float, inf and nan included (--range: its own message names both ends).
REAL = Number(float, finite=False)
#: A finite number (angles, iso values, crop bounds, clip planes, --level, --adaptive).
FINITE = Number(float)
#: A finite number > 0 (--spacing, --rate, --zoom, --window, --fps, --shininess).
POSITIVE = Number(float, (lambda v: v > 0, "must be a finite number > 0"))
#: A finite number >= 0 (the shading coefficients).
NONNEGATIVE = Number(float, (lambda v: v >= 0, "must be a number >= 0"))
#: --fov: a full field of view in degrees.
FOV = Number(float, (lambda v: 0 < v < 180, "must be in (0, 180) degrees"))
#: A colour component in [0, 1].
UNIT = Number(float, (lambda v: 0.0 <= v <= 1.0, "must be in [0, 1]"))


def rgb(text):
    """--iso-color: ``R,G,B``, each in [0, 1]."""
    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise ValueError(text)
        return tuple(UNIT.parse(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not R,G,B with each in [0, 1] "
                                         "(e.g. 0.9,0.8,0.7)") from None


def channel(text):
    """--channel: an index when it is a whole number, else a label (an OME-Zarr channel name)."""
    return WHOLE(text) if text.strip().lstrip("-").isdigit() else text
