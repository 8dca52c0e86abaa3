"""Multi-character navigation: the stepping code shared by the modal operator and the bake.

The Blender side gathers the scene (obstacle boxes, target empties, ground heights) and calls
:class:`Simulation` once per frame; this module owns every decision about where characters go.
It works directly in Blender ground coordinates: x, y on the ground plane, z up, metres.

Design (see issue 4):

* One :class:`~voice_anim.navigation.distance_field.DistanceField` per *goal* (a named target, a followed
  character, or a private "closest reachable cell"), shared by every character heading there,
  so the planning cost grows with the number of goals, not of characters.
* Obstacles are rasterized onto a planning grid inflated by ``radius + clearance`` (the
  safety border), so a character centre on a free planning cell never touches an obstacle.
  ``set_obstacles`` diffs the obstacle list against the previous frame and the fields update
  incrementally.
* Stepping is vectorized over characters: look-ahead string pulling along the field's parent
  pointers, turn-rate-limited heading (or 45-degree octant steps), a local avoidance term
  (keep right, lower numbers have priority), and a hard non-overlap constraint (of two
  characters that would overlap, the one that walked into the other stays where it was).
* Deadlocks: a character whose field distance has not dropped for ``deadlock_steps`` steps
  is stuck. If someone stands in its way, the lower-priority one of the two (or the one
  standing idle) backs off, stepping out of the other's line where there is room; in a dead
  end the roles swap; a character pushed off the spot it had arrived at walks back. With
  nobody in the way it side-steps for a second.
* Bad input never raises from ``step``: an unreachable goal sends the character to the
  closest reachable cell (and on when the map opens), a character inside an obstacle or its
  border steps out to the nearest free cell, goals inside obstacles snap to the nearest free
  cell, starts outside the grid are clamped, and a grid with no free cell leaves everyone
  standing with a status that says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..commands import describe, validate_command
from ..errors import PlannerError
from .locomotion import choose_clips
from .distance_field import DistanceField
from .grid import Grid

__all__ = ["ObstacleSpec", "CharacterState", "SimConfig", "Simulation"]


@dataclass
class ObstacleSpec:
    """A box obstacle on the ground plane (Blender X, Y; metres)."""

    name: str
    center: tuple[float, float]
    size: tuple[float, float]  # full extent along the box's local x and y
    angle: float = 0.0  # rotation about Z, radians


@dataclass
class CharacterState:
    """What the Blender side keys for one character after a step."""

    name: str
    position: np.ndarray  # (3,) x, y, z; z = ground height under the root
    heading: float  # radians; direction of travel = (cos h, sin h)
    speed: float  # m/s, actual ground speed this step
    clip: str  # 'idle', 'walk', 'run', 'turn_left', 'turn_right', 'uneven' or a play keyword
    clip_rate: float  # playback speed factor matched to the stride (speed / clip root speed)
    goal: str | None  # e.g. "target", "Cube", "character 2", or None
    status: str  # human-readable, e.g. "target unreachable: stopped at closest reachable cell"
    selected: bool


@dataclass
class SimConfig:
    """Tunable settings of the simulation (the Blender NavSceneSettings map onto these)."""

    radius: float = 0.35  # character disc radius, metres
    walk_speed: float = 1.4  # m/s
    run_speed: float = 3.5  # m/s
    turn_rate: float = math.radians(270.0)  # rad/s
    heading_mode: str = "smooth"  # 'smooth' or 'octant' (45-degree steps as in the source)
    smoothing: str = "string_pull"  # 'string_pull' or 'none' (follow grid cells)
    max_step: float = 0.3  # metres; a taller height step between neighbour cells is a wall
    max_slope: float = 1.0  # rise/run; a steeper edge is untraversable
    clearance: float = 0.3  # safety border around obstacles, metres (added to radius)
    speed_factor_step: float = 1.25  # "faster" multiplies, "slower" divides
    min_speed_factor: float = 0.25
    max_speed_factor: float = 3.0
    clip_speeds: dict[str, float] = field(
        default_factory=lambda: {"walk": 1.4, "run": 3.5, "uneven": 1.0,
                                 "turn_left": 1.0, "turn_right": 1.0})
    clip_durations: dict[str, float] = field(default_factory=dict)  # play keyword -> seconds
    default_clip_duration: float = 1.5  # seconds, for play keywords not in clip_durations
    arrive_distance: float = 0.25  # metres from the goal point counts as arrived
    follow_distance: float = 1.5  # followers stop this far from the leader
    obstacle_size: tuple[float, float] = (1.0, 1.0)  # size of "add an obstacle"
    obstacle_distance: float = 2.0  # how far in front of the character it is dropped
    uneven_threshold: float = 0.05  # m of ground height change per metre travelled -> 'uneven'
    deadlock_steps: int = 30  # steps without progress before a deadlock is declared
    max_substep: float = 0.05  # seconds; longer steps (skipped frames) are split



IDLE, FREE, GOAL, PLAY = 0, 1, 2, 3  # character modes
_MODE_TEXT = {IDLE: "idle", FREE: "walking", GOAL: "heading to a goal", PLAY: "playing"}


def _wrap(a):
    """Wrap angles to (-pi, pi]."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


class Simulation:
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

    # -- scene input -------------------------------------------------------------------------
    def add_character(self, name: str, position_xy: tuple[float, float],
                      heading: float = 0.0) -> int:
        """Add a character; returns its 1-based number (as in "select character one").

        A start outside the grid is moved to the nearest grid point; a start overlapping
        another character is moved to the nearest spot that does not (status says so)."""
        status = "idle"
        xy = np.array([float(position_xy[0]), float(position_xy[1])])
        x0, y0, x1, y1 = self.grid.extent
        clamped = np.array([min(max(xy[0], x0), x1), min(max(xy[1], y0), y1)])
        if not np.allclose(clamped, xy):
            status = (f"started outside the grid at ({xy[0]:.2f}, {xy[1]:.2f}): moved to "
                      f"({clamped[0]:.2f}, {clamped[1]:.2f})")
            xy = clamped
        if len(self._names) and self._overlaps(xy):
            xy = self._free_spot_near(xy)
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
        self.targets = {str(k): (float(v[0]), float(v[1])) for k, v in targets.items()}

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
                               goal=g, status=st, selected=sel)
                for name, p, h, v, c, r, g, st, sel in zip(
                    self._names, P, self._heading.tolist(), self._speed.tolist(), self._clips,
                    self._rates.tolist(), self._goal, self._status, self._selected.tolist())]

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
            if new is not None and _same_box(spec, new):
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

    # -- commands ----------------------------------------------------------------------------
    def _snapshot(self) -> dict:
        return {
            "mode": self._mode.copy(), "run": self._run.copy(), "factor": self._factor.copy(),
            "heading_target": self._heading_target.copy(), "selected": self._selected.copy(),
            "arrived": self._arrived.copy(),
            "play_left": self._play_left.copy(), "goal": list(self._goal),
            "goal_key": list(self._goal_key), "active_key": list(self._active_key),
            "play": list(self._play), "status": list(self._status),
            "added": list(self.added_obstacles), "removed": set(self.removed_obstacles),
            "n": len(self._names)}

    def _restore(self, snap: dict) -> None:
        n = snap["n"]
        self._mode[:n] = snap["mode"]
        self._run[:n] = snap["run"]
        self._factor[:n] = snap["factor"]
        self._heading_target[:n] = snap["heading_target"]
        self._selected[:n] = snap["selected"]
        self._arrived[:n] = snap["arrived"]
        self._play_left[:n] = snap["play_left"]
        for name in ("goal", "goal_key", "active_key", "play", "status"):
            getattr(self, "_" + name)[:n] = snap[name]
        self.added_obstacles = snap["added"]
        self.removed_obstacles = snap["removed"]
        self._fallback_version[:n] = [-1] * n
        self._stall[:n] = 0
        self._best[:n] = np.inf
        self._sync_obstacles()

    def apply(self, command: dict) -> str:
        """Execute one command dict (shapes in :mod:`voice_anim.commands`) for the selected
        characters and return a human-readable message. Raises PlannerError on an unknown or
        invalid command (bad character number, unknown target name...)."""
        cmd = validate_command(command)
        action = cmd["action"]
        if action == "undo":
            if not self._undo:
                return "nothing to undo"
            label, snap = self._undo.pop()
            self._restore(snap)
            return f"undid: {label}"
        snap = self._snapshot()
        message = self._execute(cmd)
        self._undo.append((describe(cmd), snap))
        del self._undo[:-100]
        return message

    def _who(self) -> np.ndarray:
        return np.nonzero(self._selected)[0]

    def _label(self, idx) -> str:
        if len(idx) == 0:
            return "no character selected"
        return ", ".join(f"{self._names[i]} ({i + 1})" for i in idx)

    def _set_goal(self, i: int, goal: str | None, key: tuple | None) -> None:
        self._goal[i] = goal
        self._goal_key[i] = key
        self._active_key[i] = key
        self._fallback_version[i] = -1
        self._best[i] = np.inf
        self._stall[i] = 0
        self._arrived[i] = False

    def _execute(self, cmd: dict) -> str:
        action = cmd["action"]
        cfg = self.config
        n = len(self._names)
        if action == "select":
            c = cmd["character"]
            if c == "all":
                self._selected[:] = True
                return f"selected all {n} characters"
            if c > n:
                raise PlannerError(f"select character {c}: there are only {n} characters")
            self._selected[:] = False
            self._selected[c - 1] = True
            return f"selected {self._label([c - 1])}"
        if action == "add_obstacle":
            xy = self.obstacle_spawn_point(cmd.get("at", "front"), cmd.get("cursor"))
            self._added_count += 1
            sel = self._who()
            angle = float(self._heading[sel[0]]) if len(sel) and cmd.get("at") != "cursor" else 0.0
            spec = ObstacleSpec(f"Obstacle.cmd.{self._added_count:03d}", xy,
                                tuple(cfg.obstacle_size), angle)
            self.added_obstacles.append(spec)
            self._sync_obstacles()
            return f"added obstacle {spec.name} at ({xy[0]:.2f}, {xy[1]:.2f})"
        if action == "remove_obstacle":
            if self.added_obstacles:
                spec = self.added_obstacles.pop()
                self._sync_obstacles()
                return f"removed obstacle {spec.name}"
            live = [ob for ob in self.scene_obstacles if ob.name not in self.removed_obstacles]
            if not live:
                return "no obstacle to remove"
            sel = self._who()
            ref = self._pos[sel].mean(axis=0) if len(sel) else (
                self._pos.mean(axis=0) if n else np.zeros(2))
            best = min(live, key=lambda ob: math.hypot(ob.center[0] - ref[0],
                                                       ob.center[1] - ref[1]))
            self.removed_obstacles.add(best.name)
            self._sync_obstacles()
            return f"removed obstacle {best.name} (nearest to the selection)"
        idx = self._who()
        if len(idx) == 0:
            return "no character selected"
        who = self._label(idx)
        if action in ("walk", "run"):
            self._run[idx] = action == "run"
            for i in idx:
                if self._mode[i] in (IDLE, PLAY):
                    self._arrived[i] = False
                    self._mode[i] = FREE
                    self._play[i] = None
                    self._heading_target[i] = self._heading[i]
                    self._status[i] = "walking" if action == "walk" else "running"
            return f"{who}: {'walking' if action == 'walk' else 'running'}"
        if action == "stop":
            self._mode[idx] = IDLE
            self._heading_target[idx] = self._heading[idx]
            for i in idx:
                self._set_goal(i, None, None)
                self._play[i] = None
                self._status[i] = "stopped"
            return f"{who}: stopped"
        if action in ("faster", "slower"):
            f = cfg.speed_factor_step if action == "faster" else 1.0 / cfg.speed_factor_step
            self._factor[idx] = np.clip(self._factor[idx] * f, cfg.min_speed_factor,
                                        cfg.max_speed_factor)
            return f"{who}: speed x{float(self._factor[idx[0]]):.2f}"
        if action == "turn":
            delta = {"left": math.pi / 2, "right": -math.pi / 2, "around": math.pi}[
                cmd["direction"]]
            for i in idx:
                self._heading_target[i] = float(_wrap(self._heading[i] + delta))
                if self._mode[i] == GOAL:
                    self._mode[i] = FREE  # manual steering overrides the goal
                    self._set_goal(i, None, None)
                elif self._mode[i] == PLAY:
                    self._mode[i] = IDLE
                    self._play[i] = None
                self._status[i] = f"turning {cmd['direction']}"
            return f"{who}: turning {cmd['direction']}"
        if action == "go_to":
            name = cmd["target"]
            if name not in self.targets and name not in self._effective_obstacles():
                known = sorted(self.targets) + sorted(self._effective_obstacles())
                raise PlannerError(f'go to "{name}": no target or object of that name; known: '
                                   + (", ".join(known) if known else "none (add an empty "
                                      "named 'target')"))
            for i in idx:
                self._set_goal(i, name, ("target", name))
                self._mode[i] = GOAL
                self._play[i] = None
                self._status[i] = f"going to {name}"
            return f"{who}: going to {name}"
        if action == "follow":
            c = cmd["character"]
            if c > n:
                raise PlannerError(f"follow character {c}: there are only {n} characters")
            followers = [i for i in idx if i != c - 1]
            if not followers:
                return f"character {c} cannot follow itself"
            for i in followers:
                self._set_goal(i, f"character {c}", ("follow", c - 1))
                self._mode[i] = GOAL
                self._play[i] = None
                self._status[i] = f"following character {c}"
            return f"{self._label(followers)}: following character {c}"
        if action == "play":
            clip = cmd["clip"]
            dur = float(cfg.clip_durations.get(clip, cfg.default_clip_duration))
            for i in idx:
                self._mode[i] = PLAY
                self._play[i] = clip
                self._play_left[i] = dur
                self._set_goal(i, None, None)
                self._status[i] = f"playing {clip}"
            return f"{who}: playing {clip}"
        raise PlannerError(f"command {action!r} is not handled by the simulation")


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
        """World point and grid cell of a goal key, with a note on any bad input."""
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
                    return None, None, f"target {name} no longer exists: stopped"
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
            return None, None, "no free cell on the grid: standing still"
        if snapped != cell:
            note = "target inside an obstacle: going to the nearest free cell"
            cxy = plan.cell_to_world(snapped)
        return snapped, np.array(cxy, dtype=np.float64), note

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

    def _visible(self, p0: np.ndarray, p1: np.ndarray, samples: int) -> np.ndarray:
        """Straight segments p0 -> p1 (m, 2) stay on free planning cells."""
        t = np.linspace(0.0, 1.0, samples)[None, :, None]
        pts = p0[:, None, :] + t * (p1 - p0)[:, None, :]
        plan, cfg = self.plan, self.config
        cx, cy = plan.world_to_cells(pts.reshape(-1, 2))
        ok = plan.free[cy, cx].reshape(len(p0), samples).all(axis=1)
        # ...and never cross a height step or slope the planner treats as a wall
        if self._flat_ground:
            return ok
        h = plan.heights[cy, cx].reshape(len(p0), samples)
        dh = np.abs(np.diff(h, axis=1))
        if dh.size and dh.max() > 0:
            cx = cx.reshape(len(p0), samples)
            cy = cy.reshape(len(p0), samples)
            run = np.hypot(np.diff(cx, axis=1), np.diff(cy, axis=1)) * plan.cell_size
            ok &= ((dh <= cfg.max_step + 1e-9)
                   & (dh <= cfg.max_slope * np.maximum(run, plan.cell_size) + 1e-9)).all(1)
        return ok

    def _marks(self) -> tuple[int, ...]:
        smooth = self.config.smoothing == "string_pull" and self.config.heading_mode == "smooth"
        return (1, 2, 4, 8, 16) if smooth else (1,)

    def _candidates(self, f: DistanceField, I: np.ndarray, cx, cy) -> np.ndarray:
        """World points 1, 2, 4, 8, 16 steps down the field from each character's cell
        (just the next cell in octant mode or without smoothing): (marks, len(I), 2)."""
        plan = self.plan
        marks = self._marks()
        wx, wy = cx[I], cy[I]
        out = np.empty((len(marks), len(I), 2))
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
            vis = self._visible(pos[near], goal[near], 33)
            hit = near[vis]
            best[hit] = goal[hit]
            s = hit[stop[hit]]
            stop_at[J[s]] = goal[s]
        desired[J] = best - pos

    # -- stepping ----------------------------------------------------------------------------
    def step(self, dt: float) -> list[CharacterState]:
        """Advance every character by ``dt`` seconds and return their states.

        A long ``dt`` (skipped frames) is split into sub-steps of at most
        ``config.max_substep`` seconds, so nobody hops across an obstacle or another character.
        """
        dt = float(dt)
        if not dt > 0 or not math.isfinite(dt):
            raise PlannerError(f"step(dt): dt must be positive seconds, got {dt}")
        if not self._names:
            return []
        parts = max(1, int(math.ceil(dt / max(self.config.max_substep, 1e-3) - 1e-9)))
        for _ in range(parts):
            self._step_once(dt / parts)
        return self.states()

    def _step_once(self, dt: float) -> None:
        n = len(self._names)
        cfg = self.config
        plan = self.plan
        self.time += dt
        extra = (tuple(map(id, self.added_obstacles)), frozenset(self.removed_obstacles))
        if extra != self._extra_signature:  # added_obstacles / removed_obstacles edited
            self._extra_signature = extra
            self._sync_obstacles()
        pos = self._pos
        mode = self._mode
        # finished play clips return to idle
        play = mode == PLAY
        if play.any():
            self._play_left[play] -= dt
            for i in np.nonzero(play & (self._play_left <= 0))[0]:
                self._status[i] = f"idle (played {self._play[i]})"
                self._play[i] = None
                mode[i] = IDLE
        cx, cy = plan.world_to_cells(pos)
        free_here = plan.free[cy, cx]
        desired = np.zeros((n, 2))
        want = np.zeros(n)
        base = np.where(self._run, cfg.run_speed, cfg.walk_speed) * self._factor
        stop_at = np.full((n, 2), np.nan)  # don't overshoot these points this step
        # -- goal seekers, grouped by goal so each field is shared ---------------------------
        groups: dict[tuple, list[int]] = {}
        keep = set()
        for i in np.nonzero(mode == GOAL)[0]:
            real = self._goal_key[i]
            if self._active_key[i] != real:
                # heading for the closest reachable cell: back to the real goal as soon as the
                # map lets it through; look for a better fallback when the map changed
                keep.add(real)
                rf = self._fields.get(real)
                if rf is not None and self._field_version.get(real) != self.plan_version:
                    cell, _, _ = self._goal_point(real)
                    if cell is not None:
                        rf = self._field_for(real, cell)
                if rf is not None and math.isfinite(rf.distances[cy[i], cx[i]]):
                    self._active_key[i] = real
                    self._fallback_version[i] = -1
                elif (self._fallback_version[i] != self.plan_version
                      and self.time - self._fallback_time[i] >= 1.0):
                    self._active_key[i] = real  # recomputed below
                    self._fallback_version[i] = -1
            groups.setdefault(self._active_key[i], []).append(int(i))
        for key in list(self._fields):
            if key not in groups and key not in keep:
                del self._fields[key]
        seek_J, seek_cand, seek_goal, seek_stop = [], [], [], []
        for key, members in groups.items():
            I = np.array(members)
            cell, gpt, note = self._goal_point(key)
            if cell is None:
                for i in members:
                    self._status[i] = note
                    if key[0] == "target" and "no longer exists" in note:
                        mode[i] = IDLE
                continue
            slack = 0
            if key[0] in ("follow", "target"):
                # a moving goal (a walking leader, a target dragged in the viewport) costs a
                # full recompute each time its cell moves. Far characters do not need its
                # exact cell: they aim at the goal point itself once it is in sight, so the
                # field is re-goaled only after the goal moved a quarter of the gap
                gap = np.hypot(gpt[0] - pos[I, 0], gpt[1] - pos[I, 1]).min() / plan.cell_size
                slack = max(2 if key[0] == "follow" else 0, int(0.25 * gap))
            f = self._field_for(key, cell, slack)
            dist = f.distances[cy[I], cx[I]]
            eu = np.hypot(gpt[0] - pos[I, 0], gpt[1] - pos[I, 1])
            follow = key[0] == "follow"
            arrived = eu <= (cfg.follow_distance if follow else cfg.arrive_distance)
            if not follow:
                # only one character fits on the goal point: the others settle around it,
                # next to someone who already arrived and stands closer to the goal
                gkey = self._goal_key[members[0]]
                settled = np.array([j for j in np.nonzero(self._arrived)[0]
                                    if self._goal_key[j] == gkey], dtype=np.int64)
                if len(settled):
                    crowd = cfg.arrive_distance + 3.0 * cfg.radius * math.sqrt(len(settled) + 1)
                    sd = np.hypot(pos[I, None, 0] - pos[None, settled, 0],
                                  pos[I, None, 1] - pos[None, settled, 1])
                    seu = np.hypot(gpt[0] - pos[settled, 0], gpt[1] - pos[settled, 1])
                    touching = ((sd < 2.0 * cfg.radius + 0.3) & (seu[None, :] < eu[:, None])
                                ).any(1)
                    arrived |= touching & (eu <= crowd)
                # close to the goal but hemmed in for a while: that is as close as it gets
                arrived |= ((self._stall[I] > cfg.deadlock_steps // 2)
                            & (eu <= 2.0 * cfg.radius + cfg.arrive_distance))
            here = free_here[I]
            for k in np.nonzero(arrived & here)[0]:
                i = members[k]
                if follow:
                    self._status[i] = f"following {self._goal[i]} (close behind)"
                    continue
                self._heading_target[i] = self._heading[i]
                if key[0] == "point":
                    # stays on its goal, standing: it walks on if the target opens up
                    self._status[i] = (f"target unreachable: stopped at closest reachable cell "
                                       f"{key[1]}")
                else:
                    mode[i] = IDLE
                    self._arrived[i] = True
                    self._status[i] = f"arrived at {self._goal[i]}" + (
                        f" ({note})" if note else "")
            for k in np.nonzero(~np.isfinite(dist) & here & ~arrived)[0]:
                i = members[k]
                fb = self._closest_reachable((int(cx[i]), int(cy[i])), cell)
                self._active_key[i] = ("point", fb)
                self._fallback_version[i] = self.plan_version
                self._fallback_time[i] = self.time
                self._status[i] = f"target unreachable: going to the closest reachable cell {fb}"
            go = np.isfinite(dist) & here & ~arrived
            if not go.any():
                continue
            J = I[go]
            dj = dist[go]
            # look-ahead candidates now; the line-of-sight tests run once for all groups below
            seek_J.append(J)
            seek_cand.append(self._candidates(f, J, cx, cy))
            # the last stretch aims at the goal point itself
            g = np.full((len(J), 2), np.nan)
            g[dj <= 16] = gpt
            seek_goal.append(g)
            seek_stop.append(np.full(len(J), not follow))
            want[J] = base[J]
            # deadlock detection: no progress along the field for deadlock_steps steps
            improved = dj < self._best[J] - 0.2
            if follow:  # the goal moves: progress is moving at all, not getting closer
                improved = self._speed[J] > 0.3 * base[J]
            self._best[J] = np.where(improved, dj, self._best[J])
            self._stall[J] = np.where(improved, 0, self._stall[J] + 1)
            for i in J[self._stall[J] > cfg.deadlock_steps]:
                self.deadlocks += 1
                self._stall[i] = 0
                self._best[i] = np.inf
                self._resolve_deadlock(int(i))
            if key[0] != "point":
                msg = (f"following {self._goal[J[0]]}" if follow
                       else f"going to {self._goal[J[0]]}" + (f" ({note})" if note else ""))
                for i in J[(self._side_left[J] <= 0) & (self._yield_left[J] <= 0)]:
                    self._status[i] = msg
        if seek_J:
            self._string_pull(np.concatenate(seek_J), np.concatenate(seek_cand, axis=1),
                              np.concatenate(seek_goal), np.concatenate(seek_stop),
                              desired, stop_at)
        # -- free walkers: keep the heading, turn away from the safety border ----------------
        Fw = np.nonzero((mode == FREE) & free_here)[0]
        if len(Fw):
            look = max(2.0 * plan.cell_size, cfg.radius + 0.5)
            ht = self._heading_target[Fw]
            offs = np.concatenate([[0.0], np.repeat(np.arange(1, 9) * (math.pi / 8), 2)
                                   * np.tile([1.0, -1.0], 8)])
            cand = ht[:, None] + offs[None, :]
            px = pos[Fw, 0, None] + look * np.cos(cand)
            py = pos[Fw, 1, None] + look * np.sin(cand)
            x0, y0, x1, y1 = plan.extent
            inside = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
            qx, qy = plan.world_to_cells(np.stack([px, py], -1).reshape(-1, 2))
            ok = inside & plan.free[qy, qx].reshape(px.shape)
            first = np.argmax(ok, axis=1)
            has = ok.any(axis=1)
            for k, i in enumerate(Fw):
                if not has[k]:
                    mode[i] = IDLE
                    self._status[i] = "boxed in by obstacles or the grid edge: stopped"
                    continue
                if first[k] != 0:
                    self._heading_target[i] = float(_wrap(cand[k, first[k]]))
                    self._status[i] = "walking; turned away from an obstacle"
                th = self._heading_target[i]
                desired[i] = (math.cos(th), math.sin(th))
                want[i] = base[i]
        # -- characters inside an obstacle or its safety border step out ---------------------
        inside_ob = np.nonzero(~free_here & (mode != PLAY))[0]
        if len(inside_ob):
            for i in inside_ob:
                near = self._snap((int(cx[i]), int(cy[i])))
                if near is None:
                    self._status[i] = "no free cell on the grid: standing still"
                    continue
                target = np.asarray(plan.origin) + np.asarray(near) * plan.cell_size
                desired[i] = target - pos[i]
                want[i] = cfg.walk_speed
                stop_at[i] = target
                self._status[i] = "inside an obstacle or its safety border: stepping out"
        # -- backing off after a deadlock: move away from the blocker, veering to one side,
        # for as long as it is close (e.g. out of a corridor it cannot pass in) ----------------
        active, aways = [], []
        for i in np.nonzero(self._yield_left > 0)[0]:
            j = int(self._yield_from[i])
            away = pos[i] - pos[j]
            gap = float(np.hypot(away[0], away[1]))
            clear = 2.0 * cfg.radius + 1.2
            self._yield_total[i] += dt
            if (gap > clear and self._yield_total[i] > 1.0) or self._yield_total[i] > 15.0:
                self._yield_left[i] = 0.0
                if mode[i] == IDLE:
                    if self._arrived[i] and self._goal_key[i] is not None:
                        # it had arrived and was pushed off its spot: walk back
                        mode[i] = GOAL
                        self._arrived[i] = False
                        self._status[i] = f"returning to {self._goal[i]}"
                    else:
                        self._status[i] = "idle (stepped aside)"
                continue
            moved = float(np.hypot(*(pos[i] - self._yield_start[i])))
            if self._yield_total[i] > 1.5 and moved < 0.3:
                self._swap_yield(i, j)  # boxed in (a dead end): the other one backs off
                continue
            self._yield_left[i] = max(self._yield_left[i] - dt, 0.3 if gap < clear else 0.0)
            active.append(int(i))
            aways.append(away / max(gap, 1e-9))
        if active:
            A = np.array(active)
            dirs = self._step_aside_directions(A, np.array(aways))
            for k, i in enumerate(A):
                j = int(self._yield_from[i])
                if not np.isfinite(dirs[k, 0]):  # nowhere to go: the other one backs off
                    self._swap_yield(int(i), j)
                    continue
                desired[i] = dirs[k]
                want[i] = max(cfg.walk_speed * self._factor[i], base[i])
                stop_at[i] = np.nan
                self._status[i] = f"deadlock: backing off to let character {j + 1} pass"
        # -- side-stepping after a deadlock --------------------------------------------------
        side = self._side_left > 0
        if side.any():
            a = self._side_sign[side] * math.radians(75.0)
            dx, dy = desired[side, 0], desired[side, 1]
            desired[side, 0] = dx * np.cos(a) - dy * np.sin(a)
            desired[side, 1] = dx * np.sin(a) + dy * np.cos(a)
            self._side_left[side] -= dt
        # -- local avoidance: keep right of whoever is ahead, yield to higher priority -------
        norm = np.hypot(desired[:, 0], desired[:, 1])
        has_dir = norm > 1e-9
        u = np.zeros((n, 2))
        u[has_dir] = desired[has_dir] / norm[has_dir, None]
        r = cfg.radius
        priority = np.arange(n, dtype=np.float64) + n * ((self._side_left > 0)
                                                          | (self._yield_left > 0))
        sense = 2.0 * r + 1.0
        max_move = float(want.max(initial=0.0)) * dt
        pa, pb, prel, pdist = self._close_pairs(pos, max(sense, 2.0 * r + 2.0 * max_move + 0.1))
        if len(pa) and (want > 0).any():
            # directed pairs src -> dst, rel = pos[dst] - pos[src]
            src = np.concatenate([pa, pb])
            dst = np.concatenate([pb, pa])
            rel = np.concatenate([prel, -prel])
            dist = np.concatenate([pdist, pdist])
            ahead = (rel[:, 0] * u[src, 0] + rel[:, 1] * u[src, 1]) > 0.0
            near = (dist < sense) & ahead & (want[src] > 0)
            if near.any():
                src, dst, rel, dist = src[near], dst[near], rel[near], dist[near]
                w = (sense - dist) / sense
                k = w / np.maximum(dist, 1e-9)
                wsum = np.bincount(src, weights=w, minlength=n)
                away = -np.stack([np.bincount(src, weights=k * rel[:, 0], minlength=n),
                                  np.bincount(src, weights=k * rel[:, 1], minlength=n)], 1)
                right = np.stack([u[:, 1], -u[:, 0]], 1) * wsum[:, None]
                v = u + 1.5 * (0.5 * away + 0.5 * right)
                vn = np.hypot(v[:, 0], v[:, 1])
                ok = (vn > 1e-9) & has_dir
                u[ok] = v[ok] / vn[ok, None]
                yl = (priority[dst] < priority[src]) & (dist < 2 * r + 0.4)
                if yl.any():
                    gap = np.ones(n)
                    np.minimum.at(gap, src[yl], np.clip((dist[yl] - 2 * r) / 0.4, 0.0, 1.0))
                    want = want * gap
        # -- heading: turn-rate limited; optional 45-degree octants ---------------------------
        theta = np.where(has_dir, np.arctan2(u[:, 1], u[:, 0]), self._heading_target)
        theta = np.where((mode == PLAY) & ~has_dir, self._heading, theta)
        if cfg.heading_mode == "octant":
            theta = np.round(theta / (math.pi / 4)) * (math.pi / 4)
        err = _wrap(theta - self._heading)
        turn = np.clip(err, -cfg.turn_rate * dt, cfg.turn_rate * dt)
        heading = _wrap(self._heading + turn)
        after = _wrap(theta - heading)
        speed = want * np.clip(np.cos(after), 0.0, 1.0)
        speed[np.abs(after) > math.pi / 2] = 0.0
        step_len = speed * dt
        lim = np.hypot(stop_at[:, 0] - pos[:, 0], stop_at[:, 1] - pos[:, 1])
        capped = np.isfinite(lim)
        step_len[capped] = np.minimum(step_len[capped], lim[capped])
        move = np.stack([np.cos(heading), np.sin(heading)], 1) * step_len[:, None]
        new = self._constrain(pos, pos + move, free_here)
        new = self._no_overlap(pos, new, priority, pa, pb)
        moved = np.hypot(new[:, 0] - pos[:, 0], new[:, 1] - pos[:, 1])
        z = plan.height_at(new)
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

    def _constrain(self, old: np.ndarray, new: np.ndarray, free_here: np.ndarray) -> np.ndarray:
        """Keep moves on free planning cells, inside the grid and within the step/slope
        limits; blocked moves slide along x or y, else stay."""
        plan = self.plan
        cfg = self.config
        x0, y0, x1, y1 = plan.extent
        new = np.stack([np.clip(new[:, 0], x0, x1), np.clip(new[:, 1], y0, y1)], 1)
        ocx, ocy = plan.world_to_cells(old)
        h_old = plan.heights[ocy, ocx]

        def ok(p):
            cx, cy = plan.world_to_cells(p)
            good = plan.free[cy, cx] | ~free_here  # escaping characters may cross blocked cells
            dh = np.abs(plan.heights[cy, cx] - h_old)
            run = np.hypot(cx - ocx, cy - ocy) * plan.cell_size
            same = (cx == ocx) & (cy == ocy)
            terrain = same | ((dh <= cfg.max_step + 1e-9)
                              & (dh <= cfg.max_slope * np.maximum(run, 1e-9) + 1e-9))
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

    def _resolve_deadlock(self, i: int) -> None:
        """Character ``i`` made no progress for ``deadlock_steps`` steps. If someone stands in
        its way, the lower-priority one of the two (higher number; a character standing idle
        always counts as lower) backs off; otherwise ``i`` side-steps for a second."""
        cfg = self.config
        d = np.hypot(self._pos[:, 0] - self._pos[i, 0], self._pos[:, 1] - self._pos[i, 1])
        d[i] = np.inf
        j = int(np.argmin(d)) if len(d) > 1 else -1
        if j < 0 or d[j] > 2.0 * cfg.radius + 1.0 or self._mode[j] == PLAY:
            self._side_left[i] = 1.0
            self._side_sign[i] = -self._side_sign[i]
            self._status[i] = "deadlock: side-stepping to let others pass"
            return
        j_idle = self._mode[j] != GOAL
        yielder, other = (j, i) if (j_idle or j > i) else (i, j)
        if self._yield_left[other] > 0 and self._yield_from[other] == yielder:
            yielder, other = other, yielder  # the pair's last try failed: swap roles
        self._yield_left[yielder] = 1.0
        self._yield_from[yielder] = other
        self._yield_total[yielder] = 0.0
        self._swaps[yielder] = 0
        self._yield_start[yielder] = self._pos[yielder]
        self._yield_left[other] = 0.0
        self._side_sign[yielder] = -self._side_sign[yielder]
        self._status[yielder] = f"deadlock: backing off to let character {other + 1} pass"

    def _swap_yield(self, i: int, j: int) -> None:
        """``i`` cannot back off any further: ``j`` backs off instead (at most 3 swaps)."""
        self._yield_left[i] = 0.0
        if self._swaps[i] < 3:
            self._yield_left[j] = 1.0
            self._yield_from[j] = i
            self._yield_total[j] = 0.0
            self._yield_start[j] = self._pos[j]
            self._swaps[j] = self._swaps[i] + 1

    def _step_aside_directions(self, I: np.ndarray, away: np.ndarray) -> np.ndarray:
        """Where yielding characters ``I`` go: out of the other one's line if there is room
        (90 down to 15 degrees off ``away``, to each one's preferred side first), else straight
        away; far probes first (real room), then short ones (tight corridors). Rows of NaN
        where nothing is free."""
        cfg = self.config
        plan = self.plan
        degs = np.radians([90, -90, 75, -75, 60, -60, 45, -45, 30, -30, 15, -15, 0])
        out = np.full((len(I), 2), np.nan)
        todo = np.ones(len(I), dtype=bool)
        x0, y0, x1, y1 = plan.extent
        for reach in (2.0 * cfg.radius + 0.3, 1.5 * plan.cell_size):
            a = degs[None, :] * self._side_sign[I][:, None]  # (k, m)
            dx = away[:, 0, None] * np.cos(a) - away[:, 1, None] * np.sin(a)
            dy = away[:, 0, None] * np.sin(a) + away[:, 1, None] * np.cos(a)
            p0 = np.repeat(self._pos[I], len(degs), axis=0)
            p1 = p0 + reach * np.stack([dx.ravel(), dy.ravel()], 1)
            ok = ((p1[:, 0] >= x0) & (p1[:, 0] <= x1) & (p1[:, 1] >= y0) & (p1[:, 1] <= y1))
            ok &= self._visible(p0, p1, 9)
            # the probe must not land on anyone else (only characters nearby can be hit)
            rel = self._pos[None, :, :] - self._pos[I][:, None, :]
            near = (np.abs(rel[..., 0]) < reach + 2.0 * cfg.radius) & (
                np.abs(rel[..., 1]) < reach + 2.0 * cfg.radius)
            near[np.arange(len(I)), I] = False
            cols = np.nonzero(near.any(axis=0))[0]
            if len(cols):
                dd = np.hypot(p1[:, None, 0] - self._pos[None, cols, 0],
                              p1[:, None, 1] - self._pos[None, cols, 1])
                dd[np.repeat(I, len(degs))[:, None] == cols[None, :]] = np.inf
                ok &= (dd >= 2.0 * cfg.radius).all(axis=1)
            ok = ok.reshape(len(I), len(degs)) & todo[:, None]
            has = ok.any(axis=1)
            first = np.argmax(ok, axis=1)
            rows = np.nonzero(has)[0]
            out[rows, 0] = dx[rows, first[rows]]
            out[rows, 1] = dy[rows, first[rows]]
            todo &= ~has
            if not todo.any():
                break
        return out

    def _close_pairs(self, pos: np.ndarray, reach: float):
        """Pairs (a < b) of characters closer than ``reach``: indices, pos[b] - pos[a], dist.
        Sorting along x keeps this far below n^2 work for spread-out crowds."""
        n = len(pos)
        if n < 2:
            e = np.zeros(0, dtype=np.int64)
            return e, e, np.zeros((0, 2)), np.zeros(0)
        if self._pair_cache is None or self._pair_cache[0] != n:
            self._pair_cache = (n, np.triu_indices(n, 1))
        iu, ju = self._pair_cache[1]
        rel = pos[ju] - pos[iu]
        close = (np.abs(rel[:, 0]) < reach) & (np.abs(rel[:, 1]) < reach)
        iu, ju, rel = iu[close], ju[close], rel[close]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        keep = dist < reach
        return iu[keep], ju[keep], rel[keep], dist[keep]

    def _no_overlap(self, old: np.ndarray, new: np.ndarray, priority: np.ndarray,
                    iu: np.ndarray, ju: np.ndarray) -> np.ndarray:
        """Hard constraint: no two discs overlap after the step. Of each overlapping pair the
        lower-priority mover goes back to where it was (the old positions never overlap).
        ``iu, ju`` are all pairs that can touch after this step (from :meth:`_close_pairs`)."""
        n = len(new)
        if n < 2 or len(iu) == 0:
            return new
        lim2 = (2.0 * self.config.radius) ** 2 - 1e-9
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
        # pairs overlapping before the step (e.g. a character added on top of another) are
        # pushed apart symmetrically
        dx = new[iu, 0] - new[ju, 0]
        dy = new[iu, 1] - new[ju, 1]
        d = np.hypot(dx, dy)
        hit = d * d < lim2
        if hit.any():
            need = 2.0 * self.config.radius - d[hit] + 1e-6
            ux = np.where(d[hit] > 1e-9, dx[hit] / np.maximum(d[hit], 1e-9), 1.0)
            uy = np.where(d[hit] > 1e-9, dy[hit] / np.maximum(d[hit], 1e-9), 0.0)
            np.add.at(new[:, 0], iu[hit], 0.5 * need * ux)
            np.add.at(new[:, 1], iu[hit], 0.5 * need * uy)
            np.add.at(new[:, 0], ju[hit], -0.5 * need * ux)
            np.add.at(new[:, 1], ju[hit], -0.5 * need * uy)
            x0, y0, x1, y1 = self.plan.extent
            new[:, 0] = np.clip(new[:, 0], x0, x1)
            new[:, 1] = np.clip(new[:, 1], y0, y1)
        return new


def _same_box(a: ObstacleSpec, b: ObstacleSpec) -> bool:
    return (abs(a.center[0] - b.center[0]) < 1e-6 and abs(a.center[1] - b.center[1]) < 1e-6
            and abs(a.size[0] - b.size[0]) < 1e-6 and abs(a.size[1] - b.size[1]) < 1e-6
            and abs(_wrap(a.angle - b.angle)) < 1e-6)
