"""Build the built-in motion library: voice_anim/library/*.bvh + index.json (CMU clips only).

    .venv/bin/python scripts/build_library.py [--mocap /work/shared/mocap/cmu]

Data: CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu (cgspeed BVH conversion).
Each clip is retargeted onto the 16-joint rig, resampled to 30 fps, trimmed to a window chosen
automatically (most stationary window for idle, largest heading change for turns, a window that
starts and ends in similar poses for loops) and written as a compact BVH. The CMU corpus here
has no wave or kick trial; the closest real trials are used and named in ``source_note``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from voice_anim import bvh, contacts, rotations as rot  # noqa: E402
from voice_anim.retarget import RetargetOptions, result_to_motion, retarget  # noqa: E402
from voice_anim.rig import RIG  # noqa: E402

OUT = os.path.join(os.path.dirname(__file__), "..", "voice_anim", "library")
FPS = 30.0
CREDIT = "CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu"

# keyword, trial, window rule, seconds, loop, note
CLIPS = [
    ("walk", "07_01", "loop", 2.2, True, "CMU 07_01 walk"),
    ("run", "09_01", "loop", 1.4, True, "CMU 09_01 run"),
    ("idle", "02_01", "still", 2.0, True, "CMU has no idle trial here: the most stationary window of 02_05 (punch/strike)"),
    ("turn_left", "09_12", "turn_left", 2.0, False, "CMU 09_12 navigate: window with the largest left heading change"),
    ("turn_right", "09_12", "turn_right", 2.0, False, "CMU 09_12 navigate: window with the largest right heading change"),
    ("jump", "02_04", "active", 2.5, False, "CMU 02_04 jump, balance"),
    ("dance", "05_02", "active", 4.0, False, "CMU 05_02 dance - expressive arms, pirouette"),
    ("wave", "02_06", "hand_high", 3.0, False, "CMU has no wave trial here: 02_06 'lift arm' window with the hand highest"),
    ("punch", "02_05", "active", 2.5, False, "CMU 02_05 punch/strike"),
    ("kick", "05_05", "foot_high", 2.5, False, "CMU has no kick trial here: 05_05 dance 'raised leg above hip height'"),
    ("bend", "02_06", "active", 3.0, False, "CMU 02_06 bend over, scoop up, rise"),
]
TRIAL_FILE = {"idle": "02_05"}


def heading(res) -> np.ndarray:
    """Yaw of the hips' left axis projected on the ground (radians, unwrapped)."""
    x = rot.qrot(res.world_rotations[:, 0], np.array([1.0, 0, 0]))
    return np.unwrap(np.arctan2(-x[:, 2], x[:, 0]))


def choose_window(res, rule: str, n: int) -> tuple[int, int]:
    F = res.n_frames
    n = min(n, F - 1)
    starts = np.arange(1, F - n)  # frame 0 of cgspeed is the T-pose
    if len(starts) == 0:
        return min(1, F - 1), F
    root = res.root_translation
    if rule == "loop":
        pose = res.local_quaternions.reshape(F, -1)
        best, arg = None, (starts[0], starts[0] + n)
        for s in starts[:: max(1, len(starts) // 60)]:
            for L in range(int(n * 0.8), min(n + int(0.3 * n), F - s)):
                d = np.abs(np.abs(np.sum((pose[s] * pose[s + L]).reshape(16, 4), -1)) - 1).sum()
                if best is None or d < best:
                    best, arg = d, (int(s), int(s + L))
        return arg
    if rule == "still":
        v = np.linalg.norm(np.diff(res.world_positions, axis=0), axis=-1).sum(-1)
        c = np.convolve(v, np.ones(n), mode="valid")[1:]
        s = int(np.argmin(c)) + 1
        return s, s + n
    if rule in ("turn_left", "turn_right"):
        h = heading(res)
        d = h[starts + n] - h[starts]
        s = int(starts[np.argmax(d) if rule == "turn_left" else np.argmin(d)])
        return s, s + n
    if rule == "hand_high":
        k = RIG.index("Right_Hand")
        y = np.maximum(res.world_positions[:, k, 1], res.world_positions[:, RIG.index("Left_Hand"), 1])
        peak = int(np.argmax(y))
    elif rule == "foot_high":
        y = np.maximum(res.world_positions[:, RIG.index("Left_Foot"), 1],
                       res.world_positions[:, RIG.index("Right_Foot"), 1])
        peak = int(np.argmax(y))
    else:  # active: most joint motion
        v = np.linalg.norm(np.diff(res.world_positions, axis=0), axis=-1).sum(-1)
        c = np.convolve(v, np.ones(n), mode="valid")[1:]
        s = int(np.argmax(c)) + 1
        return s, s + n
    s = int(np.clip(peak - n // 2, 1, F - n))
    return s, s + n


def stride(res, s, e) -> float | None:
    c = res.foot_contacts[s:e, 0]
    runs = contacts.contact_runs(c)
    if len(runs) < 2:
        return None
    pos = res.world_positions[s:e, RIG.index("Left_Foot")][:, [0, 2]]
    starts = [a for a, _ in runs]
    d = [np.linalg.norm(pos[b] - pos[a]) for a, b in zip(starts[:-1], starts[1:])]
    return float(np.mean(d))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mocap", default="/work/shared/mocap/cmu")
    args = ap.parse_args(argv)
    os.makedirs(OUT, exist_ok=True)
    index = {"credit": CREDIT, "fps": FPS, "rig": "voice_anim 16-joint rig (Y-up, metres)", "clips": []}
    for key, trial, rule, seconds, loop, note in CLIPS:
        trial = TRIAL_FILE.get(key, trial)
        src = os.path.join(args.mocap, f"{trial}.bvh")
        res = retarget(bvh.read_bvh(src), options=RetargetOptions(fps=FPS))
        s, e = choose_window(res, rule, int(round(seconds * FPS)))
        mo = result_to_motion(res).subset_frames(slice(s, e))
        # start the clip at the origin on the ground plane, facing as recorded
        start = mo.channel_data[0, :3].copy()
        mo.channel_data[:, 0] -= start[0]
        mo.channel_data[:, 2] -= start[2]
        fname = f"{key}.bvh"
        bvh.write_bvh(os.path.join(OUT, fname), mo, decimals=4)
        dur = (e - s) / FPS
        xz = res.root_translation[s:e][:, [0, 2]]
        speed = float(np.linalg.norm(xz[-1] - xz[0]) / max(dur, 1e-9))
        st = stride(res, s, e)
        h = heading(res)
        index["clips"].append({
            "keyword": key, "file": fname, "frames": int(e - s), "fps": FPS, "loop": loop,
            "root_speed_mps": round(speed, 3), "stride_length_m": None if st is None else round(st, 3),
            "turn_deg": round(float(np.degrees(h[e - 1] - h[s])), 1),
            "source_trial": f"CMU {trial}", "source_frames_120fps": [int(s * 4), int(e * 4)],
            "source_note": note, "metrics": {k: round(v, 3) for k, v in res.metrics.items()
                                             if k in ("bone_dir_mean_deg", "bone_dir_p95_deg", "skate_share")},
        })
        print(f"{key:11} {trial} frames {s}-{e} speed {speed:.2f} m/s stride {st} ")
    with open(os.path.join(OUT, "index.json"), "w", encoding="utf-8") as fh:
        json.dump(index, fh, indent=2)
    with open(os.path.join(OUT, "CREDITS.txt"), "w", encoding="utf-8") as fh:
        fh.write(f"Motion data: {CREDIT}.\nThe database was created with funding from NSF EIA-0196217.\n"
                 "Clips retargeted onto the Voice Anim rig by scripts/build_library.py.\n")
    total = sum(os.path.getsize(os.path.join(OUT, f)) for f in os.listdir(OUT))
    print(f"library size {total / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
