"""An exact, incremental distance field on the navigation grid (the public scripting API).

``DistanceField`` holds, per grid point, the shortest-path distance to the nearest goal on the
8-connected grid, the distance-propagating system of Willms & Yang (2006) made exact and
incremental::

    from voice_anim.navigation import DistanceField, Grid
    grid = Grid(64, 64, cell_size=0.25)
    field = DistanceField(grid, [(60, 60)])
    grid.block_footprint(center=(8.0, 8.0), size=(2.0, 1.0), angle=0.3)
    field.update()                      # incremental: only the changed region is recomputed
    field.distance((3, 4)); field.path((3, 4)); field.next_cell((3, 4))

Costs (in cell units; multiply by ``cell_size`` for metres): a straight step costs 1, a
diagonal step sqrt(2), each multiplied by ``1 + (extra[a] + extra[b]) / 2`` (the mean extra
cost of its two end cells, so the graph stays undirected). A diagonal step needs both side
cells free unless ``corner_cutting`` is on (the GPPC rule). With ``max_step`` (metres) or
``max_slope`` (rise over run) an edge whose height difference exceeds the limit is
untraversable.

How it is computed. The relaxation ``d_i = min_j (c_ij + d_j)`` is done with whole-line sweeps:
along every row, column and both diagonals of a window, a segmented prefix minimum
(``np.minimum.accumulate`` of ``d - P`` with ``P`` the running edge cost) propagates a value
along a straight run in one numpy call, forwards and backwards; sweeps repeat until nothing
improves (a Bellman-Ford fixed point, hence exact). Updates are incremental in the spirit of
dynamic brushfire / D* Lite (Kalra, Ferguson & Stentz 2006; Lau, Sprunk & Burgard 2010):

* raise wave: cells whose shortest-path-tree parent edge got dearer (a new obstacle, a removed
  goal, a steeper edge) and all their tree descendants are invalidated (set to inf). The
  descendants are found by pointer jumping, restricted to the cells that an octile lower bound
  says could lie behind the change;
* lower wave: sweeps run only over the bounding window of the invalidated and changed cells,
  and the window grows only while values on its border still improve.

``field.stats`` counts what an update touched, so tests can assert it was not a full
recompute. Only numpy is used (no compiled dependencies).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import PlannerError
from .grid import SQRT2, Grid, octile

__all__ = ["DistanceField", "FieldStats"]

# The four undirected edge orientations (dx, dy); an edge is stored at its first cell.
ORIENTATIONS = ((1, 0), (0, 1), (1, 1), (1, -1))
# The eight step directions, straight first (ties in the parent choice prefer straight steps).
DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (1, -1), (-1, -1), (-1, 1))
_DIR_EDGE = (  # direction -> (orientation, stored at neighbour?)
    (0, False), (1, False), (0, True), (1, True), (2, False), (3, False), (2, True), (3, True))
_FWD = tuple(DIRECTIONS.index(o) for o in ORIENTATIONS)  # orientation -> its direction
_BWD = tuple(DIRECTIONS.index((-o[0], -o[1])) for o in ORIENTATIONS)  # and the reverse
_TOL = 1e-9


@dataclass
class FieldStats:
    """What the last :meth:`DistanceField.update` did (``total_*`` accumulate)."""

    full: bool = False  # the last update was a full recompute
    touched: int = 0  # cells inside the swept windows of the last update
    invalidated: int = 0  # cells the raise wave reset
    changed: int = 0  # cells whose distance changed
    sweeps: int = 0  # sweep iterations of the last update
    expansions: int = 0  # window growths of the last update
    updates: int = 0
    full_recomputes: int = 0
    total_touched: int = 0


def _as_cells(goals) -> np.ndarray:
    arr = np.asarray(goals if goals is not None else [], dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.shape[-1] != 2:
        raise PlannerError(f"goals must be (x, y) cells, got an array of shape {arr.shape}")
    return np.rint(arr).astype(np.int64)


def _check_costs(grid: Grid) -> None:
    """PlannerError unless every extra cell cost is a finite number >= 0 and every height is
    finite (a negative cost would make a shortest path undefined)."""
    cost = grid.cost
    if not (np.isfinite(cost).all() and (cost >= 0).all()):
        bad = np.argwhere(~(np.isfinite(cost) & (cost >= 0)))[0]
        raise PlannerError(f"grid cost at cell (x={bad[1]}, y={bad[0]}) is "
                           f"{cost[bad[0], bad[1]]}; extra costs must be finite and >= 0")
    if not np.isfinite(grid.heights).all():
        raise PlannerError("grid heights contain NaN or inf; heights must be finite metres")


class DistanceField:
    """Exact shortest-path distance from every grid point to the nearest goal.

    ``DistanceField(grid, goals, diagonal=True, corner_cutting=False, max_step=None,
    max_slope=None)``: ``goals`` is one (x, y) cell or a list of them; goals on blocked cells
    are ignored (a field with no usable goal is all ``inf``). ``max_step`` is in metres,
    ``max_slope`` is rise over run. Edit the grid, then call :meth:`update`.
    """

    def __init__(self, grid: Grid, goals, diagonal: bool = True, corner_cutting: bool = False,
                 max_step: float | None = None, max_slope: float | None = None):
        self.grid = grid
        self.diagonal = bool(diagonal)
        self.corner_cutting = bool(corner_cutting)
        self.max_step = max_step
        self.max_slope = max_slope
        self.stats = FieldStats()
        H, W = grid.height, grid.width
        self._shape = (H, W)
        # padded state: one blocked ring around the grid removes all bounds checks
        self._free = np.zeros((H + 2, W + 2), dtype=bool)
        self._h = np.zeros((H + 2, W + 2))
        self._e = np.zeros((H + 2, W + 2))
        self._d = np.full((H + 2, W + 2), np.inf)
        self._parent = np.full((H + 2, W + 2), -1, dtype=np.int8)
        self._cost = [np.full((H + 2, W + 2), np.inf) for _ in ORIENTATIONS]
        self._goal_mask = np.zeros((H + 2, W + 2), dtype=bool)  # requested goals
        self._skew_cache: dict = {}
        self._goals = self._check_goals(goals)
        self._goal_cells: set = set()
        self._goals_dirty = False
        self._full_recompute()

    # -- public queries ----------------------------------------------------------------------
    @property
    def distances(self) -> np.ndarray:
        """(height, width) view of the distances (cell units, inf = unreachable)."""
        return self._d[1:-1, 1:-1]

    @property
    def goals(self) -> np.ndarray:
        """(n, 2) array of the requested goal cells."""
        return self._goals.copy()

    def distance(self, cell) -> float:
        """Distance from cell (x, y) to the nearest goal in cell units (``math.inf`` if
        unreachable or blocked). Multiply by ``grid.cell_size`` for metres."""
        x, y = self._check_cell(cell)
        return float(self._d[y + 1, x + 1])

    def next_cell(self, cell) -> tuple[int, int] | None:
        """The next cell on a shortest path from ``cell``; None at a goal or if unreachable."""
        x, y = self._check_cell(cell)
        k = int(self._parent[y + 1, x + 1])
        if k < 0:
            return None
        dx, dy = DIRECTIONS[k]
        return (x + dx, y + dy)

    def path(self, cell) -> list[tuple[int, int]]:
        """8-connected list of cells from ``cell`` to the nearest goal (both included); empty
        when the cell is unreachable. Its length equals :meth:`distance` exactly."""
        x, y = self._check_cell(cell)
        if not math.isfinite(self._d[y + 1, x + 1]):
            return []
        out = [(x, y)]
        limit = self._shape[0] * self._shape[1]
        parent = self._parent
        while len(out) <= limit:
            k = int(parent[y + 1, x + 1])
            if k < 0:
                break
            dx, dy = DIRECTIONS[k]
            x, y = x + dx, y + dy
            out.append((x, y))
        return out

    def next_cells(self, xs: np.ndarray, ys: np.ndarray, steps: int = 1):
        """Vectorized: follow the parent pointers ``steps`` times from cells (xs, ys)."""
        xs = np.asarray(xs, dtype=np.int64).copy()
        ys = np.asarray(ys, dtype=np.int64).copy()
        dtab = np.array(DIRECTIONS + ((0, 0),), dtype=np.int64)
        for _ in range(steps):
            k = self._parent[ys + 1, xs + 1].astype(np.int64)
            step = dtab[k]  # k == -1 picks the (0, 0) row
            xs += step[:, 0]
            ys += step[:, 1]
        return xs, ys

    # -- changes -----------------------------------------------------------------------------
    def set_goals(self, goals) -> None:
        """Replace the goal cells (they may move); call :meth:`update` afterwards."""
        self._goals = self._check_goals(goals)
        self._goals_dirty = True

    def recompute(self) -> None:
        """Full recompute from scratch (the reference the incremental update must match)."""
        self._full_recompute()

    def update(self) -> FieldStats:
        """Bring the field up to date after grid or goal changes, incrementally.

        Returns :attr:`stats` (what the update touched). Raises PlannerError when the grid was
        resized since the field was built."""
        g = self.grid
        H, W = self._shape
        if (g.height, g.width) != self._shape:
            raise PlannerError("the grid was resized; build a new DistanceField")
        st = self.stats
        st.full = False
        st.touched = st.invalidated = st.changed = st.sweeps = st.expansions = 0
        st.updates += 1
        _check_costs(g)
        changed = self._changed_cells()
        any_cell = bool(changed.any())
        if not any_cell and not self._goals_dirty:
            return st
        ys, xs = np.nonzero(changed) if any_cell else (np.zeros(0, int), np.zeros(0, int))
        if len(ys) > 0.25 * H * W:
            self._full_recompute()
            return st
        # goal cells in padded (row, col) coordinates
        old_goals = self._goal_cells
        new_goals = {(int(y) + 1, int(x) + 1) for x, y in self._goals}
        self._goals_dirty = False
        d = self._d
        old_eff = [c for c in old_goals if self._free[c]]
        seeds = []
        cells_y = []
        cells_x = []
        if len(ys):
            self._take_cell_changes(ys + 1, xs + 1, seeds, cells_y, cells_x)
        # goals that went away (or got blocked) lose their zero: a raise wave from them
        removed = [c for c in old_eff if c not in new_goals or not self._free[c]]
        if removed:
            seeds.append(np.array(removed, dtype=np.int64))
        for c in old_goals:
            self._goal_mask[c] = False
        for c in new_goals:
            self._goal_mask[c] = True
        self._goal_cells = new_goals
        invalid = self._descendants(np.concatenate(seeds) if seeds else np.zeros((0, 2), int))
        st.invalidated = len(invalid)
        if len(invalid):
            cells_y.append(invalid[:, 0])
            cells_x.append(invalid[:, 1])
        eff = [c for c in new_goals if self._free[c] and d[c] != 0.0]
        if eff:  # new goals: a lower wave from them
            e = np.array(eff, dtype=np.int64)
            cells_y.append(e[:, 0])
            cells_x.append(e[:, 1])
        if cells_y:
            self._lower_wave(np.concatenate(cells_y), np.concatenate(cells_x), invalid, eff)
        return st

    def _changed_cells(self) -> np.ndarray:
        """(H, W) mask of the grid cells whose free flag, height or extra cost changed."""
        g = self.grid
        inner = (slice(1, -1), slice(1, -1))
        changed = self._free[inner] != g.free
        if not np.array_equal(self._h[inner], g.heights):
            changed |= self._h[inner] != g.heights
        if not np.array_equal(self._e[inner], g.cost):
            changed |= self._e[inner] != g.cost
        return changed

    def _take_cell_changes(self, ys, xs, seeds: list, cells_y: list, cells_x: list) -> None:
        """Copy the changed cells (padded rows ``ys``, columns ``xs``) from the grid and
        recompute their edge costs; appends the raise-wave seeds (cells whose parent edge got
        dearer, newly blocked cells) and the changed region's corners to the lists."""
        g = self.grid
        H, W = self._shape
        self._free[ys, xs] = g.free[ys - 1, xs - 1]
        self._h[ys, xs] = g.heights[ys - 1, xs - 1]
        self._e[ys, xs] = g.cost[ys - 1, xs - 1]
        ry0, ry1 = max(ys.min() - 2, 0), min(ys.max() + 3, H + 2)
        rx0, rx1 = max(xs.min() - 2, 0), min(xs.max() + 3, W + 2)
        old = [c[ry0:ry1, rx0:rx1].copy() for c in self._cost]
        self._edge_costs(ry0, ry1, rx0, rx1)
        par = self._parent
        for o, (dx, dy) in enumerate(ORIENTATIONS):
            iy, ix = np.nonzero(self._cost[o][ry0:ry1, rx0:rx1] > old[o])
            if len(iy) == 0:
                continue
            iy = iy + ry0
            ix = ix + rx0
            # the edge's first cell relies on it if its parent step runs along the edge;
            # the second cell if its parent step runs back along it
            a = par[iy, ix] == _FWD[o]
            seeds.append(np.stack([iy[a], ix[a]], 1))
            jy, jx = iy + dy, ix + dx
            b = par[jy, jx] == _BWD[o]
            seeds.append(np.stack([jy[b], jx[b]], 1))
        cells_y.append(np.array([ry0, ry1 - 1]))
        cells_x.append(np.array([rx0, rx1 - 1]))
        # newly blocked cells always lose their value
        nb = ~self._free[ys, xs]
        seeds.append(np.stack([ys[nb], xs[nb]], 1))

    def _lower_wave(self, allys: np.ndarray, allxs: np.ndarray, invalid: np.ndarray,
                    eff: list) -> None:
        """Reset the ``invalid`` cells, give the new goals ``eff`` their zero, and sweep the
        bounding window of the cells ``allys, allxs`` (grown while its border improves)."""
        if len(allys) == 0:
            return
        st = self.stats
        d = self._d
        H, W = self._shape
        win = [max(int(allys.min()) - 2, 0), min(int(allys.max()) + 3, H + 2),
               max(int(allxs.min()) - 2, 0), min(int(allxs.max()) + 3, W + 2)]
        y0, y1, x0, x1 = win
        before = d[y0:y1, x0:x1].copy()
        if len(invalid):
            d[invalid[:, 0], invalid[:, 1]] = np.inf
            self._parent[invalid[:, 0], invalid[:, 1]] = -1
        for c in eff:
            d[c] = 0.0
        before = self._relax_window(win, before)
        st.total_touched += st.touched
        y0, y1, x0, x1 = win
        # |now - before| is NaN where both are inf, so those do not count as changed
        with np.errstate(invalid="ignore"):
            st.changed = int(np.count_nonzero(np.abs(d[y0:y1, x0:x1] - before) > 1e-9))

    # -- internals ---------------------------------------------------------------------------
    def _check_goals(self, goals) -> np.ndarray:
        cells = _as_cells(goals)
        H, W = self._shape
        bad = (cells[:, 0] < 0) | (cells[:, 0] >= W) | (cells[:, 1] < 0) | (cells[:, 1] >= H)
        if bad.any():
            x, y = cells[np.argmax(bad)]
            raise PlannerError(f"goal cell ({x}, {y}) is outside the {W}x{H} grid; snap it "
                               "into the grid first (Grid.world_to_cell, then clip)")
        return cells

    def _check_cell(self, cell) -> tuple[int, int]:
        x, y = int(cell[0]), int(cell[1])
        H, W = self._shape
        if not (0 <= x < W and 0 <= y < H):
            raise PlannerError(f"cell ({x}, {y}) is outside the {W}x{H} grid")
        return x, y

    def _full_recompute(self) -> None:
        g = self.grid
        _check_costs(g)
        H, W = self._shape
        inner = (slice(1, -1), slice(1, -1))
        self._free[inner] = g.free
        self._h[1:-1, 1:-1] = g.heights
        self._h[0, :], self._h[-1, :] = self._h[1, :], self._h[-2, :]
        self._h[:, 0], self._h[:, -1] = self._h[:, 1], self._h[:, -2]
        self._e[inner] = g.cost
        self._edge_costs(0, H + 2, 0, W + 2)
        self._goal_mask[:] = False
        if len(self._goals):
            self._goal_mask[self._goals[:, 1] + 1, self._goals[:, 0] + 1] = True
        self._goal_cells = {(int(y) + 1, int(x) + 1) for x, y in self._goals}
        self._goals_dirty = False
        st = self.stats
        st.touched = st.invalidated = st.changed = st.sweeps = st.expansions = 0
        if not self._seed_open_field():
            self._d[:] = np.inf
            self._d[self._goal_mask & self._free] = 0.0
            self._relax_window([0, H + 2, 0, W + 2], None)
        st.full = True
        st.full_recomputes += 1
        st.total_touched += st.touched
        st.changed = int(np.isfinite(self._d).sum())

    def _seed_open_field(self) -> bool:
        """Full recompute shortcut for a grid without extra costs: start from the closed-form
        octile distance of the empty grid, keep every cell whose straight-then-diagonal chain
        to its goal is intact in the real grid (those values are exact: realizable, and a
        lower bound), and sweep only the rest, whose lines start dirty. Returns False when the
        shortcut does not apply."""
        free = self._free
        goals = [c for c in self._goal_cells if free[c]]
        # (height limits only remove edges, so the empty grid's distance stays a lower
        # bound; extra costs would make the kept chains dearer than it, hence the test)
        if not self.diagonal or not goals or len(goals) > 16 or self._e.any():
            return False
        Hp, Wp = free.shape
        ys = np.arange(Hp)[:, None]
        xs = np.arange(Wp)[None, :]
        best = np.full((Hp, Wp), np.inf)
        gy = np.zeros((Hp, Wp), dtype=np.int64)
        gx = np.zeros((Hp, Wp), dtype=np.int64)
        for cy, cx in goals:
            dist = octile(xs - cx, ys - cy)
            closer = dist < best
            best = np.where(closer, dist, best)
            gy = np.where(closer, cy, gy)
            gx = np.where(closer, cx, gx)
        # the canonical chain: one step towards the nearest goal (diagonal while both
        # offsets are nonzero), an optimal step of the empty grid
        sx = np.sign(gx - xs).astype(np.int64)
        sy = np.sign(gy - ys).astype(np.int64)
        code = np.full((3, 3), -1, dtype=np.int8)
        for k, (dx, dy) in enumerate(DIRECTIONS):
            code[dy + 1, dx + 1] = k
        par = code[sy + 1, sx + 1]  # -1 at goals
        # its first edge must exist in the real grid (free cells, no corner cut, terrain ok)
        ok = free & (par >= 0)
        for k, (dx, dy) in enumerate(DIRECTIONS):
            o, at_nb = _DIR_EDGE[k]
            sel = ok & (par == k)
            if not sel.any():
                continue
            py, px = np.nonzero(sel)
            c = self._cost[o][py + dy, px + dx] if at_nb else self._cost[o][py, px]
            bad = ~np.isfinite(c)
            ok[py[bad], px[bad]] = False
        is_goal = np.zeros((Hp, Wp), dtype=bool)
        for c in goals:
            is_goal[c] = True
        # a cell is exact if its whole chain is intact: pointer jumping over the chains
        N = Hp * Wp
        flat = np.arange(N)
        dtab = np.array(DIRECTIONS + ((0, 0),), dtype=np.int64)
        step = dtab[par.ravel().astype(np.int64)]
        nxt = flat + step[:, 1] * Wp + step[:, 0]
        good = (ok | is_goal).ravel()
        nxt[is_goal.ravel()] = flat[is_goal.ravel()]
        nxt[~good] = flat[~good]
        for _ in range(64):
            good &= good[nxt]
            jump = nxt[nxt]
            if np.array_equal(jump, nxt):
                break
            nxt = jump
        good = good.reshape(Hp, Wp) & free
        d = self._d
        d[:] = np.where(good, best, np.inf)
        bad = free & ~good
        if bad.any():
            by, bx = np.nonzero(bad)
            win = [max(int(by.min()) - 2, 0), min(int(by.max()) + 3, Hp),
                   max(int(bx.min()) - 2, 0), min(int(bx.max()) + 3, Wp)]
            y0, y1, x0, x1 = win
            self._sweep_to_fixpoint(y0, y1, x0, x1, dirty=bad[y0:y1, x0:x1])
            self.stats.touched += (y1 - y0) * (x1 - x0)
        # the same parent choice (straight steps first) as every other update, so raise waves
        # see the same tree whichever way the field was built
        self._parents(0, Hp, 0, Wp)
        return True

    def _edge_costs(self, y0: int, y1: int, x0: int, x1: int) -> None:
        """Recompute the stored edge costs of cells [y0:y1, x0:x1] (padded coordinates)."""
        Hp, Wp = self._free.shape
        cs = self.grid.cell_size
        free, h, e = self._free, self._h, self._e
        for o, (dx, dy) in enumerate(ORIENTATIONS):
            # the second cell must exist; the padded ring stays inf
            ya, yb = max(y0, max(0, -dy)), min(y1, Hp - max(0, dy))
            xa, xb = max(x0, 0), min(x1, Wp - dx)
            out = self._cost[o]
            if ya >= yb or xa >= xb:
                continue
            p = (slice(ya, yb), slice(xa, xb))
            q = (slice(ya + dy, yb + dy), slice(xa + dx, xb + dx))
            ok = free[p] & free[q]
            length = 1.0
            if dx and dy:
                length = SQRT2
                if not self.diagonal:
                    ok[:] = False
                elif not self.corner_cutting:
                    ok &= free[ya:yb, xa + dx:xb + dx] & free[ya + dy:yb + dy, xa:xb]
            if self.max_step is not None or self.max_slope is not None:
                dh = np.abs(h[q] - h[p])
                if self.max_step is not None:
                    ok &= dh <= self.max_step + 1e-12
                if self.max_slope is not None:
                    ok &= dh <= self.max_slope * length * cs + 1e-12
            c = length * (1.0 + 0.5 * (e[p] + e[q]))
            out[p] = np.where(ok, c, np.inf)

    def _descendants(self, seeds: np.ndarray) -> np.ndarray:
        """Seeds plus every cell whose shortest-path-tree chain passes through a seed.

        A descendant p of seed s has ``d[p] = d[s] + dist(s, p) >= dmin + octile(p - box)``
        (box = bounding box of the seeds), and so does every cell on its chain. Pointer jumping
        runs over the cells meeting that bound inside a window around the seeds; the window
        grows while a descendant sits on its border or a chain leaves it through a cell that
        still meets the bound (it might come back to a seed)."""
        if len(seeds) == 0:
            return seeds
        d = self._d
        sd = d[seeds[:, 0], seeds[:, 1]]
        fin = np.isfinite(sd)
        seeds = seeds[fin]
        if len(seeds) == 0:
            return seeds
        dmin = float(sd[fin].min())
        sy0, sy1 = int(seeds[:, 0].min()), int(seeds[:, 0].max())
        sx0, sx1 = int(seeds[:, 1].min()), int(seeds[:, 1].max())
        Hp, Wp = d.shape
        dtab = np.array(DIRECTIONS + ((0, 0),), dtype=np.int64)

        def bound(ys, xs):  # the octile lower bound of a descendant's distance
            ddy = np.maximum(np.maximum(sy0 - ys, ys - sy1), 0)
            ddx = np.maximum(np.maximum(sx0 - xs, xs - sx1), 0)
            return dmin + octile(ddx, ddy) - 1e-7

        reach = 16
        while True:
            y0, y1 = max(sy0 - reach, 0), min(sy1 + reach + 1, Hp)
            x0, x1 = max(sx0 - reach, 0), min(sx1 + reach + 1, Wp)
            D = d[y0:y1, x0:x1]
            lb = bound(np.arange(y0, y1)[:, None], np.arange(x0, x1)[None, :])
            cy, cx = np.nonzero((D >= lb) & np.isfinite(D))
            n = len(cy)
            cy += y0
            cx += x0
            index = np.full(D.shape, -1, dtype=np.int64)
            index[cy - y0, cx - x0] = np.arange(n)
            ROOT, EXIT = n, n + 1
            step = dtab[self._parent[cy, cx].astype(np.int64)]
            py, px = cy + step[:, 1], cx + step[:, 0]
            inside = (py >= y0) & (py < y1) & (px >= x0) & (px < x1)
            par = np.full(n, ROOT, dtype=np.int64)
            par[inside] = index[py[inside] - y0, px[inside] - x0]
            par[par < 0] = ROOT
            own_root = step[:, 0] == 0
            own_root &= step[:, 1] == 0
            par[own_root] = ROOT
            out = ~inside
            if out.any():  # a chain leaves the window: could it still reach a seed?
                oy, ox = py[out], px[out]
                oy = np.clip(oy, 0, Hp - 1)
                ox = np.clip(ox, 0, Wp - 1)
                maybe = d[oy, ox] >= bound(oy, ox)
                par[np.nonzero(out)[0][maybe]] = EXIT
            jump = np.concatenate([par, [ROOT, EXIT]])
            mark = np.zeros(n + 2, dtype=bool)
            mark[index[seeds[:, 0] - y0, seeds[:, 1] - x0]] = True
            for _ in range(64):
                mark |= mark[jump]
                nxt = jump[jump]
                if np.array_equal(nxt, jump):
                    break
                jump = nxt
            mark = mark[:n]
            whole = y0 == 0 and x0 == 0 and y1 == Hp and x1 == Wp
            if whole:
                break
            uncertain = (~mark & (jump[:n] == EXIT)).any()
            on_border = mark & (((cy == y0) & (y0 > 0)) | ((cy == y1 - 1) & (y1 < Hp))
                                | ((cx == x0) & (x0 > 0)) | ((cx == x1 - 1) & (x1 < Wp)))
            if not uncertain and not on_border.any():
                break
            reach *= 4
        return np.stack([cy[mark], cx[mark]], 1)

    def _lines(self, h: int, w: int):
        """Line layouts of an (h, w) window, cached by shape: for each orientation an
        (length, lines) array of window-flat cell indices (``h * w`` = padding) and the
        cell -> line map."""
        key = (h, w)
        got = self._skew_cache.get(key)
        if got is None:
            pad = h * w
            flat = np.arange(h * w).reshape(h, w)
            nc = w + h - 1
            i = np.arange(h)[:, None]
            j = np.arange(w)[None, :]
            layouts = [flat.T.copy(), flat.copy()]  # rows: along x per y; cols: along y per x
            for anti in (False, True):
                col = (i + j) if anti else (j - i + h - 1)
                B = np.full((h, nc), pad, dtype=np.int64)
                B[np.broadcast_to(i, (h, w)), col] = flat
                layouts.append(B)
            line_of = []
            for L in layouts:
                m = np.empty(pad + 1, dtype=np.int64)
                m[L.ravel()] = np.broadcast_to(np.arange(L.shape[1])[None, :], L.shape).ravel()
                line_of.append(m)
            got = (layouts, line_of)
            if len(self._skew_cache) > 32:
                self._skew_cache.clear()
            self._skew_cache[key] = got
        return got

    def _relax_window(self, win: list[int], before):
        """Sweep the window to a fixed point; grow it while its border still improves.

        ``before`` holds the window's values before the update (None for a full recompute);
        returns it grown to the final window, which ``win`` is updated to."""
        d = self._d
        Hp, Wp = d.shape
        st = self.stats
        while True:
            y0, y1, x0, x1 = win
            self._sweep_to_fixpoint(y0, y1, x0, x1)
            st.touched += (y1 - y0) * (x1 - x0)
            self._parents(max(y0 - 1, 0), min(y1 + 1, Hp), max(x0 - 1, 0), min(x1 + 1, Wp))
            if before is None:
                return None
            grow = max(8, (y1 - y0) // 2, (x1 - x0) // 2)
            new = list(win)
            tol = _TOL * (1.0 + np.where(np.isfinite(before), before, 0.0))
            imp = d[y0:y1, x0:x1] < before - tol
            if y0 > 0 and imp[0].any():
                new[0] = max(0, y0 - grow)
            if y1 < Hp and imp[-1].any():
                new[1] = min(Hp, y1 + grow)
            if x0 > 0 and imp[:, 0].any():
                new[2] = max(0, x0 - grow)
            if x1 < Wp and imp[:, -1].any():
                new[3] = min(Wp, x1 + grow)
            if new == win:
                return before
            st.expansions += 1
            # cells outside the old window are untouched: their current value is "before"
            grown = d[new[0]:new[1], new[2]:new[3]].copy()
            grown[y0 - new[0]:y1 - new[0], x0 - new[2]:x1 - new[2]] = before
            before = grown
            win[:] = new

    def _sweep_to_fixpoint(self, y0: int, y1: int, x0: int, x1: int, dirty=None) -> None:
        """Segmented line sweeps over the window until nothing improves. A line is swept
        again in an orientation only if one of its cells changed since its last sweep there
        (a sweep leaves its own lines at their fixed point)."""
        d = self._d
        D = d[y0:y1, x0:x1]
        h, w = D.shape
        if h * w == 0:
            return
        st = self.stats
        layouts, line_of = self._lines(h, w)
        pad = h * w
        Dw = np.empty(pad + 1)
        Dw[:pad] = D.ravel()
        Dw[pad] = np.inf
        orients = [0, 1, 2, 3] if self.diagonal else [0, 1]
        lines = []
        for o in orients:
            L = layouts[o]
            cw = np.empty(pad + 1)
            cw[:pad] = self._cost[o][y0:y1, x0:x1].ravel()
            cw[pad] = np.inf
            # the edge between consecutive positions k, k+1 is stored at the first cell,
            # except for the anti-diagonal layout, whose rows run the other way
            src = L[1:] if o == 3 else L[:-1]
            C = cw[src]
            C[(L[:-1] == pad) | (L[1:] == pad)] = np.inf
            lines.append(_LineCosts(C))
        start = np.ones(pad + 1, dtype=bool)
        if dirty is not None:  # only these cells can still improve
            start[:pad] = dirty.ravel()
        start[pad] = False
        dirty = [start.copy() for _ in orients]
        for _ in range(10 * (h + w) + 10):
            st.sweeps += 1
            any_dirty = False
            for k, o in enumerate(orients):
                cells = np.flatnonzero(dirty[k])
                if len(cells) == 0:
                    continue
                any_dirty = True
                L = layouts[o]
                lc = lines[k]
                nl = L.shape[1]
                flags = np.zeros(nl, dtype=bool)
                flags[line_of[o][cells]] = True
                dirty[k][:] = False
                dirty[k][pad] = False
                if flags.sum() > 0.6 * nl:
                    idx = L
                    imp = lc.relax_gather(Dw, idx, None)
                else:
                    sel = np.flatnonzero(flags)
                    idx = L[:, sel]
                    imp = lc.relax_gather(Dw, idx, sel)
                if imp is not None and len(imp):
                    for k2 in range(len(orients)):
                        if k2 != k:
                            dirty[k2][imp] = True
            if not any_dirty:
                break
        D[...] = Dw[:pad].reshape(h, w)

    def _parents(self, y0: int, y1: int, x0: int, x1: int) -> None:
        """Parent direction (argmin neighbour) of every cell in the window."""
        d = self._d
        Hp, Wp = d.shape
        # keep one cell away from the padded border so all neighbours exist
        y0, y1, x0, x1 = max(y0, 1), min(y1, Hp - 1), max(x0, 1), min(x1, Wp - 1)
        if y0 >= y1 or x0 >= x1:
            return
        best = np.full((y1 - y0, x1 - x0), np.inf)
        arg = np.full((y1 - y0, x1 - x0), -1, dtype=np.int8)
        for k, (dx, dy) in enumerate(DIRECTIONS):
            o, at_nb = _DIR_EDGE[k]
            if at_nb:
                c = self._cost[o][y0 + dy:y1 + dy, x0 + dx:x1 + dx]
            else:
                c = self._cost[o][y0:y1, x0:x1]
            cand = d[y0 + dy:y1 + dy, x0 + dx:x1 + dx] + c
            better = cand < best - 1e-12
            best = np.where(better, cand, best)
            arg = np.where(better, np.int8(k), arg)
        D = d[y0:y1, x0:x1]
        arg[~np.isfinite(D) | (D == 0)] = -1
        self._parent[y0:y1, x0:x1] = arg


class _LineCosts:
    """Precomputed prefix costs for relaxing lines along axis 0 of an (n, m) layout."""

    def __init__(self, C: np.ndarray):
        n1, m = C.shape
        valid = np.isfinite(C)
        seg = np.zeros((n1 + 1, m))
        np.cumsum(~valid, axis=0, out=seg[1:])
        P = np.zeros((n1 + 1, m))
        np.cumsum(np.where(valid, C, 0.0), axis=0, out=P[1:])
        self.seg = seg
        self.P = P
        self.Pmax = float(P[-1].max()) if P.size else 0.0
        self._big = None
        self._S = None

    def offsets(self, big: float) -> np.ndarray:
        """``seg * big + P``, cached for the last ``big`` (a power of two, rarely changing)."""
        if self._big != big:
            self._S = self.seg * big
            self._S += self.P
            self._big = big
        return self._S

    def relax_gather(self, Dw: np.ndarray, idx: np.ndarray, sel):
        """Relax the lines ``idx`` (window-flat indices, all lines if ``sel`` is None) of the
        flat window values ``Dw`` in place; returns the flat indices that improved."""
        D = Dw[idx]
        if D.shape[0] < 2:
            return None
        fin = np.isfinite(D)
        if not fin.any():
            return None
        dmax = float(D.max(where=fin, initial=0.0))
        big = 2.0 ** math.ceil(math.log2(2.0 * (dmax + self.Pmax) + 2.0))
        S = self.offsets(big)
        if sel is not None:
            S = S[:, sel]
        better, F = _relax(D, S, dmax + self.Pmax + 1.0)
        if better is None:
            return None
        imp = idx[better]
        Dw[imp] = F[better]
        return imp


def _relax(D: np.ndarray, S: np.ndarray, limit: float):
    """One forward and one backward segmented sweep along axis 0.

    Within a segment (a run of traversable edges) the best value reachable from behind is
    ``min_j<=i (D[j] + P[i] - P[j])``: a prefix minimum of ``D - P``. Segments are kept apart
    by offsetting each by a multiple of BIG (more than any value): ``S = seg * BIG + P``, so
    one ``np.minimum.accumulate`` call handles every line and segment at once. Values above
    ``limit`` were carried across a segment break and are not real paths. Returns
    (improved mask, new values) or (None, None).
    """
    F = D - S
    np.minimum.accumulate(F, axis=0, out=F)
    F += S
    Bk = D + S
    Bk = np.minimum.accumulate(Bk[::-1], axis=0)[::-1]
    Bk -= S
    np.minimum(F, Bk, out=F)
    # improve by more than a relative 1e-9 (inf * (1 - tol) stays inf, no NaN)
    better = F < D * (1.0 - _TOL) - _TOL
    better &= F <= limit
    if not better.any():
        return None, None
    return better, F
