"""``./run demo``: the script format, its errors, and a real run whose demo.blend is
opened and checked: three characters, collision-free keyed paths that react to the obstacle
added mid-way, and the pictures."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from devtools.paths import ROOT
from tests.support.gltf import glb_animation_times, validate_glb
from voice_anim.motion import library
from voice_anim.scenario import ScriptError, load_script, parse_script

DEMO = ROOT / "demo" / "script.json"
CLIPS = library.keywords()

BASE = {
    "frames": 60,
    "characters": [{"name": "A", "at": [0, 0]}, {"name": "B", "at": [2, 0]}],
    "targets": [{"name": "Target", "at": [4, 4]}],
    "obstacles": [{"name": "Crate", "at": [-3, 2], "size": [1, 2]}],
    "commands": [{"frame": 1, "text": "go to the target"}],
}


def _text(data) -> str:
    """JSON with every list item on a line of its own (so a needle finds one line)."""
    parts = []
    for key, value in data.items():
        if isinstance(value, list):
            items = ",\n".join("    " + json.dumps(v) for v in value)
            parts.append(f'  "{key}": [\n{items}\n  ]' if value else f'  "{key}": []')
        else:
            parts.append(f"  {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def _error(data_or_text, path="s.json", **kw) -> ScriptError:
    text = data_or_text if isinstance(data_or_text, str) else _text(data_or_text)
    with pytest.raises(ScriptError) as info:
        parse_script(text, path, clips=CLIPS, **kw)
    return info.value


def test_the_shipped_script_is_valid_and_has_its_recordings():
    script = load_script(DEMO, clips=CLIPS)
    assert len(script.characters) == 3 and script.ramp is not None
    said = [c.text for c in script.commands]
    for phrase in ("walk", "go to the target", "add an obstacle", "select character two", "run",
                   "stop"):
        assert phrase in said, phrase
    assert all(c.wav is not None and c.wav.is_file() for c in script.commands)
    assert all(c.command is not None for c in script.commands)


def test_script_parses_texts_dicts_and_defaults():
    data = dict(BASE, commands=[{"frame": 1, "text": "could you go to crate please"},
                                {"frame": 5, "command": {"action": "select", "character": "all"}},
                                {"frame": 9, "text": "dance"}])
    s = parse_script(_text(data), "x.json", clips=CLIPS)
    assert [c.command for c in s.commands] == [{"action": "go_to", "target": "Crate"},
                                               {"action": "select", "character": "all"},
                                               {"action": "play", "clip": "dance"}]
    assert s.ground_size == 24.0 and s.ramp is None and s.fps == 30
    assert s.obstacles[0].size == (1.0, 2.0) and s.names() == ["Target", "Crate", "A", "B"]


@pytest.mark.parametrize("change, needle, message", [
    (lambda d: d["commands"].append({"frame": 3, "text": "fly to the moon"}), "fly to the moon",
     "'fly to the moon' is not a command"),
    (lambda d: d["commands"].append({"frame": 3, "wav": "missing/say.wav"}), "missing/say.wav",
     "WAV file not found"),
    (lambda d: d["targets"].append({"name": "Far", "at": [40, 0]}), '"Far"',
     "target 'Far' at (40, 0) is outside the ground"),
    (lambda d: d.update(characters=[]), '"characters"', "no characters"),
    (lambda d: d["commands"].append({"frame": 2, "text": "select character five"}),
     "select character five", "select character 5: the script has 2 character(s)"),
    (lambda d: d["commands"].append({"frame": 2, "command": {"action": "fly"}}), '"fly"',
     "unknown command action 'fly'"),
    (lambda d: d["commands"].append({"frame": 99, "text": "walk"}), '"frame": 99,',
     "'frame' = 99 is outside 1..60"),
    (lambda d: d["commands"].append({"frame": 2, "text": "walk", "speed": 3}), '"speed"',
     "unknown key 'speed' in a command"),
    (lambda d: d["characters"].append({"name": "A", "at": [1, 1]}), '"at": [1, 1]',
     "name 'A' is used twice (first on line 4)"),
    (lambda d: d.update(targets=[]), '"text": "go to the target"',
     "needs a target named \"Target\""),
    (lambda d: d["obstacles"][0].update(size=[0, 1]), '"size"', "size must be positive"),
])
def test_bad_scripts_name_the_line(change, needle, message):
    data = json.loads(json.dumps(BASE))
    change(data)
    text = _text(data)
    err = _error(text)
    assert message in str(err)
    assert str(err).startswith("s.json, line ")
    assert err.line == _line_of(text, needle), (err.line, str(err))


def test_bad_json_names_line_and_column():
    err = _error('{\n  "frames": 10,\n  "characters": [\n}\n')
    assert err.line == 4 and "not valid JSON" in str(err) and "column" in str(err)
    with pytest.raises(ScriptError, match="script file not found"):
        load_script("/nonexistent/script.json")


_json = st.recursive(st.none() | st.booleans() | st.integers(-5, 500) | st.floats(-50, 50)
                     | st.text(max_size=12),
                     lambda inner: st.lists(inner, max_size=4)
                     | st.dictionaries(st.sampled_from(sorted({"frames", "at", "name", "text",
                                                               "frame", "size", "command",
                                                               "characters", "targets", "wav",
                                                               "obstacles", "ground", "ramp",
                                                               "action", "x"})), inner,
                                       max_size=5), max_leaves=20)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_json)
def test_fuzz_any_json_gives_a_script_or_a_script_error(doc):
    try:
        parse_script(json.dumps(doc, indent=1), "f.json", clips=CLIPS, check_files=False)
    except ScriptError as err:
        assert str(err).startswith("f.json")


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 400), st.sampled_from(["", "{", "]", ",", '"', "\n", "x", "1e999"]))
def test_fuzz_damaged_text_gives_a_script_error(cut, junk):
    text = _text(BASE)
    cut = min(cut, len(text))
    try:
        parse_script(text[:cut] + junk + text[cut:], "f.json", clips=CLIPS, check_files=False)
    except ScriptError:
        pass


def _demo(tmp_path, *args, timeout=900):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "demo.py"), *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_demo_with_a_bad_script_writes_nothing(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    data = json.loads(json.dumps(BASE))
    data["commands"].append({"frame": 3, "text": "fly to the moon"})
    bad = tmp_path / "bad.json"
    bad.write_text(_text(data))
    r = _demo(tmp_path, "--script", str(bad), "--out", str(out), timeout=120)
    assert r.returncode == 2
    assert f"{bad}, line {_line_of(_text(data), 'fly to the moon')}" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json", "out"]
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The shipped script, baked for real with 6 preview renders (pictures are cheap)."""
    tmp = tmp_path_factory.mktemp("demo")
    out = tmp / "out"
    out.mkdir()
    (out / "old.txt").write_text("the previous run")
    r = _demo(tmp, "--out", str(out), "--renders", "6")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out, r.stdout


def test_demo_writes_every_output_and_replaces_out(demo_run):
    out, stdout = demo_run
    names = {p.name for p in out.iterdir()}
    assert {"demo.blend", "preview.gif", "contact_sheet.png", "paths.png", "summary.json"} <= names
    assert "old.txt" not in names and "profile" not in names
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out")]   # no temp left
    from PIL import Image
    gif = Image.open(out / "preview.gif")
    assert gif.n_frames == 6
    summary = json.loads((out / "summary.json").read_text())
    assert [c["name"] for c in summary["characters"]] == ["Character 1", "Character 2",
                                                         "Character 3"]
    for line in ("path", "arrived", "commands:", "closest:"):
        assert line in stdout
    heard = [c for c in summary["commands"] if c.get("recognized")]
    assert len(heard) >= len(summary["commands"]) // 2   # the real engine hears most of them


def test_demo_exports_a_glb_and_an_fbx_per_character(demo_run):
    """out/export/: per character a .glb that the Khronos validator passes with zero errors, with
    one animation named after the character over the whole take, and an .fbx with one take
    named after it."""
    out, stdout = demo_run
    summary = json.loads((out / "summary.json").read_text())
    names = [c["name"] for c in summary["characters"]]
    assert sorted(p.name for p in (out / "export").iterdir()) == sorted(
        f"{n}.{ext}" for n in names for ext in ("glb", "fbx"))
    assert [e["character"] for e in summary["exports"]] == names
    assert "baked and exported 3 performances" in stdout
    for name in names:
        glb = out / "export" / f"{name}.glb"
        issues = validate_glb(glb)
        assert issues["numErrors"] == 0, [m for m in issues["messages"] if m["severity"] == 0][:5]
        [(anim, count, first, last)] = glb_animation_times(glb)
        assert anim == name and count == summary["frames"]
        assert first == pytest.approx(1 / summary["fps"], abs=1e-5)
        assert last == pytest.approx(summary["frames"] / summary["fps"], abs=1e-5)
        stacks = re.findall(rb"([^\x00-\x1f]+)\x00\x01AnimStack", (out / "export" / f"{name}.fbx").read_bytes())
        assert stacks == [name.encode()]


def _bvh_free_check_blend(blend: Path) -> dict:
    """Open demo.blend in a fresh Blender process (no add-on) and read every character's keys."""
    code = f"""
import bpy, json, sys
bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
out = {{"characters": {{}}, "obstacles": []}}
scene = bpy.context.scene
for obj in scene.objects:
    if obj.type == 'ARMATURE' and obj.animation_data and obj.animation_data.action:
        frames, pts = [], []
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)
            frames.append(f); pts.append(list(obj.matrix_world.translation))
        out["characters"][obj.name] = {{"frames": frames, "points": pts}}
coll = bpy.data.collections.get("Voice Anim Obstacles")
for obj in coll.all_objects:
    co = [list(obj.matrix_world @ v.co) for v in obj.data.vertices]
    hide = obj.animation_data is not None
    first = scene.frame_start
    if hide:
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)
            if not obj.hide_viewport:
                first = f; break
    out["obstacles"].append({{"name": obj.name, "co": co, "first": first}})
print("JSON" + json.dumps(out))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(next(line for line in r.stdout.splitlines() if line.startswith("JSON"))[4:])


def _footprint_distance(points, co):
    """Distance from 2D points to a box obstacle, from its world vertices (rotated boxes)."""
    from voice_anim.navigation.report import box_distance
    co = np.asarray(co)[:, :2]
    edge = co[1] - co[0]
    angle = math.atan2(edge[1], edge[0])
    c, s = math.cos(angle), math.sin(angle)
    local = (co - co.mean(axis=0)) @ np.array([[c, -s], [s, c]])
    size = local.max(axis=0) - local.min(axis=0)
    return box_distance(points, co.mean(axis=0), size, angle)


def test_demo_blend_paths_are_collision_free_and_react_to_the_added_obstacle(demo_run):
    out, _ = demo_run
    data = _bvh_free_check_blend(out / "demo.blend")
    chars = data["characters"]
    assert sorted(chars) == ["Character 1", "Character 2", "Character 3"]
    pts = {n: np.asarray(c["points"]) for n, c in chars.items()}
    frames = np.asarray(chars["Character 1"]["frames"])
    for n, p in pts.items():
        assert np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum() > 5.0, n   # they move
    radius = 0.35
    names = sorted(pts)
    for i in range(3):
        for j in range(i + 1, 3):
            d = np.linalg.norm(pts[names[i]][:, :2] - pts[names[j]][:, :2], axis=1)
            assert d.min() >= 2 * radius - 0.02, (names[i], names[j], d.min())
    added = [o for o in data["obstacles"] if o["first"] > 1]
    assert len(added) == 1
    box = added[0]
    for n, p in pts.items():
        for obstacle in data["obstacles"]:
            live = frames >= obstacle["first"]
            d = _footprint_distance(p[live], obstacle["co"])
            assert d.min() >= radius - 0.05, (n, obstacle["name"], d.min())
    # It was dropped in front of character 2 (frame 45): keeping on as it went would have
    # walked into it, so character 2 replanned around it.
    p2 = pts["Character 2"]
    k = int(np.searchsorted(frames, box["first"]))
    heading = p2[k, :2] - p2[k - 10, :2]
    heading /= np.linalg.norm(heading)
    ahead = p2[k, :2] + np.outer(np.linspace(0, 3, 60), heading)
    assert _footprint_distance(ahead, box["co"]).min() < radius
    assert _footprint_distance(p2[k:, :2], box["co"]).min() >= radius - 0.05


def test_an_unreadable_recording_is_refused_with_its_line(tmp_path):
    (tmp_path / "broken.wav").write_text("not audio")
    data = dict(BASE, commands=[{"frame": 1, "wav": "broken.wav"}])
    text = _text(data)
    (tmp_path / "s.json").write_text(text)
    line = _line_of(text, "broken.wav")
    with pytest.raises(ScriptError, match=rf"s.json, line {line}: .*broken.wav: not a readable PCM"):
        load_script(tmp_path / "s.json", clips=CLIPS)


def test_a_failure_after_blender_started_leaves_out_as_it_was(tmp_path):
    """vosk has no English model here: recognition fails once the scene is built."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    wav = ROOT / "demo" / "voice" / "09_stop.wav"
    data = dict(BASE, engine="vosk", commands=[{"frame": 1, "wav": str(wav)}])
    (tmp_path / "s.json").write_text(_text(data))
    r = _demo(tmp_path, "--script", str(tmp_path / "s.json"), "--out", str(out), "--renders", "0")
    assert r.returncode == 1, r.stderr[-2000:]
    assert "no vosk model folder for language 'en'" in r.stderr
    assert "nothing written" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.json"]
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
