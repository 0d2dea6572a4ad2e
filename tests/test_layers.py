"""The layer rule of docs/architecture.md, enforced from the code (tests/layer_rules.py).

The tree itself keeps every rule; a copy of it with one planted violation of each kind fails,
naming the file, the line and the rule. The lazy top-level imports are checked by running
the commands that rely on them.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.layer_rules import LAYERS, violations

ROOT = Path(__file__).resolve().parents[1]


def test_the_tree_keeps_the_layer_rules():
    found = violations(ROOT)
    assert found == [], "\n".join(found)


@pytest.fixture(scope="module")
def tree_copy(tmp_path_factory):
    """The project's Python packages copied, so that a test can plant a violation in them."""
    dest = tmp_path_factory.mktemp("tree")
    for package in ("preint", "slicer", "benchmarks", "tests"):
        shutil.copytree(ROOT / package, dest / package, ignore=_not_python)
    return dest


def _not_python(folder, names):
    """Everything but Python sources and the folders holding them (the rules read only those)."""
    return [n for n in names if n == "__pycache__"
            or (not n.endswith(".py") and not (Path(folder) / n).is_dir())]


def planted(tree, relpath, text, *, prepend=False):
    """``violations`` of ``tree`` with ``text`` added to one file, the file restored after."""
    path = tree / relpath
    original = path.read_text()
    path.write_text(text + original if prepend else original + text)
    try:
        return violations(tree)
    finally:
        path.write_text(original)


def only(found, fragment):
    lines = [f for f in found if fragment in f]
    assert len(lines) == 1, "\n".join(found)
    return lines[0]


def test_the_copy_is_clean(tree_copy):
    assert violations(tree_copy) == []


def test_an_upward_import_names_file_and_rule(tree_copy):
    found = planted(tree_copy, "slicer/model/camera.py", "\nfrom slicer.gl import gpu  # noqa\n")
    line = only(found, "slicer/model/camera.py:")
    assert "slicer.model.camera (slicer.model) imports slicer.gl.gpu (slicer.gl), a higher layer" in line
    assert "rule: imports point down the layers" in line


def test_a_sibling_import_names_file_and_rule(tree_copy):
    found = planted(tree_copy, "slicer/planning/proxy.py", "\nfrom slicer.io import image  # noqa\n")
    assert "a sibling layer" in only(found, "slicer/planning/proxy.py:")


def test_a_cycle_names_its_files_and_rule(tree_copy):
    (tree_copy / "slicer/model/cycle_a.py").write_text("from slicer.model import cycle_b  # noqa\n")
    (tree_copy / "slicer/model/cycle_b.py").write_text("from slicer.model import cycle_a  # noqa\n")
    try:
        found = violations(tree_copy)
    finally:
        (tree_copy / "slicer/model/cycle_a.py").unlink()
        (tree_copy / "slicer/model/cycle_b.py").unlink()
    line = only(found, "import cycle")
    assert line.startswith("slicer/model/cycle_a.py, slicer/model/cycle_b.py: import cycle "
                           "slicer.model.cycle_a -> slicer.model.cycle_b")
    assert "rule: no cycle between modules" in line


def test_importing_the_own_package_is_a_cycle(tree_copy):
    found = planted(tree_copy, "preint/transfer.py", "\nfrom preint import load_tf  # noqa\n")
    line = only(found, "preint/transfer.py:")
    assert "imports its own package preint" in line and "rule: no cycle between modules" in line


def test_a_private_name_import_names_file_and_rule(tree_copy):
    found = planted(tree_copy, "slicer/planning/proxy.py",
                    "\nfrom slicer.model.camera import _hidden  # noqa\n")
    line = only(found, "slicer/planning/proxy.py:")
    assert "imports private name _hidden from slicer.model.camera" in line
    assert "rule: no import of another module's private name" in line


def test_a_private_attribute_read_names_file_and_rule(tree_copy):
    text = "\nfrom slicer.model import camera as _cam_module  # noqa\nX = _cam_module._hidden\n"
    found = planted(tree_copy, "slicer/planning/proxy.py", text)
    assert "reads private name _hidden of slicer.model.camera" in only(found, "slicer/planning/proxy.py:")


def test_a_light_import_inside_a_function_is_refused(tree_copy):
    text = "\n\ndef _planted():\n    import json  # deferred: no reason good enough\n    return json\n"
    found = planted(tree_copy, "slicer/model/camera.py", text)
    line = only(found, "slicer/model/camera.py:")
    assert "import of third-party json inside a function" in line
    assert "move it to the top" in line


def test_an_unmarked_deferred_import_is_refused(tree_copy):
    text = "\n\ndef _planted():\n    import moderngl\n    return moderngl\n"
    found = planted(tree_copy, "slicer/gl/context.py", text)
    line = only(found, "slicer/gl/context.py:")
    assert "deferred import of moderngl has no '# deferred: why' comment" in line


def test_a_marked_deferred_import_of_a_gl_module_is_allowed(tree_copy):
    text = ("\n\ndef _planted():\n    # deferred: the renderer loads moderngl\n"
            "    from slicer.engine import renderer\n    return renderer\n")
    assert planted(tree_copy, "slicer/app/demo.py", text) == []


def test_moderngl_outside_the_gl_layers_is_refused(tree_copy):
    found = planted(tree_copy, "slicer/planning/proxy.py", "import moderngl  # noqa\n", prepend=True)
    assert "rule: moderngl only in slicer.gl, slicer.engine, slicer.app" in only(found, "proxy.py:")


def test_every_slicer_package_is_in_a_layer():
    listed = {p for row in LAYERS for p in row}
    packages = {f"slicer.{p.name}" for p in (ROOT / "slicer").iterdir() if (p / "__init__.py").exists()}
    assert packages <= listed, packages - listed


def _heavy_modules_after(code):
    """moderngl / numba modules loaded by a fresh interpreter running ``code``."""
    probe = code + textwrap.dedent("""
        import sys
        print(sorted(m for m in sys.modules if m.split('.')[0] in ('moderngl', 'numba')))
        """)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1]


def test_slicer_info_of_a_volume_loads_neither_gl_nor_numba(tmp_path):
    np.save(tmp_path / "v.npy", np.arange(24, dtype=np.uint8).reshape(2, 3, 4))
    code = ("import contextlib, io\nfrom slicer.app.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    assert main(['info', {str(tmp_path / 'v.npy')!r}]) == 0\n")
    assert _heavy_modules_after(code) == "[]"


def test_preint_presets_loads_neither_gl_nor_numba():
    code = ("import contextlib, io\nfrom preint.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['presets']) == 0\n")
    assert _heavy_modules_after(code) == "[]"


def test_importing_slicer_loads_neither_gl_nor_numba():
    assert _heavy_modules_after("import slicer, slicer.volume, slicer.synthetic\n") == "[]"
