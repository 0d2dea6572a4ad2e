"""Device costs (slicer.gl.calibration): a real calibration on the session's context, its cache,
and the linear cost model with injected tables.  No timed assertions: speed is for benchmarks."""
import json
import math
import warnings

import pytest

from preint.errors import InputError
from slicer.gl.calibration import (CALIBRATION_VERSION, CostTable, DeviceKey, cache_path, calibrate,
                                   costs_for, device_key, load_costs)

FAKE = DeviceKey("test renderer", "0.0", None)


@pytest.fixture(scope="module")
def measured(gl_session):
    """One real calibration, kept short: the first round always runs, the budget stops the rest."""
    return calibrate(gl_session, budget_s=0.05)


class Counting:
    """A ``measure`` for load_costs that counts its calls and hands out a given table."""

    def __init__(self, table):
        self.table, self.calls = table, 0

    def __call__(self, ctx):
        self.calls += 1
        return self.table


def test_calibration_gives_positive_finite_costs_for_this_device(ctx, measured):
    for name in ("preint_sample_s", "riemann_sample_s", "fragment_s", "plane_s", "byte_s"):
        value = getattr(measured, name)
        assert math.isfinite(value) and value > 0, name
    for name in ("frame_s", "preint_fragment_s", "riemann_fragment_s"):
        value = getattr(measured, name)
        assert math.isfinite(value) and value >= 0, name
    assert measured.rounds >= 1 and measured.seconds > 0
    assert measured.key == device_key(ctx)
    assert measured.key.renderer == ctx.info["GL_RENDERER"] and measured.key.renderer
    assert measured.key.version == ctx.info["GL_VERSION"]
    if "llvmpipe" in measured.key.renderer:
        assert isinstance(measured.key.threads, int) and measured.key.threads >= 1


def test_the_key_counts_llvmpipe_threads(ctx, monkeypatch):
    if "llvmpipe" not in ctx.info["GL_RENDERER"]:
        pytest.skip("the thread count is llvmpipe's")
    monkeypatch.setenv("LP_NUM_THREADS", "3")
    assert device_key(ctx).threads == 3
    assert "threads=3" in device_key(ctx).text()


def test_the_cache_round_trips_and_a_second_load_does_not_calibrate(ctx, measured, tmp_path):
    counting = Counting(measured)
    first = load_costs(ctx, cache_dir=tmp_path, measure=counting)
    second = load_costs(ctx, cache_dir=tmp_path, measure=counting)
    assert counting.calls == 1
    assert first == measured and second == measured
    data = json.loads(cache_path(tmp_path).read_text())
    assert data["tables"][measured.key.text()]["calibration_version"] == CALIBRATION_VERSION


def test_the_real_calibration_runs_once_through_the_cache(ctx, tmp_path):
    calls = []

    def measure(c):
        calls.append(c)
        return calibrate(c, budget_s=0.05)

    table = load_costs(ctx, cache_dir=tmp_path, measure=measure)
    assert load_costs(ctx, cache_dir=tmp_path, measure=measure) == table
    assert len(calls) == 1


def test_the_default_cache_is_under_xdg_cache_home(ctx, measured, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_path() == tmp_path / "preint-slicer" / "costs.json"
    counting = Counting(measured)
    load_costs(ctx, measure=counting)
    assert (tmp_path / "preint-slicer" / "costs.json").is_file() and counting.calls == 1
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_path() == tmp_path / "home" / ".cache" / "preint-slicer" / "costs.json"


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", '{"tables": 3}'])
def test_a_damaged_cache_file_is_ignored_with_a_warning_and_replaced(ctx, measured, tmp_path, text):
    path = cache_path(tmp_path)
    path.write_text(text)
    counting = Counting(measured)
    with pytest.warns(UserWarning, match="damaged"):
        assert load_costs(ctx, cache_dir=tmp_path, measure=counting) == measured
    assert counting.calls == 1
    data = json.loads(path.read_text())           # rewritten: valid, with this device's table
    assert CostTable.from_dict(data["tables"][measured.key.text()]["table"]) == measured
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_costs(ctx, cache_dir=tmp_path, measure=counting) == measured
    assert counting.calls == 1


def test_a_damaged_entry_or_an_old_calibration_is_measured_again(ctx, measured, tmp_path):
    path = cache_path(tmp_path)
    key = measured.key.text()
    path.write_text(json.dumps({"tables": {key: {"calibration_version": CALIBRATION_VERSION,
                                                 "table": {"plane_s": -1}}}}))
    counting = Counting(measured)
    with pytest.warns(UserWarning, match="damaged entry"):
        load_costs(ctx, cache_dir=tmp_path, measure=counting)
    old = {"tables": {key: {"calibration_version": CALIBRATION_VERSION - 1, "table": measured.as_dict()}}}
    path.write_text(json.dumps(old))
    load_costs(ctx, cache_dir=tmp_path, measure=counting)
    assert counting.calls == 2


def test_a_cache_that_cannot_be_written_is_a_warning(ctx, measured, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")                        # the cache folder's place is taken by a file
    counting = Counting(measured)
    with pytest.warns(UserWarning) as record:
        assert load_costs(ctx, cache_dir=blocker / "sub", measure=counting) == measured
    messages = [str(w.message) for w in record]
    assert any("cannot be read" in m for m in messages) and any("cannot be written" in m for m in messages)


def _table(**costs):
    return CostTable(key=FAKE, **costs)


LLVMPIPE_LIKE = dict(preint_sample_s=1.2e-8, riemann_sample_s=9e-9, fragment_s=2e-9, plane_s=7e-7,
                     byte_s=4e-11)
GPU_LIKE = dict(preint_sample_s=4e-12, riemann_sample_s=3e-12, fragment_s=1e-12, plane_s=2e-6,
                byte_s=1e-10)


def test_an_injected_table_gives_a_deterministic_frame_cost():
    table = _table(frame_s=1e-4, **LLVMPIPE_LIKE)
    assert costs_for(None, table) is table        # no device consulted
    cost = table.frame_cost(method="preint", slab_fragments=1_000_000, planes=200, slabs_per_fragment=4,
                            uploaded_bytes=10_000)
    # By hand: 1e-4 + 200 * 7e-7 + 250000 * 2e-9 + 1e6 * 1.2e-8 + 1e4 * 4e-11.
    assert cost == pytest.approx(1e-4 + 1.4e-4 + 5e-4 + 1.2e-2 + 4e-7, rel=1e-12)
    assert cost == table.frame_cost(method="preint", slab_fragments=1_000_000, planes=200,
                                    slabs_per_fragment=4, uploaded_bytes=10_000)
    riemann = table.frame_cost(method="riemann", slab_fragments=1_000_000, planes=200, slabs_per_fragment=4)
    assert riemann == pytest.approx(1e-4 + 1.4e-4 + 5e-4 + 9e-3, rel=1e-12)
    # A method's start per fragment is paid once per fragment: packing slabs saves it.
    started = _table(preint_fragment_s=2.4e-8, **LLVMPIPE_LIKE)
    one = started.frame_cost(method="preint", slab_fragments=1e6, planes=0)
    four = started.frame_cost(method="preint", slab_fragments=1e6, planes=0, slabs_per_fragment=4)
    assert one == pytest.approx(1e6 * (2e-9 + 2.4e-8 + 1.2e-8), rel=1e-12)
    assert four == pytest.approx(2.5e5 * (2e-9 + 2.4e-8) + 1e6 * 1.2e-8, rel=1e-12)
    assert started.frame_cost(method="riemann", slab_fragments=1e6, planes=0) == pytest.approx(1.1e-2, rel=1e-12)


def test_a_gpu_like_table_orders_candidates_differently_than_llvmpipe():
    # A: everything resident, no empty-space skipping: more samples, no uploads.
    # B: streamed bricks that skip empty space: 40 % of A's samples, 3x the planes, 64 MB of windows.
    a = dict(method="preint", slab_fragments=100e6, planes=400, uploaded_bytes=0)
    b = dict(method="preint", slab_fragments=40e6, planes=1200, uploaded_bytes=64e6)
    cpu, gpu = _table(**LLVMPIPE_LIKE), _table(**GPU_LIKE)
    assert cpu.frame_cost(**b) < cpu.frame_cost(**a)   # llvmpipe: samples dominate, skip them
    assert gpu.frame_cost(**a) < gpu.frame_cost(**b)   # a GPU: bytes dominate, keep it resident


def test_bad_tables_and_arguments_name_what_is_wrong():
    with pytest.raises(InputError, match="^byte_s="):
        _table(**{**LLVMPIPE_LIKE, "byte_s": 0.0})
    with pytest.raises(InputError, match="^plane_s="):
        _table(**{**LLVMPIPE_LIKE, "plane_s": math.nan})
    with pytest.raises(InputError, match="^frame_s="):
        _table(frame_s=-1.0, **LLVMPIPE_LIKE)
    with pytest.raises(InputError, match="^preint_fragment_s="):
        _table(preint_fragment_s=math.inf, **LLVMPIPE_LIKE)
    with pytest.raises(InputError, match="method="):
        _table(**LLVMPIPE_LIKE).frame_cost(method="mip", slab_fragments=1, planes=1)
    with pytest.raises(InputError, match="slabs_per_fragment="):
        _table(**LLVMPIPE_LIKE).frame_cost(method="riemann", slab_fragments=1, planes=1, slabs_per_fragment=0)
    with pytest.raises(InputError, match="budget_s="):
        calibrate(None, budget_s=0)
    with pytest.raises(InputError, match="costs="):
        costs_for(None, {"plane_s": 1})
    with pytest.raises(InputError, match="not a cost table"):
        CostTable.from_dict({"plane_s": 1.0})
    assert CostTable.from_dict(_table(**LLVMPIPE_LIKE).as_dict()) == _table(**LLVMPIPE_LIKE)
