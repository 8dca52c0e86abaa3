"""The demo scene: what ``./run demo`` builds, directs, bakes and renders.

Everything goes through the installed extension (``bl_ext.user_default.voice_anim``): its
operators for the Blender side, and its bundled core for retargeting and speech.
"""
from __future__ import annotations

import importlib
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np

ADDON = "bl_ext.user_default.voice_anim"
MOCAP = Path(__file__).resolve().parent.parent.parent / "shared" / "mocap"

# (frame, what is said): spoken with espeak-ng, recognized offline, queued at that frame.
SCRIPT = [
    (1, "select all"),
    (1, "go to the target"),
    (45, "select character two"),
    (45, "add an obstacle"),
    (90, "select character three"),
    (90, "go to flag"),
    (120, "run"),
    (230, "select character one"),
    (230, "dance"),
]


def _mod(name: str):
    return importlib.import_module(f"{ADDON}.{name}")


# --- scene -----------------------------------------------------------------------------------

def ramp_height(x, y, ramp=(3.0, 1.0, 5.0, 8.0, 0.6)):
    """Ground height: flat, a ramp rising along +Y to a plateau (x, y, width, length, height)."""
    rx, ry, rw, rl, rh = ramp
    along = np.clip((y - (ry - rl / 2)) / (rl / 2), 0.0, 1.0)
    along = np.where(y > ry + rl / 2, np.clip(1.0 - (y - (ry + rl / 2)) / 1.5, 0.0, 1.0), along)
    side = np.clip((rw / 2 + 1.0 - np.abs(x - rx)) / 1.0, 0.0, 1.0)
    return rh * along * side


def make_ground(bpy, size=24.0):
    import bmesh

    mesh = bpy.data.meshes.new("Ground")
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=96, y_segments=96, size=size / 2)
    for v in bm.verts:
        v.co.z = float(ramp_height(v.co.x, v.co.y))
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new("Ground", mesh)
    bpy.context.scene.collection.objects.link(obj)
    mesh.materials.append(_material(bpy, "Ground", (0.55, 0.6, 0.5, 1.0)))
    return obj


def _material(bpy, name, color):
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = color
    return mat


def _collection(bpy, name):
    coll = bpy.data.collections.get(name) or bpy.data.collections.new(name)
    if coll.name not in bpy.context.scene.collection.children:
        bpy.context.scene.collection.children.link(coll)
    return coll


def make_box(bpy, name, center, size, angle=0.0, height=1.2):
    mesh = bpy.data.meshes.new(name)
    hx, hy = size[0] / 2, size[1] / 2
    verts = [(-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0),
             (-hx, -hy, height), (hx, -hy, height), (hx, hy, height), (-hx, hy, height)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    mesh.from_pydata(verts, [], faces)
    mesh.materials.append(_material(bpy, "Obstacle", (0.75, 0.45, 0.25, 1.0)))
    obj = bpy.data.objects.new(name, mesh)
    obj.location = (center[0], center[1], 0.0)
    obj.rotation_euler = (0.0, 0.0, angle)
    _collection(bpy, "Voice Anim Obstacles").objects.link(obj)
    return obj


def make_target(bpy, name, xy):
    obj = bpy.data.objects.new(name, None)
    obj.empty_display_type = 'CONE'
    obj.empty_display_size = 0.6
    obj.location = (xy[0], xy[1], float(ramp_height(xy[0], xy[1])))
    _collection(bpy, "Voice Anim Targets").objects.link(obj)
    # a visible marker for renders (empties do not render)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.35, depth=0.05, location=obj.location)
    marker = bpy.context.active_object
    marker.name = f"{name} marker"
    marker.data.materials.append(_material(bpy, "Target", (0.9, 0.15, 0.15, 1.0)))
    return obj


def add_camera_and_light(bpy):
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -21.5, 14.5)
    cam.rotation_euler = (math.radians(56), 0.0, 0.0)
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    scene.collection.objects.link(sun)


def setup_render(bpy, resolution=(800, 450)):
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
    (out / "frames").mkdir(parents=True, exist_ok=True)
    paths = []
    for f in frames:
        scene.frame_set(f)
        path = out / "frames" / f"frame_{f:04d}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        paths.append(path)
    return paths


# --- voice -----------------------------------------------------------------------------------

def speak(text: str, path: Path, voice: str = "en-us", speed: int = 150) -> None:
    if shutil.which("espeak-ng") is None:
        raise SystemExit("demo: espeak-ng is missing; ./run installs it (apt-get install espeak-ng)")
    subprocess.run(["espeak-ng", "-v", voice, "-s", str(speed), "-w", str(path), text], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def queue_spoken_commands(bpy, out: Path, names: list[str], clips: list[str], log) -> list[str]:
    """Speak SCRIPT with espeak-ng, recognize it with the offline recognizer, queue the commands."""
    speech = _mod("voice_anim.speech")
    grammar = _mod("voice_anim.grammar")
    queue = _mod("operators.command_queue")
    scene = bpy.context.scene
    voice_dir = out / "voice"
    voice_dir.mkdir(parents=True, exist_ok=True)
    recognizer = speech.make_recognizer("pocketsphinx", "en", names=names, clips=clips)
    typed = grammar.load_grammar("en")
    lines = []
    voices = ["en-us", "en-gb", "en-us+f3"]
    for i, (frame, text) in enumerate(SCRIPT):
        wav = voice_dir / f"{i:02d}_{text.replace(' ', '_')}.wav"
        speak(text, wav, voice=voices[i % len(voices)])
        rec = speech.recognize_file(wav, recognizer=recognizer)
        command, source = rec.command, "voice"
        how = f'heard "{rec.text}" ({rec.confidence:.2f})'
        if command is None:
            # what a user without a working microphone does: type it
            command, source = typed.parse(text, names=names, clips=clips), "text"
            how = f'not recognized ("{rec.text}"), typed instead'
        queue.push_command(scene, command, source=source, frame=frame)
        lines.append(f"frame {frame:>3}: said \"{text}\" -> {how} -> {command}")
        log(lines[-1])
    return lines


# --- checks and pictures ---------------------------------------------------------------------

def baked_paths(bpy, characters):
    simulate = _mod("operators.simulate")
    paths = {}
    for obj in characters:
        frames, loc = simulate.read_fcurves(obj, "location", 3)
        paths[obj.name] = (frames, loc)
    return paths


def min_separation(paths) -> float:
    names = list(paths)
    best = math.inf
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            fa, a = paths[names[i]]
            fb, b = paths[names[j]]
            n = min(len(a), len(b))
            d = np.linalg.norm(a[:n, :2] - b[:n, :2], axis=1)
            best = min(best, float(d.min()))
    return best


def plot_top_view(bpy, paths, path: Path, extent=12.0, px=600):
    """A top-down map: ground height, obstacles, targets and the baked root paths."""
    from PIL import Image, ImageDraw

    scale = px / (2 * extent)

    def to_px(x, y):
        return ((x + extent) * scale, (extent - y) * scale)

    xs = np.linspace(-extent, extent, px)
    X, Y = np.meshgrid(xs, xs[::-1])
    h = ramp_height(X, Y) / 0.6
    base = np.stack([200 - 60 * h, 210 - 40 * h, 190 - 70 * h], axis=-1).astype(np.uint8)
    img = Image.fromarray(base, "RGB")
    draw = ImageDraw.Draw(img)
    for step in range(-int(extent), int(extent) + 1, 2):
        draw.line([to_px(step, -extent), to_px(step, extent)], fill=(185, 190, 180))
        draw.line([to_px(-extent, step), to_px(extent, step)], fill=(185, 190, 180))
    obstacles = bpy.data.collections.get("Voice Anim Obstacles")
    for obj in (obstacles.all_objects if obstacles else []):
        corners = [obj.matrix_world @ v.co for v in obj.data.vertices[:4]]
        draw.polygon([to_px(c.x, c.y) for c in corners], fill=(190, 110, 60), outline=(90, 50, 20))
    targets = bpy.data.collections.get("Voice Anim Targets")
    for obj in (targets.all_objects if targets else []):
        x, y = to_px(obj.location.x, obj.location.y)
        draw.ellipse([x - 7, y - 7, x + 7, y + 7], fill=(220, 30, 30))
        draw.text((x + 9, y - 6), obj.name, fill=(120, 0, 0))
    colours = [(30, 80, 200), (20, 150, 60), (150, 40, 170), (200, 120, 0)]
    for k, (name, (frames, loc)) in enumerate(paths.items()):
        pts = [to_px(p[0], p[1]) for p in loc]
        if len(pts) > 1:
            draw.line(pts, fill=colours[k % 4], width=3)
        x, y = pts[0]
        draw.rectangle([x - 5, y - 5, x + 5, y + 5], outline=colours[k % 4], width=2)
        x, y = pts[-1]
        draw.ellipse([x - 5, y - 5, x + 5, y + 5], fill=colours[k % 4])
        draw.text((pts[0][0] + 8, pts[0][1] + 4), name, fill=colours[k % 4])
    img.save(path)
    return path


def retarget_sample(out: Path, log) -> list[str]:
    """Retarget two real CMU files with the bundled core, as the batch CLI does."""
    bvh = _mod("voice_anim.bvh")
    retarget = _mod("voice_anim.retarget")
    lines = []
    dest = out / "retargeted"
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("cmu/07_01.bvh", "cmu/09_01.bvh"):
        src = MOCAP / name
        if not src.exists():
            lines.append(f"retarget: {src} not found, skipped")
            continue
        motion = bvh.read_bvh(src)
        result = retarget.retarget(motion)
        bvh.write_bvh(dest / src.name, retarget.result_to_motion(result))
        m = result.metrics
        lines.append(f"retargeted {name}: {len(result.euler)} frames, mapping {result.mapping.preset}, "
                     f"bone direction error mean {m['bone_dir_mean_deg']:.2f} deg / p95 "
                     f"{m['bone_dir_p95_deg']:.2f} deg, skating {100 * m['skate_share']:.1f}% "
                     f"-> {(dest / src.name).relative_to(out.parent)}")
        log(lines[-1])
    return lines


def contact_sheet(shots: list[Path], plot: Path, path: Path) -> Path:
    """Renders in a 2x2 grid on the left, the top-view plot on the right: one picture."""
    from PIL import Image, ImageDraw

    images = [Image.open(p).convert("RGB") for p in shots[:4]]
    w, h = images[0].size
    top = Image.open(plot).convert("RGB").resize((2 * h, 2 * h))
    sheet = Image.new("RGB", (2 * w + 2 * h, 2 * h), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for k, (img, shot) in enumerate(zip(images, shots)):
        x, y = (k % 2) * w, (k // 2) * h
        sheet.paste(img, (x, y))
        draw.text((x + 8, y + 6), shot.stem.replace("_", " "), fill=(255, 255, 255))
    sheet.paste(top, (2 * w, 0))
    sheet.save(path)
    return path


# --- the run ---------------------------------------------------------------------------------

def run(bpy, out: Path, frames: int = 300, renders: int = 4, log=print) -> list[str]:
    scene = bpy.context.scene
    scene.render.fps = 30
    scene.frame_start, scene.frame_end = 1, frames
    summary = retarget_sample(out, log)

    ground = make_ground(bpy)
    add_camera_and_light(bpy)
    setup_render(bpy)
    make_target(bpy, "Target", (3.0, 3.5))
    make_target(bpy, "Flag", (-7.0, 6.0))
    make_box(bpy, "Crate", (-1.5, -1.0), (4.0, 1.0), angle=0.3)
    make_box(bpy, "Wall", (-5.0, 2.5), (1.0, 4.0))

    characters = []
    for i, x in enumerate((-6.0, -1.0, 3.5)):
        scene.cursor.location = (x, -7.5, 0.0)
        bpy.ops.voiceanim.add_character(name=f"Character {i + 1}")
        character = bpy.context.view_layer.objects.active
        characters.append(character)
        colour = [(0.12, 0.31, 0.78, 1.0), (0.08, 0.59, 0.24, 1.0), (0.59, 0.16, 0.67, 1.0)][i]
        for child in character.children:
            if child.type == 'MESH':
                child.data.materials.clear()
                child.data.materials.append(_material(bpy, f"Character {i + 1}", colour))
    log(f"added {len(characters)} characters: {', '.join(c.name for c in characters)}")

    nav = scene.voice_anim.nav
    nav.ground_object = ground
    nav.cell_size = 0.25

    library = _mod("voice_anim.library")
    clips = library.keywords()
    names = [o.name for o in scene.objects if o.type in {'EMPTY', 'MESH'} and o.name != "Ground"]
    summary += queue_spoken_commands(bpy, out, names, clips, log)

    result = bpy.ops.voiceanim.bake_simulation()
    log(f"bake_simulation: {result}; {nav.last_report}")
    paths = baked_paths(bpy, characters)
    sep = min_separation(paths)
    radius = nav.radius
    summary.append(f"closest approach between characters: {sep:.2f} m "
                   f"(radius {radius:.2f} m: {'no collision' if sep >= 2 * radius - 1e-6 else 'COLLISION'})")
    for obj in characters:
        frames_, loc = paths[obj.name]
        walked = float(np.linalg.norm(np.diff(loc[:, :2], axis=0), axis=1).sum())
        summary.append(f"{obj.name}: walked {walked:.1f} m, ends at ({loc[-1, 0]:.1f}, {loc[-1, 1]:.1f}, "
                       f"{loc[-1, 2]:.2f}); status: {obj.voice_anim.nav.status or 'ok'}")
    plot = plot_top_view(bpy, paths, out / "paths.png")
    summary.append(f"top view of the paths: {plot}")
    step = max(1, frames // max(1, renders))
    shots = render_frames(bpy, out, list(range(1, frames + 1, step))[:renders])
    summary.append(f"rendered {len(shots)} frames into {out / 'frames'}")
    if len(shots) >= 4:
        summary.append(f"overview picture: {contact_sheet(shots, plot, out / 'overview.png')}")
    return summary
