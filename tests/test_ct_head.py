"""The CT head phantom (slicer.io.synthetic.ct_head): units, orientation and anatomy in world mm."""
import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.synthetic import CT_HEAD_HU, CT_HEAD_SEMI_AXES, ct_head

HU = CT_HEAD_HU


@pytest.fixture(scope="module")
def clean():
    return ct_head(noise=0)


def value_at(vol, world):
    """HU of the node nearest to a world (RAS mm) point, found through the affine."""
    ijk = np.linalg.solve(vol.affine, np.append(np.asarray(world, float), 1.0))[:3]
    i, j, k = np.rint(ijk).astype(int)
    return int(vol.data[k, j, i])


def world_of_nodes(vol, mask):
    """World positions (N, 3) of the nodes where ``mask`` ([k, j, i]) holds."""
    k, j, i = np.nonzero(mask)
    return (vol.affine @ np.stack([i, j, k, np.ones_like(i)]).astype(float))[:3].T


def test_grid_dtype_and_affine(clean):
    vol = clean
    assert vol.data.dtype == np.int16 and vol.data.shape == (110, 256, 256)
    assert vol.spacing == pytest.approx((0.9, 0.9, 1.5), abs=1e-12)
    # LPS storage (DICOM axial): i -> patient left (-x), j -> posterior (-y), k -> superior.
    np.testing.assert_allclose(vol.affine[:3, :3], np.diag([-0.9, -0.9, 1.5]), atol=1e-12)
    assert vol.oriented and vol.axis_codes == "LPS" and not vol.oblique
    np.testing.assert_allclose(vol.center, (0.0, -10.0, 45.0), atol=1e-9)
    air = np.mean(vol.data <= -900)
    assert 0.4 <= air <= 0.6
    assert vol.data.min() == HU["air"] and vol.data.max() == HU["marker"]


def test_tissue_values_at_known_points(clean):
    """Along the patient's right (+x) from the head centre: fat, skull layers, brain."""
    c = np.array(clean.metadata["landmarks"]["head_center"])
    a = CT_HEAD_SEMI_AXES["a"]
    right = lambda depth: c + (a - depth, 0.0, 0.0)       # depth below the skin, mm
    assert value_at(clean, c + (a + 5.0, 0, 0)) == HU["air"]
    assert value_at(clean, right(2.0)) == HU["skin_fat"]
    assert -100 <= HU["skin_fat"] <= -50
    assert value_at(clean, right(5.0 + 1.0)) == HU["outer_table"]      # skull 5 mm below the skin
    assert value_at(clean, right(5.0 + 3.25)) == HU["diploe"]
    assert value_at(clean, right(5.0 + 5.5)) == HU["inner_table"]
    assert value_at(clean, right(5.0 + 10.0)) == HU["grey_matter"]
    assert value_at(clean, c + (30.0, 0, 0)) == HU["white_matter"]
    assert value_at(clean, c) == HU["white_matter"]
    assert value_at(clean, c + (12.0, 5.0, 12.0)) == HU["csf"]            # right ventricle centre
    assert value_at(clean, c + (0.0, 0.0, -75.0)) == HU["soft_tissue"]    # below the skull base
    for name in ("outer_table", "diploe", "inner_table"):
        assert 700 <= HU[name] <= 1500
    for name in ("soft_tissue", "grey_matter", "white_matter"):
        assert 30 <= HU[name] <= 40
    # The skull is 6.5 mm thick: walk along +x and count nodes above 600 HU.
    x = np.arange(0.0, 100.0, 0.9 / 4)
    bone = np.array([value_at(clean, c + (v, 0, 0)) > 600 for v in x])
    assert 5.0 <= bone.sum() * 0.9 / 4 <= 7.0


def test_marker_on_patients_left_and_nose_anterior(clean):
    marks = clean.metadata["landmarks"]
    pts = world_of_nodes(clean, clean.data > 1600)
    centroid = pts.mean(axis=0)
    np.testing.assert_allclose(centroid, marks["marker"], atol=0.5)
    assert centroid[0] < marks["head_center"][0] - 70          # RAS: -x is the patient's left
    tissue = world_of_nodes(clean, clean.data > -500)
    front = tissue[np.argmax(tissue[:, 1])]                    # most anterior tissue (+y)
    assert abs(front[0]) < 2 and abs(front[2] - marks["nose_tip"][2]) < 15
    assert front[1] == pytest.approx(marks["nose_tip"][1], abs=1.0)
    assert front[1] > marks["head_center"][1] + CT_HEAD_SEMI_AXES["b"] + 10
    # Ears are symmetric, the marker is not: the left half holds all the dense nodes.
    assert np.all(pts[:, 0] < 0)


@pytest.mark.parametrize("shape", [(256, 256, 110), (64, 64, 28)])
def test_headrest_one_to_two_voxels_thick(shape):
    vol = ct_head(shape=shape, noise=0)
    marks = vol.metadata["landmarks"]
    c = np.array(marks["head_center"])
    back = c[1] - CT_HEAD_SEMI_AXES["b"] - 1.0                 # 1 mm behind the skin
    j_step = vol.spacing[1]
    ys = np.arange(back, vol.center[1] - 114.0, -j_step)
    line = np.array([value_at(vol, (c[0], y, c[2])) for y in ys])
    # Nodes more than halfway from air to the headrest's HU along the posterior midline.
    thick = np.count_nonzero(line > (HU["air"] + HU["headrest"]) / 2)
    assert 1 <= thick <= 2
    assert line.max() > 0.5 * HU["headrest"]
    assert marks["headrest"][1] < back


@pytest.mark.parametrize("code", ["RAS", "LSA", "PIR", "ILP"])
def test_orientations_hold_the_same_world_anatomy(code):
    ref = ct_head(shape=(40, 44, 20), orientation="RAS", noise=2.0, seed=3)
    vol = ct_head(shape=(40, 44, 20), orientation=code, noise=2.0, seed=3)
    assert vol.axis_codes == code and vol.data.dtype == np.int16
    np.testing.assert_allclose(vol.center, ref.center, atol=1e-9)
    # Every RAS node, carried through both affines, lands on a node with the same value.
    k, j, i = np.indices(ref.data.shape).reshape(3, -1)
    world = ref.affine @ np.stack([i, j, k, np.ones_like(i)]).astype(float)
    ijk = np.rint(np.linalg.solve(vol.affine, world)[:3]).astype(int)
    np.testing.assert_array_equal(vol.data[ijk[2], ijk[1], ijk[0]], ref.data[k, j, i])
    assert vol.metadata["landmarks"] == ref.metadata["landmarks"]


def test_noise_is_seeded_and_small(clean):
    a, b = ct_head(seed=5), ct_head(seed=5)
    np.testing.assert_array_equal(a.data, b.data)
    diff = a.data.astype(float) - clean.data
    assert diff.std() == pytest.approx(4.0, rel=0.03) and abs(diff.mean()) < 0.05
    assert not np.array_equal(ct_head(seed=6, shape=(32, 32, 16)).data,
                              ct_head(seed=5, shape=(32, 32, 16)).data)


def test_options_and_errors():
    vol = ct_head(shape=(64, 64, 28), spacing=(1, 2, 3), center=(1, 2, 3), noise=0)
    assert vol.spacing == (1.0, 2.0, 3.0) and vol.shape_xyz == (64, 64, 28)
    np.testing.assert_allclose(vol.center, (1, 2, 3), atol=1e-12)
    with pytest.raises(InputError, match="orientation 'LRS' must be three axis codes"):
        ct_head(orientation="LRS")
    with pytest.raises(InputError, match="center"):
        ct_head(center=(0, 0))
    with pytest.raises(InputError, match="noise"):
        ct_head(noise=-1)
