"""Where things are, relative to this checkout: no absolute paths.

The shared data (the mocap corpus, the voice clips) lives in ``shared/`` beside the project
folder, as ``../shared`` from the project root.
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
MOCAP = SHARED / "mocap"
VOICE = SHARED / "voice"
