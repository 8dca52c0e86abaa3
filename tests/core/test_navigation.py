"""Multi-character simulation: shared fields, no overlaps, obstacles mid-run, terrain, commands,
and the defined behaviour for every bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from voice_anim.errors import PlannerError
from voice_anim.navigation.grid import Grid
from voice_anim.navigation.simulation import ObstacleSpec, SimConfig, Simulation

DT = 1.0 / 24.0


def make_sim(n=41, cs=0.25, origin=(-5.0, -5.0), **cfg):
    return Simulation(Grid(n, n, cell_size=cs, origin=origin), SimConfig(**cfg))


def min_separation(sim):
    p = sim.positions[:, :2]
    if len(p) < 2:
        return np.inf
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def box_distance(p, ob: ObstacleSpec):
    c, s = math.cos(ob.angle), math.sin(ob.angle)
    dx, dy = p[0] - ob.center[0], p[1] - ob.center[1]
    u, v = abs(c * dx + s * dy) - ob.size[0] / 2, abs(-s * dx + c * dy) - ob.size[1] / 2
    return math.hypot(max(u, 0.0), max(v, 0.0)) if (u > 0 or v > 0) else max(u, v)


def run(sim, steps, obstacles=(), check=True):
    worst = np.inf
    for _ in range(steps):
        states = sim.step(DT)
        if check:
            sep = min_separation(sim)
            worst = min(worst, sep)
            assert sep >= 2 * sim.config.radius - 1e-6, "characters overlap"
            for st in states:
                for ob in obstacles:
                    assert box_distance(st.position, ob) >= sim.config.radius - 1e-6, (
                        f"{st.name} touches {ob.name}")
    return worst


def test_three_characters_share_one_field_and_arrive_around_obstacles():
    sim = make_sim(n=61, origin=(-7.5, -7.5))
    for k, y in enumerate((-4.0, 0.0, 4.0)):
        assert sim.add_character(f"c{k}", (-6.0, y)) == k + 1
    wall = ObstacleSpec("wall", (0.0, 0.0), (0.6, 9.0), 0.0)
    sim.set_obstacles([wall])
    sim.set_targets({"target": (6.0, 0.0)})
    sim.apply({"action": "select", "character": "all"})
    sim.apply({"action": "go_to", "target": "target"})
    sim.step(DT)
    assert sim.field_count == 1  # one goal -> one field, whatever the number of characters
    path = sim.path_of(2)  # the grid path (for the overlay), around the wall to the target
    assert len(path) > 10 and np.allclose(path[-1], (6.0, 0.0))
    assert np.abs(path[:, 1]).max() > 4.5  # it goes around the 9 m wall
    run(sim, 500, [wall])
    states = sim.states()
    assert all(s.status.startswith("arrived") for s in states), [s.status for s in states]
    for s in states:
        assert math.hypot(s.position[0] - 6.0, s.position[1]) < 2.0
        assert s.clip == "idle"


def test_obstacles_added_mid_run_update_incrementally():
    sim = make_sim(n=81, origin=(-10.0, -10.0))
    sim.add_character("a", (-8.0, 0.0))
    sim.add_character("b", (-8.0, 2.0))
    sim.set_targets({"target": (8.0, 1.0)})
    sim.apply({"action": "select", "character": "all"})
    sim.apply({"action": "go_to", "target": "target"})
    run(sim, 40)
    field = next(iter(sim.fields().values()))
    obstacles = [ObstacleSpec("box1", (0.0, 1.0), (2.0, 2.0), 0.3)]
    sim.set_obstacles(obstacles)
    run(sim, 1, obstacles)
    assert not field.stats.full and field.stats.touched < 0.25 * 81 * 81
    obstacles = obstacles + [ObstacleSpec("box2", (4.0, -1.0), (1.5, 3.0), -0.4)]
    sim.set_obstacles(obstacles)
    run(sim, 450, obstacles)
    assert field.stats.full_recomputes == 1
    assert all(s.status.startswith("arrived") for s in sim.states())


def test_set_obstacles_diffs_the_list():
    sim = make_sim()
    obs = [ObstacleSpec("a", (0.0, 0.0), (1.0, 1.0))]
    sim.set_obstacles(obs)
    v = sim.plan_version
    sim.set_obstacles([ObstacleSpec("a", (0.0, 0.0), (1.0, 1.0))])
    assert sim.plan_version == v  # same boxes: nothing re-rasterized
    sim.set_obstacles([ObstacleSpec("a", (3.0, 0.0), (1.0, 1.0))])
    assert sim.plan_version == v + 1
    assert sim.plan.free[20, 20] and not sim.plan.free[20, 32]  # (0,0) freed, (3,0) blocked
    # the planning grid is inflated by radius + clearance around the box
    assert not sim.plan.free[20, 32 - 4] and sim.plan.free[20, 32 - 5]


def test_unreachable_target_goes_to_closest_reachable_cell():
    sim = make_sim()
    ring = [ObstacleSpec("n", (1.5, 3.0), (4.0, 0.4)), ObstacleSpec("s", (1.5, 0.0), (4.0, 0.4)),
            ObstacleSpec("w", (-0.3, 1.5), (0.4, 3.4)), ObstacleSpec("e", (3.3, 1.5), (0.4, 3.4))]
    sim.set_obstacles(ring)
    sim.set_targets({"target": (1.5, 1.5)})  # inside a closed ring
    sim.add_character("a", (-4.0, -4.0))
    sim.apply({"action": "go_to", "target": "target"})
    run(sim, 400, ring)
    st = sim.states()[0]
    assert "unreachable" in st.status and "stopped at closest reachable cell" in st.status
    assert st.clip == "idle" and st.speed == 0.0
    # it stopped next to the ring, as close to the target as it can get
    assert math.hypot(st.position[0] - 1.5, st.position[1] - 1.5) < 2.5 + 0.3  # wall + border
    # the ring opens (north wall gone): it walks on to the real target
    sim.set_obstacles(ring[1:])
    run(sim, 400, ring[1:])
    st = sim.states()[0]
    assert st.status.startswith("arrived at target"), st.status
    assert math.hypot(st.position[0] - 1.5, st.position[1] - 1.5) <= sim.config.arrive_distance


def test_obstacle_dropped_onto_a_character_it_steps_out():
    sim = make_sim()
    sim.add_character("a", (0.0, 0.0))
    ob = ObstacleSpec("drop", (0.1, 0.0), (1.0, 1.0))
    sim.set_obstacles([ob])
    states = sim.step(DT)
    assert "stepping out" in states[0].status
    run(sim, 60, check=False)
    st = sim.states()[0]
    assert box_distance(st.position, ob) >= sim.config.radius
    cx, cy = sim.plan.world_to_cell(st.position[:2])
    assert sim.plan.free[cy, cx]


def test_add_obstacle_command_in_front_and_undo():
    sim = make_sim()
    sim.add_character("a", (0.0, 0.0), heading=0.0)
    msg = sim.apply({"action": "add_obstacle"})
    assert "added obstacle" in msg and len(sim.added_obstacles) == 1
    ob = sim.added_obstacles[0]
    assert ob.center == pytest.approx((sim.config.obstacle_distance, 0.0))
    assert not sim.plan.free[20, 28]  # x = 2.0 m -> column 28
    sim.apply({"action": "undo"})
    assert sim.added_obstacles == [] and sim.plan.free[20, 28]
    sim.cursor_xy = (-3.0, 2.0)
    sim.apply({"action": "add_obstacle", "at": "cursor"})
    assert sim.added_obstacles[0].center == (-3.0, 2.0)
    sim.apply({"action": "remove_obstacle"})  # the last added goes first
    assert sim.added_obstacles == []
    sim.set_obstacles([ObstacleSpec("far", (4.0, 4.0), (1.0, 1.0)),
                       ObstacleSpec("near", (1.0, 1.0), (1.0, 1.0))])
    assert "near" in sim.apply({"action": "remove_obstacle"})
    assert sim.removed_obstacles == {"near"}
    sim.set_obstacles([ObstacleSpec("far", (4.0, 4.0), (1.0, 1.0)),
                       ObstacleSpec("near", (1.0, 1.0), (1.0, 1.0))])
    assert sim.plan.free[24, 24]  # stays removed
    with pytest.raises(PlannerError, match="cursor"):
        Simulation(Grid(5, 5)).apply({"action": "add_obstacle", "at": "cursor"})


def test_target_inside_an_obstacle_goes_to_nearest_free_cell():
    sim = make_sim()
    ob = ObstacleSpec("box", (2.0, 0.0), (2.0, 2.0))
    sim.set_obstacles([ob])
    sim.set_targets({"target": (2.0, 0.0)})
    sim.add_character("a", (-3.0, 0.0))
    sim.apply({"action": "go_to", "target": "target"})
    sim.step(DT)
    assert "inside an obstacle" in sim.states()[0].status
    run(sim, 200, [ob])
    st = sim.states()[0]
    assert st.status.startswith("arrived") and "inside an obstacle" in st.status
    assert box_distance(st.position, ob) < 1.0


def test_grid_with_no_free_cell_and_obstacle_larger_than_grid():
    g = Grid(10, 10, cell_size=0.5)
    g.free[:] = False
    sim = Simulation(g)
    sim.add_character("a", (2.0, 2.0))
    sim.set_targets({"target": (4.0, 4.0)})
    sim.apply({"action": "go_to", "target": "target"})
    st = sim.step(DT)[0]
    assert "no free cell" in st.status and st.speed == 0.0
    sim2 = make_sim()
    sim2.add_character("a", (0.0, 0.0))
    sim2.set_obstacles([ObstacleSpec("huge", (0.0, 0.0), (50.0, 50.0), 0.2)])
    assert not sim2.plan.free.any()
    sim2.apply({"action": "walk"})
    st = sim2.step(DT)[0]
    assert "no free cell" in st.status and np.allclose(st.position[:2], (0.0, 0.0))


def test_character_outside_the_grid_is_moved_inside():
    sim = make_sim()
    sim.add_character("a", (50.0, -1.0))
    st = sim.states()[0]
    assert "outside the grid" in st.status
    assert st.position[0] == pytest.approx(5.0) and st.position[1] == pytest.approx(-1.0)
    sim.add_character("b", (5.0, -1.0))  # on top of "a": moved aside
    assert min_separation(sim) >= 2 * sim.config.radius - 1e-9
    assert "overlapped" in sim.states()[1].status


def test_walk_turn_stop_faster_slower_and_clip_rates():
    sim = make_sim(n=81, origin=(-10.0, -10.0))
    sim.add_character("a", (-5.0, 0.0), heading=0.0)
    sim.apply({"action": "walk"})
    run(sim, 24)
    st = sim.states()[0]
    assert st.clip == "walk" and st.speed == pytest.approx(1.4, rel=0.05)
    assert st.clip_rate == pytest.approx(st.speed / 1.4, rel=1e-6)  # stride matched
    sim.apply({"action": "faster"})
    run(sim, 12)
    assert sim.states()[0].speed == pytest.approx(1.4 * 1.25, rel=0.05)
    sim.apply({"action": "slower"})
    sim.apply({"action": "slower"})
    run(sim, 12)
    assert sim.states()[0].speed == pytest.approx(1.4 / 1.25, rel=0.05)
    sim.apply({"action": "run"})
    run(sim, 24)
    st = sim.states()[0]
    assert st.clip == "run" and st.clip_rate == pytest.approx(st.speed / 3.5, rel=1e-6)
    sim.apply({"action": "turn", "direction": "left"})
    run(sim, 24)
    assert sim.states()[0].heading == pytest.approx(math.pi / 2, abs=1e-6)
    sim.apply({"action": "stop"})
    st = sim.step(DT)[0]
    assert st.speed == 0.0 and st.clip == "idle"
    sim.apply({"action": "turn", "direction": "around"})
    st = sim.step(DT)[0]
    assert st.clip in ("turn_left", "turn_right") and st.speed == 0.0
    run(sim, 24)
    assert abs(math.remainder(sim.states()[0].heading + math.pi / 2, 2 * math.pi)) < 1e-6


def test_play_clip_then_idle_and_undo_reverts_last_command():
    sim = make_sim(clip_durations={"jump": 0.5})
    sim.add_character("a", (0.0, 0.0))
    sim.apply({"action": "walk"})
    sim.step(DT)
    sim.apply({"action": "play", "clip": "jump"})
    st = sim.step(DT)[0]
    assert st.clip == "jump" and st.clip_rate == 1.0
    run(sim, 13)
    st = sim.states()[0]
    assert st.clip == "idle" and st.speed == 0.0
    sim.apply({"action": "run"})
    assert sim.apply({"action": "undo"}) == "undid: run"
    assert sim.step(DT)[0].speed == 0.0
    assert sim.apply({"action": "undo"}).startswith("undid: play")
    sim.step(DT)
    assert sim.states()[0].clip == "walk"  # back to the state before "play": walking


def test_select_follow_and_errors():
    sim = make_sim(n=81, origin=(-10.0, -10.0))
    for k in range(3):
        sim.add_character(f"c{k}", (-6.0 + 2.0 * k, -6.0))
    assert sim.selected == [1]
    sim.apply({"action": "select", "character": 3})
    assert sim.selected == [3]
    sim.set_targets({"target": (7.0, 7.0)})
    sim.apply({"action": "select", "character": 1})
    sim.apply({"action": "go_to", "target": "target"})
    sim.apply({"action": "select", "character": 2})
    msg = sim.apply({"action": "follow", "character": 1})
    assert "following character 1" in msg
    run(sim, 360)
    p = sim.positions
    assert math.hypot(p[1, 0] - p[0, 0], p[1, 1] - p[0, 1]) < sim.config.follow_distance + 0.5
    assert math.hypot(p[2, 0] + 2.0, p[2, 1] + 6.0) < 1e-9  # never commanded: stayed
    with pytest.raises(PlannerError, match="only 3"):
        sim.apply({"action": "select", "character": 7})
    with pytest.raises(PlannerError, match="no target or object"):
        sim.apply({"action": "go_to", "target": "Nowhere"})
    with pytest.raises(PlannerError, match="unknown command"):
        sim.apply({"action": "dance_wildly"})


def test_ramp_root_follows_ground_and_uneven_clip_and_step_is_a_wall():
    g = Grid(81, 41, cell_size=0.25, origin=(-10.0, -5.0))
    xs = g.origin[0] + np.arange(81) * 0.25
    ramp = np.clip((xs + 2.0) * 0.25, 0.0, 1.0)  # 1 m rise over 4 m, from x = -2
    heights = np.tile(ramp, (41, 1))
    sim = Simulation(g)
    sim.set_heights(heights)
    sim.add_character("a", (-8.0, 0.0))
    sim.set_targets({"target": (8.0, 0.0)})
    sim.apply({"action": "go_to", "target": "target"})
    clips = set()
    for _ in range(300):
        st = sim.step(DT)[0]
        clips.add(st.clip)
        ground = float(np.interp(st.position[0], xs, ramp))
        assert st.position[2] == pytest.approx(ground, abs=1e-6)
    assert "uneven" in clips and "walk" in clips
    assert st.position[2] == pytest.approx(1.0) and st.status.startswith("arrived")
    # a 0.5 m step across the middle (except a ramp at the top) is a wall
    wall = np.zeros((41, 81))
    wall[:, 40:] = 0.5
    wall[34:, 36:44] = np.linspace(0.0, 0.5, 8)[None, :]
    wall[34:, 44:] = 0.5
    sim2 = Simulation(Grid(81, 41, cell_size=0.25, origin=(-10.0, -5.0)))
    sim2.set_heights(wall)
    sim2.add_character("a", (-8.0, -3.0))
    sim2.set_targets({"target": (8.0, -3.0)})
    sim2.apply({"action": "go_to", "target": "target"})
    top = -5.0
    for _ in range(600):
        st = sim2.step(DT)[0]
        if -0.2 < st.position[0] < 0.2:
            top = max(top, st.position[1])
    assert st.status.startswith("arrived")
    assert top > 3.0  # it crossed at the ramp near the top edge, not down the step


def test_octant_heading_mode_uses_45_degree_steps():
    sim = make_sim(n=81, origin=(-10.0, -10.0), heading_mode="octant")
    sim.add_character("a", (-7.0, -3.0))
    sim.set_targets({"target": (6.0, 5.0)})
    sim.apply({"action": "go_to", "target": "target"})
    moving_headings = []
    for _ in range(400):
        st = sim.step(DT)[0]
        if st.speed > 0.5:
            moving_headings.append(st.heading)
    assert st.status.startswith("arrived")
    k = np.asarray(moving_headings) / (math.pi / 4)
    assert np.mean(np.abs(k - np.round(k)) < 1e-6) > 0.9


def test_head_on_swap_and_crowd_without_overlap():
    sim = make_sim(n=81, origin=(-10.0, -10.0))
    sim.add_character("east", (-6.0, 0.0))
    sim.add_character("west", (6.0, 0.0), heading=math.pi)
    sim.set_targets({"e": (6.0, 0.0), "w": (-6.0, 0.0)})
    sim.apply({"action": "select", "character": 1})
    sim.apply({"action": "go_to", "target": "e"})
    sim.apply({"action": "select", "character": 2})
    sim.apply({"action": "go_to", "target": "w"})
    run(sim, 400)
    assert all(s.status.startswith("arrived") for s in sim.states())
    rng = np.random.default_rng(0)
    crowd = make_sim(n=81, origin=(-10.0, -10.0))
    for k in range(30):
        crowd.add_character(f"c{k}", tuple(rng.random(2) * 16 - 8))
    crowd.set_targets({"target": (0.0, 0.0)})
    crowd.apply({"action": "select", "character": "all"})
    crowd.apply({"action": "go_to", "target": "target"})
    run(crowd, 400)
    assert crowd.field_count <= 1
    near = [s for s in crowd.states() if math.hypot(*s.position[:2]) < 4.0]
    assert len(near) >= 25


def test_corridor_deadlock_is_detected_and_resolved():
    # two characters meet head-on in a corridor one character wide, with a bay to dodge into
    g = Grid(81, 21, cell_size=0.25, origin=(-10.0, -2.5))
    sim = Simulation(g, SimConfig(clearance=0.05, deadlock_steps=20))
    walls = [ObstacleSpec("top", (0.0, 1.45), (20.0, 1.6)),
             ObstacleSpec("bottom", (-5.5, -1.45), (9.0, 1.6)),
             ObstacleSpec("bottom2", (5.5, -1.45), (9.0, 1.6))]  # bay at x in [-1, 1]
    sim.set_obstacles(walls)
    sim.add_character("a", (-8.0, 0.0))
    sim.add_character("b", (8.0, 0.0), heading=math.pi)
    sim.set_targets({"ea": (8.0, 0.0), "we": (-8.0, 0.0)})
    sim.apply({"action": "select", "character": 1})
    sim.apply({"action": "go_to", "target": "ea"})
    sim.apply({"action": "select", "character": 2})
    sim.apply({"action": "go_to", "target": "we"})
    run(sim, 900)
    states = sim.states()
    assert all(s.status.startswith("arrived") for s in states), [s.status for s in states]
    assert sim.deadlocks >= 1  # they met head-on, noticed it, and one side-stepped


def test_long_steps_are_split_and_never_cross_a_wall():
    sim = make_sim(n=81, origin=(-10.0, -10.0))
    wall = ObstacleSpec("thin", (2.0, 0.0), (0.1, 12.0))
    sim.set_obstacles([wall])
    sim.add_character("a", (0.0, 0.0), heading=0.0)
    sim.apply({"action": "run"})
    for _ in range(5):
        st = sim.step(1.0)[0]  # 1 s per call, e.g. skipped frames
        assert st.position[0] < 2.0 - sim.config.radius
    assert "turned away" in st.status or st.position[1] != 0.0
    with pytest.raises(PlannerError, match="positive"):
        sim.step(0.0)


@pytest.mark.parametrize("seed", range(4))
def test_random_commands_and_obstacles_never_crash_or_overlap(seed):
    """Fuzz: random valid and invalid commands, obstacles appearing and vanishing, targets
    jumping (also off the grid), long and short steps; only PlannerError may come out of
    apply(), step() never raises, nobody overlaps or leaves the grid."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(24, 50))
    cs = float(rng.choice([0.1, 0.25]))
    g = Grid(n, n, cell_size=cs, origin=(-n * cs / 2, -n * cs / 2))
    sim = Simulation(g, SimConfig(heading_mode=str(rng.choice(["smooth", "octant"]))))
    if seed % 2:
        sim.set_heights(np.cumsum(rng.random((n, n)) * 0.05, axis=1))
    ext = n * cs / 2
    for k in range(int(rng.integers(2, 7))):
        sim.add_character(f"c{k}", tuple(rng.uniform(-ext * 1.2, ext * 1.2, 2)))
    obstacles = []
    targets = {"target": tuple(rng.uniform(-ext, ext, 2)), "b": tuple(rng.uniform(-ext, ext, 2))}
    sim.set_targets(targets)
    count = len(sim.characters)
    actions = [{"action": "walk"}, {"action": "run"}, {"action": "stop"}, {"action": "faster"},
               {"action": "slower"}, {"action": "undo"}, {"action": "add_obstacle"},
               {"action": "remove_obstacle"}, {"action": "turn", "direction": "around"},
               {"action": "go_to", "target": "target"}, {"action": "go_to", "target": "b"},
               {"action": "go_to", "target": "nope"}, {"action": "follow", "character": 1},
               {"action": "follow", "character": count + 1},
               {"action": "select", "character": "all"},
               {"action": "select", "character": int(rng.integers(1, count + 1))},
               {"action": "play", "clip": "wave"}]
    x0, y0, x1, y1 = g.extent
    for step in range(150):
        r = rng.random()
        if r < 0.05:
            obstacles = obstacles + [ObstacleSpec(f"o{step}", tuple(rng.uniform(-ext, ext, 2)),
                                                  tuple(rng.uniform(0.1, ext, 2)),
                                                  float(rng.uniform(0, 3)))]
        elif r < 0.07 and obstacles:
            obstacles = obstacles[1:]
        elif r < 0.09:
            targets["target"] = tuple(rng.uniform(-ext * 1.5, ext * 1.5, 2))
            sim.set_targets(targets)
        elif r < 0.25:
            try:
                sim.apply(actions[rng.integers(len(actions))])
            except PlannerError:
                pass
        sim.set_obstacles(obstacles)
        sim.step(float(rng.choice([DT, DT, 0.2])))
        assert min_separation(sim) >= 2 * sim.config.radius - 1e-6
        p = sim.positions
        assert np.isfinite(p).all()
        assert (p[:, 0] >= x0 - 1e-9).all() and (p[:, 0] <= x1 + 1e-9).all()
        assert (p[:, 1] >= y0 - 1e-9).all() and (p[:, 1] <= y1 + 1e-9).all()


def test_moving_target_is_reached_without_a_recompute_every_frame():
    sim = make_sim(n=81, origin=(-10.0, -10.0))
    sim.set_obstacles([ObstacleSpec("box", (0.0, 0.0), (2.0, 2.0))])
    sim.add_character("a", (-8.0, -8.0))
    sim.set_targets({"target": (8.0, -8.0)})
    sim.apply({"action": "go_to", "target": "target"})
    sim.step(DT)
    field = next(iter(sim.fields().values()))
    frames = 240
    for k in range(1, frames + 1):  # the target is dragged across the scene while it walks
        sim.set_targets({"target": (8.0, -8.0 + 16.0 * k / frames)})
        sim.step(DT)
    assert field.stats.updates < frames / 2  # re-goaled far fewer times than frames
    run(sim, 300)
    st = sim.states()[0]
    assert st.status.startswith("arrived at target")
    assert math.hypot(st.position[0] - 8.0, st.position[1] - 8.0) <= sim.config.arrive_distance


def test_head_on_in_a_long_corridor_one_backs_out_and_lets_the_other_pass():
    # two rooms joined by a corridor one character wide (x in [-4, 4]): no room to pass inside
    g = Grid(81, 41, cell_size=0.25, origin=(-10.0, -5.0))
    sim = Simulation(g, SimConfig(clearance=0.05, deadlock_steps=20))
    walls = [ObstacleSpec("top", (0.0, 2.95), (8.0, 4.6)),
             ObstacleSpec("bottom", (0.0, -2.95), (8.0, 4.6))]
    sim.set_obstacles(walls)
    assert sim.plan.free[20, 40] and not sim.plan.free[21, 40] and not sim.plan.free[19, 40]
    sim.add_character("a", (-8.0, 0.0))
    sim.add_character("b", (8.0, 0.5), heading=math.pi)
    sim.set_targets({"ea": (8.0, 2.0), "we": (-8.0, -2.0)})
    sim.apply({"action": "select", "character": 1})
    sim.apply({"action": "go_to", "target": "ea"})
    sim.apply({"action": "select", "character": 2})
    sim.apply({"action": "go_to", "target": "we"})
    backed_off = False
    for _ in range(1200):
        states = sim.step(DT)
        assert min_separation(sim) >= 2 * sim.config.radius - 1e-6
        backed_off |= any("backing off" in s.status for s in states)
        if all(s.status.startswith("arrived") for s in states):
            break
    assert all(s.status.startswith("arrived") for s in states), [s.status for s in states]
    assert backed_off and sim.deadlocks >= 1
