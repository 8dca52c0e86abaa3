"""``python -m voice_anim <command> ...``: the command-line entry point (see :mod:`.cli`)."""
import sys

from .cli import exit_process, main

if __name__ == "__main__":
    rc = main()
    if "bpy" in sys.modules:   # bpy 4.2 crashes in interpreter finalization: see exit_process
        exit_process(rc)
    sys.exit(rc)
