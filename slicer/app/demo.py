"""The built-in demo: Riemann sum vs pre-integrated compositing of one scene, side by side.

The Marschner–Lobb signal (values in [0, 1]) seen through the ``spikes`` preset (domain
[0, 1]: five narrow opaque peaks) is the classic case where sampling the transfer function once
per slice misses most of the peaks, so Riemann slicing shows broken rings and slice artefacts
while pre-integration draws closed shells at the same slice count.  A third panel renders the
pre-integrated image at many more slices, as a converged reference to compare both with.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from preint.atomic import check_writable
from preint.tfio import load_tf

from slicer.io import image
from slicer.io.synthetic import marschner_lobb
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling

__all__ = ["DEMO_PRESET", "DEMO_VIEW", "demo_scene", "render_demo", "save_demo"]

DEMO_PRESET = "spikes"
#: Orbit angles (degrees) that show the rings in perspective and the slow z sine across them.
DEMO_VIEW = {"azimuth": 30.0, "elevation": 25.0}
REFERENCE_FACTOR = 8
LABEL_HEIGHT = 24
GAP = 4
BACKGROUND = (0.0, 0.0, 0.0)


def demo_scene(n=41):
    """The demo volume and transfer function.

    Returns
    -------
    volume : slicer.model.volume.Volume
        ``marschner_lobb(n)``: float32 in [0, 1] on the box [-1, 1]^3.
    tf : preint.transfer.TransferFunction
        The ``spikes`` preset (domain [0, 1], matching the volume's values).
    """
    return marschner_lobb(n), load_tf(DEMO_PRESET)


def label_font(size):
    """The labels' font at ``size`` pixels (Pillow's default face)."""
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the small bitmap font
        return ImageFont.load_default()


def render_demo(*, size=320, slices=None, reference=True, renderer=None):
    """Render the demo panels and compose them into one labelled picture.

    Parameters
    ----------
    size : int
        Width and height of each panel in pixels.
    slices : int, optional
        Slices for both methods; default one slice per voxel (``rate=1``).
    reference : bool
        Add a third panel: pre-integrated at ``REFERENCE_FACTOR`` times the slices.
    renderer : slicer.engine.renderer.Renderer, optional
        Reuse an existing renderer (its GL context); one is created and released otherwise.

    Returns
    -------
    pixels : (LABEL_HEIGHT + size, n*size + (n-1)*GAP, 3) uint8 ndarray
        The composed sRGB picture, panels left to right: Riemann, pre-integrated[, reference].
    info : dict
        ``volume``, ``tf``, ``slices`` (the count both methods used), ``size``, ``labels``,
        ``panels`` (column ranges ``(x0, x1)`` of each panel; rows ``LABEL_HEIGHT`` to the end)
        and ``renders`` (the float RGBA renders, premultiplied).
    """
    # deferred: the renderer loads moderngl and Numba; `slicer --help` imports this module
    from slicer.engine.renderer import Renderer

    volume, tf = demo_scene()
    camera = Camera.fit(volume.extent, width=size, height=size, **DEMO_VIEW)
    classification = Classification(tf=tf)
    base = Sampling(slicing="3d", compositing="over", slices=slices)
    own = renderer is None
    renderer = Renderer() if own else renderer
    try:
        riemann = renderer.render(volume, camera, classification, replace(base, method="riemann"))
        count = riemann.info.slices
        frames = [riemann, renderer.render(volume, camera, classification, replace(base, method="preint"))]
        labels = [f"Riemann sum, {count} slices", f"pre-integrated, {count} slices"]
        if reference:
            fine = renderer.render(volume, camera, classification,
                                   replace(base, method="preint", slices=REFERENCE_FACTOR * int(count)))
            frames.append(fine)
            labels.append(f"pre-integrated, {fine.info.slices} slices (reference)")
    finally:
        if own:
            renderer.release()
    renders = [frame.image for frame in frames]
    pixels, panels = _compose(renders, labels, size)
    info = {"volume": volume.name, "tf": tf.name, "slices": count, "size": size,
            "labels": labels, "panels": panels, "renders": renders}
    return pixels, info


def _compose(renders, labels, size):
    """The panels side by side under their labels: ``(pixels, column ranges)``."""
    n = len(renders)
    canvas = Image.new("RGB", (n * size + (n - 1) * GAP, LABEL_HEIGHT + size), (40, 40, 40))
    draw = ImageDraw.Draw(canvas)
    font = label_font(13 if size >= 256 else 10)
    panels = []
    for k, (rgba, label) in enumerate(zip(renders, labels)):
        x0 = k * (size + GAP)
        canvas.paste(Image.fromarray(image.to_display(rgba, background=BACKGROUND), "RGB"),
                     (x0, LABEL_HEIGHT))
        draw.text((x0 + 6, LABEL_HEIGHT // 2), label, fill=(235, 235, 235), font=font, anchor="lm")
        panels.append((x0, x0 + size))
    return np.asarray(canvas), panels


def save_demo(path, *, size=320, slices=None, reference=True, force=False):
    """Render the demo and write it as a PNG (atomically); returns :func:`render_demo`'s info."""
    check_writable(path, force=force)
    pixels, info = render_demo(size=size, slices=slices, reference=reference)
    image.save_png_pixels(path, pixels, force=force)
    return info
