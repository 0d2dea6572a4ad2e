"""slicer.io.image: sRGB encoding, compositing and the PNG/npy/GIF/APNG writers, on real files."""
import zlib

import numpy as np
import pytest
from PIL import Image

from preint.errors import InputError
from slicer.io import image


def srgb_reference(x):
    """The IEC 61966-2-1 formula, one float at a time."""
    x = min(max(float(x), 0.0), 1.0)
    return 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055


def test_srgb_known_values():
    assert image.to_srgb8(0.0) == 0
    assert image.to_srgb8(1.0) == 255
    assert image.to_srgb16(1.0) == 65535
    # 1.055 * 0.5**(1/2.4) - 0.055 = 0.735357: 187.516 -> 188 and 48191.6 -> 48192.
    assert image.srgb_encode(0.5) == pytest.approx(0.7353569830524495, abs=1e-12)
    assert image.to_srgb8(0.5) == 188
    assert image.to_srgb16(0.5) == 48192
    # Both branches meet at the threshold: 12.92 * 0.0031308 = 0.040449936 (continuous to 1e-7).
    t = 0.0031308
    assert image.srgb_encode(t) == pytest.approx(0.040449936, abs=1e-12)
    assert 1.055 * t ** (1 / 2.4) - 0.055 == pytest.approx(0.040449936, abs=1e-7)
    assert image.srgb_encode(np.nextafter(t, 1)) == pytest.approx(0.040449936, abs=1e-7)
    # Clipping: out-of-range linear values saturate.
    assert image.to_srgb8(-0.5) == 0 and image.to_srgb8(2.0) == 255


def test_srgb_matches_scalar_formula_and_inverts():
    x = np.concatenate([np.linspace(0, 1, 2001), np.geomspace(1e-6, 0.01, 200)])
    ref = np.array([srgb_reference(v) for v in x])
    np.testing.assert_allclose(image.srgb_encode(x), ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(image.srgb_decode(image.srgb_encode(x)), x, rtol=0, atol=1e-12)
    assert np.all(np.abs(image.to_srgb8(x).astype(float) - ref * 255) <= 0.5)
    assert np.all(np.diff(image.to_srgb16(np.linspace(0, 1, 5000)).astype(int)) >= 0)


def test_composite_over_background():
    rgba = np.array([[[0.2, 0.1, 0.0, 0.5], [0.0, 0.0, 0.0, 0.0], [0.3, 0.6, 0.9, 1.0]]],
                    dtype=np.float32)
    out = image.composite_over_background(rgba, (1.0, 0.5, 0.25))
    expect = np.array([[[0.7, 0.35, 0.125], [1.0, 0.5, 0.25], [0.3, 0.6, 0.9]]])
    np.testing.assert_allclose(out, expect, atol=1e-7)
    straight = image.to_straight_alpha(rgba)
    np.testing.assert_allclose(straight[0, 0], [0.4, 0.2, 0.0, 0.5], atol=1e-7)
    np.testing.assert_array_equal(straight[0, 1], [0, 0, 0, 0])


def test_parse_color():
    assert image.parse_color(["0", "0.5", "1"]) == (0.0, 0.5, 1.0)
    # Hex colours are display colours: #808080 decodes to linear 0.2158605 and re-encodes to 128.
    rgb = image.parse_color(["#808080"])
    assert rgb[0] == pytest.approx(0.21586050011389926, abs=1e-12)
    assert image.to_srgb8(rgb[0]) == 128
    for bad in (["1", "2"], ["#12345"], ["#gggggg"], ["0", "0", "1.5"], ["a", "b", "c"]):
        with pytest.raises(InputError, match="background"):
            image.parse_color(bad)


def _render_like(h=5, w=7):
    rng = np.random.default_rng(3)
    alpha = rng.uniform(0, 1, (h, w, 1))
    rgb = rng.uniform(0, 1, (h, w, 3)) * alpha
    return np.concatenate([rgb, alpha], axis=-1).astype(np.float32)


def _read_png16(path):
    """Decode our own 16-bit PNGs (filter 2 on every row) to check them byte for byte."""
    data = path.read_bytes()
    pos, idat, header = 8, b"", None
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        assert zlib.crc32(kind + body) == int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big")
        if kind == b"IHDR":
            header = body
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    width, height = int.from_bytes(header[:4], "big"), int.from_bytes(header[4:8], "big")
    channels = {2: 3, 6: 4}[header[9]]
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(height, -1)
    assert np.all(rows[:, 0] == 2)
    raw = np.cumsum(rows[:, 1:].astype(np.int64), axis=0) % 256
    return raw.astype(np.uint8).view(">u2").reshape(height, width, channels)


def test_save_png_8bit_round_trip(tmp_path):
    rgba = _render_like()
    path = image.save_png(tmp_path / "a.png", rgba, background=(0.1, 0.2, 0.3))
    with Image.open(path) as im:
        assert im.mode == "RGB" and im.size == (7, 5)
        pixels = np.asarray(im)
    expect = image.to_srgb8(image.composite_over_background(rgba, (0.1, 0.2, 0.3)))
    np.testing.assert_array_equal(pixels, expect)
    # Independent check of the encoding for one pixel.
    r = rgba[2, 3, 0] + (1 - rgba[2, 3, 3]) * 0.1
    assert abs(int(pixels[2, 3, 0]) - 255 * srgb_reference(r)) <= 0.5


def test_save_png_rgba_straight_alpha(tmp_path):
    rgba = np.zeros((2, 2, 4), np.float32)
    rgba[0, 0] = [0.25, 0.0, 0.0, 0.5]  # straight red 0.5 at alpha 0.5
    path = image.save_png(tmp_path / "a.png", rgba, background=None)
    with Image.open(path) as im:
        assert im.mode == "RGBA"
        px = np.asarray(im)
    np.testing.assert_array_equal(px[0, 0], [188, 0, 0, 128])
    np.testing.assert_array_equal(px[1, 1], [0, 0, 0, 0])


def test_save_png_16bit_and_linear(tmp_path):
    rgba = _render_like()
    path = image.save_png(tmp_path / "a16.png", rgba, bit_depth=16)
    ours = _read_png16(path)
    expect = image.to_srgb16(image.composite_over_background(rgba, (0, 0, 0)))
    np.testing.assert_array_equal(ours, expect)
    with Image.open(path) as im:  # Pillow reads 16-bit colour as 8-bit: it must agree to 1 step
        assert im.size == (7, 5)
        assert np.max(np.abs(np.asarray(im.convert("RGB")).astype(int)
                             - np.rint(expect / 257.0).astype(int))) <= 1
    lin = image.save_png(tmp_path / "lin.png", rgba, srgb=False, background=None, bit_depth=16)
    got = _read_png16(lin)
    straight = image.to_straight_alpha(rgba)
    np.testing.assert_array_equal(got, np.rint(straight * 65535).astype(np.uint16))


def test_save_npy_round_trip(tmp_path):
    rgba = _render_like().astype(np.float64)
    path = image.save_npy(tmp_path / "a.npy", rgba)
    back = np.load(path)
    assert back.dtype == np.float32 and back.shape == (5, 7, 4)
    np.testing.assert_array_equal(back, rgba.astype(np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npy"]


def test_no_overwrite_without_force_and_atomic(tmp_path):
    rgba = _render_like()
    path = tmp_path / "a.png"
    image.save_png(path, rgba)
    before = path.read_bytes()
    with pytest.raises(InputError, match="already exists"):
        image.save_png(path, rgba * 0)
    assert path.read_bytes() == before
    image.save_png(path, rgba * 0, force=True)
    assert path.read_bytes() != before
    with pytest.raises(InputError, match="shape"):
        image.save_png(tmp_path / "bad.png", rgba[..., :3])
    with pytest.raises(InputError, match="bit_depth"):
        image.save_png(tmp_path / "bad.png", rgba, bit_depth=12)
    with pytest.raises(InputError, match="suffix"):
        image.save_image(tmp_path / "bad.jpg", rgba)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]


def _frames(n=4, h=6, w=8):
    frames = []
    for k in range(n):
        f = np.zeros((h, w, 4), np.float32)
        f[:, k, :] = [1.0, 0.5, 0.0, 1.0]  # an opaque orange column that moves
        frames.append(f)
    return frames


@pytest.mark.parametrize("name", ["spin.gif", "spin.png"])
def test_save_animation(tmp_path, name):
    frames = _frames()
    path = image.save_animation(tmp_path / name, frames, fps=20, loop=0, background=(0, 0, 1))
    with Image.open(path) as im:
        assert im.n_frames == 4 and im.size == (8, 6)
        assert im.info.get("loop") == 0
        assert im.info.get("duration") == pytest.approx(50, abs=1)
        for k in range(4):
            im.seek(k)
            px = np.asarray(im.convert("RGB")).astype(int)
            # The moving column is orange (255, 188, 0); elsewhere the blue background.
            np.testing.assert_array_equal(px[0, k], [255, 188, 0])
            np.testing.assert_array_equal(px[3, (k + 1) % 8], [0, 0, 255])


def test_save_animation_errors(tmp_path):
    with pytest.raises(InputError, match="transparency"):
        image.save_animation(tmp_path / "a.gif", _frames(), background=None)
    with pytest.raises(InputError, match="frame 1"):
        image.save_animation(tmp_path / "a.gif", [_frames()[0], _frames(h=3)[0]])
    with pytest.raises(InputError, match="fps"):
        image.save_animation(tmp_path / "a.gif", _frames(), fps=0)
    with pytest.raises(InputError, match="suffix"):
        image.save_animation(tmp_path / "a.mp4", _frames())
    assert list(tmp_path.iterdir()) == []
