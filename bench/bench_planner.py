"""Benchmark: incremental distance fields and multi-character stepping vs two baselines.

Run:  ./run python bench/bench_planner.py            (full table, a few minutes)
      ./run python bench/bench_planner.py --quick    (smoke run, 64^2 and 128^2)
      ./run python bench/bench_planner.py --record   (also writes the table into docs/tuning.md)

Part 1 - one new obstacle (a 1 m box, random place) on a map with ~10% random boxes:
  ours incremental ``DistanceField.update()`` vs
  (a) a full ``scipy.sparse.csgraph.dijkstra`` recompute (CSR graph rebuilt from the changed
      grid + dijkstra; the dijkstra alone is also shown), and our own full recompute.
  Every incremental result is checked against scipy (max abs error printed).

Part 2 - per-frame stepping of C characters over 4 shared goals, grid sizes x C:
  ours ``Simulation.step`` (median and p95 ms; min separation over the run, must be >= 2r)
  vs (b) per-character A* replanning every frame with pyastar2d (C++). Note: pyastar2d's
  8-connected mode cuts corners and charges a diagonal step the same as a straight one, so its
  paths are neither GPPC-legal nor octile-optimal; its time is a lower bound for a legal A*.
  For C > 10 the A* column is measured on 10 characters and scaled by C/10 (marked "~").

Part 3 - path quality: length of ``field.path`` vs the octile optimum from scipy (ratio must be
  1.0000, target <= 1.01) and the octile length of pyastar2d's paths vs the same optimum.

Single process, one core (set OMP/MKL threads to 1 before running for a strict one-core run).
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from scipy.sparse.csgraph import dijkstra

from devtools import record
from devtools.planner_reference import build_graph
from voice_anim.navigation.distance_field import DistanceField
from voice_anim.navigation.grid import Grid, octile
from voice_anim.navigation.simulation import ObstacleSpec, SimConfig, Simulation

CELL = 0.25  # metres per cell


def random_obstacles(rng, n_cells: int, density: float = 0.10) -> list[ObstacleSpec]:
    size_m = n_cells * CELL
    area = 0.0
    out = []
    while area < density * size_m * size_m:
        w, h = rng.uniform(0.5, 3.0, 2)
        out.append(ObstacleSpec(f"ob{len(out)}", tuple(rng.uniform(0, size_m, 2)), (w, h),
                                float(rng.uniform(0, math.pi))))
        area += w * h
    return out


def med(xs):
    return float(np.median(xs)) if len(xs) else float("nan")


def bench_update(n: int, repeats: int, rng) -> dict:
    g = Grid(n, n, cell_size=CELL)
    for ob in random_obstacles(rng, n):
        g.block_footprint(ob.center, ob.size, ob.angle)
    goal = (n // 2, n // 2)
    g.free[goal[1], goal[0]] = True
    t = time.perf_counter()
    f = DistanceField(g, [goal])
    t_full_ours = time.perf_counter() - t
    inc, sc_full, sc_dij, err, touched = [], [], [], 0.0, []
    for _ in range(repeats):
        c = tuple(rng.uniform(0, n * CELL, 2))
        g.block_footprint(c, (1.0, 1.0), float(rng.uniform(0, math.pi)))
        g.free[goal[1], goal[0]] = True
        t = time.perf_counter()
        f.update()
        inc.append(time.perf_counter() - t)
        touched.append(f.stats.touched)
        t = time.perf_counter()
        graph = build_graph(g.free)
        t1 = time.perf_counter()
        ref = dijkstra(graph, directed=True, indices=[goal[1] * n + goal[0]],
                       min_only=True).reshape(n, n)
        t2 = time.perf_counter()
        sc_full.append(t2 - t)
        sc_dij.append(t2 - t1)
        fin = np.isfinite(ref)
        assert np.array_equal(fin, np.isfinite(f.distances)), "reachability differs from scipy"
        err = max(err, float(np.abs(f.distances[fin] - ref[fin]).max(initial=0.0)))
    return {"n": n, "ours_inc": med(inc), "ours_inc_p95": float(np.percentile(inc, 95)),
            "ours_full": t_full_ours, "scipy_full": med(sc_full), "scipy_dij": med(sc_dij),
            "err": err, "touched": med(touched)}


def build_sim(n: int, chars: int, rng):
    grid = Grid(n, n, cell_size=CELL)
    sim = Simulation(grid, SimConfig())
    obstacles = random_obstacles(rng, n)
    sim.set_obstacles(obstacles)
    size_m = n * CELL
    targets = {f"t{k}": (size_m * fx, size_m * fy) for k, (fx, fy) in
               enumerate(((0.1, 0.1), (0.9, 0.1), (0.1, 0.9), (0.9, 0.9)))}
    sim.set_targets(targets)
    free = np.argwhere(sim.plan.free)
    placed = 0
    while placed < chars:
        y, x = free[rng.integers(len(free))]
        xy = (x * CELL, y * CELL)
        if sim._overlaps(np.array(xy)):
            continue
        sim.add_character(f"c{placed}", xy, float(rng.uniform(-math.pi, math.pi)))
        placed += 1
    names = list(targets)
    for k in range(chars):
        sim.apply({"action": "select", "character": k + 1})
        sim.apply({"action": "go_to", "target": names[k % len(names)]})
    return sim, obstacles


def astar_frame(sim: Simulation, sample: list[int], pyastar2d) -> float:
    plan = sim.plan
    weights = np.where(plan.free, 1.0, np.inf).astype(np.float32)
    t = time.perf_counter()
    for i in sample:
        goal_name = sim._goal[i]
        gx, gy = plan.world_to_cell(sim.targets[goal_name])
        gx, gy = sim._snap((gx, gy))
        cx, cy = plan.world_to_cell(sim._pos[i])
        if plan.free[cy, cx]:
            pyastar2d.astar_path(weights, (cy, cx), (gy, gx), allow_diagonal=True)
    return time.perf_counter() - t


def bench_step(n: int, chars: int, frames: int, rng, pyastar2d) -> dict:
    sim, obstacles = build_sim(n, chars, rng)
    sim.step(1 / 24)  # builds the four fields (full computes, not timed as a frame)
    times, worst = [], np.inf
    r2 = 2 * sim.config.radius
    for _ in range(frames):
        t = time.perf_counter()
        sim.step(1 / 24)
        times.append(time.perf_counter() - t)
        p = sim._pos
        if len(p) > 1:
            d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
            np.fill_diagonal(d, np.inf)
            worst = min(worst, float(d.min()))
    # a frame with one new obstacle (incremental update of every live field)
    add_times = []
    for k in range(3):
        c = sim._pos[rng.integers(chars)] + rng.uniform(-6, 6, 2)
        obstacles = obstacles + [ObstacleSpec(f"new{k}", tuple(c), (1.0, 1.0), 0.0)]
        t = time.perf_counter()
        sim.set_obstacles(obstacles)
        sim.step(1 / 24)
        add_times.append(time.perf_counter() - t)
    sample = list(range(min(chars, 10)))
    a_times = [astar_frame(sim, sample, pyastar2d) for _ in range(2)]
    a = med(a_times) * chars / len(sample)
    return {"n": n, "chars": chars, "step": med(times), "p95": float(np.percentile(times, 95)),
            "add": med(add_times), "astar": a, "astar_scaled": chars > len(sample),
            "minsep": worst, "ok": worst >= r2 - 1e-6, "fields": sim.field_count}


def bench_paths(n: int, rng, pyastar2d, samples: int = 30) -> dict:
    g = Grid(n, n, cell_size=CELL)
    for ob in random_obstacles(rng, n):
        g.block_footprint(ob.center, ob.size, ob.angle)
    graph = build_graph(g.free)
    free = np.argwhere(g.free)
    while True:  # a goal in the big connected component
        gy, gx = free[rng.integers(len(free))]
        goal = (int(gx), int(gy))
        ref = dijkstra(graph, indices=[gy * n + gx], min_only=True).reshape(n, n)
        if np.isfinite(ref).sum() > 0.5 * len(free):
            break
    f = DistanceField(g, [goal])
    weights = np.where(g.free, 1.0, np.inf).astype(np.float32)
    ours, theirs, cut = [], [], 0
    tried = 0
    while len(ours) < samples and tried < 50 * samples:
        tried += 1
        x, y = rng.integers(n, size=2)
        if not np.isfinite(ref[y, x]) or ref[y, x] < n / 4:
            continue
        p = np.array(f.path((x, y)))
        steps = np.diff(p, axis=0)
        ours.append(float(octile(steps[:, 0], steps[:, 1]).sum()) / ref[y, x])
        q = pyastar2d.astar_path(weights, (y, x), (goal[1], goal[0]), allow_diagonal=True)
        if q is not None:
            qs = np.diff(q, axis=0)
            theirs.append(float(octile(qs[:, 1], qs[:, 0]).sum()) / ref[y, x])
            diag = (qs[:, 0] != 0) & (qs[:, 1] != 0)
            a, b = q[:-1][diag], q[1:][diag]
            cut += int(np.sum(~g.free[a[:, 0], b[:, 1]] | ~g.free[b[:, 0], a[:, 1]]))
    return {"n": n, "ours_max": max(ours), "ours_mean": float(np.mean(ours)),
            "astar_max": max(theirs) if theirs else float("nan"),
            "astar_mean": float(np.mean(theirs)) if theirs else float("nan"),
            "corner_cuts": cut, "paths": len(ours)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short smoke run (64^2 and 128^2)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    import pyastar2d

    rng = np.random.default_rng(args.seed)
    sizes = (64, 128) if args.quick else (64, 128, 256, 512)
    counts = (1, 10) if args.quick else (1, 10, 50, 200)
    frames = 10 if args.quick else 40
    repeats = 3 if args.quick else 10

    print("## 1. one new obstacle: incremental update vs full recompute (median ms)")
    print(f"{'grid':>8} {'ours inc':>9} {'p95':>7} {'cells':>7} {'ours full':>10} "
          f"{'scipy full':>11} {'(dijkstra)':>11} {'speedup':>8} {'vs dij':>7} {'max err':>8}")
    for n in sizes:
        r = bench_update(n, repeats, rng)
        print(f"{n:>5}^2 {r['ours_inc'] * 1e3:9.2f} {r['ours_inc_p95'] * 1e3:7.2f} "
              f"{r['touched']:7.0f} {r['ours_full'] * 1e3:10.1f} {r['scipy_full'] * 1e3:11.2f} "
              f"{r['scipy_dij'] * 1e3:11.2f} {r['scipy_full'] / r['ours_inc']:7.1f}x "
              f"{r['scipy_dij'] / r['ours_inc']:6.1f}x {r['err']:8.1e}")
    print()
    print("## 2. per-frame step, 4 shared goals (ms); A* = pyastar2d per character per frame")
    print(f"{'grid':>8} {'chars':>6} {'step':>7} {'p95':>7} {'+obstacle':>10} {'A* replan':>10} "
          f"{'speedup':>8} {'fields':>7} {'min sep':>8} {'overlap':>8}")
    for n in sizes:
        for c in counts:
            r = bench_step(n, c, frames, rng, pyastar2d)
            mark = "~" if r["astar_scaled"] else " "
            print(f"{n:>5}^2 {c:6d} {r['step'] * 1e3:7.2f} {r['p95'] * 1e3:7.2f} "
                  f"{r['add'] * 1e3:10.2f} {mark}{r['astar'] * 1e3:9.2f} "
                  f"{r['astar'] / r['step']:7.1f}x {r['fields']:7d} "
                  f"{r['minsep'] if np.isfinite(r['minsep']) else float('nan'):8.3f} "
                  f"{'none' if r['ok'] else 'YES':>8}")
    print("  (min sep must be >= 2 x radius = 0.700 m; 'none' = no overlap in any frame)")
    print()
    print("## 3. path length / octile optimum (before smoothing)")
    print(f"{'grid':>8} {'paths':>6} {'ours max':>9} {'ours mean':>10} {'A* max':>8} "
          f"{'A* mean':>8} {'A* corner cuts':>15}")
    for n in sizes[:3]:
        r = bench_paths(n, rng, pyastar2d, samples=10 if args.quick else 30)
        print(f"{n:>5}^2 {r['paths']:6d} {r['ours_max']:9.4f} {r['ours_mean']:10.4f} "
              f"{r['astar_max']:8.4f} {r['astar_mean']:8.4f} {r['corner_cuts']:15d}")
    print("  (A* ratios below 1 come from illegal corner cuts; above 1 from its diagonal cost = 1)")
    return 0


if __name__ == "__main__":
    sys.exit(record.run_main(main, "bench_planner", "./run python bench/bench_planner.py"))
