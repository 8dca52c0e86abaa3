"""Steering: the constraints between characters and against the grid, on plain numpy arrays.

Every function takes positions as (n, 2) arrays of world x, y (metres) and returns new arrays
(or edits the arrays it is documented to edit); none keeps state. :class:`~.simulation.Simulation`
calls them once per sub-step:

* :func:`close_pairs` finds the pairs of characters near enough to interact;
* :func:`avoid` bends each walking character's direction: keep right of whoever is ahead,
  slow down behind a higher-priority one;
* :func:`keep_on_grid` keeps moves on free cells and within the height-step limits;
* :func:`no_overlap` is the hard constraint: of two characters that would overlap, the one
  that walked into the other stays where it was;
* :func:`step_aside_directions` picks where a character backing off after a deadlock goes.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .grid import Grid

__all__ = ["Pairs", "close_pairs", "priorities", "unit_directions", "sensing_range", "avoid",
           "keep_on_grid", "visible", "no_overlap", "step_aside_directions"]

# (a, b, pos[b] - pos[a], distance) for pairs a < b
Pairs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

# Local avoidance: how strongly the push away from and to the right of the characters ahead
# bends the walking direction, and the gap below which one slows behind a higher priority.
AVOID_GAIN = 1.5
YIELD_GAP = 0.4  # metres between the discs


def close_pairs(pos: np.ndarray, reach: float, triu: tuple[np.ndarray, np.ndarray]) -> Pairs:
    """Pairs (a < b) of characters closer than ``reach`` metres.

    ``triu`` is ``np.triu_indices(len(pos), 1)`` (the caller caches it). Returns the index
    arrays ``a``, ``b``, the offsets ``pos[b] - pos[a]`` (k, 2) and the distances (k,).
    Testing the x and y offsets first keeps the distance work small for spread-out crowds."""
    n = len(pos)
    if n < 2:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros((0, 2)), np.zeros(0)
    iu, ju = triu
    rel = pos[ju] - pos[iu]
    close = (np.abs(rel[:, 0]) < reach) & (np.abs(rel[:, 1]) < reach)
    iu, ju, rel = iu[close], ju[close], rel[close]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    keep = dist < reach
    return iu[keep], ju[keep], rel[keep], dist[keep]


def priorities(side_left: np.ndarray, yield_left: np.ndarray) -> np.ndarray:
    """Priority value per character (lower goes first): its index, plus ``n`` while it
    side-steps or backs off after a deadlock (so it gives way to everyone)."""
    n = len(side_left)
    return np.arange(n, dtype=np.float64) + n * ((side_left > 0) | (yield_left > 0))


def unit_directions(desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors of the (n, 2) ``desired`` moves and a mask of the rows that have one
    (rows shorter than 1e-9 stay zero)."""
    norm = np.hypot(desired[:, 0], desired[:, 1])
    has_dir = norm > 1e-9
    u = np.zeros((len(desired), 2))
    u[has_dir] = desired[has_dir] / norm[has_dir, None]
    return u, has_dir


def sensing_range(radius: float) -> float:
    """Centre distance (metres) within which a character ahead bends one's direction."""
    return 2.0 * radius + 1.0


def avoid(u: np.ndarray, has_dir: np.ndarray, want: np.ndarray, priority: np.ndarray,
          radius: float, pairs: Pairs) -> np.ndarray:
    """Local avoidance between walking characters (``want`` > 0 m/s).

    For everyone within :func:`sensing_range` ahead, the direction ``u`` (edited in place)
    turns away from them and to the right, weighted by closeness; a character closer than
    ``YIELD_GAP`` behind a higher-priority one slows down. Returns the new wanted speeds."""
    n = len(u)
    sense = sensing_range(radius)
    pa, pb, prel, pdist = pairs
    if not (len(pa) and (want > 0).any()):
        return want
    # directed pairs src -> dst, rel = pos[dst] - pos[src]
    src = np.concatenate([pa, pb])
    dst = np.concatenate([pb, pa])
    rel = np.concatenate([prel, -prel])
    dist = np.concatenate([pdist, pdist])
    ahead = (rel[:, 0] * u[src, 0] + rel[:, 1] * u[src, 1]) > 0.0
    near = (dist < sense) & ahead & (want[src] > 0)
    if not near.any():
        return want
    src, dst, rel, dist = src[near], dst[near], rel[near], dist[near]
    w = (sense - dist) / sense
    k = w / np.maximum(dist, 1e-9)
    wsum = np.bincount(src, weights=w, minlength=n)
    away = -np.stack([np.bincount(src, weights=k * rel[:, 0], minlength=n),
                      np.bincount(src, weights=k * rel[:, 1], minlength=n)], 1)
    right = np.stack([u[:, 1], -u[:, 0]], 1) * wsum[:, None]
    v = u + AVOID_GAIN * (0.5 * away + 0.5 * right)
    vn = np.hypot(v[:, 0], v[:, 1])
    ok = (vn > 1e-9) & has_dir
    u[ok] = v[ok] / vn[ok, None]
    yl = (priority[dst] < priority[src]) & (dist < 2 * radius + YIELD_GAP)
    if yl.any():
        gap = np.ones(n)
        np.minimum.at(gap, src[yl], np.clip((dist[yl] - 2 * radius) / YIELD_GAP, 0.0, 1.0))
        want = want * gap
    return want


def keep_on_grid(plan: Grid, max_step: float, max_slope: float, old: np.ndarray,
                 new: np.ndarray, free_here: np.ndarray) -> np.ndarray:
    """Moves ``old`` -> ``new`` (n, 2) kept on free cells of ``plan``, inside the grid and
    within the height step (metres) and slope (rise over run) limits; a blocked move slides
    along x or y, else stays. Characters with ``free_here`` False (inside an obstacle or its
    border) may cross blocked cells on their way out. Returns the new positions."""
    x0, y0, x1, y1 = plan.extent
    new = np.stack([np.clip(new[:, 0], x0, x1), np.clip(new[:, 1], y0, y1)], 1)
    ocx, ocy = plan.world_to_cells(old)
    h_old = plan.heights[ocy, ocx]

    def ok(p):
        cx, cy = plan.world_to_cells(p)
        good = plan.free[cy, cx] | ~free_here
        dh = np.abs(plan.heights[cy, cx] - h_old)
        run = np.hypot(cx - ocx, cy - ocy) * plan.cell_size
        same = (cx == ocx) & (cy == ocy)
        terrain = same | ((dh <= max_step + 1e-9)
                          & (dh <= max_slope * np.maximum(run, 1e-9) + 1e-9))
        return good & terrain

    good = ok(new)
    if good.all():
        return new
    out = np.where(good[:, None], new, old)
    bad = ~good
    slide_x = np.stack([new[:, 0], old[:, 1]], 1)
    gx = bad & ok(slide_x)
    out[gx] = slide_x[gx]
    bad &= ~gx
    slide_y = np.stack([old[:, 0], new[:, 1]], 1)
    gy = bad & ok(slide_y)
    out[gy] = slide_y[gy]
    return out


def visible(plan: Grid, flat_ground: bool, max_step: float, max_slope: float,
            p0: np.ndarray, p1: np.ndarray, samples: int) -> np.ndarray:
    """Which straight segments ``p0[k] -> p1[k]`` ((m, 2) each) stay on free cells of
    ``plan`` and cross no height step or slope the planner treats as a wall, tested at
    ``samples`` points each. Returns an (m,) bool array."""
    t = np.linspace(0.0, 1.0, samples)[None, :, None]
    pts = p0[:, None, :] + t * (p1 - p0)[:, None, :]
    cx, cy = plan.world_to_cells(pts.reshape(-1, 2))
    ok = plan.free[cy, cx].reshape(len(p0), samples).all(axis=1)
    if flat_ground:
        return ok
    h = plan.heights[cy, cx].reshape(len(p0), samples)
    dh = np.abs(np.diff(h, axis=1))
    if dh.size and dh.max() > 0:
        cx = cx.reshape(len(p0), samples)
        cy = cy.reshape(len(p0), samples)
        run = np.hypot(np.diff(cx, axis=1), np.diff(cy, axis=1)) * plan.cell_size
        ok &= ((dh <= max_step + 1e-9)
               & (dh <= max_slope * np.maximum(run, plan.cell_size) + 1e-9)).all(1)
    return ok


def no_overlap(old: np.ndarray, new: np.ndarray, priority: np.ndarray, iu: np.ndarray,
               ju: np.ndarray, radius: float,
               extent: tuple[float, float, float, float]) -> np.ndarray:
    """Hard constraint: no two discs of ``radius`` overlap after the step ``old`` -> ``new``.

    Of each overlapping pair the lower-priority mover goes back to where it was (the old
    positions never overlap). ``iu, ju`` are all pairs that can touch after this step (from
    :func:`close_pairs`). Pairs that overlapped before the step (a character added on top of
    another) are pushed apart symmetrically, clipped to ``extent`` (xmin, ymin, xmax, ymax).
    Returns the new positions (a copy; ``new`` is not edited)."""
    n = len(new)
    if n < 2 or len(iu) == 0:
        return new
    lim2 = (2.0 * radius) ** 2 - 1e-9
    new = new.copy()
    for _ in range(n + 1):
        dx = new[iu, 0] - new[ju, 0]
        dy = new[iu, 1] - new[ju, 1]
        hit = dx * dx + dy * dy < lim2
        if not hit.any():
            return new
        a, b = iu[hit], ju[hit]
        moved = np.any(new != old, axis=1)
        # whoever walks into the other goes back: if only a's move (against b's old spot)
        # makes the overlap, a is the culprit, and the same for b; otherwise the
        # lower-priority (larger value) one yields, unless it did not move
        a_bad = ((new[a, 0] - old[b, 0]) ** 2 + (new[a, 1] - old[b, 1]) ** 2) < lim2
        b_bad = ((old[a, 0] - new[b, 0]) ** 2 + (old[a, 1] - new[b, 1]) ** 2) < lim2
        victim = np.where(priority[a] > priority[b], a, b)
        victim = np.where(a_bad & ~b_bad, a, np.where(b_bad & ~a_bad, b, victim))
        other = np.where(victim == a, b, a)
        victim = np.where(moved[victim], victim, other)
        if not moved[victim].any():
            break  # only pairs that already overlapped before the step remain
        new[victim] = old[victim]
    return _push_apart(new, iu, ju, radius, lim2, extent)


def _push_apart(new, iu, ju, radius, lim2, extent):
    """Pairs still overlapping each move half the missing distance apart (edits ``new``)."""
    dx = new[iu, 0] - new[ju, 0]
    dy = new[iu, 1] - new[ju, 1]
    d = np.hypot(dx, dy)
    hit = d * d < lim2
    if hit.any():
        need = 2.0 * radius - d[hit] + 1e-6
        ux = np.where(d[hit] > 1e-9, dx[hit] / np.maximum(d[hit], 1e-9), 1.0)
        uy = np.where(d[hit] > 1e-9, dy[hit] / np.maximum(d[hit], 1e-9), 0.0)
        np.add.at(new[:, 0], iu[hit], 0.5 * need * ux)
        np.add.at(new[:, 1], iu[hit], 0.5 * need * uy)
        np.add.at(new[:, 0], ju[hit], -0.5 * need * ux)
        np.add.at(new[:, 1], ju[hit], -0.5 * need * uy)
        x0, y0, x1, y1 = extent
        new[:, 0] = np.clip(new[:, 0], x0, x1)
        new[:, 1] = np.clip(new[:, 1], y0, y1)
    return new


# Backing off: directions tried, in degrees off straight away from the other character
# (out of its line first, each character to its preferred side first).
STEP_ASIDE_DEGREES = (90, -90, 75, -75, 60, -60, 45, -45, 30, -30, 15, -15, 0)


def step_aside_directions(pos: np.ndarray, idx: np.ndarray, away: np.ndarray,
                          side_sign: np.ndarray, radius: float, plan: Grid,
                          is_visible: Callable[[np.ndarray, np.ndarray, int], np.ndarray]
                          ) -> np.ndarray:
    """Where the yielding characters ``idx`` go: out of the other one's line if there is
    room, else straight away.

    ``away`` (len(idx), 2) are unit vectors away from the character each lets pass;
    ``side_sign`` (n,) +-1 picks each one's preferred side; ``is_visible(p0, p1, samples)``
    tests straight segments (:func:`visible`). Far probes come first (real room), then short
    ones (tight corridors); a probe must stay in the grid, be visible and not land on anyone
    else. Returns (len(idx), 2) unit directions, rows of NaN where nothing is free."""
    degs = np.radians(STEP_ASIDE_DEGREES)
    out = np.full((len(idx), 2), np.nan)
    todo = np.ones(len(idx), dtype=bool)
    x0, y0, x1, y1 = plan.extent
    for reach in (2.0 * radius + 0.3, 1.5 * plan.cell_size):
        a = degs[None, :] * side_sign[idx][:, None]  # (k, m)
        dx = away[:, 0, None] * np.cos(a) - away[:, 1, None] * np.sin(a)
        dy = away[:, 0, None] * np.sin(a) + away[:, 1, None] * np.cos(a)
        p0 = np.repeat(pos[idx], len(degs), axis=0)
        p1 = p0 + reach * np.stack([dx.ravel(), dy.ravel()], 1)
        ok = ((p1[:, 0] >= x0) & (p1[:, 0] <= x1) & (p1[:, 1] >= y0) & (p1[:, 1] <= y1))
        ok &= is_visible(p0, p1, 9)
        # the probe must not land on anyone else (only characters nearby can be hit)
        rel = pos[None, :, :] - pos[idx][:, None, :]
        near = (np.abs(rel[..., 0]) < reach + 2.0 * radius) & (
            np.abs(rel[..., 1]) < reach + 2.0 * radius)
        near[np.arange(len(idx)), idx] = False
        cols = np.nonzero(near.any(axis=0))[0]
        if len(cols):
            dd = np.hypot(p1[:, None, 0] - pos[None, cols, 0],
                          p1[:, None, 1] - pos[None, cols, 1])
            dd[np.repeat(idx, len(degs))[:, None] == cols[None, :]] = np.inf
            ok &= (dd >= 2.0 * radius).all(axis=1)
        ok = ok.reshape(len(idx), len(degs)) & todo[:, None]
        has = ok.any(axis=1)
        first = np.argmax(ok, axis=1)
        rows = np.nonzero(has)[0]
        out[rows, 0] = dx[rows, first[rows]]
        out[rows, 1] = dy[rows, first[rows]]
        todo &= ~has
        if not todo.any():
            break
    return out
