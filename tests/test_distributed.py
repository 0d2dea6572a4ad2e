"""Distributed rendering (slicer.engine.distributed) on a LocalCluster of 2 worker processes.

Reference: the single-process bricked frame (same Sampling) rendered here; tolerance
1e-6 on the float premultiplied images (the regrouped "over" in float32/float64;
measured <= 2.4e-7).  A worker killed mid-frame is replaced and the frame is still
right; one Renderer per worker thread, reused across tasks and frames.
"""
import functools
import os
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from preint import get_preset  # noqa: E402
from preint.errors import InputError  # noqa: E402
from slicer.engine import distributed as sd  # noqa: E402
from slicer.model.camera import Camera  # noqa: E402
from slicer.gl.context import ContextError  # noqa: E402
from slicer.model.options import Classification, Sampling  # noqa: E402

# All Sampling() here: one slab per fragment unless a test says (the default, "auto", packs 4 in
# distributed frames and references alike: test_distributed_frame_equals_the_bricked_frame[packed]).
Default = Sampling
Sampling = functools.partial(Sampling, slabs_per_fragment=1)
from slicer.io.readers import load_volume  # noqa: E402
from tests.test_blocks import assert_blocks_match  # noqa: E402
from slicer.engine.renderer import Renderer  # noqa: E402
from slicer.io.synthetic import ct_head  # noqa: E402

TOL = 1e-6
WINDOW_TOL = 1e-4


@pytest.fixture(scope="module")
def client():
    with sd.local_cluster(2) as cluster, distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def head():
    return ct_head(shape=(40, 40, 24))


@pytest.fixture(scope="module")
def cls():
    return Classification(tf=get_preset("ct-bone"), table_size=128)


def _cams(vol, size=48):
    return [Camera.fit(vol.extent, width=size, height=size, azimuth=35.0, elevation=20.0,
                       target=vol.center),
            Camera.fit(vol.extent, width=size, height=size, azimuth=200.0, elevation=-25.0,
                       projection="perspective", fov=35.0, target=vol.center)]


def _reference(gl_session, vol, cam, cls, sampling):
    with Renderer(ctx=gl_session) as r:
        return r.render(vol, cam, cls, sampling).image


@pytest.mark.parametrize("reduce, packed", [("client", False), ("tree", False), ("client", True)],
                         ids=["client", "tree", "packed"])
def test_distributed_frame_equals_the_bricked_frame(gl_session, client, head, cls, reduce, packed):
    sampling = Default(bricks=8) if packed else Sampling(bricks=8)
    for cam in _cams(head):
        whole = _reference(gl_session, head, cam, cls, sampling)
        assert whole[..., 3].max() > 0.3
        frame = sd.render(head, cam, cls, sampling, client=client, blocks=(2, 2, 1), reduce=reduce,
                          block_texture="volume")
        assert_blocks_match(frame.image, whole, TOL, (cam.projection, reduce))
        info = frame.info.distributed
        assert len(info.tasks) == 4 and {t["bytes_sent"] for t in info.tasks} == {48 * 48 * 16}
        assert frame.info.bricks.total == 5 * 5 * 3
        # Window textures (the default): the bricked-vs-unbricked tolerance (see test_blocks).
        windowed = sd.render(head, cam, cls, sampling, client=client, blocks=(2, 2, 1), reduce=reduce)
        assert_blocks_match(windowed.image, whole, WINDOW_TOL, "windows")
        # texel_exact: window textures read the whole texture's values (1e-6, as volume textures).
        exact = Sampling(bricks=8, texel_exact=True)
        whole_exact = _reference(gl_session, head, cam, cls, exact)
        windowed = sd.render(head, cam, cls, exact, client=client, blocks=(2, 2, 1), reduce=reduce)
        assert_blocks_match(windowed.image, whole_exact, TOL, "texel_exact")


def test_a_distributed_cubic_frame_equals_the_bricked_frame(gl_session, client, head):
    """filter="cubic", lit: each worker prefilters its block's coefficient window (nodes +
    apron + the spline's support, plus prefilter.HALO), never the whole volume."""
    from slicer.model.lighting import Lighting
    cls = Classification(tf=get_preset("ct-bone"), table_size=128, lighting=Lighting())
    sampling = Sampling(bricks=8, filter="cubic")
    cam = _cams(head)[1]
    whole = _reference(gl_session, head, cam, cls, sampling)
    assert whole[..., 3].max() > 0.3
    volume = sd.render(head, cam, cls, sampling, client=client, blocks=(2, 2, 1), block_texture="volume")
    assert_blocks_match(volume.image, whole, TOL, "cubic")
    # Coefficient windows: the window tolerance of test_cubic_stream (lit, measured <= 1.6e-5).
    windowed = sd.render(head, cam, cls, sampling, client=client, blocks=(2, 2, 1))
    assert_blocks_match(windowed.image, whole, 5e-5, "cubic windows")
    assert windowed.info.filter == "cubic"


def test_a_volume_file_is_opened_by_the_workers(gl_session, client, head, cls, tmp_path):
    path = tmp_path / "head.npy"
    np.save(path, head.data)
    sampling = Sampling(bricks=8, compositing="under")
    local = load_volume(path, spacing=head.spacing)         # unoriented, as the workers read it
    cam = _cams(local)[1]
    whole = _reference(gl_session, local, cam, cls, sampling)
    assert whole[..., 3].max() > 0.3
    frame = sd.render(sd.volume_file(path, spacing=head.spacing), cam, cls, sampling, client=client,
                      blocks=(1, 2, 2), block_texture="volume")
    assert_blocks_match(frame.image, whole, TOL, "file")
    # With window textures a worker reads its blocks' nodes and aprons, not the volume.
    fresh = sd.volume_file(path, spacing=head.spacing, name="fresh")
    windowed = sd.render(fresh, cam, cls, sampling, client=client, blocks=(1, 2, 2))
    assert_blocks_match(windowed.image, whole, WINDOW_TOL, "file windows")
    # The texture and the brick ranges each read the block's window, smaller than the volume
    # (test_blocks poisons everything outside it).
    for t in windowed.info.distributed.tasks:
        assert 0 < t["bytes_read"] < 2 * head.data.nbytes
    opened = client.run(sd.worker_state)
    assert sum(s["opened"] for s in opened.values()) >= 1


def test_one_renderer_per_worker_thread_reused_across_frames(client, head, cls):
    sampling = Sampling(bricks=8)
    cam = _cams(head)[0]
    frames = [sd.render(head, cam, cls, sampling, client=client, blocks=(2, 1, 2)).info.distributed
              for _ in range(3)]
    programs = {t["pid"]: t["programs"] for t in frames[0].tasks}
    seen, repeats = {(t["pid"], t["block"]) for t in frames[0].tasks}, 0
    for frame in frames[1:]:
        for t in frame.tasks:
            # One renderer per process (one thread each): no context or shader compile per task.
            assert t["renderers"] == 1
            if t["pid"] in programs:
                assert t["programs"] == programs[t["pid"]]
            # A block this worker drew before: its window texture and brick ranges are cached.
            if (t["pid"], t["block"]) in seen:
                assert t["bytes_read"] == 0
                repeats += 1
            seen.add((t["pid"], t["block"]))
    assert repeats > 0
    states = client.run(sd.worker_state)
    assert all(s["renderers"] == 1 for s in states.values())


class _KillOnce(distributed.WorkerPlugin):
    """Kill the worker process when it starts a block task, once (a flag file)."""

    def __init__(self, flag):
        self.flag = flag

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and "slicer-block" in str(key) and not os.path.exists(self.flag):
            Path(self.flag).touch()
            os._exit(1)


def test_a_worker_killed_mid_frame_is_replaced_and_the_frame_is_right(gl_session, client, head, cls,
                                                                     tmp_path):
    sampling = Sampling(bricks=8)
    cam = _cams(head)[1]
    whole = _reference(gl_session, head, cam, cls, sampling)
    flag = tmp_path / "killed"
    client.register_plugin(_KillOnce(str(flag)), name="kill-once")
    try:
        pids = set(client.run(os.getpid).values())
        frame = sd.render(head, cam, cls, sampling, client=client, blocks=(2, 2, 1),
                          block_texture="volume")
    finally:
        client.unregister_worker_plugin("kill-once")
    assert flag.exists()                            # a worker did die mid-frame
    assert_blocks_match(frame.image, whole, TOL, "worker killed")
    client.wait_for_workers(2, timeout=60)
    assert set(client.run(os.getpid).values()) != pids


def test_a_worker_without_gl_fails_with_the_context_error(head, cls):
    env = {"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent.json", "DISPLAY": ""}
    with sd.local_cluster(1, env=env) as cluster, distributed.Client(cluster) as c:
        with pytest.raises(ContextError, match="could not create an OpenGL"):
            sd.render(head, _cams(head)[0], cls, Sampling(bricks=8), client=c)


@pytest.mark.parametrize("kwargs, words", [
    (dict(reduce="sideways"), "reduce"),
    (dict(blocks=(2, 0, 1)), "blocks"),
    (dict(sampling=Sampling(bricks=8, termination=True)), "termination"),
    (dict(sampling=Sampling(slicing="2d")), "3D"),
    (dict(block_texture="bricks"), "block_texture"),
])
def test_bad_requests_are_refused_on_the_client(client, head, cls, kwargs, words):
    kwargs = {"sampling": Sampling(bricks=8), "client": client, **kwargs}
    with pytest.raises(InputError, match=words):
        sd.render(head, _cams(head)[0], cls, kwargs.pop("sampling"), **kwargs)


def test_unreachable_scheduler_is_one_clear_error(head, cls):
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        sd.render(head, _cams(head)[0], cls, Sampling(bricks=8), client="tcp://127.0.0.1:9")


def test_cli_render_on_the_scheduler_equals_the_local_bricked_render(client, head, tmp_path, capsys):
    from slicer.app.cli import main
    vol = tmp_path / "head.npy"
    np.save(vol, head.data)
    common = ["render", str(vol), "--tf", "ct-bone", "--size", "40", "32", "--bricks", "8",
              "--spacing", *map(str, head.spacing)]
    assert main(common + ["-o", str(tmp_path / "local.npy")]) == 0
    assert main(common + ["-o", str(tmp_path / "dask.npy"), "--scheduler", client.scheduler.address,
                          "--blocks", "1", "2", "2"]) == 0
    assert "distributed: 4 blocks" in capsys.readouterr().err
    local, dask = np.load(tmp_path / "local.npy"), np.load(tmp_path / "dask.npy")
    assert local[..., 3].max() > 0.3
    assert np.abs(dask - local).max() <= WINDOW_TOL      # the CLI's blocks use window textures
    assert main(common + ["-o", str(tmp_path / "x.npy"), "--blocks", "2", "1", "1"]) == 2
    assert "--blocks needs --scheduler" in capsys.readouterr().err
