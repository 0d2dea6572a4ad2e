"""A part of the suite for issue 12 (node-plane split), for machines where the full run is too slow.

``python3 -m benchmarks.issue12_subset OUT``: the CT phantom (axis, oblique-30-15) and
``mri_t1_small`` (oblique-30, both TFs) with the 3D methods with and without the split and
Riemann, slice counts 16..512; writes OUT/results.json and OUT/REPORT.md (with the
fidelity check).  The full suite (``python3 -m benchmarks``) measures every scenario.
"""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from . import report, suite
from .__main__ import jsonable


def main(out):
    cfg = dataclasses.replace(
        suite.config(False), slice_counts=(16, 32, 64, 128, 256, 512), repeats=3,
        methods=("preint-3d", "preint-3d-plain", "riemann-3d", "preint-2d", "riemann-2d"),
        views=("oblique-30",), rates=(1.0, 2.0), wood={"n": 9, "size": 16, "slices": (16,)},
        grid={"dataset": None, "tf": None, "view": None, "slices": 16})
    res = suite.run_suite(cfg, progress=False, keep_grid=False,
                          only={"ct_head_ds2", "mri_t1_small"})
    res["fidelity_check"] = suite.fidelity_check(res)
    res["run"] = {"date": "", "command": "python3 -m benchmarks.issue12_subset " + str(out),
                  "runtime_s": 0.0}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(jsonable(res)) + "\n")
    text = "\n".join(["# Issue 12 subset", "", report.summary_section(res), "",
                      report.equal_slices_section(res), "", report.headline_section(res), "",
                      report.fidelity_section(res), ""])
    (out / "REPORT.md").write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "issue12_subset")
