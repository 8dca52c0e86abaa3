"""Pictures for the README that do not need Blender: ``./run python scripts/docs_images.py``.

``docs/distance_field.png``: a distance field of the planner before and after an obstacle
appears, with the path from one cell, and the cells the incremental update touched.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from voice_anim.navigation import DistanceField, Grid

ROOT = Path(__file__).resolve().parent.parent


def _panel(field: DistanceField, grid: Grid, path, title: str, changed=None, scale=5) -> Image.Image:
    h, w = grid.height, grid.width
    d = np.array([[field.distance((x, y)) for x in range(w)] for y in range(h)])
    finite = np.isfinite(d)
    t = np.where(finite, d / max(1.0, d[finite].max()), 1.0)
    rgb = np.stack([40 + 200 * t, 60 + 150 * (1 - t), 200 - 150 * t], axis=-1)
    free = grid.free if hasattr(grid, "free") else grid.mask
    rgb[~free] = (40, 40, 40)
    if changed is not None:
        rgb[changed & free] = rgb[changed & free] * 0.5 + np.array([255, 255, 255]) * 0.5
    img = Image.fromarray(np.flipud(rgb).astype(np.uint8), "RGB").resize((w * scale, h * scale), Image.NEAREST)
    draw = ImageDraw.Draw(img)
    pts = [((x + 0.5) * scale, (h - y - 0.5) * scale) for x, y in path]
    if len(pts) > 1:
        draw.line(pts, fill=(255, 255, 255), width=2)
    draw.text((6, 4), title, fill=(255, 255, 255))
    return img


def distance_field_picture(out: Path) -> Path:
    grid = Grid(96, 64, cell_size=0.25)
    wall = np.zeros((40, 3), bool)
    grid.set_free(wall, 30, 0)
    grid.set_free(np.zeros((3, 30), bool), 55, 40)
    goal = (85, 50)
    start = (8, 10)
    field = DistanceField(grid, [goal])
    field.update()
    before_d = np.array([[field.distance((x, y)) for x in range(grid.width)] for y in range(grid.height)])
    before = _panel(field, grid, field.path(start), "before: distance to the goal, and the path")
    grid.block_footprint(center=(4.0, 5.0), size=(4.0, 1.0), angle=-0.5)
    stats = field.update()
    after_d = np.array([[field.distance((x, y)) for x in range(grid.width)] for y in range(grid.height)])
    changed = ~np.isclose(before_d, after_d, equal_nan=True)
    touched = getattr(stats, "touched", int(changed.sum()))
    after = _panel(field, grid, field.path(start),
                   f"an obstacle appears: incremental update touched {touched} of {grid.width * grid.height} cells "
                   f"(light: changed)", changed=changed)
    sheet = Image.new("RGB", (before.width * 2 + 10, before.height), (255, 255, 255))
    sheet.paste(before, (0, 0))
    sheet.paste(after, (before.width + 10, 0))
    sheet.save(out)
    return out


def main() -> int:
    (ROOT / "docs").mkdir(exist_ok=True)
    print(distance_field_picture(ROOT / "docs" / "distance_field.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
