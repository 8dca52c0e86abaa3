"""``python -m voice_anim <command> ...``: the command-line entry point (see :mod:`.cli`)."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
