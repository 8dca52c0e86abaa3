"""Retarget in real Blender: import operator, Retarget Selected Armature, mapping UI ops, export.

The reference for every check is the bpy-free core run on the same file: the pose Blender
evaluates from the written keys must put the bones where ``RetargetResult.world_positions``
says (after the Y-up -> Z-up conversion), which checks the whole axis convention.
Undo does not run in background mode (``ed.undo`` polls false without a window), so the
"undo works" requirement is checked as: the operators carry the UNDO flag, and a failing import
leaves nothing half-written.
"""
from __future__ import annotations

import importlib
import json
import shutil

import numpy as np
import pytest

from tests.support.ui_check import CheckingLayout
from voice_anim.motion import bvh, retarget
from voice_anim.motion.rig import RIG

C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Y-up -> Z-up
RUN = "cmu/09_03.bvh"  # 129 frames, 120 fps
WALK = "cmu/02_01.bvh"


def _bone_heads(bpy, obj, frame):
    bpy.context.scene.frame_set(frame)
    mw = obj.matrix_world
    return np.array([np.array(mw @ obj.pose.bones[n].head) for n in RIG.names])


def _characters(bpy):
    return [o for o in bpy.data.objects if o.type == 'ARMATURE' and o.voice_anim.rig.is_character]


def test_import_cmu_action_nla_and_pose_matches_core(blender, mocap):
    bpy = blender
    path = mocap / RUN
    scene = bpy.context.scene
    assert bpy.ops.voiceanim.import_bvh(filepath=str(path), timing='SOURCE') == {'FINISHED'}
    chars = _characters(bpy)
    assert len(chars) == 1
    obj = chars[0]
    action = bpy.data.actions["09_03"]
    assert action.use_fake_user
    tracks = obj.animation_data.nla_tracks
    assert [t.name for t in tracks] == ["09_03"]
    assert tracks[0].strips[0].action == action
    assert obj.voice_anim.rig.last_clip == "09_03"
    metrics = json.loads(action["voice_anim_metrics"])  # shown in the panel
    assert "bone_dir_mean_deg" in metrics and isinstance(metrics["satisfactory"], bool)

    res = retarget.retarget(bvh.read_bvh(path))
    assert scene.frame_end >= scene.frame_start + res.n_frames - 1
    for f in (0, 40, res.n_frames - 1):
        got = _bone_heads(bpy, obj, scene.frame_start + f)
        np.testing.assert_allclose(got, res.world_positions[f] @ C.T, atol=1e-4)

    # keys are Euler in each bone's rotation_mode, one per frame, the root also has location
    curves = {(fc.data_path, fc.array_index) for fc in _fcurves(obj, action)}
    assert ('pose.bones["Hip"].location', 2) in curves
    assert ('pose.bones["Left_Shin"].rotation_euler', 0) in curves
    fc = next(fc for fc in _fcurves(obj, action) if fc.data_path.endswith('"Left_Shin"].rotation_euler'))
    assert len(fc.keyframe_points) == res.n_frames


def _fcurves(obj, action):
    if hasattr(action, "layers") and len(action.layers):
        return list(action.layers[0].strips[0].channelbags[0].fcurves)
    return list(action.fcurves)


def test_keys_follow_each_bones_rotation_mode(blender, mocap):
    """A user may switch bones to quaternions, axis-angle or another Euler order: keys follow."""
    bpy = blender
    bpy.ops.voiceanim.add_character(name="Modes")
    obj = bpy.context.active_object
    modes = {"Left_Thigh": 'QUATERNION', "Trunk_comp": 'AXIS_ANGLE', "Right_Thigh": 'XYZ',
             "Neck": 'ZYX'}
    for name, mode in modes.items():
        obj.pose.bones[name].rotation_mode = mode
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), timing='SOURCE') == {'FINISHED'}
    paths = {fc.data_path for fc in _fcurves(obj, bpy.data.actions["09_03"])}
    assert 'pose.bones["Left_Thigh"].rotation_quaternion' in paths
    assert 'pose.bones["Trunk_comp"].rotation_axis_angle' in paths
    res = retarget.retarget(bvh.read_bvh(mocap / RUN))
    scene = bpy.context.scene
    for f in (10, 90):
        got = _bone_heads(bpy, obj, scene.frame_start + f)
        np.testing.assert_allclose(got, res.world_positions[f] @ C.T, atol=1e-4)


def test_scene_timing_resamples_to_scene_fps(blender, mocap):
    bpy = blender
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), timing='SCENE')
    obj = _characters(bpy)[0]
    motion = bvh.read_bvh(mocap / RUN)
    res = retarget.retarget(motion, options=retarget.RetargetOptions(fps=fps))
    assert res.n_frames == pytest.approx(motion.n_frames * motion.frame_time * fps, abs=1)
    got = _bone_heads(bpy, obj, scene.frame_start + res.n_frames // 2)
    np.testing.assert_allclose(got, res.world_positions[res.n_frames // 2] @ C.T, atol=1e-4)


def test_set_scene_timing_keeps_every_frame_and_sets_fps(blender, mocap):
    bpy = blender
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), timing='SET_SCENE') == {'FINISHED'}
    scene = bpy.context.scene
    assert scene.render.fps / scene.render.fps_base == pytest.approx(120.0, rel=1e-4)
    obj = _characters(bpy)[0]
    strip = obj.animation_data.nla_tracks[0].strips[0]
    assert strip.frame_end - strip.frame_start + 1 == 129


def test_name_collision_gets_suffix_and_newest_plays(blender, mocap):
    bpy = blender
    existing = bpy.data.actions.new("09_03")  # someone's own action, must survive untouched
    existing.use_fake_user = True
    for _ in range(2):
        assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN)) == {'FINISHED'}
    assert sorted(a.name for a in bpy.data.actions) == ["09_03", "09_03.001", "09_03.002"]
    assert len(existing.layers if hasattr(existing, "layers") else existing.fcurves) == 0
    obj = _characters(bpy)[0]  # the second import reused the selected character
    assert len(_characters(bpy)) == 1
    tracks = obj.animation_data.nla_tracks
    assert [(t.name, t.mute) for t in tracks] == [("09_03.001", True), ("09_03.002", False)]


def test_bad_file_reports_error_and_creates_nothing(blender, tmp_path):
    bpy = blender
    bad = tmp_path / "broken_take.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    before = ({o.name for o in bpy.data.objects}, len(bpy.data.actions), len(bpy.data.armatures))
    with pytest.raises(RuntimeError, match=r"broken_take\.bvh.*line"):
        bpy.ops.voiceanim.import_bvh(filepath=str(bad))
    after = ({o.name for o in bpy.data.objects}, len(bpy.data.actions), len(bpy.data.armatures))
    assert after == before
    assert 'UNDO' in bpy.types.VOICEANIM_OT_import_bvh.bl_options


def test_batch_goes_on_after_a_failing_file(blender, mocap, tmp_path):
    bpy = blender
    (tmp_path / "bad.bvh").write_text("not a bvh at all\n")
    shutil.copy(mocap / RUN, tmp_path / "good_run.bvh")
    shutil.copy(mocap / "cmu/09_08.bvh", tmp_path / "other_run.bvh")
    files = [{"name": "good_run.bvh"}, {"name": "bad.bvh"}, {"name": "other_run.bvh"}]
    with pytest.raises(RuntimeError, match="bad.bvh"):
        bpy.ops.voiceanim.import_bvh(directory=str(tmp_path), files=files)
    assert sorted(a.name for a in bpy.data.actions) == ["good_run", "other_run"]
    assert len(_characters(bpy)) == 1
    tracks = _characters(bpy)[0].animation_data.nla_tracks
    assert [(t.name, t.mute) for t in tracks] == [("good_run", True), ("other_run", False)]


def test_crab_is_refused_clearly(blender, mocap):
    bpy = blender
    crab = next((mocap / "truebones_zoo").glob("*.bvh"))
    with pytest.raises(RuntimeError, match="humanoid"):
        bpy.ops.voiceanim.import_bvh(filepath=str(crab))
    assert len(bpy.data.actions) == 0 and not _characters(bpy)


def test_retarget_armature_from_blender_bvh_import_matches_import_bvh(blender, mocap):
    bpy = blender
    path = mocap / WALK
    # Blender's own importer; scene fps set to the file's so frame time survives
    assert bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=True) == {'FINISHED'}
    source = bpy.context.active_object
    assert source.type == 'ARMATURE' and source.animation_data.action is not None
    assert bpy.ops.voiceanim.retarget_armature(timing='SOURCE') == {'FINISHED'}
    obj = _characters(bpy)[0]
    scene = bpy.context.scene
    res = retarget.retarget(bvh.read_bvh(path))
    # the imported action has one key per frame from frame 1
    for f in (0, 100, res.n_frames - 1):
        got = _bone_heads(bpy, obj, scene.frame_start + f)
        np.testing.assert_allclose(got, res.world_positions[f] @ C.T, atol=2e-3)


def test_retarget_armature_uses_the_object_transform(blender, mocap):
    """A rotated, scaled source object: the motion is read as seen in the world, so the result
    is the file's result turned by the same rotation (units still come out right)."""
    bpy = blender
    path = mocap / RUN
    bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=True)
    src = bpy.context.active_object
    src.rotation_euler = (0.0, 0.0, np.pi / 2)
    src.scale = (2.0, 2.0, 2.0)
    assert bpy.ops.voiceanim.retarget_armature(timing='SOURCE') == {'FINISHED'}
    obj = _characters(bpy)[0]
    res = retarget.retarget(bvh.read_bvh(path))
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for f in (0, 64, 128):
        got = _bone_heads(bpy, obj, bpy.context.scene.frame_start + f)
        np.testing.assert_allclose(got, res.world_positions[f] @ C.T @ turn.T, atol=1e-4)


def test_retarget_armature_from_fbx_import(blender, mocap, tmp_path):
    """A Mixamo clip through Blender's BVH importer, FBX exporter and FBX importer (bone rolls,
    leaf bone lengths and object transform all change), then Retarget Selected Armature."""
    bpy = blender
    path = min((mocap / "mixamo").glob("*.bvh"), key=lambda p: p.stat().st_size)
    bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=True)
    src = bpy.context.active_object
    fbx = tmp_path / "clip.fbx"
    assert bpy.ops.export_scene.fbx(filepath=str(fbx), use_selection=True, object_types={'ARMATURE'},
                                    add_leaf_bones=False, bake_anim=True) == {'FINISHED'}
    bpy.data.objects.remove(src)
    assert bpy.ops.import_scene.fbx(filepath=str(fbx)) == {'FINISHED'}
    src = next(o for o in bpy.data.objects if o.type == 'ARMATURE')
    bpy.context.view_layer.objects.active = src
    src.select_set(True)
    assert bpy.ops.voiceanim.retarget_armature(timing='SOURCE') == {'FINISHED'}
    obj = _characters(bpy)[0]
    strip = obj.animation_data.nla_tracks[0].strips[0]
    res = retarget.retarget(bvh.read_bvh(path))
    assert strip.frame_end - strip.frame_start + 1 == res.n_frames
    for f in (0, res.n_frames // 2, res.n_frames - 1):
        got = _bone_heads(bpy, obj, int(strip.frame_start) + f)
        np.testing.assert_allclose(got, res.world_positions[f] @ C.T, atol=0.05)


def test_ui_classes_registered(blender):
    bpy = blender
    for name in ("VOICEANIM_PT_retarget", "VOICEANIM_PT_retarget_mapping", "VOICEANIM_UL_mapping",
                 "VOICEANIM_OT_import_bvh", "VOICEANIM_OT_retarget_armature",
                 "VOICEANIM_OT_mapping_auto", "VOICEANIM_OT_mapping_save", "VOICEANIM_OT_mapping_load",
                 "VOICEANIM_OT_export_clip_bvh", "VOICEANIM_OT_export_clip_fbx", "VOICEANIM_FH_bvh"):
        assert hasattr(bpy.types, name), name
    assert bpy.types.VOICEANIM_PT_retarget.bl_parent_id == "VOICEANIM_PT_main"
    assert bpy.types.VOICEANIM_PT_retarget.bl_category == "Voice Anim"
    for op in ("import_bvh", "retarget_armature", "mapping_auto", "mapping_load"):
        cls = getattr(bpy.types, "VOICEANIM_OT_" + op)
        assert {'REGISTER', 'UNDO'} <= set(cls.bl_options), op
        assert cls.__doc__ and len(cls.__doc__) > 20


@pytest.mark.parametrize("mode, on_nla", [('XYZ', False), ('QUATERNION', True)])
def test_retarget_armature_reads_hand_keys_without_frame_stepping(blender, addon, mode, on_nla):
    bpy = blender
    ops_retarget = importlib.import_module(addon + ".operators.motion.retarget")
    keys = importlib.import_module(addon + ".operators.keys")
    # a hand-made two-bone armature keyed sparsely with Bezier keys, root moving too
    arm = bpy.data.armatures.new("Hand")
    obj = bpy.data.objects.new("Hand", arm)
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    a = arm.edit_bones.new("root")
    a.head, a.tail, a.roll = (0, 0, 1), (0, 0, 1.5), 0.3
    b = arm.edit_bones.new("arm")
    b.head, b.tail, b.parent = (0, 0, 1.5), (0.5, 0, 1.5), a
    bpy.ops.object.mode_set(mode='OBJECT')
    pb = obj.pose.bones["arm"]
    root = obj.pose.bones["root"]
    pb.rotation_mode = mode
    for frame, angle in ((1, 0.0), (11, 1.0), (21, 0.2)):
        if mode == 'QUATERNION':
            pb.rotation_quaternion = (np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2))
            pb.keyframe_insert("rotation_quaternion", frame=frame)
        else:
            pb.rotation_euler = (0.0, 0.0, angle)
            pb.keyframe_insert("rotation_euler", frame=frame)
        root.location = (0.1 * angle, 0.0, 0.3 * angle)
        root.keyframe_insert("location", frame=frame)
    action = obj.animation_data.action
    if on_nla:  # motion only on an NLA strip, no active action
        track = obj.animation_data.nla_tracks.new()
        track.strips.new("take", 1, action)
        obj.animation_data.action = None
    motion = ops_retarget.motion_from_armature(obj)
    assert motion.n_frames == 21
    # compare with Blender's own evaluation at a few frames
    world = motion.world_positions()
    scene = bpy.context.scene
    for f in (1, 6, 11, 17):
        scene.frame_set(f)
        tail = np.array(obj.matrix_world @ obj.pose.bones["arm"].tail)
        head = np.array(obj.matrix_world @ obj.pose.bones["root"].head)
        end = world[f - 1, 1] + _end(motion, world, f - 1)
        np.testing.assert_allclose(end, C.T @ tail, atol=1e-4)
        np.testing.assert_allclose(world[f - 1, 0], C.T @ head, atol=1e-4)
    prop = "rotation_quaternion" if mode == 'QUATERNION' else "rotation_euler"
    bezier = [fc for fc in _fcurves(obj, action) if fc.array_index == 2 and fc.data_path.endswith(prop)
              and '"arm"' in fc.data_path][0]
    n = 4 if mode == 'QUATERNION' else 3
    assert keys.read_fcurves(action, f'pose.bones["arm"].{prop}', n, [6.0])[0, 2] == \
        pytest.approx(bezier.evaluate(6.0), abs=1e-6)


def _end(motion, world, f):
    from voice_anim.motion import rotations as rot
    q = motion.world_rotations()[f, 1]
    return rot.qrot(q, motion.joints[1].end_site)


def test_mapping_auto_save_load_and_table_mode(blender, mocap, tmp_path):
    bpy = blender
    settings = bpy.context.scene.voice_anim.retarget
    settings.source_file = str(mocap / RUN)
    assert bpy.ops.voiceanim.mapping_auto() == {'FINISHED'}
    rows = {r.target: r.source for r in settings.mapping_items}
    assert list(rows) == list(RIG.names)
    assert rows["Left_Shin"] == "LeftLeg" and rows["Hip"] == "Hips"
    assert settings.mapping_mode == 'TABLE'
    out = tmp_path / "my_mapping.json"
    assert bpy.ops.voiceanim.mapping_save(filepath=str(out)) == {'FINISHED'}
    data = json.loads(out.read_text())
    assert data["joints"]["Left_Shin"] == "LeftLeg"
    # edit the table, reload the file: the edit is undone by the file
    settings.mapping_items[RIG.index("Left_Shin")].source = "Nope"
    assert bpy.ops.voiceanim.mapping_load(filepath=str(out)) == {'FINISHED'}
    assert settings.mapping_items[RIG.index("Left_Shin")].source == "LeftLeg"
    # table mode drives the import; a wrong table entry gives an error naming the joint
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), mapping_mode='TABLE') == {'FINISHED'}
    settings.mapping_items[RIG.index("Left_Shin")].source = "NoSuchJoint"
    with pytest.raises(RuntimeError, match="NoSuchJoint"):
        bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), mapping_mode='TABLE')
    # JSON mode
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), mapping_mode='JSON',
                                        mapping_file=str(out)) == {'FINISHED'}


def test_mapping_preset_from_selected_armature(blender, mocap):
    bpy = blender
    bpy.ops.import_anim.bvh(filepath=str(mocap / RUN))
    settings = bpy.context.scene.voice_anim.retarget
    settings.preset = "cmu"
    assert bpy.ops.voiceanim.mapping_preset() == {'FINISHED'}
    assert settings.mapping_items[RIG.index("Right_Hand")].source == "RightHand"
    assert settings.mapping_source == bpy.context.active_object.name


def test_export_clip_bvh_and_fbx(blender, mocap, tmp_path):
    bpy = blender
    bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), timing='SOURCE')
    obj = bpy.context.active_object
    out = tmp_path / "clip.bvh"
    assert bpy.ops.voiceanim.export_clip_bvh(filepath=str(out)) == {'FINISHED'}
    m = bvh.read_bvh(out)
    assert m.names == list(RIG.names) and m.n_frames == 129
    res = retarget.retarget(bvh.read_bvh(mocap / RUN))
    # the core's writer: Y-up metres, the core's own world (Blender's exporter wrote Z-up)
    pos = m.world_positions()
    np.testing.assert_allclose(pos[64], res.world_positions[64], atol=2e-3)
    fbx = tmp_path / "clip.fbx"
    assert bpy.ops.voiceanim.export_clip_fbx(filepath=str(fbx)) == {'FINISHED'}
    assert fbx.stat().st_size > 10_000
    # the export restored the character's state
    assert obj.animation_data.action is None
    assert [t.mute for t in obj.animation_data.nla_tracks] == [False]


def test_batch_export_results_blend_and_fbx(blender, addon, mocap, tmp_path):
    bpy = blender
    batch = importlib.import_module(addon + ".operators.motion.batch")
    res = retarget.retarget(bvh.read_bvh(mocap / RUN))
    before = (len(bpy.data.objects), len(bpy.data.actions), len(bpy.data.scenes))
    fps_before = bpy.context.scene.render.fps
    outs = [tmp_path / "a" / "run.blend", tmp_path / "b" / "run.fbx"]
    batch.export_results([res], [outs[0]], "blend")
    batch.export_results([res], [outs[1]], "fbx")
    assert all(p.stat().st_size > 10_000 for p in outs)
    assert (len(bpy.data.objects), len(bpy.data.actions), len(bpy.data.scenes)) == before
    assert bpy.context.scene.render.fps == fps_before
    with bpy.data.libraries.load(str(outs[0])) as (src, _dst):
        assert src.scenes == ["run"] and "run" in src.objects and "run" in src.actions
    bpy.ops.wm.open_mainfile(filepath=str(outs[0]))
    obj = bpy.data.objects["run"]
    assert obj.voice_anim.rig.is_character
    assert bpy.data.actions["run"].use_fake_user
    assert bpy.context.scene.render.fps == 120 and bpy.context.scene.frame_end == res.n_frames
    got = _bone_heads(bpy, obj, 1 + 64)
    np.testing.assert_allclose(got, res.world_positions[64] @ C.T, atol=1e-4)
    with pytest.raises(ValueError, match="format"):
        batch.export_results([res], [tmp_path / "x.obj"], "obj")


def test_write_fcurves_bulk_roundtrip(blender, addon):
    bpy = blender
    keys = importlib.import_module(addon + ".operators.keys")
    action = keys.new_action("bulk")
    frames = np.arange(1, 501, dtype=float)
    values = np.column_stack([np.sin(frames / 30), np.cos(frames / 30), frames / 100])
    curves = keys.write_fcurves(action, "location", 3, frames, values, group="Root")
    assert len(curves) == 3 and all(len(c.keyframe_points) == 500 for c in curves)
    assert curves[0].group.name == "Root"
    assert curves[0].keyframe_points[10].interpolation == 'LINEAR'
    back = keys.read_fcurves(action, "location", 3, frames)
    np.testing.assert_allclose(back, values, atol=1e-5)
    mid = keys.read_fcurves(action, "location", 3, [10.5])
    np.testing.assert_allclose(mid[0], (values[9] + values[10]) / 2, atol=1e-5)
    # writing again replaces, never doubles, the keys
    keys.write_fcurves(action, "location", 3, frames[:10], values[:10])
    assert all(len(c.keyframe_points) == 10 for c in keys.action_fcurves(action))
    with pytest.raises(ValueError, match="NaN"):
        keys.write_fcurves(action, "location", 3, frames[:2], np.full((2, 3), np.nan))
    obj = bpy.data.objects.new("Empty", None)
    bpy.context.collection.objects.link(obj)
    keys.assign_action(obj, action)
    bpy.context.scene.frame_set(5)
    np.testing.assert_allclose(tuple(obj.location), values[4], atol=1e-5)


def test_panels_draw_real_properties_and_operators(blender, mocap):
    from types import SimpleNamespace
    bpy = blender
    bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN))
    settings = bpy.context.scene.voice_anim.retarget
    settings.source_file = str(mocap / RUN)
    bpy.ops.voiceanim.mapping_auto()
    for mode in ('AUTO', 'PRESET', 'JSON', 'TABLE'):
        settings.mapping_mode = mode
        for panel in (bpy.types.VOICEANIM_PT_retarget, bpy.types.VOICEANIM_PT_retarget_settings,
                      bpy.types.VOICEANIM_PT_retarget_mapping):
            log = []
            panel.draw(SimpleNamespace(layout=CheckingLayout(bpy, log)), bpy.context)
            assert log
    log = []
    bpy.types.VOICEANIM_PT_retarget.draw(SimpleNamespace(layout=CheckingLayout(bpy, log)), bpy.context)
    labels = " ".join(text for kind, text in log if kind == "label")
    assert "09_03" in labels and "Bone direction error" in labels
    assert ("operator", "voiceanim.export_clip_fbx") in log
    log = []
    bpy.types.VOICEANIM_PT_retarget_mapping.draw(SimpleNamespace(layout=CheckingLayout(bpy, log)),
                                                bpy.context)
    assert ("list", "mapping_items") in log
    log = []
    row = settings.mapping_items[RIG.index("Left_Shin")]
    bpy.types.VOICEANIM_UL_mapping.draw_item(None, bpy.context, CheckingLayout(bpy, log), settings,
                                             row, 'NONE', settings, "mapping_index")
    assert log == [("label", "Left_Shin"), ("prop", "source")]


def test_import_with_preset_and_mapping_errors(blender, mocap):
    bpy = blender
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), mapping_mode='PRESET',
                                        preset="cmu") == {'FINISHED'}
    mixamo = min((mocap / "mixamo").glob("*.bvh"), key=lambda p: p.stat().st_size)
    with pytest.raises(RuntimeError, match=r"cmu.*does not fit"):
        bpy.ops.voiceanim.import_bvh(filepath=str(mixamo), mapping_mode='PRESET', preset="cmu")
    with pytest.raises(RuntimeError, match="no mapping file"):
        bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), mapping_mode='JSON', mapping_file="")
    assert [a.name for a in bpy.data.actions] == ["09_03"]


def test_import_options_reach_the_core(blender, mocap):
    bpy = blender
    opts = dict(timing='SOURCE', rest='bind', ground=False, ik_legs=False, foot_lock=False, up='Y',
                units='cmu')
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / RUN), **opts) == {'FINISHED'}
    obj = _characters(bpy)[0]
    res = retarget.retarget(bvh.read_bvh(mocap / RUN), options=retarget.RetargetOptions(
        rest='bind', ground=False, ik_legs=False, foot_lock=False, up='Y', units='cmu'))
    got = _bone_heads(bpy, obj, bpy.context.scene.frame_start + 50)
    np.testing.assert_allclose(got, res.world_positions[50] @ C.T, atol=1e-4)


def test_operator_option_drawing_uses_real_properties(blender):
    from types import SimpleNamespace
    bpy = blender
    for cls, op in ((bpy.types.VOICEANIM_OT_import_bvh, bpy.ops.voiceanim.import_bvh),
                    (bpy.types.VOICEANIM_OT_retarget_armature, bpy.ops.voiceanim.retarget_armature)):
        for mode in ('AUTO', 'PRESET', 'JSON', 'TABLE'):
            log = []
            fake_self = SimpleNamespace(bl_rna=op.get_rna_type(), mapping_mode=mode)
            fake_self.draw_defaults = lambda layout, s=fake_self, c=cls: c.draw_defaults(s, layout)
            cls.draw_options(fake_self, CheckingLayout(bpy, log))
            drawn = {name for kind, name in log if kind == "prop"}
            assert {"mapping_mode", "units", "up", "rest", "timing", "ik_legs", "foot_lock"} <= drawn
            assert ("preset" in drawn) == (mode == 'PRESET')


def test_speed_bench_quick_smoke_run(mocap):
    """The speed benchmark runs end to end (--quick); timings are printed, never asserted."""
    import os
    import subprocess
    import sys

    from devtools.paths import ROOT
    bench = ROOT / "bench" / "bench_retarget_speed.py"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # as ./run bench: the package and devtools import
    r = subprocess.run([sys.executable, str(bench), "--quick"], capture_output=True, text=True,
                       cwd=ROOT, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    for row in ("(a) Blender", "(b1) ours", "(b2) ours", "(c0)", "(c1) bulk", "goal bulk keys"):
        assert row in r.stdout, row
