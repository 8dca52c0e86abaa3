"""Scene set-up from the sidebar: targets, obstacles, picking a character, the built-in clips.

Small operators behind the Characters, Motion Library and Scene panels. Targets and obstacles
go into the scene's targets / obstacles collections (``scene_io``), so navigation sees them at
once; everything is REGISTER/UNDO.
"""
import bpy
from bpy.props import FloatProperty, IntProperty, StringProperty

from ...voice_anim.motion import library
from ..motion.character import is_character
from . import scene_io
from .clips import library_clip_source
from .obstacles import make_obstacle_cube


def _select_only(context, obj) -> None:
    for other in context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj


def _link_at_cursor(context, obj, collection) -> None:
    obj.location = context.scene.cursor.location
    collection.objects.link(obj)
    _select_only(context, obj)


class VOICEANIM_OT_add_target(bpy.types.Operator):
    """Add a target (an empty) at the 3D cursor in the targets collection: characters go there on
    "go to <name>"; the one named Target answers "go to the target\""""

    bl_idname = "voiceanim.add_target"
    bl_label = "Add Target"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Name", description="Name of the target (what you say after "
                                                  "\"go to\")", default="Target")

    def execute(self, context):
        name = self.name.strip()
        if not name:
            self.report({'ERROR'}, "Add Target: the name is empty")
            return {'CANCELLED'}
        obj = bpy.data.objects.new(name, None)
        obj.empty_display_type = 'CONE'
        obj.empty_display_size = 0.5
        _link_at_cursor(context, obj, scene_io.targets_collection(context.scene, create=True))
        if obj.name != name:
            self.report({'WARNING'}, f"a {name!r} exists already: the new target is {obj.name!r}")
        return {'FINISHED'}


class VOICEANIM_OT_add_obstacle(bpy.types.Operator):
    """Add a box obstacle at the 3D cursor in the obstacles collection (move, scale or rotate it
    like any object; the planner follows)"""

    bl_idname = "voiceanim.add_obstacle"
    bl_label = "Add Obstacle"
    bl_options = {'REGISTER', 'UNDO'}

    size: FloatProperty(name="Size", description="Edge length of the box", default=1.0,
                        min=0.05, soft_max=10.0, unit='LENGTH')

    def execute(self, context):
        scene = context.scene
        h = self.size / 2.0
        loc = scene.cursor.location
        obj = make_obstacle_cube(scene, (loc.x, loc.y, loc.z + h), self.size)
        _select_only(context, obj)
        return {'FINISHED'}


class VOICEANIM_OT_select_character(bpy.types.Operator):
    """Select character N (what "select character N" does by voice) and make it active"""

    bl_idname = "voiceanim.select_character"
    bl_label = "Select Character"
    bl_options = {'REGISTER', 'UNDO'}

    number: IntProperty(name="Number", description="Character number (1 = first in the list)",
                        default=1, min=1)

    def execute(self, context):
        chars = scene_io.characters(context.scene)
        if not 1 <= self.number <= len(chars):
            self.report({'ERROR'}, f"Select Character: no character {self.number} "
                                   f"(the scene has {len(chars)})")
            return {'CANCELLED'}
        _select_only(context, chars[self.number - 1])
        return {'FINISHED'}


class VOICEANIM_OT_load_library(bpy.types.Operator):
    """Add the built-in motion library (CMU clips on the rig: walk, run, idle, turns, jump, dance,
    wave, punch, kick, bend) to the active character as clips with their keywords"""

    bl_idname = "voiceanim.load_library"
    bl_label = "Load Built-in Clips"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not is_character(context.active_object):
            cls.poll_message_set("Select a Voice Anim character first")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        words = library.keywords()
        wm = context.window_manager
        wm.progress_begin(0, len(words))
        made = []
        try:
            for i, keyword in enumerate(words):
                action = library_clip_source(keyword, obj)
                if action is not None:
                    action.use_fake_user = True
                    made.append(keyword)
                wm.progress_update(i + 1)
        finally:
            wm.progress_end()
        self.report({'INFO'}, f"built-in clips: {', '.join(made)}")
        return {'FINISHED'}


classes = (VOICEANIM_OT_add_target, VOICEANIM_OT_add_obstacle, VOICEANIM_OT_select_character,
           VOICEANIM_OT_load_library)
register, unregister = bpy.utils.register_classes_factory(classes)
