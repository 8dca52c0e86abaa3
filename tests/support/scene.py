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


def walking_run(bpy, queue, frames, commands):
    """Two rig characters ("Rig 1", "Rig 2") and an empty ("Walker") heading for a target on a
    fixed grid, with ``commands`` (``[(frame, command dict)]``) queued and the run baked by Bake
    Simulation over ``frames``: walk/run/idle/wave strips with blends, gaps and holds."""
    scene = bpy.context.scene
    clear_objects(bpy)
    make_target(bpy, "Target", (4.0, 1.0))
    rigs = []
    for i, (x, y) in enumerate([(-5.0, -1.0), (-5.0, 1.5)]):
        scene.cursor.location = (x, y, 0.0)
        assert bpy.ops.voiceanim.add_character(name=f"Rig {i + 1}") == {'FINISHED'}
        rig = bpy.context.view_layer.objects.active
        rig.voice_anim.nav.goal = "Target"
        rigs.append(rig)
    empty = make_character(bpy, "Walker", (-4.0, -3.0))
    empty.voice_anim.nav.goal = "Target"
    nav = scene.voice_anim.nav
    nav.auto_extent = False
    nav.grid_origin, nav.grid_width, nav.grid_height, nav.cell_size = (-8.0, -6.0), 65, 49, 0.25
    scene.frame_start, scene.frame_end = frames
    for frame, command in commands:
        queue.push_command(scene, command, source="text", frame=frame)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    return rigs, empty
