"""Zarr / OME-Zarr input, lazy volumes and level of detail (slicer.model.lazy, slicer.io.readers.zarr_files, slicer.planning.lod).

Pyramids are written with zarr itself into tmp_path (or fsspec's memory://, or
served over a loopback HTTP server): the CT phantom (int16 HU) at 64x64x48
and two box-downsampled levels.  References: the same data as an ndarray
(renders within 1e-6, reductions exactly), level k loaded on its own (1e-6),
closed-form pixel sizes, and a counting store for what is read.
"""
import functools
import http.server
import threading

import numpy as np
import pytest

zarr = pytest.importorskip("zarr")

from preint import get_preset  # noqa: E402
from preint.errors import InputError  # noqa: E402
from slicer.model import lazy  # noqa: E402
from slicer.planning.bricks import brick_grid, brick_ranges  # noqa: E402
from slicer.model.camera import Camera  # noqa: E402
from slicer.app.cli import main  # noqa: E402
from slicer.planning.lod import choose_level, level_volume, pixel_size  # noqa: E402
from slicer.model.options import Classification, Sampling  # noqa: E402
from slicer.io.readers.zarr_files import CountingStore, read_zarr  # noqa: E402
from slicer.engine.renderer import Renderer  # noqa: E402
from slicer.io.synthetic import ct_head  # noqa: E402
from slicer.model.volume import Volume, read_block  # noqa: E402
from slicer.io.readers import load_volume

SHAPE_XYZ = (64, 64, 48)
SPACING = (0.8, 0.8, 1.25)            # mm
CHUNK = 16
TOL = 1e-6


def _levels(data, n=3):
    """Box means by 2 per level (Volume.downsample), finest first."""
    vol = Volume(data, spacing=SPACING)
    out = [vol]
    for _ in range(n - 1):
        out.append(out[-1].downsample(2))
    return out


def write_pyramid(where, data, *, version="0.4", lead=(), unit="millimeter", labels=None):
    """An OME-Zarr image of ``data`` (and its 2 coarser levels) at ``where`` (path, URL or store).

    ``lead``: sizes of leading (t, c) axes, data repeated with offsets per index.
    """
    fmt = 2 if version == "0.4" else 3
    g = zarr.open_group(where, mode="w", zarr_format=fmt)
    names = {"t": "time", "c": "channel"}
    lead_names = ["t", "c"][2 - len(lead):]
    axes = [{"name": a, "type": names[a]} for a in lead_names] + \
        [{"name": a, "type": "space", "unit": unit} for a in "zyx"]
    to_unit = {"millimeter": 1.0, "micrometer": 1e3}[unit]
    datasets = []
    for k, vol in enumerate(_levels(data)):
        arr = np.asarray(vol.data)
        # (t, c) block i holds the data + 10 i, so a wrong choice shows.
        full = np.stack([arr + 10 * i for i in range(int(np.prod(lead)))]).reshape(tuple(lead) + arr.shape) \
            if lead else arr
        g.create_array(str(k), data=full, chunks=(1,) * len(lead) + (CHUNK,) * 3)
        s = np.array(vol.spacing)[::-1] * to_unit
        t = 0.5 * (2 ** k - 1) * np.array(SPACING)[::-1] * to_unit
        datasets.append({"path": str(k), "coordinateTransformations": [
            {"type": "scale", "scale": [1.0] * len(lead) + s.tolist()},
            {"type": "translation", "translation": [0.0] * len(lead) + t.tolist()}]})
    ms = {"version": version, "axes": axes, "datasets": datasets, "name": "ct"}
    if version == "0.4":
        g.attrs["multiscales"] = [ms]
        if labels:
            g.attrs["omero"] = {"channels": [{"label": x} for x in labels]}
    else:
        ome = {"version": "0.5", "multiscales": [{k: v for k, v in ms.items() if k != "version"}]}
        if labels:
            ome["omero"] = {"channels": [{"label": x} for x in labels]}
        g.attrs["ome"] = ome
    return g


@pytest.fixture(scope="module")
def head():
    return np.ascontiguousarray(ct_head(shape=SHAPE_XYZ).data)


@pytest.fixture(scope="module")
def pyramid_dir(head, tmp_path_factory):
    root = tmp_path_factory.mktemp("zarr")
    write_pyramid(str(root / "ct.zarr"), head, version="0.4")
    write_pyramid(str(root / "ct5.zarr"), head, version="0.5")
    return root


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def _camera(vol, size=40, **kw):
    return Camera.fit(vol.extent, width=size, height=size, azimuth=30.0, elevation=20.0,
                      target=vol.center, **kw)


CLS = Classification(tf=get_preset("ct-bone"), table_size=64)


# -- reading ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ct.zarr", "ct5.zarr"])
def test_ome_zarr_levels_spacing_and_affine(pyramid_dir, head, name):
    vol = load_volume(pyramid_dir / name)
    assert vol.lazy and len(vol.levels) == 3 and vol.metadata["format"] == "ome-zarr"
    assert vol.metadata["ngff_version"] == ("0.4" if name == "ct.zarr" else "0.5")
    refs = _levels(head)
    for k, (lv, ref) in enumerate(zip(vol.levels, refs)):
        assert lv.shape_xyz == ref.shape_xyz
        np.testing.assert_allclose(lv.spacing, np.array(SPACING) * 2 ** k, rtol=1e-12)
        np.testing.assert_allclose(lv.affine[:3, 3], 0.5 * (2 ** k - 1) * np.array(SPACING), rtol=1e-12)
        np.testing.assert_allclose(lv.affine[:3, :3], np.diag(lv.spacing), rtol=0, atol=0)
        assert vol.metadata["levels"][k]["shape_xyz"] == ref.shape_xyz
        assert vol.metadata["levels"][k]["chunks_xyz"] == tuple(min(CHUNK, n) for n in ref.shape_xyz)
        assert np.array_equal(np.asarray(lv.data), ref.data)
    assert vol.levels[0].data.dtype == np.int16


def test_units_become_mm(tmp_path, head):
    write_pyramid(str(tmp_path / "um.zarr"), head, unit="micrometer")
    vol = load_volume(tmp_path / "um.zarr")
    np.testing.assert_allclose(vol.spacing, SPACING, rtol=1e-12)
    assert vol.metadata["units"] == ["micrometer"] * 3


def test_channel_and_time_choice(tmp_path, head):
    small = head[:16, :16, :16]
    write_pyramid(str(tmp_path / "tc.zarr"), small, lead=(2, 3), labels=["dapi", "gfp", "rfp"])
    path = tmp_path / "tc.zarr"
    with pytest.raises(InputError, match=r"2 time points .*--time.*0\.\.1"):
        load_volume(path, channel=0)
    with pytest.raises(InputError, match=r"3 channels .*0\.\.2 \(labels 'dapi', 'gfp', 'rfp'\)"):
        load_volume(path, time=1)
    with pytest.raises(InputError, match=r"channel 3 .* not one of 0\.\.2"):
        load_volume(path, time=0, channel=3)
    with pytest.raises(InputError, match=r"no channel labelled 'cy5'; choose one of 'dapi', 'gfp', 'rfp'"):
        load_volume(path, time=0, channel="cy5")
    vol = load_volume(path, time=1, channel="gfp")
    assert vol.metadata["time"] == 1 and vol.metadata["channel"] == 1 and vol.metadata["axes"] == "tczyx"
    assert np.array_equal(np.asarray(vol.data), small + 10 * (1 * 3 + 1))
    assert np.array_equal(np.asarray(load_volume(path, time=0, channel=2, level=1).data),
                          _levels(small)[1].data + 20)


def test_plain_zarr_arrays_v2_and_v3(tmp_path, head):
    for fmt in (2, 3):
        path = tmp_path / f"plain{fmt}.zarr"
        arr = zarr.create_array(str(path), shape=(1,) + head.shape, dtype=">i2", chunks=(1, 16, 16, 16),
                                zarr_format=fmt)
        arr[:] = head[None]
        vol = load_volume(path, spacing=SPACING)
        assert vol.lazy and vol.data.dtype == np.int16 and vol.levels == (vol,)
        assert np.array_equal(np.asarray(vol.data), head)
        np.testing.assert_allclose(vol.spacing, SPACING)
        with pytest.raises(InputError, match="no channel axis"):
            load_volume(path, channel=0)


def test_reader_errors_name_the_store(tmp_path, head):
    with pytest.raises(InputError, match="does not exist"):
        load_volume(tmp_path / "missing.zarr")
    g = zarr.open_group(str(tmp_path / "bare.zarr"), mode="w")
    g.create_array("raw", data=head[:4, :4, :4])
    with pytest.raises(InputError, match=r"'.*bare.zarr' is a Zarr group without OME-Zarr .*\(raw\)"):
        load_volume(tmp_path / "bare.zarr")
    g = write_pyramid(str(tmp_path / "bad.zarr"), head[:8, :8, :8])
    ms = g.attrs["multiscales"]
    ms[0]["axes"][2]["unit"] = "parsec"
    g.attrs["multiscales"] = ms
    with pytest.raises(InputError, match="space unit 'parsec'"):
        load_volume(tmp_path / "bad.zarr")
    ms[0]["axes"] = ms[0]["axes"][1:]
    g.attrs["multiscales"] = ms
    with pytest.raises(InputError, match=r"space axes \['y', 'x'\]"):
        load_volume(tmp_path / "bad.zarr")
    with pytest.raises(InputError, match="level 7 .* not one of 0..2"):
        load_volume(_good(tmp_path, head), level=7)
    np.save(tmp_path / "x.npy", np.zeros((2, 2, 2), np.float32))
    with pytest.raises(InputError, match="only for Zarr"):
        load_volume(tmp_path / "x.npy", channel=1)
    with pytest.raises(InputError, match="level is only for Zarr"):
        load_volume(tmp_path / "x.npy", level=0)
    with pytest.raises(InputError, match="cannot be opened as a Zarr"):
        load_volume("http://127.0.0.1:9/nothing.zarr")


def _good(tmp_path, head):
    path = tmp_path / "good.zarr"
    write_pyramid(str(path), head[:16, :16, :16])
    return path


def test_cli_reports_level_and_errors(pyramid_dir, tmp_path, capsys):
    out = tmp_path / "a.png"
    code = main(["render", str(pyramid_dir / "ct.zarr"), "--tf", "ct-bone", "-o", str(out),
                 "--size", "16", "16"])
    err = capsys.readouterr().err
    assert code == 0 and "level    1 of levels 0..2 (32x32x24" in err and "level of detail" in err
    code = main(["render", str(pyramid_dir / "ct.zarr"), "--tf", "ct-bone", "-o", str(out), "--force",
                 "--size", "16", "16", "--pyramid-level", "0"])
    err = capsys.readouterr().err
    assert code == 0 and "level    0 of levels 0..2 (64x64x48" in err and "forced" in err
    code = main(["render", str(pyramid_dir / "ct.zarr"), "--tf", "ct-bone", "-o", str(tmp_path / "b.png"),
                 "--pyramid-level", "3"])
    err = capsys.readouterr().err
    assert code == 2 and "has 3 level(s) (0..2)" in err and "Traceback" not in err
    assert not (tmp_path / "b.png").exists()


# -- rendering --------------------------------------------------------------------------------
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_lazy_render_equals_ndarray_render(renderer, pyramid_dir, projection):
    vol = load_volume(pyramid_dir / "ct5.zarr", level=0)
    ref = Volume(np.asarray(vol.data), affine=vol.affine)
    cam = _camera(ref, projection=projection)
    for sampling in (Sampling(), Sampling(bricks=16)):
        a = renderer.render(vol, cam, CLS, sampling).image
        b = renderer.render(ref, cam, CLS, sampling).image
        assert a.max() > 0.5 and np.abs(a - b).max() <= TOL


def test_forced_level_equals_that_level_alone(renderer, pyramid_dir):
    pyr = load_volume(pyramid_dir / "ct.zarr")
    cam = _camera(pyr)
    for k in range(3):
        frame = renderer.render(pyr, cam, CLS, Sampling(level=k))
        alone = renderer.render(load_volume(pyramid_dir / "ct.zarr", level=k), cam, CLS, Sampling())
        assert frame.info.level == k and alone.info.level is None
        assert frame.info.slab_spacing == pytest.approx(min(SPACING) * 2 ** k, rel=1e-12)
        assert frame.image.max() > 0.3 and np.abs(frame.image - alone.image).max() <= TOL


def test_level_of_detail_at_three_zooms(renderer, pyramid_dir):
    pyr = load_volume(pyramid_dir / "ct.zarr")
    edge0 = max(SPACING)                          # level k's largest voxel edge: edge0 * 2^k
    for pixel_in_voxels, level in ((1.5, 0), (2.5, 1), (4.5, 2)):
        cam = _camera(pyr, size=32).replace(view_height=32 * pixel_in_voxels * edge0)
        assert pixel_size(pyr, cam) == pytest.approx(pixel_in_voxels * edge0, rel=1e-12)
        assert renderer.render(pyr, cam, CLS, Sampling(slices=8)).info.level == level
    # Perspective: the pixel at the nearest point of the box (eye on the +z axis, 2 tan(fov/2) r / H).
    cam = Camera(width=100, height=100, projection="perspective", fov=40.0, distance=500.0,
                 target=tuple(pyr.center))
    r = 500.0 - pyr.extent[2] / 2
    assert pixel_size(pyr, cam) == pytest.approx(2 * r * np.tan(np.radians(20.0)) / 100, rel=1e-9)
    inside = cam.replace(distance=1.0)
    assert pixel_size(pyr, inside) == 0.0 and level_volume(pyr, inside)[1] == 0
    assert choose_level([(1, 1, 1), (2, 2, 2), (4, 4, 4)], 3.9) == 1
    assert choose_level([(1, 1, 1), (2, 2, 2), (4, 4, 4)], 0.5) == 0
    with pytest.raises(InputError, match="has 1 level"):
        renderer.render(Volume(np.zeros((4, 4, 4), np.uint8)), cam, CLS, Sampling(level=1))


def test_level_over_the_budget_names_a_coarser_level(gl_session, pyramid_dir):
    pyr = load_volume(pyramid_dir / "ct.zarr")
    with Renderer(ctx=gl_session) as r:
        r.memory_budget_bytes = 2 * 32 * 32 * 24 * 2         # level 1 fits, level 0 does not
        with pytest.raises(InputError, match=r"budget.*--pyramid-level K"):
            # streaming=False: by default a level over the budget streams (tests/test_streaming.py)
            r.render(pyr, _camera(pyr), CLS, Sampling(level=0, streaming=False))
        assert r.render(pyr, _camera(pyr), CLS, Sampling(level=1)).info.level == 1
    assert pyr.levels[0].data.cache_misses == 0              # refused before reading anything


# -- remote stores ----------------------------------------------------------------------------
def test_memory_url(renderer, head):
    pytest.importorskip("fsspec")
    write_pyramid("memory://slicer-test/ct.zarr", head, version="0.5")
    vol = load_volume("memory://slicer-test/ct.zarr")
    assert len(vol.levels) == 3 and vol.source == "memory://slicer-test/ct.zarr"
    ref = Volume(_levels(head)[2].data, affine=vol.levels[2].affine)
    cam = _camera(ref)
    a = renderer.render(vol, cam, CLS, Sampling(level=2)).image
    assert np.abs(a - renderer.render(ref, cam, CLS, Sampling()).image).max() <= TOL


@pytest.fixture
def http_root(pyramid_dir):
    pytest.importorskip("aiohttp")
    handler = functools.partial(_QuietHandler, directory=str(pyramid_dir))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()
    thread.join(5)


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.mark.parametrize("name", ["ct.zarr", "ct5.zarr"])
def test_http_loopback(renderer, pyramid_dir, http_root, name):
    vol = load_volume(f"{http_root}/{name}")
    local = load_volume(pyramid_dir / name)
    assert [v.shape_xyz for v in vol.levels] == [v.shape_xyz for v in local.levels]
    cam = _camera(local)
    a = renderer.render(vol, cam, CLS, Sampling(level=1)).image
    b = renderer.render(local, cam, CLS, Sampling(level=1)).image
    assert a.max() > 0.3 and np.abs(a - b).max() <= TOL
    with pytest.raises(InputError, match="cannot be opened"):
        load_volume(f"{http_root}/missing.zarr")


# -- never read whole ---------------------------------------------------------------------------
def test_store_reads_only_what_is_needed(renderer, pyramid_dir):
    from zarr.storage import LocalStore

    store = CountingStore(LocalStore(str(pyramid_dir / "ct5.zarr"), read_only=True))
    vol = read_zarr(store)
    counts = store.counts
    assert counts.chunk_bytes() == 0                       # opening reads metadata only
    cam = _camera(vol)
    renderer.render(vol, cam, CLS, Sampling(level=2))
    level2 = vol.levels[2].data
    n_chunks = np.prod([-(-n // CHUNK) for n in level2.shape])
    assert counts.chunk_bytes("0/") == counts.chunk_bytes("1/") == 0
    assert 0 < counts.chunk_bytes("2/") and len([k for k in counts.keys if k.startswith("2/c")]) == n_chunks
    counts.reset()
    block = read_block(vol, (5, 20, 17), (20, 35, 30))     # one brick: only the chunks it touches
    touched = {k for k in counts.keys if k.startswith("0/c")}
    assert touched == {f"0/c/1/{y}/{x}" for y in (1, 2) for x in (0, 1)}    # z 17..30: chunk 1 only
    assert counts.chunk_bytes() == counts.chunk_bytes("0/")
    assert np.array_equal(block, np.asarray(vol.data)[17:31, 20:36, 5:21])


# -- lazy arrays ----------------------------------------------------------------------------------
class Reads:
    """A lazy array over an ndarray that records every block read (no zarr: the Volume rules only)."""

    def __init__(self, arr, chunks=(8, 8, 8)):
        self.arr, self.shape, self.dtype, self.ndim, self.chunks = arr, arr.shape, arr.dtype, arr.ndim, chunks
        self.read = []

    def __getitem__(self, key):
        out = self.arr[key]
        self.read.append(out.size)
        return out


def test_lazy_reductions_match_ndarray_chunk_wise(monkeypatch, head):
    monkeypatch.setattr(lazy, "BLOCK_BYTES", 8 * 8 * 16 * 2)      # several blocks per axis
    src = Reads(head[:40, :36, :44])
    vol, ref = Volume(src, spacing=SPACING), Volume(head[:40, :36, :44].copy(), spacing=SPACING)
    vol.data.cache_bytes = 0                              # every read goes to the source (counted)
    assert vol.lazy and src.read == []                   # construction reads nothing
    assert vol.data_range == ref.data_range
    assert max(src.read) <= 8 * 8 * 16 and sum(src.read) == src.arr.size
    assert vol.fraction_outside(-200, 300) == ref.fraction_outside(-200, 300)
    assert vol.fractions_outside(-200, 300) == ref.fractions_outside(-200, 300)
    for factor in (2, 3, (2, 3, 5)):
        assert np.array_equal(vol.downsample(factor).data, ref.downsample(factor).data)
    assert max(src.read) <= 8 * 8 * 16                   # box means: block by block too
    for factor in (2, 3, (2, 3, 5)):                     # one strided read of the result's size
        src.read.clear()
        got = vol.downsample(factor, method="stride").data
        assert np.array_equal(got, ref.downsample(factor, method="stride").data)
        assert src.read == [got.size]
    src.read.clear()                                     # the strided sample percentile_range reads
    assert vol.resolve_range(None, (5, 95), domain_units="percentile") == \
        ref.resolve_range(None, (5, 95), domain_units="percentile")
    assert src.read == [src.arr.size]                    # small volume: stride 1 (<= 2^20 samples)
    src.read.clear()
    grid = brick_grid(ref, 8)
    for got, want in zip(brick_ranges(vol.data, grid, (2, 2, 2)), brick_ranges(ref.data, grid, (2, 2, 2))):
        assert np.array_equal(got, want)
    assert len(src.read) == grid.counts[2] and max(src.read) <= (8 + 2 * 2 + 1) * 36 * 44   # z slabs
    idx = np.array([[1, 2, 3], [30, 20, 10]])
    assert np.array_equal(vol.data[idx[:, 0], idx[:, 1], idx[:, 2]], ref.data[idx[:, 0], idx[:, 1], idx[:, 2]])


def test_chunk_cache_serves_neighbouring_bricks(monkeypatch, head):
    src = Reads(head, chunks=(16, 16, 16))
    vol = Volume(src)
    a = read_block(vol, (10, 10, 10), (20, 20, 20))       # 2^3 chunks, read whole
    assert src.read == [16 ** 3] * 8 and vol.data.cache_misses == 8
    b = read_block(vol, (14, 5, 12), (30, 17, 31))        # inside the same 8 chunks
    assert src.read == [16 ** 3] * 8 and vol.data.cache_hits == 8
    assert np.array_equal(a, head[10:21, 10:21, 10:21]) and np.array_equal(b, head[12:32, 5:18, 14:31])
    assert np.array_equal(vol.data[3, 4:9, 40], head[3, 4:9, 40])
    vol.data.cache_bytes = 3 * 16 ** 3 * 2                # LRU: at most 3 chunks kept
    assert np.array_equal(read_block(vol, (0, 40, 40), (63, 40, 40)), head[40:41, 40:41, :])   # 4 new chunks
    assert vol.data._cached_bytes <= vol.data.cache_bytes and len(vol.data._cache) == 3
    big = Volume(Reads(head, chunks=(16, 16, 16)))
    big.data.cache_bytes = 16 ** 3                        # blocks over 1/4 of it bypass the cache
    assert np.array_equal(read_block(big, (0, 0, 0), (20, 20, 20)), head[:21, :21, :21])
    assert big.data.source.read == [21 ** 3] and big.data.cache_misses == 0


def test_lazy_volumes_pickle_with_their_store(pyramid_dir, head):
    import pickle

    vol = load_volume(pyramid_dir / "ct5.zarr")
    read_block(vol, (0, 0, 0), (3, 3, 3))                   # a warm cache does not travel
    copy = pickle.loads(pickle.dumps(vol))
    assert copy.lazy and len(copy.levels) == 3 and copy.data.cache_misses == 0
    assert np.array_equal(read_block(copy.levels[1], (2, 3, 4), (20, 21, 22)),
                          _levels(head)[1].data[4:23, 3:22, 2:21])


def test_lazy_dtype_rules():
    base = np.arange(4 * 5 * 6).reshape(4, 5, 6)
    vol = Volume(Reads(base.astype(np.int8)))
    assert vol.data.dtype == np.int16 and any("int8 to int16" in n for n in vol.notes)
    assert read_block(vol, (0, 0, 0), (5, 4, 3)).dtype == np.int16
    vol = Volume(Reads(base.astype(np.float64) / 7))
    assert vol.data.dtype == np.float32
    assert np.array_equal(read_block(vol), (base / 7).astype(np.float32))
    with pytest.raises(InputError, match="lazy int32 array: .*astype"):
        Volume(Reads(base.astype(np.int32)))
    bad = base.astype(np.float32)
    bad[3, 4, 5] = np.nan
    vol = Volume(Reads(bad, chunks=(2, 5, 6)))              # not read yet, so not checked yet
    assert read_block(vol, (0, 0, 0), (5, 4, 1)).shape == (2, 5, 6)      # chunk z 0..1: fine
    with pytest.raises(InputError, match="1 NaN"):
        read_block(vol, (0, 0, 3), (5, 4, 3))
    with pytest.raises(InputError, match="lo <= hi"):
        read_block(vol, (0, 0, 0), (6, 4, 3))
    with pytest.raises(InputError, match="exactly 3"):
        Volume(Reads(np.zeros((2, 3, 4, 5), np.uint8)))


def test_dask_arrays_are_lazy_volumes(renderer, head):
    da = pytest.importorskip("dask.array")
    arr = da.from_array(head, chunks=(16, 16, 16))
    vol = Volume(arr, spacing=SPACING)
    ref = Volume(head, spacing=SPACING)
    assert vol.lazy and vol.data.chunks == (16, 16, 16)
    assert vol.data_range == ref.data_range
    cam = _camera(ref)
    assert np.abs(renderer.render(vol, cam, CLS, Sampling()).image -
                  renderer.render(ref, cam, CLS, Sampling()).image).max() <= TOL
