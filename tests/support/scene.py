"""Builders of Blender scenes for the tests: every object is real bpy data, linked the way the
add-on's own operators link it (obstacles and targets in their scene collections)."""
from __future__ import annotations

import math


def clear_objects(bpy):
    """An empty scene: every object of the factory startup removed."""
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)


def make_collection(bpy, name):
    coll = bpy.data.collections.get(name) or bpy.data.collections.new(name)
    if coll.name not in bpy.context.scene.collection.children:
        bpy.context.scene.collection.children.link(coll)
    return coll


def make_box(bpy, name, center, size, angle=0.0, height=1.0):
    mesh = bpy.data.meshes.new(name)
    hx, hy = size[0] / 2, size[1] / 2
    verts = [(-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0),
             (-hx, -hy, height), (hx, -hy, height), (hx, hy, height), (-hx, hy, height)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    obj.location = (center[0], center[1], 0.0)
    obj.rotation_euler = (0.0, 0.0, angle)
    make_collection(bpy, "Voice Anim Obstacles").objects.link(obj)
    return obj


def make_target(bpy, name, xy):
    obj = bpy.data.objects.new(name, None)
    obj.location = (xy[0], xy[1], 0.0)
    make_collection(bpy, "Voice Anim Targets").objects.link(obj)
    return obj


def make_character(bpy, name, xy, heading=0.0):
    """An empty flagged as a navigating character, facing ``heading`` (forward = local -Y)."""
    obj = bpy.data.objects.new(name, None)
    obj.location = (xy[0], xy[1], 0.0)
    obj.rotation_euler = (0.0, 0.0, heading + math.pi / 2)
    obj.voice_anim.nav.is_character = True
    bpy.context.scene.collection.objects.link(obj)
    return obj
