"""Draw the layer picture of docs/architecture.md from the tree itself.

``python3 docs/make_layers.py`` writes ``docs/images/layers.png`` (one band per layer of
``tests/layer_rules.LAYERS``, bottom up, each package with its modules and their lines) and
prints the per-layer module counts and sizes as a Markdown table.
"""
from __future__ import annotations

import sys
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.layer_rules import LAYERS, find_modules, layer_of  # noqa: E402

JOBS = {
    "preint": "exact pre-integrated tables (Numba kernels), TFs, presets, the preint CLI",
    "slicer.numeric": "CPU numerics on node arrays: gradients, B-spline prefilter, unshear",
    "slicer.model": "Volume, Camera, option objects, Frame/FrameInfo, lighting, lazy arrays",
    "slicer.io": "readers (one registry), images, movies, annotations, test volumes",
    "slicer.planning": "GL-free frame plans: planes, proxy geometry, clipping, bricks",
    "slicer.reference": "the CPU ground truth (float64), from the model",
    "slicer.gl": "context, limits, shaders and variants, textures, passes, blending, streaming",
    "slicer.engine": "Renderer (plan + resources + passes), distributed rendering",
    "slicer.app": "command line, demo, viewer and panels, notebook widget",
    "slicer": "the stable API: slicer/__init__.py and the public-path aliases",
    "benchmarks": "benchmarks, fuzzing, reports",
}
FILL = ["#f3e5c8", "#e8ecd0", "#d9ead3", "#d0e0e3", "#cfe2f3", "#d9d2e9", "#ead1dc", "#f4cccc",
        "#fce5cd", "#eeeeee"]


def inventory():
    """``{package: [(module, lines), ...]}`` for every layer package (tests left out)."""
    out = {p: [] for row in LAYERS for p in row if p != "tests"}
    for name, module in sorted(find_modules(ROOT).items()):
        package, _ = layer_of(name)
        if package in out:
            lines = len(module.path.read_text().splitlines())
            short = name[len(package) + 1:] if name != package else "__init__"
            out[package].append((short or "__init__", lines))
    return out


def _font(size):
    for path in ("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                 "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf"):
        if Path(path).exists():
            return ImageFont.truetype(path, size)
    return ImageFont.load_default()


def _wrap(draw, text, font, width):
    lines, line = [], ""
    for word in text.split(" "):
        trial = f"{line} {word}".strip()
        if draw.textlength(trial, font=font) > width and line:
            lines.append(line)
            line = word
        else:
            line = trial
    return lines + [line]


def _cells(d, row, inv, width, pad, font):
    """Per package of a band: its wrapped module list, at the band's cell width."""
    cell = (width - pad * (len(row) + 1)) / len(row)
    names = {p: ", ".join(m for m, _ in inv[p] if m != "__init__") for p in row}
    return cell, {p: _wrap(d, names[p], font, cell - 16) for p in row}


def draw(inv, path):
    rows = [row for row in LAYERS if row != ("tests",)]
    width, pad = 1500, 10
    title, head, small = _font(22), _font(17), _font(13)
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    bands = [_cells(probe, row, inv, width, pad, small) for row in reversed(rows)]
    heights = [58 + 16 * max(len(lines) for lines in wrapped.values()) for _, wrapped in bands]
    image = Image.new("RGB", (width, 50 + sum(heights) + pad * len(rows)), "white")
    d = ImageDraw.Draw(image)
    d.text((pad, 12), "Layers: imports point down (siblings on one band do not import each other)",
           fill="black", font=title)
    y0 = 50
    for k, (row, (cell, wrapped), h) in enumerate(zip(reversed(rows), bands, heights)):
        for j, package in enumerate(row):
            x0 = pad + j * (cell + pad)
            d.rounded_rectangle((x0, y0, x0 + cell, y0 + h), 8,
                                fill=FILL[(len(rows) - 1 - k) % len(FILL)], outline="#555555")
            modules = inv[package]
            d.text((x0 + 8, y0 + 5), f"{package}   ({len(modules)} modules, "
                   f"{sum(n for _, n in modules)} lines)", fill="black", font=head)
            d.text((x0 + 8, y0 + 27), JOBS.get(package, ""), fill="#333333", font=small)
            for i, line in enumerate(wrapped[package]):
                d.text((x0 + 8, y0 + 47 + 16 * i), line, fill="#222222", font=small)
        y0 += h + pad
    image.save(path)


def table(inv):
    rows = ["| layer | modules | lines | largest module |", "|---|---|---|---|"]
    for row in LAYERS:
        for package in row:
            if package == "tests":
                continue
            modules = inv[package]
            big = max(modules, key=lambda m: m[1]) if modules else ("", 0)
            rows.append(f"| `{package}` | {len(modules)} | {sum(n for _, n in modules)} | "
                        f"`{big[0]}` ({big[1]}) |")
    return "\n".join(rows)


if __name__ == "__main__":
    inv = inventory()
    draw(inv, ROOT / "docs" / "images" / "layers.png")
    print(table(inv))
