"""Build the extension zips with Blender's own extension tool.

``python scripts/build.py [--platform linux-x64] [--out dist] [--no-wheels]`` first makes
``wheels/`` hold exactly the pinned runtime wheels (``scripts/wheels.py``; fast and offline once
they are there), then writes ``dist/voice_anim-<version>-<platform>.zip``, one per platform of
the manifest (``--split-platforms``: each zip keeps only the wheels for its platform), and
validates every zip.

It always uses the extension tool shipped inside the pinned bpy wheel
(``bpy/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py``), so a ``blender`` binary on
PATH (of whatever version, with whatever colour-management setup) neither breaks nor changes
the build; ``VOICE_ANIM_BLENDER=/path/to/blender`` picks that binary's
``--command extension`` instead, on purpose.

Zips of other versions already in the output folder are left alone and never returned; the
zips of this version are deleted before the build, so a failed build cannot leave a stale one.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

try:
    import tomllib
except ImportError:  # pragma: no cover - Python < 3.11; Blender 4.2+ and bpy need 3.11+
    tomllib = None

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = ROOT / "blender_manifest.toml"


class BuildError(RuntimeError):
    """The extension tool failed or produced something unexpected."""


def read_manifest(path: Path = MANIFEST) -> dict:
    if tomllib is None:
        raise BuildError("building needs Python 3.11+ (tomllib); use ./run build")
    with open(path, "rb") as f:
        return tomllib.load(f)


def zip_name(manifest: dict, platform: str) -> str:
    """The file name Blender's ``build --split-platforms`` writes for ``platform``."""
    return f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}.zip"


def blender_ext_tool() -> list[str]:
    """The command prefix that runs Blender's extension CLI (see the module doc)."""
    blender = os.environ.get("VOICE_ANIM_BLENDER")
    if blender:
        return [blender, "--factory-startup", "--command", "extension"]
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("build: the bpy module is not available (and VOICE_ANIM_BLENDER is not "
                         "set); run ./run build, which installs bpy into .venv")
    bpy_dir = Path(list(spec.submodule_search_locations)[0])
    tools = sorted(bpy_dir.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not tools:
        raise SystemExit(f"build: blender_ext.py not found under {bpy_dir}")
    return [sys.executable, str(tools[-1])]


def _run_tool(args: list[str], what: str) -> str:
    cmd = blender_ext_tool() + args
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    output = (result.stdout + result.stderr).strip()
    if result.returncode:
        raise BuildError(f"{what} failed (exit {result.returncode}): {' '.join(cmd)}\n{output}")
    return output


def ensure_wheels(log=None) -> None:
    """Run scripts/wheels.py's sync: wheels/ = the lock, manifest wheels list up to date."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import wheels
    finally:
        sys.path.pop(0)
    try:
        wheels.ensure(log=log or (lambda *a: print(*a, file=sys.stderr)))
    except wheels.WheelsError as exc:
        raise BuildError(f"bundled wheels: {exc}") from exc


def build(out_dir: Path | str = ROOT / "dist", platforms: list[str] | None = None,
          fetch_wheels: bool = True) -> list[Path]:
    """Build one zip per manifest platform into ``out_dir``; return those for ``platforms``.

    ``platforms`` (Blender names such as ``linux-x64``) only selects which paths are returned;
    all platforms are built, which costs little because wheels are stored, not recompressed.
    """
    if fetch_wheels:
        ensure_wheels()
    manifest = read_manifest()
    declared = list(manifest.get("platforms") or [])
    if not declared:
        raise BuildError(f"{MANIFEST.name} declares no platforms; --split-platforms needs them")
    wanted = list(platforms) if platforms else declared
    unknown = [p for p in wanted if p not in declared]
    if unknown:
        raise BuildError(f"unknown platform(s) {unknown}; the manifest declares {declared}")

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    expected = {p: out_dir / zip_name(manifest, p) for p in declared}
    for path in expected.values():  # never return a zip left over from an earlier build
        path.unlink(missing_ok=True)
    output = _run_tool(["build", "--source-dir", str(ROOT), "--output-dir", str(out_dir),
                        "--split-platforms"], "extension build")
    missing = [str(p) for p in expected.values() if not p.is_file()]
    if missing:
        raise BuildError(f"extension build did not write {missing}\n{output}")
    return [expected[p] for p in wanted]


def validate(zip_path: Path | str) -> None:
    """Blender's own ``extension validate`` on a built zip (or a source folder)."""
    _run_tool(["validate", str(zip_path)], f"extension validate {zip_path}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "dist"), help="output folder")
    parser.add_argument("--platform", action="append",
                        help="only report this platform, e.g. linux-x64 (repeatable)")
    parser.add_argument("--no-wheels", action="store_true",
                        help="debugging: skip scripts/wheels.py (wheels/ must already be complete)")
    args = parser.parse_args(argv)
    try:
        zips = build(args.out, args.platform, fetch_wheels=not args.no_wheels)
        for z in zips:
            validate(z)
            print(f"{z}  {z.stat().st_size / 1e6:.1f} MB")
    except BuildError as exc:
        print(f"build: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
