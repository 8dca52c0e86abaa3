"""Multi-character navigation: the stepping code shared by the modal operator and the bake.

The Blender side gathers the scene (obstacle boxes, target empties, ground heights) and calls
:class:`Simulation` once per frame; this module owns every decision about where characters go.
It works directly in Blender ground coordinates: x, y on the ground plane, z up, metres.

Design (see issue 4):

* One :class:`~voice_anim.planner.DistanceField` per *goal* (a named target, a followed
  character, or a private "closest reachable cell"), shared by every character heading there,
  so the planning cost grows with the number of goals, not of characters.
* Obstacles are rasterized onto a planning grid inflated by ``radius + clearance`` (the
  safety border), so a character centre on a free planning cell never touches an obstacle.
  ``set_obstacles`` diffs the obstacle list against the previous frame and the fields update
  incrementally.
* Stepping is vectorized over characters: look-ahead string pulling along the field's parent
  pointers, turn-rate-limited heading (or 45-degree octant steps), a local avoidance term,
  a hard non-overlap constraint, and deadlock detection with side-stepping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import PlannerError
from .planner import DistanceField, Grid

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


class Simulation:
    """Several characters walking over one grid; call :meth:`step` once per frame.

    Typical frame (modal operator or bake)::

        sim.set_obstacles(specs)            # full list; the sim diffs it
        sim.set_targets({"target": (x, y)}) # named goal points (empties)
        for cmd in due_commands:
            message = sim.apply(cmd)        # PlannerError on invalid commands
        states = sim.step(1.0 / fps)        # list[CharacterState], in add order

    Obstacles added by the ``add_obstacle`` command live in :attr:`added_obstacles` (the
    Blender side may mirror them as objects; a scene obstacle with the same name replaces
    them). Scene obstacles removed by ``remove_obstacle`` are listed in
    :attr:`removed_obstacles` and ignored by later ``set_obstacles`` calls.
    """

    def __init__(self, grid: Grid, config: SimConfig | None = None):
        raise NotImplementedError

    def add_character(self, name: str, position_xy: tuple[float, float],
                      heading: float = 0.0) -> int:
        """Add a character; returns its 1-based number (as in "select character one")."""
        raise NotImplementedError

    def set_obstacles(self, obstacles: list[ObstacleSpec]) -> None:
        """Give the full obstacle list of this frame; changes update the fields incrementally."""
        raise NotImplementedError

    def set_targets(self, targets: dict[str, tuple[float, float]]) -> None:
        """Named goal points; ``"target"`` is the default name used by "go to the target"."""
        raise NotImplementedError

    def set_heights(self, heights: np.ndarray) -> None:
        """Ground height per grid point, shape (H, W) (from ray casts); root z follows it."""
        raise NotImplementedError

    def apply(self, command: dict) -> str:
        """Execute one command dict (shapes in voice_anim.commands) for the selected characters.

        Returns a human-readable message; raises PlannerError on an unknown or invalid command.
        """
        raise NotImplementedError

    def step(self, dt: float) -> list[CharacterState]:
        """Advance every character by ``dt`` seconds and return their states."""
        raise NotImplementedError

    def obstacle_spawn_point(self, where: str = "front",
                             cursor_xy: tuple[float, float] | None = None) -> tuple[float, float]:
        """Where "add an obstacle" puts it: in front of the selected character, or the cursor."""
        raise NotImplementedError

    @property
    def characters(self) -> list[str]:
        """Character names in add order (index + 1 = character number)."""
        raise NotImplementedError

    @property
    def selected(self) -> list[int]:
        """1-based numbers of the selected characters."""
        raise NotImplementedError

    def states(self) -> list[CharacterState]:
        """Current states without stepping."""
        raise NotImplementedError
