"""Reference shortest paths with scipy (test and benchmark helper, never shipped).

Builds the same graph as voice_anim.navigation.distance_field (octile costs scaled by the mean extra cost of the
two end cells, no corner cutting, height step / slope limits) as a scipy CSR matrix and runs
``scipy.sparse.csgraph.dijkstra`` from all goals at once.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

SQRT2 = math.sqrt(2.0)


def build_graph(free, heights=None, extra=None, cell_size=1.0, diagonal=True,
                corner_cutting=False, max_step=None, max_slope=None) -> csr_matrix:
    H, W = free.shape
    heights = np.zeros((H, W)) if heights is None else heights
    extra = np.zeros((H, W)) if extra is None else extra
    idx = np.arange(H * W).reshape(H, W)
    rows, cols, vals = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        if dx and dy and not diagonal:
            continue
        ys = np.arange(max(0, -dy), H - max(0, dy))
        xs = np.arange(0, W - dx)
        gy, gx = np.meshgrid(ys, xs, indexing="ij")
        qy, qx = gy + dy, gx + dx
        ok = free[gy, gx] & free[qy, qx]
        length = 1.0
        if dx and dy:
            length = SQRT2
            if not corner_cutting:
                ok &= free[gy, qx] & free[qy, gx]
        dh = np.abs(heights[qy, qx] - heights[gy, gx])
        if max_step is not None:
            ok &= dh <= max_step + 1e-12
        if max_slope is not None:
            ok &= dh <= max_slope * length * cell_size + 1e-12
        c = length * (1.0 + 0.5 * (extra[gy, gx] + extra[qy, qx]))
        a, b = idx[gy, gx][ok], idx[qy, qx][ok]
        rows += [a, b]
        cols += [b, a]
        vals += [c[ok], c[ok]]
    r = np.concatenate(rows) if rows else np.zeros(0, int)
    c = np.concatenate(cols) if cols else np.zeros(0, int)
    v = np.concatenate(vals) if vals else np.zeros(0)
    return csr_matrix((v, (r, c)), shape=(H * W, H * W))


def reference_distances(free, goals, **kw) -> np.ndarray:
    """(H, W) exact distances to the nearest goal (inf = unreachable); goals on blocked
    cells are ignored, as in DistanceField."""
    H, W = free.shape
    graph = build_graph(free, **kw)
    goals = [(int(x), int(y)) for x, y in goals if free[int(y), int(x)]]
    if not goals:
        return np.full((H, W), np.inf)
    src = [y * W + x for x, y in goals]
    d = dijkstra(graph, directed=True, indices=src, min_only=True)
    return d.reshape(H, W)
