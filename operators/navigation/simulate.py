"""Simulate Characters (live, modal) and Bake Simulation (headless): one stepping code path.

``SimulationSession`` is the whole Blender side of a run:

* ``begin(context)`` remembers the scene as it was (actions, transforms, rotation modes, the
  command queue, the frame), gathers the grid, ground heights, obstacles, targets and characters
  (``scene_io``), builds the core ``Simulation`` and gives every character a fresh root action.
* ``step_frame(context, frame)`` picks up moved/added/removed obstacles and targets, drains the
  scene command queue (``command_queue.pop_due``), handles the Blender half of commands
  ("add_obstacle" creates a cube in the "Voice Anim Obstacles" collection, "remove_obstacle"
  takes one away, "undo" reverts those too), steps the core and records root location,
  heading, clip and clip rate of every character for that frame. Live runs also key that frame
  at once, so the timeline shows it while it plays.
* ``finish()`` writes all recorded keys in bulk (``keyframe_points.add`` + ``foreach_set``) and
  lays out the clips as NLA strips (stride-matched scale, blend in/out).
* ``restore()`` puts the scene back exactly as ``begin`` found it (cancel).

Nothing keyed before a run is destroyed: a character's previous action is kept (fake user, and
named in ``Object.voice_anim.nav.previous_action``) and parked on a muted NLA track; the run's keys
go into a new action ("<name> Navigation"; a later run replaces it). Undo (the operators are
REGISTER/UNDO) brings everything back too, and "Restore Action Before Run" un-parks it.

Clips (armature characters with a "Hip" bone): for each clip keyword the session uses an action
tagged ``action.voice_anim.keyword = keyword`` (or named after the keyword), else it converts the
built-in CMU library clip (``voice_anim/library``) once per file. It plays an in-place copy (the
root bone's straight-line travel removed; its slope is the clip's root speed) as NLA strips on
two alternating tracks with blend in/out, scaled so that the clip's root speed times the
playback rate equals the character's ground speed (stride matching: the stance foot stays put).
The keyed custom property ``["voice_anim_clip_rate"]`` records the core's per-frame clip rate.
Empties and other objects get root keys only.

``VOICEANIM_OT_simulate`` drives a session from a window timer while the timeline plays
(template operator_modal_timer: ESC/right-click cancels and restores, other events pass through,
work per tick is capped by the scene's frame budget). ``VOICEANIM_OT_bake_simulation`` drives the
same session frame by frame with no window, which is how headless runs and tests use it.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import bpy
import numpy as np
from bpy.props import BoolProperty, IntProperty

from . import scene_io
from ..command_queue import pop_due

# Enum values of bpy.types.Keyframe.interpolation, for foreach_set.
_LINEAR = 1
CLIP_KEYWORDS = ("idle", "walk", "run", "turn_left", "turn_right", "uneven")
CLIP_RATE_PROP = "voice_anim_clip_rate"
CLIP_TAG_PROP = "voice_anim_clip"          # on an Action: the clip keyword it plays
IN_PLACE_PROP = "voice_anim_in_place_of"   # on an Action: the clip it was made from
ROOT_BONE = "Hip"
TRACK_BEFORE = "Voice Anim: before navigation"
TRACK_CLIPS = ("Voice Anim Locomotion A", "Voice Anim Locomotion B")
BLEND_FRAMES = 4.0
OBSTACLE_MATERIAL = "Voice Anim Obstacle"


# ---------------------------------------------------------------------------------------------
# Bulk key writing


def _channelbag(obj, action):
    """The channel bag of ``obj``'s slot in ``action`` (Blender 4.4+ layered actions)."""
    anim = obj.animation_data or obj.animation_data_create()
    if anim.action is not action:
        anim.action = action
    slot = anim.action_slot
    if slot is None:
        slot = action.slots.new(id_type='OBJECT', name=obj.name)
        anim.action_slot = slot
    if not action.layers:
        action.layers.new("Layer")
    layer = action.layers[0]
    strip = layer.strips[0] if layer.strips else layer.strips.new(type='KEYFRAME')
    bag = strip.channelbag(slot)
    return bag if bag is not None else strip.channelbags.new(slot)


def _fcurve(bag, data_path: str, index: int, group: str | None):
    fc = bag.fcurves.find(data_path, index=index)
    if fc is None:
        fc = bag.fcurves.new(data_path, index=index)
        if group:
            grp = bag.groups.get(group) or bag.groups.new(group)
            fc.group = grp
    return fc


def write_fcurves(obj, action, data_path: str, frames: np.ndarray, values: np.ndarray,
                  group: str | None = "Root") -> list:
    """Replace the keys of ``data_path[0..n)`` with ``values`` (F, n) at ``frames`` (F,), in bulk.

    One ``keyframe_points.add`` + ``foreach_set('co')`` + ``foreach_set('interpolation')`` per
    F-curve; linear interpolation, since the simulation keys every frame.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    frames = np.asarray(frames, dtype=float)
    bag = _channelbag(obj, action)
    curves = []
    for index in range(values.shape[1]):
        fc = _fcurve(bag, data_path, index, group)
        points = fc.keyframe_points
        if len(points):
            points.clear()
        points.add(len(frames))
        co = np.empty(2 * len(frames))
        co[0::2] = frames
        co[1::2] = values[:, index]
        points.foreach_set("co", co)
        points.foreach_set("interpolation", np.full(len(frames), _LINEAR, dtype=np.int32))
        fc.update()
        curves.append(fc)
    return curves


def insert_key(obj, action, data_path: str, frame: float, values, group: str | None = "Root"):
    """One key per channel at ``frame`` (the live path: a handful of keys per timer tick)."""
    bag = _channelbag(obj, action)
    for index, value in enumerate(values):
        fc = _fcurve(bag, data_path, index, group)
        key = fc.keyframe_points.insert(frame, float(value), options={'FAST'})
        key.interpolation = 'LINEAR'


def read_fcurves(obj, data_path: str, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames (F,) and values (F, count) of ``obj``'s active action, read back in bulk."""
    return _read_bag(_channelbag(obj, obj.animation_data.action), data_path, count)


def _action_curves(action):
    """F-curves of an action's first slot (whoever the action was made for)."""
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                return bag
    return None


def read_fcurves_of_action(action, data_path: str, count: int):
    """Like :func:`read_fcurves`, for an action on its own (its first slot)."""
    return _read_bag(_action_curves(action), data_path, count)


def _read_bag(bag, data_path: str, count: int):
    frames, columns = None, []
    for index in range(count):
        fc = bag.fcurves.find(data_path, index=index)
        co = np.empty(2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", co)
        frames = co[0::2]
        columns.append(co[1::2])
    return frames, np.stack(columns, axis=1)


# ---------------------------------------------------------------------------------------------
# Snapshot (what cancel restores)


@dataclass
class _ObjectSnapshot:
    name: str
    location: tuple
    rotation_mode: str
    rotation_euler: tuple
    rotation_quaternion: tuple
    had_animation_data: bool
    action: object            # bpy.types.Action | None
    action_slot_handle: int | None
    action_fake_user: bool
    nla_tracks: tuple         # names of the tracks that existed
    track_mutes: dict
    nav_status: str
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
        action_slot_handle=(anim.action_slot.handle if anim and anim.action_slot else None),
        action_fake_user=bool(action.use_fake_user) if action else False,
        nla_tracks=tuple(t.name for t in anim.nla_tracks) if anim else (),
        track_mutes={t.name: t.mute for t in anim.nla_tracks} if anim else {},
        nav_status=obj.voice_anim.nav.status, previous_action=obj.voice_anim.nav.previous_action)


# ---------------------------------------------------------------------------------------------
# Clips: in-place copies of the character's clip actions, with their root speed


@dataclass
class ClipAction:
    keyword: str
    action: object            # the in-place copy
    frame_range: tuple[float, float]
    root_speed: float         # m/s of the root motion that was taken out


def _root_location_curves(action):
    path = f'pose.bones["{ROOT_BONE}"].location'
    bag = _action_curves(action)
    return [fc for fc in bag.fcurves if fc.data_path == path] if bag is not None else []


def clip_keyword(action) -> str:
    """The keyword an Action plays (``Action.voice_anim.keyword``; older files: the
    ``"voice_anim_clip"`` custom property)."""
    settings = getattr(action, "voice_anim", None)
    return (settings.keyword if settings is not None else "") or action.get(CLIP_TAG_PROP, "")


def _find_clip_source(keyword: str):
    tagged = [a for a in bpy.data.actions if clip_keyword(a) == keyword
              and not a.get(IN_PLACE_PROP)]
    if tagged:
        return tagged[0]
    named = [a for a in bpy.data.actions if not a.get(IN_PLACE_PROP)
             and a.name.lower().replace(" ", "_").split(".")[0] == keyword]
    return named[0] if named else None


def library_clip_source(keyword: str, character):
    """An Action of the built-in motion library clip ``keyword`` (CMU, retargeted onto the rig),
    made once per file and tagged ``voice_anim_clip``; None when the library has no such clip.

    The library BVHs are already on the 16-joint rig, so this is a plain conversion of the BVH
    into pose keys (no IK, no foot lock), written by the retarget side's bulk writer.
    """
    existing = _find_clip_source(keyword)
    if existing is not None:
        return existing
    from ...voice_anim.motion import library
    from ...voice_anim.motion.retarget import RetargetOptions, retarget
    from ..motion.retarget import write_result_action
    try:
        library.clip_info(keyword)
    except (KeyError, OSError, ValueError):
        return None
    options = RetargetOptions(ik_legs=False, foot_lock=False, ground=False,
                              compute_metrics=False, rest="bind")
    result = retarget(library.load_clip(keyword), "auto", options)
    action = write_result_action(character, result, f"Library {keyword}", frame_start=1)
    action.voice_anim.keyword = keyword
    action["voice_anim_library"] = True
    return action


def in_place_clip(keyword: str, fps: float, character=None) -> ClipAction | None:
    """The clip action for ``keyword`` with its root travel removed, or None when there is none.

    The source is an action tagged ``action.voice_anim.keyword = keyword`` (or named after the
    keyword). The copy subtracts the straight-line trend of the root bone's location curves (the
    travel), keeping the bob and sway; the trend's slope is the clip's root speed, which the
    stride-matched playback rate divides by.
    """
    source = _find_clip_source(keyword)
    if source is None and character is not None and character.type == 'ARMATURE' \
            and ROOT_BONE in character.pose.bones:
        source = library_clip_source(keyword, character)
    if source is None:
        return None
    cached = [a for a in bpy.data.actions if a.get(IN_PLACE_PROP) == source.name]
    if cached:
        action = cached[0]
        return ClipAction(keyword, action, tuple(action.frame_range),
                          float(action.get("voice_anim_root_speed", 0.0)))
    action = source.copy()
    action.name = f"{source.name} (in place)"
    action[IN_PLACE_PROP] = source.name
    action.use_fake_user = True
    velocity = []
    for fc in _root_location_curves(action):
        n = len(fc.keyframe_points)
        if n < 2:
            velocity.append(0.0)
            continue
        co = np.empty(2 * n)
        fc.keyframe_points.foreach_get("co", co)
        t, v = co[0::2], co[1::2]
        slope = float(np.polyfit(t, v, 1)[0])
        co[1::2] = v - slope * (t - t[0])
        fc.keyframe_points.foreach_set("co", co)
        fc.update()
        velocity.append(slope)
    speed = float(np.linalg.norm(velocity)) * fps
    action["voice_anim_root_speed"] = speed
    return ClipAction(keyword, action, tuple(action.frame_range), speed)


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

    def _core(self):
        from ...voice_anim.navigation import simulation as navigation, distance_field as planner
        return navigation, planner

    def _build_grid(self, context):
        _, planner = self._core()
        settings = scene_io.nav_settings(self.scene)
        depsgraph = context.evaluated_depsgraph_get()
        self._geometry = scene_io.ground_geometry(self.scene, depsgraph, None)
        cell = settings.cell_size
        if settings.auto_extent and self._geometry is not None:
            origin, width, height = scene_io.fit_extent(self._geometry, cell)
        else:
            origin, width, height = tuple(settings.grid_origin), settings.grid_width, \
                settings.grid_height
        grid = planner.Grid(width, height, cell_size=cell, origin=origin)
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
        navigation, _ = self._core()
        return [navigation.ObstacleSpec(name=f.name, center=f.center, size=f.size, angle=f.angle)
                for f in scene_io.gather_obstacles(self.scene)]

    # -- begin --------------------------------------------------------------------------------
    def begin(self, context) -> None:
        navigation, _ = self._core()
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
        rigs = [o for o in chars if o.type == 'ARMATURE' and ROOT_BONE in o.pose.bones]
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
        if previous is not None and previous.get("voice_anim_navigation"):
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
        action = bpy.data.actions.new(f"{obj.name} Navigation")
        action["voice_anim_navigation"] = True
        anim.action = action
        _channelbag(obj, action)
        if obj.rotation_mode in ('QUATERNION', 'AXIS_ANGLE'):
            obj.rotation_mode = 'XYZ'
        obj.voice_anim.nav.number = number
        obj.voice_anim.nav.status = ""
        self.actions[obj.name] = action.name
        self.records[obj.name] = _Record()

    # -- obstacle spans (for the run report) --------------------------------------------------
    def _span_open(self, footprint, frame) -> None:
        from ...voice_anim.navigation.report import ObstacleSpan
        self.obstacle_spans.append(ObstacleSpan(footprint.name, footprint.center, footprint.size,
                                                footprint.angle, first_frame=frame))

    def _span_close(self, name: str) -> None:
        for span in reversed(self.obstacle_spans):
            if span.name == name and span.last_frame is None:
                span.last_frame = self.current_frame - 1
                return

    # -- commands -----------------------------------------------------------------------------
    def _apply_core(self, command: dict) -> str:
        from ...voice_anim.errors import PlannerError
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
        _appear_at(obj, self.current_frame, self.scene.frame_start)
        from ...voice_anim.navigation.report import ObstacleSpan
        self.obstacle_spans.append(ObstacleSpan(obj.name, (x, y), (size, size), 0.0,
                                                first_frame=self.current_frame))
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
                    _delete_spawned(obj)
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
            nav = obj.voice_anim.nav
            if nav.status != state.status:
                nav.status = state.status or ""
            nav.clip, nav.speed = str(state.clip), float(state.speed)
            if self.live:
                self._apply_transform(obj, state.position, heading)
                action = bpy.data.actions[self.actions[obj.name]]
                insert_key(obj, action, "location", frame, state.position)
                insert_key(obj, action, "rotation_euler", frame, self._rotation(obj, heading))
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
        from . import overlay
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
            write_fcurves(obj, action, "location", frames, positions)
            write_fcurves(obj, action, "rotation_euler", frames, rotations)
            obj[CLIP_RATE_PROP] = 1.0
            write_fcurves(obj, action, f'["{CLIP_RATE_PROP}"]', frames,
                          np.array(record.rates), group="Clip")
            if self.clips and obj.type == 'ARMATURE' and ROOT_BONE in obj.pose.bones:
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
        from ...voice_anim.navigation.report import CharacterTrack, run_report
        tracks = [CharacterTrack(name, np.array(r.frames, dtype=int),
                                 np.array(r.positions, dtype=float).reshape(-1, 3),
                                 list(r.statuses), list(r.commands))
                  for name, r in ((n, self.records[n]) for n in self.character_names
                                  if n in self.records)]
        return run_report(tracks, self.obstacle_spans)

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

    def restore(self) -> None:
        """Cancel: put the scene back as ``begin`` found it."""
        snap = self.snapshot
        if snap is None:
            return
        scene = self.scene
        for name in list(self.spawned):
            obj = bpy.data.objects.get(name)
            if obj is not None:
                _delete_spawned(obj)
        self.spawned.clear()
        coll = scene_io.obstacles_collection(scene, create=bool(self.removed))
        for name in self.removed:
            obj = bpy.data.objects.get(name)
            if obj is not None and name in snap.obstacles and coll is not None \
                    and obj.name not in coll.objects:
                coll.objects.link(obj)
        self.removed.clear()
        for name, obj_snap in snap.objects.items():
            obj = scene.objects.get(name)
            if obj is None:
                continue
            anim = obj.animation_data
            if anim is not None:
                for track in list(anim.nla_tracks):
                    if track.name not in obj_snap.nla_tracks:
                        anim.nla_tracks.remove(track)
                    elif track.name in obj_snap.track_mutes:
                        track.mute = obj_snap.track_mutes[track.name]
                ours = anim.action
                anim.action = obj_snap.action
                if obj_snap.action is not None and obj_snap.action_slot_handle is not None:
                    for slot in obj_snap.action.slots:
                        if slot.handle == obj_snap.action_slot_handle:
                            anim.action_slot = slot
                if ours is not None and ours.get("voice_anim_navigation"):
                    bpy.data.actions.remove(ours)
                if obj_snap.action is not None:
                    obj_snap.action.use_fake_user = obj_snap.action_fake_user
                if not obj_snap.had_animation_data and not anim.nla_tracks and anim.action is None:
                    obj.animation_data_clear()
            if CLIP_RATE_PROP in obj.keys():
                del obj[CLIP_RATE_PROP]
            obj.rotation_mode = obj_snap.rotation_mode
            obj.location = obj_snap.location
            obj.rotation_euler = obj_snap.rotation_euler
            obj.rotation_quaternion = obj_snap.rotation_quaternion
            obj.voice_anim.nav.status = obj_snap.nav_status
            obj.voice_anim.nav.previous_action = obj_snap.previous_action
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


def _delete_spawned(obj) -> None:
    """Remove an obstacle a command made, with its mesh and its visibility keys."""
    mesh = obj.data
    action = obj.animation_data.action if obj.animation_data else None
    bpy.data.objects.remove(obj)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


def _appear_at(obj, frame: int, first_frame: int) -> None:
    """Key the obstacle hidden before ``frame`` and shown from it, so playback and renders show
    it arriving when the command came (booleans key with constant interpolation)."""
    if frame <= first_frame:
        return
    for prop in ("hide_viewport", "hide_render"):
        setattr(obj, prop, True)
        obj.keyframe_insert(prop, frame=frame - 1)
        setattr(obj, prop, False)
        obj.keyframe_insert(prop, frame=frame)


def make_obstacle_cube(scene, location, size: float):
    """A visible cube of edge ``size`` at ``location`` in the "Voice Anim Obstacles" collection."""
    h = size / 2.0
    verts = [(-h, -h, -h), (h, -h, -h), (h, h, -h), (-h, h, -h),
             (-h, -h, h), (h, -h, h), (h, h, h), (-h, h, h)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    mesh = bpy.data.meshes.new("Voice Anim Obstacle")
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    obj = bpy.data.objects.new("Obstacle", mesh)
    obj.location = location
    obj.display_type = 'SOLID'
    obj.color = (0.8, 0.25, 0.1, 1.0)
    mat = bpy.data.materials.get(OBSTACLE_MATERIAL) or bpy.data.materials.new(OBSTACLE_MATERIAL)
    mat.diffuse_color = (0.8, 0.25, 0.1, 1.0)   # what Solid shading and Workbench renders show
    mesh.materials.append(mat)
    scene_io.obstacles_collection(scene, create=True).objects.link(obj)
    # matrix_world follows location only at the next depsgraph update; the footprint is read
    # this frame, so set it now
    from mathutils import Matrix
    obj.matrix_world = Matrix.Translation(location)
    return obj


MIN_TRAVEL_SPEED = 0.3   # m/s; a clip whose root moves slower is not stride-matched
IN_PLACE_KEYWORDS = ("idle", "turn_left", "turn_right")   # play clips (jump...) too, below
MIN_RUN_FRAMES = 8   # shorter runs of a clip join their neighbour: no 2-frame flicker


def _segments(clips: list[str], min_run: int = MIN_RUN_FRAMES) -> list[tuple[int, int, str]]:
    """Runs of equal clip names: (first index, end index exclusive, clip); a run shorter than
    ``min_run`` frames is absorbed by the run before it (the first one by the run after)."""
    runs, start = [], 0
    for i in range(1, len(clips) + 1):
        if i == len(clips) or clips[i] != clips[start]:
            runs.append([start, i, clips[start]])
            start = i
    merged = []
    for run in runs:
        if merged and (run[1] - run[0] < min_run or run[2] == merged[-1][2]):
            merged[-1][1] = run[1]
        elif merged and merged[-1][1] - merged[-1][0] < min_run:
            merged[-1][1], merged[-1][2] = run[1], run[2]
        else:
            merged.append(run)
    return [tuple(r) for r in merged]


def layout_clip_strips(obj, record: _Record, clips: dict, fps: float) -> None:
    """One NLA strip per run of the same clip, on two alternating tracks so that consecutive
    strips overlap by ``BLEND_FRAMES`` and cross-fade (blend in / blend out).

    Stride matching: the clip plays in place at ``scale = 1 / rate`` where ``rate`` is the mean
    of the core's clip_rate (= root speed / clip root speed) over the run, so one stride of the
    clip covers exactly one stride of ground and the feet do not slide.
    """
    if obj.type != 'ARMATURE':
        return
    anim = obj.animation_data
    tracks = []
    for name in TRACK_CLIPS:
        track = anim.nla_tracks.get(name) if hasattr(anim.nla_tracks, "get") else None
        if track is None:
            track = anim.nla_tracks.new()
            track.name = name
        for strip in list(track.strips):
            track.strips.remove(strip)
        tracks.append(track)
    frames = record.frames
    placed = 0
    for first, end, keyword in _segments(record.clips):
        speed = float(np.mean(record.speeds[first:end]))
        clip = _clip_for(keyword, speed, clips)
        if clip is None:
            continue
        # Stride matching: ground covered per frame = clip root motion played per frame.
        # Clips that barely travel (idle, turning on the spot, play clips) play at their own pace.
        travels = (clip.root_speed >= MIN_TRAVEL_SPEED and clip.keyword in CLIP_KEYWORDS
                   and clip.keyword not in IN_PLACE_KEYWORDS)
        rate = speed / clip.root_speed if travels else 1.0
        rate = min(max(rate, 0.1), 10.0)
        start = frames[first] - (BLEND_FRAMES / 2.0 if placed else 0.0)
        stop = frames[end - 1] + 1 + (BLEND_FRAMES / 2.0 if end < len(frames) else 0.0)
        track = tracks[placed % 2]
        try:
            strip = track.strips.new(f"{keyword} {frames[first]}", int(math.floor(start)),
                                     clip.action)
        except RuntimeError:   # no room on this track (very short runs): a track of its own
            track = anim.nla_tracks.new()
            track.name = TRACK_CLIPS[placed % 2]
            strip = track.strips.new(f"{keyword} {frames[first]}", int(math.floor(start)),
                                     clip.action)
        strip.use_auto_blend = False
        strip.blend_type = 'REPLACE'
        strip.extrapolation = 'NOTHING' if placed else 'HOLD_FORWARD'
        clip_len = max(clip.frame_range[1] - clip.frame_range[0], 1.0)
        strip.scale = 1.0 / rate
        strip.repeat = max((stop - strip.frame_start) / (clip_len * strip.scale), 0.01)
        blend = min(BLEND_FRAMES, (strip.frame_end - strip.frame_start) / 2.0)
        strip.blend_in = blend if placed else 0.0
        strip.blend_out = blend if end < len(frames) else 0.0
        placed += 1


def _clip_for(keyword: str, speed: float, clips: dict):
    """The clip to play for the core's clip ``keyword``; close stand-ins when it is missing."""
    if keyword in clips:
        return clips[keyword]
    moving = speed > 0.1
    fallbacks = {"run": ("walk",), "uneven": ("walk",),
                 "turn_left": ("walk", "idle") if moving else ("idle", "walk"),
                 "turn_right": ("walk", "idle") if moving else ("idle", "walk")}
    for other in fallbacks.get(keyword, ("walk", "idle") if moving else ("idle",)):
        if other in clips:
            return clips[other]
    return None


# ---------------------------------------------------------------------------------------------
# Operators


def _report_messages(operator, session) -> None:
    for message in session.messages[-5:]:
        operator.report({'INFO'}, message)


class VOICEANIM_OT_bake_simulation(bpy.types.Operator):
    """Run the navigation simulation frame by frame over the scene range and key every character's
    root (works headless; the same stepping as Simulate Characters)"""

    bl_idname = "voiceanim.bake_simulation"
    bl_label = "Bake Simulation"
    bl_options = {'REGISTER', 'UNDO'}

    use_scene_range: BoolProperty(name="Scene Range",
                                  description="Bake the scene's frame range (else Start..End)",
                                  default=True)
    frame_start: IntProperty(name="Start", description="First frame to bake", default=1)
    frame_end: IntProperty(name="End", description="Last frame to bake", default=250)

    def execute(self, context):
        from ...voice_anim.errors import VoiceAnimError
        scene = context.scene
        start, end = self.frame_start, self.frame_end
        if self.use_scene_range:
            start, end = scene.frame_start, scene.frame_end
        if end < start:
            self.report({'ERROR'}, f"Bake Simulation: end frame {end} is before start {start}")
            return {'CANCELLED'}
        if not scene_io.characters(scene):
            self.report({'ERROR'}, "Bake Simulation: no characters. Add one with Add Voice Anim "
                                   "Character, or tick Navigating Character on an armature/empty")
            return {'CANCELLED'}
        session = SimulationSession(scene, live=False)
        wm = context.window_manager
        wm.progress_begin(start, end + 1)   # the status-bar progress (a no-op headless)
        try:
            session.begin(context)
            for frame in range(start, end + 1):
                scene.frame_set(frame)
                session.step_frame(context, frame)
                wm.progress_update(frame)
            summary = session.finish()
        except VoiceAnimError as err:
            session.restore()
            self.report({'ERROR'}, f"Bake Simulation: {err}")
            return {'CANCELLED'}
        except Exception:
            session.restore()
            raise
        finally:
            wm.progress_end()
        scene.frame_set(start)
        _report_messages(self, session)
        self.report({'INFO'}, summary)
        return {'FINISHED'}


class VOICEANIM_OT_simulate(bpy.types.Operator):
    """Simulate the characters live while the timeline plays: keys every frame; Esc or right-click
    cancels and puts the scene back, Enter keeps the result"""

    bl_idname = "voiceanim.simulate"
    bl_label = "Simulate Characters"
    bl_options = {'REGISTER', 'UNDO'}

    start_playback: BoolProperty(name="Start Playback",
                                 description="Start the timeline if it is not playing",
                                 default=True)

    _timer = None
    _session = None

    @classmethod
    def poll(cls, context):
        if bpy.app.background or context.window is None:
            cls.poll_message_set("Simulate runs live in a window; headless, use Bake Simulation")
            return False
        return True

    def invoke(self, context, event):
        return self.execute(context)

    def execute(self, context):
        from ...voice_anim.errors import VoiceAnimError
        scene = context.scene
        if not scene_io.characters(scene):
            self.report({'ERROR'}, "Simulate: no characters. Add one with Add Voice Anim "
                                   "Character, or tick Navigating Character on an armature/empty")
            return {'CANCELLED'}
        self._session = SimulationSession(scene, live=True)
        try:
            self._session.begin(context)
        except VoiceAnimError as err:
            self._session.restore()
            self.report({'ERROR'}, f"Simulate: {err}")
            return {'CANCELLED'}
        self._session.step_frame(context, scene.frame_current)
        wm = context.window_manager
        self._timer = wm.event_timer_add(1.0 / max(self._session.fps, 1.0), window=context.window)
        wm.modal_handler_add(self)
        if self.start_playback and not context.screen.is_animation_playing:
            bpy.ops.screen.animation_play()
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            self.cancel(context)
            self.report({'INFO'}, "Simulation cancelled: scene restored")
            return {'CANCELLED'}
        if event.type in {'RET', 'NUMPAD_ENTER'} and event.value == 'PRESS':
            return self._finish(context)
        if event.type == 'TIMER':
            session = self._session
            frame = context.scene.frame_current
            if session.last_frame is not None and frame < session.last_frame:
                return self._finish(context)   # playback wrapped around: the run is done
            budget = context.scene.voice_anim.nav.time_budget_ms / 1000.0
            started = time.perf_counter()
            next_frame = frame if session.last_frame is None else session.last_frame + 1
            # Catch up frame by frame, but never past the budget: the rest waits for the next tick.
            while next_frame <= frame and time.perf_counter() - started < budget:
                session.step_frame(context, next_frame)
                next_frame += 1
            for area in context.screen.areas:
                if area.type in {'VIEW_3D', 'PROPERTIES'} or area.ui_type == 'VIEW_3D':
                    area.tag_redraw()
        return {'PASS_THROUGH'}

    def _remove_timer(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None

    def _finish(self, context):
        self._remove_timer(context)
        if context.screen.is_animation_playing:
            bpy.ops.screen.animation_cancel(restore_frame=False)
        summary = self._session.finish()
        self.report({'INFO'}, summary)
        return {'FINISHED'}

    def cancel(self, context):
        self._remove_timer(context)
        if context.screen is not None and context.screen.is_animation_playing:
            bpy.ops.screen.animation_cancel(restore_frame=False)
        if self._session is not None:
            self._session.restore()


class VOICEANIM_OT_restore_previous_action(bpy.types.Operator):
    """Give the selected characters back the action they had before the last navigation run"""

    bl_idname = "voiceanim.restore_previous_action"
    bl_label = "Restore Action Before Run"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        count = 0
        for obj in context.selected_objects:
            name = obj.voice_anim.nav.previous_action
            action = bpy.data.actions.get(name) if name else None
            if action is None or obj.animation_data is None:
                continue
            anim = obj.animation_data
            for track in list(anim.nla_tracks):
                if track.name == TRACK_BEFORE or track.name in TRACK_CLIPS:
                    anim.nla_tracks.remove(track)
            anim.action = action
            obj.voice_anim.nav.previous_action = ""
            count += 1
        self.report({'INFO'}, f"restored the previous action of {count} object(s)")
        return {'FINISHED'}


def clear_baked(obj) -> bool:
    """Remove what navigation runs keyed on ``obj``: its run action and the clip strips; give it
    back the action it had before the first run. True when there was something to clear."""
    anim = obj.animation_data
    if anim is None:
        return False
    cleared = False
    ours = anim.action if anim.action is not None and anim.action.get("voice_anim_navigation") \
        else None
    for track in list(anim.nla_tracks):
        if track.name in TRACK_CLIPS or track.name == TRACK_BEFORE:
            anim.nla_tracks.remove(track)
            cleared = True
    if ours is not None:
        anim.action = None
        if ours.users == 0:
            bpy.data.actions.remove(ours)
        cleared = True
    name = obj.voice_anim.nav.previous_action
    previous = bpy.data.actions.get(name) if name else None
    if previous is not None:
        anim.action = previous
    obj.voice_anim.nav.previous_action = ""
    if cleared:
        obj.voice_anim.nav.status = ""
        if CLIP_RATE_PROP in obj.keys():
            del obj[CLIP_RATE_PROP]
    return cleared


class VOICEANIM_OT_clear_baked(bpy.types.Operator):
    """Remove the keys and clip strips of the last Simulate or Bake run from the characters
    (their earlier actions come back) and the obstacles that commands added during the run"""

    bl_idname = "voiceanim.clear_baked"
    bl_label = "Clear Baked Keys"
    bl_options = {'REGISTER', 'UNDO'}

    only_selected: BoolProperty(name="Only Selected",
                                description="Clear the selected characters only (else all "
                                            "characters of the scene)", default=False)
    remove_spawned: BoolProperty(name="Remove Added Obstacles",
                                 description="Also delete the obstacles that \"add an obstacle\" "
                                             "commands created during runs", default=True)

    def execute(self, context):
        scene = context.scene
        chars = scene_io.characters(scene)
        if self.only_selected:
            chars = [o for o in chars if o.select_get()]
        count = sum(clear_baked(obj) for obj in chars)
        removed = 0
        if self.remove_spawned and not self.only_selected:
            for obj in list(scene_io.obstacle_objects(scene)):
                if obj.voice_anim.nav.spawned_by_command:
                    _delete_spawned(obj)
                    removed += 1
        settings = scene_io.nav_settings(scene)
        if count and not self.only_selected:
            settings.last_report, settings.run_report = "", ""
        self.report({'INFO'}, f"cleared the baked keys of {count} character(s)"
                              + (f", removed {removed} added obstacle(s)" if removed else ""))
        return {'FINISHED'}


classes = (VOICEANIM_OT_bake_simulation, VOICEANIM_OT_simulate,
           VOICEANIM_OT_restore_previous_action, VOICEANIM_OT_clear_baked)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


@bpy.app.handlers.persistent
def _sync_overlay_on_load(_dummy=None):
    """A file saved with the overlay on gets its draw handler back (and off when it was off)."""
    from . import overlay
    scene = getattr(bpy.context, "scene", None)
    overlay.sync(bool(scene is not None and scene.voice_anim.nav.show_overlay))


def register():
    _register_classes()
    bpy.app.handlers.load_post.append(_sync_overlay_on_load)


def unregister():
    if _sync_overlay_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_sync_overlay_on_load)
    _unregister_classes()
