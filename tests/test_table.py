"""preint.table: bake, lookup, file formats and input errors (real files in tmp_path)."""
import hashlib
import json

import numpy as np
import pytest
from PIL import Image, PngImagePlugin

from preint.errors import InputError
from preint.table import PreintTable, bake, bake_arrays
from benchmarks.table_reference import reference_table


class StandInTF:
    """A small real TF with the interface bake() needs: piecewise linear control points."""

    def __init__(self, scalars, colors, extinction, *, domain=None, name="stand-in"):
        self.scalars = np.asarray(scalars, float)
        self.colors = np.asarray(colors, float)
        self.extinction = np.asarray(extinction, float)
        self.domain = domain or (float(self.scalars[0]), float(self.scalars[-1]))
        self.name = name
        self.source = None

    def sample(self, n):
        lo, hi = self.domain
        s = lo + np.arange(n) * (hi - lo) / (n - 1)
        colors = np.stack([np.interp(s, self.scalars, self.colors[:, ch]) for ch in range(3)], axis=1)
        return colors, np.interp(s, self.scalars, self.extinction)

    def digest(self):
        return hashlib.sha256(self.scalars.tobytes() + self.colors.tobytes() + self.extinction.tobytes()).hexdigest()


def make_tf():
    return StandInTF([-100.0, 0.0, 40.0, 300.0],
                     [[0.0, 0.0, 1.0], [1.0, 0.2, 0.0], [1.0, 1.0, 1.0], [0.1, 0.9, 0.3]],
                     [0.0, 8.0, 0.5, 30.0])


@pytest.fixture(scope="module")
def table3d():
    return bake(make_tf(), size=14, length_range=(0.1, 2.0), num_lengths=3)


@pytest.fixture(scope="module")
def table2d():
    return bake(make_tf(), size=17, length=0.7)


# ---------------------------------------------------------------- bake

def test_bake_3d_matches_reference(table3d):
    colors, tau = make_tf().sample(14)
    ref = reference_table(colors, tau, np.linspace(0.1, 2.0, 3))
    assert table3d.rgba.dtype == np.float32 and table3d.rgba.shape == (3, 14, 14, 4)
    assert np.abs(table3d.rgba - ref).max() < 1e-5
    assert table3d.is_3d and table3d.size == 14
    assert np.array_equal(table3d.lengths, np.linspace(0.1, 2.0, 3))


def test_bake_2d_matches_reference_and_metadata(table2d):
    colors, tau = make_tf().sample(17)
    ref = reference_table(colors, tau, [0.7])
    assert np.abs(table2d.rgba - ref).max() < 1e-5
    assert not table2d.is_3d
    meta = table2d.metadata
    assert meta["domain"] == [-100.0, 300.0] and table2d.domain == (-100.0, 300.0)
    assert meta["size"] == 17 and meta["lengths"] == [0.7] and meta["method"] == "exact"
    assert meta["tf_sha256"] == make_tf().digest() and meta["tf_name"] == "stand-in"
    assert "world unit" in meta["units"] and meta["axis_order"].startswith("rgba[k, i, j]")
    assert meta["preint_version"]
    json.dumps(meta)


def test_bake_default_length_is_one_and_lengths_array():
    tf = make_tf()
    assert np.array_equal(bake(tf, size=4).lengths, [1.0])
    t = bake(tf, size=4, lengths=[0.5, 1.0, 1.5])
    colors, tau = tf.sample(4)
    assert np.array_equal(t.rgba, bake_arrays(colors, tau, lengths=[0.5, 1.0, 1.5]))


def test_bake_approx_method():
    tf = make_tf()
    t = bake(tf, size=9, length=2.0, method="approx")
    colors, tau = tf.sample(9)
    ref = reference_table(colors, tau, [2.0], method="approx")
    assert t.method == "approx"
    assert np.abs(t.rgba - ref).max() < 1e-5 * max(1.0, np.abs(ref).max())


def test_progress_gives_the_same_table(capsys):
    tf = make_tf()
    plain = bake(tf, size=8, length_range=(0.5, 1.0), num_lengths=5)
    shown = bake(tf, size=8, length_range=(0.5, 1.0), num_lengths=5, progress=True)
    assert np.array_equal(plain.rgba, shown.rgba)
    assert "5/5" in capsys.readouterr().err


def test_bake_arrays_writes_into_out():
    colors, tau = make_tf().sample(6)
    out = np.full((2, 6, 6, 4), np.nan, dtype=np.float32)
    got = bake_arrays(colors, tau, lengths=[1.0, 2.0], out=out)
    assert got is out and np.array_equal(out, bake_arrays(colors, tau, lengths=[1.0, 2.0]))


@pytest.mark.parametrize("kwargs, word", [
    (dict(size=1), "size"),
    (dict(size=2.5), "size"),
    (dict(length=-1.0), "length"),
    (dict(length=float("nan")), "length"),
    (dict(lengths=[1.0, 2.0, 4.0]), "uniformly"),
    (dict(lengths=[2.0, 1.0]), "increasing"),
    (dict(length=1.0, lengths=[1.0]), "only one"),
    (dict(length_range=(1.0, 2.0)), "num_lengths"),
    (dict(length_range=(2.0, 1.0), num_lengths=3), "d_min < d_max"),
    (dict(num_lengths=3), "length_range"),
    (dict(method="riemann"), "method"),
])
def test_bake_bad_input(kwargs, word):
    with pytest.raises(InputError, match=word):
        bake(make_tf(), **{"size": 4, **kwargs})


@pytest.mark.parametrize("colors, tau, word", [
    (np.ones((4, 3)), -np.ones(4), "extinction"),
    (np.ones((4, 2)), np.ones(4), "colors"),
    (np.ones((4, 3)), np.array([1.0, np.nan, 1.0, 1.0]), "finite"),
    (np.ones((1, 3)), np.ones(1), "n >= 2"),
])
def test_bake_arrays_bad_input(colors, tau, word):
    with pytest.raises(InputError, match=word):
        bake_arrays(colors, tau, lengths=1.0)


# ---------------------------------------------------------------- lookup

def _scalar(table, i):
    lo, hi = table.domain
    return lo + i * (hi - lo) / (table.size - 1)


def test_lookup_at_nodes_equals_entries(table3d):
    i = np.arange(14)[:, None]
    j = np.arange(14)[None, :]
    for k, d in enumerate(table3d.lengths):
        got = table3d.lookup(_scalar(table3d, i), _scalar(table3d, j), d)
        assert got.shape == (14, 14, 4)
        assert np.abs(got - table3d.rgba[k]).max() < 1e-12


def test_lookup_between_nodes_is_trilinear(table3d):
    t = table3d.rgba.astype(np.float64)
    fi, fj, fk = 0.25, 0.6, 0.3
    d = table3d.lengths[1] + fk * (table3d.lengths[2] - table3d.lengths[1])
    got = table3d.lookup(_scalar(table3d, 5 + fi), _scalar(table3d, 8 + fj), d)
    want = 0.0
    for dk, wk in ((0, 1 - fk), (1, fk)):
        for di, wi in ((0, 1 - fi), (1, fi)):
            for dj, wj in ((0, 1 - fj), (1, fj)):
                want = want + wk * wi * wj * t[1 + dk, 5 + di, 8 + dj]
    assert np.abs(got - want).max() < 1e-12


def test_lookup_clamps_and_broadcasts(table3d, table2d):
    lo, hi = table3d.domain
    got = table3d.lookup(lo - 50.0, [hi, hi + 1e3], 99.0)
    assert got.shape == (2, 4)
    assert np.abs(got - table3d.rgba[-1, 0, -1]).max() < 1e-12
    assert np.abs(table3d.lookup(lo, lo, 0.0) - table3d.rgba[0, 0, 0]).max() < 1e-12
    assert np.abs(table2d.lookup(_scalar(table2d, 3), _scalar(table2d, 9)) - table2d.rgba[0, 3, 9]).max() < 1e-12


def test_lookup_bad_input(table3d):
    with pytest.raises(InputError, match="d is required"):
        table3d.lookup(0.0, 0.0)
    with pytest.raises(InputError, match="s_f"):
        table3d.lookup(np.nan, 0.0, 1.0)
    with pytest.raises(InputError, match="broadcast"):
        table3d.lookup([0.0, 1.0], [0.0, 1.0, 2.0], 1.0)


# ---------------------------------------------------------------- files

@pytest.mark.parametrize("suffix", [".npz", ".npy", ".raw"])
def test_float_formats_round_trip_bitwise(table3d, tmp_path, suffix):
    path = tmp_path / f"table{suffix}"
    table3d.save(path)
    back = PreintTable.load(path)
    assert np.array_equal(back.rgba, table3d.rgba) and back.rgba.dtype == np.float32
    assert np.array_equal(back.lengths, table3d.lengths)
    assert back.domain == table3d.domain and back.method == table3d.method
    assert back.metadata["tf_sha256"] == table3d.metadata["tf_sha256"]
    if suffix != ".npz":
        assert (tmp_path / f"table{suffix}.json").is_file()


def test_raw_layout_is_documented_little_endian_c_order(table3d, tmp_path):
    path = tmp_path / "t.raw"
    table3d.save(path)
    raw = np.fromfile(path, dtype="<f4")
    side = json.loads((tmp_path / "t.raw.json").read_text())
    assert side["raw_shape"] == [3, 14, 14, 4] and side["raw_dtype"] == "float32"
    assert side["raw_byte_order"] == "little"
    assert raw[((2 * 14 + 5) * 14 + 9) * 4 + 3] == table3d.rgba[2, 5, 9, 3]


@pytest.mark.parametrize("bits", [8, 16])
def test_png_round_trip_within_quantisation(table2d, tmp_path, bits):
    path = tmp_path / f"t{bits}.png"
    table2d.save(path, bit_depth=bits)
    back = PreintTable.load(path)
    scale = (1 << bits) - 1
    assert np.abs(back.rgba - np.clip(table2d.rgba, 0, 1)).max() <= 0.5 / scale + 1e-7
    assert back.domain == table2d.domain and np.array_equal(back.lengths, table2d.lengths)
    with Image.open(path) as im:
        assert im.size == (17, 17) and im.mode.startswith("RGBA")
        assert "preint" in im.info


def test_png_rows_are_front_index_and_pillow_agrees(table2d, tmp_path):
    path = tmp_path / "t.png"
    table2d.save(path)
    with Image.open(path) as im:
        pixels = np.asarray(im.convert("RGBA"))
    want = np.rint(np.clip(table2d.rgba[0].astype(np.float64), 0, 1) * 255)
    assert np.array_equal(pixels, want)  # pixels[row = i, column = j]


def test_png_written_by_pillow_with_filters_loads(table2d, tmp_path):
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, (17, 17, 4), dtype=np.uint8)
    pixels[:, :8] = 128  # smooth parts make Pillow's adaptive filter pick Sub/Up/Average/Paeth
    pixels[..., :3] = np.minimum(pixels[..., :3], pixels[..., 3:])   # a valid exact table: colour <= alpha
    info = PngImagePlugin.PngInfo()
    info.add_text("preint", json.dumps(table2d.metadata))
    path = tmp_path / "pillow.png"
    Image.fromarray(pixels, "RGBA").save(path, pnginfo=info)
    back = PreintTable.load(path)
    assert np.array_equal(np.rint(back.rgba[0] * 255), pixels)


def _filter_row(kind, row, prev, bpp):
    """PNG forward filter of one row (the spec's definitions, written independently)."""
    row = row.astype(np.int64)
    prev = prev.astype(np.int64)
    left = np.concatenate([np.zeros(bpp, np.int64), row[:-bpp]])
    upleft = np.concatenate([np.zeros(bpp, np.int64), prev[:-bpp]])
    if kind == 0:
        pred = np.zeros_like(row)
    elif kind == 1:
        pred = left
    elif kind == 2:
        pred = prev
    elif kind == 3:
        pred = (left + prev) // 2
    else:
        p = left + prev - upleft
        pa, pb, pc = np.abs(p - left), np.abs(p - prev), np.abs(p - upleft)
        pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prev, upleft))
    return ((row - pred) & 0xFF).astype(np.uint8)


@pytest.mark.parametrize("bits", [8, 16])
def test_png_decoder_undoes_every_filter(table2d, tmp_path, bits):
    import struct
    import zlib

    rng = np.random.default_rng(bits)
    dtype = ">u2" if bits == 16 else np.uint8
    pixels = rng.integers(0, 1 << bits, (10, 10, 4))
    pixels[..., :3] = np.minimum(pixels[..., :3], pixels[..., 3:])   # a valid exact table: colour <= alpha
    pixels = pixels.astype(dtype)
    rows = pixels.reshape(10, -1).view(np.uint8)
    bpp = 4 * bits // 8
    raw, prev = b"", np.zeros(rows.shape[1], np.uint8)
    for y in range(10):
        kind = y % 5
        raw += bytes([kind]) + _filter_row(kind, rows[y], prev, bpp).tobytes()
        prev = rows[y]

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    meta = json.dumps(table2d.metadata).encode()
    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 10, 10, bits, 6, 0, 0, 0))
            + chunk(b"tEXt", b"preint\0" + meta) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    path = tmp_path / "filters.png"
    path.write_bytes(data)
    back = PreintTable.load(path)
    with Image.open(path) as im:
        im.load()  # Pillow agrees the file is valid
        assert im.size == (10, 10)
    scale = (1 << bits) - 1
    assert np.array_equal(np.rint(back.rgba[0].astype(np.float64) * scale), pixels.astype(np.float64))


def test_png_refuses_3d_and_bad_bit_depth(table3d, table2d, tmp_path):
    with pytest.raises(InputError, match="2D"):
        table3d.save(tmp_path / "t.png")
    with pytest.raises(InputError, match="bit_depth"):
        table2d.save(tmp_path / "t.png", bit_depth=12)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("suffix", [".npz", ".npy", ".raw", ".png"])
def test_existing_output_needs_force(table2d, tmp_path, suffix):
    path = tmp_path / f"t{suffix}"
    path.write_bytes(b"keep")
    with pytest.raises(InputError, match="already exists"):
        table2d.save(path)
    assert path.read_bytes() == b"keep"
    table2d.save(path, force=True)
    assert np.array_equal(PreintTable.load(path).lengths, [0.7])


def test_existing_sidecar_needs_force(table2d, tmp_path):
    (tmp_path / "t.raw.json").write_text("{}")
    with pytest.raises(InputError, match="already exists"):
        table2d.save(tmp_path / "t.raw")
    assert not (tmp_path / "t.raw").exists()


def test_format_option_overrides_suffix(table2d, tmp_path):
    path = tmp_path / "table.bin"
    table2d.save(path, format="npz")
    with np.load(path) as z:
        assert np.array_equal(z["rgba"], table2d.rgba)
    assert np.array_equal(PreintTable.load(path, format="npz").rgba, table2d.rgba)


def test_load_errors_name_the_file(table2d, tmp_path):
    with pytest.raises(InputError, match="unknown table format"):
        PreintTable.load(tmp_path / "t.xyz")
    with pytest.raises(InputError, match="does not exist"):
        PreintTable.load(tmp_path / "missing.npz")
    table2d.save(tmp_path / "t.raw")
    (tmp_path / "t.raw.json").rename(tmp_path / "elsewhere.json")
    with pytest.raises(InputError, match="sidecar"):
        PreintTable.load(tmp_path / "t.raw")
    (tmp_path / "elsewhere.json").rename(tmp_path / "t.raw.json")
    (tmp_path / "t.raw").write_bytes(b"\0" * 12)
    with pytest.raises(InputError, match="truncated"):
        PreintTable.load(tmp_path / "t.raw")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="bad.npz"):
        PreintTable.load(tmp_path / "bad.npz")
    Image.new("RGB", (4, 4)).save(tmp_path / "rgb.png")
    with pytest.raises(InputError, match="RGBA"):
        PreintTable.load(tmp_path / "rgb.png")
    Image.new("RGBA", (4, 4)).save(tmp_path / "plain.png")
    with pytest.raises(InputError, match="metadata"):
        PreintTable.load(tmp_path / "plain.png")


def test_table_refuses_lengths_lookup_cannot_interpolate(table2d, tmp_path):
    # lookup() interpolates on linspace(d_min, d_max, L): other spacings would give wrong entries.
    rgba = np.zeros((3, 4, 4, 4), np.float32)
    with pytest.raises(InputError, match="uniformly spaced"):
        PreintTable(rgba, [1.0, 2.0, 8.0], (0.0, 1.0))
    table2d.save(tmp_path / "t.npy")
    side = tmp_path / "t.npy.json"
    meta = json.loads(side.read_text())
    side.write_text(json.dumps({**meta, "domain": 5}))
    with pytest.raises(InputError, match="t.npy.*domain must be two numbers"):
        PreintTable.load(tmp_path / "t.npy")


def test_bake_refuses_tables_beyond_the_memory_limit():
    class _TF:  # only the size check runs: the TF is never sampled
        domain, name, source = (0.0, 1.0), "x", None

        def sample(self, n):
            raise AssertionError("sampled before the size check")

    with pytest.raises(InputError, match=r"needs 6\.0 GiB.*reduce size"):
        bake(_TF(), size=20000, length=1.0)


# ---------------------------------------------------------------- lit bake, quadrature, exports

def test_bake_lit_arrays_validates_and_writes_into_out():
    import preint
    from preint.errors import InputError

    colors, tau = np.random.default_rng(3).random((6, 3)), np.linspace(0, 3, 6)
    main, back = preint.bake_lit_arrays(colors, tau, lengths=[0.5, 1.0])
    assert main.shape == back.shape == (2, 6, 6, 4) and main.dtype == back.dtype == np.float32
    assert np.array_equal(main, preint.bake_arrays(colors, tau, lengths=[0.5, 1.0]))
    out, out_back = np.empty_like(main), np.empty_like(back)
    got = preint.bake_lit_arrays(colors, tau, lengths=[0.5, 1.0], out=out, out_back=out_back)
    assert got[0] is out and got[1] is out_back and np.array_equal(out_back, back)
    for kwargs, word in (({"lengths": [0.0]}, "lengths"), ({"lengths": [1.0], "out": out}, "out"),
                         ({"lengths": [0.5, 1.0], "out": out, "out_back": out}, "separate")):
        with pytest.raises(InputError, match=word):
            preint.bake_lit_arrays(colors, tau, **kwargs)
    with pytest.raises(InputError, match="finite"):
        preint.bake_lit_arrays(colors, np.r_[tau[:-1], np.nan], lengths=[1.0])
    with pytest.raises(InputError, match=">= 0"):
        preint.bake_lit_arrays(colors, -tau, lengths=[1.0])


def test_gauss_legendre01_integrates_polynomials_exactly():
    from preint.errors import InputError
    from preint.quadrature import gauss_legendre01

    for n in (1, 3, 8):
        x, w = gauss_legendre01(n)
        assert np.all(np.diff(x) > 0) and np.allclose(x + x[::-1], 1.0, rtol=0, atol=1e-15)
        for deg in range(2 * n):
            assert abs(np.dot(w, x ** deg) - 1.0 / (deg + 1)) < 1e-14
        with pytest.raises(ValueError):
            x[0] = 0.0           # cached rules are read-only
    for bad in (0, 2.5, True, "3"):
        with pytest.raises(InputError, match="nodes"):
            gauss_legendre01(bad)


# ---------------------------------------------------------------- table validation and pairs

def _bad(rgba, where, value):
    rgba = rgba.copy()
    rgba[where] = value
    return rgba


@pytest.mark.parametrize("where, value, words", [
    ((0, 2, 3, 1), np.nan, r"\[k=0, i=2, j=3\] G = nan is not finite"),
    ((0, 1, 1, 3), np.inf, r"\[k=0, i=1, j=1\] A = inf is not finite"),
    ((0, 4, 0, 3), 1.5, r"\[k=0, i=4, j=0\] A = 1.5 is outside \[0, 1\]"),
    ((0, 4, 0, 3), -0.25, r"A = -0.25 is outside \[0, 1\]"),
    ((0, 5, 6, 0), -1e-3, r"\[k=0, i=5, j=6\] R = -0.001 is a negative colour"),
])
def test_table_refuses_bad_values_naming_entry_and_value(table2d, where, value, words):
    with pytest.raises(InputError, match=words):
        PreintTable(_bad(table2d.rgba, where, value), table2d.lengths, table2d.domain)
    with pytest.raises(InputError, match=words):
        PreintTable(_bad(table2d.rgba, where, value), table2d.lengths, table2d.domain, method="approx")


def test_table_colour_above_alpha_depends_on_method(table2d):
    rgba = _bad(table2d.rgba, (0, 3, 9, 2), table2d.rgba[0, 3, 9, 3] + 1e-3)
    with pytest.raises(InputError, match=r"\[k=0, i=3, j=9\] B = .* colour above its alpha"):
        PreintTable(rgba, table2d.lengths, table2d.domain)
    # Rounding slack is allowed; approx tables (no self-attenuation) may exceed alpha.
    PreintTable(_bad(table2d.rgba, (0, 3, 9, 2), table2d.rgba[0, 3, 9, 3] + 5e-7), table2d.lengths, table2d.domain)
    PreintTable(rgba, table2d.lengths, table2d.domain, method="approx")


def test_table_scaled_to_255_is_refused_with_a_hint(table2d, tmp_path):
    scaled = np.rint(table2d.rgba * 255)
    with pytest.raises(InputError, match="8-bit table.*divide by 255"):
        PreintTable(scaled, table2d.lengths, table2d.domain)
    # Loaded from a file: the message names the file.
    np.savez(tmp_path / "scaled.npz", rgba=scaled.astype(np.float32), lengths=table2d.lengths,
             metadata=np.array(json.dumps(table2d.metadata)))
    with pytest.raises(InputError, match=r"scaled\.npz.*entry \[k=0"):
        PreintTable.load(tmp_path / "scaled.npz")


def test_table_refuses_wrong_types(table2d):
    for kwargs, words in (({"rgba": "abc"}, "real numbers|shape"), ({"rgba": [[1, 2]]}, "shape"),
                          ({"lengths": {"a": 1}}, "lengths"), ({"domain": None}, "domain"),
                          ({"method": ["exact"]}, "method"), ({"metadata": [1]}, "metadata")):
        args = {"rgba": table2d.rgba, "lengths": table2d.lengths, "domain": table2d.domain, **kwargs}
        with pytest.raises(InputError, match=words):
            PreintTable(args.pop("rgba"), args.pop("lengths"), args.pop("domain"), **args)


@pytest.mark.parametrize("suffix", [".npy", ".raw"])
def test_mismatched_table_and_sidecar_are_refused(table2d, tmp_path, suffix):
    other = PreintTable(table2d.rgba * 0.5, table2d.lengths, table2d.domain)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    table2d.save(tmp_path / "a" / f"t{suffix}")
    other.save(tmp_path / "b" / f"t{suffix}")
    side = json.loads((tmp_path / "a" / f"t{suffix}.json").read_text())
    assert side["data_bytes"] == (tmp_path / "a" / f"t{suffix}").stat().st_size and len(side["data_sha256"]) == 64
    back = PreintTable.load(tmp_path / "a" / f"t{suffix}")
    assert np.array_equal(back.rgba, table2d.rgba) and "data_sha256" not in back.metadata
    # Same size, other data: the digest tells.
    (tmp_path / "a" / f"t{suffix}").write_bytes((tmp_path / "b" / f"t{suffix}").read_bytes())
    with pytest.raises(InputError, match=rf"t\{suffix}' does not match its sidecar .*t\{suffix}\.json.*sha256"):
        PreintTable.load(tmp_path / "a" / f"t{suffix}")
    # Sidecars of older preint versions (no digest) still load.
    for key in ("data_bytes", "data_sha256"):
        side.pop(key)
    (tmp_path / "b" / f"t{suffix}.json").write_text(json.dumps(side))
    assert np.array_equal(PreintTable.load(tmp_path / "b" / f"t{suffix}").rgba, other.rgba)


def test_corrupt_sidecars_and_metadata_are_input_errors(table2d, tmp_path):
    table2d.save(tmp_path / "t.raw")
    side = tmp_path / "t.raw.json"
    good = json.loads(side.read_text())
    for change in ({"raw_shape": ["1", 17, 17, 4]}, {"raw_shape": 7}, {"lengths": {"x": 1}},
                   {"domain": "zero to one"}, {"method": None}):
        side.write_text(json.dumps({**good, **change}))
        with pytest.raises(InputError, match="t.raw"):
            PreintTable.load(tmp_path / "t.raw")
    side.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(InputError, match=r"t\.raw\.json.*nested too deeply"):
        PreintTable.load(tmp_path / "t.raw")
    np.savez(tmp_path / "deep.npz", rgba=table2d.rgba, lengths=table2d.lengths,
             metadata=np.array("[" * 100000 + "]" * 100000))
    with pytest.raises(InputError, match="deep.npz"):
        PreintTable.load(tmp_path / "deep.npz")
