"""What a simulation run did, per character: the numbers a director checks after a bake.

Plain data in, plain data out (no bpy). The Blender side records, every simulated frame, each
character's position and status and the commands it received, plus which obstacles stood where
from which frame; :func:`run_report` turns that into one :class:`CharacterReport` per character:

* path length on the ground (metres, 3D: the ramp counts);
* the frames it arrived somewhere (its state code turning to ``NavState.ARRIVED``);
* the commands it got (a command goes to the characters selected once it has been applied, so
  "select character two" counts for character 2);
* the closest approach to every other character (centre to centre) and to any obstacle that
  stood there at that frame (centre to the box's edge; negative means inside the box).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .model import NavState

__all__ = ["ObstacleSpan", "CharacterTrack", "CharacterReport", "run_report", "describe",
           "box_distance"]


@dataclass
class ObstacleSpan:
    """A box obstacle (Blender X, Y; metres; radians) and the frames it stood in the scene."""

    name: str
    center: tuple[float, float]
    size: tuple[float, float]
    angle: float = 0.0
    first_frame: int | None = None    # None: from the start
    last_frame: int | None = None     # None: to the end


@dataclass
class CharacterTrack:
    """What the simulation recorded for one character, one entry per frame.

    ``statuses`` are the display texts (``CharacterState.status``); ``states`` the codes
    (``CharacterState.state``, a :class:`NavState` or its value). A track recorded without
    codes (``states`` None) has them derived from the texts, as older recordings did."""

    name: str
    frames: np.ndarray                # (N,) int
    positions: np.ndarray             # (N, 3)
    statuses: list[str] = field(default_factory=list)
    commands: list[tuple[int, dict]] = field(default_factory=list)
    states: list[NavState | str | None] | None = None


@dataclass
class CharacterReport:
    """What one character did over a run (see the module docstring); :meth:`to_dict` gives
    the JSON form the scene stores, :meth:`lines` the printed summary."""

    name: str
    number: int
    frames: int
    path_length: float
    arrivals: list[tuple[int, str]]   # (frame, where), e.g. (212, "target")
    commands: list[tuple[int, dict]]
    closest_character: float          # metres, centre to centre; inf when alone
    closest_character_name: str
    closest_obstacle: float           # metres, centre to box edge; inf when there is none
    closest_obstacle_name: str
    final_status: str

    def to_dict(self) -> dict:
        """The report as JSON-ready data: infinite distances become None, floats round to
        4 places, arrivals become lists and commands ``{"frame", "command"}`` dicts."""
        d = asdict(self)
        for key in ("closest_character", "closest_obstacle", "path_length"):
            d[key] = None if math.isinf(d[key]) else round(float(d[key]), 4)
        d["arrivals"] = [list(a) for a in self.arrivals]
        d["commands"] = [{"frame": f, "command": c} for f, c in self.commands]
        return d

    def lines(self) -> list[str]:
        """The summary the demo prints for this character (see :func:`describe`)."""
        return describe(self.to_dict())


def describe(report: dict) -> list[str]:
    """Three human lines for one :meth:`CharacterReport.to_dict` (the JSON the scene stores in
    ``run_report``): path and arrivals, commands, closest approaches."""
    arrived = ", ".join(f"{where} at frame {frame}" for frame, where in report["arrivals"])
    said = "; ".join(f"{c['frame']}: " + " ".join(str(v) for v in c["command"].values())
                     for c in report["commands"])
    sep, obst = report["closest_character"], report["closest_obstacle"]
    return [f"{report['name']}: path {report['path_length']:.1f} m, arrived "
            f"{arrived or 'nowhere'} (now: {report['final_status']})",
            f"    commands: {said or 'none'}",
            "    closest: " + (f"{sep:.2f} m from {report['closest_character_name']}"
                               if sep is not None else "no other character") + ", "
            + (f"{obst:.2f} m from obstacle {report['closest_obstacle_name']}"
               if obst is not None else "no obstacles")]


def box_distance(points: np.ndarray, center, size, angle: float) -> np.ndarray:
    """Signed distance from 2D points (N, 2) to a rotated box's boundary (negative inside)."""
    p = np.asarray(points, dtype=float)[:, :2] - np.asarray(center, dtype=float)
    c, s = math.cos(angle), math.sin(angle)
    local = np.column_stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]])
    q = np.abs(local) - np.asarray(size, dtype=float) / 2.0
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


def _codes(track: CharacterTrack) -> list[NavState | None]:
    """The track's state code per frame (None where none was recorded)."""
    return [None if s is None else NavState(s) for s in (track.states or [])]


def _arrivals(frames, statuses, codes) -> list[tuple[int, str]]:
    """(frame, where) each time the code turns to ARRIVED; ``where`` is the display text
    after "arrived at " (the goal, with any note on it)."""
    out, before = [], None
    # statuses and codes are optional: a track without them (or cut short) has no arrivals
    for frame, status, code in zip(frames, statuses, codes, strict=False):
        if code is NavState.ARRIVED and before is not NavState.ARRIVED:
            status = status or ""
            where = status.split(" at ", 1)[1] if " at " in status else status
            out.append((int(frame), where))
        before = code
    return out


def run_report(tracks: list[CharacterTrack], obstacles: list[ObstacleSpan]) -> list[CharacterReport]:
    """One :class:`CharacterReport` per track, in order (the character numbers are 1-based
    positions). ``obstacles`` are the boxes with the frames they stood in the scene."""
    reports = []
    for number, track in enumerate(tracks, 1):
        frames = np.asarray(track.frames, dtype=int)
        pos = np.asarray(track.positions, dtype=float).reshape(-1, 3)
        length = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()) if len(pos) > 1 else 0.0

        best_c, best_c_name = math.inf, ""
        for other in tracks:
            if other is track or not len(other.frames):
                continue
            ofr = np.asarray(other.frames, dtype=int)
            common, ia, ib = np.intersect1d(frames, ofr, return_indices=True)
            if not len(common):
                continue
            opos = np.asarray(other.positions, dtype=float).reshape(-1, 3)
            d = np.linalg.norm(pos[ia, :2] - opos[ib, :2], axis=1)
            if d.min() < best_c:
                best_c, best_c_name = float(d.min()), other.name

        best_o, best_o_name = math.inf, ""
        for box in obstacles:
            mask = np.ones(len(frames), dtype=bool)
            if box.first_frame is not None:
                mask &= frames >= box.first_frame
            if box.last_frame is not None:
                mask &= frames <= box.last_frame
            if not mask.any():
                continue
            d = box_distance(pos[mask], box.center, box.size, box.angle)
            if d.min() < best_o:
                best_o, best_o_name = float(d.min()), box.name

        reports.append(CharacterReport(
            name=track.name, number=number, frames=len(frames), path_length=length,
            arrivals=_arrivals(frames, track.statuses, _codes(track)), commands=list(track.commands),
            closest_character=best_c, closest_character_name=best_c_name,
            closest_obstacle=best_o, closest_obstacle_name=best_o_name,
            final_status=(track.statuses[-1] if track.statuses else "") or "idle"))
    return reports
