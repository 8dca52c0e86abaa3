"""Retarget operators: import BVH onto a character, retarget an armature in the scene, mappings.

Thin on purpose (the glTF importer's split): each operator gathers its inputs, calls the
bpy-free core (``voice_anim.motion.bvh``, ``voice_anim.motion.mapping``, ``voice_anim.motion.retarget``) and writes
the result in bulk (``operators/keys.py``).

* ``voiceanim.import_bvh``: file browser, several files at once. Every file becomes one Action
  named after the file (``walk``, ``walk.001`` on a collision: nothing existing is
  overwritten), with a fake user, on its own NLA track of the character; older clip tracks are
  muted so the newest plays. A file that fails (``BVHError``, ``MappingError``) is reported with
  its name and the batch goes on; when every file fails nothing is created.
* ``voiceanim.retarget_armature``: the source is an armature already in the scene (Blender's
  BVH or FBX importer, or keyed by hand). Its rest pose (``bone.matrix_local``) and its Action's
  F-curves are read in bulk (``keyframe_points.foreach_get``; no ``frame_set`` stepping) into
  the arrays of :meth:`voice_anim.motion.bvh.Motion.from_arrays`, and go through the same core.
* ``voiceanim.mapping_auto`` / ``mapping_preset`` / ``mapping_save`` / ``mapping_load``: the
  mapping table of ``Scene.voice_anim.retarget`` (a UIList in the sidebar).
* ``voiceanim.export_clip_bvh`` / ``export_clip_fbx``: the character's active clip, through
  Blender's own exporters.

Axes. The core works in Y-up metres (character faces +Z); Blender in Z-up. Points convert with
``(x, y, z) -> (x, -z, y)`` (:data:`character.Y_UP_TO_Z_UP`). Bone-local pose rotations need no
conversion: the character's bones rest exactly in ``rig.rest_frames`` (converted), so a rotation
in a bone's own frame is the same number in both worlds. The Hip's ``location`` is in its rest
frame too: ``loc = R_rest^T (root - head_rest)``.
"""
from __future__ import annotations

import os

import bpy
import numpy as np
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, StringProperty
from bpy.types import Operator, OperatorFileListElement
from bpy_extras.io_utils import ExportHelper, ImportHelper

from .. import keys
from .character import Y_UP_TO_Z_UP, build_character, is_character
from .props import RetargetDefaults

Z_UP_TO_Y_UP = Y_UP_TO_Z_UP.T
# Marks an Action this module wrote from a retarget result (navigation's "voice_anim_clip" is a
# keyword tag, set by whoever decides which clip plays what; we leave it alone).
RETARGETED_PROP = "voice_anim_retargeted"


# --------------------------------------------------------------------------- core glue
def _core():
    """The core modules, imported lazily so enabling the add-on stays fast."""
    from ...voice_anim.motion import bvh, mapping, retarget, rotations, rig
    from ...voice_anim.errors import VoiceAnimError
    return bvh, mapping, retarget, rotations, rig, VoiceAnimError


def ensure_mapping_table(settings) -> None:
    """Give the scene's mapping table one row per rig joint, in rig order."""
    from ...voice_anim.motion.rig import JOINT_NAMES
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
    import json
    from ...voice_anim.motion.mapping import Mapping
    from ...voice_anim.errors import MappingError
    joints = {it.target: it.source.strip() for it in settings.mapping_items if it.source.strip()}
    if not joints:
        raise MappingError("the mapping table is empty: press Auto Map, pick a preset or load a "
                           "mapping JSON in the Voice Anim sidebar (Retarget > Mapping)")
    tails = {}
    if settings.get("mapping_tails_json"):
        tails = {k: v for k, v in json.loads(settings["mapping_tails_json"]).items() if k in joints}
    return Mapping(settings.mapping_preset_used or "user", joints, tails, "user")


def fill_mapping_table(settings, mapping, source_label: str = "") -> None:
    """Show ``mapping`` in the scene's mapping table."""
    import json
    ensure_mapping_table(settings)
    for row in settings.mapping_items:
        row.source = mapping.joints.get(row.target, "")
    settings.mapping_preset_used = mapping.preset
    settings["mapping_tails_json"] = json.dumps(mapping.tails or {})
    if source_label:
        settings.mapping_source = source_label


def mapping_spec(mode: str, preset: str, mapping_file: str, settings):
    """What ``retarget(mapping=...)`` takes for the chosen mapping mode."""
    from ...voice_anim.errors import MappingError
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
        from ...voice_anim.motion.mapping import Mapping
        return Mapping.from_json(path)
    raise MappingError(f"unknown mapping mode {mode!r}")


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


def set_scene_fps(scene, fps: float) -> None:
    """Set the scene frame rate to ``fps`` (integer fps with a base for rates like 29.97)."""
    whole = max(1, int(round(fps)))
    scene.render.fps = whole
    scene.render.fps_base = whole / fps


# --------------------------------------------------------------------------- writing a result
def pose_channels(result, obj) -> list[tuple[str, int, np.ndarray, str]]:
    """``(data_path, index_count, values (F, n), group)`` for every key curve of ``result``.

    Rotations follow each pose bone's ``rotation_mode`` (Euler in any order, quaternion or
    axis-angle); the Hip also gets ``location`` in its bone-local rest frame.
    """
    _, _, _, rot, rig, _ = _core()
    R = rig.RIG
    out = []
    for j, name in enumerate(result.names):
        pbone = obj.pose.bones.get(name)
        if pbone is None:
            continue
        path = f'pose.bones["{name}"]'
        mode = pbone.rotation_mode
        q = result.local_quaternions[:, j]
        if mode == 'QUATERNION':
            out.append((path + ".rotation_quaternion", 4, rot.qcontinuous(q), name))
        elif mode == 'AXIS_ANGLE':
            q = rot.qcontinuous(q)
            q = q * np.where(q[:, :1] < 0, -1.0, 1.0)
            angle = 2.0 * np.arccos(np.clip(q[:, 0], -1.0, 1.0))
            s = np.sqrt(np.maximum(1.0 - q[:, 0] ** 2, 0.0))
            axis = np.where(s[:, None] > 1e-9, q[:, 1:] / np.maximum(s, 1e-9)[:, None], [0.0, 1.0, 0.0])
            out.append((path + ".rotation_axis_angle", 4, np.column_stack([angle, axis]), name))
        else:
            if mode == R.joints[R.index(name)].rotation_order:
                e = result.euler[:, j]
            else:
                applied = rot.unwrap_euler(rot.qto_euler(q, mode), mode)
                e = np.empty_like(applied)
                for k, a in enumerate(mode):
                    e[:, "XYZ".index(a)] = applied[:, k]
            out.append((path + ".rotation_euler", 3, e, name))
        if j == 0 or name == "Hip":
            loc = (result.root_translation - R.heads[j]) @ R.rest_frames[j]
            out.append((path + ".location", 3, loc, name))
    return out


def write_result_action(obj, result, name: str, frame_start: int = 1):
    """A new Action ``name`` (suffixed on collision) holding ``result`` as keys for ``obj``."""
    action = keys.new_action(name, slot_name=obj.name)
    action.use_fake_user = True
    frames = frame_start + np.arange(result.n_frames, dtype=np.float64)
    slot = keys.action_slot(action)
    for data_path, n, values, group in pose_channels(result, obj):
        keys.write_fcurves(action, data_path, n, frames, values, group=group, slot=slot)
    return action


def clip_metrics_json(result) -> str:
    """The scalar quality metrics of ``result`` as JSON (kept on the Action, shown in the panel)."""
    import json
    flat = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
            for k, v in (result.metrics or {}).items()
            if isinstance(v, (bool, int, float, np.bool_, np.integer, np.floating))}
    return json.dumps(flat, sort_keys=True) if flat else ""


def clip_metrics(action) -> dict:
    """Metrics stored by :func:`add_clip` on ``action`` ({} if none)."""
    import json
    text = action.get("voice_anim_metrics") if action is not None else None
    try:
        return json.loads(text) if text else {}
    except (TypeError, ValueError):
        return {}


def clip_tracks(obj):
    """NLA tracks of ``obj`` that hold one Voice Anim clip (an Action with our marker)."""
    ad = obj.animation_data
    if ad is None:
        return []
    return [t for t in ad.nla_tracks
            if len(t.strips) == 1 and t.strips[0].action is not None
            and t.strips[0].action.get(RETARGETED_PROP)
            and not t.strips[0].action.get("voice_anim_in_place_of")]  # navigation's copies


def add_clip(obj, result, name: str, scene, source_path: str = "", update_duration: bool = True):
    """Write ``result`` as a new clip of character ``obj``: Action + NLA track (newest plays)."""
    start = scene.frame_start
    action = write_result_action(obj, result, name, start)
    action[RETARGETED_PROP] = True
    clip = getattr(action, "voice_anim", None)   # None when used unregistered (the benchmark)
    if clip is not None and not clip.keyword:
        clip.keyword = default_keyword(source_path or name)
    if source_path:
        action["voice_anim_source"] = source_path
    metrics = clip_metrics_json(result)
    if metrics:
        action["voice_anim_metrics"] = metrics
    ad = obj.animation_data or obj.animation_data_create()
    if ad.action is not None and ad.action.get(RETARGETED_PROP):
        ad.action = None  # an older clip made active for editing; it stays on its NLA track
    keys.push_to_nla(obj, action, start=start, track_name=action.name, mute_others=clip_tracks(obj))
    settings = getattr(getattr(obj, "voice_anim", None), "rig", None)
    if settings is not None:
        settings.last_clip = action.name
        settings.source_path = source_path
    if update_duration:
        scene.frame_end = max(scene.frame_end, start + result.n_frames - 1)
    return action


def default_keyword(path: str) -> str:
    """A clip's keyword from its file name when that is a word or two ("dance.bvh" -> "dance",
    "Turn Left.bvh" -> "turn_left"); "" for names like "07_01" (edit it in the Motion Library)."""
    import re
    stem = os.path.splitext(os.path.basename(path))[0].strip().lower()
    words = re.split(r"[\s_\-]+", stem)
    if not stem or len(words) > 3 or not all(w.isalpha() for w in words):
        return ""
    return "_".join(words)


def active_clip(obj):
    """The clip that plays on ``obj``: its active action, else the top unmuted clip track's."""
    ad = obj.animation_data
    if ad is None:
        return None
    if ad.action is not None:
        return ad.action
    for track in reversed(list(ad.nla_tracks)):
        if not track.mute and len(track.strips) and track.strips[0].action is not None:
            return track.strips[0].action
    return None


def find_character(context, create: bool = False, name: str = "Character"):
    """The active (or first selected) Voice Anim character; a new one if ``create``."""
    active = context.active_object
    if is_character(active):
        return active
    for obj in context.selected_objects:
        if is_character(obj):
            return obj
    if not create:
        return None
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    obj = build_character(context, name, tuple(context.scene.cursor.location))
    return obj


# --------------------------------------------------------------------------- reading an armature
def _bone_order(arm) -> list:
    """Bones of ``arm`` with parents before children."""
    out, seen = [], set()
    stack = [b for b in arm.bones if b.parent is None][::-1]
    while stack:
        b = stack.pop()
        if b.name in seen:
            continue
        seen.add(b.name)
        out.append(b)
        stack.extend(list(b.children)[::-1])
    return out


source_action = active_clip  # what plays on a source armature is read the same way


def motion_from_armature(obj, action=None, frames=None, frame_time: float | None = None):
    """A core ``Motion`` of armature ``obj`` playing ``action`` at ``frames`` (bulk reads).

    Rest: ``bone.matrix_local`` through the object's world matrix, converted to Y-up. A BVH-style
    local rotation (world-aligned rest axes) of a bone with rest rotation ``R`` (armature space,
    then world, then Y-up: ``W``) and pose basis ``B`` is ``W B W^-1``; the root's position is
    its pose head ``head + R loc``. Bones other than the root with location curves become full
    position channels (``offset + R loc``), as in the Bandai-Namco files.
    """
    bvh, _, _, rot, _, _ = _core()
    arm = obj.data
    bones = _bone_order(arm)
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones], dtype=np.int64)
    world = np.array(obj.matrix_world)
    to_core = Z_UP_TO_Y_UP @ world[:3, :3]  # Blender armature space -> core world axes (scaled)
    sx = np.linalg.norm(world[:3, :3], axis=0)
    to_core_rot = Z_UP_TO_Y_UP @ (world[:3, :3] / sx)  # rotation only
    heads_arm = np.array([b.head_local for b in bones], float)
    tails_arm = np.array([b.tail_local for b in bones], float)
    rest_rot = np.array([np.array(b.matrix_local)[:3, :3] for b in bones], float)
    rest_rot /= np.linalg.norm(rest_rot, axis=1, keepdims=True)
    heads = heads_arm @ to_core.T + Z_UP_TO_Y_UP @ world[:3, 3]
    tails = tails_arm @ to_core.T + Z_UP_TO_Y_UP @ world[:3, 3]
    offsets = heads.copy()
    offsets[parents >= 0] = heads[parents >= 0] - heads[parents[parents >= 0]]
    has_child = set(int(p) for p in parents if p >= 0)
    end_sites = [None if i in has_child else tails[i] - heads[i] for i in range(len(bones))]

    if action is None:
        action = source_action(obj)
    if frames is None:
        if action is not None:
            lo, hi = action.frame_range
            frames = np.arange(int(round(lo)), int(round(hi)) + 1, dtype=np.float64)
        else:
            frames = np.array([float(bpy.context.scene.frame_current)])
    frames = np.asarray(frames, dtype=np.float64)
    F, J = len(frames), len(bones)
    W = np.einsum("ij,bjk->bik", to_core_rot, rest_rot)  # (J,3,3): bone rest frame in core axes
    Wq = rot.qfrom_matrix(W)
    slot = None
    if keys.HAS_SLOTS and action is not None:
        ad = obj.animation_data
        slot = ad.action_slot if ad is not None and ad.action == action else None
    curves = keys.fcurve_index(action, slot) if action is not None else {}
    local_q = np.empty((F, J, 4))
    loc = np.zeros((F, J, 3))
    moving = np.zeros(J, bool)
    for i, bone in enumerate(bones):
        pb = obj.pose.bones[bone.name]
        path = f'pose.bones["{bone.name}"]'
        mode = pb.rotation_mode

        def read(prop, n, default):
            if action is None:
                return None
            return keys.read_fcurves(action, f"{path}.{prop}", n, frames, default, slot, curves)

        if mode == 'QUATERNION':
            v = read("rotation_quaternion", 4, tuple(pb.rotation_quaternion))
            basis = np.tile(tuple(pb.rotation_quaternion), (F, 1)) if v is None else rot.qnormalize(v)
        elif mode == 'AXIS_ANGLE':
            v = read("rotation_axis_angle", 4, tuple(pb.rotation_axis_angle))
            v = np.tile(tuple(pb.rotation_axis_angle), (F, 1)) if v is None else v
            basis = rot.qfrom_axis_angle(v[:, 1:], v[:, 0])
        else:
            v = read("rotation_euler", 3, tuple(pb.rotation_euler))
            v = np.tile(tuple(pb.rotation_euler), (F, 1)) if v is None else v
            basis = rot.qfrom_euler(v[:, ["XYZ".index(a) for a in mode]], mode)
        local_q[:, i] = rot.qmul(rot.qmul(Wq[i], basis), rot.qconj(Wq[i]))
        lv = read("location", 3, tuple(pb.location))
        lv = np.tile(tuple(pb.location), (F, 1)) if lv is None else lv
        loc[:, i] = lv
        moving[i] = np.abs(lv).max() > 1e-9
    # bone-local location -> core axes (scaled by the object's scale through to_core)
    loc_core = np.einsum("ij,bjk,fbk->fbi", to_core, rest_rot, loc)
    roots = np.flatnonzero(parents < 0)
    root_pos = heads[roots[0]] + loc_core[:, roots[0]]
    positions = None
    if moving[parents >= 0].any():
        positions = offsets[None] + loc_core
        positions[:, roots] = heads[roots][None] + loc_core[:, roots]
    if frame_time is None:
        frame_time = 1.0 / scene_fps(bpy.context.scene)
    return bvh.Motion.from_arrays(names, parents, offsets, local_q, root_pos, frame_time,
                                  end_sites=end_sites, positions=positions,
                                  path=f"armature {obj.name}")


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
        _, _, retarget, _, _, _ = _core()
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
    """Import BVH files and retarget them onto the selected Voice Anim character (one is created if none is selected). Each file becomes one Action on its own NLA track"""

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
        bvh, _, retarget, _, _, VoiceAnimError = _core()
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
    """Retarget the motion of the selected armature (imported with Blender's BVH or FBX importer, or keyed by hand) onto the selected Voice Anim character (created if none is selected)"""

    bl_idname = "voiceanim.retarget_armature"
    bl_label = "Retarget Selected Armature"
    bl_options = {'REGISTER', 'UNDO'}

    source: StringProperty(name="Source Armature",
                           description="Armature object to read (default: the active non-character armature)")

    @classmethod
    def poll(cls, context):
        return any(o.type == 'ARMATURE' and not is_character(o) for o in context.selected_objects) \
            or (context.active_object is not None and context.active_object.type == 'ARMATURE'
                and not is_character(context.active_object))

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
        _, _, retarget, _, _, VoiceAnimError = _core()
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
    bvh, *_ = _core()
    from ...voice_anim.errors import MappingError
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
        bvh, mapping, _, _, _, VoiceAnimError = _core()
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
        from ...voice_anim.errors import VoiceAnimError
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
        _, mapping, _, _, _, VoiceAnimError = _core()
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

    def run_export(self, context, export):
        obj = context.active_object
        scene = context.scene
        clip = active_clip(obj)
        ad = obj.animation_data
        saved = (ad.action, [t.mute for t in ad.nla_tracks], scene.frame_start, scene.frame_end,
                 [o for o in context.selected_objects])
        saved_slot = ad.action_slot if keys.HAS_SLOTS else None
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
            ad.action = saved[0]
            if keys.HAS_SLOTS and saved[0] is not None and saved_slot is not None:
                ad.action_slot = saved_slot
            for track, mute in zip(ad.nla_tracks, saved[1]):
                track.mute = mute
            scene.frame_start, scene.frame_end = saved[2], saved[3]
            for o in context.selected_objects:
                o.select_set(False)
            for o in saved[4]:
                o.select_set(True)
            context.view_layer.objects.active = obj


class VOICEANIM_OT_export_clip_bvh(_ClipExport, Operator, ExportHelper):
    """Export the active character's current clip as BVH with Blender's BVH exporter"""

    bl_idname = "voiceanim.export_clip_bvh"
    bl_label = "Export Clip as BVH"
    bl_options = {'REGISTER'}

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={'HIDDEN'})

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        result = self.run_export(context, lambda lo, hi: bpy.ops.export_anim.bvh(
            filepath=path, frame_start=lo, frame_end=hi, root_transform_only=True))
        if result != {'FINISHED'}:
            self.report({'ERROR'}, f"Blender's BVH exporter failed for {path}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Exported {path}")
        return {'FINISHED'}


class VOICEANIM_OT_export_clip_fbx(_ClipExport, Operator, ExportHelper):
    """Export the active character (armature, body and current clip) as FBX with Blender's FBX exporter"""

    bl_idname = "voiceanim.export_clip_fbx"
    bl_label = "Export Clip as FBX"
    bl_options = {'REGISTER'}

    filename_ext = ".fbx"
    filter_glob: StringProperty(default="*.fbx", options={'HIDDEN'})

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        result = self.run_export(context, lambda lo, hi: export_fbx(path))
        if result != {'FINISHED'}:
            self.report({'ERROR'}, f"Blender's FBX exporter failed for {path}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Exported {path}")
        return {'FINISHED'}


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
