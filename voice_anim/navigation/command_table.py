"""Commands for the simulation: one handler per action, and undo.

:class:`CommandTable` is a mixin of :class:`~.simulation.Simulation` (it works on the
simulation's per-character arrays). :meth:`CommandTable.apply` validates a command dict (shapes
in :mod:`voice_anim.commands`), snapshots the state for undo, and looks the action up in
:attr:`CommandTable.HANDLERS`, a table from action name to handler method.
"""
from __future__ import annotations

import math

import numpy as np

from ..commands import describe, validate_command
from ..errors import PlannerError
from .model import FREE, GOAL, IDLE, PLAY, NavState, ObstacleSpec, wrap_angle

__all__ = ["CommandTable"]

UNDO_DEPTH = 100  # commands kept for undo
_TURNS = {"left": math.pi / 2, "right": -math.pi / 2, "around": math.pi}


class CommandTable:
    """Mixin: command handling for :class:`~.simulation.Simulation` (not usable alone)."""

    # -- entry point -------------------------------------------------------------------------
    def apply(self, command: dict) -> str:
        """Execute one command dict (shapes in :mod:`voice_anim.commands`) for the selected
        characters and return a human-readable message. Raises PlannerError on an unknown or
        invalid command (bad character number, unknown target name...)."""
        cmd = validate_command(command)
        if cmd["action"] == "undo":
            if not self._undo:
                return "nothing to undo"
            label, snap = self._undo.pop()
            self._restore(snap)
            return f"undid: {label}"
        snap = self._snapshot()
        message = self._execute(cmd)
        self._undo.append((describe(cmd), snap))
        del self._undo[:-UNDO_DEPTH]
        return message

    def _execute(self, cmd: dict) -> str:
        action = cmd["action"]
        if action in self.NEED_NO_SELECTION:
            return self.HANDLERS[action](self, cmd)
        idx = self._who()
        if len(idx) == 0:
            return "no character selected"
        handler = self.HANDLERS.get(action)
        if handler is None:
            raise PlannerError(f"command {action!r} is not handled by the simulation")
        return handler(self, cmd, idx, self._label(idx))

    # -- undo --------------------------------------------------------------------------------
    def _snapshot(self) -> dict:
        return {
            "mode": self._mode.copy(), "run": self._run.copy(), "factor": self._factor.copy(),
            "heading_target": self._heading_target.copy(), "selected": self._selected.copy(),
            "arrived": self._arrived.copy(),
            "play_left": self._play_left.copy(), "goal": list(self._goal),
            "goal_key": list(self._goal_key), "active_key": list(self._active_key),
            "play": list(self._play), "status": list(self._status), "state": list(self._state),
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
        for name in ("goal", "goal_key", "active_key", "play", "status", "state"):
            getattr(self, "_" + name)[:n] = snap[name]
        self.added_obstacles = snap["added"]
        self.removed_obstacles = snap["removed"]
        self._fallback_version[:n] = [-1] * n
        self._stall[:n] = 0
        self._best[:n] = np.inf
        self._sync_obstacles()

    # -- helpers -----------------------------------------------------------------------------
    def _who(self) -> np.ndarray:
        return np.nonzero(self._selected)[0]

    def _label(self, idx) -> str:
        if len(idx) == 0:
            return "no character selected"
        return ", ".join(f"{self._names[i]} ({i + 1})" for i in idx)

    def _say(self, i: int, state: NavState, text: str) -> None:
        """Set character ``i``'s state code and its display text together."""
        self._state[i] = state
        self._status[i] = text

    def _set_goal(self, i: int, goal: str | None, key: tuple | None) -> None:
        self._goal[i] = goal
        self._goal_key[i] = key
        self._active_key[i] = key
        self._fallback_version[i] = -1
        self._best[i] = np.inf
        self._stall[i] = 0
        self._arrived[i] = False

    # -- handlers that need no selection -----------------------------------------------------
    def _cmd_select(self, cmd: dict) -> str:
        n = len(self._names)
        c = cmd["character"]
        if c == "all":
            self._selected[:] = True
            return f"selected all {n} characters"
        if c > n:
            raise PlannerError(f"select character {c}: there are only {n} characters")
        self._selected[:] = False
        self._selected[c - 1] = True
        return f"selected {self._label([c - 1])}"

    def _cmd_add_obstacle(self, cmd: dict) -> str:
        xy = self.obstacle_spawn_point(cmd.get("at", "front"), cmd.get("cursor"))
        self._added_count += 1
        sel = self._who()
        angle = float(self._heading[sel[0]]) if len(sel) and cmd.get("at") != "cursor" else 0.0
        spec = ObstacleSpec(f"Obstacle.cmd.{self._added_count:03d}", xy,
                            tuple(self.config.obstacle_size), angle)
        self.added_obstacles.append(spec)
        self._sync_obstacles()
        return f"added obstacle {spec.name} at ({xy[0]:.2f}, {xy[1]:.2f})"

    def _cmd_remove_obstacle(self, cmd: dict) -> str:
        if self.added_obstacles:
            spec = self.added_obstacles.pop()
            self._sync_obstacles()
            return f"removed obstacle {spec.name}"
        live = [ob for ob in self.scene_obstacles if ob.name not in self.removed_obstacles]
        if not live:
            return "no obstacle to remove"
        sel = self._who()
        ref = self._pos[sel].mean(axis=0) if len(sel) else (
            self._pos.mean(axis=0) if len(self._names) else np.zeros(2))
        best = min(live, key=lambda ob: math.hypot(ob.center[0] - ref[0],
                                                   ob.center[1] - ref[1]))
        self.removed_obstacles.add(best.name)
        self._sync_obstacles()
        return f"removed obstacle {best.name} (nearest to the selection)"

    # -- handlers for the selected characters ``idx`` (``who`` labels them) ------------------
    def _cmd_walk(self, cmd: dict, idx: np.ndarray, who: str) -> str:
        action = cmd["action"]  # 'walk' or 'run'
        self._run[idx] = action == "run"
        for i in idx:
            if self._mode[i] in (IDLE, PLAY):
                self._arrived[i] = False
                self._mode[i] = FREE
                self._play[i] = None
                self._heading_target[i] = self._heading[i]
                self._say(i, NavState.WALKING, "walking" if action == "walk" else "running")
        return f"{who}: {'walking' if action == 'walk' else 'running'}"

    def _cmd_stop(self, cmd: dict, idx: np.ndarray, who: str) -> str:
        self._mode[idx] = IDLE
        self._heading_target[idx] = self._heading[idx]
        for i in idx:
            self._set_goal(i, None, None)
            self._play[i] = None
            self._say(i, NavState.STOPPED, "stopped")
        return f"{who}: stopped"

    def _cmd_speed(self, cmd: dict, idx: np.ndarray, who: str) -> str:
        cfg = self.config
        f = cfg.speed_factor_step if cmd["action"] == "faster" else 1.0 / cfg.speed_factor_step
        self._factor[idx] = np.clip(self._factor[idx] * f, cfg.min_speed_factor,
                                    cfg.max_speed_factor)
        return f"{who}: speed x{float(self._factor[idx[0]]):.2f}"

    def _cmd_turn(self, cmd: dict, idx: np.ndarray, who: str) -> str:
        delta = _TURNS[cmd["direction"]]
        for i in idx:
            self._heading_target[i] = float(wrap_angle(self._heading[i] + delta))
            if self._mode[i] == GOAL:
                self._mode[i] = FREE  # manual steering overrides the goal
                self._set_goal(i, None, None)
            elif self._mode[i] == PLAY:
                self._mode[i] = IDLE
                self._play[i] = None
            self._say(i, NavState.TURNING, f"turning {cmd['direction']}")
        return f"{who}: turning {cmd['direction']}"

    def _cmd_go_to(self, cmd: dict, idx: np.ndarray, who: str) -> str:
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
            self._say(i, NavState.GOING, f"going to {name}")
        return f"{who}: going to {name}"

    def _cmd_follow(self, cmd: dict, idx: np.ndarray, who: str) -> str:
        n = len(self._names)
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
            self._say(i, NavState.FOLLOWING, f"following character {c}")
        return f"{self._label(followers)}: following character {c}"

    def _cmd_play(self, cmd: dict, idx: np.ndarray, who: str) -> str:
        cfg = self.config
        clip = cmd["clip"]
        dur = float(cfg.clip_durations.get(clip, cfg.default_clip_duration))
        for i in idx:
            self._mode[i] = PLAY
            self._play[i] = clip
            self._play_left[i] = dur
            self._set_goal(i, None, None)
            self._say(i, NavState.PLAYING, f"playing {clip}")
        return f"{who}: playing {clip}"

    #: action name -> handler; the actions in NEED_NO_SELECTION take only the command
    HANDLERS = {
        "select": _cmd_select, "add_obstacle": _cmd_add_obstacle,
        "remove_obstacle": _cmd_remove_obstacle, "walk": _cmd_walk, "run": _cmd_walk,
        "stop": _cmd_stop, "faster": _cmd_speed, "slower": _cmd_speed, "turn": _cmd_turn,
        "go_to": _cmd_go_to, "follow": _cmd_follow, "play": _cmd_play,
    }
    NEED_NO_SELECTION = frozenset({"select", "add_obstacle", "remove_obstacle"})
