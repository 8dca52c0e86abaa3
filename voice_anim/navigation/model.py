"""The data the simulation takes and gives: obstacle boxes, settings, and character states.

:class:`NavState` is the code of what a character is doing; ``CharacterState.status`` is the
matching text, for display only. Code that decides anything (the run report, the UI's warning
icon) reads the code.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["NavState", "ObstacleSpec", "CharacterState", "SimConfig", "StepFrame", "wrap_angle",
           "same_box", "IDLE", "FREE", "GOAL", "PLAY"]

IDLE, FREE, GOAL, PLAY = 0, 1, 2, 3  # character modes (what drives it: nothing, heading, goal, clip)


class NavState(enum.Enum):
    """What a character is doing after a step (the value is a short stable name).

    The codes and the display texts that go with them:

    * ``IDLE``: "idle", "idle (played jump)", "idle (stepped aside)";
    * ``START_MOVED``: it was added outside the grid or on top of another character and moved;
    * ``WALKING``: "walking", "running", "walking; turned away from an obstacle";
    * ``TURNING``: "turning left" / "right" / "around";
    * ``STOPPED``: "stopped" (the stop command);
    * ``PLAYING``: "playing jump";
    * ``GOING``: "going to target" (with a note on bad input, e.g. the target outside the grid);
    * ``FOLLOWING``: "following character 1";
    * ``CLOSE_BEHIND``: "following character 1 (close behind)": near the leader, standing;
    * ``ARRIVED``: "arrived at target";
    * ``RETURNING``: "returning to target": pushed off the spot it had arrived at;
    * ``UNREACHABLE``: the goal cannot be reached: going to, or standing at, the closest
      reachable cell;
    * ``GOAL_GONE``: "target X no longer exists: stopped";
    * ``NO_FREE_CELL``: the grid has no free cell: standing still;
    * ``BOXED_IN``: a free walker with no free direction: stopped;
    * ``STEPPING_OUT``: inside an obstacle or its safety border: stepping out;
    * ``BACKING_OFF``: deadlock: backing off to let another character pass;
    * ``SIDE_STEPPING``: deadlock with nobody in the way: side-stepping.
    """

    IDLE = "idle"
    START_MOVED = "start moved"
    WALKING = "walking"
    TURNING = "turning"
    STOPPED = "stopped"
    PLAYING = "playing"
    GOING = "going"
    FOLLOWING = "following"
    CLOSE_BEHIND = "close behind"
    ARRIVED = "arrived"
    RETURNING = "returning"
    UNREACHABLE = "unreachable"
    GOAL_GONE = "goal gone"
    NO_FREE_CELL = "no free cell"
    BOXED_IN = "boxed in"
    STEPPING_OUT = "stepping out"
    BACKING_OFF = "backing off"
    SIDE_STEPPING = "side-stepping"


@dataclass
class ObstacleSpec:
    """A box obstacle on the ground plane (Blender X, Y; metres)."""

    name: str
    center: tuple[float, float]
    size: tuple[float, float]  # full extent along the box's local x and y
    angle: float = 0.0  # rotation about Z, radians


@dataclass
class CharacterState:
    """What the Blender side keys for one character after a step.

    ``state`` is the code to decide on; ``status`` is its display text (e.g. "target
    unreachable: stopped at closest reachable cell (3, 4)")."""

    name: str
    position: np.ndarray  # (3,) x, y, z; z = ground height under the root
    heading: float  # radians; direction of travel = (cos h, sin h)
    speed: float  # m/s, actual ground speed this step
    clip: str  # 'idle', 'walk', 'run', 'turn_left', 'turn_right', 'uneven' or a play keyword
    clip_rate: float  # playback speed factor matched to the stride (speed / clip root speed)
    goal: str | None  # e.g. "target", "Cube", "character 2", or None
    state: NavState
    status: str  # display text of ``state``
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


def wrap_angle(a):
    """Angles (a float or an array, radians) wrapped to [-pi, pi); returns a numpy value."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def same_box(a: ObstacleSpec, b: ObstacleSpec) -> bool:
    """True when two obstacle specs describe the same box (centre, size, angle within 1e-6)."""
    return (abs(a.center[0] - b.center[0]) < 1e-6 and abs(a.center[1] - b.center[1]) < 1e-6
            and abs(a.size[0] - b.size[0]) < 1e-6 and abs(a.size[1] - b.size[1]) < 1e-6
            and abs(wrap_angle(a.angle - b.angle)) < 1e-6)


@dataclass
class StepFrame:
    """Scratch arrays of one simulation sub-step, shared by its phases (n = characters).

    ``pos`` and ``mode`` alias the simulation's arrays; the phases fill ``desired`` (where
    each character wants to go, (n, 2)), ``want`` (speed, m/s, (n,)) and ``stop_at`` (points
    not to overshoot this step, NaN rows: none)."""

    dt: float
    pos: np.ndarray
    mode: np.ndarray
    cx: np.ndarray  # grid cell of each character
    cy: np.ndarray
    free_here: np.ndarray  # the character's cell is free on the planning grid
    base: np.ndarray  # commanded speed (gait speed times the speed factor)
    desired: np.ndarray
    want: np.ndarray
    stop_at: np.ndarray
