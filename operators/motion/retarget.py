"""Retarget operators: import BVH onto a character, retarget an armature in the scene, mappings.

Thin on purpose (the glTF importer's split): each operator gathers its inputs, calls the
bpy-free core (``voice_anim.motion.bvh``, ``voice_anim.motion.mapping``,
``voice_anim.motion.retarget``) and writes the result in bulk (``clip_io``, through
``operators/keys.py``).

* ``voiceanim.import_bvh``: file browser, several files at once. Every file becomes one Action
  named after the file (``walk``, ``walk.001`` on a collision: nothing existing is
  overwritten), with a fake user, on its own NLA track of the character; older clip tracks are
  muted so the newest plays. A file that fails (``BVHError``, ``MappingError``) is reported with
  its name and the batch goes on; when every file fails nothing is created.
* ``voiceanim.retarget_armature``: the source is an armature already in the scene (Blender's
  BVH or FBX importer, or keyed by hand), read by :func:`clip_io.motion_from_armature` into a
  core ``Motion``, and goes through the same core.
* ``voiceanim.mapping_auto`` / ``mapping_preset`` / ``mapping_save`` / ``mapping_load``: the
  mapping table of ``Scene.voice_anim.retarget`` (a UIList in the sidebar).
* ``voiceanim.export_clip_bvh`` / ``export_clip_fbx``: the character's active clip, through
  Blender's own exporters.
"""
from __future__ import annotations

import json
import os

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, StringProperty
from bpy.types import Operator, OperatorFileListElement
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ...voice_anim.errors import MappingError, VoiceAnimError
from ...voice_anim.motion.rig import JOINT_NAMES
from .. import keys
from .character import is_character
from .clip_io import (
    active_clip,
    add_clip,
    core,
    find_character,
    motion_from_armature,
    scene_fps,
    set_scene_fps,
    source_action,
    write_armature_bvh,
)

# Re-exported: bench/bench_retarget_speed.py imports these from here.
from .props import RetargetDefaults, preset_items


# --------------------------------------------------------------------------- mapping table
def ensure_mapping_table(settings) -> None:
    """Give the scene's mapping table one row per rig joint, in rig order."""
    items = settings.mapping_items
    if [it.target for it in items] == list(JOINT_NAMES):
        return
    old = {it.target: it.source for it in items}
    items.clear()
    for name in JOINT_NAMES:
        row = items.add()
        row.target = name
        row.source = old.get(name, "")


def table_mapping(settings):
    """The mapping table as a core ``Mapping`` (method 'user')."""
    _, mapping, *_ = core()
    joints = {it.target: it.source.strip() for it in settings.mapping_items if it.source.strip()}
    if not joints:
        raise MappingError("the mapping table is empty: press Auto Map, pick a preset or load a "
                           "mapping JSON in the Voice Anim sidebar (Retarget > Mapping)")
    tails = {}
    if settings.get("mapping_tails_json"):
        tails = {k: v for k, v in json.loads(settings["mapping_tails_json"]).items() if k in joints}
    return mapping.Mapping(settings.mapping_preset_used or "user", joints, tails, "user")


def fill_mapping_table(settings, mapping, source_label: str = "") -> None:
    """Show ``mapping`` in the scene's mapping table."""
    ensure_mapping_table(settings)
    for row in settings.mapping_items:
        row.source = mapping.joints.get(row.target, "")
    settings.mapping_preset_used = mapping.preset
    if mapping.preset in {item[0] for item in preset_items(settings, None)}:
        settings.preset = mapping.preset   # the menu shows the convention that was recognised
    settings["mapping_tails_json"] = json.dumps(mapping.tails or {})
    if source_label:
        settings.mapping_source = source_label


def mapping_spec(mode: str, preset: str, mapping_file: str, settings):
    """What ``retarget(mapping=...)`` takes for the chosen mapping mode."""
    if mode == 'AUTO':
        return "auto"
    if mode == 'PRESET':
        return preset
    if mode == 'TABLE':
        return table_mapping(settings)
    if mode == 'JSON':
        path = bpy.path.abspath(mapping_file)
        if not path:
            raise MappingError("mapping mode is JSON File but no mapping file is set; choose one "
                               "or switch the mapping mode to Automatic")
        _, mapping, *_ = core()
        return mapping.Mapping.from_json(path)
    raise MappingError(f"unknown mapping mode {mode!r}")



# --------------------------------------------------------------------------- operators
class _RetargetOptionsMixin(RetargetDefaults):
    units: EnumProperty(
        name="Units", description="Length unit of the source (Automatic detects it from the skeleton height)",
        items=(('auto', "Automatic", "Detect from the skeleton height"),
               ('cmu', "CMU (5.6 cm)", "CMU cgspeed units"), ('m', "Metres", "Metres"),
               ('cm', "Centimetres", "Centimetres"), ('inch', "Inches", "Inches"),
               ('mm', "Millimetres", "Millimetres")),
        default='auto')
    up: EnumProperty(
        name="Up Axis", description="Up axis of the source (Automatic: head above feet)",
        items=(('auto', "Automatic", "Detect from the skeleton"), ('Y', "Y", "Y up (BVH convention)"),
               ('Z', "Z", "Z up"), ('-Z', "-Z", "-Z up"), ('X', "X", "X up"), ('-Y', "-Y", "-Y up")),
        default='auto')
    rest: EnumProperty(
        name="Rest Pose", description="Which source pose lines up with the rig's T-pose",
        items=(('auto', "Automatic", "The OFFSET pose or frame 0, whichever is closer to a T-pose"),
               ('first_frame', "First Frame", "Frame 0 (CMU cgspeed files start in a T-pose)"),
               ('bind', "Bind Pose", "The skeleton's OFFSET (bind) pose")),
        default='auto')
    ground: BoolProperty(name="Ground", description="Shift the root so the feet stand on the ground",
                         default=True)
    update_scene_duration: BoolProperty(
        name="Extend Scene Range", description="Extend the scene's end frame to the end of the clip",
        default=True)

    def retarget_options(self, scene):
        _, _, retarget, _, _ = core()
        fps = scene_fps(scene) if self.timing == 'SCENE' else None
        return retarget.RetargetOptions(ik_legs=self.ik_legs, ik_arms=self.ik_arms,
                                        foot_lock=self.foot_lock, fps=fps, units=self.units,
                                        up=self.up, rest=self.rest, ground=self.ground)

    def mapping_for(self, context):
        return mapping_spec(self.mapping_mode, self.preset, self.mapping_file,
                            context.scene.voice_anim.retarget)

    def draw_options(self, layout):
        self.draw_defaults(layout)
        layout.prop(self, "units")
        layout.prop(self, "up")
        layout.prop(self, "rest")
        layout.prop(self, "ground")
        layout.prop(self, "update_scene_duration")

    def defaults_from_scene(self, context):
        s = context.scene.voice_anim.retarget
        for name in self.DEFAULT_NAMES:
            if not self.properties.is_property_set(name):
                try:
                    setattr(self, name, getattr(s, name))
                except TypeError:   # a preset the enum no longer lists
                    pass


def _warn_active_action(op, character) -> None:
    ad = character.animation_data
    if ad is not None and ad.action is not None:
        op.report({'WARNING'}, f"{character.name} has the active action {ad.action.name!r}, which plays "
                               "over the imported clips: push it down or unlink it in the NLA editor")


class VOICEANIM_OT_import_bvh(_RetargetOptionsMixin, Operator, ImportHelper):
    """Import BVH files and retarget them onto the selected Voice Anim character."""

    bl_description = ("Import BVH files and retarget them onto the selected Voice Anim character "
                      "(one is created if none is selected). Each file becomes one Action on its "
                      "own NLA track")

    bl_idname = "voiceanim.import_bvh"
    bl_label = "Import BVH (Voice Anim)"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={'HIDDEN'})
    files: CollectionProperty(type=OperatorFileListElement, options={'HIDDEN', 'SKIP_SAVE'})
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'})

    def invoke(self, context, event):
        self.defaults_from_scene(context)
        # dropped files (FileHandler) already carry a path: confirm with a popup of the options
        return self.invoke_popup(context)

    def draw(self, context):
        self.draw_options(self.layout)

    def paths(self) -> list[str]:
        if self.files and any(f.name for f in self.files):
            base = self.directory or os.path.dirname(self.filepath)
            return [os.path.join(base, f.name) for f in self.files if f.name]
        return [self.filepath] if self.filepath else []

    def execute(self, context):
        paths = self.paths()
        if not paths:
            self.report({'ERROR'}, "No BVH file chosen")
            return {'CANCELLED'}
        character = None
        done, failed = [], []
        wm = context.window_manager
        wm.progress_begin(0, len(paths))   # status-bar progress over the files
        try:
            for i, path in enumerate(paths):
                character = self._import_one(context, path, character, done, failed)
                wm.progress_update(i + 1)
        finally:
            wm.progress_end()
        if character is None:
            return {'CANCELLED'}
        for obj in context.selected_objects:
            obj.select_set(False)
        character.select_set(True)
        context.view_layer.objects.active = character
        _warn_active_action(self, character)
        msg = f"Retargeted {len(done)} clip(s) onto {character.name}: {', '.join(done)}"
        if failed:
            msg += f"; {len(failed)} failed: {', '.join(failed)}"
        self.report({'WARNING'} if failed else {'INFO'}, msg)
        return {'FINISHED'}

    def _import_one(self, context, path: str, character, done: list, failed: list):
        """Retarget one file onto ``character`` (found or made at the first success); returns
        the character. A failure is reported and listed in ``failed``; nothing is written."""
        bvh, _, retarget, _, _ = core()
        scene = context.scene
        label = os.path.basename(path)
        try:
            motion = bvh.read_bvh(path)
            result = retarget.retarget(motion, self.mapping_for(context), self.retarget_options(scene))
        except (VoiceAnimError, OSError) as exc:
            text = str(exc)
            self.report({'ERROR'}, text if label in text else f"{label}: {text}")
            failed.append(label)
            return character
        if character is None:
            character = find_character(context, create=True)
        if self.timing == 'SET_SCENE':
            set_scene_fps(scene, 1.0 / result.frame_time)
        stem = os.path.splitext(label)[0]
        action = add_clip(character, result, stem, scene, path, self.update_scene_duration)
        for warning in result.warnings[:3]:
            self.report({'WARNING'}, f"{label}: {warning}")
        done.append(action.name)
        return character


class VOICEANIM_OT_retarget_armature(_RetargetOptionsMixin, Operator):
    """Retarget the selected armature's motion onto a Voice Anim character."""

    bl_description = ("Retarget the motion of the selected armature (imported with Blender's BVH "
                      "or FBX importer, or keyed by hand) onto the selected Voice Anim character "
                      "(created if none is selected)")

    bl_idname = "voiceanim.retarget_armature"
    bl_label = "Retarget Selected Armature"
    bl_options = {'REGISTER', 'UNDO'}

    source: StringProperty(name="Source Armature",
                           description="Armature object to read (default: the active non-character armature)")

    @classmethod
    def poll(cls, context):
        if any(o.type == 'ARMATURE' and not is_character(o) for o in context.selected_objects) \
                or (context.active_object is not None and context.active_object.type == 'ARMATURE'
                    and not is_character(context.active_object)):
            return True
        cls.poll_message_set("Select the armature to read (imported with File > Import BVH or "
                             "FBX, or keyed by hand), not a Voice Anim character")
        return False

    def invoke(self, context, event):
        self.defaults_from_scene(context)
        return self.execute(context)

    def draw(self, context):
        self.draw_options(self.layout)

    def source_object(self, context):
        if self.source:
            return bpy.data.objects.get(self.source)
        active = context.active_object
        if active is not None and active.type == 'ARMATURE' and not is_character(active):
            return active
        for obj in context.selected_objects:
            if obj.type == 'ARMATURE' and not is_character(obj):
                return obj
        return None

    def execute(self, context):
        _, _, retarget, _, _ = core()
        scene = context.scene
        src = self.source_object(context)
        if src is None or src.type != 'ARMATURE':
            self.report({'ERROR'}, "Select the source armature (not a Voice Anim character) "
                                   f"{'(no object named ' + repr(self.source) + ')' if self.source else ''}")
            return {'CANCELLED'}
        action = source_action(src)
        if action is None:
            self.report({'ERROR'}, f"{src.name} has no Action to retarget: import or key its motion first")
            return {'CANCELLED'}
        try:
            motion = motion_from_armature(src, action)
            result = retarget.retarget(motion, self.mapping_for(context), self.retarget_options(scene))
        except VoiceAnimError as exc:
            text = str(exc)
            self.report({'ERROR'}, text if src.name in text else f"{src.name}: {text}")
            return {'CANCELLED'}
        character = find_character(context, create=True)
        if self.timing == 'SET_SCENE':
            set_scene_fps(scene, 1.0 / result.frame_time)
        name = action.name.split("|")[-1] if "|" in action.name else action.name
        clip = add_clip(character, result, name, scene, src.name, self.update_scene_duration)
        _warn_active_action(self, character)
        self.report({'INFO'}, f"Retargeted {src.name} ({action.name}, {result.n_frames} frames) "
                              f"onto {character.name} as {clip.name}")
        return {'FINISHED'}


def _mapping_source_motion(context):
    """The skeleton the mapping table is made for: a selected source armature, else the Source BVH."""
    bvh, *_ = core()
    for obj in [context.active_object] + list(context.selected_objects):
        if obj is not None and obj.type == 'ARMATURE' and not is_character(obj):
            return motion_from_armature(obj, source_action(obj)), obj.name
    path = bpy.path.abspath(context.scene.voice_anim.retarget.source_file)
    if not path:
        raise MappingError("nothing to map: select the source armature, or set Source BVH in the "
                           "Voice Anim sidebar (Retarget > Mapping)")
    return bvh.read_bvh(path), os.path.basename(path)


class _FillMappingTable:
    """Mixin: fill the scene's mapping table with ``self.find(core, motion, settings)`` on the
    mapping source (a BVH file or the selected armature), then use the table."""

    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        bvh, mapping, _, _, _ = core()
        settings = context.scene.voice_anim.retarget
        try:
            motion, label = _mapping_source_motion(context)
            found = self.find(bvh, mapping, motion, settings)
        except (VoiceAnimError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        fill_mapping_table(settings, found, label)
        settings.mapping_mode = 'TABLE'
        self.report({'INFO'}, f"Mapped {len(found.joints)} rig joints from {label} "
                              f"({found.method}{', ' + found.preset if found.method == 'preset' else ''})")
        return {'FINISHED'}


class VOICEANIM_OT_mapping_auto(_FillMappingTable, Operator):
    """Fill the mapping table automatically from the source's joint names, then its topology and geometry"""

    bl_idname = "voiceanim.mapping_auto"
    bl_label = "Auto Map"

    @staticmethod
    def find(bvh, mapping, motion, settings):
        return mapping.auto_map(bvh.normalize(motion))


class VOICEANIM_OT_mapping_preset(_FillMappingTable, Operator):
    """Fill the mapping table from the chosen preset applied to the source skeleton"""

    bl_idname = "voiceanim.mapping_preset"
    bl_label = "Apply Preset"

    @staticmethod
    def find(bvh, mapping, motion, settings):
        return mapping.preset_mapping(motion, settings.preset)


class VOICEANIM_OT_mapping_save(Operator, ExportHelper):
    """Save the mapping table as a JSON file"""

    bl_idname = "voiceanim.mapping_save"
    bl_label = "Save Mapping"
    bl_options = {'REGISTER'}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def execute(self, context):
        settings = context.scene.voice_anim.retarget
        try:
            text = table_mapping(settings).to_json()
        except VoiceAnimError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        path = bpy.path.abspath(self.filepath)
        tmp = path + ".tmp"
        try:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
            os.replace(tmp, path)
        except OSError as exc:
            self.report({'ERROR'}, f"{path}: cannot write the mapping ({exc.strerror or exc})")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Saved mapping to {path}")
        return {'FINISHED'}


class VOICEANIM_OT_mapping_load(Operator, ImportHelper):
    """Load a mapping JSON file into the mapping table"""

    bl_idname = "voiceanim.mapping_load"
    bl_label = "Load Mapping"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def execute(self, context):
        _, mapping, _, _, _ = core()
        settings = context.scene.voice_anim.retarget
        path = bpy.path.abspath(self.filepath)
        try:
            loaded = mapping.Mapping.from_json(path)
        except VoiceAnimError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        fill_mapping_table(settings, loaded, os.path.basename(path))
        settings.mapping_mode = 'TABLE'
        settings.mapping_file = self.filepath
        self.report({'INFO'}, f"Loaded mapping {loaded.preset} ({len(loaded.joints)} joints) from {path}")
        return {'FINISHED'}


class _ClipExport:
    """Make the character's active clip the only thing that plays, run an exporter, restore."""

    @classmethod
    def poll(cls, context):
        return is_character(context.active_object) and active_clip(context.active_object) is not None

    exporter = ""   # the exporter's name in messages

    def export(self, path: str, lo: int, hi: int):
        """Run the exporter on the selection over frames ``lo..hi``; returns its result set."""
        raise NotImplementedError

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        result = self.run_export(context, lambda lo, hi: self.export(path, lo, hi))
        if result != {'FINISHED'}:
            self.report({'ERROR'}, f"Blender's {self.exporter} exporter failed for {path}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Exported {path}")
        return {'FINISHED'}

    def run_export(self, context, export):
        obj = context.active_object
        scene = context.scene
        clip = active_clip(obj)
        ad = obj.animation_data
        saved = (ad.action, [t.mute for t in ad.nla_tracks], scene.frame_start, scene.frame_end,
                 [o for o in context.selected_objects])
        saved_slot = keys.object_slot(obj)
        try:
            for track in ad.nla_tracks:
                track.mute = True
            keys.assign_action(obj, clip)
            lo, hi = clip.frame_range
            scene.frame_start, scene.frame_end = int(round(lo)), int(round(hi))
            for o in context.selected_objects:
                o.select_set(False)
            obj.select_set(True)
            body = getattr(obj.voice_anim.rig, "body", None)
            if body is not None and body.name in context.view_layer.objects:
                body.select_set(True)
            return export(int(round(lo)), int(round(hi)))
        finally:
            keys.set_action(obj, saved[0], saved_slot)
            # strict=False: an exporter may have added tracks; those keep their own mute
            for track, mute in zip(ad.nla_tracks, saved[1], strict=False):
                track.mute = mute
            scene.frame_start, scene.frame_end = saved[2], saved[3]
            for o in context.selected_objects:
                o.select_set(False)
            for o in saved[4]:
                o.select_set(True)
            context.view_layer.objects.active = obj


class VOICEANIM_OT_export_clip_bvh(_ClipExport, Operator, ExportHelper):
    """Export the active character's current clip as BVH: the 16 joints, Y-up, metres (as the CLI writes)"""

    bl_idname = "voiceanim.export_clip_bvh"
    bl_label = "Export Clip as BVH"
    bl_options = {'REGISTER'}

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={'HIDDEN'})

    exporter = "BVH"

    def export(self, path: str, lo: int, hi: int):
        # the core's writer, Y-up (Blender's BVH exporter writes Z-up, which its importer lays flat)
        obj = bpy.context.active_object
        write_armature_bvh(path, obj, obj.animation_data.action, range(lo, hi + 1))
        return {'FINISHED'}


class VOICEANIM_OT_export_clip_fbx(_ClipExport, Operator, ExportHelper):
    """Export the active character (armature, body and current clip) as FBX with Blender's FBX exporter"""

    bl_idname = "voiceanim.export_clip_fbx"
    bl_label = "Export Clip as FBX"
    bl_options = {'REGISTER'}

    filename_ext = ".fbx"
    filter_glob: StringProperty(default="*.fbx", options={'HIDDEN'})

    exporter = "FBX"

    def export(self, path: str, lo: int, hi: int):
        return export_fbx(path)


def export_fbx(path: str):
    """Blender's FBX exporter on the selection, baking the scene range of the active action."""
    return bpy.ops.export_scene.fbx(
        filepath=path, use_selection=True, object_types={'ARMATURE', 'MESH'}, add_leaf_bones=False,
        bake_anim=True, bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False,
        bake_anim_force_startend_keying=True, bake_anim_simplify_factor=0.0)


class VOICEANIM_FH_bvh(bpy.types.FileHandler):
    """Drag and drop .bvh files into the 3D viewport to retarget them onto the character"""

    bl_idname = "VOICEANIM_FH_bvh"
    bl_label = "Voice Anim BVH"
    bl_import_operator = "voiceanim.import_bvh"
    bl_file_extensions = ".bvh"

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == 'VIEW_3D'


classes = (
    VOICEANIM_OT_import_bvh,
    VOICEANIM_OT_retarget_armature,
    VOICEANIM_OT_mapping_auto,
    VOICEANIM_OT_mapping_preset,
    VOICEANIM_OT_mapping_save,
    VOICEANIM_OT_mapping_load,
    VOICEANIM_OT_export_clip_bvh,
    VOICEANIM_OT_export_clip_fbx,
    VOICEANIM_FH_bvh,
)
_register, _unregister = bpy.utils.register_classes_factory(classes)


def menu_import(self, context):
    self.layout.operator(VOICEANIM_OT_import_bvh.bl_idname, text="Voice Anim BVH (.bvh)")


def register():
    _register()
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    _unregister()
