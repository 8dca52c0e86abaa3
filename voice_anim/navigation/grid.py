"""The navigation grid: free cells, ground heights and extra cost per grid point.

``Grid(width, height, cell_size, origin)`` is what :class:`~.distance_field.DistanceField`
plans on. Cells are addressed as (x, y); a boolean mask ``mask[y, x]`` sets them free or
blocked, ``block_footprint`` blocks the grid points inside a rotated box, and ``clearance``
gives the safety border around blocked cells for a character radius::

    from voice_anim.navigation.grid import Grid
    grid = Grid(64, 64, cell_size=0.25, origin=(-8.0, -8.0))
    grid.block_footprint(center=(2.0, 1.0), size=(3.0, 1.0), angle=0.3)
    border = grid.clearance(0.5)
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import PlannerError
from ..limits import MAX_CLEARANCE_RADIUS, MAX_GRID_CELLS, check

__all__ = ["Grid", "octile", "SQRT2"]

SQRT2 = math.sqrt(2.0)


def octile(dx, dy):
    """Octile distance (1 straight, sqrt 2 diagonal) for offsets ``dx``, ``dy`` (arrays ok)."""
    ax, ay = np.abs(dx), np.abs(dy)
    return np.maximum(ax, ay) + (SQRT2 - 1.0) * np.minimum(ax, ay)


class Grid:
    """Free mask, ground heights and extra cost per grid point.

    ``Grid(width, height, cell_size=1.0, origin=(0.0, 0.0))``: grid point (x, y) sits at world
    ``origin + (x, y) * cell_size`` (Blender X, Y, metres). Rows are y and columns are x, so the
    point (x, y) is ``free[y, x]``. A new grid is all free, with height 0 and extra cost 0.

    Attributes (numpy arrays of shape (height, width), edit freely; fields notice on update()):

    * ``free``: bool, True = walkable.
    * ``heights``: float, ground height in metres.
    * ``cost``: float >= 0, extra cost of stepping on the cell (see the module docstring).
    """

    def __init__(self, width: int, height: int, cell_size: float = 1.0,
                 origin: tuple[float, float] = (0.0, 0.0)):
        width, height = int(width), int(height)
        if width < 1 or height < 1:
            raise PlannerError(f"Grid size {width}x{height} is empty: width and height must be "
                               "at least 1 (check the grid extent and cell size settings)")
        check("Grid cells (width x height)", width * height, MAX_GRID_CELLS, PlannerError,
              hint="use a coarser cell_size")
        if not cell_size > 0 or not math.isfinite(cell_size):
            raise PlannerError(f"Grid cell_size {cell_size} must be positive")
        if not all(math.isfinite(float(c)) for c in origin):
            raise PlannerError(f"Grid origin {tuple(origin)} must be finite")
        self.width = width
        self.height = height
        self.cell_size = float(cell_size)
        self.origin = (float(origin[0]), float(origin[1]))
        self.free = np.ones((height, width), dtype=bool)
        self.heights = np.zeros((height, width), dtype=np.float64)
        self.cost = np.zeros((height, width), dtype=np.float64)

    # -- editing -----------------------------------------------------------------------------
    def set_free(self, mask, x0: int = 0, y0: int = 0) -> None:
        """Write the boolean sub-rectangle ``mask`` (True = free, shape (rows, cols)) with its
        first column at ``x0`` and first row at ``y0``; parts outside the grid are clipped."""
        mask = np.asarray(mask, dtype=bool)
        if mask.ndim != 2:
            raise PlannerError(f"set_free: mask must be 2-D (rows, cols), got shape {mask.shape}")
        h, w = mask.shape
        gx0, gy0 = max(0, x0), max(0, y0)
        gx1, gy1 = min(self.width, x0 + w), min(self.height, y0 + h)
        if gx1 <= gx0 or gy1 <= gy0:
            return
        self.free[gy0:gy1, gx0:gx1] = mask[gy0 - y0:gy1 - y0, gx0 - x0:gx1 - x0]

    def footprint_cells(self, center, size, angle: float = 0.0, margin: float = 0.0) -> np.ndarray:
        """Grid points inside a rotated box (world units), grown by ``margin`` metres with
        rounded corners. Returns an (n, 2) int array of (x, y) cells, clipped to the grid."""
        cx, cy = float(center[0]), float(center[1])
        hx, hy = 0.5 * abs(float(size[0])), 0.5 * abs(float(size[1]))
        c, s = math.cos(angle), math.sin(angle)
        reach = math.hypot(hx, hy) + margin
        cs, (ox, oy) = self.cell_size, self.origin
        x0 = max(0, int(math.floor((cx - reach - ox) / cs)))
        x1 = min(self.width - 1, int(math.ceil((cx + reach - ox) / cs)))
        y0 = max(0, int(math.floor((cy - reach - oy) / cs)))
        y1 = min(self.height - 1, int(math.ceil((cy + reach - oy) / cs)))
        if x1 < x0 or y1 < y0:
            return np.zeros((0, 2), dtype=np.int64)
        xs = np.arange(x0, x1 + 1)
        ys = np.arange(y0, y1 + 1)
        gx, gy = np.meshgrid(xs, ys)
        px = ox + gx * cs - cx
        py = oy + gy * cs - cy
        # box frame coordinates; the tiny epsilon keeps points exactly on an edge "inside"
        u = np.abs(c * px + s * py) - hx
        v = np.abs(-s * px + c * py) - hy
        eps = 1e-9 * max(1.0, cs)
        if margin > 0:
            outside = np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))
            inside = outside <= margin + eps
        else:
            inside = (u <= eps) & (v <= eps)
        return np.stack([gx[inside], gy[inside]], axis=1).astype(np.int64)

    def block_footprint(self, center, size, angle: float = 0.0) -> np.ndarray:
        """Block exactly the grid points inside the rotated box (``center``, ``size`` in world
        units, ``angle`` in radians). Returns the (n, 2) array of (x, y) cells it covers (a box
        between grid points covers none; a box larger than the grid covers the whole grid)."""
        cells = self.footprint_cells(center, size, angle)
        self.free[cells[:, 1], cells[:, 0]] = False
        return cells

    def clearance(self, radius: float) -> np.ndarray:
        """The safety border L: free cells within ``radius`` (world units) of a blocked cell,
        as an (height, width) bool mask. ``radius`` above MAX_CLEARANCE_RADIUS (or NaN):
        PlannerError; the work is bounded by the grid size whatever the radius."""
        radius = float(check("clearance radius (m)", radius, MAX_CLEARANCE_RADIUS, PlannerError))
        rc = min(radius / self.cell_size, float(self.width + self.height))
        r = int(math.floor(rc + 1e-9))
        blocked = ~self.free
        out = np.zeros_like(blocked)
        if r <= 0 or not blocked.any():
            return out
        H, W = blocked.shape
        if rc * rc >= (H - 1) ** 2 + (W - 1) ** 2:  # the disc covers the grid from anywhere
            return self.free.copy()
        # a disc is a stack of horizontal runs: dilate each row by the run's half-width with a
        # prefix count, then shift it by the run's row offset
        count = np.zeros((H, W + 1), dtype=np.int32)
        np.cumsum(blocked, axis=1, out=count[:, 1:])
        xs = np.arange(W)
        for dy in range(-r, r + 1):
            half = int(math.floor(math.sqrt(max(rc * rc - dy * dy, 0.0)) + 1e-9))
            lo = np.clip(xs - half, 0, W)
            hi = np.clip(xs + half + 1, 0, W)
            row_hit = (count[:, hi] - count[:, lo]) > 0  # any blocked within +-half in the row
            # out[y] |= row_hit[y + dy]
            ys, ye = max(0, -dy), min(H, H - dy)
            if ys < ye:
                out[ys:ye] |= row_hit[ys + dy:ye + dy]
        return out & self.free

    # -- coordinates -------------------------------------------------------------------------
    def world_to_cell(self, xy) -> tuple[int, int]:
        """Nearest grid point (x, y) of a world point; may lie outside the grid."""
        return (int(round((float(xy[0]) - self.origin[0]) / self.cell_size)),
                int(round((float(xy[1]) - self.origin[1]) / self.cell_size)))

    def world_to_cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized :meth:`world_to_cell` for an (n, 2) array, clipped into the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        cx = np.rint((xy[..., 0] - self.origin[0]) / self.cell_size).astype(np.int64)
        cy = np.rint((xy[..., 1] - self.origin[1]) / self.cell_size).astype(np.int64)
        return np.clip(cx, 0, self.width - 1), np.clip(cy, 0, self.height - 1)

    def cell_to_world(self, cell) -> tuple[float, float]:
        """World position of grid point (x, y)."""
        return (self.origin[0] + cell[0] * self.cell_size,
                self.origin[1] + cell[1] * self.cell_size)

    def in_bounds(self, cell) -> bool:
        """True when grid point (x, y) lies inside the grid."""
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid points in world units."""
        ox, oy = self.origin
        return (ox, oy, ox + (self.width - 1) * self.cell_size,
                oy + (self.height - 1) * self.cell_size)

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear ground height at world points (n, 2) (clamped to the grid)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        fx = np.clip((xy[:, 0] - self.origin[0]) / self.cell_size, 0, self.width - 1)
        fy = np.clip((xy[:, 1] - self.origin[1]) / self.cell_size, 0, self.height - 1)
        x0 = np.minimum(np.floor(fx).astype(np.int64), max(self.width - 2, 0))
        y0 = np.minimum(np.floor(fy).astype(np.int64), max(self.height - 2, 0))
        x1 = np.minimum(x0 + 1, self.width - 1)
        y1 = np.minimum(y0 + 1, self.height - 1)
        tx, ty = fx - x0, fy - y0
        h = self.heights
        return ((h[y0, x0] * (1 - tx) + h[y0, x1] * tx) * (1 - ty)
                + (h[y1, x0] * (1 - tx) + h[y1, x1] * tx) * ty)
