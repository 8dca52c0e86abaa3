"""The command-line dispatcher: ``python -m voice_anim <command> ...``.

Each verb lives in its own module of this package, imported only when used, so ``retarget``
with ``--format bvh`` never needs bpy and ``recognize`` never loads the retargeter.
"""
from __future__ import annotations

import atexit
import importlib
import os
import sys
import traceback

from .. import __version__
from ..errors import one_line, stop_signals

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


def exit_process(rc: int) -> None:
    """End a ``python -m voice_anim`` process whose verb imported bpy, without finalization.

    bpy 4.2 (checked on 4.2.23; 4.5 exits cleanly) segfaults (-11) after the interpreter's
    atexit stage once any class with a Python callback on a property (``update=`` or dynamic
    ``items=``) has been registered, even after a clean ``unregister_class``: a bare
    PropertyGroup with ``StringProperty(update=f)`` is enough, so it is bpy's bug, not the
    add-on's, and every add-on with such a property hits it. The crash comes after bpy's own
    shutdown (an atexit handler), when Python frees what is left. By then the output file is
    written and the add-on unregistered, so: flush, run the atexit handlers (Blender's exit),
    flush again and leave with ``os._exit`` and the real exit code.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def run_verb(verb: str, run, args, interrupted: str = "interrupted") -> int:
    """A verb's error boundary: ``run(args)``'s exit code; an error is one line on stderr and
    exit 1 (the traceback too with ``args.debug``); Ctrl-C or SIGTERM prints ``interrupted``
    and exits 130."""
    try:
        with stop_signals():
            return run(args)
    except KeyboardInterrupt:
        print(f"voice_anim {verb}: {interrupted}", file=sys.stderr)
        return 130
    except Exception as err:  # the boundary: one line, a traceback only with --debug
        if args.debug:
            traceback.print_exc()
        print(f"voice_anim {verb}: error: {one_line(err)}", file=sys.stderr)
        return 1
