"""Movies: MP4 at exactly the requested size (decoded back), keyframed camera paths, `slicer movie`."""
import json

import numpy as np
import pytest

from preint.errors import InputError
from slicer.app.cli import main
from slicer.io.movie import load_camera_path, save_mp4

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")


def decode(path):
    """``(size, frames as (H, W, 3) uint8 list)`` of a video file (imageio-ffmpeg)."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return (w, h), frames, meta


def grey_frames(count, height, width):
    """Opaque frames of grey levels 0.1 .. 0.9 (linear; premultiplied with alpha 1)."""
    out = []
    for k in range(count):
        f = np.ones((height, width, 4), np.float32)
        f[..., :3] = 0.1 + 0.8 * k / max(count - 1, 1)
        out.append(f)
    return out


def test_mp4_keeps_size_and_frame_count(tmp_path):
    out = save_mp4(tmp_path / "m.mp4", grey_frames(6, 22, 34), fps=8)
    size, frames, meta = decode(out)
    assert size == (34, 22) and len(frames) == 6 and meta["fps"] == pytest.approx(8)
    # Grey levels survive H.264 (sRGB 8-bit of the linear value, within a few steps).
    for k, frame in enumerate(frames):
        x = 0.1 + 0.8 * k / 5
        srgb = 255 * (1.055 * x ** (1 / 2.4) - 0.055)
        assert abs(frame.mean() - srgb) < 4


def test_mp4_refuses_odd_sizes_and_writes_nothing(tmp_path):
    with pytest.raises(InputError, match="even width and height.*34x21"):
        save_mp4(tmp_path / "odd.mp4", grey_frames(2, 21, 34))
    assert not list(tmp_path.iterdir())
    with pytest.raises(InputError, match="transparency"):
        save_mp4(tmp_path / "a.mp4", grey_frames(2, 8, 8), background=None)


def write_path(tmp_path, doc):
    p = tmp_path / "path.json"
    p.write_text(json.dumps(doc))
    return p


def test_camera_path_interpolates_through_the_keys(tmp_path):
    doc = {"frames": 5, "fps": 4, "interpolation": "linear",
           "keyframes": [{"t": 0, "azimuth": 0, "zoom": 1}, {"t": 1, "azimuth": 90, "elevation": 20},
                         {"t": 2, "azimuth": 360, "zoom": 2}]}
    path = load_camera_path(write_path(tmp_path, doc))
    got = path.sample()
    np.testing.assert_allclose(got["azimuth"], [0, 45, 90, 225, 360])
    np.testing.assert_allclose(got["elevation"], [0, 10, 20, 20, 20])   # missing: previous key
    np.testing.assert_allclose(got["zoom"], [1, 1, 1, 1.5, 2])
    smooth = load_camera_path(write_path(tmp_path, {**doc, "interpolation": "smooth"})).sample()
    np.testing.assert_allclose(smooth["azimuth"][[0, 2, 4]], [0, 90, 360])  # through the keys
    assert smooth["azimuth"][1] != pytest.approx(45)                         # and curved between
    assert path.fps == 4 and load_camera_path(write_path(tmp_path, doc), frames=9).frames == 9


@pytest.mark.parametrize("doc,match", [
    ({"keyframes": [{"t": 0}]}, "at least 2"),
    ({"keyframes": [{"t": 0}, {"t": 0}]}, "increase"),
    ({"keyframes": [{"t": 0}, {"t": 1, "zoom": 0}]}, "zoom"),
    ({"keyframes": [{"t": 0}, {"t": 1, "azimuth": "x"}]}, "azimuth"),
    ({"interpolation": "cubic", "keyframes": [{"t": 0}, {"t": 1}]}, "interpolation"),
])
def test_bad_camera_paths(tmp_path, doc, match):
    with pytest.raises(InputError, match=match):
        load_camera_path(write_path(tmp_path, doc))


def test_slicer_movie_mp4_along_a_path(tmp_path, capsys):
    doc = {"frames": 4, "fps": 5, "keyframes": [{"t": 0, "azimuth": 0}, {"t": 1, "azimuth": 60}]}
    out = tmp_path / "m.mp4"
    code = main(["movie", "synthetic:phantom", "--tf", "grey", "--range", "data", "--size", "32", "24",
                 "--path", str(write_path(tmp_path, doc)), "-o", str(out), "--slices", "16"])
    err = capsys.readouterr().err
    assert code == 0, err
    size, frames, _ = decode(out)
    assert size == (32, 24) and len(frames) == 4 and "4 frames 32x24 at 5 fps" in err
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 20   # the view turned
    code = main(["movie", "synthetic:phantom", "--tf", "grey", "--size", "33", "24", "--frames", "2",
                 "-o", str(tmp_path / "odd.mp4")])
    err = capsys.readouterr().err
    assert code == 2 and "even width and height" in err and not (tmp_path / "odd.mp4").exists()
    assert len(err.strip().splitlines()) == 1


def test_turntable_writes_mp4(tmp_path, capsys):
    out = tmp_path / "t.mp4"
    code = main(["turntable", "synthetic:phantom", "--tf", "grey", "--range", "data", "--size", "24", "24",
                 "--frames", "3", "-o", str(out), "--slices", "12"])
    assert code == 0, capsys.readouterr().err
    size, frames, _ = decode(out)
    assert size == (24, 24) and len(frames) == 3
    assert frames[0].std() > 5                       # the phantom shows
