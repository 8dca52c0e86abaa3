"""The shared command model: the exact dict shapes, validation messages, queue order."""
from __future__ import annotations

import pytest

from voice_anim.commands import ACTIONS, CommandQueue, describe, validate_command
from voice_anim.errors import PlannerError

VALID = [
    {"action": "walk"}, {"action": "run"}, {"action": "stop"}, {"action": "faster"},
    {"action": "slower"}, {"action": "undo"}, {"action": "add_obstacle"},
    {"action": "remove_obstacle"},
    {"action": "turn", "direction": "left"}, {"action": "turn", "direction": "right"},
    {"action": "turn", "direction": "around"},
    {"action": "go_to", "target": "target"}, {"action": "go_to", "target": "Cube.001"},
    {"action": "follow", "character": 1},
    {"action": "select", "character": 2}, {"action": "select", "character": "all"},
    {"action": "play", "clip": "jump"},
    {"action": "add_obstacle", "at": "cursor", "cursor": [1.0, 2.0]},
]


@pytest.mark.parametrize("cmd", VALID, ids=lambda c: describe(c))
def test_valid_shapes_pass_through(cmd):
    out = validate_command(cmd)
    assert out["action"] == cmd["action"]
    for key, value in cmd.items():
        if key != "cursor":
            assert out[key] == value
    assert out is not cmd  # a copy


@pytest.mark.parametrize("cmd, words", [
    ({"action": "fly"}, "unknown command action"),
    ({}, "unknown command action"),
    ("walk", "must be a dict"),
    ({"action": "turn"}, "direction"),
    ({"action": "turn", "direction": "up"}, "direction"),
    ({"action": "go_to"}, "target"),
    ({"action": "go_to", "target": "  "}, "target"),
    ({"action": "follow"}, "character"),
    ({"action": "follow", "character": "all"}, "1-based integer"),
    ({"action": "follow", "character": 0}, "start at 1"),
    ({"action": "select", "character": True}, "character"),
    ({"action": "play"}, "clip"),
    ({"action": "add_obstacle", "at": "sky"}, "front"),
    ({"action": "add_obstacle", "cursor": "here"}, "cursor"),
])
def test_invalid_commands_say_what_is_wrong(cmd, words):
    with pytest.raises(PlannerError, match=words):
        validate_command(cmd)


def test_extra_keys_allowed_and_numbers_from_text():
    out = validate_command({"action": "select", "character": "3", "source": "voice"})
    assert out == {"action": "select", "character": 3, "source": "voice"}
    assert set(ACTIONS) >= {"walk", "go_to", "play", "undo"}


def test_queue_orders_by_frame_then_arrival_and_pops_due():
    q = CommandQueue()
    q.push({"action": "run"}, frame=5, source="voice")
    q.push({"action": "walk"}, frame=2)
    q.push({"action": "stop"}, frame=5)
    q.push({"action": "turn", "direction": "left"}, frame=9)
    assert [c.command["action"] for c in q.pop_due(1)] == []
    due = q.pop_due(5)
    assert [c.command["action"] for c in due] == ["walk", "run", "stop"]
    assert due[1].source == "voice" and len(q) == 1
    with pytest.raises(PlannerError):
        q.push({"action": "nope"})
    assert len(q) == 1


def test_describe():
    assert describe({"action": "go_to", "target": "target"}) == "go to the target"
    assert describe({"action": "select", "character": "all"}) == "select all"
    assert describe({"action": "add_obstacle"}) == "add obstacle"
