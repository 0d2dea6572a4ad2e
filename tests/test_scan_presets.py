"""Scan presets (CT in HU, MRI with percentile domains) and the percentile-domain model.

Preset numbers are checked at the phantom's tissue values (slicer.io.synthetic.CT_HEAD_HU),
then rendered on a small phantom through the real GL renderer.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from preint import InputError, TransferFunction, get_preset, load_tf, percentile_range, resolve_domain, save_tf
from slicer.model.camera import Camera
from slicer.io.synthetic import CT_HEAD_HU, ct_head, ramp_volume
from slicer.model.volume import Volume

HU = CT_HEAD_HU
MRI = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "mri_t1_small.nii.gz"


def tau(name, hu):
    return float(get_preset(name).evaluate(hu)[1])


def opacity(name, hu, mm):
    """Opacity of a slab ``mm`` thick of constant ``hu`` (extinction per mm)."""
    return 1.0 - math.exp(-tau(name, hu) * mm)


@pytest.mark.parametrize("name", ["ct-skin", "ct-soft-tissue", "ct-bone", "ct-lung", "ct-angio"])
def test_ct_presets_in_hounsfield_units(name):
    tf = get_preset(name)
    assert tf.domain_units == "data" and tf.domain[0] == -1000
    assert tau(name, HU["air"]) == 0.0 and tau(name, -1024) == 0.0   # air is clear
    doc = json.loads((Path(__file__).resolve().parents[1] / "preint" / "presets" / f"{name}.json").read_text())
    assert doc["units"]["scalar"] == "HU"


def test_ct_bone_skull_opaque_soft_tissue_faint():
    assert get_preset("ct-bone").domain == (-1000.0, 2000.0)         # unchanged preset
    assert opacity("ct-bone", HU["outer_table"], 6.5) > 0.9           # a 6.5 mm skull
    assert opacity("ct-bone", HU["skin_fat"], 4.0) < 0.1              # the 4 mm fat shell
    assert opacity("ct-bone", HU["soft_tissue"], 1.0) < 0.02


def test_ct_skin_surface_opaque():
    assert tau("ct-skin", -600) == 0.0
    assert opacity("ct-skin", HU["skin_fat"], 2.0) > 0.85             # 2 mm of skin/fat
    assert tau("ct-skin", HU["soft_tissue"]) == tau("ct-skin", HU["outer_table"]) == 1.0


def test_ct_soft_tissue_translucent():
    assert 0.3 < opacity("ct-soft-tissue", HU["grey_matter"], 10.0) < 0.5   # tau 0.05 per mm
    assert opacity("ct-soft-tissue", HU["skin_fat"], 4.0) < 0.05
    assert tau("ct-soft-tissue", HU["outer_table"]) > tau("ct-soft-tissue", HU["soft_tissue"])


def test_ct_lung_air_ish_semi_transparent():
    assert get_preset("ct-lung").domain == (-1000.0, 200.0)
    assert tau("ct-lung", -850) == pytest.approx(0.02, abs=1e-12)
    assert 0.1 < opacity("ct-lung", -850, 10.0) < 0.3                  # lung parenchyma
    assert tau("ct-lung", -700) == pytest.approx(0.05, abs=1e-12)
    # Soft tissue and bone are clear; beyond the domain the clamped end is transparent.
    assert tau("ct-lung", HU["soft_tissue"]) == tau("ct-lung", HU["outer_table"]) == 0.0


def test_ct_angio_vessels_opaque_bone_faint():
    assert opacity("ct-angio", 300, 2.0) > 0.6
    assert tau("ct-angio", HU["soft_tissue"]) == 0.0
    assert tau("ct-angio", HU["outer_table"]) <= 0.05


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(48, 48, 22))


def render(ctx, volume, tf, **options):
    from slicer.engine.renderer import Renderer, render as render_frame
    camera = Camera.fit(volume.extent, width=48, height=48)
    with Renderer(ctx=ctx) as r:
        frame = render_frame(volume, camera, tf, renderer=r, **options)
        return frame.image, frame.info.as_dict()


@pytest.mark.parametrize("name, centre_alpha", [("ct-bone", (0.99, 1.0)), ("ct-skin", (0.99, 1.0)),
                                                ("ct-soft-tissue", (0.99, 1.0)),
                                                ("ct-lung", (0.0, 0.6)), ("ct-angio", (0.05, 1.0))])
def test_presets_render_the_phantom(ctx, head, name, centre_alpha):
    # ct-angio: no vessels here, but on this coarse grid (4.8 mm blur) the skull's edges pass
    # through vessel values (150..500 HU) over millimetres, as bone edges do in real scans.
    rgba, info = render(ctx, head, get_preset(name))
    assert info["scalar_range"] == get_preset(name).domain
    lo, hi = centre_alpha
    a = rgba[22:26, 22:26, 3]
    assert np.all((a >= lo) & (a <= hi)), (name, a.min(), a.max())
    # Inside the box but outside the head (air, no headrest) nothing is drawn.
    assert rgba[11, 11, 3] < 1e-3 and rgba[0, 0, 3] == 0.0


# -- percentile domains -------------------------------------------------------------------------
def test_percentile_range_exact_when_sampled_whole():
    rng = np.random.default_rng(1)
    data = rng.normal(100, 20, (10, 11, 12)).astype(np.float32)
    lo, hi = percentile_range(data, (2, 98), background=None)
    np.testing.assert_allclose((lo, hi), np.percentile(data.astype(np.float64), [2, 98]), rtol=0, atol=1e-9)


def test_percentile_range_leaves_out_the_background():
    data = np.zeros((20, 20, 20), dtype=np.uint8)
    data[5:15] = np.arange(100, 200, 0.25).astype(np.uint8).reshape(20, 20)  # 100..199, 40 % of the nodes
    lo, hi = percentile_range(data, (0, 100))
    assert (lo, hi) == (100.0, 199.0)
    fg = data[data > 0].astype(float)
    np.testing.assert_allclose(percentile_range(data, (10, 90)), np.percentile(fg, [10, 90]), atol=1e-9)
    # The default threshold is min + 5 % of (max - min): 9.95 here.
    data[0, 0, :5] = 9
    data[0, 1, :5] = 10
    assert percentile_range(data, (0, 100))[0] == 10.0
    with pytest.raises(InputError, match="no voxels lie above the background"):
        percentile_range(np.zeros((4, 4, 4)), (1, 99), background=0)


def test_percentile_range_strided_sample_of_a_memmap(tmp_path):
    # A ramp 0..1 over a million nodes: a 10^3 sample (stride 10) still gives the percentiles.
    n = 100
    ramp = (np.arange(n ** 3, dtype=np.float64) / (n ** 3 - 1)).astype(np.float32).reshape(n, n, n)
    np.save(tmp_path / "r.npy", ramp)
    mm = np.load(tmp_path / "r.npy", mmap_mode="r")
    lo, hi = percentile_range(mm, (10, 90), background=None, max_samples=1000)
    # Exactly the percentiles of the documented sample data[::10, ::10, ::10] ...
    np.testing.assert_allclose((lo, hi), np.percentile(ramp[::10, ::10, ::10].astype(np.float64), [10, 90]),
                               rtol=0, atol=1e-12)
    # ... which are within one stride (10 of 100 nodes along the slowest axis) of the whole's.
    assert abs(lo - 0.1) < 0.1 and abs(hi - 0.9) < 0.1
    # The bound holds: a 101^3 grid needs stride 11 for 1000 samples (ceil(101/11)^3 = 1000).
    from preint.transfer import sample_stride
    assert sample_stride((101, 101, 101), 1000) == 11
    assert sample_stride((10, 10, 10), 1000) == 1 and sample_stride((10, 10, 10), 999) == 2
    for shape, m in [((7, 300, 2), 50), ((512, 512, 400), 2 ** 20), ((3, 3, 3), 1)]:
        s = sample_stride(shape, m)
        assert math.prod(-(-k // s) for k in shape) <= m
        assert s == 1 or math.prod(-(-k // (s - 1)) for k in shape) > m


def test_percentile_errors():
    with pytest.raises(InputError, match="percentiles .* must satisfy 0 <= lo < hi <= 100"):
        percentile_range(np.arange(10.0), (50, 10))
    with pytest.raises(InputError, match="percentile domain is empty"):
        percentile_range(np.full((4, 4), 7.0), (1, 99), background=None)
    with pytest.raises(InputError, match="within 0..100"):
        TransferFunction([0, 1], [[0, 0, 0]] * 2, [0, 1], domain=(0, 120), domain_units="percentile")
    with pytest.raises(InputError, match="domain_units 'hu' is unknown"):
        TransferFunction([0, 1], [[0, 0, 0]] * 2, [0, 1], domain_units="hu")


def test_percentile_tf_files_and_identity(tmp_path):
    tf = get_preset("mri-t1")
    assert tf.domain_units == "percentile" and tf.domain == (1.0, 99.5)
    p = save_tf(tf, tmp_path / "t.json")
    assert json.loads(p.read_text())["domain_units"] == "percentile"
    back = load_tf(p)
    assert back.domain_units == "percentile" and back == tf
    same_numbers = TransferFunction(tf.scalars, tf.colors, tf.extinction, domain=tf.domain)
    assert same_numbers.digest() != tf.digest()
    # Data-unit TFs keep the digest they had (no domain_units written or hashed).
    assert "domain_units" not in json.loads(save_tf(same_numbers, tmp_path / "d.json").read_text())
    with pytest.raises(InputError, match="cannot store a percentile domain"):
        save_tf(tf, tmp_path / "t.csv")
    from preint import bake
    with pytest.raises(InputError, match="percentile domain, known only against a volume"):
        bake(tf, size=8)
    # An explicit domain in data units resolves it by hand.
    fixed = load_tf("mri-t1", domain=(10, 200))
    assert fixed.domain_units == "data" and fixed.domain == (10.0, 200.0)
    assert fixed.scalars[0] == 10.0 and fixed.scalars[-1] == 200.0
    bad = {"format": "preint-tf", "version": 1, "domain_units": "percentile",
           "points": [{"s": 0, "color": [0, 0, 0], "extinction": 0}, {"s": 1, "color": [0, 0, 0], "extinction": 1}]}
    (tmp_path / "b.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match="a percentile TF needs key 'domain'"):
        load_tf(tmp_path / "b.json")


def test_volume_resolves_percentile_domain():
    vol = ramp_volume((20, 20, 20), lo=0.0, hi=100.0)
    rng, source = vol.resolve_range(None, (10, 90), domain_units="percentile")
    assert source == "transfer-function percentile domain"
    assert rng == percentile_range(vol.data, (10, 90))
    assert rng == resolve_domain(TransferFunction([10, 90], [[0, 0, 0]] * 2, [0, 1], domain_units="percentile"),
                                 vol.data)
    # An explicit range still wins over the TF's domain.
    assert vol.resolve_range((1, 2), (10, 90), domain_units="percentile")[0] == (1.0, 2.0)


def test_percentile_tf_renders_as_the_resolved_tf(ctx):
    vol = ct_head(shape=(32, 32, 16), noise=0)
    pct = get_preset("mri-t1")
    lo, hi = resolve_domain(pct, vol.data)
    a, info = render(ctx, vol, pct)
    b, _ = render(ctx, vol, pct.with_domain(lo, hi, units="data"))
    assert info["scalar_range"] == (lo, hi) and info["scalar_range_source"] == "transfer-function percentile domain"
    assert np.abs(a - b).max() <= 1e-6 and a[..., 3].max() > 0.5


@pytest.mark.skipif(not MRI.exists(), reason="needs ../shared/data/mri_t1_small.nii.gz")
def test_mri_presets_on_a_real_scan(tmp_path, capsys):
    pytest.importorskip("nibabel")
    from slicer.app.cli import main
    from slicer.io.readers import load_volume
    vol = load_volume(MRI)
    for name in ("mri-t1", "mri-t2"):
        lo, hi = resolve_domain(get_preset(name), vol.data)
        assert 0 < lo < hi <= vol.data_range[1]
    out = tmp_path / "m.npy"
    assert main(["render", str(MRI), "--tf", "mri-t1", "-o", str(out), "--size", "32", "32"]) == 0
    err = capsys.readouterr().err
    assert "from transfer-function percentile domain" in err
    assert np.load(out)[14:18, 14:18, 3].min() > 0.3
