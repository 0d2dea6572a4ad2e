"""Property-based tests: whatever a TF file, TF arguments or a table holds, preint returns a
TransferFunction / PreintTable or raises one InputError, never another exception.

Each property runs a bounded number of examples (the suite stays fast); the fuzz is
random bytes, random JSON structures, near-valid documents with hostile values, and
random arrays for the validators.  ``PREINT_FUZZ_EXAMPLES=N`` runs N examples per property.
"""
import json
import os
import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from preint.errors import InputError
from preint.table import PreintTable
from preint.tfio import load_tf
from preint.transfer import TransferFunction

# PREINT_FUZZ_EXAMPLES=5000 for a deeper run on demand.
FUZZ = settings(max_examples=int(os.environ.get("PREINT_FUZZ_EXAMPLES", 120)), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

numbers = st.one_of(st.integers(-10**30, 10**30), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, 1, -1, 0.5, 1e308, -1e308, 5e-324]))
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=8), inner, max_size=6)),
    max_leaves=40)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _tf_or_input_error(path, **kwargs):
    try:
        tf = load_tf(path, **kwargs)
    except InputError as e:
        assert str(e).strip() and " ()" not in str(e) and str(path) in str(e)
        return None
    assert isinstance(tf, TransferFunction)
    return tf


@FUZZ
@given(data=st.binary(max_size=300), suffix=st.sampled_from([".json", ".1dt", ".csv", ".png"]))
def test_random_bytes_as_tf_files(fuzz_dir, data, suffix):
    path = fuzz_dir / f"bytes{suffix}"
    path.write_bytes(data)
    _tf_or_input_error(path)


@FUZZ
@given(doc=json_values, fmt=st.sampled_from([None, "own", "paraview"]))
def test_random_json_structures_as_tf_files(fuzz_dir, doc, fmt):
    path = fuzz_dir / "doc.json"
    path.write_text(json.dumps(doc, allow_nan=True))
    _tf_or_input_error(path, format=fmt)


colour = st.one_of(st.lists(numbers, min_size=3, max_size=3), json_values)
point = st.fixed_dictionaries({"s": numbers, "color": colour},
                              optional={"extinction": numbers, "opacity": numbers, "extra": json_values})


@FUZZ
@given(points=st.lists(point, max_size=5), domain=st.one_of(st.none(), st.lists(numbers, max_size=3)),
       unit=st.one_of(st.none(), numbers), name=st.one_of(st.none(), st.text(max_size=4), numbers))
def test_near_valid_own_tf_documents(fuzz_dir, points, domain, unit, name):
    doc = {"format": "preint-tf", "version": 1, "points": points}
    for key, value in (("domain", domain), ("unit_distance", unit), ("name", name)):
        if value is not None:
            doc[key] = value
    path = fuzz_dir / "own.json"
    path.write_text(json.dumps(doc, allow_nan=True))
    _tf_or_input_error(path)


@FUZZ
@given(rgb=st.lists(numbers, max_size=16), op=st.one_of(st.none(), st.lists(numbers, max_size=16)),
       space=json_values, name=st.one_of(st.none(), st.text(max_size=3)))
def test_near_valid_paraview_presets(fuzz_dir, rgb, op, space, name):
    preset = {"Name": "x", "RGBPoints": rgb, "ColorSpace": space}
    if op is not None:
        preset["Points"] = op
    path = fuzz_dir / "pv.json"
    path.write_text(json.dumps([preset], allow_nan=True))
    _tf_or_input_error(path, name=name)


@FUZZ
@given(rows=st.lists(st.lists(st.one_of(numbers.map(repr), st.text(max_size=4)), max_size=6), max_size=6),
       head=st.sampled_from(["scalar,r,g,b,extinction", "scalar,r,g,b,opacity", "x"]), count=st.integers(-3, 8))
def test_near_valid_csv_and_1dt(fuzz_dir, rows, head, count):
    csv = fuzz_dir / "t.csv"
    csv.write_text("\n".join([head] + [",".join(r) for r in rows]))
    _tf_or_input_error(csv)
    one = fuzz_dir / "t.1dt"
    one.write_text("\n".join([str(count)] + [" ".join(r) for r in rows]))
    _tf_or_input_error(one)


@FUZZ
@given(width=st.integers(0, 6), height=st.integers(0, 3), depth=st.sampled_from([8, 16]),
       ctype=st.sampled_from([0, 2, 3, 4, 6, 7]), body=st.binary(max_size=80), cut=st.integers(0, 200))
def test_corrupt_png_strips(fuzz_dir, width, height, depth, ctype, body, cut):
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, ctype, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(body)) + chunk(b"IEND", b""))
    path = fuzz_dir / "strip.png"
    path.write_bytes(data[:cut] if cut < len(data) else data)
    _tf_or_input_error(path)


@FUZZ
@given(value=st.one_of(st.none(), numbers, st.binary(max_size=4), st.lists(st.text(max_size=3), max_size=3),
                       st.dictionaries(st.text(max_size=3), st.integers(), max_size=2)))
def test_load_tf_wrong_argument_types(value):
    with pytest.raises(InputError):
        load_tf(value)


@FUZZ
@given(s=json_values, c=json_values, t=json_values, domain=json_values)
def test_transfer_function_arguments(s, c, t, domain):
    try:
        tf = TransferFunction(s, c, t, domain=domain)
    except InputError:
        return
    assert np.all(np.isfinite(tf.extinction)) and tf.colors.min() >= 0 and tf.colors.max() <= 1


table_values = hnp.arrays(np.float32, hnp.array_shapes(min_dims=1, max_dims=4, max_side=4),
                          elements=st.floats(-2, 300, width=32) | st.sampled_from([np.nan, np.inf, 0.0, 1.0]))


@FUZZ
@given(rgba=table_values | st.builds(lambda a: np.broadcast_to(a, (1, 3, 3, 4)).copy(),
                                      hnp.arrays(np.float32, 4, elements=st.floats(-1, 2, width=32))),
       lengths=st.one_of(json_values, st.lists(st.floats(-1, 3), max_size=2)), domain=json_values,
       method=st.sampled_from(["exact", "approx", "other"]))
def test_preint_table_validator(rgba, lengths, domain, method):
    try:
        table = PreintTable(rgba, lengths, domain, method=method)
    except InputError:
        return
    v = table.rgba
    assert np.isfinite(v).all() and v[..., 3].min() >= 0 and v[..., 3].max() <= 1 and v[..., :3].min() >= 0
    if method == "exact":
        assert (v[..., :3] - v[..., 3:]).max() <= 1e-6


@FUZZ
@given(data=st.binary(max_size=400), side=st.one_of(st.none(), json_values.map(json.dumps), st.binary(max_size=60)),
       suffix=st.sampled_from([".npz", ".npy", ".raw", ".png"]))
def test_random_table_files(fuzz_dir, data, side, suffix):
    path = fuzz_dir / f"table{suffix}"
    path.write_bytes(data)
    sidecar = fuzz_dir / f"table{suffix}.json"
    if side is None:
        sidecar.unlink(missing_ok=True)
    else:
        sidecar.write_bytes(side if isinstance(side, bytes) else side.encode())
    try:
        PreintTable.load(path)
    except InputError as e:
        assert str(path) in str(e) or str(sidecar) in str(e)
