"""Export Performance: each character's baked performance (``Object.voice_anim.nav.performance``,
made by Bake Performance) as FBX, glTF 2.0 binary or BVH, one file per character named after
it, for game engines and other tools (:mod:`.formats` has each format's conventions).

:func:`export_performance` is the one way in: the operator ``voiceanim.export_performance``
(sidebar *Export*, *File > Export*) and the bake CLI's ``--export`` call it.

Nothing half-done, nothing overwritten by surprise:

* every check runs before anything is written: each character has a baked performance (else the
  message names it), the folder can be written (it is made when missing), and no file to write
  exists already unless ``overwrite`` (else the message names the file);
* every file is first written under a temporary name in the target folder, and only when all
  of them are complete are they renamed into place; a failure removes the temporary files (a
  folder this call made is removed again when it stays empty);
* the user's scene is never changed: FBX and glTF export copies in a temporary scene
  (:mod:`.scene_copy`), BVH reads the F-curves.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty
from bpy.types import Operator

from .. import keys
from ..motion.character import is_character
from ..navigation import scene_io
from .formats import FORMATS
from .scene_copy import ROOT_BONE, ExportError


def performance_of(obj):
    """The baked performance action of ``obj`` (``None`` when it has none, or no keys)."""
    settings = getattr(getattr(obj, "voice_anim", None), "nav", None)
    action = getattr(settings, "performance", None)
    if action is None:
        return None
    return action if keys.action_fcurves(action, keys.object_slot(obj, action)) else None


def _format(fmt: str) -> str:
    key = str(fmt).upper().lstrip(".")
    key = {"GLTF": "GLB"}.get(key, key)
    if key not in FORMATS:
        raise ExportError(f"unknown export format '{fmt}': use one of {', '.join(f.lower() for f in FORMATS)}")
    return key


def file_name(obj) -> str:
    """The file stem of a character: its name without characters file systems refuse."""
    name = "".join("_" if c in '<>:"/\\|?*' or ord(c) < 32 else c for c in obj.name).strip(" .")
    return name or "character"


def _check_characters(objects) -> list:
    if not objects:
        raise ExportError("nothing to export: select a character (or export the whole scene)")
    actions = []
    for obj in objects:
        action = performance_of(obj)
        if action is None:
            raise ExportError(f"{obj.name}: nothing baked to export; press Bake Performance "
                              "(Simulate panel) after a run first")
        actions.append(action)
    return actions


def _check_folder(directory) -> tuple[Path, list[Path]]:
    """The folder, made when missing (``made``: the folders this call created); it must be
    writable, which a probe file proves."""
    if not str(directory).strip():
        raise ExportError("no export folder given: choose one")
    folder = Path(bpy.path.abspath(str(directory))).expanduser().resolve()
    made = []
    missing = [p for p in [folder, *folder.parents] if not p.exists()]
    try:
        for p in reversed(missing):
            p.mkdir()
            made.append(p)
        if not folder.is_dir():
            raise ExportError(f"{folder} is not a folder: choose a folder to export into")
        fd, probe = tempfile.mkstemp(prefix=".voice_anim-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        _remove_folders(made)
        raise ExportError(f"cannot write into {folder}: {err.strerror or err}; choose another "
                          "folder") from err
    return folder, made


def _remove_folders(made) -> None:
    for p in reversed(made):
        with contextlib.suppress(OSError):
            p.rmdir()


def target_paths(objects, folder: Path, ext: str, overwrite: bool) -> list[Path]:
    """The file each character is written to (``<name><ext>``; a name that differs from another
    only in case gets ``-2``, ``-3``…); without ``overwrite`` an existing one is refused."""
    paths, seen = [], set()
    for obj in objects:
        stem, n = file_name(obj), 1
        while (stem if n == 1 else f"{stem}-{n}").lower() in seen:   # two names, one file name
            n += 1
        stem = stem if n == 1 else f"{stem}-{n}"
        seen.add(stem.lower())
        paths.append(folder / f"{stem}{ext}")
    if not overwrite:
        existing = [p for p in paths if p.exists()]
        if existing:
            raise ExportError(f"{existing[0]} already exists: tick Overwrite to replace it, or "
                              "choose another folder")
    return paths


def export_performance(context, objects, directory, fmt, *, overwrite=False, root_bone=False) -> list[Path]:
    """Write the baked performance of every object in ``objects`` into ``directory`` as
    ``fmt`` ('FBX', 'GLB' or 'BVH'), one file ``<name>.<ext>`` per character; returns the paths.

    ``root_bone``: FBX/glTF root motion on an added ``root`` bone instead of on the hips.
    Raises :class:`ExportError` (a ``ValueError``) naming the character, folder or file when it
    cannot be done; nothing is written then (see the module docstring).
    """
    fmt = _format(fmt)
    objects = list(objects)
    actions = _check_characters(objects)
    if root_bone and fmt != 'BVH':
        for obj in objects:
            if obj.type == 'ARMATURE' and ROOT_BONE in obj.data.bones:
                raise ExportError(f"{obj.name}: the armature already has a bone named '{ROOT_BONE}'; "
                                  "export with the root motion on the hips instead")
    ext, writer, _ = FORMATS[fmt]
    folder, made = _check_folder(directory)
    try:
        paths = target_paths(objects, folder, ext, overwrite)
    except ExportError:
        _remove_folders(made)
        raise
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    done: list[tuple[Path, Path]] = []
    try:
        for obj, action, path in zip(objects, actions, paths, strict=True):
            # a hidden temporary name with the format's extension (the glTF exporter adds one otherwise)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=ext, dir=folder)
            os.close(fd)
            done.append((Path(tmp), path))
            writer(context, obj, action, tmp, root_bone)
            _check_written(Path(tmp), obj)
        for tmp, path in done:
            _publish(tmp, path)
    except BaseException:
        for tmp, _ in done:
            with contextlib.suppress(OSError):
                tmp.unlink()
        _remove_folders(made)
        raise
    return paths


def _check_written(tmp: Path, obj) -> None:
    if not tmp.is_file() or tmp.stat().st_size == 0:
        raise ExportError(f"{obj.name}: the exporter wrote nothing to {tmp.name}")


def _publish(tmp: Path, path: Path) -> None:
    """Give the finished file the usual permissions (mkstemp makes it private) and its name."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


# --------------------------------------------------------------------------- the operator
def characters_to_export(context, scope: str) -> list:
    """The characters of ``scope``: 'SCENE' every character of the scene; 'SELECTED' the
    selected ones (the active one first), in the order of the Characters list."""
    everyone = scene_io.characters(context.scene)
    if scope == 'SCENE':
        return everyone
    chosen = {o.name for o in context.selected_objects}
    active = context.active_object
    if active is not None:
        chosen.add(active.name)
    return [o for o in everyone if o.name in chosen] or \
        [o for o in context.selected_objects if is_character(o)]


class VOICEANIM_OT_export_performance(Operator):
    """Export each character's baked performance (root motion and clips) as FBX, glTF or BVH, one file each"""

    bl_idname = "voiceanim.export_performance"
    bl_label = "Export Performance"
    bl_options = {'REGISTER'}

    directory: StringProperty(
        name="Folder", description="Folder to write the files into (one file per character, "
                                   "named after it)", subtype='DIR_PATH')
    filter_folder: BoolProperty(default=True, options={'HIDDEN'})
    fmt: EnumProperty(
        name="Format", description="File format to write",
        items=[(key, key if key != 'GLB' else "glTF (.glb)", text) for key, (_, _, text) in FORMATS.items()],
        default='FBX')
    scope: EnumProperty(
        name="Characters", description="Which characters to export",
        items=[('SELECTED', "Selected", "The selected characters (and the active one)"),
               ('SCENE', "Whole Scene", "Every character of the scene")],
        default='SCENE')
    root_motion: EnumProperty(
        name="Root Motion", description="Where FBX and glTF files carry the character's travel "
                                         "(BVH always has it on the hips)",
        items=[('HIPS', "On the Hips", "The hips bone carries the whole path (Unity Humanoid, "
                                       "most viewers)"),
               ('ROOT_BONE', "On a Root Bone", "An added 'root' bone at the floor carries the "
                                               "path; the hips keep their bob (Unreal)")],
        default='HIPS')
    overwrite: BoolProperty(
        name="Overwrite", description="Replace files of the same name in the folder (off: an "
                                      "existing file stops the export, nothing is written)",
        default=False)

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        objects = characters_to_export(context, self.scope)
        paths = export_performance(context, objects, self.directory, self.fmt,
                                   overwrite=self.overwrite, root_bone=self.root_motion == 'ROOT_BONE')
        where = paths[0].parent if paths else self.directory
        self.report({'INFO'}, f"Exported {len(paths)} {FORMATS[self.fmt][0]} file(s) into {where}")
        return {'FINISHED'}


def menu_export(self, context):
    self.layout.operator(VOICEANIM_OT_export_performance.bl_idname,
                         text="Voice Anim Performance (.fbx/.glb/.bvh)")


classes = (VOICEANIM_OT_export_performance,)
_register, _unregister = bpy.utils.register_classes_factory(classes)


def register():
    _register()
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    _unregister()
