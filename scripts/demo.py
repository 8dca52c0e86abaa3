"""``./run demo``: the main job, end to end, headless.

1. Builds the extension zip and installs it into an isolated Blender profile (``out/profile``),
   the way a user installs it.
2. Builds a scene: a ground with a ramp, three Voice Anim characters, a target.
3. Speaks commands with espeak-ng, recognizes them offline, and queues them with typed ones.
4. Bakes the simulation (the same stepping code the live modal operator runs).
5. Renders frames with Workbench and saves ``out/demo.blend``; prints what it did.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "out"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def log(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames to bake")
    parser.add_argument("--renders", type=int, default=4, help="number of frames to render")
    parser.add_argument("--out", default=str(OUT), help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    profile = out / "profile"
    if profile.exists():
        shutil.rmtree(profile)
    os.environ["BLENDER_USER_RESOURCES"] = str(profile)

    import build

    t0 = time.perf_counter()
    zips = build.build(ROOT / "dist", ["linux-x64"])
    log(f"built {zips[0].relative_to(ROOT)} ({zips[0].stat().st_size / 1e6:.1f} MB)")

    import bpy

    result = bpy.ops.extensions.package_install_files(filepath=str(zips[0]), repo="user_default",
                                                      enable_on_install=True)
    assert result == {'FINISHED'}, result
    log(f"installed into isolated profile {profile.relative_to(ROOT)}")

    bpy.ops.wm.read_factory_settings(use_empty=True)
    import addon_utils
    addon_utils.enable("bl_ext.user_default.voice_anim", default_set=True)

    import demo_scene

    summary = demo_scene.run(bpy, out, frames=args.frames, renders=args.renders, log=log)
    blend = out / "demo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    log(f"saved {blend.relative_to(ROOT)}")
    log("summary:")
    for line in summary:
        log("  " + line)
    log(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
