"""glTF 2.0 binary files for the tests: the JSON chunk, the animations' sampler times, the
Khronos validator's report (npm ``gltf-validator``, which ``./run test`` installs into
``.venv/node``; ``$VOICE_ANIM_NODE_TOOLS`` says where)."""
from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

from devtools.paths import ROOT

VALIDATOR_DIR = Path(os.environ.get("VOICE_ANIM_NODE_TOOLS", ROOT / ".venv" / "node"))

_VALIDATE = ("const v = require(process.argv[1]); const fs = require('fs');"
             "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])))"
             ".then(r => console.log(JSON.stringify(r.issues)))"
             ".catch(e => { console.error(String(e)); process.exit(1); });")


def glb_json(path: Path) -> dict:
    """The JSON chunk of a .glb."""
    data = Path(path).read_bytes()
    magic, _, _ = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF", f"{path}: not a binary glTF file"
    length, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON", f"{path}: the first chunk is not JSON"
    return json.loads(data[20:20 + length])


def glb_animation_times(path: Path) -> list[tuple[str, int, float, float]]:
    """(name, keys, first, last seconds) of every animation's first sampler input."""
    doc = glb_json(path)
    out = []
    for anim in doc.get("animations", []):
        acc = doc["accessors"][anim["samplers"][0]["input"]]
        out.append((anim.get("name", ""), acc["count"], acc["min"][0], acc["max"][0]))
    return out


def validator_missing() -> str | None:
    """Why the validator cannot run here (None when it can)."""
    if shutil.which("node") is None:
        return "node is not installed (./run test installs nodejs and npm as root)"
    if not (VALIDATOR_DIR / "node_modules" / "gltf-validator").is_dir():
        return f"gltf-validator is not installed in {VALIDATOR_DIR}: ./run test installs it"
    return None


def validate_glb(path: Path) -> dict:
    """The validator's ``issues`` of ``path``: ``numErrors``, ``numWarnings``, ``messages``."""
    why = validator_missing()
    assert why is None, why
    module = VALIDATOR_DIR / "node_modules" / "gltf-validator"
    r = subprocess.run(["node", "-e", _VALIDATE, str(module), str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)
