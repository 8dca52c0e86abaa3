"""Goal seeking for the simulation: goal points, shared distance fields, string pulling.

:class:`GoalSeeking` is a mixin of :class:`~.simulation.Simulation`. Goal seekers are grouped
by goal so that one :class:`~.distance_field.DistanceField` serves every character heading
there; a character whose goal is unreachable heads for the closest reachable cell (its own
``('point', cell)`` goal) and back to the real goal as soon as the map lets it through.
"""
from __future__ import annotations

import math

import numpy as np

from . import steering
from .distance_field import DistanceField
from .model import GOAL, IDLE, NavState, StepFrame

__all__ = ["GoalSeeking"]

LOOK_AHEAD = 16  # cells down the field: the farthest string-pulling candidate, and the
# distance from which a seeker aims at the goal point itself
FALLBACK_RETRY = 1.0  # seconds between searches for a better closest reachable cell
PROGRESS = 0.2  # cells of field distance that count as progress (deadlock detection)


class GoalSeeking:
    """Mixin: the goal-seeker phase of :class:`~.simulation.Simulation` (not usable alone)."""

    # -- free cells and goal points ----------------------------------------------------------
    def _free_cells(self) -> np.ndarray:
        if self._free_cells_cache is None or self._free_cells_cache[0] != self.plan_version:
            ys, xs = np.nonzero(self.plan.free)
            self._free_cells_cache = (self.plan_version, np.stack([xs, ys], 1))
        return self._free_cells_cache[1]

    def _nearest_free(self, points: np.ndarray) -> np.ndarray | None:
        """Nearest free planning cell (x, y) for each (m, 2) cell; None if no free cell."""
        free = self._free_cells()
        if len(free) == 0:
            return None
        out = np.empty((len(points), 2), dtype=np.int64)
        for k, (x, y) in enumerate(points):
            d2 = (free[:, 0] - x) ** 2 + (free[:, 1] - y) ** 2
            out[k] = free[int(np.argmin(d2))]
        return out

    def _snap(self, cell: tuple[int, int]) -> tuple[int, int] | None:
        """The cell itself if free, else the nearest free planning cell (None: no free cell)."""
        if self.plan.free[cell[1], cell[0]]:
            return cell
        key = (cell, self.plan_version)
        got = self._snap_cache.get(key, False)
        if got is False:
            near = self._nearest_free(np.array([cell]))
            got = None if near is None else (int(near[0, 0]), int(near[0, 1]))
            if len(self._snap_cache) > 256:
                self._snap_cache.clear()
            self._snap_cache[key] = got
        return got

    def _goal_point(self, key: tuple):
        """Grid cell and world point of a goal key, with a note on any bad input.

        Returns (cell, xy, note, None), or (None, None, text, state) when the goal cannot be
        used: it no longer exists (GOAL_GONE) or the grid has no free cell (NO_FREE_CELL)."""
        plan = self.plan
        kind = key[0]
        note = ""
        if kind == "target":
            name = key[1]
            if name in self.targets:
                xy = self.targets[name]
            else:
                ob = self._effective_obstacles().get(name)
                if ob is None:
                    return None, None, f"target {name} no longer exists: stopped", NavState.GOAL_GONE
                xy = ob.center
        elif kind == "follow":
            xy = tuple(self._pos[key[1]])
        else:
            xy = plan.cell_to_world(key[1])
        x0, y0, x1, y1 = plan.extent
        cxy = (min(max(xy[0], x0), x1), min(max(xy[1], y0), y1))
        if abs(cxy[0] - xy[0]) > 1e-9 or abs(cxy[1] - xy[1]) > 1e-9:
            note = "target outside the grid: going to the nearest grid point"
        cell = plan.world_to_cell(cxy)
        cell = (min(max(cell[0], 0), plan.width - 1), min(max(cell[1], 0), plan.height - 1))
        snapped = self._snap(cell)
        if snapped is None:
            return None, None, "no free cell on the grid: standing still", NavState.NO_FREE_CELL
        if snapped != cell:
            note = "target inside an obstacle: going to the nearest free cell"
            cxy = plan.cell_to_world(snapped)
        return snapped, np.array(cxy, dtype=np.float64), note, None

    # -- fields ------------------------------------------------------------------------------
    def _field_for(self, key: tuple, cell: tuple[int, int], slack: int = 0) -> DistanceField:
        cfg = self.config
        f = self._fields.get(key)
        if f is None:
            f = DistanceField(self.plan, [cell], max_step=cfg.max_step, max_slope=cfg.max_slope)
            self._fields[key] = f
            self._field_version[key] = self.plan_version
            return f
        g = f.goals
        old = (int(g[0, 0]), int(g[0, 1])) if len(g) else None
        # a followed character drags its field along only when it has moved ``slack`` cells,
        # so a walking leader does not cost a full recompute every frame
        moved = (old is None or max(abs(old[0] - cell[0]), abs(old[1] - cell[1])) > slack
                 or not self.plan.free[old[1], old[0]])
        if moved:
            f.set_goals([cell])
        if moved or self._field_version.get(key) != self.plan_version:
            f.update()
            self._field_version[key] = self.plan_version
        return f

    def _closest_reachable(self, start: tuple[int, int], goal: tuple[int, int]):
        cfg = self.config
        reach = DistanceField(self.plan, [start], max_step=cfg.max_step,
                              max_slope=cfg.max_slope).distances
        ys, xs = np.nonzero(np.isfinite(reach))
        if len(xs) == 0:
            return start
        d2 = (xs - goal[0]) ** 2 + (ys - goal[1]) ** 2
        k = np.lexsort((reach[ys, xs], d2))[0]
        return (int(xs[k]), int(ys[k]))

    # -- string pulling ----------------------------------------------------------------------
    def _visible(self, p0: np.ndarray, p1: np.ndarray, samples: int) -> np.ndarray:
        """Straight segments p0 -> p1 (m, 2) stay on free planning cells (and off walls)."""
        cfg = self.config
        return steering.visible(self.plan, self._flat_ground, cfg.max_step, cfg.max_slope,
                                p0, p1, samples)

    def _marks(self) -> tuple[int, ...]:
        smooth = self.config.smoothing == "string_pull" and self.config.heading_mode == "smooth"
        return (1, 2, 4, 8, LOOK_AHEAD) if smooth else (1,)

    def _candidates(self, f: DistanceField, idx: np.ndarray, cx, cy) -> np.ndarray:
        """World points 1, 2, 4, 8, 16 steps down the field from each character's cell
        (just the next cell in octant mode or without smoothing): (marks, len(idx), 2)."""
        plan = self.plan
        marks = self._marks()
        wx, wy = cx[idx], cy[idx]
        out = np.empty((len(marks), len(idx), 2))
        done = 0
        for k, m in enumerate(marks):
            wx, wy = f.next_cells(wx, wy, m - done)
            done = m
            out[k, :, 0] = plan.origin[0] + wx * plan.cell_size
            out[k, :, 1] = plan.origin[1] + wy * plan.cell_size
        return out

    def _string_pull(self, J, cand, goal, stop, desired, stop_at) -> None:
        """Look-ahead string pulling for the goal seekers ``J``: aim at the farthest
        candidate in straight line of sight, or at the goal point itself when it is in
        sight (``goal`` rows of NaN: too far to try)."""
        pos = self._pos[J]
        best = cand[0].copy()
        for k, m in enumerate(self._marks()[1:], 1):
            vis = self._visible(pos, cand[k], 2 * m + 1)
            best[vis] = cand[k][vis]
        near = np.nonzero(np.isfinite(goal[:, 0]))[0]
        if len(near):
            vis = self._visible(pos[near], goal[near], 2 * LOOK_AHEAD + 1)
            hit = near[vis]
            best[hit] = goal[hit]
            s = hit[stop[hit]]
            stop_at[J[s]] = goal[s]
        desired[J] = best - pos

    # -- the phase ---------------------------------------------------------------------------
    def _seek_goals(self, fr: StepFrame) -> None:
        """Phase: every goal seeker aims down its goal's field (grouped by goal)."""
        seek = []
        for key, members in self._group_goal_seekers(fr).items():
            got = self._seek_group(fr, key, members)
            if got is not None:
                seek.append(got)
        if seek:
            J, cand, goal, stop = zip(*seek, strict=True)
            # the line-of-sight tests run once for all groups
            self._string_pull(np.concatenate(J), np.concatenate(cand, axis=1),
                              np.concatenate(goal), np.concatenate(stop),
                              fr.desired, fr.stop_at)

    def _group_goal_seekers(self, fr: StepFrame) -> dict[tuple, list[int]]:
        """Goal seekers by active goal key; drops the fields nobody uses any more."""
        groups: dict[tuple, list[int]] = {}
        keep = set()
        cx, cy = fr.cx, fr.cy
        for i in np.nonzero(fr.mode == GOAL)[0]:
            real = self._goal_key[i]
            if self._active_key[i] != real:
                # heading for the closest reachable cell: back to the real goal as soon as the
                # map lets it through; look for a better fallback when the map changed
                keep.add(real)
                rf = self._fields.get(real)
                if rf is not None and self._field_version.get(real) != self.plan_version:
                    cell = self._goal_point(real)[0]
                    if cell is not None:
                        rf = self._field_for(real, cell)
                if rf is not None and math.isfinite(rf.distances[cy[i], cx[i]]):
                    self._active_key[i] = real
                    self._fallback_version[i] = -1
                elif (self._fallback_version[i] != self.plan_version
                      and self.time - self._fallback_time[i] >= FALLBACK_RETRY):
                    self._active_key[i] = real  # recomputed in _seek_group
                    self._fallback_version[i] = -1
            groups.setdefault(self._active_key[i], []).append(int(i))
        for key in list(self._fields):
            if key not in groups and key not in keep:
                del self._fields[key]
        return groups

    def _seek_group(self, fr: StepFrame, key: tuple, members: list[int]):
        """The seekers ``members`` of goal ``key``: arrivals, fallbacks, progress. Returns the
        string-pulling input (indices, candidates, goal points, stop flags) of those still
        walking, or None."""
        idx = np.array(members)
        cell, gpt, note, failed = self._goal_point(key)
        if cell is None:
            for i in members:
                self._say(i, failed, note)
                if key[0] == "target" and failed is NavState.GOAL_GONE:
                    fr.mode[i] = IDLE
            return None
        pos, cx, cy = fr.pos, fr.cx, fr.cy
        f = self._field_for(key, cell, self._goal_slack(key, gpt, pos[idx]))
        dist = f.distances[cy[idx], cx[idx]]
        eu = np.hypot(gpt[0] - pos[idx, 0], gpt[1] - pos[idx, 1])
        follow = key[0] == "follow"
        arrived = self._arrived_mask(members, idx, gpt, eu, follow)
        here = fr.free_here[idx]
        for k in np.nonzero(arrived & here)[0]:
            self._arrive(members[k], key, note, follow)
        for k in np.nonzero(~np.isfinite(dist) & here & ~arrived)[0]:
            i = members[k]
            fb = self._closest_reachable((int(cx[i]), int(cy[i])), cell)
            self._active_key[i] = ("point", fb)
            self._fallback_version[i] = self.plan_version
            self._fallback_time[i] = self.time
            self._say(i, NavState.UNREACHABLE,
                      f"target unreachable: going to the closest reachable cell {fb}")
        go = np.isfinite(dist) & here & ~arrived
        if not go.any():
            return None
        J = idx[go]
        dj = dist[go]
        cand = self._candidates(f, J, cx, cy)
        # the last stretch aims at the goal point itself
        g = np.full((len(J), 2), np.nan)
        g[dj <= LOOK_AHEAD] = gpt
        stop = np.full(len(J), not follow)
        fr.want[J] = fr.base[J]
        self._track_progress(J, dj, follow, fr.base)
        if key[0] != "point":
            if follow:
                state, msg = NavState.FOLLOWING, f"following {self._goal[J[0]]}"
            else:
                state = NavState.GOING
                msg = f"going to {self._goal[J[0]]}" + (f" ({note})" if note else "")
            for i in J[(self._side_left[J] <= 0) & (self._yield_left[J] <= 0)]:
                self._say(i, state, msg)
        return J, cand, g, stop

    def _goal_slack(self, key: tuple, gpt: np.ndarray, pos: np.ndarray) -> int:
        """How many cells a moving goal may drift before its field is re-goaled.

        A moving goal (a walking leader, a target dragged in the viewport) costs a full
        recompute each time its cell moves. Far characters do not need its exact cell: they
        aim at the goal point itself once it is in sight, so the field is re-goaled only
        after the goal moved a quarter of the gap (a leader: at least 2 cells)."""
        if key[0] not in ("follow", "target"):
            return 0
        gap = np.hypot(gpt[0] - pos[:, 0], gpt[1] - pos[:, 1]).min() / self.plan.cell_size
        return max(2 if key[0] == "follow" else 0, int(0.25 * gap))

    def _arrived_mask(self, members: list[int], idx: np.ndarray, gpt: np.ndarray,
                      eu: np.ndarray, follow: bool) -> np.ndarray:
        """Which of the seekers ``idx`` (straight-line distances ``eu`` to the goal) count as
        arrived this step."""
        cfg = self.config
        pos = self._pos
        arrived = eu <= (cfg.follow_distance if follow else cfg.arrive_distance)
        if follow:
            return arrived
        # only one character fits on the goal point: the others settle around it,
        # next to someone who already arrived and stands closer to the goal
        gkey = self._goal_key[members[0]]
        settled = np.array([j for j in np.nonzero(self._arrived)[0]
                            if self._goal_key[j] == gkey], dtype=np.int64)
        if len(settled):
            crowd = cfg.arrive_distance + 3.0 * cfg.radius * math.sqrt(len(settled) + 1)
            sd = np.hypot(pos[idx, None, 0] - pos[None, settled, 0],
                          pos[idx, None, 1] - pos[None, settled, 1])
            seu = np.hypot(gpt[0] - pos[settled, 0], gpt[1] - pos[settled, 1])
            touching = ((sd < 2.0 * cfg.radius + 0.3) & (seu[None, :] < eu[:, None])).any(1)
            arrived |= touching & (eu <= crowd)
        # close to the goal but hemmed in for a while: that is as close as it gets
        arrived |= ((self._stall[idx] > cfg.deadlock_steps // 2)
                    & (eu <= 2.0 * cfg.radius + cfg.arrive_distance))
        return arrived

    def _arrive(self, i: int, key: tuple, note: str, follow: bool) -> None:
        """Character ``i`` reached goal ``key`` (``note``: what was wrong with the goal)."""
        if follow:
            self._say(i, NavState.CLOSE_BEHIND, f"following {self._goal[i]} (close behind)")
            return
        self._heading_target[i] = self._heading[i]
        if key[0] == "point":
            # stays on its goal, standing: it walks on if the target opens up
            self._say(i, NavState.UNREACHABLE,
                      f"target unreachable: stopped at closest reachable cell {key[1]}")
        else:
            self._mode[i] = IDLE
            self._arrived[i] = True
            self._say(i, NavState.ARRIVED,
                      f"arrived at {self._goal[i]}" + (f" ({note})" if note else ""))

    def _track_progress(self, J: np.ndarray, dj: np.ndarray, follow: bool,
                        base: np.ndarray) -> None:
        """Deadlock detection: no progress along the field for ``deadlock_steps`` steps."""
        improved = dj < self._best[J] - PROGRESS
        if follow:  # the goal moves: progress is moving at all, not getting closer
            improved = self._speed[J] > 0.3 * base[J]
        self._best[J] = np.where(improved, dj, self._best[J])
        self._stall[J] = np.where(improved, 0, self._stall[J] + 1)
        for i in J[self._stall[J] > self.config.deadlock_steps]:
            self.deadlocks += 1
            self._stall[i] = 0
            self._best[i] = np.inf
            self._resolve_deadlock(int(i))
