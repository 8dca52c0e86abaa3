"""``python -m voice_anim <command> ...``: the command-line entry point (see :mod:`.cli`)."""
import sys

from .cli import main

if __name__ == "__main__":
    rc = main()
    if "bpy" in sys.modules:   # bpy 4.2 crashes in interpreter finalization: see cli/bake.exit_process
        from .cli.bake import exit_process  # only a verb that imported bpy gets here
        exit_process(rc)
    sys.exit(rc)
