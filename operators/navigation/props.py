"""Navigation settings: ``Scene.voice_anim.nav`` and ``Object.voice_anim.nav``.

The scene group holds the grid (extent, cell size), the ground object, the character radius,
speeds, heading mode and the overlay toggle; ``operators/scene_io.py`` turns it into the core's
``SimConfig`` and ``Grid``. The object group flags characters and targets by hand (characters
made by "Add Voice Anim Character" are found through ``Object.voice_anim.rig.is_character``)
and shows the per-character status the simulation writes back.
"""
import math

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from . import overlay

OBSTACLES_COLLECTION = "Voice Anim Obstacles"
TARGETS_COLLECTION = "Voice Anim Targets"


def _poll_mesh(self, obj):
    return obj.type == 'MESH'


def _overlay_update(self, context):
    overlay.sync(self.show_overlay)


def _is_character_get(self):
    """The flag in effect: ticked by hand, or a character made by Add Voice Anim Character."""
    rig = getattr(self.id_data.voice_anim, "rig", None)
    return bool(self.get("is_character", False)) or bool(rig is not None and rig.is_character)


def _is_character_set(self, value):
    self["is_character"] = bool(value)


class NavObjectSettings(PropertyGroup):
    is_character: BoolProperty(
        name="Navigating Character",
        description="Let the navigation simulation drive this object (armature or empty). "
                    "Always on for characters made by Add Voice Anim Character",
        default=False, get=_is_character_get, set=_is_character_set)
    is_target: BoolProperty(
        name="Navigation Target",
        description="Use this empty as a named goal, even outside the Voice Anim Targets "
                    "collection",
        default=False)
    status: StringProperty(
        name="Status",
        description="What the simulation says about this character (written by Simulate/Bake)",
        default="")
    state: StringProperty(
        name="State",
        description="The simulation's state code for this character ('arrived', 'unreachable', "
                    "...); Status is its text",
        default="")
    clip: StringProperty(
        name="Clip", description="Clip the character played at the last simulated frame",
        default="")
    speed: FloatProperty(
        name="Speed", description="Root speed at the last simulated frame, metres per second",
        default=0.0, unit='VELOCITY')
    number: IntProperty(
        name="Number", description="1-based number used by commands such as 'select two'",
        default=0, min=0)
    goal: StringProperty(
        name="Start Goal",
        description="Target this character heads for when a run starts: the name of a target "
                    "empty, or 'target' for the first one; empty = stand until a command",
        default="")
    previous_action: StringProperty(
        name="Action Before Run",
        description="The action this object had before the last Simulate/Bake run (kept with a "
                    "fake user, so nothing keyed before the run is lost)",
        default="")
    spawned_by_command: BoolProperty(
        name="Spawned by Command",
        description="This obstacle was created by an 'add obstacle' command during a run",
        default=False)
    performance: PointerProperty(
        type=bpy.types.Action, name="Baked Performance",
        description="Baked performance action: root motion and the clips of the last run, "
                    "flattened into one action by Bake Performance (Clear Baked Keys removes it)")


def _character_index_get(self) -> int:
    """Row of the active object in ``scene.objects`` (the Characters list highlights it)."""
    view_layer = bpy.context.view_layer
    active = view_layer.objects.active if view_layer is not None else None
    return self.id_data.objects.find(active.name) if active is not None else -1


def _character_index_set(self, value: int) -> None:
    """Clicking a row of the Characters list selects that character and makes it active."""
    objects = self.id_data.objects
    view_layer = bpy.context.view_layer
    if view_layer is None or not 0 <= value < len(objects):
        return
    obj = objects[value]
    for other in bpy.context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    view_layer.objects.active = obj


class NavSceneSettings(PropertyGroup):
    ground_object: PointerProperty(
        type=bpy.types.Object, poll=_poll_mesh, name="Ground",
        description="Mesh whose surface gives the ground height of every grid cell (ray cast "
                    "from above); empty = every visible mesh that is not an obstacle or "
                    "part of a character")
    auto_extent: BoolProperty(
        name="Fit Grid to Ground",
        description="Fit the grid origin and size to the ground object's bounding box",
        default=True)
    grid_origin: FloatVectorProperty(
        name="Grid Origin", description="World X, Y of the corner of cell (0, 0), metres",
        size=2, default=(-10.0, -10.0), subtype='XYZ', unit='LENGTH')
    grid_width: IntProperty(
        name="Columns", description="Number of grid cells along world X",
        default=80, min=2, max=2048)
    grid_height: IntProperty(
        name="Rows", description="Number of grid cells along world Y",
        default=80, min=2, max=2048)
    cell_size: FloatProperty(
        name="Cell Size", description="Edge length of one grid cell, metres",
        default=0.25, min=0.02, max=10.0, unit='LENGTH')
    radius: FloatProperty(
        name="Character Radius",
        description="Two characters never come closer than twice this, metres",
        default=0.35, min=0.05, max=5.0, unit='LENGTH')
    clearance: FloatProperty(
        name="Safety Border",
        description="Keep this far from obstacles (the safety border around them), metres",
        default=0.3, min=0.0, max=5.0, unit='LENGTH')
    walk_speed: FloatProperty(
        name="Walk Speed", description="Walking speed, metres per second",
        default=1.4, min=0.05, max=20.0, unit='VELOCITY')
    run_speed: FloatProperty(
        name="Run Speed", description="Running speed, metres per second",
        default=3.5, min=0.05, max=40.0, unit='VELOCITY')
    turn_rate: FloatProperty(
        name="Turn Rate", description="Fastest turn, per second (smooth heading mode)",
        default=math.radians(270.0), min=math.radians(10.0), max=math.radians(3600.0),
        subtype='ANGLE')
    heading_mode: EnumProperty(
        name="Heading", description="How characters turn",
        items=[('SMOOTH', "Smooth", "Turn smoothly along a string-pulled path, with a turn-rate "
                                    "limit"),
               ('OCTANT', "45° Steps", "Turn in 45 degree steps on the 8-neighbour grid")],
        default='SMOOTH')
    max_step: FloatProperty(
        name="Max Step", description="Highest ground step between two cells a character climbs",
        default=0.3, min=0.0, max=10.0, unit='LENGTH')
    max_slope: FloatProperty(
        name="Max Slope", description="Steepest slope a character walks on",
        default=math.radians(35.0), min=0.0, max=math.radians(89.0), subtype='ANGLE')
    obstacle_size: FloatProperty(
        name="New Obstacle Size",
        description="Edge length of the cube an 'add obstacle' command creates, metres",
        default=1.0, min=0.05, max=50.0, unit='LENGTH')
    time_budget_ms: FloatProperty(
        name="Frame Budget",
        description="Live simulation: milliseconds of work per timer tick before yielding to "
                    "the UI",
        default=12.0, min=1.0, max=200.0)
    use_clips: BoolProperty(
        name="Play Clips",
        description="Lay out walk/run/idle/turn clips as NLA strips, stride-matched to the root "
                    "speed (armature characters with Voice Anim clips only)",
        default=True)
    show_overlay: BoolProperty(
        name="Show Grid Overlay",
        description="Draw the grid, blocked cells and paths in the 3D viewport",
        default=False, update=_overlay_update)
    character_index: IntProperty(
        name="Character", description="The character list's active row: the active object",
        get=_character_index_get, set=_character_index_set)
    obstacles_collection: PointerProperty(
        type=bpy.types.Collection, name="Obstacles",
        description="Every object in this collection (and its children) blocks the characters; "
                    "empty: the \"Voice Anim Obstacles\" collection (shown below the field), made when "
                    "needed")
    targets_collection: PointerProperty(
        type=bpy.types.Collection, name="Targets",
        description="Objects in this collection are places to go (\"go to <name>\"; the one "
                    "named Target is \"the target\"); empty: the \"Voice Anim Targets\" collection")
    performance_every_frame: BoolProperty(
        name="Key Every Frame",
        description="Bake Performance: key every frame of the range (else only the keys that "
                    "matter: the fewest keys that stay within Tolerance of every frame)",
        default=True)
    performance_tolerance: FloatProperty(
        name="Tolerance",
        description="Bake Performance without Key Every Frame: every baked channel, played "
                    "from the kept keys, stays within this of the every-frame bake on every frame "
                    "(metres for locations, radians for Euler angles, units for quaternions)",
        default=1e-3, min=1e-5, max=0.5, precision=4, step=0.01)
    performance_keep_nla: BoolProperty(
        name="Keep NLA Clips",
        description="Bake Performance: keep the clip tracks and the run's root action (muted), "
                    "so Clear Baked Keys brings the NLA playback back; off: remove them",
        default=True)
    last_report: StringProperty(
        name="Last Run", description="Summary of the last Simulate or Bake run", default="")
    run_report: StringProperty(
        name="Run Report",
        description="Per character, as JSON: path length, arrival frames, commands received and "
                    "closest approaches of the last Simulate or Bake run", default="")


classes = (NavObjectSettings, NavSceneSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()


def unregister():
    overlay.sync(False)
    _unregister_classes()
