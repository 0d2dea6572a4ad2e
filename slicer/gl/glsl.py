"""GLSL sources from ``slicer/gl/shaders/*.glsl`` (package data), with includes and ``#define`` variants.

One program per file, split by ``#if defined VERTEX_SHADER / #elif defined
FRAGMENT_SHADER``; variants are ``#define`` lines inserted right after
``#version``, never Python-formatted GLSL.

A line ``#include "slab/fetch.glsl"`` (a path under ``shaders/``; a ``//`` comment may
follow) is replaced by that file's text, recursively (:func:`resolve`).  The replacement is
textual, before the GL compiler's preprocessor: an include inside an ``#if`` is resolved all
the same.  Each file's text sits between ``#line N S`` directives, so the compiler counts
lines as the file does.  S is a source-string number: the root file is 0, included files
1, 2, ... in order of first inclusion, and the directive's trailing comment names the file,
so :func:`map_log` turns a driver's ``S:N`` (Mesa) or ``S(N)`` (NVIDIA) back into
``file:N`` from the source alone; :func:`compile_program` raises compile errors that way
(and, where a driver reports string 0, locates them by a compile without ``#line``).
"""
from __future__ import annotations

import functools
import re
from importlib import resources

import moderngl

__all__ = ["shader_source", "program_sources", "available_shaders", "resolve", "map_log",
           "compile_program", "ShaderCompileError"]

#: ``#include "path"`` with an optional trailing comment; group 1 the path.
_INCLUDE = re.compile(r'\s*#\s*include\s+"([^"]+)"\s*(?://.*)?$')
#: The ``#line N S // name`` directives this module writes.
_LINE = re.compile(r"\s*#\s*line\s+(\d+)\s+(\d+)\s*//\s*(.*\S)")
#: A log line's location: Mesa ``S:N(col)``, AMD ``ERROR: S:N:``, NVIDIA ``S(N)``.
_LOCATION = re.compile(r"(?m)^(\s*(?:ERROR: |WARNING: )?)(\d+)(?::(\d+)|\((\d+)\))")
#: moderngl's compile-error message: a heading per failed stage, then its log.
_STAGE = re.compile(r"(?m)^(vertex_shader|fragment_shader)\n=+\n")


class ShaderCompileError(moderngl.Error):
    """A shader that does not compile; the message is the compiler's log, located by file and line."""


def _shaders():
    return resources.files("slicer.gl") / "shaders"


def available_shaders():
    """Names (without ``.glsl``) of the shader files shipped with the package (not ``slab/``'s parts)."""
    return sorted(f.name[:-5] for f in _shaders().iterdir() if f.name.endswith(".glsl") and f.is_file())


def _file(folder, name):
    return functools.reduce(lambda f, part: f / part, name.split("/"), folder)


def _include(line, where, stack, folder):
    """The checked path of an ``#include`` line found at ``where`` (``file:line``)."""
    m = _INCLUDE.match(line)
    if m is None:
        raise ValueError(f'{where}: malformed include {line.strip()!r} (want #include "dir/file.glsl")')
    target = m.group(1)
    if target.startswith("/") or ".." in target.split("/"):
        raise ValueError(f"{where}: #include {target!r}: paths are relative to the shader folder")
    if target in stack:
        raise ValueError(f"{where}: #include {target!r} makes a cycle: {' -> '.join(stack + (target,))}")
    if not _file(folder, target).is_file():
        raise FileNotFoundError(f"{where}: #include {target!r}: no such file in {folder}")
    return target


def _expand(stack, folder, numbers):
    """The lines of file ``stack[-1]`` with its includes replaced; ``numbers`` grows with new files."""
    name = stack[-1]
    out, versioned = [], False
    for lineno, line in enumerate(_file(folder, name).read_text(encoding="utf-8").splitlines(True), 1):
        where = f"{name}:{lineno}"
        if line.lstrip().startswith("#version"):
            if len(stack) > 1:
                raise ValueError(f"{where}: #version in an included file (the root file has the one)")
            versioned = True
        if not re.match(r"\s*#\s*include\b", line):
            out.append(line)
            continue
        target = _include(line, where, stack, folder)
        if len(stack) == 1 and not versioned:
            # #line before #version would break the compile: #version stays the first directive.
            raise ValueError(f"{where}: #include before #version")
        number = numbers.setdefault(target, len(numbers))
        out.append(f"#line 1 {number} // {target}\n")
        out += _expand(stack + (target,), folder, numbers)
        if not out[-1].endswith("\n"):
            out[-1] += "\n"
        out.append(f"#line {lineno + 1} {numbers[name]} // {name}\n")
    return out


def resolve(name, folder=None):
    """The text of shader file ``name`` with its ``#include`` lines replaced, fenced by ``#line``.

    Parameters
    ----------
    name : str
        The file's path under ``folder``, e.g. ``"slab.glsl"``.
    folder : pathlib.Path or importlib.resources.abc.Traversable, optional
        Where ``name`` and the paths of its includes are; by default ``slicer/gl/shaders``.

    Raises
    ------
    FileNotFoundError
        For a missing include, naming the including file and line (``file:line:``).
    ValueError
        For an include cycle (with the chain of files), a malformed include, an include before
        the root's ``#version`` or a ``#version`` in an included file, naming file and line.
    """
    folder = _shaders() if folder is None else folder
    return "".join(_expand((name,), folder, {name: 0}))


@functools.lru_cache(maxsize=None)
def shader_source(name):
    """``slicer/gl/shaders/<name>.glsl``, resolved; ``KeyError`` naming the known shaders if missing."""
    if not (_shaders() / f"{name}.glsl").is_file():
        raise KeyError(f"no shader {name!r} in slicer/gl/shaders; known shaders: "
                       f"{', '.join(available_shaders())}")
    return resolve(f"{name}.glsl")


def _with_defines(source, defines, root):
    lines = source.splitlines(keepends=True)
    for i, line in enumerate(lines):
        if line.lstrip().startswith("#version"):
            extra = "".join(f"#define {d}\n" for d in defines)
            # The defines are not the file's lines: the next one is its line i + 2 again.
            back = f"#line {i + 2} 0 // {root}\n"
            return "".join(lines[:i + 1]) + extra + back + "".join(lines[i + 1:])
    raise ValueError("shader source has no #version line to insert #defines after")


@functools.lru_cache(maxsize=None)
def program_sources(name, defines=()):
    """``(vertex, fragment)`` sources of shader ``name`` with the given ``#define`` names."""
    source = shader_source(name)
    defines = tuple(defines)
    return (_with_defines(source, ("VERTEX_SHADER",) + defines, f"{name}.glsl"),
            _with_defines(source, ("FRAGMENT_SHADER",) + defines, f"{name}.glsl"))


def _names(source):
    return {int(m.group(2)): m.group(3) for m in map(_LINE.match, source.splitlines()) if m}


def _origins(source):
    """``(file, line)`` of each line of ``source`` once its ``#line`` lines are dropped."""
    names = _names(source)
    name, line, out = names.get(0, "0"), 1, []
    for text in source.splitlines():
        m = _LINE.match(text)
        if m:
            line, name = int(m.group(1)), m.group(3)
            continue
        out.append((name, line))
        line += 1
    return out


def _without_lines(source):
    return "".join(t for t in source.splitlines(True) if not _LINE.match(t))


def map_log(log, source, flat=False):
    """``log`` with each location ``S:N`` / ``S(N)`` written as ``file:N`` of the file there.

    Parameters
    ----------
    log : str
        A compiler's log for ``source`` (``0:123(45): error: ...``, ``0(123) : error ...``).
    source : str
        The source compiled, with the ``#line N S // file`` directives of :func:`resolve`.
    flat : bool
        The log is of ``source`` compiled without its ``#line`` lines: N counts the lines of
        that text, whatever S, and maps to the file and line they came from.  Exact where a
        driver reports S = 0 for an included file (Mesa, for errors found past parsing).

    Locations a source does not name (other numbers, lines past its end) stay as they are.
    """
    names, origins = _names(source), _origins(source) if flat else None

    def named(m):
        number, line = int(m.group(2)), int(m.group(3) or m.group(4))
        if flat and 1 <= line <= len(origins):
            file, line = origins[line - 1]
        elif not flat and number in names:
            file = names[number]
        else:
            return m.group(0)
        return f"{m.group(1)}{file}:{line}"

    return _LOCATION.sub(named, log)


def _map_stages(message, sources, flat):
    """moderngl's compile-error ``message`` with each stage's log mapped by that stage's source."""
    parts = _STAGE.split(message)     # [head, stage, log, stage, log, ...]
    for k in range(1, len(parts) - 1, 2):
        parts[k + 1] = map_log(parts[k + 1], sources[parts[k]], flat)
        parts[k] += "\n" + "=" * len(parts[k]) + "\n"
    return "".join(parts)


def _reports_string_zero(message):
    return any(m.group(2) == "0" for m in _LOCATION.finditer(message))


def compile_program(ctx, vertex_shader, fragment_shader):
    """``ctx.program`` of the two sources; a compile error's locations name file and line.

    Parameters
    ----------
    ctx : moderngl.Context
    vertex_shader, fragment_shader : str
        Sources with the ``#line`` directives of :func:`program_sources`.

    Raises
    ------
    ShaderCompileError
        A ``moderngl.Error``: the compiler's log with its locations mapped by :func:`map_log`
        (``slab/fetch.glsl:12(5): error: ...``).  Link errors as moderngl raises them.
    """
    sources = {"vertex_shader": vertex_shader, "fragment_shader": fragment_shader}
    try:
        return ctx.program(**sources)
    except moderngl.Error as exc:
        if not _STAGE.search(str(exc)):
            raise                              # not a compile error (link, ...): nothing to map
        message = str(exc)
    mapped = _map_stages(message, sources, flat=False)
    if _reports_string_zero(message) and any(len(_names(s)) > 1 for s in sources.values()):
        # String 0 may be a driver's default rather than the root file (Mesa gives it to
        # errors found past parsing): the same text without #line has one number per line.
        flat = {stage: _without_lines(s) for stage, s in sources.items()}
        try:
            ctx.program(**flat).release()
        except moderngl.Error as exc:
            mapped = _map_stages(str(exc), sources, flat=True)
    raise ShaderCompileError(mapped) from None
