"""The three file formats of Export Performance, one writer each: ``writer(context, obj, action,
path, root_bone)`` writes one character's baked performance to ``path``.

* **FBX** (Unity, Unreal), Blender's exporter in the temporary scene of
  :func:`.scene_copy.export_scene`. Axes: ``-Z`` forward, ``Y`` up (both engines' import
  defaults; the character faces +Z there, as it faces -Y in Blender). Scale:
  ``apply_scale_options='FBX_SCALE_UNITS'`` with ``apply_unit_scale``: the file is in
  centimetres with unit scale 1, so Unreal (centimetres) imports it 1:1 and Unity's *Convert
  Units* turns it into metres with a scale of 1 on every node (no 100 on the root, no 0.01 on
  import). Animation: ``bake_anim`` on every frame (no simplification: the file holds exactly the
  baked frames), no NLA strips, no other actions, no leaf bones: one take, named after the
  character (the exporter names the take after the scene).
* **glTF 2.0 binary (.glb)** (Godot, three.js, Babylon, the web), Blender's exporter in the same
  temporary scene, ``export_animation_mode='SCENE'``: one animation named after the character,
  sampled on every frame; glTF is Y-up and in metres by definition.
* **BVH**, the core's writer (:func:`voice_anim.motion.bvh_writer.write_bvh`): the 16 joints,
  Y-up, metres, the scene's frame time, like ``python -m voice_anim retarget`` writes; the
  object's root motion goes onto the Hip (BVH has no separate root node). The root-bone option
  does not apply. An empty becomes a BVH of one joint (ROOT named after the character with an
  End Site 0.25 m up): its root motion only.
"""
from __future__ import annotations

import contextlib
import re

import bpy
import numpy as np

from ...voice_anim.motion import rotations as rot
from ...voice_anim.motion.bvh_writer import write_bvh
from ..motion.clip_io import Z_UP_TO_Y_UP, core, object_matrices, scene_fps, write_armature_bvh
from .scene_copy import ExportError, export_scene, frames_of

EMPTY_END_SITE = (0.0, 0.25, 0.0)   # metres, Y-up: the one bone of an empty's BVH points up

FBX_OPTIONS = dict(
    use_selection=False, object_types={'ARMATURE', 'MESH', 'EMPTY'},
    apply_unit_scale=True, apply_scale_options='FBX_SCALE_UNITS', global_scale=1.0,
    axis_forward='-Z', axis_up='Y', bake_space_transform=False,
    add_leaf_bones=False, primary_bone_axis='Y', secondary_bone_axis='X', armature_nodetype='NULL',
    use_armature_deform_only=False, use_custom_props=False,
    bake_anim=True, bake_anim_use_all_bones=True, bake_anim_use_nla_strips=False,
    bake_anim_use_all_actions=False, bake_anim_force_startend_keying=True, bake_anim_step=1.0,
    bake_anim_simplify_factor=0.0, path_mode='AUTO')

GLTF_OPTIONS = dict(
    export_format='GLB', use_selection=False, use_active_scene=True, export_yup=True, export_apply=False,
    export_animations=True, export_animation_mode='SCENE', export_force_sampling=True,
    export_frame_step=1, export_optimize_animation_size=False, export_anim_slide_to_zero=False,
    export_skins=True, export_def_bones=False, export_reset_pose_bones=True,
    export_cameras=False, export_lights=False)


@contextlib.contextmanager
def _in_scene(context, scene):
    """Run with ``scene`` as the context's scene: the window shows it meanwhile (the glTF
    exporter switches the window's scene itself, which inside a context override crashes),
    or, without a window, a context override."""
    window = context.window
    if window is None:
        with context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
            yield
        return
    shown = window.scene
    window.scene = scene
    try:
        yield
    finally:
        window.scene = shown


def _run_exporter(context, scene, name: str, operator, path, options: dict) -> None:
    with _in_scene(context, scene):
        result = operator(filepath=str(path), check_existing=False, **options)
    if result != {'FINISHED'}:
        raise ExportError(f"{scene.name}: Blender's {name} exporter did not finish ({', '.join(result)})")


def write_fbx(context, obj, action, path, root_bone: bool = False, options: dict | None = None) -> None:
    """One character's performance as FBX (see the module docstring); ``options`` override
    the exporter's settings (the tests change an axis or the scale with it)."""
    with export_scene(context, obj, action, root_bone) as scene:
        _run_exporter(context, scene, "FBX", bpy.ops.export_scene.fbx, path, {**FBX_OPTIONS, **(options or {})})


def write_glb(context, obj, action, path, root_bone: bool = False, options: dict | None = None) -> None:
    """One character's performance as glTF 2.0 binary (see the module docstring)."""
    with export_scene(context, obj, action, root_bone) as scene:
        _run_exporter(context, scene, "glTF", bpy.ops.export_scene.gltf, path,
                      {**GLTF_OPTIONS, **(options or {})})


def bvh_joint_name(name: str) -> str:
    """A BVH joint name from an object name (BVH names are single words)."""
    return re.sub(r"\W+", "_", name).strip("_") or "root"


def empty_motion(obj, action, frames, frame_time: float):
    """A one-joint core ``Motion`` of ``obj``'s root motion (Y-up, metres)."""
    bvh = core()[0]
    m = object_matrices(obj, action, frames)
    r = m[:, :3, :3] / np.linalg.norm(m[:, :3, :3], axis=1, keepdims=True)
    q = rot.qfrom_matrix(Z_UP_TO_Y_UP @ r @ Z_UP_TO_Y_UP.T)
    root = m[:, :3, 3] @ Z_UP_TO_Y_UP.T
    return bvh.Motion.from_arrays([bvh_joint_name(obj.name)], [-1], np.zeros((1, 3)), q[:, None], root,
                                  frame_time, end_sites=[np.array(EMPTY_END_SITE)],
                                  path=f"object {obj.name}")


def write_bvh_file(context, obj, action, path, root_bone: bool = False) -> None:
    """One character's performance as BVH (see the module docstring)."""
    frames = frames_of(action)
    if obj.type == 'ARMATURE':
        write_armature_bvh(path, obj, action, frames, object_motion=object_matrices(obj, action, frames))
    else:
        write_bvh(path, empty_motion(obj, action, frames, 1.0 / scene_fps(context.scene)))


#: format -> (file extension, writer, what the file is for, in the operator's enum)
FORMATS = {
    'FBX': (".fbx", write_fbx, "FBX for Unity and Unreal: skinned rig, one take per character"),
    'GLB': (".glb", write_glb, "glTF 2.0 binary for Godot, three.js and the web: one animation "
                               "per character"),
    'BVH': (".bvh", write_bvh_file, "BVH motion (the 16 joints, Y-up, metres) for any "
                                    "animation tool"),
}
