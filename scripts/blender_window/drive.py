"""Drive a real Blender window (under Xvfb) through the Voice Anim workflow; ./run test-blender.

Run inside Blender with a window and event simulation::

    blender --enable-event-simulate --window-geometry 0 0 1600 1000 \
        --python drive.py -- --out DIR [--voice] [--frames N]

Everything happens in ``bpy.app.timers`` steps (a generator: each ``yield`` is the delay in
seconds before the next step), so Blender's event loop runs between steps: the window redraws,
the timeline plays, the modal operator gets its TIMER events and the simulated key presses.

Checks, in order (each one recorded with its time; later checks go on after a failure):

* ``addon``: the installed extension is enabled (``bl_ext.user_default.voice_anim``);
* ``sidebar_tab``: the 3D viewport sidebar shows the "Voice Anim" tab, opened by simulated
  clicks on the tab strip (``Region.active_panel_category`` is read-only);
* ``scene_setup``: two characters and a target through ``bpy.ops.voiceanim.*``;
* ``typed_commands``: "select all", "go to the target" through Send (the typed-command
  operator) land in the scene's command queue;
* ``run_live_enter``: Run Live (``voiceanim.simulate``, modal) with timeline playback, an
  obstacle added mid-run, ended with a simulated Enter: the roots moved and were keyed;
* ``run_live_esc``: a second run, a command and an obstacle mid-run, ended with a simulated
  ESC: the scene is as it was before the run;
* ``bake_performance``, ``export_glb``, ``export_fbx``: the Simulate panel's Bake Performance and
  the Export panel's Export Performance, checked (``drive_export.py``);
* ``sidebar_tour_1x``, ``sidebar_tour_1.5x``: screenshots of the whole tab, page by page
  (simulated wheel scrolling), at UI scale 1 and 1.5, with the DEFAULT_CLOSED sub-panels
  registered open (``--no-expand`` leaves them closed);
* ``labels_fit_1x``, ``labels_fit_1.5x``: every text the panels drew during that tour fits its
  column (``fit_check.py``: panels/text.py records text, column width, blf width);
* ``baked_panels_1x``, ``baked_panels_1.5x``, ``clear_performance``: the Simulate and Export
  panels drew the baked state during the tour; Clear Baked Keys takes it back (``drive_export.py``);
* ``alsa_microphone`` (with ``--voice``): sounddevice reads the recording's exact samples from
  ALSA's default capture device;
* ``voice`` (with ``--voice``): Start Listening on the default microphone (an ALSA ``file``
  capture device playing a demo recording, set up by run.sh), the spoken command reaches the
  scene's command queue, and a short bake moves the character. On a Blender whose Python has
  no pocketsphinx wheel (3.14) the default engine is not bundled: that refusal is recorded as an
  expected failure, anything else as a failure;
* ``python_errors``: no Python traceback was printed meanwhile (panel draw functions, operators,
  timers: Blender prints them and goes on, so nothing else would notice).

Screenshots (ImageMagick ``import -window root``; Blender's own screenshot is black under Xvfb)
and ``result.json`` go to ``--out``. Blender then quits; the exit status is 0 when every check
passed or failed as expected, else 1.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
import traceback

import bpy


def _sibling(name):
    """A module next to this file (Blender's --python puts no folder of ours on sys.path)."""
    spec = importlib.util.spec_from_file_location(
        name, os.path.join(os.path.dirname(os.path.abspath(__file__)), f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


fit_check, drive_export, state = _sibling("fit_check"), _sibling("drive_export"), _sibling("scene_state")
root_keys, scene_state, state_diff = state.root_keys, state.scene_state, state.state_diff

EXT = "bl_ext.user_default.voice_anim"
TAB = "Voice Anim"
XFAIL_VOICE = ("pocketsphinx publishes no wheel for this Blender's Python (3.14), so the default "
               "English engine is not bundled there; the sidebar says so")
XFAIL_SYMPTOMS = ("publishes no wheel for Python",)


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="drive.py")
    p.add_argument("--out", required=True, help="folder for screenshots and result.json")
    p.add_argument("--frames", type=int, default=30, help="frames per live run (keep it short: "
                   "software GL draws a few frames per second)")
    p.add_argument("--voice", action="store_true", help="also run the microphone check")
    p.add_argument("--voice-timeout", type=float, default=40.0)
    p.add_argument("--mic-raw", default="/va/mic.raw", help="the raw 16 kHz mono s16 file the "
                   "ALSA default capture device plays (to check sounddevice reads it)")
    p.add_argument("--no-expand", action="store_true", help="leave DEFAULT_CLOSED sub-panels "
                   "closed in the sidebar tour")
    p.add_argument("--step-timeout", type=float, default=120.0,
                   help="seconds a live run may take before it is given up")
    return p.parse_args(argv)


ARGS = parse_args()
os.makedirs(ARGS.out, exist_ok=True)
T0 = time.perf_counter()
RESULT = {
    "blender": bpy.app.version_string,
    "python": sys.version.split()[0],
    "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
    "checks": [],
    "screenshots": [],
}


# -- Python errors --------------------------------------------------------------------------
class _StderrTee:
    """sys.stderr that also keeps what is written: Blender prints the tracebacks of panel draw
    functions, operators, timers and handlers there (PyErr_Print) and goes on."""

    def __init__(self, stream):
        self.stream = stream
        self.text = []

    def write(self, data):
        self.text.append(data)
        return self.stream.write(data)

    def flush(self):
        self.stream.flush()

    def __getattr__(self, name):
        return getattr(self.stream, name)


STDERR = _StderrTee(sys.stderr)
sys.stderr = STDERR


def python_errors():
    """{last traceback line: count} of what was printed to stderr, plus where it was raised."""
    text = "".join(STDERR.text)
    found = {}
    for block in text.split("Traceback (most recent call last):")[1:]:
        lines = [ln for ln in block.splitlines() if ln.strip()]
        files = [ln.strip() for ln in lines if ln.strip().startswith("File ")]
        last = next((ln.strip() for ln in lines if not ln.startswith(" ")), lines[-1].strip()
                    if lines else "?")
        where = files[-1] if files else ""
        entry = found.setdefault(last, {"count": 0, "where": where})
        entry["count"] += 1
    return found


# -- helpers --------------------------------------------------------------------------------
def log(msg):
    print(f"[drive {time.perf_counter() - T0:6.1f}s] {msg}", flush=True)


def ext(name):
    """A module of the installed extension, e.g. ext('operators.command_queue')."""
    import importlib
    return importlib.import_module(f"{EXT}.{name}")


def window():
    return bpy.context.window_manager.windows[0]


def view3d():
    win = window()
    area = next(a for a in win.screen.areas if a.type == 'VIEW_3D')
    region = next(r for r in area.regions if r.type == 'WINDOW')
    return win, area, region


def override():
    win, area, region = view3d()
    return bpy.context.temp_override(window=win, screen=win.screen, area=area, region=region)


def op(_op_name, *args, **kwargs):
    """Call bpy.ops.<_op_name> in the 3D viewport's context; returns the result set."""
    fn = bpy.ops
    for part in _op_name.split("."):
        fn = getattr(fn, part)
    with override():
        return fn(*args, **kwargs)


def redraw():
    for win in bpy.context.window_manager.windows:
        for area in win.screen.areas:
            area.tag_redraw()


def screenshot(name):
    path = os.path.join(ARGS.out, f"{len(RESULT['screenshots']) + 1:02d}_{name}.png")
    started = time.perf_counter()
    proc = subprocess.run(["import", "-window", "root", path], capture_output=True, text=True,
                          timeout=60)
    entry = {"file": os.path.basename(path), "seconds": round(time.perf_counter() - started, 2)}
    if proc.returncode != 0:
        entry["error"] = proc.stderr.strip()[-300:]
    RESULT["screenshots"].append(entry)
    log(f"screenshot {path} ({entry})")
    return path


def characters():
    return list(ext("operators.navigation.scene_io").characters(bpy.context.scene))


class CheckError(Exception):
    pass


def expect(cond, message):
    if not cond:
        raise CheckError(message)


def run_check(name, gen_fn, xfail=None):
    """Run one check (a generator of delays); record ok/failed, details and time."""
    entry = {"name": name, "ok": False, "seconds": None, "detail": ""}
    RESULT["checks"].append(entry)
    log(f"== {name}")
    started = time.perf_counter()
    try:
        detail = yield from gen_fn()
        entry["ok"] = True
        entry["detail"] = detail or ""
    except Exception as err:  # noqa: BLE001 - every failure goes into the result
        entry["detail"] = f"{type(err).__name__}: {err}"
        if not isinstance(err, CheckError):
            entry["traceback"] = traceback.format_exc()[-2500:]
        if xfail is not None:
            reason = xfail(entry["detail"])
            if reason:
                entry["expected_failure"] = True
                entry["xfail_reason"] = reason
    entry["seconds"] = round(time.perf_counter() - started, 2)
    mark = "ok" if entry["ok"] else ("XFAIL" if entry.get("expected_failure") else "FAILED")
    log(f"   {name}: {mark} ({entry['seconds']} s) {entry['detail'][:300]}")
    return entry["ok"]


def wait_until(cond, timeout, step=0.1):
    """Yield until cond() is true; returns whether it became true within timeout."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if cond():
            return True
        yield step
    return cond()


def click(win, x, y):
    win.event_simulate(type='MOUSEMOVE', value='NOTHING', x=x, y=y)
    win.event_simulate(type='LEFTMOUSE', value='PRESS', x=x, y=y)
    win.event_simulate(type='LEFTMOUSE', value='RELEASE', x=x, y=y)


def key(win, type_, x, y):
    win.event_simulate(type='MOUSEMOVE', value='NOTHING', x=x, y=y)
    win.event_simulate(type=type_, value='PRESS', x=x, y=y)
    win.event_simulate(type=type_, value='RELEASE', x=x, y=y)


def center(region):
    return region.x + region.width // 2, region.y + region.height // 2


# -- checks ---------------------------------------------------------------------------------
def check_addon():
    import addon_utils
    if EXT not in bpy.context.preferences.addons:
        addon_utils.enable(EXT, default_set=True, handle_error=None)
    expect(EXT in bpy.context.preferences.addons, f"{EXT} is not enabled")
    expect(hasattr(bpy.types.Scene, "voice_anim"), "Scene.voice_anim is not registered")
    expect(hasattr(bpy.ops.voiceanim, "simulate"), "voiceanim.simulate is missing")
    mod = sys.modules[EXT]
    yield 0.2
    return f"{EXT} from {os.path.dirname(mod.__file__)}"


def check_sidebar_tab():
    win, area, _region = view3d()
    area.spaces.active.show_region_ui = True
    redraw()
    yield 1.0
    ui = next(r for r in area.regions if r.type == 'UI')
    expect(ui.width > 50, f"the sidebar did not open (width {ui.width})")
    if ui.active_panel_category == TAB:
        return "already on the tab"
    scale = bpy.context.preferences.system.ui_scale
    step = max(6, int(10 * scale))
    tried = 0
    # The tabs are a vertical strip on the sidebar's outer (right) edge; try the inner edge too.
    for x in (ui.x + ui.width - int(9 * scale), ui.x + int(9 * scale)):
        for y in range(ui.y + ui.height - int(12 * scale), ui.y + int(12 * scale), -step):
            click(win, x, y)
            tried += 1
            yield 0.12
            if ui.active_panel_category == TAB:
                # park the mouse over the viewport so no tooltip covers the sidebar
                mx, my = center(view3d()[2])
                win.event_simulate(type='MOUSEMOVE', value='NOTHING', x=mx, y=my)
                redraw()
                yield 0.5
                return f"clicked the tab at ({x}, {y}) after {tried} clicks; sidebar {ui.width} px"
    raise CheckError(f"no click on the tab strip opened '{TAB}' ({tried} clicks; now on "
                      f"'{ui.active_panel_category}')")


def check_scene_setup():
    scene = bpy.context.scene
    for obj in list(scene.objects):   # the default cube, camera and light
        bpy.data.objects.remove(obj)
    scene.frame_start, scene.frame_end, scene.frame_current = 1, 250, 1
    for i, y in enumerate((-1.0, 1.0)):
        scene.cursor.location = (-4.0, y, 0.0)
        expect(op("voiceanim.add_character", name=f"Hero {i + 1}") == {'FINISHED'},
               "add_character did not finish")
        yield 0.1
    scene.cursor.location = (4.0, 0.0, 0.0)
    expect(op("voiceanim.add_target", name="Target") == {'FINISHED'}, "add_target did not finish")
    scene.cursor.location = (0.0, 0.0, 0.0)
    chars = characters()
    expect(len(chars) == 2, f"{len(chars)} characters, expected 2")
    expect("Target" in scene.objects, "no Target object")
    # frame the scene in the viewport
    _win, area, region = view3d()
    r3d = area.spaces.active.region_3d
    r3d.view_location = (0.0, 0.0, 0.5)
    r3d.view_distance = 14.0
    redraw()
    yield 1.0
    screenshot("scene_setup")
    return f"characters {[c.name for c in chars]}, target at (4, 0)"


def send(text):
    scene = bpy.context.scene
    scene.voice_anim.voice.typed_command = text   # the Voice panel's command field
    redraw()
    result = op("voiceanim.send_text_command")
    expect(result == {'FINISHED'}, f"Send {text!r}: {result}")


def check_typed_commands():
    scene = bpy.context.scene
    before = len(scene.voice_anim.commands.items)
    for text in ("select all", "go to the target"):
        send(text)
        yield 0.3
    items = [json.loads(i.payload) for i in scene.voice_anim.commands.items][before:]
    actions = [c.get("action") for c in items]
    expect(len(items) == 2, f"queue got {items}")
    expect(actions[-1] == "go_to", f"last queued command {items[-1]}")
    hist = [h.text for h in scene.voice_anim.voice.history]
    redraw()
    yield 0.5
    screenshot("typed_commands")
    return f"queued {items}; history {hist[:2]}"


def _live_run(name, end_key, frames, mid_run):
    """Start Run Live, play until `frames` frames, call mid_run() halfway, press end_key."""
    scene = bpy.context.scene
    win, _area, region = view3d()
    scene.frame_current = scene.frame_start
    with override():
        expect(bpy.ops.voiceanim.simulate.poll(), "Simulate's poll failed (no window?)")
        result = bpy.ops.voiceanim.simulate('INVOKE_DEFAULT')
    expect(result == {'RUNNING_MODAL'}, f"Run Live returned {result}")
    started = time.perf_counter()
    yield 0.2
    playing = any(s.is_animation_playing for s in bpy.data.screens)
    expect(playing, "the timeline is not playing after Run Live")
    first = scene.frame_current
    half = first + frames // 2
    done_mid = False
    shot = False
    while scene.frame_current < first + frames:
        if time.perf_counter() - started > ARGS.step_timeout:
            raise CheckError(f"timeline reached only frame {scene.frame_current} of "
                              f"{first + frames} in {ARGS.step_timeout} s")
        if not done_mid and scene.frame_current >= half:
            mid_run()
            done_mid = True
        if done_mid and not shot and scene.frame_current >= half + 4:
            screenshot(f"{name}_running")
            shot = True
        yield 0.1
    last = scene.frame_current
    elapsed = time.perf_counter() - started
    x, y = center(region)
    key(win, end_key, x, y)
    ok = yield from wait_until(lambda: not any(s.is_animation_playing for s in bpy.data.screens),
                               10.0)
    yield 0.5
    expect(ok, f"still playing after {end_key}")
    return first, last, elapsed


def check_run_live_enter():
    scene = bpy.context.scene
    chars = characters()
    start = {c.name: tuple(c.location) for c in chars}

    def mid_run():
        scene.cursor.location = (0.0, 0.0, 0.0)   # on the way to the target
        expect(op("voiceanim.add_obstacle", size=1.0) == {'FINISHED'}, "add_obstacle failed")

    first, last, elapsed = yield from _live_run("run_enter", 'RET', ARGS.frames, mid_run)
    fps = (last - first) / elapsed if elapsed > 0 else 0.0
    yield 0.5
    screenshot("run_enter_done")
    details = []
    for c in chars:
        keys = root_keys(c)
        loc = [keys.get(("location", i), []) for i in range(3)]
        ad = c.animation_data
        expect(loc[0] and loc[1], f"{c.name}: no location keys on its action "
                                  f"({ad.action.name if ad and ad.action else None})")
        n = len(loc[0])
        expect(n >= (last - first) // 2, f"{c.name}: only {n} location keys for frames "
                                         f"{first}..{last}")
        x0, x1 = loc[0][0][1], loc[0][-1][1]
        y0, y1 = loc[1][0][1], loc[1][-1][1]
        moved = ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
        expect(moved > 0.3, f"{c.name}: the keyed root moved only {moved:.3f} m "
                            f"({x0:.2f},{y0:.2f}) -> ({x1:.2f},{y1:.2f})")
        details.append(f"{c.name}: {n} keys, root moved {moved:.2f} m from {start[c.name][:2]}")
    obstacles = ext("operators.navigation.scene_io").obstacle_objects(scene)
    expect(len(obstacles) >= 1, "the obstacle added mid-run is gone")
    return (f"frames {first}..{last} in {elapsed:.1f} s ({fps:.1f} fps live); "
            + "; ".join(details))


def check_run_live_esc():
    scene = bpy.context.scene
    scene.frame_current = scene.frame_start
    yield 0.3
    before = scene_state()
    send("turn left")
    queued = scene_state()
    added = []

    def mid_run():
        scene.cursor.location = (2.0, 1.5, 0.0)
        expect(op("voiceanim.add_obstacle", size=0.8) == {'FINISHED'}, "add_obstacle failed")
        added.append(bpy.context.active_object.name)
        send("walk")

    first, last, elapsed = yield from _live_run("run_esc", 'ESC', max(10, ARGS.frames // 2),
                                                mid_run)
    yield 0.5
    screenshot("run_esc_done")
    after = scene_state()
    # The obstacle the user added mid-run is the user's, not the run's: it stays (and is the
    # only difference allowed), like the commands queued before the run.
    for name in added:
        after["objects"].pop(name, None)
    diff = state_diff(queued, after)
    expect(not diff, "not restored after ESC: " + "; ".join(diff[:8]))
    return (f"frames {first}..{last} in {elapsed:.1f} s, restored (queue before the run: "
            f"{len(queued['queue'])} item(s), {len(before['queue'])} before 'turn left')")


def _voice_xfail(detail):
    if any(s in detail for s in XFAIL_SYMPTOMS):
        return XFAIL_VOICE
    return None


def check_voice():
    scene = bpy.context.scene
    prefs = bpy.context.preferences.addons[EXT].preferences
    prefs.engine = 'POCKETSPHINX'
    prefs.language = 'EN'
    prefs.mode = 'CONTINUOUS'
    settings = scene.voice_anim.voice
    settings.source = 'MICROPHONE'
    # a fresh start: the previous runs' keys off, characters back at their start, one selected
    op("voiceanim.clear_baked")
    scene.frame_current = 1
    chars = characters()
    expect(chars, "no characters")
    hero = chars[0]
    start = tuple(hero.location)
    for c in chars:
        c.select_set(c is hero)
    bpy.context.view_layer.objects.active = hero
    scene.voice_anim.commands.items.clear()
    result = op("voiceanim.start_listening")
    expect(result == {'FINISHED'}, f"Start Listening: {result} ({settings.status})")
    redraw()
    listening = ext("operators.voice.listening")
    started = time.perf_counter()

    def voice_items():
        return [i for i in scene.voice_anim.commands.items if i.source == 'voice']

    def done():
        return voice_items() or not listening.controller.listening
    shot = False
    end = time.perf_counter() + ARGS.voice_timeout
    while not done() and time.perf_counter() < end:
        if not shot and time.perf_counter() - started > 3.0:
            screenshot("voice_listening")
            shot = True
        yield 0.1
    latency = time.perf_counter() - started
    status = settings.status
    hist = [(h.text, round(h.confidence, 2), h.note) for h in settings.history][:3]
    items = voice_items()
    screenshot("voice_result")
    if listening.controller.listening:
        op("voiceanim.stop_listening")
    expect(items, f"no voice command reached the queue in {latency:.1f} s; status "
                  f"{status!r}; history {hist}")
    commands = [json.loads(i.payload) for i in items]
    # the command moves the character: bake a few frames (same stepping as Run Live)
    result = op("voiceanim.bake_simulation", use_scene_range=False, frame_start=1,
                frame_end=1 + ARGS.frames)
    expect(result == {'FINISHED'}, f"bake after the voice command: {result}")
    keys = root_keys(hero)
    xs, ys = keys.get(("location", 0), []), keys.get(("location", 1), [])
    expect(xs and ys, f"{hero.name}: no location keys after the bake")
    moved = ((xs[-1][1] - xs[0][1]) ** 2 + (ys[-1][1] - ys[0][1]) ** 2) ** 0.5
    expect(moved > 0.3, f"{hero.name} moved only {moved:.3f} m after {commands}")
    yield 0.5
    return (f"heard {hist[:1]} -> {commands} after {latency:.1f} s; {hero.name} moved "
            f"{moved:.2f} m from {start[:2]}")


def check_alsa_microphone():
    """sounddevice (the extension's wheel) reads the demo recording from ALSA's default device."""
    import numpy as np
    import sounddevice as sd
    expect(os.path.isfile(ARGS.mic_raw), f"no {ARGS.mic_raw}")
    want = np.fromfile(ARGS.mic_raw, np.int16)
    dev = sd.query_devices(kind='input')
    n = min(len(want), 16000 * 3)
    got = sd.rec(n, samplerate=16000, channels=1, dtype='int16', blocking=False)
    yield from wait_until(lambda: sd.get_stream().active is False, 10.0)
    sd.wait()
    got = got[:, 0]
    loud = int(np.abs(got).mean())
    expect(loud > 50, f"the default input device delivered silence (mean |x| {loud})")
    same = bool(np.array_equal(got[:n], want[:n]))
    expect(same, "the default input device does not deliver the recording's samples")
    return (f"default input {dev['name']!r} ({dev['hostapi']} host API): {n} samples read, "
            f"identical to {os.path.basename(ARGS.mic_raw)} (mean |x| {loud})")


def _sidebar():
    _win, area, _r = view3d()
    return next(r for r in area.regions if r.type == 'UI')


def check_sidebar_tour(scale):
    """Screenshots of the whole Voice Anim tab, page by page (wheel scrolling), at a UI scale,
    stitched into one picture; every text the panels drew is recorded for check_labels_fit."""
    def gen():
        prefs = bpy.context.preferences
        if scale == 1.0:
            _tour_scene()
        prefs.view.ui_scale = scale
        text = ext("panels.text")
        text.start_recording()
        redraw()
        yield 1.5
        win, _area, _r = view3d()
        ui = _sidebar()
        expect(ui.active_panel_category == TAB, f"the sidebar shows {ui.active_panel_category!r}")
        # the panels' left margin: over no widget, so the wheel scrolls the region (over a
        # list, it would scroll the list)
        x = ui.x + max(3, int(4 * scale))
        y = ui.y + ui.height // 2
        # back to the top
        for _ in range(40):
            win.event_simulate(type='WHEELUPMOUSE', value='PRESS', x=x, y=y)
        yield 0.8
        pages, shots = 0, []
        top = lambda: ui.view2d.region_to_view(0, ui.height)[1]   # noqa: E731
        first = top()
        while pages < 12:
            pages += 1
            redraw()
            yield 0.6   # the last wheel step drawn before the picture (the stitch needs it)
            shots.append((screenshot(f"sidebar_{scale:g}x_page{pages}"), first - top()))
            start = top()
            moved = 0.0
            for _ in range(30):   # scroll about 80 % of a page
                win.event_simulate(type='WHEELDOWNMOUSE', value='PRESS', x=x, y=y)
                yield 0.15
                moved = start - top()
                if moved >= 0.8 * ui.height:
                    break
            if moved < 1.0:
                break   # at the bottom
        width = ui.width
        RESULT.setdefault("labels", {})[f"{scale:g}x"] = text.stop_recording()
        tabs = int(24 * scale)   # the tab strip on the right edge stays out of the picture
        box = (ui.x, window().height - ui.y - ui.height, ui.width - tabs, ui.height)
        error = fit_check.stitch(shots, box, os.path.join(ARGS.out, f"sidebar_{scale:g}x.png"))
        for _ in range(40):
            win.event_simulate(type='WHEELUPMOUSE', value='PRESS', x=x, y=y)
        yield 0.8   # handled while x is still over the sidebar (it narrows at scale 1)
        prefs.view.ui_scale = 1.0
        redraw()
        yield 0.8
        return (f"{pages} page(s), sidebar {width} px wide at {scale:g}x; stitched "
                f"sidebar_{scale:g}x.png" + (f" FAILED: {error}" if error else ""))
    return gen


def _tour_scene():
    """What the tour shows besides the run: a character active (its boxes), the mapping table
    and a clip with no keyword (Auto Map and Import of the staged CMU file)."""
    hero = characters()[0]
    hero.select_set(True)
    bpy.context.view_layer.objects.active = hero
    found = sorted(f for f in os.listdir("/va/mocap") if f.endswith(".bvh"))[:1] \
        if os.path.isdir("/va/mocap") else []
    for path in (os.path.join("/va/mocap", f) for f in found):
        bpy.context.scene.voice_anim.retarget.source_file = path
        op("voiceanim.mapping_auto")
        op("voiceanim.import_bvh", filepath=path)


def check_labels_fit(scale):
    """Every text the panels drew during the tour at ``scale`` fits its column (blf widths)."""
    def gen():
        yield 0.0
        records = RESULT.get("labels", {}).get(f"{scale:g}x")
        expect(records, f"no texts recorded at {scale:g}x (the tour failed?)")
        result = fit_check.verdict(records)
        expect(not result["truncated"], fit_check.describe(result))
        return fit_check.describe(result)
    return gen


def check_python_errors():
    errors = python_errors()
    yield 0.0
    expect(not errors, f"{sum(e['count'] for e in errors.values())} Python traceback(s) "
                       "printed: " + "; ".join(f"{k} (x{v['count']}, {v['where']})"
                                               for k, v in errors.items()))
    return "no Python tracebacks printed while driving the window"


def expand_default_closed():
    """Register the Voice Anim sub-panels that start closed again without DEFAULT_CLOSED, so the
    sidebar tour shows every sub-panel expanded (the panels' open state has no Python API and
    their header positions are not exposed). Only leaf panels; the order among siblings stays."""
    names = []
    for cls in [c for c in bpy.types.Panel.__subclasses__()
                if c.__name__.startswith("VOICEANIM_PT_") and 'DEFAULT_CLOSED' in
                getattr(c, "bl_options", set())]:
        names.append(cls.__name__)
    for name in names:
        cls = getattr(bpy.types, name)
        bpy.utils.unregister_class(cls)
        cls.bl_options = set(cls.bl_options) - {'DEFAULT_CLOSED'}
        bpy.utils.register_class(cls)
    return names


# -- the runner -----------------------------------------------------------------------------
def steps():
    yield 2.0   # let the window come up and draw
    screenshot("startup")
    if not (yield from run_check("addon", check_addon)):
        return
    tab = yield from run_check("sidebar_tab", check_sidebar_tab)
    if not (yield from run_check("scene_setup", check_scene_setup)):
        return
    yield from run_check("typed_commands", check_typed_commands)
    yield from run_check("run_live_enter", check_run_live_enter)
    yield from run_check("run_live_esc", check_run_live_esc)
    baked = yield from drive_export.steps(run_check)
    if tab:
        for scale in (1.0, 1.5):
            yield from run_check(f"sidebar_tour_{scale:g}x", check_sidebar_tour(scale))
            yield from run_check(f"labels_fit_{scale:g}x", check_labels_fit(scale))
            yield from run_check(f"baked_panels_{scale:g}x",
                                 drive_export.check_panels(scale, RESULT.get("labels", {})))
    if baked:
        yield from run_check("clear_performance", drive_export.check_clear_performance)
    if ARGS.voice:
        yield from run_check("alsa_microphone", check_alsa_microphone)
        yield from run_check("voice", check_voice, xfail=_voice_xfail)
    yield from run_check("python_errors", check_python_errors)


def finish():
    RESULT["seconds"] = round(time.perf_counter() - T0, 2)
    failed = [c["name"] for c in RESULT["checks"]
              if not c["ok"] and not c.get("expected_failure")]
    RESULT["failed"] = failed
    RESULT["expected_failures"] = [c["name"] for c in RESULT["checks"]
                                   if c.get("expected_failure")]
    RESULT["ok"] = not failed and bool(RESULT["checks"])
    with open(os.path.join(ARGS.out, "result.json"), "w") as f:
        json.dump(RESULT, f, indent=2)
    log(f"done in {RESULT['seconds']} s: {'ok' if RESULT['ok'] else 'FAILED ' + str(failed)}")
    sys.stdout.flush()
    os._exit(0 if RESULT["ok"] else 1)   # quit_blender always exits 0


drive_export.bind(op=op, ext=ext, expect=expect, characters=characters, window=window, redraw=redraw,
                  screenshot=screenshot, scene_state=scene_state, state_diff=state_diff, log=log,
                  args=ARGS)
_gen = steps()


def _tick():
    try:
        delay = next(_gen)
    except StopIteration:
        finish()
        return None
    except Exception:  # noqa: BLE001 - a bug in the driver itself
        RESULT["driver_error"] = traceback.format_exc()[-3000:]
        log(RESULT["driver_error"])
        finish()
        return None
    return max(0.0, float(delay or 0.0))


bpy.context.preferences.use_preferences_save = False   # the profile stays as installed
bpy.context.preferences.view.show_splash = False
if not ARGS.no_expand:
    try:
        RESULT["expanded_panels"] = expand_default_closed()
    except Exception as err:  # noqa: BLE001 - the tour then shows them closed
        RESULT["expanded_panels"] = f"failed: {err}"
bpy.app.timers.register(_tick, first_interval=1.0, persistent=True)
