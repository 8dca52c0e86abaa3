"""Export Performance, checked by re-import, real bpy: every character's baked performance is
written as FBX, glTF (.glb) and BVH, each file is read back with Blender's own importers
(``import_scene.fbx``, ``import_scene.gltf``, ``import_anim.bvh``) into an empty scene, and
compared frame by frame with the original in its scene:

* the root path (the Hip's head in the world; an empty's location) within 1 mm;
* every bone's direction within 0.5 degrees (a bone's Y axis; the importers may give bones
  other rest axes, so the original direction is carried into the imported bone's rest frame);
* the same frame range and frame rate (the FBX and BVH importers set the scene's rate from the
  file; glTF keeps seconds, so the sampler times are checked);
* every .glb passes the Khronos glTF validator (npm ``gltf-validator``, installed by ``./run``
  into ``.venv/node``) with zero errors.

The comparison itself is checked too: files made wrong on purpose (root motion dropped, an axis
flipped, the scale changed) and perturbed samples must fail it. Bad input: nothing baked, an
unwritable folder, an existing file, an empty as a character, the user's scene unchanged.
"""
from __future__ import annotations

import importlib
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from tests.support.gltf import glb_animation_times, glb_json, validate_glb
from tests.support.scene import make_character, walking_run
from tests.support.ui_check import draw
from voice_anim.motion.rig import RIG

ROOT_TOLERANCE_MM = 1.0
DIRECTION_TOLERANCE_DEG = 0.5
FPS = 30


def _mod(addon, name):
    return importlib.import_module(f"{addon}.operators.{name}")


# --------------------------------------------------------------------------- a keyed performance
def _key_performance(bpy, addon, obj, frames):
    """A performance keyed by hand: the object walks a curve up a slope while turning (root
    motion), the rig swings its limbs and the Hip bobs (pose keys), one action as Bake
    Performance makes it (object channels + pose channels, every frame, linear)."""
    keys = _mod(addon, "keys")
    t = (frames - frames[0]) / FPS
    action = keys.new_action(f"{obj.name} Performance", slot_name=obj.name)
    x0, y0 = obj.location.x, obj.location.y
    loc = np.stack([x0 + 2.0 * np.sin(0.6 * t), y0 + 1.3 * t, 0.15 * t], axis=1)
    heading = np.stack([np.zeros_like(t), np.zeros_like(t), 0.4 + 0.9 * t], axis=1)
    keys.write_fcurves(action, "location", 3, frames, loc, group="Object Transforms")
    keys.write_fcurves(action, "rotation_euler", 3, frames, heading, group="Object Transforms")
    if obj.type == 'ARMATURE':
        for k, joint in enumerate(RIG.joints):
            # the free axes swing inside the joint's limits (as retargeted clips do: the Limit
            # Rotation constraints then change nothing, and BVH reads the curves as they are)
            e = np.zeros((len(t), 3))
            for a, axis in enumerate(joint.dof):
                lo, hi = joint.limits.get(axis, (-60.0, 60.0))
                swing = np.sin((1.3 + 0.4 * a) * t + 0.7 * k + a)
                e[:, "XYZ".index(axis)] = np.radians((lo + hi) / 2 + 0.35 * (hi - lo) / 2 * swing)
            keys.write_fcurves(action, f'pose.bones["{joint.name}"].rotation_euler', 3, frames, e,
                               group=joint.name)
        bob = np.stack([0.02 * np.sin(4.0 * t), 0.03 * np.sin(4.0 * t + 1.0), 0.01 * np.cos(2.0 * t)], axis=1)
        keys.write_fcurves(action, 'pose.bones["Hip"].location', 3, frames, bob, group="Hip")
    keys.assign_action(obj, action)
    obj.voice_anim.nav.performance = action
    return action


def _keyed_scene(bpy, addon, first=1, last=40):
    """Two rig characters and an empty, each with a keyed performance over first..last."""
    frames = np.arange(first, last + 1, dtype=float)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.frame_start, scene.frame_end = int(frames[0]), int(frames[-1])
    chars = []
    for name, at in (("Ann", (-2.0, -3.0, 0.0)), ("Bob Two", (1.5, -2.0, 0.0))):
        scene.cursor.location = at
        assert bpy.ops.voiceanim.add_character(name=name) == {'FINISHED'}
        chars.append(bpy.context.view_layer.objects.active)
    chars.append(make_character(bpy, "Walker", (3.0, 1.0)))
    for obj in chars:
        _key_performance(bpy, addon, obj, frames)
    return chars


# --------------------------------------------------------------------------- sampling
def _unit_columns(m):
    return m / np.linalg.norm(m, axis=-2, keepdims=True)


def _sample(bpy, scene, obj, frames) -> dict:
    """World joint positions (F, 3) and rotations (F, 3, 3) of every bone of ``obj`` (an
    empty: of the object itself), its rest rotations, on ``frames`` (Blender's evaluation)."""
    names = [b.name for b in obj.pose.bones] if obj.type == 'ARMATURE' else [obj.name]
    pos = {n: np.empty((len(frames), 3)) for n in names}
    rot = {n: np.empty((len(frames), 3, 3)) for n in names}
    for k, f in enumerate(frames):
        scene.frame_set(int(f))
        world = np.array(obj.matrix_world)
        for n in names:
            m = world @ np.array(obj.pose.bones[n].matrix) if obj.type == 'ARMATURE' else world
            pos[n][k] = m[:3, 3]
            rot[n][k] = _unit_columns(m[:3, :3])
    rest = {}
    for n in names:
        local = np.array(obj.data.bones[n].matrix_local) if obj.type == 'ARMATURE' else np.eye(4)
        rest[n] = local
    # an armature rests where its object is; an empty's own motion is what is compared
    world_rest = np.array(obj.matrix_world) if obj.type == 'ARMATURE' else np.eye(4)
    return {"names": names, "pos": pos, "rot": rot, "rest": rest, "world_rest": world_rest}


def _root_name(sample) -> str:
    return "Hip" if "Hip" in sample["pos"] else sample["names"][0]


def compare(original: dict, imported: dict, exported_rest=None) -> dict:
    """Max root path error (mm), max bone direction error (degrees) and max joint position
    error (mm) of ``imported`` against ``original`` over the bones they share.

    Rest frames: the original's bones rest in its armature space (what the export copy at the
    origin wrote); ``imported`` rests where its importer put it. A bone's Y axis is carried into
    the imported bone's rest frame once (``v = R_imp_rest^T R_orig_rest y``), then compared on
    every frame (``R_orig(f) y`` against ``R_imp(f) v``)."""
    root = _root_name(original)
    imported_root = root if root in imported["pos"] else imported["names"][0]
    root_err = np.linalg.norm(original["pos"][root] - imported["pos"][imported_root], axis=1).max()
    shared = [n for n in original["names"] if n in imported["pos"]] or [root]
    dir_err, pos_err = 0.0, 0.0
    for n in shared:
        m = imported_root if n not in imported["pos"] else n
        r_orig = _unit_columns((exported_rest if exported_rest is not None else np.eye(4))[:3, :3]
                               @ original["rest"][n][:3, :3])
        r_imp = _unit_columns((imported["world_rest"] @ imported["rest"][m])[:3, :3])
        v = r_imp.T @ r_orig[:, 1]
        d_orig = original["rot"][n][:, :, 1]
        d_imp = imported["rot"][m] @ v
        # atan2(|a x b|, a . b): exact near 0 degrees, where arccos loses half the digits
        angle = np.arctan2(np.linalg.norm(np.cross(d_orig, d_imp), axis=1), np.einsum("fi,fi->f", d_orig, d_imp))
        dir_err = max(dir_err, float(np.degrees(angle).max()))
        pos_err = max(pos_err, float(np.linalg.norm(original["pos"][n] - imported["pos"][m], axis=1).max()))
    return {"root_mm": 1000 * float(root_err), "direction_deg": dir_err, "joint_mm": 1000 * pos_err}


def within_tolerance(errors: dict) -> bool:
    return errors["root_mm"] <= ROOT_TOLERANCE_MM and errors["direction_deg"] <= DIRECTION_TOLERANCE_DEG


# --------------------------------------------------------------------------- import
IMPORTERS = {
    # FBX: read as the engines read it, -Z forward and Y up whatever the file's header says (Blender's
    # importer would otherwise follow the header, and a file with other axes would look right).
    # Key times are frame / fps (Blender's exporter); the importer adds anim_offset (1 by default).
    "FBX": lambda bpy, path, start: bpy.ops.import_scene.fbx(
        filepath=str(path), anim_offset=0.0, use_manual_orientation=True, axis_forward='-Z', axis_up='Y'),
    "GLB": lambda bpy, path, start: bpy.ops.import_scene.gltf(filepath=str(path)),
    "BVH": lambda bpy, path, start: bpy.ops.import_anim.bvh(filepath=str(path), frame_start=start,
                                                            update_scene_fps=True),
}


def _reimport(bpy, path: Path, fmt: str, start: int, fps: float, name: str) -> dict:
    """Import ``path`` into a new empty scene (frame rate ``fps``, which the FBX and BVH
    importers replace by the file's), sample the imported character and remove the scene."""
    window = bpy.context.window
    before = window.scene
    scene = bpy.data.scenes.new(f"Import {path.name}")
    scene.render.fps, scene.render.fps_base = int(fps), 1.0
    window.scene = scene
    try:
        assert IMPORTERS[fmt](bpy, path, start) == {'FINISHED'}
        armatures = [o for o in scene.objects if o.type == 'ARMATURE']
        candidates = armatures or [o for o in scene.objects if o.type == 'EMPTY']
        assert len(candidates) == 1, [o.name for o in scene.objects]
        obj = candidates[0]
        action = obj.animation_data.action if obj.animation_data else None
        assert action is not None, f"{path.name}: imported without animation"
        lo, hi = (int(round(v)) for v in action.frame_range)
        frames = np.arange(lo, hi + 1, dtype=float)
        sample = _sample(bpy, scene, obj, frames)
        sample.update(frame_range=(lo, hi), fps=scene.render.fps / scene.render.fps_base,
                      object_name=obj.name)
        return sample
    finally:
        window.scene = before
        for obj in list(scene.objects):
            bpy.data.objects.remove(obj)
        bpy.data.scenes.remove(scene)


# --------------------------------------------------------------------------- the checks
def _export_and_compare(bpy, addon, chars, tmp_path, fmt, root_bone=False, options=None) -> dict:
    """Export ``chars`` as ``fmt``, re-import each file, compare; ``{name: (errors, sample)}``."""
    export = _mod(addon, "export.performance")
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    originals = {}
    for obj in chars:
        lo, hi = (int(round(v)) for v in obj.voice_anim.nav.performance.frame_range)
        frames = np.arange(lo, hi + 1, dtype=float)
        originals[obj.name] = (_sample(bpy, scene, obj, frames), frames)
    out = tmp_path / f"{fmt.lower()}{'_root' if root_bone else ''}"
    if options is None:
        paths = export.export_performance(bpy.context, chars, out, fmt, root_bone=root_bone)
    else:   # a writer with other exporter settings (the checks of the check)
        formats = _mod(addon, "export.formats")
        out.mkdir(parents=True)
        paths = []
        for obj in chars:
            path = out / f"{export.file_name(obj)}{formats.FORMATS[fmt][0]}"
            formats.FORMATS[fmt][1](bpy.context, obj, obj.voice_anim.nav.performance, path, root_bone,
                                    options=options)
            paths.append(path)
    assert [p.name for p in paths] == [f"{export.file_name(o)}.{fmt.lower()}" for o in chars]
    results = {}
    for obj, path in zip(chars, paths, strict=True):
        original, frames = originals[obj.name]
        imported = _reimport(bpy, path, fmt, int(frames[0]), fps, obj.name)
        assert imported["frame_range"] == (int(frames[0]), int(frames[-1])), (path.name, imported["frame_range"])
        # BVH: "Frame Time: 0.0333333" (7 decimals) is 30.00003 fps
        assert imported["fps"] == pytest.approx(fps, rel=1e-5), path.name
        results[obj.name] = (compare(original, imported), imported, path)
    return results


def _report(label, results):
    for name, (errors, _, _) in results.items():
        print(f"[reimport] {label:12s} {name:10s} root {errors['root_mm']:.4f} mm, direction "
              f"{errors['direction_deg']:.4f} deg, joints {errors['joint_mm']:.4f} mm")


@pytest.mark.parametrize("fmt, root_bone", [("FBX", False), ("FBX", True), ("GLB", False), ("GLB", True),
                                            ("BVH", False)])
def test_keyed_performance_survives_the_round_trip(blender, addon, tmp_path, fmt, root_bone):
    bpy = blender
    _round_trip(bpy, addon, _keyed_scene(bpy, addon), tmp_path, fmt, root_bone, "")


def _round_trip(bpy, addon, chars, tmp_path, fmt, root_bone, label) -> dict:
    """Export ``chars``, import each file, and check it: within tolerance of the original, and a
    .glb valid with one animation, an .fbx with one take, both named after the character."""
    results = _export_and_compare(bpy, addon, chars, tmp_path, fmt, root_bone)
    _report(f"{label}{fmt}{'+root' if root_bone else ''}", results)
    for name, (errors, _, path) in results.items():
        assert within_tolerance(errors), (name, errors)
        if fmt == "GLB":
            _check_glb(path, name, bpy.context.scene)
        if fmt == "FBX":
            _check_fbx_take(bpy, path, name)
    return results


def _check_glb(path: Path, name: str, scene) -> None:
    """Zero validator errors; one animation, named after the character, sampled on every frame
    of the range at the scene's rate (glTF keeps seconds: time = frame / fps)."""
    issues = validate_glb(path)
    assert issues["numErrors"] == 0, [m for m in issues["messages"] if m["severity"] == 0][:5]
    assert issues["numWarnings"] == 0, [m for m in issues["messages"] if m["severity"] == 1][:5]
    fps = scene.render.fps / scene.render.fps_base
    [(anim, count, first, last)] = glb_animation_times(path)
    assert anim == name
    assert count == scene.frame_end - scene.frame_start + 1
    assert first == pytest.approx(scene.frame_start / fps, abs=1e-5)
    assert last == pytest.approx(scene.frame_end / fps, abs=1e-5)


def _check_fbx_take(bpy, path: Path, name: str) -> None:
    """One take (FBX AnimStack), named after the character."""
    stacks = re.findall(rb"([^\x00-\x1f]+)\x00\x01AnimStack", path.read_bytes())   # "name\0\1Class"
    assert stacks == [name.encode()], stacks


# --------------------------------------------------------------------------- a baked run
def _baked_run(bpy, addon, frames=(1, 80)):
    """A small demo-like scene: two rigs and an empty walk to a target (one runs, one stops and
    waves), baked by Bake Performance (every frame for the rigs' Euler channels)."""
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = FPS, 1.0
    commands = [(20, {"action": "select", "character": 1}), (20, {"action": "run"}),
                (35, {"action": "select", "character": 2}), (35, {"action": "stop"}),
                (45, {"action": "play", "clip": "wave"})]
    rigs, empty = walking_run(bpy, _mod(addon, "command_queue"), frames, commands)
    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    chars = [*rigs, empty]
    assert all(o.voice_anim.nav.performance is not None for o in chars)
    return chars


@pytest.mark.parametrize("fmt, root_bone", [("FBX", False), ("FBX", True), ("GLB", False), ("GLB", True),
                                            ("BVH", False)])
def test_baked_run_survives_the_round_trip(blender, addon, tmp_path, fmt, root_bone):
    """The issue's check: a baked run, exported, imported by Blender, compared frame by frame."""
    bpy = blender
    results = _round_trip(bpy, addon, _baked_run(bpy, addon), tmp_path, fmt, root_bone, "baked ")
    if fmt == "BVH":
        assert results["Walker"][1]["names"] == ["Walker"]    # an empty: a BVH of one joint
    travelled = {n: np.linalg.norm(np.diff(r[1]["pos"][_root_name(r[1])], axis=0), axis=1).sum()
                 for n, r in results.items()}
    assert min(travelled.values()) > 2.0, travelled   # the imported roots really travel


# --------------------------------------------------------------------------- the check's checks
def test_files_made_wrong_fail_the_comparison(blender, addon, tmp_path, monkeypatch):
    """Root motion dropped, an axis flipped, the scale changed: each file fails the check."""
    bpy = blender
    ann = _keyed_scene(bpy, addon)[:1]
    scene_copy = _mod(addon, "export.scene_copy")
    wrong = {
        "FBX forward +Z": ("FBX", {"axis_forward": 'Z'}),
        "FBX scale 0.5": ("FBX", {"global_scale": 0.5}),
        "glTF Z-up": ("GLB", {"export_yup": False}),
    }
    for label, (fmt, options) in wrong.items():
        [(errors, _, _)] = _export_and_compare(bpy, addon, ann, tmp_path / label.replace(" ", "_"), fmt,
                                               options=options).values()
        assert not within_tolerance(errors), (label, errors)
    still = scene_copy.object_matrices
    monkeypatch.setattr(scene_copy, "object_matrices",   # the object's motion lost on the way
                        lambda obj, action, frames: np.repeat(still(obj, action, frames)[:1], len(frames), 0))
    for fmt in ("FBX", "GLB"):
        [(errors, _, _)] = _export_and_compare(bpy, addon, ann, tmp_path / f"still_{fmt}", fmt,
                                               options={}).values()
        assert not within_tolerance(errors), (fmt, errors)
        assert errors["root_mm"] > 1000


def _perturbed(sample, change):
    out = dict(sample, pos={n: p.copy() for n, p in sample["pos"].items()},
               rot={n: r.copy() for n, r in sample["rot"].items()})
    change(out)
    return out


def test_the_comparison_sees_a_lost_root_motion_a_flipped_axis_and_a_scale(blender, addon, tmp_path):
    bpy = blender
    ann = _keyed_scene(bpy, addon)[:1]
    [(errors, imported, _)] = _export_and_compare(bpy, addon, ann, tmp_path, "GLB").values()
    assert within_tolerance(errors)
    frames = np.arange(1, 41, dtype=float)
    original = _sample(bpy, bpy.context.scene, ann[0], frames)
    flip = np.diag([-1.0, 1.0, 1.0])

    def no_root_motion(s):
        travel = s["pos"]["Hip"] - s["pos"]["Hip"][:1]
        for p in s["pos"].values():
            p -= travel

    def mirrored(s):
        for n in s["pos"]:
            s["pos"][n] = s["pos"][n] @ flip
            s["rot"][n] = flip @ s["rot"][n] @ flip

    def scaled(s):
        for p in s["pos"].values():
            p *= 1.001

    def tilted(s):   # one degree about X, about the root's start
        c, si = math.cos(math.radians(1.0)), math.sin(math.radians(1.0))
        r = np.array([[1, 0, 0], [0, c, -si], [0, si, c]])
        o = s["pos"]["Hip"][0].copy()
        for n in s["pos"]:
            s["pos"][n] = (s["pos"][n] - o) @ r.T + o
            s["rot"][n] = r @ s["rot"][n]

    for change in (no_root_motion, mirrored, scaled, tilted):
        errors = compare(original, _perturbed(imported, change))
        assert not within_tolerance(errors), (change.__name__, errors)


# --------------------------------------------------------------------------- bad input
def _state(bpy) -> dict:
    """What an export must leave as it was: names, animation, transforms, selection, scenes."""
    scene = bpy.context.scene
    objects = {}
    for obj in bpy.data.objects:
        ad = obj.animation_data
        objects[obj.name] = (obj.type, tuple(map(tuple, obj.matrix_world)), obj.select_get(), obj.hide_get(),
                             ad.action.name if ad and ad.action else None,
                             [(t.name, t.mute) for t in ad.nla_tracks] if ad else [],
                             obj.rotation_mode, obj.parent.name if obj.parent else None,
                             [(b.name, b.rotation_mode) for b in obj.pose.bones] if obj.pose else [],
                             obj.data.name if obj.data else None)
    return {"objects": objects, "scenes": sorted(s.name for s in bpy.data.scenes),
            "actions": sorted(a.name for a in bpy.data.actions),
            "armatures": sorted((a.name, len(a.bones)) for a in bpy.data.armatures),
            "meshes": sorted(m.name for m in bpy.data.meshes),
            "window_scene": bpy.context.window.scene.name, "frame": scene.frame_current,
            "active": bpy.context.view_layer.objects.active.name
            if bpy.context.view_layer.objects.active else None}


def test_exports_leave_the_scene_as_it_was(blender, addon, tmp_path):
    bpy = blender
    export = _mod(addon, "export.performance")
    chars = _keyed_scene(bpy, addon)
    bpy.data.scenes.new("Ann")          # a scene and an action holding a character's name
    bpy.data.actions.new("Bob Two")
    bpy.context.scene.frame_set(17)
    chars[1].select_set(True)
    chars[0].hide_set(True)             # hidden in the viewport: exported all the same
    before = _state(bpy)
    for fmt in ("FBX", "GLB", "BVH"):
        for root_bone in (False, True):
            export.export_performance(bpy.context, chars, tmp_path / f"{fmt}{root_bone}", fmt,
                                      root_bone=root_bone)
    assert _state(bpy) == before
    doc = glb_json(tmp_path / "GLBFalse" / "Ann.glb")
    assert doc["skins"] and {"Ann", "Ann Body", "Hip"} <= {n.get("name") for n in doc["nodes"]}
    assert bpy.ops.voiceanim.export_performance(directory=str(tmp_path / "op"), fmt='GLB',
                                                scope='SCENE') == {'FINISHED'}
    assert sorted(p.name for p in (tmp_path / "op").iterdir()) == ["Ann.glb", "Bob Two.glb", "Walker.glb"]
    assert _state(bpy) == before


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


def test_nothing_baked_is_refused_naming_the_character(blender, addon, tmp_path):
    bpy = blender
    export = _mod(addon, "export.performance")
    chars = _keyed_scene(bpy, addon)
    chars[1].voice_anim.nav.performance = None
    out = tmp_path / "new" / "folder"
    with pytest.raises(ValueError, match="Bob Two: nothing baked to export; press Bake Performance"):
        export.export_performance(bpy.context, chars, out, "FBX")
    assert not (tmp_path / "new").exists()           # not even the folder
    with pytest.raises(ValueError, match="nothing to export"):
        export.export_performance(bpy.context, [], out, "GLB")
    with pytest.raises(ValueError, match="unknown export format 'obj'"):
        export.export_performance(bpy.context, chars[:1], out, "obj")
    # the operator: one line in the status bar (bpy raises it as a RuntimeError), nothing written
    with pytest.raises(RuntimeError, match="Export Performance: Bob Two: nothing baked"):
        bpy.ops.voiceanim.export_performance(directory=str(out), fmt='FBX', scope='SCENE')
    assert not (tmp_path / "new").exists()


def test_an_unwritable_folder_is_refused_and_nothing_is_written(blender, addon, tmp_path):
    bpy = blender
    export = _mod(addon, "export.performance")
    chars = _keyed_scene(bpy, addon)
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match=r"cannot write into .*a file/out: .*choose another folder"):
        export.export_performance(bpy.context, chars, blocker / "out", "BVH")
    with pytest.raises(ValueError, match=r"a file is not a folder"):
        export.export_performance(bpy.context, chars, blocker, "BVH")
    assert _files(tmp_path) == ["a file"] and blocker.read_text() == "not a folder"
    if os.geteuid() != 0:   # root writes into read-only folders
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(ValueError, match="cannot write into"):
            export.export_performance(bpy.context, chars, locked, "FBX")
        assert _files(locked) == []


def test_existing_files_are_never_overwritten_without_the_option(blender, addon, tmp_path, monkeypatch):
    bpy = blender
    export = _mod(addon, "export.performance")
    formats = _mod(addon, "export.formats")
    chars = _keyed_scene(bpy, addon)
    (tmp_path / "Bob Two.fbx").write_text("keep me")
    with pytest.raises(ValueError, match=r"Bob Two.fbx already exists: tick Overwrite"):
        export.export_performance(bpy.context, chars, tmp_path, "FBX")
    assert _files(tmp_path) == ["Bob Two.fbx"] and (tmp_path / "Bob Two.fbx").read_text() == "keep me"
    # a writer that fails half-way: nothing lands, no temporary file stays, the old file stays
    ext, real, text = formats.FORMATS["FBX"]

    def fails_on_bob(context, obj, action, path, root_bone):
        if obj.name == "Bob Two":
            Path(path).write_bytes(b"half a file")
            raise RuntimeError("disk full")
        real(context, obj, action, path, root_bone)
    monkeypatch.setitem(formats.FORMATS, "FBX", (ext, fails_on_bob, text))
    with pytest.raises(RuntimeError, match="disk full"):
        export.export_performance(bpy.context, chars, tmp_path, "FBX", overwrite=True)
    assert _files(tmp_path) == ["Bob Two.fbx"] and (tmp_path / "Bob Two.fbx").read_text() == "keep me"
    monkeypatch.setitem(formats.FORMATS, "FBX", (ext, real, text))
    paths = export.export_performance(bpy.context, chars, tmp_path, "FBX", overwrite=True)
    assert _files(tmp_path) == ["Ann.fbx", "Bob Two.fbx", "Walker.fbx"]
    assert all(p.stat().st_size > 1000 for p in paths) and (tmp_path / "Bob Two.fbx").read_bytes()[:5] == b"Kayda"
    # a bone already named like the added root bone
    with pytest.raises(ValueError, match="already has a bone named 'root'"):
        chars[0].data.bones["Hip"].name = "root"
        export.export_performance(bpy.context, chars[:1], tmp_path / "r", "GLB", root_bone=True)
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- Export Clip as BVH
def test_export_clip_bvh_stands_upright_in_blenders_importer(blender, addon, tmp_path):
    """The Motion Library's Export BVH writes Y-up (like the CLI): Blender's BVH importer (Y-up
    by default) puts the skeleton upright and the walk on the floor, and the round trip holds."""
    bpy = blender
    keys = _mod(addon, "keys")
    scene = bpy.context.scene
    scene.cursor.location = (1.0, 2.0, 0.0)
    assert bpy.ops.voiceanim.add_character(name="Clip") == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    walk = _mod(addon, "navigation.clips").library_clip_source("walk", obj)   # the CMU walk on the rig
    keys.assign_action(obj, walk)
    lo, hi = (int(round(v)) for v in walk.frame_range)
    frames = np.arange(lo, hi + 1, dtype=float)
    original = _sample(bpy, scene, obj, frames)
    path = tmp_path / "walk.bvh"
    assert bpy.ops.voiceanim.export_clip_bvh(filepath=str(path)) == {'FINISHED'}
    text = path.read_text()
    assert text.splitlines()[1] == "ROOT Hip" and f"Frames: {len(frames)}" in text
    imported = _reimport(bpy, path, "BVH", lo, scene.render.fps / scene.render.fps_base, "walk")
    pos = imported["pos"]
    assert (pos["Head_comp"][:, 2] > pos["Hip"][:, 2] + 0.3).all()       # upright: Z is up
    feet = np.minimum(pos["Left_Foot"][:, 2], pos["Right_Foot"][:, 2])
    assert abs(feet.min()) < 0.15 and feet.max() < 0.3                   # on the floor
    travel = pos["Hip"][-1] - pos["Hip"][0]
    assert np.hypot(travel[0], travel[1]) > 0.5 and abs(travel[2]) < 0.1  # walking over it
    errors = compare(original, imported, exported_rest=original["world_rest"])
    print(f"[reimport] clip BVH     walk       root {errors['root_mm']:.4f} mm, direction "
          f"{errors['direction_deg']:.4f} deg, joints {errors['joint_mm']:.4f} mm")
    assert within_tolerance(errors), errors


def test_the_export_panel_says_what_is_baked(blender, addon):
    bpy = blender
    chars = _keyed_scene(bpy, addon)
    log = draw(bpy, bpy.types.VOICEANIM_PT_export)
    assert ("operator", "voiceanim.export_performance") in log
    labels = [t for kind, t in log if kind == "label"]
    assert "Ann: frames 1-40" in labels and "Walker: frames 1-40" in labels
    for obj in chars:
        obj.voice_anim.nav.performance = None
    labels = [t for kind, t in draw(bpy, bpy.types.VOICEANIM_PT_export) if kind == "label"]
    assert "Bob Two: not baked" in labels and any("Bake Performance" in t for t in labels)
