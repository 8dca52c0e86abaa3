"""Build the extension zips with Blender's own extension tool.

``python scripts/build.py [--platform linux-x64] [--out dist]`` writes
``dist/voice_anim-<version>-<platform>.zip`` (one per platform with ``--split-platforms``).
It uses ``blender --command extension build`` when a ``blender`` binary is on PATH, and
otherwise the same tool as shipped inside the bpy wheel
(``bpy/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py``).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def blender_ext_tool() -> list[str]:
    """The command prefix that runs Blender's extension CLI."""
    blender = shutil.which("blender")
    if blender:
        return [blender, "--factory-startup", "--command", "extension"]
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("build: neither a 'blender' binary on PATH nor the bpy module is available; "
                         "run ./run build, which installs bpy into .venv")
    bpy_dir = Path(list(spec.submodule_search_locations)[0])
    tools = sorted(bpy_dir.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not tools:
        raise SystemExit(f"build: blender_ext.py not found under {bpy_dir}")
    return [sys.executable, str(tools[-1])]


def build(out_dir: Path | str = ROOT / "dist", platforms: list[str] | None = None) -> list[Path]:
    """Build one zip per platform into ``out_dir`` and return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = blender_ext_tool() + ["build", "--source-dir", str(ROOT), "--output-dir", str(out_dir),
                                "--split-platforms"]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    zips = sorted(out_dir.glob("voice_anim-*.zip"))
    if platforms:
        wanted = {p.replace("-", "_") for p in platforms}
        zips = [z for z in zips if any(z.stem.endswith(w) for w in wanted)]
    return zips


def validate(zip_path: Path | str) -> None:
    cmd = blender_ext_tool() + ["validate", str(zip_path)]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "dist"), help="output folder")
    parser.add_argument("--platform", action="append", help="only keep this platform (repeatable)")
    args = parser.parse_args(argv)
    for z in build(args.out, args.platform):
        validate(z)
        print(z)
    return 0


if __name__ == "__main__":
    sys.exit(main())
