"""The "Add Voice Anim Character" operator, in real Blender (the installed extension)."""
from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from voice_anim.motion.rig import RIG

C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Y-up -> Z-up


@pytest.fixture
def character(blender):
    bpy = blender
    assert bpy.ops.voiceanim.add_character(name="Hero") == {'FINISHED'}
    obj = bpy.context.active_object
    assert obj is not None and obj.type == 'ARMATURE'
    return obj


def test_bones_names_parents_and_rest_frames(character):
    bones = character.data.bones
    assert [b.name for b in bones] == list(RIG.names)
    for j, joint in enumerate(RIG.joints):
        bone = bones[joint.name]
        assert (bone.parent.name if bone.parent else None) == joint.parent
        m = np.array(bone.matrix_local)
        # rest frame and head exactly the rig's, converted to Z-up: pose values = core values
        np.testing.assert_allclose(m[:3, :3], C @ RIG.rest_frames[j], atol=1e-6)
        np.testing.assert_allclose(m[:3, 3], C @ RIG.heads[j], atol=1e-6)
        np.testing.assert_allclose(bone.length, RIG.lengths[j], atol=1e-6)
        np.testing.assert_allclose(np.array(bone.tail_local), C @ RIG.tails[j], atol=1e-5)


def test_rotation_modes_locks_and_limits(character):
    for joint in RIG.joints:
        pb = character.pose.bones[joint.name]
        assert pb.rotation_mode == joint.rotation_order
        assert tuple(pb.lock_rotation) == tuple(a not in joint.dof for a in "XYZ"), joint.name
        assert tuple(pb.lock_location) == (not joint.translates,) * 3
        limits = [c for c in pb.constraints if c.type == 'LIMIT_ROTATION']
        assert len(limits) == (1 if joint.limits else 0)
        if joint.limits:
            con = limits[0]
            assert con.owner_space == 'LOCAL'
            for axis, (lo, hi) in joint.limits.items():
                a = axis.lower()
                assert getattr(con, f"use_limit_{a}")
                assert getattr(con, f"min_{a}") == pytest.approx(math.radians(lo), abs=1e-6)
                assert getattr(con, f"max_{a}") == pytest.approx(math.radians(hi), abs=1e-6)
    # knees and elbows bend one way: flexion is never negative
    for name in ("Left_Shin", "Right_Shin", "Left_Forearm", "Right_Forearm"):
        con = character.pose.bones[name].constraints[0]
        assert con.use_limit_x and con.min_x == pytest.approx(0.0)


def test_knee_limit_holds_in_pose(blender, character):
    bpy = blender
    shin = character.pose.bones["Left_Shin"]
    shin.rotation_euler = (-0.8, 0.0, 0.0)  # hyper-extension: the constraint clamps it to 0
    bpy.context.view_layer.update()
    m = np.array(shin.matrix)[:3, :3]
    rest = np.array(character.data.bones["Left_Shin"].matrix_local)[:3, :3]
    thigh = np.array(character.pose.bones["Left_Thigh"].matrix)[:3, :3]
    thigh_rest = np.array(character.data.bones["Left_Thigh"].matrix_local)[:3, :3]
    np.testing.assert_allclose(m, thigh @ thigh_rest.T @ rest, atol=1e-5)


def test_flag_body_mesh_and_skinning(blender, character):
    bpy = blender
    assert character.voice_anim.rig.is_character
    body = character.voice_anim.rig.body
    assert body is not None and body.type == 'MESH'
    assert body.parent == character
    mods = [m for m in body.modifiers if m.type == 'ARMATURE']
    assert len(mods) == 1 and mods[0].object == character
    assert {g.name for g in body.vertex_groups} == set(RIG.names)
    mesh = body.data
    assert len(mesh.polygons) > 0
    # every vertex belongs to exactly one bone, with weight 1
    for v in mesh.vertices:
        assert len(v.groups) == 1 and v.groups[0].weight == pytest.approx(1.0)
    # the body spans the rig's height (feet to head top), in Z-up
    co = np.array([v.co for v in mesh.vertices])
    assert co[:, 2].min() < 0.1 and co[:, 2].max() > 1.6
    # skinned: moving the Hip moves the body
    character.pose.bones["Hip"].location = (0.0, 0.5, 0.0)  # bone Y is world up
    bpy.context.view_layer.update()
    ev = body.evaluated_get(bpy.context.evaluated_depsgraph_get())
    co2 = np.array([v.co for v in ev.to_mesh().vertices])
    ev.to_mesh_clear()
    assert co2[:, 2].max() == pytest.approx(co[:, 2].max() + 0.5, abs=1e-4)


def test_operator_undo_flag_and_cursor_location(blender):
    bpy = blender
    bpy.context.scene.cursor.location = (1.0, 2.0, 0.0)
    assert 'UNDO' in bpy.types.VOICEANIM_OT_add_character.bl_options
    bpy.ops.voiceanim.add_character(name="A")
    bpy.ops.voiceanim.add_character(name="A")
    names = sorted(o.name for o in bpy.data.objects if o.type == 'ARMATURE')
    assert names == ["A", "A.001"]  # never overwrites an existing character
    assert tuple(bpy.data.objects["A"].location) == pytest.approx((1.0, 2.0, 0.0))


def test_build_character_without_body_or_limits(blender, addon):
    bpy = blender
    character = importlib.import_module(addon + ".operators.motion.character")
    obj = character.build_character(bpy.context, "Bare", with_body=False, with_limits=False)
    assert obj.voice_anim.rig.body is None
    assert all(len(pb.constraints) == 0 for pb in obj.pose.bones)
    assert character.is_character(obj)
