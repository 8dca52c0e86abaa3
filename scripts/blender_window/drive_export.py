"""Bake Performance and Export Performance in the real window: drive.py's steps after the live
runs (./run test-blender). drive.py loads this file next to it and calls :func:`bind` with its
helpers, then runs these checks with its ``run_check`` (each recorded with its time):

* ``bake_performance``: the Simulate panel's Bake Performance button (``voiceanim.bake_performance``
  invoked in the 3D viewport's context with no properties, i.e. the panel's settings): FINISHED,
  and every character has ``Object.voice_anim.nav.performance``, an action with keys;
* ``export_glb``, ``export_fbx``: the Export panel's Export Performance with the properties its
  file browser gives it (a new folder in the chroot's /tmp, the format, the whole scene): exactly
  one non-empty ``<character>.glb`` / ``.fbx`` per character (with the format's magic bytes), the
  scene unchanged (drive.scene_state before and after); copies go to ``--out``/export;
* ``export_file_browser``: the button as a click runs it (invoke): Blender's file browser opens,
  a folder set in it and its Export button (``file.execute``) write one ``.fbx`` per character;
* ``baked_panels_1x``, ``baked_panels_1.5x`` (after the sidebar tour at that scale): the Simulate
  panel drew its "Baked: ..." line and the Export panel, open, its button and one
  "<character>: frames a-b" line per character (the texts panels/text.py recorded);
* ``clear_performance``: Clear Baked Keys takes the performances back (the run's NLA plays again),
  so the voice check after it starts from the scene it always had.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
import types

import bpy

D = types.SimpleNamespace()   # drive.py's helpers (op, expect, characters, ...), set by bind()

MAGIC = {"GLB": b"glTF", "FBX": b"Kaydara FBX Binary"}   # the first bytes of each format
EXTENSION = {"GLB": ".glb", "FBX": ".fbx"}


def bind(**helpers) -> None:
    """drive.py's helpers: op, ext, expect, characters, window, redraw, screenshot, scene_state,
    state_diff, args."""
    D.__dict__.update(helpers)


def _performance(obj):
    return obj.voice_anim.nav.performance


def _key_count(action) -> int:
    return D.ext("operators.navigation.bake_performance").key_count(action)


def check_bake_performance():
    """The Simulate panel's Bake Performance button, as the panel calls it (no properties)."""
    scene = bpy.context.scene
    chars = D.characters()
    D.expect(chars, "no characters")
    D.expect(not any(_performance(c) for c in chars), "a performance was baked before the button")
    started = time.perf_counter()
    result = D.op("voiceanim.bake_performance", 'INVOKE_DEFAULT')
    seconds = time.perf_counter() - started
    D.expect(result == {'FINISHED'}, f"Bake Performance returned {result}")
    yield 0.5
    details = []
    for c in chars:
        action = _performance(c)
        D.expect(action is not None, f"{c.name}: no voice_anim.nav.performance after the bake")
        count = _key_count(action)
        D.expect(count > 0, f"{c.name}: the baked performance {action.name!r} has no keys")
        lo, hi = (int(round(v)) for v in action.frame_range)
        details.append(f"{c.name}: {action.name!r} frames {lo}-{hi}, {count} keys")
    D.redraw()
    yield 0.5
    D.screenshot("bake_performance")
    nav = scene.voice_anim.nav
    every = "every frame" if nav.performance_every_frame else f"tolerance {nav.performance_tolerance:g}"
    return f"baked in {seconds:.1f} s ({every}); " + "; ".join(details)


def _check_file(path: str, fmt: str) -> int:
    """The file's size; it must exist, be non-empty and start with the format's magic bytes."""
    D.expect(os.path.isfile(path), f"{os.path.basename(path)} was not written")
    size = os.path.getsize(path)
    D.expect(size > 0, f"{os.path.basename(path)} is empty")
    with open(path, "rb") as f:
        head = f.read(len(MAGIC[fmt]))
    D.expect(head == MAGIC[fmt], f"{os.path.basename(path)} starts with {head!r}, not {MAGIC[fmt]!r}")
    return size


def check_export(fmt: str):
    """Export Performance as the Export panel's file browser runs it: the chosen folder (a new one
    in /tmp), the format, the default scope (the whole scene)."""
    def gen():
        chars = D.characters()
        D.expect(chars, "no characters")
        folder = tempfile.mkdtemp(prefix=f"voice_anim-export-{fmt.lower()}-", dir="/tmp")
        before, shown = D.scene_state(), D.window().scene.name
        started = time.perf_counter()
        result = D.op("voiceanim.export_performance", 'EXEC_DEFAULT', directory=folder + os.sep,
                      fmt=fmt, scope='SCENE')
        seconds = time.perf_counter() - started
        D.expect(result == {'FINISHED'}, f"Export Performance ({fmt}) returned {result}")
        yield 0.5
        ext_ = EXTENSION[fmt]
        files = sorted(os.listdir(folder))
        want = sorted(f"{c.name}{ext_}" for c in chars)
        D.expect(files == want, f"the folder holds {files}, expected {want}")
        sizes = {name: _check_file(os.path.join(folder, name), fmt) for name in files}
        diff = D.state_diff(before, D.scene_state())
        D.expect(not diff, f"the export changed the scene: {'; '.join(diff[:8])}")
        D.expect(D.window().scene.name == shown, f"the window shows {D.window().scene.name!r}, "
                                                 f"not {shown!r}, after the export")
        keep = os.path.join(D.args.out, "export")
        os.makedirs(keep, exist_ok=True)
        for name in files:
            shutil.copy2(os.path.join(folder, name), keep)
        return (f"{len(files)} file(s) in {folder} in {seconds:.1f} s: "
                + ", ".join(f"{n} {s / 1024:.0f} KiB" for n, s in sizes.items())
                + "; scene unchanged; copies in export/")
    return gen


def _file_browser():
    """(window, area) of an open file browser, or None."""
    for win in bpy.context.window_manager.windows:
        for area in win.screen.areas:
            if area.type == 'FILE_BROWSER':
                return win, area
    return None


def _in_browser(found, fn):
    """fn() in the file browser's context (its window's screen is a temporary one, which
    temp_override refuses as ``screen=``: it comes with the window)."""
    win, area = found
    region = next(r for r in area.regions if r.type == 'WINDOW')
    with bpy.context.temp_override(window=win, area=area, region=region):
        return fn()


def _close_browser():
    """Cancel a file browser left open (so no later screenshot shows it); whether it closed."""
    for close in (bpy.ops.file.cancel, bpy.ops.wm.window_close):
        found = _file_browser()
        if found is None:
            return True
        try:
            _in_browser(found, close)
        except (RuntimeError, TypeError) as err:
            D.log(f"closing the file browser with {close.idname()}: {err}")
        end = time.perf_counter() + 3.0
        while _file_browser() is not None and time.perf_counter() < end:
            yield 0.2
    return _file_browser() is None


def _set_directory(params, folder: str) -> None:
    try:
        params.directory = folder + os.sep
    except TypeError:   # a byte string on some versions
        params.directory = (folder + os.sep).encode()


def check_export_file_browser():
    """The Export panel's button as a click runs it: invoke opens Blender's file browser; a folder
    set in it and its Export button (``file.execute``) write one file per character (FBX, the
    button's default format)."""
    chars = D.characters()
    folder = tempfile.mkdtemp(prefix="voice_anim-export-browser-", dir="/tmp")
    result = D.op("voiceanim.export_performance", 'INVOKE_DEFAULT')
    D.expect(result == {'RUNNING_MODAL'}, f"Export Performance (invoke) returned {result}")
    end, found = time.perf_counter() + 15.0, None
    while found is None and time.perf_counter() < end:
        yield 0.2
        found = _file_browser()
    D.expect(found, "no file browser opened after the Export Performance button")
    try:
        yield 1.0
        space = found[1].spaces.active
        operator = space.active_operator
        D.expect(operator is not None and hasattr(operator, "fmt"),
                 f"the file browser runs {getattr(operator, 'bl_idname', None)!r}")
        _set_directory(space.params, folder)
        D.redraw()
        yield 1.0
        D.screenshot("export_file_browser")
        fmt, scope = operator.fmt, operator.scope   # read now: the operator is gone after execute
        D.expect(_in_browser(found, bpy.ops.file.execute) == {'FINISHED'}, "file.execute failed")
        want = sorted(f"{c.name}{EXTENSION[fmt]}" for c in chars)
        done = lambda: _file_browser() is None and sorted(os.listdir(folder)) == want   # noqa: E731
        end = time.perf_counter() + 60.0
        while not done() and time.perf_counter() < end:
            yield 0.2
        files = sorted(os.listdir(folder))
        D.expect(files == want, f"the folder chosen in the file browser holds {files}, expected {want}")
        sizes = [_check_file(os.path.join(folder, name), fmt) for name in files]
    finally:
        closed = yield from _close_browser()
    D.expect(closed, "the file browser stays open")
    return (f"the button's file browser ({fmt}, {scope}) wrote {len(files)} file(s) into "
            f"{folder}: " + ", ".join(f"{n} {s / 1024:.0f} KiB" for n, s in zip(files, sizes, strict=True)))


def check_panels(scale: float, labels: dict):
    """The texts the Simulate and Export panels drew during the sidebar tour at ``scale``."""
    def gen():
        yield 0.0
        records = labels.get(f"{scale:g}x") or []
        D.expect(records, f"no texts recorded at {scale:g}x (the tour failed?)")
        drawn = {}
        for r in records:
            drawn.setdefault(r["panel"], set()).add(r["text"])
        chars = [c.name for c in D.characters()]
        simulate, export = drawn.get("Simulate", set()), drawn.get("Export", set())
        D.expect(simulate, "the Simulate panel drew nothing")
        D.expect(export, "the Export panel drew nothing (closed?)")
        baked = [t for t in simulate if t.startswith("Baked: ")]
        D.expect(baked and all(n in baked[0] for n in chars),
                 f"the Simulate panel shows no 'Baked: {', '.join(chars)}' line: {sorted(simulate)}")
        D.expect(any(t.startswith("Export Performance") for t in export),
                 f"no Export Performance button in the Export panel: {sorted(export)}")
        missing = [n for n in chars if not any(t.startswith(f"{n}: frames ") for t in export)]
        D.expect(not missing, f"the Export panel has no 'frames' line for {missing}: {sorted(export)}")
        return (f"Simulate: {baked[0]!r}; Export: "
                + ", ".join(repr(t) for t in sorted(export)))
    return gen


def check_clear_performance():
    """Clear Baked Keys takes the baked performances back (one step: the run stays)."""
    chars = D.characters()
    result = D.op("voiceanim.clear_baked")
    D.expect(result == {'FINISHED'}, f"Clear Baked Keys returned {result}")
    yield 0.5
    left = [c.name for c in chars if _performance(c) is not None]
    D.expect(not left, f"still a baked performance on {left}")
    anim = [c.name for c in chars if not D.ext("operators.navigation.bake_performance").can_bake(c)]
    D.expect(not anim, f"the run's animation is gone from {anim}")
    return f"performances taken back from {[c.name for c in chars]}; the run plays again"


def steps(run_check):
    """bake_performance, then export_glb, export_fbx and export_file_browser (only after a bake);
    whether it baked."""
    baked = yield from run_check("bake_performance", check_bake_performance)
    if baked:
        for fmt in ("GLB", "FBX"):
            yield from run_check(f"export_{fmt.lower()}", check_export(fmt))
        yield from run_check("export_file_browser", check_export_file_browser)
    return baked
