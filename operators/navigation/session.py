"""One run of the navigation simulation over a scene: the Blender side of Simulate Characters
(live, modal) and Bake Simulation (headless), one stepping code path.

``SimulationSession``:

* ``begin(context)`` remembers the scene as it was (actions, transforms, rotation modes, the
  command queue, the frame), gathers the grid, ground heights, obstacles, targets and characters
  (``scene_io``), builds the core ``Simulation`` and gives every character a fresh root action.
* ``step_frame(context, frame)`` picks up moved/added/removed obstacles and targets, drains the
  scene command queue (``command_queue.pop_due``), handles the Blender half of commands
  ("add_obstacle" creates a cube in the "Voice Anim Obstacles" collection, "remove_obstacle"
  takes one away, "undo" reverts those too), steps the core and records root location,
  heading, clip and clip rate of every character for that frame. Live runs also key that frame
  at once, so the timeline shows it while it plays.
* ``finish()`` writes all recorded keys in bulk (``keys.write_fcurves``) and lays out the clips
  as NLA strips (``clips.layout_clip_strips``: stride-matched scale, blend in/out).
* ``restore()`` puts the scene back exactly as ``begin`` found it (cancel).

Nothing keyed before a run is destroyed: a character's previous action is kept (fake user, and
named in ``Object.voice_anim.nav.previous_action``) and parked on a muted NLA track; the run's keys
go into a new action ("<name> Navigation"; a later run replaces it). The keyed custom property
``["voice_anim_clip_rate"]`` records the core's per-frame clip rate. Armature characters with a
"Hip" bone get clip strips (``clips``); empties and other objects get root keys only.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import bpy
import numpy as np

from ...voice_anim.errors import PlannerError
from ...voice_anim.navigation import report as report_mod
from ...voice_anim.navigation import simulation as navigation
from ...voice_anim.navigation.grid import Grid
from .. import keys
from ..command_queue import pop_due
from . import overlay, scene_io
from .clips import (
    CLIP_KEYWORDS,
    CLIP_RATE_PROP,
    IN_PLACE_PROP,
    ClipAction,
    in_place_clip,
    layout_clip_strips,
    plays_clips,
)
from .obstacles import appear_at, delete_spawned, make_obstacle_cube

TRACK_BEFORE = "Voice Anim: before navigation"
ROOT_GROUP = "Root"
NAVIGATION_PROP = "voice_anim_navigation"   # on an Action: the output of a navigation run


@dataclass
class _ObjectSnapshot:
    name: str
    location: tuple
    rotation_mode: str
    rotation_euler: tuple
    rotation_quaternion: tuple
    had_animation_data: bool
    action: object            # bpy.types.Action | None
    slot_handle: int | None
    action_fake_user: bool
    nla_tracks: tuple         # names of the tracks that existed
    track_mutes: dict
    nav_status: str
    nav_state: str
    nav_clip: str
    nav_speed: float
    previous_action: str


@dataclass
class _SceneSnapshot:
    frame: int
    queue: list               # (payload, frame, source)
    obstacles: set            # names of objects in the obstacles collection
    actions: set              # names of every action
    objects: dict = field(default_factory=dict)   # name -> _ObjectSnapshot


def _snapshot_object(obj) -> _ObjectSnapshot:
    anim = obj.animation_data
    action = anim.action if anim else None
    return _ObjectSnapshot(
        name=obj.name, location=tuple(obj.location), rotation_mode=obj.rotation_mode,
        rotation_euler=tuple(obj.rotation_euler), rotation_quaternion=tuple(obj.rotation_quaternion),
        had_animation_data=anim is not None, action=action,
        slot_handle=keys.slot_handle(keys.object_slot(obj)),
        action_fake_user=bool(action.use_fake_user) if action else False,
        nla_tracks=tuple(t.name for t in anim.nla_tracks) if anim else (),
        track_mutes={t.name: t.mute for t in anim.nla_tracks} if anim else {},
        nav_status=obj.voice_anim.nav.status, nav_state=obj.voice_anim.nav.state,
        nav_clip=obj.voice_anim.nav.clip, nav_speed=obj.voice_anim.nav.speed,
        previous_action=obj.voice_anim.nav.previous_action)


def _restore_object(obj, snap: _ObjectSnapshot) -> None:
    """Put ``obj``'s animation data, transform and navigation status back as ``snap`` has them."""
    anim = obj.animation_data
    if anim is not None:
        for track in list(anim.nla_tracks):
            if track.name not in snap.nla_tracks:
                anim.nla_tracks.remove(track)
            elif track.name in snap.track_mutes:
                track.mute = snap.track_mutes[track.name]
        ours = anim.action
        keys.set_action(obj, snap.action,
                        keys.slot_by_handle(snap.action, snap.slot_handle))
        if ours is not None and ours.get(NAVIGATION_PROP):
            bpy.data.actions.remove(ours)
        if snap.action is not None:
            snap.action.use_fake_user = snap.action_fake_user
        if not snap.had_animation_data and not anim.nla_tracks and anim.action is None:
            obj.animation_data_clear()
    if CLIP_RATE_PROP in obj.keys():
        del obj[CLIP_RATE_PROP]
    obj.rotation_mode = snap.rotation_mode
    obj.location = snap.location
    obj.rotation_euler = snap.rotation_euler
    obj.rotation_quaternion = snap.rotation_quaternion
    nav = obj.voice_anim.nav
    nav.status, nav.state = snap.nav_status, snap.nav_state
    nav.clip, nav.speed = snap.nav_clip, snap.nav_speed
    nav.previous_action = snap.previous_action


# ---------------------------------------------------------------------------------------------
# The session


@dataclass
class _Record:
    """Per character, per simulated frame."""

    frames: list = field(default_factory=list)
    positions: list = field(default_factory=list)
    headings: list = field(default_factory=list)
    clips: list = field(default_factory=list)
    rates: list = field(default_factory=list)
    speeds: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    states: list = field(default_factory=list)
    commands: list = field(default_factory=list)   # (frame, command dict) it received


def _dataclass_kwargs(cls, values: dict) -> dict:
    names = getattr(cls, "__dataclass_fields__", None)
    return {k: v for k, v in values.items() if names is None or k in names}


class SimulationSession:
    """One run of the navigation simulation over a scene (see the module docstring)."""

    def __init__(self, scene, live: bool = False):
        self.scene = scene
        self.live = live
        self.sim = None
        self.grid = None
        self.snapshot: _SceneSnapshot | None = None
        self.character_names: list[str] = []
        self.actions: dict[str, str] = {}            # character -> name of the run's root action
        self.records: dict[str, _Record] = {}
        self.messages: list[str] = []
        self.spawned: list[str] = []                 # obstacles created by commands, in order
        self.removed: dict[str, object] = {}         # obstacle name -> unlinked object
        self.history: list[tuple[str, str]] = []     # ('add'|'remove'|'core', obstacle name)
        self.clips: dict[str, ClipAction] = {}
        self.replaced: list[str] = []                # earlier runs' root actions this one replaces
        self.last_frame: int | None = None
        self.current_frame: int = scene.frame_current  # the frame being stepped (commands act at it)
        self.fps = scene.render.fps / scene.render.fps_base
        self._geometry = None
        self.finished = False
        self.obstacle_spans: list = []               # report.ObstacleSpan, in the order seen
        self.report: list = []                       # report.CharacterReport after finish()

    # -- helpers ------------------------------------------------------------------------------
    def _objects(self):
        return [self.scene.objects[name] for name in self.character_names
                if name in self.scene.objects]

    def _build_grid(self, context):
        settings = scene_io.nav_settings(self.scene)
        depsgraph = context.evaluated_depsgraph_get()
        self._geometry = scene_io.ground_geometry(self.scene, depsgraph, None)
        cell = settings.cell_size
        if settings.auto_extent and self._geometry is not None:
            origin, width, height = scene_io.fit_extent(self._geometry, cell)
        else:
            origin, width, height = tuple(settings.grid_origin), settings.grid_width, \
                settings.grid_height
        grid = Grid(width, height, cell_size=cell, origin=origin)
        xs, ys = scene_io.cell_centers(origin, width, height, cell)
        if self._geometry is None:
            heights = np.zeros((height, width))
            floor = np.ones((height, width), dtype=bool)
        else:
            heights, floor = scene_io.ray_cast_heights(self._geometry, xs, ys)
        grid.heights[...] = heights
        if not floor.all():
            grid.set_free(floor, 0, 0)
        self.floor = floor
        self.grid = grid
        return grid, heights

    def _obstacle_specs(self):
        return [navigation.ObstacleSpec(name=f.name, center=f.center, size=f.size, angle=f.angle)
                for f in scene_io.gather_obstacles(self.scene)]

    # -- begin --------------------------------------------------------------------------------
    def begin(self, context) -> None:
        scene = self.scene
        settings = scene_io.nav_settings(scene)
        chars = scene_io.characters(scene)
        self.character_names = [o.name for o in chars]
        items = scene.voice_anim.commands.items
        self.snapshot = _SceneSnapshot(
            frame=scene.frame_current,
            queue=[(i.payload, i.frame, i.source) for i in items],
            obstacles={o.name for o in scene_io.obstacle_objects(scene)},
            actions=set(bpy.data.actions.keys()),
            objects={o.name: _snapshot_object(o) for o in chars})

        grid, heights = self._build_grid(context)
        rigs = [o for o in chars if plays_clips(o)]
        for keyword in CLIP_KEYWORDS:
            clip = None
            if settings.use_clips and rigs:
                clip = in_place_clip(keyword, self.fps, rigs[0])
            if clip is not None:
                self.clips[keyword] = clip
        config_values = scene_io.sim_config_kwargs(settings)
        clip_speeds = {k: c.root_speed for k, c in self.clips.items() if c.root_speed > 0}
        if clip_speeds:
            config_values["clip_speeds"] = {**navigation.SimConfig().clip_speeds, **clip_speeds}
        config = navigation.SimConfig(**_dataclass_kwargs(navigation.SimConfig, config_values))
        self.sim = navigation.Simulation(grid, config)
        if hasattr(self.sim, "set_heights"):
            self.sim.set_heights(heights)
        for obj in chars:
            position, heading = scene_io.character_pose(obj)
            self.sim.add_character(obj.name, position[:2], heading)
        self.sim.set_obstacles(self._obstacle_specs())
        self.sim.set_targets(scene_io.gather_targets(scene))
        for footprint in scene_io.gather_obstacles(scene):
            self._span_open(footprint, None)

        # Start goals, as if the commands had been given before the first frame.
        goals = [(i, o.voice_anim.nav.goal) for i, o in enumerate(chars, 1) if o.voice_anim.nav.goal]
        for number, goal in goals:
            self._apply_core({"action": "select", "character": number})
            self._apply_core({"action": "go_to", "target": goal})
        if goals:   # back to the core's default selection: character 1
            self._apply_core({"action": "select", "character": 1})

        for number, obj in enumerate(chars, 1):
            self._prepare_character(obj, number)
        self.last_frame = None

    def _prepare_character(self, obj, number: int) -> None:
        """Give ``obj`` a new root action; park its previous one, never delete it."""
        anim = obj.animation_data or obj.animation_data_create()
        previous = anim.action
        if previous is not None and previous.get(NAVIGATION_PROP):
            # The output of an earlier run: replaced, not parked (cancel puts it back; undo too).
            anim.action = None
            self.replaced.append(previous.name)
        elif previous is not None:
            previous.use_fake_user = True
            obj.voice_anim.nav.previous_action = previous.name
            track = anim.nla_tracks.new()
            track.name = TRACK_BEFORE
            frame0 = previous.frame_range[0]
            strip = track.strips.new(previous.name, int(frame0), previous)
            strip.name = previous.name
            track.mute = True
            anim.action = None
        action = keys.new_object_action(obj, f"{obj.name} Navigation")
        action[NAVIGATION_PROP] = True
        if obj.rotation_mode in ('QUATERNION', 'AXIS_ANGLE'):
            obj.rotation_mode = 'XYZ'
        obj.voice_anim.nav.number = number
        obj.voice_anim.nav.status = ""
        obj.voice_anim.nav.state = ""
        self.actions[obj.name] = action.name
        self.records[obj.name] = _Record()

    # -- obstacle spans (for the run report) --------------------------------------------------
    def _span_open(self, footprint, frame) -> None:
        self.obstacle_spans.append(report_mod.ObstacleSpan(
            footprint.name, footprint.center, footprint.size, footprint.angle, first_frame=frame))

    def _span_close(self, name: str) -> None:
        for span in reversed(self.obstacle_spans):
            if span.name == name and span.last_frame is None:
                span.last_frame = self.current_frame - 1
                return

    # -- commands -----------------------------------------------------------------------------
    def _apply_core(self, command: dict) -> str:
        try:
            message = self.sim.apply(command)
        except PlannerError as err:
            message = f"command {command!r} refused: {err}"
        if message:
            self.messages.append(str(message))
        return message or ""

    def _spawn_obstacle(self, command: dict) -> str:
        settings = scene_io.nav_settings(self.scene)
        where = command.get("at", "front")
        cursor = tuple(self.scene.cursor.location)[:2]
        x, y = self.sim.obstacle_spawn_point(where, cursor_xy=cursor)
        size = settings.obstacle_size
        z = scene_io.ground_height_at(self._geometry, x, y) if self._geometry is not None else 0.0
        obj = make_obstacle_cube(self.scene, (x, y, z + size / 2.0), size)
        obj.voice_anim.nav.spawned_by_command = True
        appear_at(obj, self.current_frame, self.scene.frame_start)
        self.obstacle_spans.append(report_mod.ObstacleSpan(
            obj.name, (x, y), (size, size), 0.0, first_frame=self.current_frame))
        self.spawned.append(obj.name)
        self.history.append(("add", obj.name))
        return f"added obstacle {obj.name} at ({x:.2f}, {y:.2f})"

    def _remove_obstacle(self) -> str:
        present = {o.name: o for o in scene_io.obstacle_objects(self.scene)}
        name = next((n for n in reversed(self.spawned) if n in present), None)
        if name is None and present:
            # Nearest to the selected characters (or to all of them).
            states = self._states()
            chosen = [s for s in states if getattr(s, "selected", False)] or states
            points = np.array([s.position[:2] for s in chosen]) if chosen else np.zeros((1, 2))
            def distance(obj):
                loc = np.array(obj.matrix_world.translation[:2])
                return float(np.min(np.linalg.norm(points - loc, axis=1)))
            name = min(present.values(), key=distance).name
        if name is None:
            return "no obstacle to remove"
        obj = present[name]
        for coll in list(obj.users_collection):
            coll.objects.unlink(obj)
        self._span_close(name)
        self.removed[name] = obj.name
        self.history.append(("remove", name))
        return f"removed obstacle {name}"

    def _undo(self) -> str:
        if self.history and self.history[-1][0] in ("add", "remove"):
            kind, name = self.history.pop()
            if kind == "add":
                obj = bpy.data.objects.get(name)
                if obj is not None:
                    delete_spawned(obj)
                self._span_close(name)
                if name in self.spawned:
                    self.spawned.remove(name)
                return f"undid: added obstacle {name}"
            self.removed.pop(name, None)
            obj = bpy.data.objects.get(name)
            if obj is not None:
                scene_io.obstacles_collection(self.scene, create=True).objects.link(obj)
                self._span_open(scene_io.obstacle_footprint(obj), self.current_frame)
            return f"undid: removed obstacle {name}"
        if self.history:
            self.history.pop()
        return self._apply_core({"action": "undo"})

    def handle_command(self, command: dict) -> str:
        """The Blender half of one command; everything else goes to the core."""
        action = command.get("action")
        if action == "add_obstacle":
            message = self._spawn_obstacle(command)
        elif action == "remove_obstacle":
            message = self._remove_obstacle()
        elif action == "undo":
            message = self._undo()
        else:
            message = self._apply_core(command)
            if action not in ("select",):
                self.history.append(("core", action))
            return message
        self.messages.append(message)
        return message

    # -- stepping -----------------------------------------------------------------------------
    def _states(self):
        states = getattr(self.sim, "states", None)
        if callable(states):
            states = states()
        if states is None:
            states = getattr(self.sim, "characters", [])
        return list(states)

    def step_frame(self, context, frame: int):
        """Advance the simulation to ``frame`` and record (live: also key) every character."""
        scene = self.scene
        steps = 1 if self.last_frame is None else max(1, frame - self.last_frame)
        self.current_frame = frame
        for command in pop_due(scene, frame):
            self.handle_command(command)
            for number in self.sim.selected:   # who it went to (after a select: the selected)
                name = self.character_names[number - 1]
                if name in self.records:
                    self.records[name].commands.append((frame, dict(command)))
        self.sim.set_obstacles(self._obstacle_specs())
        self.sim.set_targets(scene_io.gather_targets(scene))
        states = self.sim.step(steps / self.fps)
        self.last_frame = frame
        by_name = {s.name: s for s in states}
        for obj in self._objects():
            state = by_name.get(obj.name)
            if state is None:
                continue
            record = self.records[obj.name]
            heading = float(state.heading)
            if record.headings:   # unwrap, so rotation keys never spin the long way round
                previous = record.headings[-1]
                heading = previous + (heading - previous + math.pi) % (2 * math.pi) - math.pi
            record.frames.append(frame)
            record.positions.append(tuple(float(v) for v in state.position))
            record.headings.append(heading)
            record.clips.append(str(state.clip))
            record.rates.append(float(state.clip_rate))
            record.speeds.append(float(state.speed))
            record.statuses.append(state.status or "")
            record.states.append(state.state.value)
            nav = obj.voice_anim.nav
            if nav.status != state.status:
                nav.status = state.status or ""
            nav.state = state.state.value
            nav.clip, nav.speed = str(state.clip), float(state.speed)
            if self.live:
                self._apply_transform(obj, state.position, heading)
                action = bpy.data.actions[self.actions[obj.name]]
                keys.insert_key(action, "location", frame, state.position, ROOT_GROUP)
                keys.insert_key(action, "rotation_euler", frame, self._rotation(obj, heading),
                                ROOT_GROUP)
        self._publish_overlay(states)
        return states

    def _rotation(self, obj, heading: float):
        snap = self.snapshot.objects.get(obj.name)
        rx, ry = (snap.rotation_euler[0], snap.rotation_euler[1]) if snap else (0.0, 0.0)
        return (rx, ry, heading + scene_io.HEADING_TO_ROTATION_Z)

    def _apply_transform(self, obj, position, heading: float) -> None:
        obj.location = tuple(float(v) for v in position)
        obj.rotation_euler = self._rotation(obj, heading)

    def _publish_overlay(self, states) -> None:
        """Grid outline, cells a character centre may not enter (obstacles + safety border,
        from the core's planning grid) and every character's current grid path."""
        if not overlay.enabled():
            return
        plan = getattr(self.sim, "plan", self.grid)
        xs, ys = scene_io.cell_centers(plan.origin, plan.width, plan.height, plan.cell_size)
        heights = np.asarray(plan.heights)
        rows, cols = np.nonzero(~np.asarray(plan.free))
        points = np.column_stack([xs[cols], ys[rows], heights[rows, cols] + 0.02])
        x0, x1, y0, y1 = xs[0], xs[-1], ys[0], ys[-1]
        z = float(heights.min()) if heights.size else 0.0
        corners = [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
        border = [c for i in range(4) for c in (corners[i], corners[(i + 1) % 4])]
        lines = []
        for number in range(1, len(self.character_names) + 1):
            path = self.sim.path_of(number) if hasattr(self.sim, "path_of") else np.zeros((0, 2))
            if len(path) < 2:
                continue
            col = np.clip(np.round((path[:, 0] - plan.origin[0]) / plan.cell_size).astype(int),
                          0, plan.width - 1)
            row = np.clip(np.round((path[:, 1] - plan.origin[1]) / plan.cell_size).astype(int),
                          0, plan.height - 1)
            pts = np.column_stack([path, heights[row, col] + 0.05])
            lines.append(np.repeat(pts, 2, axis=0)[1:-1])
        paths = np.concatenate(lines) if lines else np.zeros((0, 3))
        overlay.publish(border=border, blocked=points, paths=paths)

    # -- finish / restore ---------------------------------------------------------------------
    def finish(self) -> str:
        """Write every recorded key in bulk, lay out the clips, and summarize the run."""
        for obj in self._objects():
            record = self.records[obj.name]
            if not record.frames:
                continue
            action = bpy.data.actions[self.actions[obj.name]]
            frames = np.array(record.frames, dtype=float)
            positions = np.array(record.positions)
            rotations = np.array([self._rotation(obj, h) for h in record.headings])
            keys.write_fcurves(action, "location", 3, frames, positions, group=ROOT_GROUP)
            keys.write_fcurves(action, "rotation_euler", 3, frames, rotations, group=ROOT_GROUP)
            obj[CLIP_RATE_PROP] = 1.0
            keys.write_fcurves(action, f'["{CLIP_RATE_PROP}"]', 1, frames,
                               np.array(record.rates), group="Clip")
            if self.clips and plays_clips(obj):
                for keyword in set(record.clips) - set(self.clips):   # play clips: jump, wave...
                    clip = in_place_clip(keyword, self.fps, obj)
                    if clip is not None:
                        self.clips[keyword] = clip
                layout_clip_strips(obj, record, self.clips, self.fps)
        for name in self.replaced:
            action = bpy.data.actions.get(name)
            if action is not None and action.users == 0:
                bpy.data.actions.remove(action)
        self.replaced.clear()
        self.finished = True
        summary = self.summary()
        settings = scene_io.nav_settings(self.scene)
        settings.last_report = summary[:1000]
        self.report = self.run_report()
        settings.run_report = json.dumps([r.to_dict() for r in self.report])
        for name in self.removed:   # removed obstacles go for good once the run is kept
            obj = bpy.data.objects.get(name)
            if obj is not None and not obj.users_collection:
                bpy.data.objects.remove(obj)
        self.removed.clear()
        return summary

    def run_report(self) -> list:
        """Per character: path length, arrivals, commands, closest approaches
        (:mod:`voice_anim.navigation.report`)."""
        tracks = [report_mod.CharacterTrack(name, np.array(r.frames, dtype=int),
                                 np.array(r.positions, dtype=float).reshape(-1, 3),
                                 list(r.statuses), list(r.commands), states=list(r.states))
                  for name, r in ((n, self.records[n]) for n in self.character_names
                                  if n in self.records)]
        return report_mod.run_report(tracks, self.obstacle_spans)

    def summary(self) -> str:
        """One line: how many characters and frames, and what each character ended up doing
        (grouped by status when there are many)."""
        frames = max((len(r.frames) for r in self.records.values()), default=0)
        statuses = [(n, self.scene.objects[n].voice_anim.nav.status or "ok")
                    for n in self.character_names if n in self.scene.objects]
        if len(statuses) <= 4:
            detail = "; ".join(f"{n}: {st}" for n, st in statuses)
        else:
            counts: dict[str, int] = {}
            for _, st in statuses:
                counts[st] = counts.get(st, 0) + 1
            detail = "; ".join(f"{k} x{v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
        return f"simulated {len(statuses)} character(s) over {frames} frames; {detail}"

    def _restore_obstacles(self, snap) -> None:
        """Delete the obstacles commands made; link the removed ones back."""
        scene = self.scene
        for name in list(self.spawned):
            obj = bpy.data.objects.get(name)
            if obj is not None:
                delete_spawned(obj)
        self.spawned.clear()
        coll = scene_io.obstacles_collection(scene, create=bool(self.removed))
        for name in self.removed:
            obj = bpy.data.objects.get(name)
            if obj is not None and name in snap.obstacles and coll is not None \
                    and obj.name not in coll.objects:
                coll.objects.link(obj)
        self.removed.clear()

    def restore(self) -> None:
        """Cancel: put the scene back as ``begin`` found it."""
        snap = self.snapshot
        if snap is None:
            return
        scene = self.scene
        self._restore_obstacles(snap)
        for name, obj_snap in snap.objects.items():
            obj = scene.objects.get(name)
            if obj is not None:
                _restore_object(obj, obj_snap)
        for name in self.actions.values():
            action = bpy.data.actions.get(name)
            if action is not None and action.users == 0:
                bpy.data.actions.remove(action)
        for action in list(bpy.data.actions):   # library clips and in-place copies of this run
            if action.name not in snap.actions and (action.get(IN_PLACE_PROP)
                                                    or action.get("voice_anim_library")):
                bpy.data.actions.remove(action)
        self.actions.clear()
        items = scene.voice_anim.commands.items
        items.clear()
        for payload, frame, source in snap.queue:
            item = items.add()
            item.payload, item.frame, item.source = payload, frame, source
        scene.frame_set(snap.frame)
        self.snapshot = None

