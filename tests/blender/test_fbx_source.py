"""An FBX source made in the test: a Mixamo-style armature built and keyed in bpy, written by
Blender's FBX exporter, read back by its FBX importer into an empty scene, then "Retarget
Selected Armature".

The armature is what a Mixamo FBX holds: ``mixamorig:`` bone names, the skeleton in centimetres
in a Y-up armature space, and the object turned +90 deg about X and scaled 0.01 (so the scene
sees a Z-up character of 1.8 m). The checks: the mapping finds all 16 rig bones on the imported
armature, and the retargeted character's bones point where the source's bones pointed before
the export (world space, measured in Blender on both armatures).
"""
from __future__ import annotations

import importlib
import json

import numpy as np

from voice_anim.motion.rig import RIG

P = "mixamorig:"
# joint -> (parent, position in cm, Y-up armature space, the character facing +Z, its left +X)
_CENTRE = {"Hips": (None, (0, 100, 0)), "Spine": ("Hips", (0, 110, -1)), "Spine1": ("Spine", (0, 122, -1)),
           "Spine2": ("Spine1", (0, 134, -1)), "Neck": ("Spine2", (0, 150, 0)), "Head": ("Neck", (0, 160, 0)),
           "HeadTop_End": ("Head", (0, 178, 0))}


def _side(s: str, x: float) -> dict:
    return {f"{s}Shoulder": ("Spine2", (5 * x, 145, 0)), f"{s}Arm": (f"{s}Shoulder", (18 * x, 145, 0)),
            f"{s}ForeArm": (f"{s}Arm", (45 * x, 145, 0)), f"{s}Hand": (f"{s}ForeArm", (70 * x, 145, 0)),
            f"{s}HandMiddle1": (f"{s}Hand", (79 * x, 145, 0)),
            f"{s}HandMiddle4": (f"{s}HandMiddle1", (88 * x, 145, 0)),
            f"{s}UpLeg": ("Hips", (9 * x, 95, 0)), f"{s}Leg": (f"{s}UpLeg", (9 * x, 52, 1)),
            f"{s}Foot": (f"{s}Leg", (9 * x, 8, 1)), f"{s}ToeBase": (f"{s}Foot", (9 * x, 3.3, 14.2)),
            f"{s}Toe_End": (f"{s}ToeBase", (9 * x, 1.5, 21))}


JOINTS = {**_CENTRE, **_side("Left", 1.0), **_side("Right", -1.0)}
EXPECTED = {"Hip": "Hips", "Trunk_comp": "Spine", "Neck": "Neck", "Head_comp": "Head",
            "Left_Shoulder": "LeftArm", "Left_Forearm": "LeftForeArm", "Left_Hand": "LeftHand",
            "Left_Thigh": "LeftUpLeg", "Left_Shin": "LeftLeg", "Left_Foot": "LeftFoot",
            "Right_Shoulder": "RightArm", "Right_Forearm": "RightForeArm", "Right_Hand": "RightHand",
            "Right_Thigh": "RightUpLeg", "Right_Shin": "RightLeg", "Right_Foot": "RightFoot"}
# rig bone -> (source joint at its head, source joint at its tail): the bones compared directly.
# The end bones (head, hands, feet) keep the rig's rest angle to their parent bone (see
# voice_anim/motion/skeleton.py), so the armature above has the rig's angles there: the head in
# line with the neck, the hand with the forearm, the foot 19.4 deg below the shin's normal.
CHECKED = {"Neck": ("Neck", "Head"), "Head_comp": ("Head", "HeadTop_End")}
for _s in ("Left", "Right"):
    CHECKED.update({f"{_s}_Shoulder": (f"{_s}Arm", f"{_s}ForeArm"),
                    f"{_s}_Forearm": (f"{_s}ForeArm", f"{_s}Hand"), f"{_s}_Hand": (f"{_s}Hand", f"{_s}HandMiddle1"),
                    f"{_s}_Thigh": (f"{_s}UpLeg", f"{_s}Leg"), f"{_s}_Shin": (f"{_s}Leg", f"{_s}Foot"),
                    f"{_s}_Foot": (f"{_s}Foot", f"{_s}ToeBase")})
FRAMES = 41


def _build_armature(bpy):
    """The Mixamo-style armature (cm, Y-up data, object rotated +90 deg about X, scale 0.01)."""
    arm = bpy.data.armatures.new("Armature")
    obj = bpy.data.objects.new("Armature", arm)
    bpy.context.collection.objects.link(obj)
    obj.rotation_euler = (np.pi / 2, 0.0, 0.0)
    obj.scale = (0.01, 0.01, 0.01)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    first_child = {}
    for name, (parent, _pos) in JOINTS.items():
        if parent is not None:
            first_child.setdefault(parent, name)
    for name, (parent, pos) in JOINTS.items():
        eb = arm.edit_bones.new(P + name)
        eb.head = pos
        if name in first_child:
            eb.tail = JOINTS[first_child[name]][1]
        else:  # a leaf: continue along its parent bone
            d = np.subtract(pos, JOINTS[parent][1])
            eb.tail = tuple(np.add(pos, 0.5 * d))
        if parent is not None:
            eb.parent = arm.edit_bones[P + parent]
            eb.use_connect = first_child.get(parent) == name
    bpy.ops.object.mode_set(mode='OBJECT')
    return obj


def _axis_quat(axis, deg):
    half = np.radians(deg) / 2
    v = np.zeros(3)
    v["XYZ".index(axis)] = np.sin(half)
    return np.array([np.cos(half), *v])


def _qmul(a, b):
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return np.array([aw * bw - av @ bv, *(aw * bv + bw * av + np.cross(av, bv))])


def _pose(t: float) -> dict:
    """Armature-space delta rotations (after the parent's) of a walk-like cycle at phase t."""
    ph = 2 * np.pi * t
    out = {"Spine": _qmul(_axis_quat("Y", 15 * np.sin(ph)), _axis_quat("X", 8 + 6 * np.sin(2 * ph))),
           "Neck": _axis_quat("X", 10 * np.sin(ph)), "Head": _axis_quat("Y", 20 * np.sin(ph))}
    for s, sign, shift in (("Left", 1.0, 0.0), ("Right", -1.0, np.pi)):
        out[f"{s}UpLeg"] = _axis_quat("X", -30 * np.sin(ph + shift))
        out[f"{s}Leg"] = _axis_quat("X", 5 + 50 * (1 - np.cos(ph + shift)) / 2)  # bends backwards
        out[f"{s}Foot"] = _axis_quat("X", -10 * np.sin(ph + shift))
        # arm lowered 50 deg, swinging forward and back; the elbow flexes forwards
        out[f"{s}Arm"] = _qmul(_axis_quat("X", -25 * np.sin(ph + shift + np.pi)),
                               _axis_quat("Z", -sign * (50 + 10 * np.sin(ph))))
        out[f"{s}ForeArm"] = _axis_quat("Y", -sign * (20 + 40 * (1 - np.cos(ph)) / 2))
    return out


def _animate(bpy, obj):
    """Key every frame; each bone's basis is R_rest^-1 D R_rest for its armature-space delta D."""
    import mathutils

    for f in range(FRAMES):
        for name, d in _pose(f / (FRAMES - 1)).items():
            pb = obj.pose.bones[P + name]
            rest = np.array(pb.bone.matrix_local)[:3, :3]
            w, x, y, z = d
            dm = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                           [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                           [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
            basis = mathutils.Matrix((rest.T @ dm @ rest).tolist()).to_quaternion()
            pb.rotation_mode = 'QUATERNION'
            pb.rotation_quaternion = basis
            pb.keyframe_insert("rotation_quaternion", frame=1 + f)
        hips = obj.pose.bones[P + "Hips"]
        hips.location = (0.0, 2.0 * np.sin(4 * np.pi * f / (FRAMES - 1)), 0.0)  # a bob, bone-local
        hips.keyframe_insert("location", frame=1 + f)


def _world_directions(bpy, obj, pairs, frame) -> dict:
    bpy.context.scene.frame_set(frame)
    mw = obj.matrix_world
    out = {}
    for key, (head_bone, tail_bone, use_tail) in pairs.items():
        a = np.array(mw @ obj.pose.bones[head_bone].head)
        pb = obj.pose.bones[tail_bone]
        b = np.array(mw @ (pb.tail if use_tail else pb.head))
        out[key] = (b - a) / np.linalg.norm(b - a)
    return out


def _source_pairs():
    # a source bone's direction: its joint's head to the next joint's head (End: the leaf's own tail)
    return {k: (P + h, P + t, False) for k, (h, t) in CHECKED.items()}


def _clear_scene(bpy):
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    for coll in (bpy.data.actions, bpy.data.armatures):
        for item in list(coll):
            coll.remove(item)


def test_mixamo_style_fbx_retargets_with_all_bones_mapped(blender, addon, tmp_path):
    bpy = blender
    src = _build_armature(bpy)
    _animate(bpy, src)
    expected = [_world_directions(bpy, src, _source_pairs(), 1 + f) for f in range(FRAMES)]
    fbx = tmp_path / "mixamo_style.fbx"
    bpy.ops.object.select_all(action='DESELECT')
    src.select_set(True)
    assert bpy.ops.export_scene.fbx(filepath=str(fbx), use_selection=True, object_types={'ARMATURE'},
                                    add_leaf_bones=False, bake_anim=True) == {'FINISHED'}
    _clear_scene(bpy)
    assert not bpy.data.objects

    assert bpy.ops.import_scene.fbx(filepath=str(fbx)) == {'FINISHED'}
    imported = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    assert len(imported) == 1
    src = imported[0]
    assert src.animation_data is not None and src.animation_data.action is not None
    lo = int(round(src.animation_data.action.frame_range[0]))

    # the mapping finds every rig bone on the mixamorig: names
    clip_io = importlib.import_module(addon + ".operators.motion.clip_io")
    core = importlib.import_module(addon + ".voice_anim.motion")
    mapping = importlib.import_module(core.__name__ + ".mapping")
    bvh = importlib.import_module(core.__name__ + ".bvh")
    motion = clip_io.motion_from_armature(src)
    assert motion.n_frames == FRAMES
    found = mapping.resolve_mapping(bvh.normalize(motion), "auto")
    assert found.joints == {k: P + v for k, v in EXPECTED.items()}, found.joints
    assert set(found.joints) == set(RIG.names)

    bpy.context.view_layer.objects.active = src
    src.select_set(True)
    assert bpy.ops.voiceanim.retarget_armature(timing='SOURCE') == {'FINISHED'}
    char = next(o for o in bpy.data.objects if o.type == 'ARMATURE' and o.voice_anim.rig.is_character)
    strip = char.animation_data.nla_tracks[0].strips[0]
    assert strip.frame_end - strip.frame_start + 1 == FRAMES
    metrics = json.loads(strip.action["voice_anim_metrics"])
    assert metrics["satisfactory"] and metrics["bone_dir_p95_deg"] <= 5.0, metrics

    # the character's bones point as the source's did before the FBX round trip
    rig_pairs = {k: (k, k, True) for k in CHECKED}
    errors = []
    for f in range(FRAMES):
        got = _world_directions(bpy, char, rig_pairs, int(strip.frame_start) + f)
        errors.append([np.degrees(np.arccos(np.clip(got[k] @ expected[lo + f - 1][k], -1, 1)))
                       for k in CHECKED])
    errors = np.array(errors)
    worst = {k: round(float(errors[:, i].max()), 2) for i, k in enumerate(CHECKED)}
    # the legs move most where the foot lock and the leg IK act (about 3 deg on the thighs here)
    assert np.percentile(errors, 95) <= 2.0 and errors.max() <= 5.0, worst
