"""The scene's command queue: where voice, typed text and the UI put commands.

Commands are the plain dicts of ``voice_anim.commands`` (``{"action": "walk"}``,
``{"action": "turn", "direction": "left"}``, ...), stored as JSON with the frame they were
issued at. The modal simulation and the headless bake both drain it with ``pop_due()``, so a
command given at frame N has the same effect live and baked.
"""
import json

import bpy
from bpy.props import CollectionProperty, IntProperty, StringProperty
from bpy.types import PropertyGroup

from ..voice_anim.commands import describe

# What a character does (one at a time): a later one replaces an earlier one still queued for
# the same selection. turn, faster, slower, obstacles and select add to it instead.
ACTIVITIES = frozenset({"walk", "run", "stop", "go_to", "follow", "play"})


class VoiceAnimQueuedCommand(PropertyGroup):
    payload: StringProperty(name="Command", description="The command, as JSON")
    frame: IntProperty(name="Frame", description="Frame the command takes effect at")
    source: StringProperty(name="Source", description="Where it came from: voice, text, ui, script")
    replaces: StringProperty(name="Replaces", description="The queued command this one replaces "
                             "(an earlier activity of the same characters), as text; or empty")


class VoiceAnimCommandQueue(PropertyGroup):
    items: CollectionProperty(type=VoiceAnimQueuedCommand)


def push_command(scene, command: dict, source: str = "script", frame: int | None = None) -> None:
    """Append ``command`` to ``scene``'s queue, due at ``frame`` (default: the current frame)."""
    if not isinstance(command, dict) or "action" not in command:
        raise ValueError(f"not a Voice Anim command (needs an 'action' key): {command!r}")
    replaced = replaced_command(scene, command)
    item = scene.voice_anim.commands.items.add()
    item.replaces = describe(replaced) if replaced else ""
    item.payload = json.dumps(command, sort_keys=True)
    item.frame = scene.frame_current if frame is None else int(frame)
    item.source = source


def replaced_command(scene, command: dict) -> dict | None:
    """The queued activity ``command`` would replace: the last one queued after the last
    select (the same characters), when ``command`` is an activity too; else None."""
    if command.get("action") not in ACTIVITIES:
        return None
    for queued in reversed(pending(scene)):
        if queued.get("action") == "select":
            return None
        if queued.get("action") in ACTIVITIES:
            return queued
    return None


def pop_due(scene, frame: int) -> list[dict]:
    """Remove and return, in order, every queued command due at or before ``frame``."""
    items = scene.voice_anim.commands.items
    due, keep = [], []
    for i, item in enumerate(items):
        (due if item.frame <= frame else keep).append(i)
    commands = [json.loads(items[i].payload) for i in due]
    for i in reversed(due):
        items.remove(i)
    return commands


def pending(scene) -> list[dict]:
    return [json.loads(item.payload) for item in scene.voice_anim.commands.items]


classes = (VoiceAnimQueuedCommand, VoiceAnimCommandQueue)
register, unregister = bpy.utils.register_classes_factory(classes)
