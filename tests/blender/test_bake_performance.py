"""Bake Performance, real bpy: the baked action against Blender's own evaluation of the run.

A run leaves each character's performance in its root action and the clip strips on two NLA
tracks (scale, repeat, blend in/out, hold). Bake Performance evaluates all of that itself
(numpy, no ``frame_set``); these tests prove it right by comparing what Blender shows after the
bake with what Blender showed before it (``scene.frame_set`` and the objects' ``matrix_world``,
the pose bones' ``matrix_basis``), on every frame of the range.
"""
from __future__ import annotations

import importlib

import numpy as np
import pytest

from tests.support.scene import clear_objects, make_character, walking_run
from tests.support.ui_check import draw

FRAMES = (1, 100)
MATRIX_TOLERANCE = 1e-4


def _mod(addon, name):
    return importlib.import_module(f"{addon}.operators.{name}")


def _walking_scene(bpy, addon):
    """Two rig characters and an empty heading for a target; one runs, stops, the other stops
    and waves: walk/run/idle/wave strips with blends, gaps and holds. Baked over FRAMES."""
    commands = [(25, {"action": "select", "character": 1}), (25, {"action": "run"}),
                (40, {"action": "select", "character": 2}), (40, {"action": "stop"}),
                (55, {"action": "play", "clip": "wave"}),
                (75, {"action": "select", "character": 1}), (75, {"action": "stop"})]
    return walking_run(bpy, _mod(addon, "command_queue"), FRAMES, commands)


def _poses(bpy, objects, frames) -> dict:
    """What Blender evaluates: ``{(object, bone or "", frame): 4x4}`` (bone "" = matrix_world)."""
    scene = bpy.context.scene
    out = {}
    for frame in frames:
        scene.frame_set(frame)
        for obj in objects:
            out[(obj.name, "", frame)] = np.array(obj.matrix_world)
            if obj.type == 'ARMATURE':
                for pbone in obj.pose.bones:
                    out[(obj.name, pbone.name, frame)] = np.array(pbone.matrix_basis)
    return out


def _worst(before: dict, after: dict) -> tuple[float, tuple]:
    key = max(before, key=lambda k: float(np.abs(before[k] - after[k]).max()))
    return float(np.abs(before[key] - after[key]).max()), key


def _paths(action, keys) -> set:
    return {fc.data_path for fc in keys.action_fcurves(action)}


def _strips(obj, clips):
    return [s for t in obj.animation_data.nla_tracks if t.name in clips.TRACK_CLIPS for s in t.strips]


# ---------------------------------------------------------------------------------------------


def test_baked_action_matches_blenders_evaluation_of_the_nla(blender, addon):
    bpy = blender
    keys, clips = _mod(addon, "keys"), _mod(addon, "navigation.clips")
    rigs, empty = _walking_scene(bpy, addon)
    strips = [s for rig in rigs for s in _strips(rig, clips)]
    # the run really exercises the evaluation: several clips, blends, scaled and repeated strips
    assert len({clips.clip_keyword(s.action) for s in strips}) >= 3
    assert any(s.blend_in > 0 for s in strips) and any(abs(s.scale - 1.0) > 0.05 for s in strips)
    objects = rigs + [empty]
    frames = range(FRAMES[0], FRAMES[1] + 1)
    before = _poses(bpy, objects, frames)
    navigation = {o.name: o.animation_data.action for o in objects}

    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    after = _poses(bpy, objects, frames)
    worst, where = _worst(before, after)
    assert worst < MATRIX_TOLERANCE, (worst, where)

    for obj in objects:
        anim = obj.animation_data
        action = obj.voice_anim.nav.performance
        assert action is not None and anim.action == action and action.get("voice_anim_performance")
        if keys.HAS_SLOTS:
            assert anim.action_slot == action.slots[0] and len(action.slots) == 1
        assert tuple(action.frame_range) == pytest.approx(FRAMES)
        for fcurve in keys.action_fcurves(action):
            assert len(fcurve.keyframe_points) == FRAMES[1] - FRAMES[0] + 1, fcurve.data_path
        paths = _paths(action, keys)
        assert {"location", "rotation_euler"} <= paths and obj.rotation_mode == 'XYZ'
        assert not any(p.startswith("[") for p in paths)   # the clip rate stays on the run action
        # keep NLA (the default): the tracks that played are muted, the run's action is kept
        assert all(t.mute for t in anim.nla_tracks)
        assert navigation[obj.name].name in bpy.data.actions and navigation[obj.name].use_fake_user
    for rig in rigs:
        paths = _paths(rig.voice_anim.nav.performance, keys)
        assert 'pose.bones["Hip"].location' in paths
        assert sum(p.startswith("pose.bones[") and p.endswith(("rotation_euler", "rotation_quaternion"))
                   for p in paths) >= 15   # the 16-bone rig
    assert _paths(empty.voice_anim.nav.performance, keys) == {"location", "rotation_euler"}


def test_nla_edited_by_hand_still_evaluates_like_blender(blender, addon):
    """What a user may change in the NLA editor: the first strip holding both ways, a reversed
    strip, an animated influence, a strip added on its own track with Add blending and
    quaternion keys (the bone switched to quaternions), the action's influence."""
    bpy = blender
    keys, clips = _mod(addon, "keys"), _mod(addon, "navigation.clips")
    rigs, _ = _walking_scene(bpy, addon)
    rig = rigs[1]
    anim = rig.animation_data
    strips = _strips(rig, clips)
    strips[0].extrapolation = 'HOLD'
    strips[1].use_reverse = True
    strips[-1].use_animated_influence = True
    strips[-1].influence = 0.6
    strips[-1].keyframe_insert("influence", frame=strips[-1].frame_start)
    strips[-1].influence = 0.2
    strips[-1].keyframe_insert("influence", frame=strips[-1].frame_end)
    rig.pose.bones["Neck"].rotation_mode = 'QUATERNION'
    nod = keys.new_action("nod", slot_name=rig.name)
    t = np.arange(1.0, 31.0)
    half = 0.4 * np.sin(t / 30 * 2 * np.pi) / 2
    quaternions = np.stack([np.cos(half), np.sin(half), 0 * t, 0 * t], axis=1)
    keys.write_fcurves(nod, 'pose.bones["Neck"].rotation_quaternion', 4, t, quaternions)
    keys.write_fcurves(nod, 'pose.bones["Neck"].location', 3, t, np.tile([0.0, 0.01, 0.0], (30, 1)))
    _, extra = keys.push_to_nla(rig, nod, start=20, track_name="User layer")
    extra.blend_type, extra.blend_in, extra.blend_out = 'ADD', 5.0, 5.0
    extra.scale, extra.repeat = 1.5, 1.3
    anim.action_influence = 0.8      # the run's root action, half-faded over the NLA base
    frames = range(FRAMES[0], FRAMES[1] + 1)
    before = _poses(bpy, [rig], frames)
    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    worst, where = _worst(before, _poses(bpy, [rig], frames))
    assert worst < MATRIX_TOLERANCE, (worst, where)
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}      # all of it comes back
    assert anim.action_influence == pytest.approx(0.8)
    assert _track_named(anim, "User layer").mute is False
    assert _worst(before, _poses(bpy, [rig], frames))[0] < 1e-6


def _track_named(anim, name):
    return next(t for t in anim.nla_tracks if t.name == name)


def test_only_the_keys_that_matter_stay_within_the_tolerance(blender, addon):
    bpy = blender
    keys = _mod(addon, "keys")
    performance = _mod(addon, "navigation.bake_performance")
    rigs, empty = _walking_scene(bpy, addon)
    objects = rigs + [empty]
    frames = np.arange(FRAMES[0], FRAMES[1] + 1, dtype=float)
    full = {o.name: performance.evaluate(o, frames) for o in objects}
    total = sum(len(channels) for channels in full.values()) * len(frames)
    kept = {}
    for tolerance in (1e-3, 1e-2):
        if tolerance == 1e-3:   # the panel's settings drive the button
            settings = bpy.context.scene.voice_anim.nav
            settings.performance_every_frame, settings.performance_tolerance = False, tolerance
            assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
        else:
            assert bpy.ops.voiceanim.bake_performance(every_frame=False,
                                                      tolerance=tolerance) == {'FINISHED'}
        kept[tolerance] = 0
        for obj in objects:
            for fcurve in keys.action_fcurves(obj.voice_anim.nav.performance):
                reference = full[obj.name][(fcurve.data_path, fcurve.array_index)]
                played = keys.evaluate_fcurve(fcurve, frames)
                error = float(np.abs(played - reference).max())
                # float32 keys add their rounding (locations of a few metres: ~1e-6)
                assert error <= tolerance + 1e-5, (obj.name, fcurve.data_path, error)
                kept[tolerance] += len(fcurve.keyframe_points)
    assert kept[1e-2] < kept[1e-3] < total, (kept, total)


def test_replace_nla_then_clear_takes_it_all_back(blender, addon):
    bpy = blender
    clips = _mod(addon, "navigation.clips")
    rigs, empty = _walking_scene(bpy, addon)
    objects = rigs + [empty]
    frames = range(FRAMES[0], FRAMES[1] + 1, 7)
    before = _poses(bpy, objects, frames)
    runs = [o.animation_data.action.name for o in objects]
    assert bpy.ops.voiceanim.bake_performance(keep_nla=False) == {'FINISHED'}
    assert _worst(before, _poses(bpy, objects, frames))[0] < MATRIX_TOLERANCE
    for obj in objects:
        assert not _strips(obj, clips)
    assert not any(name in bpy.data.actions for name in runs)   # the run's root actions went
    # nothing is left to play from: Clear Baked Keys clears the run in one step
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}
    for obj in objects:
        assert obj.voice_anim.nav.performance is None
        assert obj.animation_data is None or obj.animation_data.action is None
    assert not [a for a in bpy.data.actions if a.get("voice_anim_performance")]


def test_clear_baked_keys_brings_the_nla_playback_back_then_clears_the_run(blender, addon):
    bpy = blender
    clips = _mod(addon, "navigation.clips")
    rigs, empty = _walking_scene(bpy, addon)
    objects = rigs + [empty]
    frames = range(FRAMES[0], FRAMES[1] + 1, 5)
    before = _poses(bpy, objects, frames)
    runs = {o.name: o.animation_data.action for o in objects}
    fake_users = {o.name: runs[o.name].use_fake_user for o in objects}
    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}      # step 1: the performance
    for obj in objects:
        assert obj.voice_anim.nav.performance is None
        assert obj.animation_data.action == runs[obj.name]
        assert runs[obj.name].use_fake_user == fake_users[obj.name]
    assert all(not t.mute for rig in rigs for t in rig.animation_data.nla_tracks
               if t.name in clips.TRACK_CLIPS)
    assert not [a for a in bpy.data.actions if a.get("voice_anim_performance")]
    assert _worst(before, _poses(bpy, objects, frames))[0] < 1e-6   # the NLA plays as before
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}      # step 2: the run
    for obj in objects:
        assert obj.animation_data is None or obj.animation_data.action is None
        assert not _strips(obj, clips) if obj.animation_data else True


def test_bake_performance_is_undoable(blender, addon):
    """Ctrl+Z: the operator pushes an undo step (REGISTER, UNDO) and undo brings the run back."""
    bpy = blender
    op = bpy.types.VOICEANIM_OT_bake_performance
    assert {'REGISTER', 'UNDO'} <= set(op.bl_options)
    rigs, empty = _walking_scene(bpy, addon)
    run = rigs[0].animation_data.action.name
    # ed.undo polls for a window with a screen: give it the one the bpy module has
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window, screen=window.screen,
                                   area=window.screen.areas[0]):
        bpy.ops.ed.undo_push(message="before Bake Performance")
        assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
        # the step a button's UNDO flag pushes after the operator (a script call pushes none;
        # calling it with undo=True from here crashes the bpy module, which has no real window)
        bpy.ops.ed.undo_push(message="Bake Performance")
        assert bpy.data.objects["Rig 1"].voice_anim.nav.performance is not None
        assert bpy.ops.ed.undo() == {'FINISHED'}
    rig = bpy.data.objects["Rig 1"]
    assert rig.voice_anim.nav.performance is None
    assert rig.animation_data.action.name == run
    assert not [a for a in bpy.data.actions if a.get("voice_anim_performance")]


def test_rebake_and_a_new_run_replace_the_performance(blender, addon):
    bpy = blender
    rigs, empty = _walking_scene(bpy, addon)
    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    assert bpy.ops.voiceanim.bake_performance(use_scene_range=False, frame_start=10,
                                              frame_end=60) == {'FINISHED'}
    performances = [a for a in bpy.data.actions if a.get("voice_anim_performance")]
    assert len(performances) == 3                       # one per character, the old ones gone
    assert tuple(rigs[0].voice_anim.nav.performance.frame_range) == pytest.approx((10, 60))
    # a new run first takes the performance back, and never parks it as "the action before"
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    assert not [a for a in bpy.data.actions if a.get("voice_anim_performance")]
    for obj in rigs + [empty]:
        assert obj.animation_data.action.get("voice_anim_navigation")
        assert obj.voice_anim.nav.previous_action == ""


def test_bad_input_is_refused_and_changes_nothing(blender, addon):
    bpy = blender
    performance = _mod(addon, "navigation.bake_performance")
    clear_objects(bpy)
    idle = make_character(bpy, "Idle", (0.0, 0.0))
    with pytest.raises(RuntimeError, match="no character has a run"):
        bpy.ops.voiceanim.bake_performance()
    with pytest.raises(ValueError, match="Idle has nothing to bake"):
        performance.bake_performance(bpy.context, [idle], 1, 10)
    rigs, empty = _walking_scene(bpy, addon)
    with pytest.raises(ValueError, match="end frame 5 is before start 9"):
        performance.bake_performance(bpy.context, rigs, 9, 5)
    # an NLA feature the evaluation does not reproduce: a clear error naming the strip
    strip = next(s for t in rigs[1].animation_data.nla_tracks for s in t.strips if not t.mute)
    strip.blend_type = 'COMBINE'
    actions = set(bpy.data.actions.keys())
    with pytest.raises(ValueError, match="blends with COMBINE"):
        performance.bake_performance(bpy.context, rigs, 1, 50)
    assert set(bpy.data.actions.keys()) == actions
    assert all(o.voice_anim.nav.performance is None for o in rigs)
    # with a performance baked before, a refused re-bake leaves the old one playing
    strip.blend_type = 'REPLACE'
    performance.bake_performance(bpy.context, rigs, 1, 50)
    first = rigs[0].voice_anim.nav.performance
    strip.blend_type = 'COMBINE'
    with pytest.raises(ValueError):
        performance.bake_performance(bpy.context, rigs, 1, 80)
    assert rigs[0].voice_anim.nav.performance == first and rigs[0].animation_data.action == first
    assert all(t.mute for t in rigs[0].animation_data.nla_tracks)


def test_keep_indices_is_exact_on_lines_and_bounded_on_curves(blender, addon):
    performance = _mod(addon, "navigation.bake_performance")
    line = np.linspace(0.0, 3.0, 50)
    assert list(performance.keep_indices(line, 1e-6)) == [0, 49]
    t = np.arange(200, dtype=float)
    wave = np.sin(t / 9.0) + 0.3 * np.sin(t / 2.3)
    for tolerance in (1e-1, 1e-2, 1e-4):
        kept = performance.keep_indices(wave, tolerance)
        assert kept[0] == 0 and kept[-1] == 199
        assert float(np.abs(np.interp(t, t[kept], wave[kept]) - wave).max()) <= tolerance
    assert len(performance.keep_indices(wave, 1e-1)) < len(performance.keep_indices(wave, 1e-4))


def test_simulate_panel_has_the_button_its_options_and_what_is_baked(blender, addon):
    bpy = blender
    rigs, empty = _walking_scene(bpy, addon)
    log = draw(bpy, bpy.types.VOICEANIM_PT_simulate)
    assert ("operator", "voiceanim.bake_performance") in log
    for name in ("performance_every_frame", "performance_tolerance", "performance_keep_nla"):
        assert ("prop", name) in log
    assert not [e for e in log if e[0] == "label" and e[1].startswith("Baked:")]
    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    log = draw(bpy, bpy.types.VOICEANIM_PT_simulate)
    assert ("label", "Baked: Rig 1, Rig 2, Walker") in log
