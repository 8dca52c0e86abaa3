"""Multi-character navigation: the stepping code shared by the modal operator and the bake.

The Blender side gathers the scene (obstacle boxes, target empties, ground heights) and calls
:class:`Simulation` once per frame; this package owns every decision about where characters go.
It works directly in Blender ground coordinates: x, y on the ground plane, z up, metres.

Design:

* One :class:`~voice_anim.navigation.distance_field.DistanceField` per *goal* (a named target, a
  followed character, or a private "closest reachable cell"), shared by every character heading
  there, so the planning cost grows with the number of goals, not of characters
  (:mod:`.goals`).
* Obstacles are rasterized onto a planning grid inflated by ``radius + clearance`` (the
  safety border), so a character centre on a free planning cell never touches an obstacle.
  ``set_obstacles`` diffs the obstacle list against the previous frame and the fields update
  incrementally.
* Stepping is vectorized over characters, one method per phase (:meth:`Simulation._step_once`):
  look-ahead string pulling along the field's parent pointers, turn-rate-limited heading (or
  45-degree octant steps), a local avoidance term (keep right, lower numbers have priority),
  and a hard non-overlap constraint (of two characters that would overlap, the one that walked
  into the other stays where it was); the constraints are in :mod:`.steering`.
* Deadlocks: a character whose field distance has not dropped for ``deadlock_steps`` steps
  is stuck. If someone stands in its way, the lower-priority one of the two (or the one
  standing idle) backs off, stepping out of the other's line where there is room; in a dead
  end the roles swap; a character pushed off the spot it had arrived at walks back. With
  nobody in the way it side-steps for a second.
* Commands (:mod:`.command_table`) are a table from action name to handler, with undo.
* Bad input never raises from ``step``: an unreachable goal sends the character to the
  closest reachable cell (and on when the map opens), a character inside an obstacle or its
  border steps out to the nearest free cell, goals inside obstacles snap to the nearest free
  cell, starts outside the grid are clamped, and a grid with no free cell leaves everyone
  standing with a state that says so (:class:`~.model.NavState`).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import PlannerError
from ..limits import MAX_CHARACTERS, MAX_STEP_DT, check
from . import steering
from .command_table import CommandTable
from .distance_field import DistanceField
from .goals import GoalSeeking
from .grid import Grid
from .locomotion import choose_clips
from .model import (
    FREE,
    GOAL,
    IDLE,
    PLAY,
    CharacterState,
    NavState,
    ObstacleSpec,
    SimConfig,
    StepFrame,
    same_box,
    wrap_angle,
)

__all__ = ["ObstacleSpec", "CharacterState", "NavState", "SimConfig", "Simulation"]

# Deadlocks (seconds, metres): how long a side-step lasts and how a back-off ends.
SIDE_STEP_TIME = 1.0
SIDE_STEP_ANGLE = math.radians(75.0)  # veer off the wanted direction while side-stepping
BACK_OFF_TIME = 1.0  # at least this long, and on while the other one is close
BACK_OFF_CLEAR = 1.2  # gap between the discs at which the other one counts as passed
BACK_OFF_GIVE_UP = 15.0
MAX_SWAPS = 3  # dead ends: how often a pair may swap who backs off



class Simulation(CommandTable, GoalSeeking):
    """Several characters walking over one grid; call :meth:`step` once per frame.

    Typical frame (modal operator or bake)::

        sim.set_obstacles(specs)            # full list; the sim diffs it
        sim.set_targets({"target": (x, y)}) # named goal points (empties)
        for cmd in due_commands:
            message = sim.apply(cmd)        # PlannerError on invalid commands
        states = sim.step(1.0 / fps)        # list[CharacterState], in add order

    ``grid`` gives the extent, cell size, static walls (``grid.free``) and ground heights; the
    simulation keeps its own inflated planning grid (:attr:`plan`). Obstacles added by the
    ``add_obstacle`` command live in :attr:`added_obstacles` (the Blender side may mirror them
    as objects; a scene obstacle with the same name replaces them). Scene obstacles removed by
    ``remove_obstacle`` are listed in :attr:`removed_obstacles` and ignored by later
    ``set_obstacles`` calls. ``cursor_xy`` (settable) is where ``"at": "cursor"`` drops one.
    """

    def __init__(self, grid: Grid, config: SimConfig | None = None):
        self.grid = grid
        self.config = config or SimConfig()
        cfg = self.config
        if cfg.heading_mode not in ("smooth", "octant"):
            raise PlannerError(f"SimConfig.heading_mode must be 'smooth' or 'octant', "
                               f"got {cfg.heading_mode!r}")
        self.margin = cfg.radius + cfg.clearance
        self.plan = Grid(grid.width, grid.height, grid.cell_size, grid.origin)
        self.plan.heights[:] = grid.heights
        self._flat_ground = bool((grid.heights == grid.heights.flat[0]).all())
        # static walls of the user's grid, inflated by the safety margin
        self._base_free = grid.free & ~grid.clearance(self.margin)
        self._cover = np.zeros((grid.height, grid.width), dtype=np.int32)
        self._obstacle_cells: dict[str, tuple[ObstacleSpec, np.ndarray]] = {}
        self.plan.free[:] = self._base_free
        self.plan_version = 0
        self.scene_obstacles: list[ObstacleSpec] = []
        self._scene_signature: tuple | None = None
        self._extra_signature: tuple | None = None
        self.added_obstacles: list[ObstacleSpec] = []
        self.removed_obstacles: set[str] = set()
        self.targets: dict[str, tuple[float, float]] = {}
        self.cursor_xy: tuple[float, float] | None = None
        self._fields: dict[tuple, DistanceField] = {}
        self._field_version: dict[tuple, int] = {}
        self._pair_cache = None
        self._free_cells_cache: tuple[int, np.ndarray] | None = None
        self._snap_cache: dict = {}
        self._undo: list[tuple[str, dict]] = []
        self._added_count = 0
        self.time = 0.0
        self.deadlocks = 0  # deadlocks detected (and side-stepped) so far
        self._names: list[str] = []
        n0 = 0
        self._pos = np.zeros((n0, 2))
        self._z = np.zeros(n0)
        self._heading = np.zeros(n0)
        self._heading_target = np.zeros(n0)
        self._speed = np.zeros(n0)
        self._ang_speed = np.zeros(n0)
        self._grade = np.zeros(n0)
        self._run = np.zeros(n0, dtype=bool)
        self._factor = np.ones(n0)
        self._mode = np.zeros(n0, dtype=np.int64)
        self._selected = np.zeros(n0, dtype=bool)
        self._arrived = np.zeros(n0, dtype=bool)
        self._play_left = np.zeros(n0)
        self._best = np.full(n0, np.inf)
        self._stall = np.zeros(n0, dtype=np.int64)
        self._side_left = np.zeros(n0)
        self._side_sign = np.ones(n0)
        self._yield_left = np.zeros(n0)  # seconds left backing off after a deadlock
        self._yield_from = np.zeros(n0, dtype=np.int64)  # ...away from this character
        self._yield_total = np.zeros(n0)
        self._swaps = np.zeros(n0, dtype=np.int64)
        self._yield_start = np.zeros((n0, 2))
        self._priority = np.zeros(n0)
        self._goal: list[str | None] = []
        self._goal_key: list[tuple | None] = []
        self._active_key: list[tuple | None] = []
        self._fallback_version: list[int] = []
        self._fallback_time = np.zeros(n0)
        self._play: list[str | None] = []
        self._status: list[str] = []
        self._clips: list[str] = []
        self._rates = np.zeros(n0)
        self._state: list[NavState] = []

    # -- scene input -------------------------------------------------------------------------
    def add_character(self, name: str, position_xy: tuple[float, float],
                      heading: float = 0.0) -> int:
        """Add a character; returns its 1-based number (as in "select character one").

        A start outside the grid is moved to the nearest grid point; a start overlapping
        another character is moved to the nearest spot that does not (status says so)."""
        state, status = NavState.IDLE, "idle"
        check("characters", len(self._names) + 1, MAX_CHARACTERS, PlannerError)
        xy = np.array([float(position_xy[0]), float(position_xy[1])])
        if not np.isfinite(xy).all() or not math.isfinite(float(heading)):
            raise PlannerError(f"add_character({name!r}): position {tuple(xy)} and heading "
                               f"{heading} must be finite numbers")
        x0, y0, x1, y1 = self.grid.extent
        clamped = np.array([min(max(xy[0], x0), x1), min(max(xy[1], y0), y1)])
        if not np.allclose(clamped, xy):
            status = (f"started outside the grid at ({xy[0]:.2f}, {xy[1]:.2f}): moved to "
                      f"({clamped[0]:.2f}, {clamped[1]:.2f})")
            xy = clamped
            state = NavState.START_MOVED
        if len(self._names) and self._overlaps(xy):
            xy = self._free_spot_near(xy)
            state = NavState.START_MOVED
            status = f"start overlapped another character: moved to ({xy[0]:.2f}, {xy[1]:.2f})"
            if self._overlaps(xy):
                status = ("start overlaps another character and the grid has no room left: "
                          "they will push apart")
        i = len(self._names)
        self._names.append(str(name))
        self._pos = np.vstack([self._pos, xy[None, :]])
        self._z = np.append(self._z, float(self.plan.height_at(xy[None, :])[0]))
        self._heading = np.append(self._heading, float(heading))
        self._heading_target = np.append(self._heading_target, float(heading))
        for attr, val in (("_speed", 0.0), ("_ang_speed", 0.0), ("_grade", 0.0),
                          ("_factor", 1.0), ("_play_left", 0.0), ("_best", np.inf),
                          ("_side_left", 0.0), ("_side_sign", 1.0 if i % 2 == 0 else -1.0),
                          ("_priority", float(i)), ("_rates", 1.0)):
            setattr(self, attr, np.append(getattr(self, attr), val))
        self._run = np.append(self._run, False)
        self._yield_left = np.append(self._yield_left, 0.0)
        self._yield_from = np.append(self._yield_from, 0)
        self._yield_total = np.append(self._yield_total, 0.0)
        self._swaps = np.append(self._swaps, 0)
        self._yield_start = np.vstack([self._yield_start, xy[None, :]])
        self._arrived = np.append(self._arrived, False)
        self._mode = np.append(self._mode, IDLE)
        self._stall = np.append(self._stall, 0)
        self._selected = np.append(self._selected, i == 0)
        if i > 0 and not self._selected[:i].any():
            self._selected[i] = True
        self._goal.append(None)
        self._goal_key.append(None)
        self._active_key.append(None)
        self._fallback_version.append(-1)
        self._fallback_time = np.append(self._fallback_time, -np.inf)
        self._play.append(None)
        self._status.append(status)
        self._state.append(state)
        self._clips.append("idle")
        return i + 1

    def set_obstacles(self, obstacles: list[ObstacleSpec]) -> None:
        """Give the full obstacle list of this frame; only the obstacles that appeared, moved,
        changed size or disappeared are re-rasterized, and the fields update incrementally."""
        signature = tuple((ob.name, tuple(ob.center), tuple(ob.size), ob.angle)
                          for ob in obstacles)
        if signature == self._scene_signature:
            return  # the same boxes as last frame: nothing to diff
        self._scene_signature = signature
        self.scene_obstacles = list(obstacles)
        self._sync_obstacles()

    def set_targets(self, targets: dict[str, tuple[float, float]]) -> None:
        """Named goal points; ``"target"`` is the default name used by "go to the target"."""
        out = {str(k): (float(v[0]), float(v[1])) for k, v in targets.items()}
        bad = [k for k, v in out.items() if not (math.isfinite(v[0]) and math.isfinite(v[1]))]
        if bad:
            raise PlannerError(f"set_targets: target {bad[0]!r} is at {out[bad[0]]}; positions "
                               "must be finite numbers")
        self.targets = out

    def set_heights(self, heights: np.ndarray) -> None:
        """Ground height per grid point, shape (H, W) (from ray casts); root z follows it and
        edges steeper than ``max_step`` / ``max_slope`` become walls."""
        heights = np.asarray(heights, dtype=np.float64)
        if heights.shape != self.plan.heights.shape:
            raise PlannerError(f"set_heights: expected an array of shape "
                               f"{self.plan.heights.shape} (rows = grid height), got "
                               f"{heights.shape}")
        if not np.isfinite(heights).all():
            raise PlannerError("set_heights: heights contain NaN or inf (a ray cast missed the "
                               "ground?); fill the misses before passing them")
        self.plan.heights[:] = heights
        self.grid.heights[:] = heights
        self._flat_ground = bool((heights == heights.flat[0]).all())
        self._z = self.plan.height_at(self._pos) if len(self._names) else self._z
        self.plan_version += 1

    # -- queries -----------------------------------------------------------------------------
    @property
    def characters(self) -> list[str]:
        """Character names in add order (index + 1 = character number)."""
        return list(self._names)

    @property
    def selected(self) -> list[int]:
        """1-based numbers of the selected characters."""
        return [int(i) + 1 for i in np.nonzero(self._selected)[0]]

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) root positions x, y, z."""
        return np.column_stack([self._pos, self._z]) if len(self._names) else np.zeros((0, 3))

    @property
    def field_count(self) -> int:
        """Number of live distance fields (one per distinct goal)."""
        return len(self._fields)

    def fields(self) -> dict[tuple, DistanceField]:
        """The live distance fields by goal key (``('target', name)``, ``('follow', index)``,
        ``('point', (x, y))``), e.g. for the viewport overlay or to read ``field.stats``."""
        return dict(self._fields)

    def path_of(self, number: int) -> np.ndarray:
        """The grid path (before smoothing) character ``number`` (1-based) is following, as an
        (k, 2) array of world x, y points from its cell to its goal; empty when it has none."""
        if not 1 <= number <= len(self._names):
            raise PlannerError(f"path_of({number}): there are {len(self._names)} characters")
        i = number - 1
        f = self._fields.get(self._active_key[i]) if self._mode[i] == GOAL else None
        if f is None:
            return np.zeros((0, 2))
        cell = self.plan.world_to_cell(self._pos[i])
        cell = (min(max(cell[0], 0), self.plan.width - 1),
                min(max(cell[1], 0), self.plan.height - 1))
        cells = np.array(f.path(cell), dtype=np.float64).reshape(-1, 2)
        return np.asarray(self.plan.origin) + cells * self.plan.cell_size

    def states(self) -> list[CharacterState]:
        """Current states without stepping (fresh objects; positions do not alias the sim)."""
        if not self._names:
            return []
        P = np.column_stack([self._pos, self._z])  # a new array: rows are safe to hand out
        return [CharacterState(name=name, position=p, heading=h, speed=v, clip=c, clip_rate=r,
                               goal=g, state=code, status=st, selected=sel)
                for name, p, h, v, c, r, g, code, st, sel in zip(
                    self._names, P, self._heading.tolist(), self._speed.tolist(), self._clips,
                    self._rates.tolist(), self._goal, self._state, self._status,
                    self._selected.tolist(), strict=True)]

    def obstacle_spawn_point(self, where: str = "front",
                             cursor_xy: tuple[float, float] | None = None) -> tuple[float, float]:
        """Where "add an obstacle" puts it: ``obstacle_distance`` metres in front of the first
        selected character (``'front'``), or at the 3D cursor (``'cursor'``)."""
        if where == "cursor":
            cur = cursor_xy if cursor_xy is not None else self.cursor_xy
            if cur is None:
                raise PlannerError('add_obstacle at "cursor": no cursor position was given; '
                                   "pass cursor_xy or set Simulation.cursor_xy")
            return (float(cur[0]), float(cur[1]))
        if where != "front":
            raise PlannerError(f"obstacle spawn point must be 'front' or 'cursor', got {where!r}")
        if not self._names:
            x0, y0, x1, y1 = self.grid.extent
            return (0.5 * (x0 + x1), 0.5 * (y0 + y1))
        sel = np.nonzero(self._selected)[0]
        i = int(sel[0]) if len(sel) else 0
        h = self._heading[i]
        dist = self.config.obstacle_distance
        return (float(self._pos[i, 0] + dist * math.cos(h)),
                float(self._pos[i, 1] + dist * math.sin(h)))

    # -- obstacles ---------------------------------------------------------------------------
    def _effective_obstacles(self) -> dict[str, ObstacleSpec]:
        out: dict[str, ObstacleSpec] = {}
        for ob in self.added_obstacles:
            out[ob.name] = ob
        for ob in self.scene_obstacles:
            if ob.name not in self.removed_obstacles:
                out[ob.name] = ob
        return out

    def _sync_obstacles(self) -> None:
        """Diff the effective obstacle list against the rasterized one; touch only changes."""
        want = self._effective_obstacles()
        cover = self._cover
        changed = False
        for name in list(self._obstacle_cells):
            spec, cells = self._obstacle_cells[name]
            new = want.get(name)
            if new is not None and same_box(spec, new):
                continue
            cover[cells[:, 1], cells[:, 0]] -= 1
            del self._obstacle_cells[name]
            changed = True
        for name, spec in want.items():
            if name in self._obstacle_cells:
                continue
            if not (spec.size[0] > 0 and spec.size[1] > 0):
                continue  # a degenerate box blocks nothing
            cells = self.plan.footprint_cells(spec.center, spec.size, spec.angle,
                                              margin=self.margin)
            cover[cells[:, 1], cells[:, 0]] += 1
            self._obstacle_cells[name] = (spec, cells)
            changed = True
        if changed:
            new_free = self._base_free & (cover == 0)
            if not np.array_equal(new_free, self.plan.free):
                self.plan.free[:] = new_free
                self.plan_version += 1

    # -- helpers -----------------------------------------------------------------------------
    def _overlaps(self, xy: np.ndarray, exclude: int = -1) -> bool:
        if not len(self._names):
            return False
        d = np.hypot(self._pos[:, 0] - xy[0], self._pos[:, 1] - xy[1])
        if 0 <= exclude < len(d):
            d[exclude] = np.inf
        return bool((d < 2.0 * self.config.radius).any())

    def _free_spot_near(self, xy: np.ndarray) -> np.ndarray:
        r = self.config.radius
        x0, y0, x1, y1 = self.grid.extent
        reach = math.hypot(x1 - x0, y1 - y0)
        # first a spot on a free planning cell, else any spot inside the grid
        for need_free in (True, False):
            for rad in np.arange(r, reach + r, 0.5 * r):
                for a in np.linspace(0.0, 2 * math.pi, 16, endpoint=False):
                    p = np.array([xy[0] + rad * math.cos(a), xy[1] + rad * math.sin(a)])
                    if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1) or self._overlaps(p):
                        continue
                    cx, cy = self.plan.world_to_cell(p)
                    if self.plan.free[cy, cx] or not need_free:
                        return p
        return np.asarray(xy, dtype=np.float64)
    # -- stepping ----------------------------------------------------------------------------
    def step(self, dt: float) -> list[CharacterState]:
        """Advance every character by ``dt`` seconds and return their states.

        A long ``dt`` (skipped frames) is split into sub-steps of at most
        ``config.max_substep`` seconds, so nobody hops across an obstacle or another character.
        Raises PlannerError when ``dt`` is not a positive finite number.
        """
        dt = float(dt)
        if not dt > 0 or not math.isfinite(dt):
            raise PlannerError(f"step(dt): dt must be positive seconds, got {dt}")
        check("step(dt) seconds", dt, MAX_STEP_DT, PlannerError,
              hint="step a long pause in several calls")
        if not self._names:
            return []
        parts = max(1, int(math.ceil(dt / max(self.config.max_substep, 1e-3) - 1e-9)))
        for _ in range(parts):
            self._step_once(dt / parts)
        return self.states()

    def _step_once(self, dt: float) -> None:
        """One sub-step: each phase adds to the wanted moves, then everyone turns and moves."""
        self.time += dt
        extra = (tuple(map(id, self.added_obstacles)), frozenset(self.removed_obstacles))
        if extra != self._extra_signature:  # added_obstacles / removed_obstacles edited
            self._extra_signature = extra
            self._sync_obstacles()
        self._finish_play_clips(dt)
        fr = self._new_frame(dt)
        self._seek_goals(fr)
        self._walk_free(fr)
        self._step_out_of_obstacles(fr)
        self._back_off(fr)
        self._side_step(fr)
        u, has_dir, priority, pairs = self._avoid(fr)
        self._turn_and_move(fr, u, has_dir, priority, pairs)

    def _finish_play_clips(self, dt: float) -> None:
        """Finished play clips return to idle."""
        mode = self._mode
        play = mode == PLAY
        if play.any():
            self._play_left[play] -= dt
            for i in np.nonzero(play & (self._play_left <= 0))[0]:
                self._say(i, NavState.IDLE, f"idle (played {self._play[i]})")
                self._play[i] = None
                mode[i] = IDLE

    def _new_frame(self, dt: float) -> StepFrame:
        n = len(self._names)
        cfg = self.config
        cx, cy = self.plan.world_to_cells(self._pos)
        return StepFrame(dt=dt, pos=self._pos, mode=self._mode, cx=cx, cy=cy,
                         free_here=self.plan.free[cy, cx],
                         base=np.where(self._run, cfg.run_speed, cfg.walk_speed) * self._factor,
                         desired=np.zeros((n, 2)), want=np.zeros(n),
                         stop_at=np.full((n, 2), np.nan))

    def _walk_free(self, fr: StepFrame) -> None:
        """Phase: free walkers keep their heading and turn away from the safety border."""
        plan, cfg, mode = self.plan, self.config, fr.mode
        walkers = np.nonzero((mode == FREE) & fr.free_here)[0]
        if not len(walkers):
            return
        look = max(2.0 * plan.cell_size, cfg.radius + 0.5)
        ht = self._heading_target[walkers]
        # straight on first, then 22.5, 45 ... 180 degrees off, left before right
        offs = np.concatenate([[0.0], np.repeat(np.arange(1, 9) * (math.pi / 8), 2)
                               * np.tile([1.0, -1.0], 8)])
        cand = ht[:, None] + offs[None, :]
        px = fr.pos[walkers, 0, None] + look * np.cos(cand)
        py = fr.pos[walkers, 1, None] + look * np.sin(cand)
        x0, y0, x1, y1 = plan.extent
        inside = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
        qx, qy = plan.world_to_cells(np.stack([px, py], -1).reshape(-1, 2))
        ok = inside & plan.free[qy, qx].reshape(px.shape)
        first = np.argmax(ok, axis=1)
        has = ok.any(axis=1)
        for k, i in enumerate(walkers):
            if not has[k]:
                mode[i] = IDLE
                self._say(i, NavState.BOXED_IN, "boxed in by obstacles or the grid edge: stopped")
                continue
            if first[k] != 0:
                self._heading_target[i] = float(wrap_angle(cand[k, first[k]]))
                self._say(i, NavState.WALKING, "walking; turned away from an obstacle")
            th = self._heading_target[i]
            fr.desired[i] = (math.cos(th), math.sin(th))
            fr.want[i] = fr.base[i]

    def _step_out_of_obstacles(self, fr: StepFrame) -> None:
        """Phase: characters inside an obstacle or its safety border walk to the nearest
        free cell."""
        plan = self.plan
        for i in np.nonzero(~fr.free_here & (fr.mode != PLAY))[0]:
            near = self._snap((int(fr.cx[i]), int(fr.cy[i])))
            if near is None:
                self._say(i, NavState.NO_FREE_CELL, "no free cell on the grid: standing still")
                continue
            target = np.asarray(plan.origin) + np.asarray(near) * plan.cell_size
            fr.desired[i] = target - fr.pos[i]
            fr.want[i] = self.config.walk_speed
            fr.stop_at[i] = target
            self._say(i, NavState.STEPPING_OUT,
                      "inside an obstacle or its safety border: stepping out")

    def _back_off(self, fr: StepFrame) -> None:
        """Phase: after a deadlock, move away from the blocker, veering to one side, for as
        long as it is close (e.g. out of a corridor it cannot pass in)."""
        active, aways = self._backing_off(fr)
        if not active:
            return
        idx = np.array(active)
        dirs = steering.step_aside_directions(self._pos, idx, np.array(aways), self._side_sign,
                                              self.config.radius, self.plan, self._visible)
        for k, i in enumerate(idx):
            j = int(self._yield_from[i])
            if not np.isfinite(dirs[k, 0]):  # nowhere to go: the other one backs off
                self._swap_yield(int(i), j)
                continue
            fr.desired[i] = dirs[k]
            fr.want[i] = max(self.config.walk_speed * self._factor[i], fr.base[i])
            fr.stop_at[i] = np.nan
            self._say(i, NavState.BACKING_OFF,
                      f"deadlock: backing off to let character {j + 1} pass")

    def _backing_off(self, fr: StepFrame) -> tuple[list[int], list[np.ndarray]]:
        """End the back-offs that are done or failed; return the characters still backing
        off and their unit vectors away from the one they let pass."""
        cfg, pos, mode = self.config, fr.pos, fr.mode
        active, aways = [], []
        for i in np.nonzero(self._yield_left > 0)[0]:
            j = int(self._yield_from[i])
            away = pos[i] - pos[j]
            gap = float(np.hypot(away[0], away[1]))
            clear = 2.0 * cfg.radius + BACK_OFF_CLEAR
            self._yield_total[i] += fr.dt
            if ((gap > clear and self._yield_total[i] > BACK_OFF_TIME)
                    or self._yield_total[i] > BACK_OFF_GIVE_UP):
                self._yield_left[i] = 0.0
                if mode[i] == IDLE:
                    if self._arrived[i] and self._goal_key[i] is not None:
                        # it had arrived and was pushed off its spot: walk back
                        mode[i] = GOAL
                        self._arrived[i] = False
                        self._say(i, NavState.RETURNING, f"returning to {self._goal[i]}")
                    else:
                        self._say(i, NavState.IDLE, "idle (stepped aside)")
                continue
            moved = float(np.hypot(*(pos[i] - self._yield_start[i])))
            if self._yield_total[i] > 1.5 and moved < 0.3:
                self._swap_yield(i, j)  # boxed in (a dead end): the other one backs off
                continue
            self._yield_left[i] = max(self._yield_left[i] - fr.dt, 0.3 if gap < clear else 0.0)
            active.append(int(i))
            aways.append(away / max(gap, 1e-9))
        return active, aways

    def _side_step(self, fr: StepFrame) -> None:
        """Phase: after a deadlock with nobody in the way, veer off the wanted direction."""
        side = self._side_left > 0
        if side.any():
            a = self._side_sign[side] * SIDE_STEP_ANGLE
            dx, dy = fr.desired[side, 0], fr.desired[side, 1]
            fr.desired[side, 0] = dx * np.cos(a) - dy * np.sin(a)
            fr.desired[side, 1] = dx * np.sin(a) + dy * np.cos(a)
            self._side_left[side] -= fr.dt

    def _avoid(self, fr: StepFrame):
        """Phase: local avoidance (keep right of whoever is ahead, yield to higher priority).

        Returns the unit directions, the mask of characters that have one, the priorities and
        the close pairs (for the non-overlap constraint); slows ``fr.want``."""
        r = self.config.radius
        u, has_dir = steering.unit_directions(fr.desired)
        priority = steering.priorities(self._side_left, self._yield_left)
        max_move = float(fr.want.max(initial=0.0)) * fr.dt
        reach = max(steering.sensing_range(r), 2.0 * r + 2.0 * max_move + 0.1)
        pairs = steering.close_pairs(fr.pos, reach, self._triu(len(fr.pos)))
        fr.want = steering.avoid(u, has_dir, fr.want, priority, r, pairs)
        return u, has_dir, priority, pairs

    def _triu(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self._pair_cache is None or self._pair_cache[0] != n:
            self._pair_cache = (n, np.triu_indices(n, 1))
        return self._pair_cache[1]

    def _turn_and_move(self, fr: StepFrame, u, has_dir, priority, pairs) -> None:
        """Phase: turn-rate-limited heading (optionally 45-degree octants), then the move,
        kept on the grid and off the other characters; picks the clips."""
        cfg, dt, mode, pos = self.config, fr.dt, fr.mode, fr.pos
        n = len(pos)
        theta = np.where(has_dir, np.arctan2(u[:, 1], u[:, 0]), self._heading_target)
        theta = np.where((mode == PLAY) & ~has_dir, self._heading, theta)
        if cfg.heading_mode == "octant":
            theta = np.round(theta / (math.pi / 4)) * (math.pi / 4)
        err = wrap_angle(theta - self._heading)
        turn = np.clip(err, -cfg.turn_rate * dt, cfg.turn_rate * dt)
        heading = wrap_angle(self._heading + turn)
        after = wrap_angle(theta - heading)
        speed = fr.want * np.clip(np.cos(after), 0.0, 1.0)
        speed[np.abs(after) > math.pi / 2] = 0.0
        step_len = speed * dt
        lim = np.hypot(fr.stop_at[:, 0] - pos[:, 0], fr.stop_at[:, 1] - pos[:, 1])
        capped = np.isfinite(lim)
        step_len[capped] = np.minimum(step_len[capped], lim[capped])
        move = np.stack([np.cos(heading), np.sin(heading)], 1) * step_len[:, None]
        new = steering.keep_on_grid(self.plan, cfg.max_step, cfg.max_slope, pos, pos + move,
                                    fr.free_here)
        new = steering.no_overlap(pos, new, priority, pairs[0], pairs[1], cfg.radius,
                                  self.plan.extent)
        moved = np.hypot(new[:, 0] - pos[:, 0], new[:, 1] - pos[:, 1])
        z = self.plan.height_at(new)
        grade = np.where(moved > 1e-4, np.abs(z - self._z) / np.maximum(moved, 1e-9), 0.0)
        self._pos = new
        self._z = z
        self._ang_speed = turn / dt
        self._heading = heading
        self._speed = moved / dt
        self._grade = grade
        clips, rates = choose_clips(self._speed, self._ang_speed, grade, self._run,
                                    [self._play[i] if mode[i] == PLAY else None
                                     for i in range(n)],
                                    cfg.clip_speeds, cfg.turn_rate, cfg.uneven_threshold)
        self._clips = clips
        self._rates = rates

    # -- deadlocks ---------------------------------------------------------------------------
    def _resolve_deadlock(self, i: int) -> None:
        """Character ``i`` made no progress for ``deadlock_steps`` steps. If someone stands in
        its way, the lower-priority one of the two (higher number; a character standing idle
        always counts as lower) backs off; otherwise ``i`` side-steps for a second."""
        cfg = self.config
        d = np.hypot(self._pos[:, 0] - self._pos[i, 0], self._pos[:, 1] - self._pos[i, 1])
        d[i] = np.inf
        j = int(np.argmin(d)) if len(d) > 1 else -1
        if j < 0 or d[j] > 2.0 * cfg.radius + 1.0 or self._mode[j] == PLAY:
            self._side_left[i] = SIDE_STEP_TIME
            self._side_sign[i] = -self._side_sign[i]
            self._say(i, NavState.SIDE_STEPPING, "deadlock: side-stepping to let others pass")
            return
        j_idle = self._mode[j] != GOAL
        yielder, other = (j, i) if (j_idle or j > i) else (i, j)
        if self._yield_left[other] > 0 and self._yield_from[other] == yielder:
            yielder, other = other, yielder  # the pair's last try failed: swap roles
        self._yield_left[yielder] = BACK_OFF_TIME
        self._yield_from[yielder] = other
        self._yield_total[yielder] = 0.0
        self._swaps[yielder] = 0
        self._yield_start[yielder] = self._pos[yielder]
        self._yield_left[other] = 0.0
        self._side_sign[yielder] = -self._side_sign[yielder]
        self._say(yielder, NavState.BACKING_OFF,
                  f"deadlock: backing off to let character {other + 1} pass")

    def _swap_yield(self, i: int, j: int) -> None:
        """``i`` cannot back off any further: ``j`` backs off instead (at most MAX_SWAPS)."""
        self._yield_left[i] = 0.0
        if self._swaps[i] < MAX_SWAPS:
            self._yield_left[j] = BACK_OFF_TIME
            self._yield_from[j] = i
            self._yield_total[j] = 0.0
            self._yield_start[j] = self._pos[j]
            self._swaps[j] = self._swaps[i] + 1
