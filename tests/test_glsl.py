"""Shader includes (slicer.gl.glsl): resolved with #line directives, and compile errors that name
the included file and its line, from a real compile on the session's context."""
import re
from importlib import resources

import pytest

from slicer.gl.glsl import ShaderCompileError, compile_program, map_log, program_sources, resolve

SHADERS = resources.files("slicer.gl") / "shaders"
VERTEX = "#version 330 core\nin vec2 in_pos;\nvoid main() { gl_Position = vec4(in_pos, 0.0, 1.0); }\n"


def _write(folder, files):
    for name, text in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return folder


def _numbered(source):
    """(file, line, text) of each line of ``source`` that is not a #line directive."""
    out, name, line = [], None, 1
    for text in source.splitlines():
        m = re.match(r"#line (\d+) (\d+) // (\S+)$", text)
        if m:
            line, name = int(m.group(1)), m.group(3)
            continue
        out.append((name, line, text))
        line += 1
    return out


def test_nested_includes_are_fenced_by_line_directives(tmp_path):
    _write(tmp_path, {
        "root.glsl": '// a root\n#version 330 core\n#include "lib/a.glsl"  // the a part\nint r;\n'
                     '#include "lib/b.glsl"\n',
        "lib/a.glsl": 'int a;\n#include "lib/b.glsl"\nint a2;\n',
        "lib/b.glsl": "int b;\n"})
    # Numbers in order of first inclusion (root 0); an included file says where the includer goes on.
    assert resolve("root.glsl", tmp_path) == (
        "// a root\n#version 330 core\n"
        "#line 1 1 // lib/a.glsl\nint a;\n"
        "#line 1 2 // lib/b.glsl\nint b;\n#line 3 1 // lib/a.glsl\nint a2;\n"
        "#line 4 0 // root.glsl\nint r;\n"
        "#line 1 2 // lib/b.glsl\nint b;\n#line 6 0 // root.glsl\n")


def test_missing_include_names_the_including_file_and_line(tmp_path):
    _write(tmp_path, {"root.glsl": '#version 330 core\n#include "lib/a.glsl"\n',
                      "lib/a.glsl": 'int a;\n\n#include "lib/nope.glsl"\n'})
    with pytest.raises(FileNotFoundError, match=r"^lib/a\.glsl:3: #include 'lib/nope\.glsl': no such file"):
        resolve("root.glsl", tmp_path)


def test_include_cycle_names_the_line_that_closes_it(tmp_path):
    _write(tmp_path, {"root.glsl": '#version 330 core\n#include "lib/a.glsl"\n',
                      "lib/a.glsl": '#include "lib/b.glsl"\n',
                      "lib/b.glsl": 'int b;\n#include "lib/a.glsl"\n'})
    with pytest.raises(ValueError, match=r"^lib/b\.glsl:2: #include 'lib/a\.glsl' makes a cycle: "
                                         r"root\.glsl -> lib/a\.glsl -> lib/b\.glsl -> lib/a\.glsl$"):
        resolve("root.glsl", tmp_path)


@pytest.mark.parametrize("files, message", [
    ({"root.glsl": '#include "a.glsl"\n#version 330 core\n', "a.glsl": ""},
     r"^root\.glsl:1: #include before #version"),
    ({"root.glsl": '#version 330 core\n#include "a.glsl"\n', "a.glsl": "#version 330 core\n"},
     r"^a\.glsl:1: #version in an included file"),
    ({"root.glsl": "#version 330 core\n#include <a.glsl>\n"}, r"^root\.glsl:2: malformed include"),
    ({"root.glsl": '#version 330 core\n#include "../a.glsl"\n'}, r"^root\.glsl:2: .*relative"),
])
def test_includes_that_cannot_work_are_refused_with_file_and_line(tmp_path, files, message):
    with pytest.raises(ValueError, match=message):
        resolve("root.glsl", _write(tmp_path, files))


def test_every_slab_line_is_numbered_as_its_file_numbers_it():
    defines = ("SLICING_3D", "MODE_PREINT", "LIGHTING", "CAP")
    root = (SHADERS / "slab.glsl").read_text().splitlines()
    version = root.index("#version 330 core")
    for stage, source in zip(("VERTEX_SHADER", "FRAGMENT_SHADER"), program_sources("slab", defines)):
        lines = source.splitlines()
        first = next(i for i, text in enumerate(lines) if text.startswith("#line"))
        # The root's lines to #version, then the defines; from there every line is numbered.
        assert lines[:first] == root[:version + 1] + [f"#define {d}" for d in (stage,) + defines]
        assert lines[first] == f"#line {version + 2} 0 // slab.glsl"
        numbered = _numbered("\n".join(lines[first:]))
        assert {name for name, _, _ in numbered} == {"slab.glsl"} | {
            f"slab/{f.name}" for f in (SHADERS / "slab").iterdir()}
        for name, line, text in numbered:
            assert (SHADERS / name).read_text().splitlines()[line - 1] == text, (name, line)


def test_a_driver_log_is_mapped_by_its_source_string_numbers():
    source = program_sources("slab", ("SLICING_3D", "MODE_PREINT", "LIGHTING"))[1]
    shade = re.search(r"#line 1 (\d+) // slab/shade\.glsl", source).group(1)
    nvidia = f"{shade}(21) : error C1008: undefined variable \"gg\"\n0(60) : warning C7022: x\n99(1) : y\n"
    assert map_log(nvidia, source) == ('slab/shade.glsl:21 : error C1008: undefined variable "gg"\n'
                                       "slab.glsl:60 : warning C7022: x\n99(1) : y\n")
    assert map_log(f"{shade}:21(26): error: `gg' undeclared", source) == \
        "slab/shade.glsl:21(26): error: `gg' undeclared"


def _broken(fragment, file, good, bad):
    """``fragment`` with line ``good`` of ``file`` made ``bad``, and that line's number in ``file``."""
    assert fragment.count(good) == 1
    return fragment.replace(good, bad), (SHADERS / file).read_text().splitlines().index(good) + 1


@pytest.mark.parametrize("bad", ["vec3 n = g / max(length(gg), u_g_floor);",    # found past parsing
                                 "vec3 n = g / max(length(g), u_g_floor) +;"])  # a syntax error
def test_a_compile_error_in_an_included_slab_file_names_it(ctx, bad):
    vertex, fragment = program_sources("slab", ("SLICING_3D", "MODE_PREINT", "LIGHTING"))
    fragment, line = _broken(fragment, "slab/shade.glsl", "    vec3 n = g / max(length(g), u_g_floor);",
                             "    " + bad)
    with pytest.raises(ShaderCompileError) as err:
        compile_program(ctx, vertex, fragment)
    assert re.search(rf"(?m)^fragment_shader\n=+\nslab/shade\.glsl:{line}\D.*error", str(err.value))
    assert not re.search(r"(?m)^\d+[:(]", str(err.value))           # every location mapped


def test_a_compile_error_in_an_included_file_of_a_folder(ctx, tmp_path):
    _write(tmp_path, {
        "fs.glsl": '#version 330 core\nout vec4 color;\n#include "lib/tint.glsl"\n'
                   "void main() { color = tint(vec4(1.0)); }\n",
        "lib/tint.glsl": "// tints\nvec4 tint(vec4 c) {\n    return c * undeclared_gain;\n}\n"})
    fragment = resolve("fs.glsl", tmp_path)
    with pytest.raises(ShaderCompileError, match=r"(?m)^lib/tint\.glsl:3\D.*undeclared_gain"):
        compile_program(ctx, VERTEX, fragment)
    with pytest.raises(ShaderCompileError, match=r"(?m)^fs\.glsl:4\D.*tinted"):
        compile_program(ctx, VERTEX, fragment.replace("tint(vec4(1.0))", "tinted(vec4(1.0))"))
    compile_program(ctx, VERTEX, fragment.replace("undeclared_gain", "0.5")).release()
