"""Synthesize the demo script's recordings (``demo/voice/*.wav``) with espeak-ng.

    .venv/bin/python scripts/make_demo_voice.py [demo/script.json]

For every command with a "wav" and a "text", speaks the text into that file (16 kHz mono
16-bit, via sox), cycling through a few espeak-ng voices so the demo hears more than one
speaker. The WAVs are committed: ``./run demo`` uses them as they are; run this only after
changing the script.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VOICES = ("en-us", "en-gb", "en-us+m3")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    script = Path(argv[0]) if argv else ROOT / "demo" / "script.json"
    for tool in ("espeak-ng", "sox"):
        if shutil.which(tool) is None:
            raise SystemExit(f"{tool} is missing: apt-get install {tool}")
    commands = json.loads(script.read_text(encoding="utf-8"))["commands"]
    spoken = [c for c in commands if c.get("wav") and c.get("text")]
    with tempfile.TemporaryDirectory() as tmp:
        for i, cmd in enumerate(spoken):
            out = script.parent / cmd["wav"]
            out.parent.mkdir(parents=True, exist_ok=True)
            raw = Path(tmp) / "raw.wav"
            voice = VOICES[i % len(VOICES)]
            subprocess.run(["espeak-ng", "-v", voice, "-s", "150", "-w", str(raw), cmd["text"]],
                           check=True)
            # 0.3 s of silence either side, as a person pausing around a command
            subprocess.run(["sox", str(raw), "-r", "16000", "-c", "1", "-b", "16", str(out),
                            "pad", "0.3", "0.3"], check=True)
            print(f"{out.relative_to(ROOT)}: {cmd['text']!r} ({voice})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
