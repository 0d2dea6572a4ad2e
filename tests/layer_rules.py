"""The import rules of docs/architecture.md, checked from the source (an AST walk; no imports run).

:func:`violations` returns one line per broken rule, each naming the file, the line and the
rule, so that ``tests/test_layers.py`` can fail with a message that says what to move.
"""
from __future__ import annotations

import ast
import sys
from dataclasses import dataclass, field
from pathlib import Path

#: Layers from the bottom up; a module may import its own layer and the layers below it.
#: Packages on one row are siblings: neither imports the other.
LAYERS = (
    ("preint",),
    ("slicer.numeric",),
    ("slicer.model",),
    ("slicer.io", "slicer.planning", "slicer.reference"),
    ("slicer.gl",),
    ("slicer.engine",),
    ("slicer.app",),
    ("slicer",),          # slicer/__init__.py and the public-path aliases (slicer/volume.py, ...)
    ("benchmarks",),
    ("tests",),
)
#: Packages whose code imports moderngl (directly); every other layer must not.
GL_LAYERS = ("slicer.gl", "slicer.engine", "slicer.app")
PACKAGES = ("preint", "slicer", "benchmarks", "tests")
#: Third-party modules of the optional extras (pyproject.toml) and of the GL/Numba stack:
#: the only third-party modules an import inside a function may name.
DEFERRABLE_THIRD_PARTY = frozenset("""
    moderngl glfw numba nibabel nrrd pydicom tifffile pylibjpeg lz4 h5py matplotlib tqdm vtk
    zarr fsspec aiohttp imgui_bundle imageio_ffmpeg jupyter_rfb ipywidgets IPython dask
    distributed nbclient nbformat hypothesis""".split())
HEAVY = ("moderngl", "numba")      # a project module importing these (transitively) may be deferred
MARK = "# deferred:"
#: Packages held to the deferred-import rule (a test may import what it uses inside itself).
DEFERRED_RULE = ("preint", "slicer", "benchmarks")


@dataclass
class Import:
    target: str            # the module imported (a project module, or a top-level third-party name)
    names: tuple           # the names taken from it (empty for ``import x``)
    line: int
    deferred: bool         # inside a function
    marked: bool           # carries a ``# deferred: why`` comment


@dataclass
class Module:
    name: str
    path: Path
    is_package: bool
    imports: list = field(default_factory=list)
    private_attributes: list = field(default_factory=list)     # (line, alias, name)


def layer_of(module):
    """Index into :data:`LAYERS` of the longest package prefix of ``module``."""
    best, index = "", None
    for i, row in enumerate(LAYERS):
        for package in row:
            if (module == package or module.startswith(package + ".")) and len(package) > len(best):
                best, index = package, i
    return best, index


def find_modules(root):
    """Every ``.py`` file of the project packages under ``root``, by dotted module name."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            is_package = parts[-1] == "__init__"
            name = ".".join(parts[:-1] if is_package else parts)
            modules[name] = Module(name, path, is_package)
    return modules


def _absolute(module, node):
    if not node.level:
        return node.module
    base = module.name.split(".") if module.is_package else module.name.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _marked(lines, node):
    here = lines[node.lineno - 1]
    above = lines[node.lineno - 2] if node.lineno >= 2 else ""
    return MARK in here or above.strip().startswith(MARK)


def _collect(module, modules, tree, lines):
    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inside = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    module.imports.append(Import(alias.name, (), child.lineno, inside, _marked(lines, child)))
            elif isinstance(child, ast.ImportFrom):
                target = _absolute(module, child)
                for alias in child.names:
                    sub = f"{target}.{alias.name}"
                    if sub in modules:           # ``from package import module``
                        module.imports.append(Import(sub, (), child.lineno, inside, _marked(lines, child)))
                    else:
                        module.imports.append(Import(target, (alias.name,), child.lineno, inside,
                                                     _marked(lines, child)))
            visit(child, inside)
    visit(tree, False)


def _module_aliases(module, modules, tree):
    """Local names bound to project modules (``import a.b as m``, ``from a import b``)."""
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.asname and a.name in modules:
                    aliases[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, node)
            for a in node.names:
                if f"{target}.{a.name}" in modules:
                    aliases[a.asname or a.name] = f"{target}.{a.name}"
    return aliases


def _private_attributes(module, modules, tree):
    aliases = _module_aliases(module, modules, tree)
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases and node.attr.startswith("_")
                and not node.attr.startswith("__")):
            module.private_attributes.append((node.lineno, aliases[node.value.id], node.attr))


#: Parsed imports by (module name, source text): the planted-violation tests re-parse one file.
_PARSED = {}


def parse(root):
    modules = find_modules(root)
    names = frozenset(modules)
    for module in modules.values():
        text = module.path.read_text()
        key = (module.name, text, names)
        if key not in _PARSED:
            tree = ast.parse(text, filename=str(module.path))
            _collect(module, modules, tree, text.splitlines())
            _private_attributes(module, modules, tree)
            _PARSED[key] = (module.imports, module.private_attributes)
        module.imports, module.private_attributes = _PARSED[key]
    return modules


def project_target(target, modules):
    """The project module an import names (its longest known prefix), or None if third-party."""
    if target.split(".")[0] not in PACKAGES:
        return None
    while target and target not in modules:
        target = target.rpartition(".")[0]
    return target or None


def heavy_modules(modules):
    """Project modules that import moderngl or Numba at import time, directly or through others."""
    heavy = {name for name, m in modules.items()
             if any(not i.deferred and i.target.split(".")[0] in HEAVY for i in m.imports)}
    changed = True
    while changed:
        changed = False
        for name, m in modules.items():
            if name in heavy:
                continue
            for i in m.imports:
                t = project_target(i.target, modules)
                if not i.deferred and t in heavy:
                    heavy.add(name)
                    changed = True
                    break
    return heavy


def _rel(module, root):
    return module.path.relative_to(root).as_posix()


def _is_private_name(name):
    return name.startswith("_") and not name.startswith("__")


def _private_module(target):
    """The dotted prefix up to a private module component (``a.b._c``), or None."""
    parts = target.split(".")
    for k, part in enumerate(parts):
        if _is_private_name(part):
            return ".".join(parts[:k])
    return None


def _check_private(module, target, names, where):
    out = []
    owner = _private_module(target)
    if owner is not None and not (module.name == owner or module.name.startswith(owner + ".")):
        out.append(f"{where}: imports {target}, private to {owner} (rule: no import of another "
                   "module's private name; make it public or move the code)")
    for n in names:
        if _is_private_name(n):
            out.append(f"{where}: imports private name {n} from {target} (rule: no import of "
                       "another module's private name; make it public or move the code)")
    return out


def _check_layer(module, target, where):
    src_pkg, src = layer_of(module.name)
    dst_pkg, dst = layer_of(target)
    if src is None or dst is None or src_pkg == dst_pkg:
        return []
    if dst > src:
        return [f"{where}: {module.name} ({src_pkg}) imports {target} ({dst_pkg}), a higher layer "
                "(rule: imports point down the layers of docs/architecture.md)"]
    if dst == src:
        return [f"{where}: {module.name} ({src_pkg}) imports {target} ({dst_pkg}), a sibling layer "
                "(rule: siblings in docs/architecture.md do not import each other)"]
    return []


def _check_deferred(imp, target, heavy, where):
    if not imp.deferred:
        return []
    if target is None:
        top = imp.target.split(".")[0]
        allowed = top in DEFERRABLE_THIRD_PARTY
        what = f"third-party {top}"
    else:
        allowed = target in heavy
        what = f"{target} (imports neither moderngl nor Numba)"
    if not allowed:
        return [f"{where}: import of {what} inside a function (rule: imports inside functions only "
                "for moderngl/GL modules, Numba kernel modules and optional extras; move it to the top)"]
    if not imp.marked:
        return [f"{where}: deferred import of {imp.target} has no '{MARK} why' comment (rule: every "
                "import inside a function says why it is deferred)"]
    return []


def _check_gl(module, imp, where):
    if imp.target.split(".")[0] != "moderngl" or module.name.split(".")[0] != "slicer":
        return []
    pkg, _ = layer_of(module.name)
    if pkg in GL_LAYERS:
        return []
    return [f"{where}: {pkg} imports moderngl (rule: moderngl only in {', '.join(GL_LAYERS)})"]


def _cycles(modules):
    """Strongly connected components (size > 1, or a self-edge) of the module import graph.

    An edge from a package's ``__init__`` to its own submodules is a re-export and left out.
    """
    graph = {}
    for name, m in modules.items():
        edges = set()
        for i in m.imports:
            t = project_target(i.target, modules)
            if t is None or t == name:
                continue
            if m.is_package and t.startswith(name + "."):
                continue
            edges.add(t)
        graph[name] = edges
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def violations(root):
    """Every broken import rule of the tree under ``root``, one line each."""
    root = Path(root)
    modules = parse(root)
    heavy = heavy_modules(modules)
    out = []
    for name, m in sorted(modules.items()):
        for imp in m.imports:
            where = f"{_rel(m, root)}:{imp.line}"
            target = project_target(imp.target, modules)
            out += _check_gl(m, imp, where)
            if name.split(".")[0] in DEFERRED_RULE:
                out += _check_deferred(imp, target, heavy, where)
            if target is None:
                continue
            out += _check_private(m, imp.target if target == imp.target else target, imp.names, where)
            out += _check_layer(m, target, where)
        for line, owner, attr in m.private_attributes:
            if owner != name:
                out.append(f"{_rel(m, root)}:{line}: reads private name {attr} of {owner} (rule: no "
                           "use of another module's private name; make it public or move the code)")
    for name, m in sorted(modules.items()):
        for imp in m.imports:
            target = project_target(imp.target, modules)
            if target and modules[target].is_package and name.startswith(target + "."):
                out.append(f"{_rel(m, root)}:{imp.line}: {name} imports its own package {target}, whose "
                           "__init__ imports its modules (rule: no cycle between modules)")
    for comp in _cycles(modules):
        files = ", ".join(_rel(modules[c], root) for c in comp)
        out.append(f"{files}: import cycle {' -> '.join(comp)} (rule: no cycle between modules)")
    return out


if __name__ == "__main__":
    found = violations(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1])
    print("\n".join(found))
    print(f"{len(found)} violation(s)", file=sys.stderr)
