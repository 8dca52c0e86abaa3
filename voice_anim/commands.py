"""The command model shared by voice, typed text, the modal operator and the bake.

A command is a plain dict of one of these shapes (tests/core/test_commands.py holds them)::

    {"action": "walk" | "run" | "stop" | "faster" | "slower" | "undo"
               | "add_obstacle" | "remove_obstacle"}
    {"action": "turn", "direction": "left" | "right" | "around"}
    {"action": "go_to", "target": "target" | "<object name>"}
    {"action": "follow", "character": <int, 1-based>}
    {"action": "select", "character": <int, 1-based> | "all"}
    {"action": "play", "clip": "<keyword>"}

Optional extra keys are allowed and passed through (for example ``"at": "front" | "cursor"``
and ``"cursor": [x, y]`` on ``add_obstacle``). :func:`validate_command` checks a dict and
returns a normalized copy; :class:`CommandQueue` is the bpy-free frame-ordered queue the core
and the tests use (the Blender side keeps its own queue on the scene with the same order).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .errors import PlannerError

__all__ = ["ACTIONS", "SIMPLE_ACTIONS", "TURN_DIRECTIONS", "validate_command", "describe",
           "QueuedCommand", "CommandQueue", "STATE_CHANGING"]

SIMPLE_ACTIONS = ("walk", "run", "stop", "faster", "slower", "undo", "add_obstacle",
                  "remove_obstacle")
ACTIONS = SIMPLE_ACTIONS + ("turn", "go_to", "follow", "select", "play")
TURN_DIRECTIONS = ("left", "right", "around")
# every action but undo changes state that undo can revert
STATE_CHANGING = tuple(a for a in ACTIONS if a != "undo")


def _character_number(value, action: str, allow_all: bool):
    if allow_all and value == "all":
        return "all"
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, str) and value.strip().isdigit():
            value = int(value.strip())
        else:
            want = 'a 1-based integer or "all"' if allow_all else "a 1-based integer"
            raise PlannerError(f'command "{action}": "character" must be {want}, got {value!r}')
    if value < 1:
        raise PlannerError(f'command "{action}": character numbers start at 1, got {value}')
    return value


def validate_command(command) -> dict:
    """Check a command dict and return a normalized copy.

    Raises :class:`PlannerError` saying what is wrong: not a dict, an unknown action, or a
    missing or bad key for that action (see :data:`ACTIONS`).
    """
    if not isinstance(command, dict):
        raise PlannerError(f"a command must be a dict like {{'action': 'walk'}}, got {command!r}")
    action = command.get("action")
    if action not in ACTIONS:
        raise PlannerError(f"unknown command action {action!r}; known actions: "
                           + ", ".join(ACTIONS))
    out = dict(command)
    check = _CHECKS.get(action)
    if check is not None:
        check(command, out)
    return out


def _check_turn(command: dict, out: dict) -> None:
    direction = command.get("direction")
    if direction not in TURN_DIRECTIONS:
        raise PlannerError(f'command "turn": "direction" must be one of '
                           f'{", ".join(TURN_DIRECTIONS)}, got {direction!r}')


def _check_go_to(command: dict, out: dict) -> None:
    target = command.get("target")
    if not isinstance(target, str) or not target.strip():
        raise PlannerError('command "go_to": "target" must be "target" or an object name, '
                           f"got {target!r}")
    out["target"] = target.strip()


def _check_follow(command: dict, out: dict) -> None:
    if "character" not in command:
        raise PlannerError('command "follow" needs "character": <1-based number>')
    out["character"] = _character_number(command["character"], "follow", allow_all=False)


def _check_select(command: dict, out: dict) -> None:
    if "character" not in command:
        raise PlannerError('command "select" needs "character": <1-based number> or "all"')
    out["character"] = _character_number(command["character"], "select", allow_all=True)


def _check_play(command: dict, out: dict) -> None:
    clip = command.get("clip")
    if not isinstance(clip, str) or not clip.strip():
        raise PlannerError('command "play" needs "clip": "<keyword>" such as "jump"')
    out["clip"] = clip.strip()


def _check_add_obstacle(command: dict, out: dict) -> None:
    at = command.get("at", "front")
    if at not in ("front", "cursor"):
        raise PlannerError(f'command "add_obstacle": "at" must be "front" or "cursor", '
                           f"got {at!r}")
    out["at"] = at
    if "cursor" in command and command["cursor"] is not None:
        cur = command["cursor"]
        try:
            out["cursor"] = (float(cur[0]), float(cur[1]))
        except (TypeError, ValueError, IndexError):
            raise PlannerError('command "add_obstacle": "cursor" must be [x, y], got '
                               f"{cur!r}") from None


# action -> the check of its keys (actions without keys have none)
_CHECKS = {"turn": _check_turn, "go_to": _check_go_to, "follow": _check_follow,
           "select": _check_select, "play": _check_play, "add_obstacle": _check_add_obstacle}


def describe(command: dict) -> str:
    """Short human-readable text of a (valid) command, for history lists and messages."""
    a = command.get("action")
    if a == "turn":
        return f"turn {command.get('direction')}"
    if a == "go_to":
        t = command.get("target")
        return "go to the target" if t == "target" else f"go to {t}"
    if a == "follow":
        return f"follow character {command.get('character')}"
    if a == "select":
        c = command.get("character")
        return "select all" if c == "all" else f"select character {c}"
    if a == "play":
        return f"play {command.get('clip')}"
    return str(a).replace("_", " ")


@dataclass(order=True)
class QueuedCommand:
    """One queued command; ordered by frame, then by arrival."""

    frame: int
    seq: int
    source: str = field(compare=False, default="text")  # 'voice', 'text', 'script', ...
    command: dict = field(compare=False, default_factory=dict)


class CommandQueue:
    """Frame-ordered command queue: ``push`` validates, ``pop_due(frame)`` returns the
    commands due at or before ``frame`` in order and removes them."""

    def __init__(self):
        self._items: list[QueuedCommand] = []
        self._seq = 0

    def push(self, command: dict, frame: int = 0, source: str = "text") -> QueuedCommand:
        item = QueuedCommand(int(frame), self._seq, source, validate_command(command))
        self._seq += 1
        self._items.append(item)
        self._items.sort()
        return item

    def pop_due(self, frame: int) -> list[QueuedCommand]:
        due = [it for it in self._items if it.frame <= frame]
        self._items = [it for it in self._items if it.frame > frame]
        return due

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self):
        return iter(list(self._items))
