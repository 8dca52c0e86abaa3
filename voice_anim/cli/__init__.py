"""The command-line dispatcher: ``python -m voice_anim <command> ...``.

Each verb lives in its own module of this package, imported only when used, so ``retarget``
with ``--format bvh`` never needs bpy and ``recognize`` never loads the retargeter.
"""
from __future__ import annotations

import importlib
import sys

from .. import __version__

# command -> (module, one-line help). Each module exposes main(argv: list[str]) -> int.
COMMANDS = {
    "retarget": ("retarget", "retarget BVH files onto the Voice Anim rig"),
    "recognize": ("recognize", "recognize voice commands in WAV files"),
    "bake": ("bake", "bake a navigation scene headless (needs bpy)"),
    "listen": ("listen", "listen for voice commands, JSON events on stdout (Blender's child)"),
}


def _usage() -> str:
    lines = ["usage: python -m voice_anim <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "Run 'python -m voice_anim <command> --help' for the options of a command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        print(__version__)
        return 0
    name = argv[0]
    if name not in COMMANDS:
        print(f"voice_anim: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(f".{COMMANDS[name][0]}", __package__)
    return int(module.main(argv[1:]) or 0)

