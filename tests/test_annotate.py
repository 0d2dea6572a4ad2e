"""Burned-in annotations: orientation letters from the camera, the TF colour bar, `render --colorbar --letters`."""
import numpy as np
import pytest
from PIL import Image

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.io.annotate import (COLORBAR_HEIGHT, burn_colorbar, burn_letters, direction_letter,
                             orientation_letters)
from slicer.model.camera import Camera
from slicer.app.cli import main
from slicer.io.image import to_srgb8


def test_letters_follow_the_camera():
    assert [direction_letter(v) for v in np.eye(3)] == ["R", "A", "S"]
    assert [direction_letter(-v) for v in np.eye(3)] == ["L", "P", "I"]
    # Eye on +z looking down -z: columns along +x, up +y (slicer.model.camera's conventions).
    assert orientation_letters(Camera()) == {"right": "R", "left": "L", "top": "A", "bottom": "P"}
    # Azimuth 90: the eye on +x, the image's right is world -z; elevation 90: up is -z.
    assert orientation_letters(Camera(azimuth=90))["right"] == "I"
    assert orientation_letters(Camera(elevation=90))["top"] == "I"


def test_letters_are_drawn_at_the_edges_only():
    pixels = np.full((60, 80, 3), 40, np.uint8)
    out = burn_letters(pixels, Camera(width=80, height=60))
    changed = np.any(out != pixels, axis=-1)
    assert changed[:, :12].any() and changed[:, -12:].any() and changed[:12].any() and changed[-12:].any()
    assert not changed[20:40, 20:60].any()                  # the middle is untouched
    with pytest.raises(InputError, match="uint8"):
        burn_letters(pixels.astype(np.float32), Camera())


def test_colorbar_shows_the_tf_colours_and_opacity():
    tf = TransferFunction([0.0, 1.0], [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 4.0])
    out = burn_colorbar(np.zeros((48, 64, 3), np.uint8), tf, scalar_range=(0.0, 1.0))
    s = (np.arange(64) + 0.5) / 64
    colors = np.stack([1 - s, 0 * s, s], axis=-1)
    top, bottom = out[48 - COLORBAR_HEIGHT], out[47]
    assert np.array_equal(top, to_srgb8(colors))
    alpha = 1 - np.exp(-4.0 * s)
    assert np.array_equal(bottom, to_srgb8(colors * alpha[:, None]))
    assert not out[:20].any()                               # above the bar and labels: as given


def test_render_burns_annotations_and_refuses_them_elsewhere(tmp_path, capsys):
    out = tmp_path / "a.png"
    base = ["render", "synthetic:phantom", "--tf", "grey", "--range", "data", "--size", "128", "96",
            "--slices", "8"]
    assert main(base + ["-o", str(tmp_path / "plain.png")]) == 0
    assert main(base + ["-o", str(out), "--colorbar", "--letters"]) == 0
    with Image.open(out) as im, Image.open(tmp_path / "plain.png") as plain:
        a, p = np.asarray(im.convert("RGB")), np.asarray(plain.convert("RGB"))
    assert a.shape == p.shape == (96, 128, 3) and (a != p).any()
    assert np.array_equal(a[30:50, 40:88], p[30:50, 40:88])          # the picture itself is kept
    from preint.presets import get_preset
    grey = get_preset("grey")
    bar = burn_colorbar(p, grey, scalar_range=(0.0, 1.0))
    assert np.array_equal(a[96 - COLORBAR_HEIGHT:, 30:98], bar[96 - COLORBAR_HEIGHT:, 30:98])
    capsys.readouterr()
    assert main(base + ["-o", str(tmp_path / "a.npy"), "--letters"]) == 2
    err = capsys.readouterr().err
    assert "--letters" in err and not (tmp_path / "a.npy").exists()
