"""The benchmark runner: one real quick run (GL, Numba, files), and its pure helpers."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from benchmarks import __main__ as runner
from benchmarks import plots, report, suite


def _strict(text):
    def bad(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    rc = runner.main(["--quick", "--out", str(out), "--no-progress"])
    return rc, out


def test_quick_run_writes_every_output(quick_run):
    rc, out = quick_run
    assert rc == 0
    for name in ("results.json", "REPORT.md", "image_grid.png", "table_scaling.png",
                 "rate_invariance.png", "error_vs_time.png",
                 "error_vs_slices_marschner_lobb_41.png"):
        assert (out / name).stat().st_size > 1000, name
    text = (out / "REPORT.md").read_text(encoding="utf-8")
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) >= 5
    for link in links:
        assert (out / link).is_file(), link
    from PIL import Image
    with Image.open(out / "image_grid.png") as im:
        # 6 panels of 48 px x2 with 2 px gaps; 2 rows with 14 px labels.
        assert im.size == (6 * (96 + 2), 2 * (96 + 14) + 2)
    res = _strict((out / "results.json").read_text())
    for key in (res["gl"]["renderer"], res["run"]["command"], "Runtime", "CPU:",
                "Reference convergence", "PSNR 40 dB"):
        assert key in text, key
    assert not list(out.glob(".*tmp*")), "temporary files left behind"


def test_quick_json_holds_the_asserted_numbers(quick_run):
    _, out = quick_run
    res = _strict((out / "results.json").read_text())
    check = res["quick_check"]
    assert check["passed"] is True
    # Both slicings at both slice counts of the quick config.
    assert {(p["slicing"], p["slices"]) for p in check["pairs"]} == {
        (s, n) for s in ("3d", "2d") for n in suite.config(True).slice_counts}
    spikes = {(r["method"], r["slices_requested"]): r for r in res["quality"]
              if r["tf_label"] == "spikes"}
    for p in check["pairs"]:
        pre = spikes[(f"preint-{p['slicing']}", p["slices"])]
        rie = spikes[(f"riemann-{p['slicing']}", p["slices"])]
        assert p["preint_rmse"] == pre["rmse"] and p["riemann_rmse"] == rie["rmse"]
        assert pre["rmse"] < rie["rmse"]
        # RMSE and PSNR are the same number seen two ways (peak 1).
        assert pre["psnr"] == pytest.approx(-20 * np.log10(pre["rmse"]), abs=1e-9)
    # The reference each scenario used converged and is stated.
    assert res["references"] and all(r["converged"] for r in res["references"])
    # Every quality record has a frame time measured by frame_time().
    assert all(r["frame_ms"] > 0 for r in res["quality"])
    # Speed benchmarks ran in the same process.
    assert res["speed"]["tables"]["exact_2d_256_s"] > 0
    assert res["speed"]["render"]["frames"]
    assert res["run"]["cpu_count"] >= 1 and res["run"]["runtime_s"] > 0
    # Rate sweep covers every method at every quick rate.
    assert len(res["rate_invariance"]) == 2 * len(suite.config(True).methods)
    # Riemann is the one that drifts with the rate on the spikes TF (opacity correction of a
    # missed spike cannot bring it back); pre-integration stays put.
    spread = {r["method"]: r["alpha_bias_spread"] for r in res["rate_invariance"]
              if r["tf"].startswith("spikes")}
    assert spread["preint-3d"] < spread["riemann-3d"]
    # The fidelity check: one row per scenario and slicing, its PSNRs those of the rate sweep.
    fid = res["fidelity_check"]
    assert len(fid["rows"]) == 2 * len(res["headline"])
    rate_psnr = {(r["tf"], r["method"], r["rate"]): r["psnr"] for r in res["rates"]}
    for row in fid["rows"]:
        for rate, p, q in row["psnr"]:
            assert p == rate_psnr[(row["tf"], f"preint-{row['slicing']}", rate)]
            assert q == rate_psnr[(row["tf"], f"riemann-{row['slicing']}", rate)]


def test_bad_out_is_a_clear_error(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert runner.main(["--quick", "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "folder" in err and "Traceback" not in err
    assert f.read_text() == "x"


def test_missing_mri_files_are_skipped_with_a_note(tmp_path):
    vols, skipped = suite.datasets(suite.config(False), folder=tmp_path)
    assert [(v.name, family) for v, family in vols] == [("marschner_lobb_41", "ml"),
                                                         ("ct_head_ds2", "ct")]
    assert vols[1][0].oriented and tuple(vols[1][0].shape_xyz) == (128, 128, 55)
    assert len(skipped) == 2 and all("not found" in s and suite.DATA_ENV in s for s in skipped)


def test_data_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(suite.DATA_ENV, str(tmp_path))
    assert suite.data_dir() == tmp_path
    monkeypatch.delenv(suite.DATA_ENV)
    assert suite.data_dir().parts[-2:] == ("shared", "data")


def _rec(method, slices, rmse, tf_label="spikes"):
    return {"dataset": "d", "view": "v", "method": method, "slices_requested": slices,
            "rmse": rmse, "tf_label": tf_label}


def _fidelity_res(p_psnr, r_psnr, p_cost, r_needed):
    """One scenario, 3D only: PSNRs at rates 1 and 2, headline needs and frame times."""
    rates = [{"dataset": "d", "tf": "t", "view": "v", "method": m, "rate": rate, "psnr": psnr}
             for m, values in (("preint-3d", p_psnr), ("riemann-3d", r_psnr))
             for rate, psnr in zip((1.0, 2.0), values)]
    head = {"dataset": "d", "tf": "t", "view": "v", "methods": {
        "preint-3d": {"needed": 10.0, "frame_ms": p_cost},
        "riemann-3d": {"needed": r_needed, "frame_ms": None if r_needed is None else 60.0}}}
    return {"rates": rates, "headline": [head], "config": {"check_rates": (1.0, 2.0)}}


def test_fidelity_check_bounds():
    ok = suite.fidelity_check(_fidelity_res((40.0, 50.0), (36.9, 46.0), 50.0, 30.0))
    assert ok["passed"] and ok["rows"][0]["cost_riemann"] == 60.0
    assert ok["rows"][0]["psnr"] == [(1.0, 40.0, 36.9), (2.0, 50.0, 46.0)]
    # 2.9 dB at one rate is not enough; nor a cost above Riemann's.
    assert not suite.fidelity_check(_fidelity_res((40.0, 50.0), (37.1, 46.0), 50.0, 30.0))["passed"]
    assert not suite.fidelity_check(_fidelity_res((40.0, 50.0), (30.0, 40.0), 61.0, 30.0))["passed"]
    # Riemann never reaching the target: preint's cost passes.
    assert suite.fidelity_check(_fidelity_res((40.0, 50.0), (30.0, 40.0), 61.0, None))["passed"]
    assert not suite.fidelity_check({"rates": [], "headline": [],
                                     "config": {"check_rates": (1.0,)}})["passed"]
    assert "All** 1 scenario" in report.fidelity_section(
        {"fidelity_check": ok, "config": {"check_rates": (1.0, 2.0)}})


def test_quick_check_fails_when_preint_is_not_better():
    recs = [_rec("preint-3d", 16, 0.1), _rec("riemann-3d", 16, 0.2),
            _rec("preint-2d", 16, 0.3), _rec("riemann-2d", 16, 0.2),
            _rec("preint-3d", 16, 9.0, tf_label="smooth")]  # other TFs do not count
    q = suite.quick_check({"quality": recs})
    assert q["passed"] is False
    assert [(p["slicing"], p["passed"]) for p in q["pairs"]] == [("3d", True), ("2d", False)]
    assert suite.quick_check({"quality": []})["passed"] is False


def test_headline_ratios_from_crossings():
    """Slices and time ratios Riemann / preint, and a lower bound when Riemann never gets there."""
    cfg = suite.config(True)
    cfg = suite.Config(**{**cfg.__dict__, "slice_counts": (16, 64)})
    base = {"dataset": "d", "tf_digest": "x", "tf": "t", "view": "v", "table_size": 256}
    psnr = {"preint-3d": (38.0, 42.0), "riemann-3d": (30.0, 38.0),
            "preint-2d": (39.0, 41.0), "riemann-2d": (35.0, 45.0)}
    recs = [dict(base, method=m, slices=s, slices_requested=s, rate=None, psnr=p)
            for m, ps in psnr.items() for s, p in zip((16, 64), ps)]
    # preint-3d crosses half way in log slices: 32; preint-2d too; riemann-2d at 16*4^(0.5) = 32.
    frames = {suite.frame_key("d", "v", m, s): {"wall_ms": ms, "gpu_ms": None}
              for m, s, ms in (("preint-3d", 32, 10.0), ("riemann-3d", 64, 30.0),
                               ("preint-2d", 32, 8.0), ("riemann-2d", 32, 4.0))}
    bar = suite.Progress(10, "t", enabled=False)
    rows = suite.headline_rows(recs, frames, None, {("d", "t", "v"): (None, None, None)}, cfg, bar)
    (row,) = rows
    assert row["methods"]["preint-3d"]["needed"] == pytest.approx(32.0)
    assert row["methods"]["riemann-3d"]["needed"] is None
    assert row["ratio_bound_3d"] == ">"
    assert row["ratio_slices_3d"] == pytest.approx(64 / 32)
    assert row["ratio_time_3d"] == pytest.approx(30.0 / 10.0)
    assert row["ratio_bound_2d"] == "="
    assert row["ratio_slices_2d"] == pytest.approx(1.0)
    assert row["ratio_time_2d"] == pytest.approx(0.5)
    md = report.headline_section({"config": {"methods": list(psnr)}, "headline": rows})
    assert "> 2.00" in md and "never" in md


def test_heat_colors_ends():
    c = plots.heat_colors(np.array([0.0, 0.5, 1.0, 7.0]), 1.0)
    assert c.tolist() == [[0, 0, 0], [255, 128, 0], [255, 255, 255], [255, 255, 255]]


def test_jsonable_is_strict_json():
    value = {"a": (1, np.float32(0.5)), "b": float("inf"), "c": np.int64(3), "d": np.bool_(True)}
    text = json.dumps(runner.jsonable(value))
    assert _strict(text) == {"a": [1, 0.5], "b": None, "c": 3, "d": True}


def test_headline_has_no_ratio_when_both_meet_the_target_at_the_first_count():
    cfg = suite.config(True)
    base = {"dataset": "d", "tf_digest": "x", "tf": "t", "view": "v", "table_size": 256,
            "tf_label": "smooth"}
    recs = [dict(base, method=m, slices=s, slices_requested=s, rate=None, psnr=p)
            for m in ("preint-3d", "riemann-3d") for s, p in ((16, 45.0), (64, 50.0))]
    frames = {suite.frame_key("d", "v", m, 16): {"wall_ms": 1.0, "gpu_ms": None}
              for m in ("preint-3d", "riemann-3d")}
    rows = suite.headline_rows(recs, frames, None, {("d", "t", "v"): (None, None, None)}, cfg,
                           suite.Progress(2, "t", enabled=False))
    assert rows[0]["ratio_slices_3d"] is None and rows[0]["ratio_bound_3d"] == "both_at_first"
    assert rows[0]["tf_label"] == "smooth"
    text = report.summary_section({"headline": rows, "config": {"slice_counts": [16, 64]}})
    assert "both met it at the smallest count" in text


def test_headline_ratio_is_an_upper_bound_when_only_riemann_meets_the_target_at_first():
    cfg = suite.config(True)
    base = {"dataset": "d", "tf_digest": "x", "tf": "t", "view": "v", "table_size": 256,
            "tf_label": "smooth"}
    psnr = {"preint-3d": (38.0, 42.0), "riemann-3d": (41.0, 50.0)}   # preint crosses at 32
    recs = [dict(base, method=m, slices=s, slices_requested=s, rate=None, psnr=p)
            for m, ps in psnr.items() for s, p in zip((16, 64), ps)]
    frames = {suite.frame_key("d", "v", m, s): {"wall_ms": ms, "gpu_ms": None}
              for m, s, ms in (("preint-3d", 32, 10.0), ("riemann-3d", 16, 2.0))}
    rows = suite.headline_rows(recs, frames, None, {("d", "t", "v"): (None, None, None)}, cfg,
                           suite.Progress(2, "t", enabled=False))
    assert rows[0]["ratio_bound_3d"] == "<="
    assert rows[0]["ratio_slices_3d"] == pytest.approx(16 / 32)
    assert rows[0]["ratio_time_3d"] == pytest.approx(2.0 / 10.0)
    md = report.headline_section({"config": {"methods": list(psnr)}, "headline": rows})
    assert "≤ 0.50" in md and "≤ 0.20" in md
    text = report.summary_section({"headline": rows, "config": {"slice_counts": [16, 64]}})
    line_3d = next(line for line in text.splitlines() if "3D slicing" in line)
    assert "1 scenarios Riemann already met it at the smallest count" in line_3d
    assert "≤ 0.50" in line_3d and "without a pre-integrated crossing" not in line_3d


def test_report_states_the_vtk_comparison_and_every_failed_speed_step(quick_run):
    _, out = quick_run
    res = _strict((out / "results.json").read_text())
    res["speed"]["tables"]["vtk"] = {
        "size": 128, "lengths": 32, "incremental_over_exact": 3.2, "incremental_max_err": 0.22,
        "direct_over_exact": 101.5, "direct_max_err": 5.7e-4, "exact_max_err_same_lengths": 3e-8}
    res["speed"]["table_lengths_error"] = "RuntimeError: boom"
    text = report.render_report(res, figures={})
    assert ("VTK `vtkUnstructuredGridPreIntegration` at 128²×32: incremental / exact 3.2× "
            "(max error 0.22), direct / exact 102× (max error 0.00057); exact max error 3e-08") in text
    assert "* table_lengths benchmark failed: RuntimeError: boom" in text


def test_report_only_rewrites_the_report_from_the_json(quick_run, tmp_path, capsys):
    _, out = quick_run
    import shutil
    for name in ("results.json", "image_grid.png"):
        shutil.copy(out / name, tmp_path / name)
    assert runner.main(["--report-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "REPORT.md").read_text(encoding="utf-8") == \
        (out / "REPORT.md").read_text(encoding="utf-8")
    assert runner.main(["--report-only", "--out", str(tmp_path / "nothing")]) == 2
    assert "results.json" in capsys.readouterr().err


def test_entry_point_exits_2_without_traceback(tmp_path):
    """The installed ``slicer-bench`` (or ``python -m benchmarks``) as a real process."""
    import shutil
    import subprocess
    import sys
    f = tmp_path / "not-a-folder"
    f.write_text("x")
    exe = shutil.which("slicer-bench")
    cmd = [exe] if exe else [sys.executable, "-m", "benchmarks"]
    proc = subprocess.run(cmd + ["--quick", "--out", str(f)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert "--out" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_equal_slices_ratio_is_the_median_riemann_over_preint_rmse():
    recs = [dict(_rec(m, n, e), tf="t") for m, n, e in (
        ("preint-3d", 16, 0.1), ("riemann-3d", 16, 0.3), ("preint-3d", 32, 0.05),
        ("riemann-3d", 32, 0.05), ("preint-3d", 64, 0.01), ("riemann-3d", 64, 0.04))]
    text = report.equal_slices_section({"quality": recs})
    assert "median **3.00×** (range 1.00–4.00, 3 pairs)" in text and "2D" not in text


def _fid_res(psnr, needed, ms_large):
    """One scenario of benchmarks.fidelity, 3D: PSNR per (method, rate), needs, 512² times."""
    from benchmarks.fidelity_report import methods_of
    plain, split, riemann = methods_of("3d")
    rates = [{"dataset": "d", "tf": "t", "view": "v", "method": m, "rate": rate, "psnr": p}
             for m, values in psnr.items() for rate, p in zip((1.0, 2.0), values)]
    head = {"dataset": "d", "tf": "t", "tf_label": "t", "view": "v", "methods": {
        m: {"needed": n, "status": "never" if n is None else "interpolated"}
        for m, n in needed.items()}}
    at = {f"d|v|{m}|{int(np.ceil(needed[m]))}|t": ms for m, ms in ms_large.items()
          if needed[m] is not None}
    return {"rates": rates, "headline": [head], "frames": {}, "retimed": {},
            "retimed_at": {"512": at},
            "config": {"check_rates": (1.0, 2.0), "slice_counts": (4, 512)}}


def test_fidelity_pass_fail_plain_split_best():
    from benchmarks import fidelity_report as fr
    plain, split, riemann = fr.methods_of("3d")
    # Plain: PSNR fails (2 dB margin at rate 1); split: PSNR ok but dearer than Riemann.
    res = _fid_res({plain: (38.0, 50.0), split: (45.0, 55.0), riemann: (36.0, 46.0)},
                   {plain: 20.0, split: 5.0, riemann: 30.0}, {plain: 5.0, split: 90.0, riemann: 60.0})
    rows = {v: fr.check_rows(res, "3d", v)[0] for v in fr.VARIANTS}
    assert (rows["plain"]["psnr_ok"], rows["plain"]["cost_ok"]) == (False, True)
    assert (rows["split"]["psnr_ok"], rows["split"]["cost_ok"]) == (True, False)
    assert rows["best"]["chosen"] == split and not rows["best"]["passed"]
    assert rows["split"]["cost_large"] == (90.0, 60.0)
    # Riemann never reaching 40 dB: the cost rule passes; both preints pass: best = cheaper.
    res = _fid_res({plain: (40.0, 50.0), split: (45.0, 55.0), riemann: (36.0, 46.0)},
                   {plain: 20.0, split: 5.0, riemann: None}, {plain: 50.0, split: 40.0})
    best = fr.check_rows(res, "3d", "best")[0]
    assert best["chosen"] == split and best["passed"]
    summary = {(r["slicing"], r["variant"]): r["passed"] for r in fr.summary_rows(res)}
    assert summary[("3d", "best")] == 1 and summary[("2d", "best")] == 0


def test_fidelity_merge_keeps_other_datasets():
    from benchmarks.fidelity import merge
    old = {"quality": [{"dataset": "a"}, {"dataset": "b", "x": 1}], "frames": {"a|v": 1, "b|v": 2},
           "retimed_at": {"512": {"a|v|m|4|t": 3.0, "b|v|m|4|t": 4.0}}, "datasets": [{"name": "b"}],
           "runs": [{"datasets": ["a"]}, {"datasets": ["b"]}]}
    new = {"quality": [{"dataset": "b", "x": 2}], "frames": {"b|v": 5}, "datasets": [{"name": "b"}],
           "retimed_at": {"512": {"b|v|m|4|t": 6.0}}, "runs": [{"datasets": ["b"], "new": True}]}
    out = merge(old, new, {"b"})
    assert out["quality"] == [{"dataset": "a"}, {"dataset": "b", "x": 2}]
    assert out["frames"] == {"a|v": 1, "b|v": 5}
    assert out["retimed_at"]["512"] == {"a|v|m|4|t": 3.0, "b|v|m|4|t": 6.0}
    assert [r.get("new", False) for r in out["runs"]] == [False, True]


def test_fidelity_frame_times_by_either_clock():
    """``--clock gpu`` times the draws by the GL timer query: positive, within the wall time."""
    from benchmarks.fidelity import time_frame
    from slicer.engine.renderer import Renderer
    from slicer.io.synthetic import marschner_lobb

    vol = marschner_lobb(17)
    tf = suite.transfer_functions(vol, "ml")["smooth"]
    job = (vol, suite.make_camera(vol, "oblique-30", 32), tf, "preint-3d-plain", 16)
    renderer = Renderer()
    try:
        time_frame(job, renderer, 64)                               # programs, table
        wall = time_frame(job, renderer, 64)
        gpu = time_frame(job, renderer, 64, clock="gpu")
    finally:
        renderer.release()
    assert 0.0 < gpu < wall + 50.0
