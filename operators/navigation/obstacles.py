"""Obstacle cubes: what Add Obstacle and the "add an obstacle" command make, and their removal.

A cube goes into the "Voice Anim Obstacles" collection (``scene_io``), where the navigation
simulation finds it on the next frame.
"""
from __future__ import annotations

import bpy
from mathutils import Matrix

from . import scene_io

OBSTACLE_MATERIAL = "Voice Anim Obstacle"


def make_obstacle_cube(scene, location, size: float):
    """A visible cube of edge ``size`` at ``location`` in the "Voice Anim Obstacles" collection."""
    h = size / 2.0
    verts = [(-h, -h, -h), (h, -h, -h), (h, h, -h), (-h, h, -h),
             (-h, -h, h), (h, -h, h), (h, h, h), (-h, h, h)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    mesh = bpy.data.meshes.new("Voice Anim Obstacle")
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    obj = bpy.data.objects.new("Obstacle", mesh)
    obj.location = location
    obj.display_type = 'SOLID'
    obj.color = (0.8, 0.25, 0.1, 1.0)
    mat = bpy.data.materials.get(OBSTACLE_MATERIAL) or bpy.data.materials.new(OBSTACLE_MATERIAL)
    mat.diffuse_color = (0.8, 0.25, 0.1, 1.0)   # what Solid shading and Workbench renders show
    mesh.materials.append(mat)
    scene_io.obstacles_collection(scene, create=True).objects.link(obj)
    # matrix_world follows location only at the next depsgraph update; the footprint is read
    # this frame, so set it now
    obj.matrix_world = Matrix.Translation(location)
    return obj


def appear_at(obj, frame: int, first_frame: int) -> None:
    """Key the obstacle hidden before ``frame`` and shown from it, so playback and renders show
    it arriving when the command came (booleans key with constant interpolation)."""
    if frame <= first_frame:
        return
    for prop in ("hide_viewport", "hide_render"):
        setattr(obj, prop, True)
        obj.keyframe_insert(prop, frame=frame - 1)
        setattr(obj, prop, False)
        obj.keyframe_insert(prop, frame=frame)


def delete_spawned(obj) -> None:
    """Remove an obstacle a command made, with its mesh and its visibility keys."""
    mesh = obj.data
    action = obj.animation_data.action if obj.animation_data else None
    bpy.data.objects.remove(obj)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)
