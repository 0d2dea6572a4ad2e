"""preint.png: the one PNG codec (tables, renders, TF strips)."""
import io

import numpy as np
import pytest
from PIL import Image

from preint import png
from preint.errors import InputError


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_round_trip_is_exact(channels, dtype):
    rng = np.random.default_rng(channels)
    pixels = rng.integers(0, np.iinfo(dtype).max + 1, (7, 5, channels)).astype(dtype)
    back, texts = png.decode(png.encode(pixels, texts={"k": "v é"}))
    assert back.dtype == dtype and back.shape == pixels.shape
    np.testing.assert_array_equal(back, pixels)
    assert texts == {"k": "v é"}


@pytest.mark.parametrize("mode,channels", [("L", 1), ("RGB", 3), ("RGBA", 4)])
def test_pillow_reads_our_8bit_files_and_we_read_pillows(mode, channels):
    pixels = (np.arange(6 * 4 * channels).reshape(6, 4, channels) * 3 % 256).astype(np.uint8)
    with Image.open(io.BytesIO(png.encode(pixels, srgb=True))) as im:
        assert im.mode == mode
        np.testing.assert_array_equal(np.asarray(im).reshape(pixels.shape), pixels)
    buf = io.BytesIO()
    Image.fromarray(pixels.squeeze(-1) if channels == 1 else pixels, mode).save(buf, "PNG", optimize=True)
    back, _ = png.decode(buf.getvalue())  # Pillow chooses its own filters per row
    np.testing.assert_array_equal(back, pixels)


def test_colour_tags():
    px = np.zeros((1, 1, 3), np.uint8)
    assert b"sRGB" in png.encode(px, srgb=True) and b"gAMA" not in png.encode(px, srgb=True)
    assert b"gAMA" in png.encode(px, srgb=False)
    assert b"sRGB" not in png.encode(px) and b"gAMA" not in png.encode(px)


def test_bad_input_names_the_file():
    with pytest.raises(InputError, match="strip.png.*no PNG signature"):
        png.decode(b"GIF89a", where="'strip.png'")
    data = png.encode(np.zeros((4, 4, 4), np.uint8))
    with pytest.raises(InputError, match="truncated|corrupt"):
        png.decode(data[:-30], where="'t.png'")
    with pytest.raises(InputError, match="'t.png'.*IHDR header has 4 bytes"):
        png.decode(data[:20], where="'t.png'")  # cut inside the header chunk
    with pytest.raises(InputError, match="uint8 or uint16"):
        png.encode(np.zeros((2, 2, 3), np.float32))
