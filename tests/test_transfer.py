"""TransferFunction: evaluation, sampling, opacity conversion, validation and digest, against hand values."""
import hashlib
import math
import struct

import numpy as np
import pytest

from preint import InputError, TransferFunction

# Three points: extinction 0 -> 2 -> 1 per world unit at s = 0, 1, 3.
S = [0.0, 1.0, 3.0]
C = [[0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [0.0, 1.0, 1.0]]
T = [0.0, 2.0, 1.0]


def tf3(**kw):
    return TransferFunction(S, C, T, **kw)


def test_evaluate_matches_hand_values():
    col, ext = tf3().evaluate([0.5, 2.0, 1.0, -1.0, 5.0])
    # Linear between points, constant (clamped) beyond the ends.
    np.testing.assert_allclose(ext, [1.0, 1.5, 2.0, 0.0, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(col, [[0.5, 0.25, 0.0], [0.5, 0.75, 0.5], [1.0, 0.5, 0.0],
                                     [0, 0, 0], [0, 1, 1]], rtol=0, atol=1e-15)


def test_evaluate_keeps_shape():
    col, ext = tf3().evaluate(np.full((2, 3), 2.0))
    assert col.shape == (2, 3, 3) and ext.shape == (2, 3)
    assert np.all(ext == 1.5)


def test_sample_uses_table_positions():
    tf = tf3()
    col, ext = tf.sample(4)  # s = 0, 1, 2, 3
    np.testing.assert_allclose(tf.sample_positions(4), [0.0, 1.0, 2.0, 3.0], rtol=0, atol=0)
    np.testing.assert_allclose(ext, [0.0, 2.0, 1.5, 1.0], rtol=0, atol=1e-15)
    assert col.shape == (4, 3) and ext.shape == (4,)


def test_sample_with_wider_domain_is_constant_beyond_points():
    tf = tf3(domain=(-3.0, 5.0))
    pos = tf.sample_positions(5)  # -3, -1, 1, 3, 5
    np.testing.assert_array_equal(pos, [-3.0, -1.0, 1.0, 3.0, 5.0])
    _, ext = tf.sample(5)
    np.testing.assert_allclose(ext, [0.0, 0.0, 2.0, 1.0, 1.0], rtol=0, atol=1e-15)


def test_spike_between_samples_is_not_seen():
    # A feature narrower than the sample spacing is lost: the documented reason to bake a larger n.
    tf = TransferFunction([0, 0.04, 0.05, 0.06, 1], np.ones((5, 3)), [0, 0, 9, 0, 0])
    assert tf.sample(11)[1].max() == 0.0
    assert tf.sample(101)[1].max() == pytest.approx(9.0, abs=1e-9)


def test_from_opacity_conversion_is_exact():
    tf = TransferFunction.from_opacity([0, 1], [[1, 1, 1]] * 2, [0.5, 0.75], unit_distance=2.0)
    # tau = -ln(1 - alpha)/u
    assert tf.extinction[0] == pytest.approx(math.log(2) / 2, rel=1e-15)
    assert tf.extinction[1] == pytest.approx(math.log(4) / 2, rel=1e-15)
    np.testing.assert_allclose(tf.opacity(2.0), [0.5, 0.75], rtol=1e-15)
    # Opacity for a different slab thickness: 1 - (1 - alpha)^(u'/u).
    np.testing.assert_allclose(tf.opacity(1.0), [1 - 0.5 ** 0.5, 0.5], rtol=1e-15)


@pytest.mark.parametrize("alpha", [1.0, 1.5, -0.1])
def test_from_opacity_rejects_alpha_out_of_range(alpha):
    with pytest.raises(InputError, match=r"control point 1 .*\[0, 1\)"):
        TransferFunction.from_opacity([0, 1], [[1, 1, 1]] * 2, [0.2, alpha])


@pytest.mark.parametrize("args, pattern", [
    (([0.0], [[0, 0, 0]], [0.0]), "at least 2 control points"),
    (([0, 1, 1], [[0, 0, 0]] * 3, [0, 0, 0]), "control point 2 .*not greater"),
    (([0, 2, 1], [[0, 0, 0]] * 3, [0, 0, 0]), "control point 2 .*sort"),
    (([0, 1], [[0, 0, 0], [0, 1.5, 0]], [0, 0]), "colour of control point 1 .*outside"),
    (([0, 1], [[0, 0, 0], [0, 1, 0]], [0, -1]), "extinction of control point 1 is negative"),
    (([0, np.nan], [[0, 0, 0]] * 2, [0, 0]), "scalars of control point 1 is NaN"),
    (([0, 1], [[0, 0, 0]] * 2, [0, np.inf]), "extinction of control point 1 is NaN or infinite"),
    (([0, 1], [[0, 0, 0]] * 3, [0, 0]), "disagree"),
    (([0, 1], [0, 0], [0, 0]), "colors must have 2 dimension"),
])
def test_validation(args, pattern):
    with pytest.raises(InputError, match=pattern):
        TransferFunction(*args)


@pytest.mark.parametrize("domain", [(1, 1), (2, 1), (0, np.inf), ("a", 1)])
def test_bad_domain(domain):
    with pytest.raises(InputError, match="domain"):
        tf3(domain=domain)


def test_default_domain_is_point_range():
    assert tf3().domain == (0.0, 3.0)


def test_with_domain_rescales_points():
    tf = tf3().with_domain(10.0, 16.0)  # s -> 10 + 2 s
    np.testing.assert_allclose(tf.scalars, [10.0, 12.0, 16.0], rtol=0, atol=0)
    assert tf.domain == (10.0, 16.0)
    _, ext = tf.evaluate([11.0, 14.0])
    np.testing.assert_allclose(ext, [1.0, 1.5], rtol=0, atol=1e-15)
    with pytest.raises(InputError, match="domain"):
        tf3().with_domain(1.0, 1.0)


def test_scaled():
    np.testing.assert_array_equal(tf3().scaled(0.5).extinction, [0.0, 1.0, 0.5])
    with pytest.raises(InputError, match="extinction_scale"):
        tf3().scaled(-1)


def test_digest_is_documented_serialisation():
    tf = tf3(name="a", source="x")
    ref = hashlib.sha256(b"preint-tf-1" + struct.pack("<Q", 3)
                         + struct.pack("<2d", 0.0, 3.0) + struct.pack("<3d", *S)
                         + struct.pack("<9d", *np.ravel(C)) + struct.pack("<3d", *T)).hexdigest()
    assert tf.digest() == ref
    assert tf3(name="other").digest() == ref  # names and sources do not change the numbers
    assert tf3(domain=(0, 4)).digest() != ref
    assert TransferFunction(S, C, [0, 2, 1 + 1e-15]).digest() != ref


def test_arrays_are_read_only():
    tf = tf3()
    with pytest.raises(ValueError):
        tf.extinction[0] = 1.0
