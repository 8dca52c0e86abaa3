"""The headless batch CLI with the real bpy module: ``retarget --format blend``, the path that
hands the results to the add-on's exporter (the bpy-free formats are in tests/core/)."""
import subprocess
import sys

from devtools.paths import MOCAP, ROOT


def test_blend_format_through_the_addon_exporter(tmp_path):
    """--format blend from the repository (pip bpy): the CLI loads the add-on package by path
    and hands the results to operators/batch.py."""
    r = subprocess.run([sys.executable, "-m", "voice_anim", "retarget", "--quiet", "--format", "blend",
                        "--out", str(tmp_path), str(MOCAP / "cmu" / "09_01.bvh")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "09_01.blend"
    assert out.exists() and out.stat().st_size > 10_000
    assert out.read_bytes()[:7] == b"BLENDER" or out.read_bytes()[:4] == b"\x28\xb5\x2f\xfd"  # zstd-compressed
