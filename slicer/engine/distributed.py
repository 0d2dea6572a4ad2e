"""Sort-last rendering on a Dask cluster: one block of bricks per task, composited "over".

:func:`render` plans the frame on the client (GL-free: the brick grid, the blocks
in visibility order, the scalar range), submits one task per block
(:func:`render_block`: a block render, :mod:`slicer.planning.blocks`) and composites the
returned raw float images front to back, on the client or in a tree of
consecutive pairs on the workers (compositing is associative).  Tasks carry a
description of the volume, never its voxels: a path that each worker opens
itself (``.npy`` files are memory-mapped; the worker keeps the opened volume
between tasks and frames), or, for small in-memory volumes, one copy made by a task
that holds it in its definition (so Dask can make it again when a worker dies).

GL contexts belong to a thread: each worker thread keeps one
:class:`~slicer.engine.renderer.Renderer` (``threading.local``), made on its first
task and reused for every later task and frame (programs, tables and the
volume texture stay cached).  Run workers with one thread each
(:func:`local_cluster`), with ``LP_NUM_THREADS`` (Mesa llvmpipe) and
``NUMBA_NUM_THREADS`` set per worker.  A worker without a GL context fails
with :class:`slicer.gl.context.ContextError`, raised on the client.

Requires the ``distributed`` extra (``dask[distributed]``).  See docs/distributed.md.
"""
from __future__ import annotations

import dataclasses
import os
import threading
import time
import uuid
import weakref
from collections import OrderedDict
from pathlib import Path

import numpy as np

from preint.errors import InputError

from slicer.io.readers import load_volume
from slicer.planning.blocks import COMPOSITE_MODES, composite, ordered_blocks
from slicer.planning.bricks import DEFAULT_BRICK, box_bricks
from slicer.planning.frameplan import resolve_sampling
from slicer.planning.lod import level_volume
from slicer.model.frame import Frame
from slicer.model.options import Classification, Sampling
from slicer.model.volume import Volume

__all__ = ["render", "render_block", "volume_file", "local_cluster", "worker_renderer", "worker_state",
           "DistributedInfo", "DEFAULT_BLOCKS", "rss_anon"]

#: Blocks per axis (x, y, z) when none are given: two along x.
DEFAULT_BLOCKS = (2, 1, 1)
#: Dask retries of a block task that raised (a worker that died is replaced regardless).
RETRIES = 2
#: How long to try reaching a scheduler given by address.
CONNECT_TIMEOUT = "5s"
#: Volumes a worker keeps opened (by description).
OPEN_VOLUMES = 2

_local = threading.local()
_state = {"renderers": 0, "volumes": OrderedDict(), "opened": 0}
_lock = threading.Lock()


@dataclasses.dataclass
class DistributedInfo:
    """What a distributed frame cost (``Frame.info.distributed``).

    ``tasks``: one dict per block, front to back: ``block`` (b_lo, b_hi),
    ``worker`` address, ``pid``, ``render_ms`` (the block render in the task),
    ``cpu_ms`` (the worker process's CPU time in it, rasteriser threads included),
    ``bytes_read`` (voxels read this task: the volume texture upload and the
    block's brick ranges; 0 when cached), ``bytes_sent`` (the image returned),
    ``renderers`` (renderers this worker process has made), ``programs``
    (compiled by this thread's renderer), ``rss_anon`` (the worker's RssAnon,
    bytes).  ``composite_ms``: compositing on the client (``reduce="client"``);
    ``frame_ms``: the whole call; ``client_rss_anon`` in bytes.
    """

    blocks: tuple
    reduce: str
    tasks: list
    composite_ms: float
    frame_ms: float
    client_rss_anon: int


def rss_anon(pid="self"):
    """The process's anonymous resident memory (``RssAnon`` of ``/proc/<pid>/status``) in bytes, or -1."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("RssAnon:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return -1


def worker_renderer():
    """This thread's :class:`~slicer.engine.renderer.Renderer`, made on first use (one GL context per thread)."""
    renderer = getattr(_local, "renderer", None)
    if renderer is None:
        from slicer.engine.renderer import Renderer     # deferred: moderngl, on a first task
        renderer = Renderer()           # ContextError (one sentence) where there is no GL
        _local.renderer = renderer
        with _lock:
            _state["renderers"] += 1
    return renderer


def worker_state():
    """``{"renderers", "opened", "pid"}``: renderers and volumes this process has made/opened."""
    return {"renderers": _state["renderers"], "opened": _state["opened"], "pid": os.getpid()}


def _open(source):
    """The volume a task describes, kept per process by its description.

    ``("path", path, load options)``: opened here.  ``("memory", key, volume)``:
    an in-memory Volume; the first copy this process saw is kept under ``key``
    (Dask may drop and re-fetch a replica between frames: the kept one keeps
    the renderer's texture, which is keyed by the data array).
    """
    key = source[:2]
    with _lock:
        volumes = _state["volumes"]
        if key in volumes:
            volumes.move_to_end(key)
            return volumes[key]
    if source[0] == "memory":
        volume = source[2]
    else:
        volume = load_volume(source[1], **dict(source[2]))
    with _lock:
        volumes[key] = volume
        _state["opened"] += 1
        while len(volumes) > OPEN_VOLUMES:
            volumes.popitem(last=False)
    return volume


def render_block(source, camera, classification, sampling, block, block_texture="window"):
    """One task: render ``block`` of the volume ``source`` with this thread's renderer.

    Returns ``(image (H, W, 4) float32 raw target, [stats dict])`` (see
    :class:`DistributedInfo` for the stats).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    volume = _open(source)
    renderer = worker_renderer()
    res = renderer.resources
    had_volume = res.volume_tex is not None and res.volume_data is volume.data
    windows_read = renderer.window_cache().read_bytes
    frame = renderer.render(volume, camera, classification, sampling, block=block,
                            block_texture=block_texture)
    read = renderer.window_cache().read_bytes - windows_read
    if block_texture == "volume" and not had_volume:
        read += int(np.prod(volume.data.shape)) * volume.data.dtype.itemsize
    if frame.info.bricks.ranges_ms > 0:
        read += _window_bytes(volume, sampling, frame.info.bricks.apron, block)
    stats = {"block": (block.lo, block.hi), "pid": os.getpid(), "worker": _worker_address(),
             "render_ms": 1e3 * (time.perf_counter() - t0),
             "cpu_ms": 1e3 * (time.process_time() - c0), "bytes_read": read,
             "bytes_sent": int(frame.image.nbytes), "renderers": _state["renderers"],
             "programs": len(renderer.programs), "rss_anon": rss_anon(), "info": frame.info}
    return frame.image, [stats]


def _window_bytes(volume, sampling, apron, block):
    grid = worker_renderer().brick_grid(volume, sampling.bricks)
    inside = box_bricks(grid, (block.lo, block.hi))
    lo = np.maximum(grid.node_lo[inside].min(axis=0) - np.asarray(apron), 0)
    hi = np.minimum(grid.node_hi[inside].max(axis=0) + np.asarray(apron), np.asarray(volume.shape_xyz) - 1)
    return int(np.prod(hi - lo + 1)) * volume.data.dtype.itemsize


def _worker_address():
    try:
        from distributed import get_worker      # deferred: the optional distributed extra
        return get_worker().address
    except (ImportError, ValueError):
        return None


_scatter_cache = []      # [(weakref to the Volume, client id, future)]: one copy per volume


def _keep(volume):
    return volume


def _scattered(client, volume):
    """The cluster's copy of an in-memory ``volume``, made on its first frame.

    A task that returns it (the volume rides in the task's definition): Dask can
    make it again if the worker holding it dies, which scattered data cannot.
    The same future for later frames keeps the workers' Volume, so their
    textures and brick ranges stay cached (they are keyed by the data array).
    """
    _scatter_cache[:] = [e for e in _scatter_cache if e[0]() is not None and e[2].status != "lost"]
    for ref, cid, future in _scatter_cache:
        if ref() is volume and cid == id(client):
            return future
    future = client.submit(_keep, volume, key=f"slicer-volume-{uuid.uuid4().hex[:12]}", pure=False)
    _scatter_cache.append((weakref.ref(volume), id(client), future))
    del _scatter_cache[:-4]
    return future


def _combine(front, back, compositing):
    """A tree-reduction task: ``front`` over ``back`` (each ``(image, stats list)``)."""
    return composite([front[0], back[0]], compositing), front[1] + back[1]


def volume_file(path, **options):
    """A volume file for :func:`render` with :func:`slicer.load_volume` options (``spacing=``, ``shape=``...).

    Each worker opens the file itself with these options (values must be hashable:
    tuples, not lists).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"volume_file needs a path, got {type(path).__name__}")
    return ("path", str(Path(path).resolve()), tuple(sorted(options.items())))


def _describe(volume):
    """``(source for tasks, Volume for planning on the client)``."""
    if isinstance(volume, Volume):
        return volume, volume
    if isinstance(volume, (str, os.PathLike)):
        source = volume_file(volume)
        return source, _open(source)
    if isinstance(volume, tuple) and len(volume) == 3 and volume[0] == "path":
        return volume, _open(volume)
    raise InputError(f"volume must be a slicer.Volume, a volume file path or volume_file(path, ...), "
                     f"got {type(volume).__name__}")


def _client(client):
    """``(Client, whether this call made it)`` from a Client, a scheduler address or the default."""
    try:
        import distributed      # deferred: the optional distributed extra
    except ImportError:
        raise InputError("distributed rendering needs dask.distributed; install the extra: "
                         "pip install 'preint-slicer[distributed]' (or dask[distributed])") from None
    if isinstance(client, str):
        scheduler = client
        try:
            return distributed.Client(scheduler, timeout=CONNECT_TIMEOUT), True
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); start one "
                             "(dask scheduler) or check the address") from None
    if client is not None:
        return client, False
    try:
        return distributed.get_client(), False
    except ValueError:
        raise InputError("no Dask client: pass client= (a distributed.Client or a scheduler address "
                         "such as 'tcp://host:8786'), or start a distributed.Client first") from None


def _prepare(volume, camera, classification, sampling):
    """``(volume drawn, classification, sampling, range source)``: what every block must share.

    The pyramid level (slicer.planning.lod) and the scalar range are resolved here, once.
    """
    # deferred: moderngl; importing slicer.distributed loads no GL
    from slicer.engine.renderer import check_scene, resolve_classification
    if not isinstance(classification, Classification):
        classification = Classification(tf=classification)
    if not isinstance(sampling, Sampling):
        raise InputError(f"sampling must be a slicer.Sampling, got {type(sampling).__name__}")
    sampling = resolve_sampling(sampling)       # every block draws the same resolved options
    if sampling.slicing != "3d":
        raise InputError("distributed frames need 3D slicing (slicing='3d'): blocks are boxes of bricks")
    if sampling.bricks is None:
        sampling = dataclasses.replace(sampling, bricks=DEFAULT_BRICK)
    if sampling.termination:
        raise InputError("termination=True cannot be rendered in blocks: a block cannot see the "
                         "opacity of the blocks in front of it; drop termination")
    if sampling.compositing not in COMPOSITE_MODES:
        raise InputError(f"compositing={sampling.compositing!r} cannot be rendered in blocks; use one "
                         f"of {', '.join(COMPOSITE_MODES)}")
    check_scene(volume, camera)
    volume, level = level_volume(volume, camera, sampling.level)
    if level is not None:
        # Every worker draws the level chosen here (level of detail sees the same camera).
        sampling = dataclasses.replace(sampling, level=level)
    _, scalar_range, source = resolve_classification(volume, classification, sampling)
    if classification.table is None:
        # One range for every block, resolved once here (workers never read the whole
        # volume for it: a "data" or percentile range is found on the client).
        classification = dataclasses.replace(classification, scalar_range=scalar_range)
    return volume, classification, sampling, source


def render(volume, camera, classification, sampling=Sampling(), *, client=None,
           blocks=DEFAULT_BLOCKS, reduce="client", block_texture="window"):
    """Render one frame on a Dask cluster, one block of bricks per task.

    Parameters
    ----------
    volume : slicer.Volume, str, Path or volume_file(path, **options)
        A path (any :func:`slicer.load_volume` file; ``.npy`` is memory-mapped)
        is opened by each worker itself (and by the client, to plan); a Volume
        is sent once, in a task that Dask can rerun (small volumes, tests).
    camera : slicer.Camera
    classification : slicer.Classification or transfer function
    sampling : slicer.Sampling
        ``bricks`` sets the brick edge (None or "auto": :data:`~slicer.planning.bricks.DEFAULT_BRICK`);
        ``termination=True`` is refused (a block cannot see the opacity in front of it).
    client : distributed.Client or str, optional
        A client, or the address of a running scheduler (``tcp://host:8786``:
        connected and closed by this call).  None: the current default client.
    blocks : (bx, by, bz) int
        Parts the brick grid is cut into along x, y, z: ``bx by bz`` tasks.
    reduce : {"client", "tree"}
        Composite on the client, or pairwise on the workers (consecutive blocks).
        Every task may be retried :data:`RETRIES` times; a task whose worker dies
        is rerun elsewhere by the scheduler in any case.
    block_texture : {"window", "volume"}
        A task's texture: its block's nodes plus apron (the worker reads nothing
        else), or the whole volume (texture coordinates bit for bit the
        single-process frame's: equal to 1e-6; windows measured <= 1.4e-5).

    Returns
    -------
    Frame
        As :meth:`Renderer.render` (``image`` finished, premultiplied over
        transparent black; ``texture`` None); ``info.distributed`` is a
        :class:`DistributedInfo`.
    """
    t0 = time.perf_counter()
    if reduce not in ("client", "tree"):
        raise InputError(f"reduce={reduce!r} must be 'client' or 'tree'")
    if block_texture not in ("window", "volume"):
        raise InputError(f"block_texture={block_texture!r} must be 'window' or 'volume'")
    source, planned = _describe(volume)
    planned, classification, sampling, range_source = _prepare(planned, camera, classification, sampling)
    order = ordered_blocks(planned, camera, sampling.bricks, blocks)
    client, own = _client(client)
    try:
        image, stats, ms = _run(client, source, (camera, classification, sampling, block_texture),
                                order, reduce)
    finally:
        if own:
            client.close()
    return _frame(image, stats, sampling, range_source, dataclasses.replace(
        DistributedInfo(tuple(blocks), reduce, [], ms, 0.0, rss_anon()),
        frame_ms=1e3 * (time.perf_counter() - t0)))


def _run(client, source, scene, order, reduce):
    """Submit the block tasks; ``(raw composite, stats, client compositing ms)``.

    ``scene``: ``(camera, classification, sampling, block_texture)``.
    """
    camera, classification, sampling, block_texture = scene
    if isinstance(source, Volume):
        future = _scattered(client, source)
        source = ("memory", future.key, future)
    token = uuid.uuid4().hex[:12]
    futures = [client.submit(render_block, source, camera, classification, sampling, block, block_texture,
                             key=f"slicer-block-{token}-{i}", retries=RETRIES, pure=False)
               for i, block in enumerate(order)]
    if reduce == "tree":
        level = 0
        while len(futures) > 1:
            pairs = [client.submit(_combine, futures[i], futures[i + 1], sampling.compositing,
                                   key=f"slicer-over-{token}-{level}-{i}", retries=RETRIES, pure=False)
                     for i in range(0, len(futures) - 1, 2)]
            futures = pairs + ([futures[-1]] if len(futures) % 2 else [])
            level += 1
        image, stats = futures[0].result()
        return image, stats, 0.0
    results = client.gather(futures)
    t0 = time.perf_counter()
    image = composite([r[0] for r in results], sampling.compositing)
    return image, [s for r in results for s in r[1]], 1e3 * (time.perf_counter() - t0)


def _frame(image, stats, sampling, range_source, dinfo):
    from slicer.gl.passes import finish     # deferred: moderngl; importing this module loads no GL
    infos = [s.pop("info") for s in stats]
    info, bricks = infos[0], infos[0].bricks
    info.bricks = dataclasses.replace(
        bricks, drawn=sum(i.bricks.drawn for i in infos), skipped=sum(i.bricks.skipped for i in infos),
        update_ms=sum(i.bricks.update_ms for i in infos), ranges_ms=sum(i.bricks.ranges_ms for i in infos),
        geometry_ms=sum(i.bricks.geometry_ms for i in infos))
    info.triangles = sum(i.triangles for i in infos)
    info.scalar_range_source = range_source
    info.wall_time_ms, info.gpu_time_ms = dinfo.frame_ms, None
    dinfo.tasks = stats
    info.distributed = dinfo
    return Frame(image=finish(image, sampling.compositing), info=info)


def local_cluster(n_workers, *, lp_threads=1, numba_threads=1, **kwargs):
    """A ``distributed.LocalCluster`` of ``n_workers`` processes with one thread each.

    ``LP_NUM_THREADS`` (Mesa llvmpipe's rasteriser threads) and
    ``NUMBA_NUM_THREADS`` are set per worker, so that 1- and N-worker timings
    compare like for like; ``kwargs`` go to ``LocalCluster``.
    """
    from distributed import LocalCluster        # deferred: the optional distributed extra
    env = {"LP_NUM_THREADS": str(int(lp_threads)), "NUMBA_NUM_THREADS": str(int(numba_threads)),
           "OMP_NUM_THREADS": "1", **kwargs.pop("env", {})}
    kwargs.setdefault("dashboard_address", None)
    return LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=True, env=env,
                        **kwargs)
