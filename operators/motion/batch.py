"""Headless export of retargeted clips as ``.blend`` or ``.fbx`` (the CLI's ``--format blend|fbx``).

``voice_anim/cli_retarget.py`` retargets with the bpy-free core and hands the results here:
:func:`export_results` builds one Voice Anim character per result (armature + body,
``operators/character.py``), writes the clip as an Action in bulk (``operators/keys.py``) and
saves it:

* ``blend``: a file holding one scene named after the clip, with the character, its body and
  the Action (fake user, on an NLA track), the scene frame range and frame rate of the clip
  (``bpy.data.libraries.write``, so the session's own data is never saved along);
* ``fbx``: Blender's FBX exporter (armature + body, the clip baked over its frame range at its
  frame rate).

Everything it creates is removed from the session afterwards, and the scene settings it changes
are restored, so calling it inside a user's session leaves that session as it was. Files are
written atomically (temporary name, then ``os.replace``).

It runs wherever ``bpy`` imports: the pip ``bpy`` module (``python -m voice_anim retarget
--format blend ...``), or Blender itself in background mode, with the repository's parent
folder importable so the add-on package loads by path::

    blender -b --factory-startup --python-exit-code 1 --python-expr "
    import sys, importlib.util
    root = '/path/to/voice_anim_repo'
    spec = importlib.util.spec_from_file_location('voice_anim_addon', root + '/__init__.py',
                                                  submodule_search_locations=[root])
    pkg = importlib.util.module_from_spec(spec); sys.modules['voice_anim_addon'] = pkg
    spec.loader.exec_module(pkg)
    from voice_anim_addon.voice_anim import bvh, retarget
    from voice_anim_addon.operators import batch
    res = retarget.retarget(bvh.read_bvh('walk.bvh'))
    batch.export_results([res], ['out/walk.blend'], 'blend')"

(or with the extension installed: ``import bl_ext.user_default.voice_anim.operators.motion.batch``).
``--python-exit-code 1`` makes an exception exit with status 1 instead of 0.
"""
from __future__ import annotations

import os

import bpy
import numpy as np

from .. import command_queue, keys, properties
from ..navigation import props as props_nav
from ..ordering import register_in_order, unregister_in_reverse
from ..voice import props as props_voice
from . import props as props_retarget
from .character import build_character
from .clip_io import add_clip, write_result_action
from .retarget import export_fbx

__all__ = ["export_results", "FORMATS"]

FORMATS = ("blend", "fbx")


def _ensure_properties():
    """Register the add-on's property groups when only this module was loaded (CLI), so the
    saved character carries ``Object.voice_anim.rig.is_character``. Returns an undo function."""
    if hasattr(bpy.types.Object, "voice_anim"):
        return lambda: None
    modules = (command_queue, props_retarget, props_nav, props_voice, properties)
    register_in_order(modules)
    return lambda: unregister_in_reverse(modules)


def _stem(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0]


def _set_fps(scene, fps: float) -> None:
    whole = max(1, int(round(fps)))
    scene.render.fps = whole
    scene.render.fps_base = whole / fps


def _remove(ids) -> None:
    for idb in ids:
        if idb is None:
            continue
        try:
            coll = {
                bpy.types.Object: bpy.data.objects, bpy.types.Armature: bpy.data.armatures,
                bpy.types.Mesh: bpy.data.meshes, bpy.types.Action: bpy.data.actions,
                bpy.types.Collection: bpy.data.collections, bpy.types.Scene: bpy.data.scenes,
            }[type(idb)]
        except KeyError:
            continue
        if idb.name in coll and coll[idb.name] == idb:
            coll.remove(idb)


def _write_atomic(path: str, write) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    stem, ext = os.path.splitext(os.path.abspath(path))
    tmp = f"{stem}.partial{os.getpid()}{ext}"
    try:
        write(tmp)
        if not os.path.exists(tmp):
            raise RuntimeError(f"{path}: the exporter wrote nothing")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _export_one(context, result, out_path: str, fmt: str) -> None:
    name = _stem(out_path)
    scene = context.scene
    saved = (scene.frame_start, scene.frame_end, scene.render.fps, scene.render.fps_base,
             context.view_layer.objects.active, list(context.selected_objects))
    collection = bpy.data.collections.new(f"{name} (Voice Anim export)")
    scene.collection.children.link(collection)
    created = [collection]
    target_scene = None
    try:
        arm = build_character(context, name, (0.0, 0.0, 0.0), collection=collection)
        body = next((o for o in collection.objects if o.parent == arm), None)
        created += [arm, arm.data, body, body.data if body else None]
        fps = 1.0 / result.frame_time
        if fmt == "blend":
            target_scene = bpy.data.scenes.new(name)
            created.append(target_scene)
            _set_fps(target_scene, fps)
            target_scene.frame_start = 1
            target_scene.frame_end = max(1, result.n_frames)
            action = add_clip(arm, result, name, target_scene, result.source_path or "",
                              update_duration=False)
            created.append(action)
            scene.collection.children.unlink(collection)
            target_scene.collection.children.link(collection)
            # Blender 5.2 crashes writing a scene made by scenes.new() whose view layer was never
            # evaluated; evaluating it first is harmless on every version
            target_scene.view_layers[0].update()
            _write_atomic(out_path, lambda p: bpy.data.libraries.write(
                p, {target_scene, action}, path_remap='NONE', fake_user=True, compress=True))
        elif fmt == "fbx":
            action = write_result_action(arm, result, name, 1)
            created.append(action)
            keys.assign_action(arm, action)
            _set_fps(scene, fps)
            scene.frame_start, scene.frame_end = 1, max(1, result.n_frames)
            for obj in context.selected_objects:
                obj.select_set(False)
            arm.select_set(True)
            if body is not None:
                body.select_set(True)
            context.view_layer.objects.active = arm
            _write_atomic(out_path, lambda p: _check(export_fbx(p), out_path))
        else:
            raise ValueError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
    finally:
        scene.frame_start, scene.frame_end = saved[0], saved[1]
        scene.render.fps, scene.render.fps_base = saved[2], saved[3]
        if collection.name in scene.collection.children:
            scene.collection.children.unlink(collection)
        _remove([c for c in created if isinstance(c, bpy.types.Object)])
        _remove([c for c in created if not isinstance(c, bpy.types.Object)])
        for obj in saved[5]:
            try:
                obj.select_set(True)
            except ReferenceError:
                pass
        try:
            context.view_layer.objects.active = saved[4]
        except ReferenceError:
            pass


def _check(result, path):
    if result != {'FINISHED'}:
        raise RuntimeError(f"{path}: Blender's FBX exporter returned {result}")


def export_results(results, out_paths, fmt: str) -> list[str]:
    """Write each retarget result to its path as ``fmt`` ('blend' or 'fbx'); return the paths.

    ``results`` are ``voice_anim.motion.retarget.RetargetResult``; ``out_paths`` are the files to
    write (folders are created). Raises on the first failure, naming the file.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
    results, out_paths = list(results), [str(p) for p in out_paths]
    if len(results) != len(out_paths):
        raise ValueError(f"export_results: {len(results)} results but {len(out_paths)} output paths")
    undo = _ensure_properties()
    context = bpy.context
    try:
        if context.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        for result, path in zip(results, out_paths, strict=True):
            if not np.all(np.isfinite(result.local_quaternions)):
                raise ValueError(f"{path}: the retarget result has NaN rotations")
            _export_one(context, result, path, fmt)
    finally:
        undo()
    return out_paths
