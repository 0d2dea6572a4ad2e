"""table_size="auto": the table's size chosen per TF from its narrowest feature (preint.table_size).

References: the rule on the presets and on hand-made TFs; in GL, the field linear in world
space of tests/test_table_error.py (pre-integration exact in principle) against the float64
reference of the TF itself (sampled at 4096 points: every control point of ``spikes`` is
k/255 of its domain, so 4096 samples miss no peak), where the table's front/back
interpolation across the spikes is the whole error.
"""
import numpy as np
import pytest

from preint.presets import get_preset
from preint.table_size import (MAX_AUTO_SIZE, MIN_AUTO_SIZE, auto_lengths, auto_table_size,
                               narrowest_feature)
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.model.options import Classification, Sampling, sized_classification
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer
from tests.test_table_error import linear_volume as _linear_volume


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def _peak(width, at=0.5):
    """Extinction 0 outside a triangle ``width`` wide (domain [0, 1]), 20 at its tip."""
    s = [0.0, at - width / 2, at, at + width / 2, 1.0]
    return TransferFunction(s, np.ones((5, 3)), [0.0, 0.0, 20.0, 0.0, 0.0], domain=(0.0, 1.0))


@pytest.mark.parametrize("name, size", [
    ("ramp", 256), ("grey", 256), ("ct-bone", 256), ("ct-skin", 256), ("mri-t1", 256),
    ("ct-soft-tissue", 512), ("spikes", 1024)])
def test_presets_get_the_size_their_narrowest_feature_needs(name, size):
    n, why = auto_table_size(get_preset(name))
    assert n == size, (name, n, why)
    assert why.startswith("auto: narrowest TF feature")


def test_the_rule_puts_four_samples_across_the_narrowest_change_within_the_caps():
    assert narrowest_feature(_peak(0.1)) == pytest.approx(0.05)
    assert auto_table_size(_peak(0.1))[0] == 256          # 4 / 0.05 = 80
    assert auto_table_size(_peak(0.02))[0] == 512         # 400
    assert auto_table_size(_peak(0.01))[0] == 1024        # 800
    n, why = auto_table_size(_peak(0.001))                # 8000: capped
    assert n == MAX_AUTO_SIZE and "(capped)" in why
    flat = TransferFunction([0.0, 0.3, 1.0], np.full((3, 3), 0.5), [0.2, 0.2, 0.2])
    assert narrowest_feature(flat) is None and auto_table_size(flat)[0] == MIN_AUTO_SIZE
    # A change outside the domain does not count (the table covers the domain only).
    outside = TransferFunction([0.0, 0.001, 0.5, 1.0], np.ones((4, 3)), [0.0, 1.0, 1.0, 1.0],
                               domain=(0.1, 1.0))
    assert auto_table_size(outside)[0] == MIN_AUTO_SIZE
    # Lengths: n^2 L <= 2^23, never below 8 (or below what was asked).
    assert [auto_lengths(n, 32) for n in (256, 512, 1024)] == [32, 32, 8]
    assert auto_lengths(1024, 4) == 4


def test_classification_resolves_auto_and_keeps_a_given_size():
    spikes = get_preset("spikes")
    assert Classification(tf=spikes).table_size == "auto"
    cls, why = sized_classification(Classification(tf=spikes))
    assert (cls.table_size, cls.length_samples) == (1024, 8) and "0.00588" in why
    cls, why = sized_classification(Classification(tf=spikes, table_size=300))
    assert (cls.table_size, cls.length_samples, why) == (300, 32, None)
    # A length count given is kept, also for an auto-sized table (the texture limits judge it).
    cls, _ = sized_classification(Classification(tf=spikes, length_samples=16))
    assert (cls.table_size, cls.length_samples) == (1024, 16)
    assert sized_classification(Classification())[0].table_size == 256      # no TF (mip)


def test_auto_size_cuts_the_spiky_table_error_on_a_linear_field(renderer):
    """Spikes on a field linear in world space: the default now bakes 1024 x 8 and errs less.

    Measured (32², axis / 30°, 20° / 45°, 35.26° views, 2..64 slices, against the TF itself):
    256 x 32 5.8e-2..9.6e-2, 512 x 32 1.0e-2..2.3e-2, auto (1024 x 8) 2.8e-3..5.7e-3.
    """
    vol = _linear_volume()
    tf = get_preset("spikes")
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=30.0, elevation=20.0)
    ref, _ = render_reference(vol, cam, tf, table_size=4096, scalar_range=(0.0, 1.0), tol=1e-6)
    errs = {}
    for label, size in (("256", 256), ("auto", "auto")):
        for slices in (5, 16):
            frame = renderer.render(vol, cam, Classification(tf=tf, table_size=size, scalar_range=(0.0, 1.0)),
                                    Sampling(slices=slices))
            errs[label, slices] = float(np.abs(frame.image - ref).max())
            if size == "auto":
                assert (frame.info.table.size, frame.info.table.lengths) == (1024, 8)
                assert frame.info.table.size_rule.startswith("auto:")
            else:
                assert frame.info.table.size_rule is None
    for slices in (5, 16):
        assert errs["auto", slices] < errs["256", slices] / 3, errs
        assert errs["auto", slices] < 1e-2, errs
