"""GLSL sources from ``slicer/gl/shaders/*.glsl`` (package data), with ``#define`` variants.

One program per file, split by ``#if defined VERTEX_SHADER / #elif defined
FRAGMENT_SHADER``; variants are ``#define`` lines inserted right after
``#version``, never Python-formatted GLSL.
"""
from __future__ import annotations

import functools
from importlib import resources

__all__ = ["shader_source", "program_sources", "available_shaders"]


def available_shaders():
    """Names (without ``.glsl``) of the shader files shipped with the package."""
    folder = resources.files("slicer.gl") / "shaders"
    return sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".glsl"))


@functools.lru_cache(maxsize=None)
def shader_source(name):
    """The text of ``slicer/gl/shaders/<name>.glsl``; ``KeyError`` naming the known shaders if missing."""
    path = resources.files("slicer.gl") / "shaders" / f"{name}.glsl"
    if not path.is_file():
        raise KeyError(f"no shader {name!r} in slicer/gl/shaders; known shaders: "
                       f"{', '.join(available_shaders())}")
    return path.read_text(encoding="utf-8")


def _with_defines(source, defines):
    lines = source.splitlines(keepends=True)
    for i, line in enumerate(lines):
        if line.lstrip().startswith("#version"):
            extra = "".join(f"#define {d}\n" for d in defines)
            return "".join(lines[:i + 1]) + extra + "".join(lines[i + 1:])
    raise ValueError("shader source has no #version line to insert #defines after")


@functools.lru_cache(maxsize=None)
def program_sources(name, defines=()):
    """``(vertex, fragment)`` sources of shader ``name`` with the given ``#define`` names."""
    source = shader_source(name)
    defines = tuple(defines)
    return (_with_defines(source, ("VERTEX_SHADER",) + defines),
            _with_defines(source, ("FRAGMENT_SHADER",) + defines))
