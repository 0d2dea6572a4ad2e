"""The README's Python snippet runs as printed, in a fresh interpreter (its public paths too)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def python_blocks():
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def test_the_readme_snippet_runs_and_writes_its_files(tmp_path):
    snippet = python_blocks()[0]
    done = subprocess.run([sys.executable, "-c", snippet], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    for name in ("bone.png", "bone_cut.png"):
        with Image.open(tmp_path / name) as picture:
            assert picture.size == (512, 512)
            pixels = np.asarray(picture.convert("RGB"), dtype=np.float64)
        assert pixels.max() > 100          # the bone is drawn, not a black frame
    with np.load(tmp_path / "spikes.npz") as table:
        assert table["rgba"].shape == (16, 256, 256, 4)
