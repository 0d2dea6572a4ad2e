"""Run records and result files of the single-scene benchmarks (bench_slabs_per_fragment,
bench_texel_exact, bench_cubic_stream): what ran, when, where, and the JSON written whole."""
from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

from preint.atomic import atomic_path


def run_record(module, argv, t0, **settings):
    """``{"command", "date", "machine", "runtime_s", **settings}`` of ``python3 -m benchmarks.<module>``
    started at ``time.time() == t0``, with ``argv`` (None: ``sys.argv[1:]``)."""
    return {"command": f"python3 -m benchmarks.{module} " + " ".join(argv or sys.argv[1:]),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "machine": platform.processor(),
            "runtime_s": round(time.time() - t0, 1), **settings}


def write_json(path, res):
    """Write ``res`` as indented JSON to ``path`` (folders made), whole or not at all."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, force=True) as tmp, open(tmp, "w") as f:
        f.write(json.dumps(res, indent=1) + "\n")
