"""The sidebar as one workflow, real bpy: Characters, Motion Library, Scene, Voice,
Simulate; clip keywords; Clear Baked Keys; the per-character run report; tooltips everywhere."""
from __future__ import annotations

import importlib
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from tests.support.scene import clear_objects, make_box, make_character, make_target
from tests.support.ui_check import CheckingLayout, draw

# what a UIList instance carries (UI_UL_list.bitflag_filter_item); none exists without a window
UL_SELF = SimpleNamespace(bitflag_filter_item=1 << 30)
WORKFLOW = ["Characters", "Motion Library", "Scene", "Voice", "Simulate", "Export"]


def _mod(addon, name):
    return importlib.import_module(f"{addon}.{name}")


def _sub_panels(bpy):
    panels = [getattr(bpy.types, n) for n in dir(bpy.types) if n.startswith("VOICEANIM_PT_")]
    return [p for p in panels if getattr(p, "bl_parent_id", "") == "VOICEANIM_PT_main"]


def test_sidebar_follows_the_workflow(blender):
    bpy = blender
    subs = sorted(_sub_panels(bpy), key=lambda p: p.bl_order)
    assert [p.bl_label for p in subs] == WORKFLOW
    assert len({p.bl_order for p in subs}) == len(subs)


def _all_properties(rna, seen=None, path=""):
    """(path, property) for every property of a PropertyGroup type, into its pointers."""
    seen = set() if seen is None else seen
    if rna.identifier in seen:
        return
    seen.add(rna.identifier)
    for prop in rna.properties:
        if prop.identifier == "rna_type":
            continue
        yield f"{path}{prop.identifier}", prop
        if prop.type in {'POINTER', 'COLLECTION'} and prop.fixed_type is not None \
                and prop.fixed_type.identifier.startswith(("VoiceAnim", "Nav", "Retarget", "Voice",
                                                           "Rig", "Clip")):
            yield from _all_properties(prop.fixed_type, seen, f"{path}{prop.identifier}.")


def test_every_setting_has_a_tooltip(blender):
    bpy = blender
    for owner in (bpy.types.Scene, bpy.types.Object, bpy.types.Action):
        group = owner.bl_rna.properties["voice_anim"].fixed_type
        for path, prop in _all_properties(group):
            if prop.is_hidden or prop.is_readonly and prop.type not in {'POINTER', 'COLLECTION'}:
                continue
            if prop.type in {'POINTER', 'COLLECTION'} and prop.fixed_type.identifier.startswith(
                    ("VoiceAnim", "Nav", "Retarget", "Voice", "Rig", "Clip")):
                continue   # a sub-group: its own properties are checked
            assert prop.description, f"{owner.__name__}.voice_anim.{path} has no tooltip"


def test_action_settings_are_one_group(blender):
    bpy = blender
    ours = {p.identifier for p in bpy.types.Action.bl_rna.properties if "voice" in p.identifier}
    assert ours == {"voice_anim"}


def _scene_with_characters(bpy, n=3):
    scene = bpy.context.scene
    clear_objects(bpy)
    chars = []
    for i in range(n):
        scene.cursor.location = (-3.0 + 3.0 * i, -4.0, 0.0)
        assert bpy.ops.voiceanim.add_character(name=f"Hero {i + 1}") == {'FINISHED'}
        chars.append(bpy.context.view_layer.objects.active)
    return scene, chars


def test_characters_list_selects_and_shows_clip_and_speed(blender, addon):
    bpy = blender
    scene, chars = _scene_with_characters(bpy)
    nav = scene.voice_anim.nav
    nav.character_index = scene.objects.find("Hero 2")
    assert bpy.context.view_layer.objects.active.name == "Hero 2"
    assert [o.name for o in bpy.context.selected_objects] == ["Hero 2"]
    assert nav.character_index == scene.objects.find("Hero 2")
    assert bpy.ops.voiceanim.select_character(number=3) == {'FINISHED'}
    assert bpy.context.view_layer.objects.active.name == "Hero 3"
    with pytest.raises(RuntimeError, match="no character 9 .the scene has 3"):
        bpy.ops.voiceanim.select_character(number=9)

    ul = bpy.types.VOICEANIM_UL_characters
    flags, order = ul.filter_items(UL_SELF, bpy.context, scene, "objects")
    shown = [scene.objects[i].name for i in range(len(flags)) if flags[i]]
    assert sorted(shown) == ["Hero 1", "Hero 2", "Hero 3"]
    ranks = {scene.objects[i].name: order[i] for i in range(len(flags)) if flags[i]}
    assert sorted(ranks, key=ranks.get) == ["Hero 1", "Hero 2", "Hero 3"]
    chars[0].voice_anim.nav.clip, chars[0].voice_anim.nav.speed = "walk", 1.25
    log = []
    ul.draw_item(None, bpy.context, CheckingLayout(bpy, log), scene, chars[0], 'NONE',
                 nav, "character_index")
    labels = [t for kind, t in log if kind == "label"]
    assert labels == ["1. Hero 1", "walk", "1.25 m/s"]
    # rows use the ranks filter_items computed; drawn without it, a row still finds its number
    import sys
    sys.modules[ul.__module__]._RANKS.clear()
    log.clear()
    ul.draw_item(None, bpy.context, CheckingLayout(bpy, log), scene, chars[2], 'NONE',
                 nav, "character_index")
    assert [t for kind, t in log if kind == "label"][0] == "3. Hero 3"


def test_every_panel_draws_real_properties(blender, addon, mocap):
    bpy = blender
    scene, chars = _scene_with_characters(bpy, 2)
    make_target(bpy, "Target", (2.0, 2.0))
    make_box(bpy, "Crate", (0.0, 0.0), (1.0, 1.0))
    bpy.ops.voiceanim.import_bvh(filepath=str(mocap / "cmu" / "09_01.bvh"))
    scene.frame_start, scene.frame_end = 1, 20
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    panels = [getattr(bpy.types, n) for n in dir(bpy.types) if n.startswith("VOICEANIM_PT_")]
    for panel in panels:
        for active in (None, chars[0], bpy.data.objects["Target"]):
            bpy.context.view_layer.objects.active = active
            assert draw(bpy, panel), panel.__name__
    bpy.context.view_layer.objects.active = chars[0]
    log = draw(bpy, bpy.types.VOICEANIM_PT_simulate)
    assert ("operator", "voiceanim.simulate") in log and ("operator", "voiceanim.bake_simulation") \
        in log and ("operator", "voiceanim.clear_baked") in log
    labels = " ".join(t for kind, t in log if kind == "label")
    assert "Hero 1:" in labels and "command(s)" in labels
    log = draw(bpy, bpy.types.VOICEANIM_PT_navigation)
    for name in ("grid_width", "grid_height", "cell_size", "obstacles_collection",
                 "targets_collection", "show_overlay"):
        assert ("prop", name) in log, name
    assert ("label", "Target") in log
    log = draw(bpy, bpy.types.VOICEANIM_PT_retarget)
    assert ("list", "actions") in log and ("operator", "voiceanim.load_library") in log


def test_clip_keywords_edit_and_drive_play_and_grammar(blender, addon, mocap, tmp_path):
    bpy = blender
    scene, chars = _scene_with_characters(bpy, 1)
    src = mocap / "cmu" / "09_01.bvh"
    dance = tmp_path / "Happy Dance.bvh"
    dance.write_bytes(src.read_bytes())
    assert bpy.ops.voiceanim.import_bvh(filepath=str(dance)) == {'FINISHED'}
    assert bpy.ops.voiceanim.import_bvh(filepath=str(src)) == {'FINISHED'}
    happy, numbered = bpy.data.actions["Happy Dance"], bpy.data.actions["09_01"]
    assert happy.voice_anim.keyword == "happy_dance"     # from the file name
    assert numbered.voice_anim.keyword == ""              # "09_01" is no word: the user names it
    numbered.voice_anim.keyword = "  Cheer  Up "
    assert numbered.voice_anim.keyword == "cheer_up"      # normalised as the grammar speaks it

    panel_mod = _mod(addon, "panels.motion_library")
    ul = bpy.types.VOICEANIM_UL_clips
    flags, _ = ul.filter_items(UL_SELF, bpy.context, bpy.data, "actions")
    listed = {bpy.data.actions[i].name for i in range(len(flags)) if flags[i]}
    assert {"Happy Dance", "09_01"} <= listed
    assert all(panel_mod.is_clip(bpy.data.actions[n]) for n in listed)

    voice = _mod(addon, "operators.voice.listening")
    names, clips = voice.runtime_vocabulary(scene)
    assert "cheer_up" in clips and "happy_dance" in clips and "walk" in clips
    assert "09_01" not in clips

    clips_mod = _mod(addon, "operators.navigation.clips")
    assert clips_mod._find_clip_source("cheer_up") == numbered


def test_load_library_adds_every_builtin_clip_with_its_keyword(blender, addon):
    bpy = blender
    scene, chars = _scene_with_characters(bpy, 1)
    library = _mod(addon, "voice_anim.motion.library")
    assert bpy.ops.voiceanim.load_library() == {'FINISHED'}
    words = {a.voice_anim.keyword for a in bpy.data.actions if a.get("voice_anim_library")}
    assert words == set(library.keywords())
    assert bpy.ops.voiceanim.load_library() == {'FINISHED'}   # again: reuses, never doubles
    assert sum(1 for a in bpy.data.actions if a.get("voice_anim_library")) == len(words)
    bpy.context.view_layer.objects.active = None
    assert not bpy.ops.voiceanim.load_library.poll()


def test_add_target_and_obstacle_use_the_scene_collections(blender, addon):
    bpy = blender
    scene = bpy.context.scene
    scene_io = _mod(addon, "operators.navigation.scene_io")
    mine = bpy.data.collections.new("My Blockers")
    scene.collection.children.link(mine)
    scene.voice_anim.nav.obstacles_collection = mine
    scene.cursor.location = (1.0, 2.0, 0.0)
    assert bpy.ops.voiceanim.add_obstacle(size=0.8) == {'FINISHED'}
    assert bpy.ops.voiceanim.add_target(name="Flag") == {'FINISHED'}
    assert [o.name for o in scene_io.obstacle_objects(scene)] == [o.name for o in mine.objects]
    fp = scene_io.obstacle_footprint(mine.objects[0])
    assert fp.center == pytest.approx((1.0, 2.0)) and fp.size == pytest.approx((0.8, 0.8))
    assert "Flag" in scene_io.gather_targets(scene)
    with pytest.raises(RuntimeError, match="name is empty"):
        bpy.ops.voiceanim.add_target(name="  ")


def test_run_report_and_clear_baked_keys(blender, addon):
    bpy = blender
    queue = _mod(addon, "operators.command_queue")
    scene = bpy.context.scene
    clear_objects(bpy)
    make_target(bpy, "Target", (4.0, 0.0))
    make_box(bpy, "Crate", (0.0, 2.5), (1.0, 1.0))
    a = make_character(bpy, "A", (-4.0, 0.0))
    b = make_character(bpy, "B", (-4.0, 2.0))
    before = bpy.data.actions.new("B hand keys")
    b.animation_data_create().action = before
    b.keyframe_insert("location", frame=1)
    scene.frame_start, scene.frame_end = 1, 200
    queue.push_command(scene, {"action": "select", "character": 1}, frame=1)
    queue.push_command(scene, {"action": "go_to", "target": "target"}, frame=1)
    queue.push_command(scene, {"action": "select", "character": 2}, frame=30)
    queue.push_command(scene, {"action": "add_obstacle"}, frame=30)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}

    report = json.loads(scene.voice_anim.nav.run_report)
    assert [r["name"] for r in report] == ["A", "B"]
    ra, rb = report
    assert ra["arrivals"] and ra["arrivals"][0][1] == "target"
    assert 60 < ra["arrivals"][0][0] < 200
    assert ra["path_length"] == pytest.approx(8.0, abs=1.0)
    assert [c["command"]["action"] for c in ra["commands"]] == ["select", "go_to"]
    assert [c["command"]["action"] for c in rb["commands"]] == ["select", "add_obstacle"]
    assert ra["closest_character_name"] == "B" and ra["closest_character"] >= 0.7 - 1e-6
    assert ra["closest_obstacle"] >= scene.voice_anim.nav.radius - 0.05
    # B stands still: the crate 2.5 m away was the closest, or the cube spawned in front of it
    assert rb["closest_obstacle_name"] in {"Crate"} | {o.name for o in bpy.data.objects
                                                       if o.voice_anim.nav.spawned_by_command}

    spawned = [o for o in bpy.data.objects if o.voice_anim.nav.spawned_by_command]
    assert len(spawned) == 1
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}
    assert a.animation_data.action is None and not list(a.animation_data.nla_tracks)
    assert b.animation_data.action == before          # the hand keys are back
    assert not any(o.voice_anim.nav.spawned_by_command for o in bpy.data.objects)
    assert not any(x.get("voice_anim_navigation") for x in bpy.data.actions)
    assert scene.voice_anim.nav.run_report == ""
    assert "Crate" in bpy.data.objects                  # the user's obstacle stays


def test_report_core_box_distance_and_arrivals():
    from voice_anim.navigation.report import CharacterTrack, ObstacleSpan, box_distance, run_report
    rng = np.random.default_rng(3)
    pts = rng.uniform(-3, 3, size=(400, 2))
    center, size, angle = (0.5, -0.2), (2.0, 1.0), 0.6
    got = box_distance(pts, center, size, angle)
    # brute force: distance to a dense sampling of the boundary, sign from inside test
    c, s = math.cos(angle), math.sin(angle)
    t = np.linspace(-0.5, 0.5, 2001)
    edges = np.concatenate([np.column_stack([t * size[0], np.full_like(t, sy * size[1] / 2)])
                            for sy in (-1, 1)] +
                           [np.column_stack([np.full_like(t, sx * size[0] / 2), t * size[1]])
                            for sx in (-1, 1)])
    world = edges @ np.array([[c, s], [-s, c]]) + center
    d = np.min(np.linalg.norm(pts[:, None] - world[None], axis=2), axis=1)
    local = (pts - center) @ np.array([[c, -s], [s, c]])
    inside = (np.abs(local[:, 0]) < size[0] / 2) & (np.abs(local[:, 1]) < size[1] / 2)
    np.testing.assert_allclose(got, np.where(inside, -d, d), atol=2e-3)

    frames = np.arange(1, 11)
    a = CharacterTrack("a", frames, np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)]),
                       ["walking"] * 5 + ["arrived at target"] * 5, [(1, {"action": "walk"})],
                       states=["walking"] * 5 + ["arrived"] * 5)
    b = CharacterTrack("b", frames, np.tile([[0.0, 3.0, 0.0]], (10, 1)), ["idle"] * 10)
    late = ObstacleSpan("late", (9.0, 1.0), (1.0, 1.0), 0.0, first_frame=8)
    gone = ObstacleSpan("gone", (0.0, 1.0), (0.2, 0.2), 0.0, last_frame=0)
    ra, rb = run_report([a, b], [late, gone])
    assert ra.path_length == pytest.approx(9.0) and ra.arrivals == [(6, "target")]
    assert ra.closest_character == pytest.approx(3.0) and ra.closest_character_name == "b"
    assert ra.closest_obstacle == pytest.approx(0.5) and ra.closest_obstacle_name == "late"
    assert rb.arrivals == [] and rb.path_length == 0.0 and rb.final_status == "idle"
    assert ra.lines()[0] == "a: path 9.0 m, arrived target at frame 6 (now: arrived at target)"
    assert ra.lines()[1:] == ["    commands: 1: walk",
                              "    closest: 3.00 m from b, 0.50 m from obstacle late"]
    assert json.loads(json.dumps(ra.to_dict()))["commands"] == [{"frame": 1,
                                                                 "command": {"action": "walk"}}]


# -- the sidebar's text fits (issue 17) --------------------------------------------------------
def test_wrap_and_columns_follow_the_measured_width(addon):
    text = _mod(addon, "panels.text")
    measure = lambda s: 6.0 * len(s)   # noqa: E731 - a fixed-pitch font, 6 px a character
    lines = text.wrap_text("pocketsphinx is not installed: pick the vosk engine", 120, measure)
    assert all(measure(line) <= 120 for line in lines) and len(lines) == 3
    assert " ".join(lines) == "pocketsphinx is not installed: pick the vosk engine"
    long_word = text.wrap_text("Trunk_Upper_Left_Shoulder", 60, measure)
    assert "".join(long_word) == "Trunk_Upper_Left_Shoulder"
    assert all(measure(line) <= 60 for line in long_word)
    assert text.wrap_text("", 50, measure) == [""]
    # wider: fewer lines (the width decides, not a character count)
    assert len(text.wrap_text("a b c d e f g h", 200, measure)) == 1
    # optional cells give way, last first; the rest share the width in proportion
    assert text.column_widths([50, 30, 40], [False, True, True], 200) == [
        pytest.approx(200 * 50 / 120), pytest.approx(200 * 30 / 120), pytest.approx(200 * 40 / 120)]
    widths = text.column_widths([50, 30, 40], [False, True, True], 90)
    assert widths[2] is None and widths[1] is not None and sum(w for w in widths if w) <= 90
    assert text.column_widths([50, 30, 40], [False, True, True], 40)[1:] == [None, None]


def _draw_everything(bpy, addon):
    """Every sub-panel and every list row drawn once into a CheckingLayout."""
    scene = bpy.context.scene
    panels = [getattr(bpy.types, n) for n in dir(bpy.types) if n.startswith("VOICEANIM_PT_")]
    for active in (None, *_mod(addon, "operators.navigation.scene_io").characters(scene)[:1]):
        bpy.context.view_layer.objects.active = active
        for panel in panels:
            draw(bpy, panel)
    settings = scene.voice_anim
    chars = _mod(addon, "operators.navigation.scene_io").characters(scene)
    for ul, data, prop in ((bpy.types.VOICEANIM_UL_characters, scene, "objects"),
                           (bpy.types.VOICEANIM_UL_clips, bpy.data, "actions")):
        ul.filter_items(UL_SELF, bpy.context, data, prop)   # as Blender does before the rows
    rows = [(bpy.types.VOICEANIM_UL_characters, scene, o) for o in chars] + \
        [(bpy.types.VOICEANIM_UL_clips, bpy.data, a) for a in bpy.data.actions
         if _mod(addon, "panels.motion_library").is_clip(a)] + \
        [(bpy.types.VOICEANIM_UL_mapping, settings.retarget, r)
         for r in settings.retarget.mapping_items] + \
        [(bpy.types.VOICEANIM_UL_voice_history, settings.voice, h) for h in settings.voice.history]
    for ul, data, item in rows:
        ul.draw_item(None, bpy.context, CheckingLayout(bpy, []), data, item, 'NONE', data, "x", 0)


def test_every_text_fits_at_the_default_width_and_at_1_5x(blender, addon, mocap, monkeypatch):
    bpy = blender
    text = _mod(addon, "panels.text")
    scene, chars = _scene_with_characters(bpy, 3)
    make_target(bpy, "Target", (2.0, 2.0))
    scene.voice_anim.retarget.source_file = str(mocap / "cmu" / "09_01.bvh")
    assert bpy.ops.voiceanim.mapping_auto() == {'FINISHED'}
    bpy.ops.voiceanim.import_bvh(filepath=str(mocap / "cmu" / "09_01.bvh"))
    for typed in ("select all", "go to the target", "walk"):
        bpy.ops.voiceanim.send_text_command(text=typed)
    scene.voice_anim.voice.status = ("pocketsphinx is not installed: pick the Vosk engine in the "
                                     "add-on preferences, or install the extension's wheels")
    scene.frame_start, scene.frame_end = 1, 10
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    for scale in (1.0, 1.5):
        monkeypatch.setattr(text, "ui_scale", lambda context, s=scale: s)
        text.start_recording()
        _draw_everything(bpy, addon)
        records = text.stop_recording()
        kinds = {r["kind"] for r in records}
        assert {"label", "cell", "field", "button", "split label"} <= kinds, kinds
        assert len(records) > 60
        wide = [r for r in records if r["measured"] > r["available"]]
        assert not wide, f"{scale}x: {wide[:5]}"
    # the problem text wraps into lines (the old 48-character wrap overflowed the box)
    text.start_recording()
    draw(bpy, bpy.types.VOICEANIM_PT_voice)
    status = [r["text"] for r in text.stop_recording() if r["panel"] == "Voice"
              and r["text"].split()[0] in {"pocketsphinx", "add-on", "in", "or", "engine"}]
    assert status and max(len(s) for s in status) < 60


def test_fields_show_the_values_in_effect(blender, addon, mocap):
    bpy = blender
    scene, chars = _scene_with_characters(bpy, 1)
    # a character made by Add Voice Anim Character navigates: its flag shows it
    assert chars[0].voice_anim.nav.is_character
    # the empty collection fields say which collection is used instead
    assert bpy.ops.voiceanim.add_obstacle(size=0.5) == {'FINISHED'}
    labels = [t for kind, t in draw(bpy, bpy.types.VOICEANIM_PT_navigation) if kind == "label"]
    assert "Using \u201cVoice Anim Obstacles\u201d" in labels
    assert any(t.startswith("Using \u201cVoice Anim Targets\u201d") for t in labels)
    # Auto Map on a CMU file: the preset menu shows the convention it recognised
    settings = scene.voice_anim.retarget
    settings.source_file = str(mocap / "cmu" / "09_01.bvh")
    assert bpy.ops.voiceanim.mapping_auto() == {'FINISHED'}
    assert settings.mapping_preset_used == "cmu" and settings.preset == "cmu"
    # a clip with no keyword: a hint in the field instead of a bare "?"
    assert bpy.ops.voiceanim.import_bvh(filepath=str(mocap / "cmu" / "09_01.bvh")) == {'FINISHED'}
    log = []
    bpy.types.VOICEANIM_UL_clips.draw_item(None, bpy.context, CheckingLayout(bpy, log), bpy.data,
                                           bpy.data.actions["09_01"], 'NONE', settings, "x", 0)
    assert ("label", "09_01") in log and ("prop", "keyword") in log


def test_history_says_what_a_command_replaces(blender, addon):
    bpy = blender
    scene, chars = _scene_with_characters(bpy, 1)
    scene.voice_anim.commands.items.clear()
    for typed in ("select all", "go to the target", "turn left", "walk"):
        assert bpy.ops.voiceanim.send_text_command(text=typed) == {'FINISHED'}
    history = scene.voice_anim.voice.history
    assert history[0].text == "walk" and history[0].note == "replaces go to the target"
    assert history[1].note == "" and history[2].note == ""     # turn adds; go_to after select
    detail = _mod(addon, "panels.voice").history_detail(history[0])
    assert detail == "\u201cwalk\u201d: walk; replaces go to the target"


def test_clear_baked_keys_removes_the_clips_the_bake_loaded(blender, addon):
    bpy = blender
    queue = _mod(addon, "operators.command_queue")
    scene, chars = _scene_with_characters(bpy, 1)
    for a in list(bpy.data.actions):
        bpy.data.actions.remove(a)
    make_target(bpy, "Target", (3.0, -4.0))
    scene.frame_start, scene.frame_end = 1, 40
    queue.push_command(scene, {"action": "go_to", "target": "target"}, frame=1)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    made = [a.name for a in bpy.data.actions if a.get("voice_anim_made_by_run")]
    assert any(bpy.data.actions[n].get("voice_anim_library") for n in made), made
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}
    assert not [a.name for a in bpy.data.actions if a.get("voice_anim_made_by_run")]
    assert not [a.name for a in bpy.data.actions if a.get("voice_anim_library")]
    # clips loaded by the user (Load Built-in Clips) before a run stay
    bpy.context.view_layer.objects.active = chars[0]
    assert bpy.ops.voiceanim.load_library() == {'FINISHED'}
    loaded = {a.name for a in bpy.data.actions if a.get("voice_anim_library")}
    queue.push_command(scene, {"action": "go_to", "target": "target"}, frame=1)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    assert bpy.ops.voiceanim.clear_baked() == {'FINISHED'}
    assert {a.name for a in bpy.data.actions if a.get("voice_anim_library")} == loaded


def test_a_greyed_retarget_button_says_why(blender, addon):
    bpy = blender
    _scene_with_characters(bpy, 1)      # only a Voice Anim character is selected
    assert not bpy.ops.voiceanim.retarget_armature.poll()
    with pytest.raises(RuntimeError, match="Select the armature to read"):
        bpy.ops.voiceanim.retarget_armature()
