"""Grid and DistanceField: exact octile distances, paths, terrain, bad input, incremental updates.

The reference is scipy.sparse.csgraph.dijkstra on the same graph (devtools/planner_reference.py).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from devtools.planner_reference import reference_distances
from voice_anim.errors import PlannerError
from voice_anim.navigation.distance_field import DistanceField
from voice_anim.navigation.grid import Grid, octile

SQ2 = math.sqrt(2.0)


def close(a, b):
    a, b = np.asarray(a), np.asarray(b)
    both_inf = np.isinf(a) & np.isinf(b)
    return bool(np.all(both_inf | np.isclose(a, b, rtol=0, atol=1e-6)))


# -- Grid ------------------------------------------------------------------------------------
def test_new_grid_is_free_flat_and_costless():
    g = Grid(5, 3, cell_size=0.5, origin=(1.0, 2.0))
    assert g.free.shape == (3, 5) and g.free.all()
    assert (g.heights == 0).all() and (g.cost == 0).all()
    assert g.cell_to_world((2, 1)) == (2.0, 2.5)
    assert g.world_to_cell((2.0, 2.5)) == (2, 1)
    assert g.extent == (1.0, 2.0, 3.0, 3.0)


def test_set_free_writes_subrectangle_and_clips():
    g = Grid(6, 4)
    g.set_free(np.zeros((2, 3), bool), 1, 2)  # rows 2..3, cols 1..3
    assert not g.free[2:4, 1:4].any() and g.free.sum() == 24 - 6
    g.set_free(np.zeros((5, 5), bool), 4, -2)  # clipped to cols 4..5, rows 0..2
    assert not g.free[0:3, 4:6].any()
    assert g.free[3, 5]
    with pytest.raises(PlannerError):
        g.set_free(np.zeros(3, bool), 0, 0)


def test_block_footprint_axis_aligned_is_exactly_the_points_inside():
    g = Grid(10, 10)
    cells = g.block_footprint(center=(4.0, 5.0), size=(2.0, 1.0), angle=0.0)
    # x in [3, 5] (edges included), y in [4.5, 5.5] -> only row 5
    assert {tuple(c) for c in cells} == {(3, 5), (4, 5), (5, 5)}
    assert (~g.free).sum() == 3 and not g.free[5, 3] and not g.free[5, 5]


def test_block_footprint_rotated_matches_point_in_box():
    g = Grid(20, 20, cell_size=0.5)
    center, size, angle = (5.0, 4.0), (3.0, 1.2), 0.6
    cells = {tuple(c) for c in g.block_footprint(center, size, angle)}
    c, s = math.cos(angle), math.sin(angle)
    want = set()
    for y in range(20):
        for x in range(20):
            px, py = x * 0.5 - center[0], y * 0.5 - center[1]
            u, v = c * px + s * py, -s * px + c * py
            if abs(u) <= 1.5 + 1e-9 and abs(v) <= 0.6 + 1e-9:
                want.add((x, y))
    assert cells == want and len(want) > 10


def test_footprint_between_grid_points_blocks_nothing_and_huge_blocks_all():
    g = Grid(8, 8)
    assert len(g.block_footprint((2.5, 2.5), (0.4, 0.4))) == 0 and g.free.all()
    cells = g.block_footprint((3.0, 3.0), (100.0, 100.0), 0.3)
    assert len(cells) == 64 and not g.free.any()


def test_clearance_is_free_cells_within_radius_of_blocked():
    g = Grid(9, 9)
    g.free[4, 4] = False
    L = g.clearance(1.5)
    assert not L[4, 4]  # the blocked cell itself is not in the border
    assert L[3:6, 3:6].sum() == 8 and L.sum() == 8  # radius 1.5 covers the 8 neighbours
    assert g.clearance(2.0).sum() == 12  # + the 4 straight cells at distance 2


# -- DistanceField ---------------------------------------------------------------------------
def test_open_grid_distances_are_octile():
    g = Grid(12, 9)
    f = DistanceField(g, (2, 3))
    ys, xs = np.mgrid[0:9, 0:12]
    assert close(f.distances, octile(xs - 2, ys - 3))
    assert f.distance((2, 3)) == 0.0
    assert math.isclose(f.distance((7, 5)), 5 + 2 * (SQ2 - 1))


def test_no_corner_cutting_and_options():
    g = Grid(3, 3)
    g.free[0, 1] = False  # (1, 0) blocked
    g.free[1, 0] = False  # (0, 1) blocked
    f = DistanceField(g, (0, 0))
    assert math.isinf(f.distance((1, 1)))  # the only way is the cut corner
    f2 = DistanceField(g, (0, 0), corner_cutting=True)
    assert math.isclose(f2.distance((1, 1)), SQ2)
    g2 = Grid(4, 4)
    f3 = DistanceField(g2, (0, 0), diagonal=False)
    assert f3.distance((3, 2)) == 5.0


def test_extra_cost_and_terrain_limits_match_reference():
    rng = np.random.default_rng(3)
    g = Grid(20, 15, cell_size=0.5)
    g.free[:] = rng.random((15, 20)) > 0.2
    g.cost[:] = rng.random((15, 20)) * 3
    g.heights[:] = np.cumsum(rng.random((15, 20)) * 0.2, axis=1)
    goals = [(1, 1), (18, 12)]
    for kw in ({}, {"max_step": 0.15}, {"max_slope": 0.25}):
        f = DistanceField(g, goals, **kw)
        ref = reference_distances(g.free, goals, heights=g.heights, extra=g.cost,
                                  cell_size=0.5, **kw)
        assert close(f.distances, ref), kw


def test_step_limit_makes_a_wall():
    g = Grid(10, 5)
    g.heights[:, 5:] = 0.5  # a 0.5 m step between columns 4 and 5
    f = DistanceField(g, (0, 2), max_step=0.3)
    assert math.isinf(f.distance((7, 2)))
    assert math.isfinite(DistanceField(g, (0, 2), max_step=0.6).distance((7, 2)))


def test_path_is_8_connected_optimal_and_ends_at_goal():
    rng = np.random.default_rng(5)
    g = Grid(30, 30)
    g.free[:] = rng.random((30, 30)) > 0.25
    g.free[0, 0] = g.free[29, 29] = True
    f = DistanceField(g, (29, 29))
    start = (0, 0)
    if math.isinf(f.distance(start)):
        pytest.skip("random map disconnected")
    path = f.path(start)
    assert path[0] == start and path[-1] == (29, 29)
    length = 0.0
    for (x0, y0), (x1, y1) in zip(path, path[1:], strict=False):
        assert max(abs(x1 - x0), abs(y1 - y0)) == 1
        assert g.free[y1, x1]
        if x1 != x0 and y1 != y0:  # no corner cutting
            assert g.free[y0, x1] and g.free[y1, x0]
        length += octile(x1 - x0, y1 - y0)
    assert math.isclose(length, f.distance(start), rel_tol=1e-9)  # optimal, not just 1%
    assert f.next_cell(start) == path[1]
    assert f.next_cell((29, 29)) is None


def test_unreachable_blocked_goal_and_bad_cells():
    g = Grid(6, 6)
    g.free[:, 3] = False
    f = DistanceField(g, (0, 0))
    assert math.isinf(f.distance((5, 5))) and f.path((5, 5)) == [] and f.next_cell((5, 5)) is None
    g2 = Grid(4, 4)
    g2.free[2, 2] = False
    f2 = DistanceField(g2, [(2, 2)])  # goal on a blocked cell: ignored -> all inf
    assert np.isinf(f2.distances).all()
    with pytest.raises(PlannerError, match="outside"):
        DistanceField(g2, (9, 0))
    with pytest.raises(PlannerError, match="outside"):
        f.distance((-1, 0))


def test_grid_with_no_free_cell():
    g = Grid(5, 5)
    g.free[:] = False
    f = DistanceField(g, (2, 2))
    assert np.isinf(f.distances).all() and f.path((0, 0)) == []


def test_multiple_goals_nearest_wins():
    g = Grid(20, 1)
    f = DistanceField(g, [(0, 0), (19, 0)])
    assert f.distance((4, 0)) == 4 and f.distance((15, 0)) == 4


# -- incremental ------------------------------------------------------------------------------
def _scene(n=128, seed=0):
    rng = np.random.default_rng(seed)
    g = Grid(n, n)
    for _ in range(n // 4):
        g.block_footprint(rng.random(2) * n, rng.random(2) * 6 + 1, rng.random() * 3)
    g.free[2, 2] = True
    return g, rng


def test_new_obstacle_updates_locally_and_exactly():
    g, rng = _scene()
    f = DistanceField(g, (2, 2))
    assert f.stats.full
    g.block_footprint((70.0, 60.0), (3.0, 3.0), 0.4)
    st = f.update()
    assert not st.full and st.full_recomputes == 1
    assert 0 < st.touched < 0.1 * 128 * 128  # did not recompute everything
    assert close(f.distances, reference_distances(g.free, [(2, 2)]))


def test_obstacle_removed_and_goal_moved_stay_exact():
    g, rng = _scene(seed=1)
    f = DistanceField(g, (2, 2))
    cells = g.block_footprint((40.0, 40.0), (4.0, 4.0), 0.0)
    f.update()
    g.free[cells[:, 1], cells[:, 0]] = True  # obstacle disappears
    st = f.update()
    assert not st.full
    assert close(f.distances, reference_distances(g.free, [(2, 2)]))
    g.free[100, 100] = True
    f.set_goals([(2, 2), (100, 100)])  # a second goal appears: a lower wave only
    st = f.update()
    assert st.invalidated == 0
    assert close(f.distances, reference_distances(g.free, [(2, 2), (100, 100)]))
    g.free[5, 90] = True
    f.set_goals([(90, 5)])  # goals move
    f.update()
    assert close(f.distances, reference_distances(g.free, [(90, 5)]))


def test_update_without_changes_touches_nothing():
    g, _ = _scene(64)
    f = DistanceField(g, (2, 2))
    st = f.update()
    assert st.touched == 0 and st.sweeps == 0


def test_terrain_change_is_picked_up():
    g = Grid(30, 10)
    f = DistanceField(g, (0, 5), max_step=0.3)
    g.heights[:, 15:] = 1.0
    f.update()
    assert np.isinf(f.distances[:, 15:]).all()
    assert close(f.distances, reference_distances(g.free, [(0, 5)], heights=g.heights,
                                                  max_step=0.3))
