"""The headless batch CLI (bvh format, no bpy)."""
import json
import os
import shutil
import subprocess
import sys

import pytest

from devtools.paths import MOCAP as _MOCAP
from devtools.paths import ROOT
from voice_anim.cli.retarget import main, plan_outputs
from voice_anim.motion import bvh
from voice_anim.motion.rig import JOINT_NAMES

MOCAP = str(_MOCAP)


def test_batch_with_failure_report_and_mirrored_stems(tmp_path):
    a = tmp_path / "in" / "a"
    b = tmp_path / "in" / "b"
    a.mkdir(parents=True)
    b.mkdir(parents=True)
    shutil.copy(f"{MOCAP}/cmu/09_01.bvh", a / "09_01.bvh")
    shutil.copy(f"{MOCAP}/cmu/09_02.bvh", b / "09_01.bvh")  # same stem, other folder
    shutil.copy(f"{MOCAP}/truebones_zoo/Crab-dance-long.bvh", a / "crab.bvh")
    out = tmp_path / "out"
    rep = tmp_path / "report.json"
    code = main(["--out", str(out), "--report", str(rep), "--quiet", str(tmp_path / "in")])
    assert code == 1  # the crab fails, the rest still runs
    assert (out / "a" / "09_01.bvh").exists() and (out / "b" / "09_01.bvh").exists()
    report = json.loads(rep.read_text())
    by = {os.path.relpath(e["input"], tmp_path): e for e in report["files"]}
    assert by["in/a/crab.bvh"]["status"] == "failed" and "humanoid" in by["in/a/crab.bvh"]["error"]
    ok = by["in/a/09_01.bvh"]
    assert ok["status"] == "ok" and ok["frames"] == 149 and "bone_dir_mean_deg" in ok["metrics"]
    m = bvh.read_bvh(str(out / "a" / "09_01.bvh"))
    assert m.names == list(JOINT_NAMES) and m.frame_time == pytest.approx(0.0083333, rel=1e-4)
    # no overwrite without --force
    before = (out / "a" / "09_01.bvh").stat().st_mtime_ns
    assert main(["--out", str(out / "a"), "--quiet", str(a / "09_01.bvh")]) == 1
    assert (out / "a" / "09_01.bvh").stat().st_mtime_ns == before
    assert main(["--out", str(out / "a"), "--quiet", "--force", "--fps", "30", str(a / "09_01.bvh")]) == 0
    assert bvh.read_bvh(str(out / "a" / "09_01.bvh")).frame_time == pytest.approx(1 / 30, rel=1e-4)


def test_plan_outputs_unique():
    outs = plan_outputs(["/x/a/w.bvh", "/x/b/w.bvh", "/x/c/z.bvh"], "O", "bvh")
    assert outs == [os.path.join("O", "a", "w.bvh"), os.path.join("O", "b", "w.bvh"), os.path.join("O", "z.bvh")]


def test_module_entry_point_jobs_and_mapping(tmp_path):
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "voice_anim", "retarget", "--out", str(out), "--jobs", "2",
                        "--mapping", "cmu", f"{MOCAP}/cmu/09_01.bvh", f"{MOCAP}/cmu/09_02.bvh"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "2/2" in r.stderr  # progress bar
    assert sorted(os.listdir(out)) == ["09_01.bvh", "09_02.bvh"]


def test_bad_inputs():
    assert main(["--quiet", "/nonexistent/none.bvh"]) == 1


def test_fbx_without_bpy_is_a_clear_error(tmp_path):
    code = ("import sys; sys.modules['bpy'] = None\n"
            "from voice_anim.cli.retarget import main\n"
            f"sys.exit(main(['--quiet', '--format', 'fbx', '--out', {str(tmp_path)!r}, "
            f"'{MOCAP}/cmu/09_01.bvh']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 1
    assert "needs Blender's bpy" in r.stderr and "--format bvh works without it" in r.stderr
