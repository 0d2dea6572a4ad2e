"""Make the named-view pictures in docs/images (run from the repository root).

    python3 docs/make_images.py [--only phantom|mri|presets|iso] [--size 256]

* ``ct_head_views.png``: the default CT phantom (``slicer.io.synthetic.ct_head()``, stored LPS)
  in the anterior, left and superior views, ``ct-skin`` (top) and ``ct-bone`` (bottom), lit.
* ``colin27_views.png``: the colin27 T1 MRI (``../shared/data/mri_colin27_t1.nii.gz``, RAS) in
  the same views, ``mri-t1`` lit (top) and MIP (bottom).  Skipped when the file is absent:
  the committed PNG is what the docs show; nothing needs ``../shared`` at run time.
* ``ct_head_presets.png``, ``ct_head_bone.png``, ``ct_head_skin.png``: the phantom with every
  CT preset from the front and from the patient's left (docs/transfer-functions.md).
* ``iso_ct_head.png``: the phantom's isosurfaces (``compositing="iso"``, docs/isosurfaces.md) in
  the same views: skin (-300 HU) opaque (top); skin at opacity 0.35 over bone (400 HU) (bottom).

* ``ct_head_views_crop.png``, ``colin27_views_crop.png``: the same views with a world crop
  box (:data:`CROP`, patient mm about the head's centre) that keeps the patient's right half
  below a cut 20 mm above the centre: the left view shows the mid-sagittal cut, the superior
  view the axial cut.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from preint import get_preset  # noqa: E402
from slicer import Camera  # noqa: E402
from slicer.io import image  # noqa: E402
from slicer.app.demo import label_font  # noqa: E402
from slicer.model.lighting import Lighting  # noqa: E402
from slicer.model.options import Clipping, Isosurfaces  # noqa: E402
from slicer.engine.renderer import Renderer, render  # noqa: E402

IMAGES = ROOT / "docs" / "images"
COLIN = ROOT.parent / "shared" / "data" / "mri_colin27_t1.nii.gz"
VIEWS = ("anterior", "left", "superior")
CT_PRESETS = ("ct-bone", "ct-skin", "ct-soft-tissue", "ct-lung", "ct-angio")
LIT = {"ct-bone", "ct-skin", "ct-angio", "mri-t1"}
BACKGROUND = (0.0, 0.0, 0.0)
LABEL = 22
#: The crop (world mm from the centre): the patient's right half (x >= 0; +x is the patient's
#: right), up to 20 mm above the centre: a left-side observer looks at the mid-sagittal cut.
CROP = (0.0, 400.0, -400.0, 400.0, -400.0, 20.0)


def crop_about(centre):
    """:data:`CROP` about a world point, as world-unit :class:`Clipping`."""
    box = np.array(CROP) + np.repeat(np.asarray(centre, dtype=np.float64), 2)
    return Clipping(crop=tuple(box), crop_units="world")


def view(renderer, volume, name, preset, size, **options):
    """One premultiplied RGBA render of a named view (box framing, lit presets lit)."""
    cam = Camera.fit(volume, view=name, width=size, height=size)
    tf = None if preset is None else get_preset(preset)
    if preset in LIT:
        options.setdefault("lighting", Lighting())
    return render(volume, cam, tf, renderer=renderer, **options).image


def grid(rows, labels, size):
    """Renders ``rows[r][c]`` in a grid, each with its label above: an sRGB uint8 picture."""
    from PIL import Image, ImageDraw

    n_rows, n_cols = len(rows), len(rows[0])
    canvas = Image.new("RGB", (n_cols * size, n_rows * (size + LABEL)), (40, 40, 40))
    draw = ImageDraw.Draw(canvas)
    font = label_font(13 if size >= 200 else 10)
    for r, row in enumerate(rows):
        for c, rgba in enumerate(row):
            x, y = c * size, r * (size + LABEL)
            canvas.paste(Image.fromarray(image.to_display(rgba, background=BACKGROUND), "RGB"),
                         (x, y + LABEL))
            draw.text((x + 6, y + LABEL // 2), labels[r][c], fill=(235, 235, 235), font=font,
                      anchor="lm")
    return np.asarray(canvas)


def phantom_views(renderer, size):
    from slicer.io.synthetic import ct_head

    vol = ct_head()
    crop = crop_about(vol.metadata["landmarks"]["head_center"])
    for suffix, extra, note in (("", {}, ""), ("_crop", {"clipping": crop}, ", cropped")):
        rows = [[view(renderer, vol, v, p, size, **extra) for v in VIEWS] for p in ("ct-skin", "ct-bone")]
        labels = [[f"{v}, {p}{note}" for v in VIEWS] for p in ("ct-skin", "ct-bone")]
        image.save_png_pixels(IMAGES / f"ct_head_views{suffix}.png", grid(rows, labels, size), force=True)


def mri_views(renderer, size):
    if not COLIN.exists():
        print(f"skipped colin27_views.png: {COLIN} is absent", file=sys.stderr)
        return
    from slicer.io.readers import load_volume

    vol = load_volume(COLIN)
    crop = crop_about(vol.center)
    for suffix, extra, note in (("", {}, ""), ("_crop", {"clipping": crop}, ", cropped")):
        rows = [[view(renderer, vol, v, "mri-t1", size, **extra) for v in VIEWS],
                [view(renderer, vol, v, None, size, compositing="mip", scalar_range="data", **extra)
                 for v in VIEWS]]
        labels = [[f"{v}, mri-t1{note}" for v in VIEWS], [f"{v}, MIP{note}" for v in VIEWS]]
        image.save_png_pixels(IMAGES / f"colin27_views{suffix}.png", grid(rows, labels, size),
                              force=True)


def preset_images(renderer, size):
    from slicer.io.synthetic import ct_head

    vol = ct_head()
    small = size // 2
    rows = [[view(renderer, vol, v, p, small) for p in CT_PRESETS] for v in ("anterior", "left")]
    labels = [[f"{p}, {v}" for p in CT_PRESETS] for v in ("anterior", "left")]
    image.save_png_pixels(IMAGES / "ct_head_presets.png", grid(rows, labels, small), force=True)
    image.save_image(IMAGES / "ct_head_bone.png", view(renderer, vol, "anterior", "ct-bone", size),
                     background=BACKGROUND, force=True)
    image.save_image(IMAGES / "ct_head_skin.png", view(renderer, vol, "left", "ct-skin", size),
                     background=BACKGROUND, force=True)


#: The phantom's surfaces (HU): skin alone, and skin (semi-transparent) over bone.
SKIN = Isosurfaces(values=[-300.0], colors=[(0.95, 0.72, 0.6)])
SKIN_BONE = Isosurfaces(values=[-300.0, 400.0], colors=[(0.95, 0.72, 0.6), (0.95, 0.93, 0.85)],
                        opacities=[0.35, 1.0])


def iso_images(renderer, size):
    from slicer.io.synthetic import ct_head

    vol = ct_head()
    rows = [[view(renderer, vol, v, None, size, compositing="iso", iso=iso) for v in VIEWS]
            for iso in (SKIN, SKIN_BONE)]
    labels = [[f"{v}, iso -300 HU" for v in VIEWS],
              [f"{v}, iso -300 HU (0.35) + 400 HU" for v in VIEWS]]
    image.save_png_pixels(IMAGES / "iso_ct_head.png", grid(rows, labels, size), force=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("phantom", "mri", "presets", "iso"))
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args(argv)
    jobs = {"phantom": phantom_views, "mri": mri_views, "presets": preset_images, "iso": iso_images}
    with Renderer() as renderer:
        for name, job in jobs.items():
            if args.only in (None, name):
                job(renderer, args.size)
                print(f"made {name}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
