"""TF readers and writers on real files in tmp_path: values, round trips, presets and every error path."""
import json
import math
import struct
import warnings
import zlib

import numpy as np
import pytest
from PIL import Image

from preint import InputError, TransferFunction, get_preset, list_presets, load_tf, save_tf
from preint.tfio import PARAVIEW_DEFAULT_EXTINCTION, strip_trailing_commas

# Round trips through text formats use repr() floats, so they are exact up to the
# opacity <-> extinction conversion: tolerance 1e-12 relative.
RT = dict(rtol=1e-12, atol=1e-14)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def sample_tf():
    return TransferFunction([-100.0, 0.0, 50.0, 300.0], [[0, 0, 0], [1, 0.5, 0.25], [0.2, 0.4, 0.6], [1, 1, 1]],
                            [0.0, 0.05, 0.3, 0.01], name="sample")


# ----------------------------------------------------------------------------- own JSON
def test_own_json_reader_values(tmp_path):
    p = write(tmp_path, "a.json", json.dumps({
        "format": "preint-tf", "version": 1, "name": "n", "domain": [0, 4], "unit_distance": 2.0,
        "units": {"scalar": "HU"},
        "points": [{"s": 0, "color": [0, 0, 0], "extinction": 0.5},
                   {"s": 2, "color": [1, 1, 1], "opacity": 0.75}]}))
    tf = load_tf(p)
    assert tf.name == "n" and tf.source == str(p) and tf.domain == (0.0, 4.0)
    np.testing.assert_allclose(tf.extinction, [0.5, math.log(4) / 2], rtol=1e-15)
    # unit_distance given by the caller overrides the file's
    assert load_tf(p, unit_distance=1.0).extinction[1] == pytest.approx(math.log(4), rel=1e-15)


def test_own_round_trip_is_exact(tmp_path):
    tf = sample_tf()
    p = save_tf(tf, tmp_path / "t.json")
    back = load_tf(p)
    assert back.digest() == tf.digest() and back.name == "sample"
    point_lines = [line for line in p.read_text().splitlines() if '"s":' in line]
    assert len(point_lines) == 4 and all('"extinction":' in line for line in point_lines)  # one per line


def test_save_refuses_overwrite_and_leaves_file(tmp_path):
    p = write(tmp_path, "t.json", "keep")
    with pytest.raises(InputError, match="already exists.*force"):
        save_tf(sample_tf(), p)
    assert p.read_text() == "keep"
    save_tf(sample_tf(), p, force=True)
    assert load_tf(p).digest() == sample_tf().digest()
    assert [q.name for q in tmp_path.iterdir()] == ["t.json"]  # no temporary left behind


def own(points, **top):
    return json.dumps({"format": "preint-tf", "version": 1, **top, "points": points})


P2 = [{"s": 0, "color": [0, 0, 0], "extinction": 0}, {"s": 1, "color": [1, 1, 1], "extinction": 1}]


@pytest.mark.parametrize("text, pattern", [
    ("{", "not valid JSON at line 1"),
    ("[1, 2]", "ParaView preset"),   # a list is read as ParaView, whose entries must be objects
    (json.dumps({"format": "other", "version": 1}), "key 'format' must be \"preint-tf\", got \"other\""),
    ('{"a": 1}', "neither a preint TF"),
    (own(P2).replace('"version": 1', '"version": 2'), "'version' is 2"),
    (own(P2, colour="x"), "unknown key 'colour'"),
    (own(P2[:1]), "1 point.*at least 2"),
    (own([]), "0 point"),
    (json.dumps({"format": "preint-tf", "version": 1}), "'points' is missing"),
    (own([P2[0], {"s": 1, "extinction": 1}]), r"points\[1\] is missing key 'color'"),
    (own([P2[0], {"s": 1, "color": [1, 1], "extinction": 1}]), r"points\[1\] key 'color' must be \[r, g, b\]"),
    (own([P2[0], {"s": 1, "color": [1, 1, 1]}]), r"points\[1\] needs exactly one of 'extinction'"),
    (own([P2[0], {"s": 1, "color": [1, 1, 1], "extinction": 1, "opacity": 0.5}]), "exactly one"),
    (own([P2[0], {"s": 1, "color": [1, 1, 1], "opacity": 1.0}]), r"points\[1\] key 'opacity' is 1 .*below 1"),
    (own([P2[0], {"s": 1, "color": [1, 1, 1], "extinction": "x"}]), r"points\[1\] key 'extinction' must be"),
    (own([P2[0], {"s": 0, "color": [1, 1, 1], "extinction": 1}]), "control point 1 .*not greater"),
    (own([P2[0], {"s": 1, "color": [1, 2, 1], "extinction": 1}]), "colour of control point 1"),
    (own([P2[0], {"s": 1, "color": [1, 1, 1], "extinction": -1}]), "extinction of control point 1 is negative"),
    (own(P2, domain=[0]), "'domain' must be"),
    (own(P2, unit_distance=0), "'unit_distance' must be > 0"),
])
def test_own_json_errors_name_file_and_key(tmp_path, text, pattern):
    p = write(tmp_path, "bad.json", text)
    with pytest.raises(InputError, match=pattern) as e:
        load_tf(p)
    assert "bad.json" in str(e.value)


def test_nan_in_json_is_rejected(tmp_path):
    p = write(tmp_path, "nan.json", own([P2[0], {"s": 1, "color": [1, 1, 1], "extinction": float("nan")}]))
    with pytest.raises(InputError, match=r"nan.json.*points\[1\] key 'extinction' must be a finite number"):
        load_tf(p)


# ----------------------------------------------------------------------------- ParaView
PARAVIEW = """[
 {
  "ColorSpace" : "RGB",
  "Name" : "first,]",
  "RGBPoints" : [ 0, 0, 0, 0,
                  10, 1, 0.5, 0, ],
  "Points" : [ 0, 0, 0.5, 0, 10, 0.5, 0.5, 0, ],
 },
 {
  "ColorSpace" : "Diverging",
  "Name" : "second",
  "NanColor" : [1, 1, 0],
  "RGBPoints" : [ 0, 0, 0, 1,  4, 1, 1, 1,  8, 1, 0, 0 ],
  "Points" : [ 2, 0, 0.25, 0,  6, 0.8, 0.5, 0, ],
 },
 { "Name" : "ramp", "RGBPoints" : [ -1, 0, 0, 0, 1, 1, 1, 1 ] },
]
"""


def test_strip_trailing_commas_leaves_strings_alone():
    assert json.loads(strip_trailing_commas('{"a,]": [1, 2, ], "b": "x, }",}')) == {"a,]": [1, 2], "b": "x, }"}


def test_paraview_first_preset_with_trailing_commas(tmp_path):
    tf = load_tf(write(tmp_path, "pv.json", PARAVIEW))
    assert tf.name == "first,]"
    np.testing.assert_array_equal(tf.scalars, [0, 10])
    np.testing.assert_allclose(tf.extinction, [0.0, math.log(2)], rtol=1e-15)  # alpha 0.5 per unit distance 1
    col, ext = tf.evaluate(5.0)
    np.testing.assert_allclose(col, [0.5, 0.25, 0.0], rtol=0, atol=1e-15)


def test_paraview_named_preset_merges_points_and_midpoint(tmp_path):
    p = write(tmp_path, "pv.json", PARAVIEW)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        tf = load_tf(p, name="second", unit_distance=2.0)
    assert any("Diverging" in str(x.message) and "RGB" in str(x.message) for x in w)
    # Union of colour x (0, 4, 8) and opacity x (2, 6) plus the midpoint kink at 2 + 0.25*4 = 3.
    np.testing.assert_array_equal(tf.scalars, [0, 2, 3, 4, 6, 8])
    alpha = np.array([0, 0, 0.4, 0.4 + 0.4 / 3 * 1, 0.8, 0.8])  # 0 -> 0.4 at x=3, then linear to 0.8 at x=6
    np.testing.assert_allclose(tf.extinction, -np.log1p(-alpha) / 2.0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tf.colors[1], [0.5, 0.5, 1.0], rtol=0, atol=1e-15)  # colour interpolated at x=2


def test_paraview_without_points_uses_default_ramp(tmp_path):
    tf = load_tf(write(tmp_path, "pv.json", PARAVIEW), name="ramp")
    np.testing.assert_allclose(tf.extinction, [0.0, PARAVIEW_DEFAULT_EXTINCTION], rtol=0, atol=0)
    assert tf.domain == (-1.0, 1.0)


def test_paraview_single_object_and_round_trip(tmp_path):
    tf = sample_tf()
    p = save_tf(tf, tmp_path / "pv.json", format="paraview", unit_distance=0.5)
    doc = json.loads(p.read_text())
    assert doc[0]["Name"] == "sample" and len(doc[0]["Points"]) == 16
    back = load_tf(p, unit_distance=0.5)
    np.testing.assert_allclose(back.scalars, tf.scalars, rtol=0, atol=0)
    np.testing.assert_allclose(back.colors, tf.colors, rtol=0, atol=0)
    np.testing.assert_allclose(back.extinction, tf.extinction, **RT)
    single = write(tmp_path, "one.json", json.dumps(doc[0]))
    np.testing.assert_allclose(load_tf(single, unit_distance=0.5).extinction, tf.extinction, **RT)


@pytest.mark.parametrize("preset, pattern", [
    ('{"Name": "x", "IndexedColors": [1, 0, 0]}', "preset 'x': key 'RGBPoints' is missing"),
    ('[{"Name": "x", "IndexedColors": [1, 0, 0]}]', "preset 'x': key 'RGBPoints' is missing"),
    ('[{"RGBPoints": [0, 0, 0, 0, 1, 1, 1]}]', "'RGBPoints' must be a flat list of 4-tuples"),
    ('[{"RGBPoints": [0, 0, 0, 0]}]', "single point"),
    ('[{"RGBPoints": [0, 0, 0, 0, 0, 1, 1, 1]}]', "'RGBPoints' point 1 has x 0, not greater"),
    ('[{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0]}]',
     "control point 1 is 1 but must be in \\[0, 1\\)"),
    ('[{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.5, 0.3, 1, 0.5, 0.5, 0]}]',
     "node 0 has sharpness 0.3; only 0"),
    ('[{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0, 0, 1, 0.5, 0.5, 0]}]', "midpoint 0 "),
    ('[{"RGBPoints": [0, 0, 0, 0, 1, 1, 2, 1]}]', "colour of control point 1"),
    ('[{"RGBPoints": [0, 0, 0, "a", 1, 1, 1, 1]}]', "must be a finite number"),
    ('[]', "list of objects"),
])
def test_paraview_errors(tmp_path, preset, pattern):
    p = write(tmp_path, "pv.json", preset)
    with pytest.raises(InputError, match=pattern) as e:
        load_tf(p, format="paraview")
    assert "pv.json" in str(e.value)


def test_paraview_unknown_name(tmp_path):
    with pytest.raises(InputError, match="no preset named 'nope'; choose one of first,\\], second, ramp"):
        load_tf(write(tmp_path, "pv.json", PARAVIEW), name="nope")


# ----------------------------------------------------------------------------- .1dt
def test_1dt_reader_values_and_domain(tmp_path):
    p = write(tmp_path, "t.1dt", "3\n0 0 0 0\n1 0.5 0 0.5\n0 0 1 0.75\n\n")
    tf = load_tf(p, domain=(100, 300))
    np.testing.assert_allclose(tf.scalars, [100, 200, 300], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tf.extinction, [0, math.log(2), math.log(4)], rtol=1e-15)
    np.testing.assert_allclose(tf.colors[1], [1, 0.5, 0], rtol=0, atol=0)
    assert load_tf(p).domain == (0.0, 1.0)


def test_1dt_round_trip(tmp_path):
    tf = TransferFunction([0, 0.5, 1], [[0, 0, 0], [1, 0.5, 0.1], [0.3, 0.3, 1]], [0, 0.2, 1.5], name="u")
    p = save_tf(tf, tmp_path / "u.1dt", unit_distance=2.0)
    assert p.read_text().splitlines()[0] == "3"  # uniform points written as they are
    back = load_tf(p, unit_distance=2.0)
    np.testing.assert_allclose(back.scalars, tf.scalars, rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.colors, tf.colors, rtol=0, atol=0)
    np.testing.assert_allclose(back.extinction, tf.extinction, **RT)


def test_1dt_resamples_nonuniform(tmp_path):
    tf = sample_tf()
    back = load_tf(save_tf(tf, tmp_path / "s.1dt", samples=16), domain=tf.domain)
    assert len(back) == 16
    pos = back.scalars
    np.testing.assert_allclose(back.extinction, tf.evaluate(pos)[1], **RT)
    assert len(load_tf(save_tf(tf, tmp_path / "d.1dt"))) == 256


@pytest.mark.parametrize("text, pattern", [
    ("", "empty"),
    ("x\n", "line 1 must be the number"),
    ("1\n0 0 0 0\n", "at least 2"),
    ("3\n0 0 0 0\n1 1 1 0.5\n", "says 3 entries but 2 lines"),
    ("2\n0 0 0 0\n1 1 0.5\n", "line 3 must be four numbers"),
    ("2\n0 0 0 0\n1 1 1 1\n", "line 3 has opacity 1"),
    ("2\n0 0 0 0\n1 1.2 1 0.5\n", "line 3 has values outside 0..1"),
    ("2\n0 0 0 0\n1 nan 1 0.5\n", "line 3 has values outside 0..1 or not finite"),
])
def test_1dt_errors(tmp_path, text, pattern):
    with pytest.raises(InputError, match=pattern) as e:
        load_tf(write(tmp_path, "bad.1dt", text))
    assert "bad.1dt" in str(e.value)


# ----------------------------------------------------------------------------- PNG strip
def test_png8_strip_first_row(tmp_path):
    arr = np.zeros((3, 4, 4), np.uint8)
    arr[0] = [[0, 0, 0, 0], [255, 0, 0, 51], [0, 255, 0, 102], [0, 0, 255, 204]]
    arr[1:] = 255  # other rows ignored (they would be opacity 1)
    p = tmp_path / "s.png"
    Image.fromarray(arr, "RGBA").save(p)
    tf = load_tf(p, domain=(0, 3))
    np.testing.assert_allclose(tf.scalars, [0, 1, 2, 3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tf.colors, arr[0, :, :3] / 255, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tf.extinction, -np.log1p(-(arr[0, :, 3] / 255)), rtol=1e-15)


def png16(path, rgba16, ftype):
    """A minimal 16-bit RGBA PNG writer (one filter type for every row) for the reader's test."""
    h, w, _ = rgba16.shape
    raw = bytearray()
    bpp = 8
    for row in rgba16:
        line = np.frombuffer(row.astype(">u2").tobytes(), np.uint8).astype(np.int64)
        if ftype == 1:  # Sub
            enc = line.copy()
            enc[bpp:] = (line[bpp:] - line[:-bpp]) & 0xFF
        else:
            enc = line
        raw += bytes([ftype]) + bytes(enc.astype(np.uint8))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 6, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(bytes(raw))) + chunk(b"IEND", b""))


@pytest.mark.parametrize("ftype", [0, 1])
def test_png16_strip(tmp_path, ftype):
    rgba = np.array([[[0, 1000, 65535, 0], [65535, 300, 7, 32768], [5, 60000, 0, 65534]]], np.uint16)
    rgba = np.concatenate([rgba, np.full_like(rgba, 65535)])
    p = tmp_path / "s16.png"
    png16(p, rgba, ftype)
    tf = load_tf(p)
    np.testing.assert_allclose(tf.colors, rgba[0, :, :3] / 65535, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tf.extinction, -np.log1p(-(rgba[0, :, 3] / 65535)), rtol=1e-14)


def test_png_errors(tmp_path):
    Image.fromarray(np.zeros((1, 4, 3), np.uint8), "RGB").save(tmp_path / "rgb.png")
    with pytest.raises(InputError, match="rgb.png.*no alpha channel"):
        load_tf(tmp_path / "rgb.png")
    Image.fromarray(np.full((1, 4, 4), 255, np.uint8), "RGBA").save(tmp_path / "opaque.png")
    with pytest.raises(InputError, match="opaque.png.*pixel column 0 has opacity 1"):
        load_tf(tmp_path / "opaque.png")
    Image.fromarray(np.zeros((1, 1, 4), np.uint8), "RGBA").save(tmp_path / "one.png")
    with pytest.raises(InputError, match="one.png.*1 pixel"):
        load_tf(tmp_path / "one.png")
    (tmp_path / "fake.png").write_bytes(b"not a png at all, just text" * 3)
    with pytest.raises(InputError, match="fake.png.*not a PNG"):
        load_tf(tmp_path / "fake.png")


# ----------------------------------------------------------------------------- CSV
def test_csv_reader_opacity_and_extinction(tmp_path):
    p = write(tmp_path, "t.csv", "# comment\nscalar, r, g, b, opacity\n0,0,0,0,0\n10,1,0.5,0,0.5\n")
    tf = load_tf(p, unit_distance=4.0)
    np.testing.assert_allclose(tf.extinction, [0, math.log(2) / 4], rtol=1e-15)
    q = write(tmp_path, "e.csv", "scalar,r,g,b,extinction\n-5,0,0,0,0.1\n5,1,1,1,0.2\n")
    np.testing.assert_array_equal(load_tf(q).extinction, [0.1, 0.2])


def test_csv_round_trip(tmp_path):
    tf = sample_tf()
    back = load_tf(save_tf(tf, tmp_path / "t.csv"))
    np.testing.assert_array_equal(back.scalars, tf.scalars)
    np.testing.assert_array_equal(back.colors, tf.colors)
    np.testing.assert_array_equal(back.extinction, tf.extinction)


@pytest.mark.parametrize("text, pattern", [
    ("", "is empty"),
    ("s,r,g,b,a\n0,0,0,0,0\n1,1,1,1,0\n", "line 1 must be the header"),
    ("scalar,r,g,b,opacity\n0,0,0,0,0\n", "1 data row"),
    ("scalar,r,g,b,opacity\n0,0,0,0,0\n1,1,1,0\n", "line 3 must be five numbers"),
    ("scalar,r,g,b,opacity\n0,0,0,0,0\n1,1,1,1,1\n", "line 3 has opacity 1"),
    ("scalar,r,g,b,extinction\n0,0,0,0,0\n\n1,1,1,1,-1\n", "line 4 has negative extinction"),
    ("scalar,r,g,b,extinction\n1,0,0,0,0\n1,1,1,1,1\n", "line 3 has a scalar not greater"),
    ("scalar,r,g,b,extinction\n0,0,0,0,0\n1,1,1,7,1\n", "line 3 has a colour outside"),
    ("scalar,r,g,b,extinction\n0,0,0,0,0\n1,1,1,1,inf\n", "line 3 has NaN or infinite"),
])
def test_csv_errors(tmp_path, text, pattern):
    with pytest.raises(InputError, match=pattern) as e:
        load_tf(write(tmp_path, "bad.csv", text))
    assert "bad.csv" in str(e.value)


# ----------------------------------------------------------------------------- cross-format round trip
def test_round_trip_own_paraview_1dt(tmp_path):
    tf = TransferFunction([2, 4, 6, 8], [[0, 0, 0], [1, 0, 0], [0, 1, 0.5], [1, 1, 1]], [0, 0.1, 0.02, 0.3])
    pv = load_tf(save_tf(tf, tmp_path / "a.json", format="paraview"))
    own_ = load_tf(save_tf(pv, tmp_path / "b.json"))
    dt = load_tf(save_tf(own_, tmp_path / "c.1dt"), domain=(2, 8))
    for back in (pv, own_, dt):
        np.testing.assert_allclose(back.scalars, tf.scalars, rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.colors, tf.colors, rtol=0, atol=1e-15)
        np.testing.assert_allclose(back.extinction, tf.extinction, **RT)


# ----------------------------------------------------------------------------- presets and paths
def test_presets_load_and_are_sane():
    names = list_presets()
    assert {"ct-bone", "mri", "spikes", "ramp", "grey"} <= set(names)
    for name, desc in names.items():
        tf = get_preset(name)
        assert desc and tf.source == f"preset:{name}" and tf.name == name
        assert 0 < tf.extinction.max() <= 2.0  # moderate: renders are not all-opaque


def test_spikes_preset_is_a_few_samples_wide_at_256():
    _, ext = get_preset("spikes").sample(256)
    runs = np.split(np.flatnonzero(ext > 0), np.flatnonzero(np.diff(np.flatnonzero(ext > 0)) > 1) + 1)
    assert len(runs) == 5 and all(len(r) == 3 for r in runs)
    assert ext.max() == pytest.approx(2.0, abs=1e-9)
    # A 64-sample table, as a coarse Riemann sampler would see it, misses most of the spikes' peak.
    assert get_preset("spikes").sample(64)[1].max() < 1.5


def test_load_tf_accepts_preset_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_tf("preset:mri").digest() == get_preset("mri").digest()
    assert load_tf("mri").digest() == get_preset("mri").digest()
    assert load_tf("ct-bone", domain=(0, 1)).domain == (0.0, 1.0)
    with pytest.raises(InputError, match="unknown preset 'nope'; choose one of ct-angio, ct-bone"):
        load_tf("preset:nope")


def test_missing_file_and_bad_suffix(tmp_path):
    with pytest.raises(InputError, match="does not exist.*presets \\(ct-angio, ct-bone"):
        load_tf(tmp_path / "missing.json")
    p = write(tmp_path, "t.txt", "x")
    with pytest.raises(InputError, match="t.txt.*suffix '.txt'"):
        load_tf(p)
    with pytest.raises(InputError, match="format 'xml' is not one of"):
        load_tf(p, format="xml")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="bin.json.*not UTF-8"):
        load_tf(tmp_path / "bin.json")
    with pytest.raises(InputError, match="unit_distance must be finite and > 0"):
        load_tf("mri", unit_distance=0)
    with pytest.raises(InputError, match="domain must be a pair"):
        load_tf("mri", domain=5.0)


# ---------------------------------------------------------------- issue 10: API types, deep JSON, corrupt files

@pytest.mark.parametrize("value", [None, 3, 2.5, b"tf.json", ["preset:ct-bone"], {"a": 1}])
def test_load_tf_wrong_types_are_input_errors(value):
    with pytest.raises(InputError, match="file path or preset name"):
        load_tf(value)


def test_load_tf_wrong_option_types(tmp_path):
    with pytest.raises(InputError, match="format must be a string"):
        load_tf("preset:ct-bone", format=1)
    with pytest.raises(InputError, match="name must be"):
        load_tf("preset:ct-bone", name=3)
    with pytest.raises(InputError, match="unit_distance"):
        load_tf("preset:ct-bone", unit_distance=10**400)
    with pytest.raises(InputError, match="empty"):
        load_tf("")


def test_deeply_nested_json_tf_is_an_input_error(tmp_path):
    for fmt in (None, "own", "paraview"):
        path = tmp_path / "deep.json"
        path.write_text("[" * 100000 + "]" * 100000)
        with pytest.raises(InputError, match=r"deep\.json.*nested too deeply"):
            load_tf(path, format=fmt)
        path.write_text('{"a":' * 100000 + "1" + "}" * 100000)
        with pytest.raises(InputError, match=r"deep\.json.*nested too deeply"):
            load_tf(path, format=fmt)


def test_huge_numbers_in_tf_files_are_input_errors(tmp_path):
    path = tmp_path / "big.json"
    path.write_text(json.dumps({"format": "preint-tf", "version": 1, "points": [
        {"s": 0, "color": [0, 0, 0], "extinction": 10**400}, {"s": 1, "color": [1, 1, 1], "extinction": 1}]}))
    with pytest.raises(InputError, match="big.json"):
        load_tf(path)
    with pytest.raises(InputError, match="too wide|finite"):
        load_tf("preset:ct-bone", domain=(-1e308, 1e308))
