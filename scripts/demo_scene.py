"""The demo scene: what ``./run demo`` builds from a script, directs, bakes and renders.

Everything goes through the installed extension (``bl_ext.user_default.voice_anim``): its
operators for the Blender side, and its bundled core for scripts, retargeting and speech. The
script (``demo/script.json`` by default; :mod:`voice_anim.scenario` documents the format) has been
checked before Blender starts.
"""
from __future__ import annotations

import contextlib
import importlib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

ADDON = "bl_ext.user_default.voice_anim"
MOCAP = Path(__file__).resolve().parent.parent.parent / "shared" / "mocap"
COLOURS = [(0.12, 0.31, 0.78, 1.0), (0.08, 0.59, 0.24, 1.0), (0.59, 0.16, 0.67, 1.0),
           (0.80, 0.47, 0.00, 1.0), (0.10, 0.60, 0.65, 1.0), (0.70, 0.20, 0.20, 1.0)]


def _mod(name: str):
    return importlib.import_module(f"{ADDON}.{name}")


# --- scene -----------------------------------------------------------------------------------

def ground_height(script, x, y):
    """Ground height: flat, with the script's ramp rising along +Y to a plateau and back down."""
    ramp = script.ramp
    if ramp is None:
        return np.zeros_like(np.asarray(x, dtype=float) + np.asarray(y, dtype=float))
    (rx, ry), rw, rl, rh = ramp.at, ramp.width, ramp.length, ramp.height
    along = np.clip((y - (ry - rl / 2)) / (rl / 2), 0.0, 1.0)
    along = np.where(y > ry + rl / 2, np.clip(1.0 - (y - (ry + rl / 2)) / 1.5, 0.0, 1.0), along)
    side = np.clip((rw / 2 + 1.0 - np.abs(x - rx)) / 1.0, 0.0, 1.0)
    return rh * along * side


def make_ground(bpy, script):
    import bmesh

    mesh = bpy.data.meshes.new("Ground")
    bm = bmesh.new()
    segments = max(8, min(200, int(script.ground_size * 4)))
    bmesh.ops.create_grid(bm, x_segments=segments, y_segments=segments, size=script.ground_size / 2)
    for v in bm.verts:
        v.co.z = float(ground_height(script, v.co.x, v.co.y))
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new("Ground", mesh)
    bpy.context.scene.collection.objects.link(obj)
    mesh.materials.append(_material(bpy, "Ground", (0.45, 0.58, 0.38, 1.0)))
    return obj


def _material(bpy, name, color):
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = color
    return mat


def make_box(bpy, box):
    scene_io = _mod("operators.navigation.scene_io")
    mesh = bpy.data.meshes.new(box.name)
    hx, hy, h = box.size[0] / 2, box.size[1] / 2, box.height
    verts = [(-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0),
             (-hx, -hy, h), (hx, -hy, h), (hx, hy, h), (-hx, hy, h)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    mesh.from_pydata(verts, [], faces)
    mesh.materials.append(_material(bpy, "Obstacle", (0.75, 0.45, 0.25, 1.0)))
    obj = bpy.data.objects.new(box.name, mesh)
    obj.location = (box.at[0], box.at[1], 0.0)
    obj.rotation_euler = (0.0, 0.0, math.radians(box.angle))
    scene_io.obstacles_collection(bpy.context.scene, create=True).objects.link(obj)
    return obj


def make_target(bpy, script, place):
    scene = bpy.context.scene
    scene.cursor.location = (place.at[0], place.at[1], float(ground_height(script, *place.at)))
    bpy.ops.voiceanim.add_target(name=place.name)
    obj = bpy.context.view_layer.objects.active
    # a visible marker for renders (empties do not render)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.35, depth=0.05, location=obj.location)
    marker = bpy.context.active_object
    marker.name = f"{place.name} marker"
    marker.data.materials.append(_material(bpy, "Target", (0.9, 0.15, 0.15, 1.0)))
    return obj


def add_camera_and_light(bpy, script):
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    # frame the characters and places, not the whole ground
    pts = np.array([p.at for p in script.characters + script.targets + script.obstacles])
    cx, cy = (pts.min(axis=0) + pts.max(axis=0)) / 2.0
    span = float(max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]) * 1.4, 4.0)) + 3.0
    tilt = math.radians(55)
    distance = 1.2 * span
    cam.location = (float(cx), float(cy) - distance * math.sin(tilt) - 1.0,
                    distance * math.cos(tilt) + 1.0)
    cam.rotation_euler = (tilt, 0.0, 0.0)
    cam.data.lens = 45.0
    world = bpy.data.worlds.new("Sky")
    world.color = (0.62, 0.72, 0.85)
    scene.world = world
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    scene.collection.objects.link(sun)


def build_scene(bpy, script, log) -> list:
    """Ground, camera, targets, obstacles and characters (with the built-in clips)."""
    scene = bpy.context.scene
    scene.render.fps = script.fps
    scene.frame_start, scene.frame_end = 1, script.frames
    ground = make_ground(bpy, script)
    add_camera_and_light(bpy, script)
    for place in script.targets:
        make_target(bpy, script, place)
    for box in script.obstacles:
        make_box(bpy, box)
    characters = []
    for i, place in enumerate(script.characters):
        scene.cursor.location = (place.at[0], place.at[1], 0.0)
        bpy.ops.voiceanim.add_character(name=place.name)
        character = bpy.context.view_layer.objects.active
        characters.append(character)
        for child in character.children:
            if child.type == 'MESH':
                child.data.materials.clear()
                child.data.materials.append(_material(bpy, place.name, COLOURS[i % len(COLOURS)]))
    bpy.context.view_layer.objects.active = characters[0]
    bpy.ops.voiceanim.load_library()   # the CMU clips, retargeted onto the rig, with keywords
    nav = scene.voice_anim.nav
    nav.ground_object = ground
    nav.cell_size = script.cell_size
    clips = sorted({a.voice_anim.keyword for a in bpy.data.actions if a.voice_anim.keyword})
    log(f"scene: {len(characters)} characters, {len(script.targets)} targets, "
        f"{len(script.obstacles)} obstacles, clips: {', '.join(clips)}")
    return characters


# --- voice -----------------------------------------------------------------------------------

def queue_commands(bpy, script, log) -> list[dict]:
    """Recognize the script's recordings with the offline engine and queue every command at its
    frame; a recording the recognizer rejects is typed instead when the script gives its text."""
    speech = _mod("voice_anim.voice.speech")
    library = _mod("voice_anim.motion.library")
    queue = _mod("operators.command_queue")
    scene = bpy.context.scene
    names, clips = script.names(), library.keywords()
    recognizer = None
    heard = []
    for cmd in script.commands:
        entry = {"frame": cmd.frame, "line": cmd.line, "text": cmd.text}
        command, source = cmd.command, "text"
        if cmd.wav is not None:
            if recognizer is None:
                model = str(script.model) if script.model else None
                engine = script.engine or speech.default_engine(script.language, model)
                recognizer = speech.make_recognizer(engine, script.language, model_dir=model,
                                                    names=names, clips=clips)
            rec = speech.recognize_file(cmd.wav, recognizer=recognizer)
            entry.update(wav=cmd.wav.name, heard=rec.text, confidence=round(rec.confidence, 3),
                         recognized=rec.command is not None)
            if rec.command is not None:
                command, source = rec.command, "voice"
                how = f'heard "{rec.text}" ({rec.confidence:.2f})'
            elif command is not None:
                how = f'not recognized ("{rec.text}", {rec.confidence:.2f}): typed instead'
            else:
                how = f'not recognized ("{rec.text}", {rec.confidence:.2f}): skipped'
        else:
            how = "typed" if cmd.text is not None else "given as a dict"
        entry.update(command=command, source=source)
        if command is not None:
            queue.push_command(scene, command, source=source, frame=cmd.frame)
        label = f'"{cmd.text}"' if cmd.text else (cmd.wav.name if cmd.wav else "command")
        log(f"frame {cmd.frame:>4}: {label} -> {how} -> {command}")
        heard.append(entry)
    return heard


# --- pictures --------------------------------------------------------------------------------

def baked_paths(bpy, characters):
    keys = _mod("operators.keys")
    return {obj.name: keys.object_keys(obj, "location", 3) for obj in characters}


def plot_top_view(bpy, script, paths, path: Path, px=600):
    """A top-down map: ground height, obstacles, targets and the baked root paths."""
    from PIL import Image, ImageDraw

    extent = script.ground_size / 2.0
    scale = px / (2 * extent)

    def to_px(x, y):
        return ((x + extent) * scale, (extent - y) * scale)

    xs = np.linspace(-extent, extent, px)
    X, Y = np.meshgrid(xs, xs[::-1])
    top = script.ramp.height if script.ramp and script.ramp.height else 1.0
    h = ground_height(script, X, Y) / top
    base = np.stack([200 - 60 * h, 210 - 40 * h, 190 - 70 * h], axis=-1).astype(np.uint8)
    img = Image.fromarray(base, "RGB")
    draw = ImageDraw.Draw(img)
    step = max(1, int(round(script.ground_size / 12)))
    for s in np.arange(-extent, extent + 1e-6, step):
        draw.line([to_px(s, -extent), to_px(s, extent)], fill=(185, 190, 180))
        draw.line([to_px(-extent, s), to_px(extent, s)], fill=(185, 190, 180))
    scene_io = _mod("operators.navigation.scene_io")
    scene = bpy.context.scene
    for obj in scene_io.obstacle_objects(scene):
        fp = scene_io.obstacle_footprint(obj)
        c, s = math.cos(fp.angle), math.sin(fp.angle)
        hx, hy = fp.size[0] / 2, fp.size[1] / 2
        corners = [(fp.center[0] + c * u - s * v, fp.center[1] + s * u + c * v)
                   for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
        added = obj.voice_anim.nav.spawned_by_command
        draw.polygon([to_px(*p) for p in corners], fill=(230, 150, 40) if added else (190, 110, 60),
                     outline=(90, 50, 20))
        if added:
            x, y = to_px(*fp.center)
            draw.text((x + 8, y - 6), "added", fill=(120, 60, 0))
    for obj in scene_io.target_objects(scene):
        x, y = to_px(obj.location.x, obj.location.y)
        draw.ellipse([x - 7, y - 7, x + 7, y + 7], fill=(220, 30, 30))
        draw.text((x + 9, y - 6), obj.name, fill=(120, 0, 0))
    for k, (name, (_frames, loc)) in enumerate(paths.items()):
        colour = tuple(int(255 * v) for v in COLOURS[k % len(COLOURS)][:3])
        pts = [to_px(p[0], p[1]) for p in loc]
        if len(pts) > 1:
            draw.line(pts, fill=colour, width=3)
        x, y = pts[0]
        draw.rectangle([x - 5, y - 5, x + 5, y + 5], outline=colour, width=2)
        x, y = pts[-1]
        draw.ellipse([x - 5, y - 5, x + 5, y + 5], fill=colour)
        draw.text((pts[0][0] + 8, pts[0][1] + 4), name, fill=colour)
    img.save(path)
    return path


def setup_render(bpy, resolution):
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'PNG'
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'MATERIAL'
    shading.show_shadows = True


@contextlib.contextmanager
def _quiet_stdout():
    """Blender prints two lines per rendered still on the C level stdout: hide them."""
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def render_frames(bpy, folder: Path, frames: list[int]) -> list[Path]:
    scene = bpy.context.scene
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    with _quiet_stdout():
        for f in frames:
            scene.frame_set(f)
            path = folder / f"frame_{f:04d}.png"
            scene.render.filepath = str(path)
            bpy.ops.render.render(write_still=True)
            paths.append(path)
    return paths


def preview_gif(shots: list[Path], path: Path, seconds_per_frame: float) -> Path:
    from PIL import Image
    images = [Image.open(p).convert("RGB") for p in shots]
    palette = images[len(images) // 2].quantize(colors=128)
    frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], loop=0, optimize=True,
                   duration=max(20, int(round(1000 * seconds_per_frame))))
    return path


def contact_sheet(shots: list[Path], frames: list[int], heard: list[dict], path: Path,
                  columns: int = 4, count: int = 8) -> Path:
    """``count`` frames evenly picked from the preview, labelled with their frame and the
    commands given since the one before."""
    from PIL import Image, ImageDraw

    pick = sorted({round(i * (len(shots) - 1) / max(1, count - 1)) for i in range(count)})
    images = [Image.open(shots[i]).convert("RGB") for i in pick]
    w, h = images[0].size
    rows = (len(images) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * w, rows * h), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    previous = 0
    for k, (i, img) in enumerate(zip(pick, images, strict=True)):
        x, y = (k % columns) * w, (k // columns) * h
        sheet.paste(img, (x, y))
        said = [e["text"] or str(e["command"]) for e in heard
                if previous < e["frame"] <= frames[i] and e["command"] is not None]
        previous = frames[i]
        draw.rectangle([x, y, x + w, y + 16 + 13 * min(len(said), 3)], fill=(0, 0, 0))
        draw.text((x + 6, y + 3), f"frame {frames[i]}", fill=(255, 255, 255))
        for j, text in enumerate(said[:3]):
            draw.text((x + 6, y + 16 + 13 * j), f'"{text}"', fill=(255, 230, 120))
    sheet.save(path)
    return path


# --- the run ---------------------------------------------------------------------------------

def retarget_sample(out: Path, log) -> list[dict]:
    """Retarget two real CMU files with the bundled core, as the batch CLI does (skipped when
    ../shared/mocap is not there: the shipped clips come from the same files)."""
    bvh = _mod("voice_anim.motion.bvh")
    retarget = _mod("voice_anim.motion.retarget")
    done = []
    for name in ("cmu/07_01.bvh", "cmu/09_01.bvh"):
        src = MOCAP / name
        if not src.exists():
            continue
        dest = out / "retargeted"
        dest.mkdir(parents=True, exist_ok=True)
        result = retarget.retarget(bvh.read_bvh(src))
        bvh.write_bvh(dest / src.name, retarget.result_to_motion(result))
        m = result.metrics
        done.append({"source": name, "frames": len(result.euler), "mapping": result.mapping.preset,
                     "bone_dir_mean_deg": round(m["bone_dir_mean_deg"], 3),
                     "bone_dir_p95_deg": round(m["bone_dir_p95_deg"], 3),
                     "skate_share": round(m["skate_share"], 4)})
        log(f"retargeted {name}: {len(result.euler)} frames, mapping {result.mapping.preset}, bone "
            f"direction error {m['bone_dir_mean_deg']:.2f} deg mean / {m['bone_dir_p95_deg']:.2f} "
            f"deg p95, skating {100 * m['skate_share']:.1f}% -> retargeted/{src.name}")
    return done


def run(bpy, script, out: Path, renders: int = 75, log=print) -> dict:
    """Build, direct, bake and picture ``script`` into the folder ``out``; the summary dict."""
    summary = {"script": script.path, "frames": script.frames, "fps": script.fps}
    summary["retargeted"] = retarget_sample(out, log)
    characters = build_scene(bpy, script, log)
    summary["commands"] = queue_commands(bpy, script, log)

    result = bpy.ops.voiceanim.bake_simulation()
    scene = bpy.context.scene
    nav = scene.voice_anim.nav
    log(f"bake_simulation: {result}; {nav.last_report}")
    reports = json.loads(nav.run_report)
    summary["characters"] = reports
    summary["radius"] = nav.radius

    paths = baked_paths(bpy, characters)
    plot_top_view(bpy, script, paths, out / "paths.png")
    outputs = ["demo.blend", "paths.png"]
    if renders > 0:
        setup_render(bpy, (480, 270))
        count = min(renders, script.frames)
        frames = sorted({1 + round(i * (script.frames - 1) / max(1, count - 1))
                         for i in range(count)})
        shots = render_frames(bpy, out / "frames", frames)
        step = (frames[-1] - frames[0]) / max(1, len(frames) - 1) if len(frames) > 1 else 1
        preview_gif(shots, out / "preview.gif", step / script.fps)
        contact_sheet(shots, frames, summary["commands"], out / "contact_sheet.png",
                      count=min(8, len(shots)))
        outputs += ["preview.gif", "contact_sheet.png"]
        log(f"rendered {len(shots)} preview frames (Workbench, 480x270)")
    summary["outputs"] = outputs
    return summary
