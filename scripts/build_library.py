"""Build the built-in motion library: voice_anim/motion/library/*.bvh + index.json (CMU only).

    ./run python scripts/build_library.py [--mocap ../shared/mocap/cmu]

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

from devtools.paths import MOCAP
from voice_anim.motion import bvh, contacts
from voice_anim.motion import rotations as rot
from voice_anim.motion.retarget import RetargetOptions, result_to_motion, retarget
from voice_anim.motion.rig import RIG

OUT = os.path.join(os.path.dirname(__file__), "..", "voice_anim", "motion", "library")
FPS = 30.0
CREDIT = "CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu"

# keyword, trial, window rule, seconds, loop, note
CLIPS = [
    ("walk", "07_01", "loop", 2.2, True, "CMU 07_01 walk"),
    ("run", "09_01", "loop", 1.4, True, "CMU 09_01 run"),
    ("idle", "IDLE", "still", 2.0, True,
     "CMU has no idle trial here: the most stationary 2 s window among trials {IDLE_CANDIDATES}"),
    ("turn_left", "09_12", "turn_left", 2.0, False, "CMU 09_12 navigate: window with the largest left heading change"),
    ("turn_right", "09_12", "turn_right", 2.0, False,
     "CMU 09_12 navigate: window with the largest right heading change"),
    ("jump", "02_04", "active", 2.5, False, "CMU 02_04 jump, balance"),
    ("dance", "05_02", "active", 4.0, False, "CMU 05_02 dance - expressive arms, pirouette"),
    ("wave", "02_06", "hand_high", 3.0, False,
     "CMU has no wave trial here: 02_06 'lift arm' window with the hand highest"),
    ("punch", "02_05", "active", 2.5, False, "CMU 02_05 punch/strike"),
    ("kick", "05_05", "foot_high", 2.5, False, "CMU has no kick trial here: 05_05 dance 'raised leg above hip height'"),
    ("bend", "02_06", "active", 3.0, False, "CMU 02_06 bend over, scoop up, rise"),
]
TRIAL_FILE = {}
IDLE_CANDIDATES = ["02_05", "02_06", "02_07", "02_08", "02_10", "05_12"]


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


def gait_period(res, s, e) -> float | None:
    """Seconds per gait cycle from the autocorrelation of the left ankle height."""
    y = res.world_positions[s:e, RIG.index("Left_Foot"), 1]
    y = y - y.mean()
    if len(y) < 12 or np.allclose(y, 0):
        return None
    ac = np.correlate(y, y, mode="full")[len(y) - 1:]
    ac /= ac[0]
    lo = int(0.25 / res.frame_time)  # cycles are longer than 0.25 s
    if lo >= len(ac) - 2:
        return None
    k = lo + int(np.argmax(ac[lo:]))
    if k <= lo or k >= len(ac) - 1:  # no interior peak: not periodic within the window
        return None
    return k * res.frame_time if ac[k] > 0.3 else None


def stride(res, s, e) -> float | None:
    """Stride length (one full gait cycle) = root speed x gait period."""
    period = gait_period(res, s, e)
    if period is None:
        return None
    speed = root_speed(res, s, e)
    return float(speed * period) if speed > 0.3 else None


def root_speed(res, s, e) -> float:
    """Mean ground speed of the hips over the window, sway smoothed out (0.5 s average)."""
    xz = res.root_translation[s:e][:, [0, 2]]
    k = max(1, min(len(xz) // 2, int(round(0.5 / res.frame_time))))
    kernel = np.ones(k) / k
    smooth = np.stack([np.convolve(xz[:, i], kernel, mode="valid") for i in range(2)], -1)
    path = np.linalg.norm(np.diff(smooth, axis=0), axis=-1).sum()
    return float(path / max((len(smooth) - 1) * res.frame_time, 1e-9))


def _old_stride(res, s, e) -> float | None:
    c = res.foot_contacts[s:e, 0]
    runs = contacts.contact_runs(c)
    if len(runs) < 2:
        return None
    pos = res.world_positions[s:e, RIG.index("Left_Foot")][:, [0, 2]]
    starts = [a for a, _ in runs]
    d = [np.linalg.norm(pos[b] - pos[a]) for a, b in zip(starts[:-1], starts[1:], strict=True)]
    return float(np.mean(d))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mocap", default=str(MOCAP / "cmu"))
    args = ap.parse_args(argv)
    os.makedirs(OUT, exist_ok=True)
    index = {"credit": CREDIT, "fps": FPS, "rig": "voice_anim 16-joint rig (Y-up, metres)", "clips": []}
    for key, trial, rule, seconds, loop, note in CLIPS:
        n = int(round(seconds * FPS))
        if trial == "IDLE":
            best = None
            for cand in IDLE_CANDIDATES:
                r_ = retarget(bvh.read_bvh(os.path.join(args.mocap, f"{cand}.bvh")),
                              options=RetargetOptions(fps=FPS))
                s_, e_ = choose_window(r_, rule, n)
                motion_amount = np.linalg.norm(np.diff(r_.world_positions[s_:e_], axis=0), axis=-1).sum()
                if best is None or motion_amount < best[0]:
                    best = (motion_amount, cand, r_, s_, e_)
            _, trial, res, s, e = best
            note = f"CMU has no idle trial here: the most stationary 2 s window among {', '.join(IDLE_CANDIDATES)}"
        else:
            src = os.path.join(args.mocap, f"{trial}.bvh")
            res = retarget(bvh.read_bvh(src), options=RetargetOptions(fps=FPS))
            s, e = choose_window(res, rule, n)
        mo = result_to_motion(res).subset_frames(slice(s, e))
        # start the clip at the origin on the ground plane, facing as recorded
        start = mo.channel_data[0, :3].copy()
        mo.channel_data[:, 0] -= start[0]
        mo.channel_data[:, 2] -= start[2]
        fname = f"{key}.bvh"
        bvh.write_bvh(os.path.join(OUT, fname), mo, decimals=4)
        speed = root_speed(res, s, e)
        locomotion = key in ("walk", "run", "turn_left", "turn_right")
        st = stride(res, s, e) if locomotion else None
        period = gait_period(res, s, e) if locomotion else None
        h = heading(res)
        index["clips"].append({
            "keyword": key, "file": fname, "frames": int(e - s), "fps": FPS, "loop": loop,
            "root_speed_mps": round(speed, 3), "stride_length_m": None if st is None else round(st, 3),
            "gait_period_s": None if period is None else round(period, 3),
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
