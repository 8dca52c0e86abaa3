"""The demo scene: what ``./run demo`` builds, directs, bakes and renders."""
from __future__ import annotations

import math
from pathlib import Path


def make_ground(bpy, size=24.0, ramp=(3.0, 1.0, 5.0, 8.0, 0.6)):
    """A flat ground with a ramp up to a plateau: (x, y, width, length, height), metres."""
    import bmesh

    mesh = bpy.data.meshes.new("Ground")
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=96, y_segments=96, size=size / 2)
    rx, ry, rw, rl, rh = ramp
    for v in bm.verts:
        x, y = v.co.x, v.co.y
        # gentle rise along +Y over the first half, plateau after; soft 1 m shoulders on the sides
        along = min(1.0, max(0.0, (y - (ry - rl / 2)) / (rl / 2)))
        if y > ry + rl / 2:
            along = max(0.0, 1.0 - (y - (ry + rl / 2)) / 1.5)
        side = min(1.0, max(0.0, (rw / 2 + 1.0 - abs(x - rx)) / 1.0))
        v.co.z = rh * along * side
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new("Ground", mesh)
    bpy.context.scene.collection.objects.link(obj)
    mat = bpy.data.materials.new("Ground")
    mat.diffuse_color = (0.55, 0.6, 0.5, 1.0)
    mesh.materials.append(mat)
    return obj


def add_camera_and_light(bpy):
    scene = bpy.context.scene
    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (0.0, -21.0, 17.0)
    cam.rotation_euler = (math.radians(55), 0.0, 0.0)
    scene.camera = cam
    sun_data = bpy.data.lights.new("Sun", 'SUN')
    sun = bpy.data.objects.new("Sun", sun_data)
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    scene.collection.objects.link(sun)


def setup_render(bpy, resolution=(640, 360)):
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'PNG'
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'MATERIAL'
    shading.show_shadows = True


def render_frames(bpy, out: Path, frames: list[int]) -> list[Path]:
    scene = bpy.context.scene
    paths = []
    (out / "frames").mkdir(parents=True, exist_ok=True)
    for f in frames:
        scene.frame_set(f)
        path = out / "frames" / f"frame_{f:04d}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        paths.append(path)
    return paths


def run(bpy, out: Path, frames: int = 240, renders: int = 4, log=print) -> list[str]:
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    make_ground(bpy)
    add_camera_and_light(bpy)
    setup_render(bpy)
    characters = []
    for i, x in enumerate((-4.0, 0.0, 4.0)):
        scene.cursor.location = (x, -8.0, 0.0)
        bpy.ops.voiceanim.add_character(name=f"Character {i + 1}")
        characters.append(bpy.context.view_layer.objects.active)
    log(f"added {len(characters)} characters: {', '.join(c.name for c in characters)}")
    step = max(1, frames // max(1, renders))
    paths = render_frames(bpy, out, list(range(1, frames + 1, step))[:renders])
    return [f"rendered {len(paths)} frames into {out / 'frames'}"]
