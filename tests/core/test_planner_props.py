"""Property tests: after any random sequence of changes the incremental DistanceField equals
scipy.sparse.csgraph.dijkstra on the same graph (octile costs, no corner cutting, extra cost
per cell, height step / slope limits)."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from devtools.planner_reference import reference_distances
from voice_anim.navigation.distance_field import DistanceField
from voice_anim.navigation.grid import Grid

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _same(a, b):
    both_inf = np.isinf(a) & np.isinf(b)
    return bool(np.all(both_inf | np.isclose(a, b, rtol=0, atol=1e-6)))


change = st.one_of(
    st.tuples(st.just("block"), st.floats(0, 1), st.floats(0, 1), st.floats(0.1, 5),
              st.floats(0.1, 5), st.floats(0, 3.2)),
    st.tuples(st.just("clear"), st.floats(0, 1), st.floats(0, 1), st.integers(0, 3)),
    st.tuples(st.just("goal"), st.floats(0, 1), st.floats(0, 1), st.integers(1, 3)),
    st.tuples(st.just("cell"), st.floats(0, 1), st.floats(0, 1), st.booleans()),
    st.tuples(st.just("cost"), st.floats(0, 1), st.floats(0, 1), st.floats(0, 4)),
)


@SETTINGS
@given(w=st.integers(2, 24), h=st.integers(2, 24), density=st.floats(0, 0.5),
       seed=st.integers(0, 2**31 - 1), terrain=st.sampled_from(["flat", "step", "slope"]),
       costs=st.booleans(), changes=st.lists(change, min_size=1, max_size=12))
def test_incremental_matches_dijkstra(w, h, density, seed, terrain, costs, changes):
    rng = np.random.default_rng(seed)
    g = Grid(w, h, cell_size=0.5)
    g.free[:] = rng.random((h, w)) >= density
    kw = {}
    if terrain != "flat":
        g.heights[:] = rng.random((h, w)) * 0.6
        kw = {"max_step": 0.3} if terrain == "step" else {"max_slope": 0.5}
    if costs:
        g.cost[:] = rng.random((h, w)) * 2
    goals = [(int(rng.integers(w)), int(rng.integers(h)))]
    field = DistanceField(g, goals, **kw)

    def check():
        ref = reference_distances(g.free, goals, heights=g.heights, extra=g.cost,
                                  cell_size=0.5, **kw)
        assert _same(field.distances, ref)

    check()
    for ch in changes:
        kind = ch[0]
        x, y = int(ch[1] * (w - 1)), int(ch[2] * (h - 1))
        if kind == "block":
            g.block_footprint((ch[1] * w * 0.5, ch[2] * h * 0.5), (ch[3], ch[4]), ch[5])
        elif kind == "clear":
            r = ch[3]
            g.free[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1] = True
        elif kind == "goal":
            goals = [(int(rng.integers(w)), int(rng.integers(h))) for _ in range(ch[3])]
            field.set_goals(goals)
        elif kind == "cell":
            g.free[y, x] = ch[3]
        else:
            g.cost[y, x] = ch[3]
        field.update()
        check()


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), n_obstacles=st.integers(1, 6))
def test_paths_are_optimal_and_consistent(seed, n_obstacles):
    """Every path has exactly the field's length (so within 1% of the optimum, trivially)."""
    rng = np.random.default_rng(seed)
    g = Grid(40, 40)
    goal = (int(rng.integers(40)), int(rng.integers(40)))
    field = DistanceField(g, [goal])
    for _ in range(n_obstacles):
        g.block_footprint(rng.random(2) * 40, rng.random(2) * 8 + 1, rng.random() * 3)
        field.update()
    for _ in range(10):
        start = (int(rng.integers(40)), int(rng.integers(40)))
        d = field.distance(start)
        path = field.path(start)
        if not np.isfinite(d):
            assert path == []
            continue
        steps = np.diff(np.array(path), axis=0)
        length = float(np.sum(np.where(np.abs(steps).sum(1) == 2, np.sqrt(2), 1.0)))
        assert abs(length - d) <= 1e-6 * max(1.0, d)
        assert tuple(path[-1]) == goal or not g.free[goal[1], goal[0]]


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(60, 110), density=st.floats(0, 0.3),
       changes=st.lists(st.sampled_from(["box", "clear", "goal"]), min_size=3, max_size=10))
def test_incremental_matches_dijkstra_on_larger_maps(seed, n, density, changes):
    """Large enough that the raise wave works in a window smaller than the grid."""
    rng = np.random.default_rng(seed)
    g = Grid(n, n)
    for _ in range(int(density * n * n / 20)):
        g.block_footprint(rng.random(2) * n, rng.random(2) * 6 + 0.5, rng.random() * 3)
    goals = [(int(rng.integers(n)), int(rng.integers(n))) for _ in range(2)]
    field = DistanceField(g, goals)
    for kind in changes:
        if kind == "box":
            g.block_footprint(rng.random(2) * n, rng.random(2) * 4 + 0.5, rng.random() * 3)
        elif kind == "clear":
            x, y = rng.integers(n, size=2)
            g.free[max(0, y - 3):y + 3, max(0, x - 3):x + 3] = True
        else:
            goals = [(int(rng.integers(n)), int(rng.integers(n)))]
            field.set_goals(goals)
        field.update()
        assert _same(field.distances, reference_distances(g.free, goals))
