"""Peak memory (RSS) of reading big inputs: ``./run python bench/bench_memory.py [--quick]``.

Generates in a temporary folder a 200 MB BVH (a CMU clip's frames repeated) and a one-hour
16 kHz WAV, then measures each reader's peak RSS in a fresh subprocess, against a baseline in
the same run (the whole file as Python floats / float64 samples, as the readers did before).
Targets: 200 MB BVH <= 1.5 GB, 1 h WAV <= 300 MB. Prints a table; never fails on numbers.
"""
import argparse
import subprocess
import sys
import tempfile
import wave
from pathlib import Path

from devtools.paths import MOCAP, ROOT

CASES = {
    "bvh: read_bvh": "from voice_anim.motion import bvh; m = bvh.read_bvh(P); print(m.n_frames)",
    "bvh: baseline (text.split, float list)":
        "import numpy as np; t = open(P).read(); v = [float(x) for x in "
        "t[t.index('Frame Time'):].split()[3:]]; a = np.array(v); print(len(a))",
    "wav: read_wav": "from voice_anim.voice import sources; print(len(sources.read_wav(P)))",
    "wav: baseline (float64 samples)":
        "import wave, numpy as np; w = wave.open(P); raw = w.readframes(w.getnframes()); "
        "x = np.frombuffer(raw, '<i2').astype(np.float64); print(len(x))",
}
TARGETS = {"bvh": 1500.0, "wav": 300.0}


def make_bvh(path: Path, mb: float) -> None:
    text = (MOCAP / "cmu" / "09_01.bvh").read_text()
    head, _, rest = text.partition("MOTION")
    frames = rest.split("\n", 3)[3].strip().splitlines()
    block = "\n".join(frames) + "\n"
    reps = max(1, int(mb * 1e6 / len(block)))
    with open(path, "w") as fh:
        fh.write(head + f"MOTION\nFrames: {reps * len(frames)}\nFrame Time: 0.008333\n")
        for _ in range(reps):
            fh.write(block)


def make_wav(path: Path, seconds: float) -> None:
    import numpy as np
    rng = np.random.default_rng(0)
    chunk = (rng.standard_normal(16000 * 60) * 500).astype("<i2").tobytes()
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
        for _ in range(int(seconds // 60)):
            w.writeframes(chunk)


def peak_mb(code: str, path: Path) -> float:
    probe = (f"P = {str(path)!r}\n{code}\nimport resource\n"
             "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        return float("nan")
    return float(out.stdout.split()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 MB BVH and 6 min WAV")
    args = ap.parse_args()
    mb, seconds = (20, 360) if args.quick else (200, 3600)
    with tempfile.TemporaryDirectory() as tmp:
        files = {"bvh": Path(tmp) / "big.bvh", "wav": Path(tmp) / "long.wav"}
        make_bvh(files["bvh"], mb)
        make_wav(files["wav"], seconds)
        sizes = {k: p.stat().st_size / 1e6 for k, p in files.items()}
        print(f"inputs: BVH {sizes['bvh']:.0f} MB, WAV {seconds / 60:.0f} min "
              f"({sizes['wav']:.0f} MB)\n")
        print("| reader | input MB | peak RSS MB | target MB |")
        print("|---|---|---|---|")
        for name, code in CASES.items():
            kind = name.split(":")[0]
            target = TARGETS[kind] * (1 if not args.quick else sizes[kind] / (mb if kind == "bvh"
                                                                            else 115.2))
            peak = peak_mb(code, files[kind])
            shown = f"{target:.0f}" if "baseline" not in name else "(baseline)"
            print(f"| {name} | {sizes[kind]:.0f} | {peak:.0f} | {shown} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
