"""Foot-contact detection and lock weights (vectorized over frames).

A foot is in contact when it barely moves and is near the ground, as in SAN (Aberman et al.,
"Skeleton-Aware Networks for Deep Motion Retargeting", 2020, deep-motion-editing): per-frame
displacement divided by body height under 0.003 *at 30 fps*. We express that threshold as a
speed (0.09 body heights per second) so it means the same at 24, 30, 60 or 120 fps, and add a
height test (within 6 % of body height of the lowest the foot gets in the clip). For sources
whose own feet slide, the speed threshold follows the slowest tenth of the near-ground frames,
capped at twice SAN's. Runs shorter
than 0.1 s are dropped, gaps shorter than 0.05 s are closed.

Lock weights blend in and out with the smoothstep ``2t^3 - 3t^2 + 1`` over ``blend_frames``
frames outside each contact run, so the lock is exact during the contact itself.
"""
from __future__ import annotations

import numpy as np

__all__ = ["detect_contacts", "contact_runs", "lock_weights", "SPEED_THRESHOLD", "HEIGHT_THRESHOLD"]

SPEED_THRESHOLD = 0.003 * 30.0  # body heights per second (SAN's 0.003 per frame at 30 fps)
HEIGHT_THRESHOLD = 0.06  # body heights above the foot's lowest level in the clip


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or len(x) < n:
        return x
    k = np.ones(n) / n
    pad = n // 2
    xp = np.pad(x, [(pad, n - 1 - pad)] + [(0, 0)] * (x.ndim - 1), mode="edge")
    return np.apply_along_axis(lambda c: np.convolve(c, k, mode="valid"), 0, xp)


def detect_contacts(foot_positions: np.ndarray, frame_time: float, body_height: float,
                    *, up_axis: int = 1) -> np.ndarray:
    """(F, K, 3) foot positions (metres) -> (F, K) bool contacts."""
    F = foot_positions.shape[0]
    if F < 2:
        return np.zeros(foot_positions.shape[:2], bool)
    fps = 1.0 / frame_time
    # central difference over ~1/30 s, so 120 fps sensor noise does not read as motion
    k = max(1, int(round(fps / 60.0)))
    padded = np.concatenate([np.repeat(foot_positions[:1], k, 0), foot_positions,
                             np.repeat(foot_positions[-1:], k, 0)])
    speed = np.linalg.norm(padded[2 * k:] - padded[:-2 * k], axis=-1) * fps / (2 * k)  # m/s
    speed = _smooth(speed, max(1, int(round(fps / 30.0))) | 1) / body_height
    h = foot_positions[..., up_axis]
    low = np.percentile(h, 2, axis=0)
    near = h - low < HEIGHT_THRESHOLD * body_height
    # Sources whose own feet slide (e.g. a retargeted conversion) never get under SAN's
    # threshold; allow up to twice it, following the slowest tenth of the low frames.
    thr = np.full(speed.shape[1], SPEED_THRESHOLD)
    for f in range(speed.shape[1]):
        low_speeds = speed[near[:, f], f]
        if len(low_speeds) >= 10:
            thr[f] = np.clip(1.3 * np.percentile(low_speeds, 10), SPEED_THRESHOLD, 2 * SPEED_THRESHOLD)
    contact = (speed < thr) & near
    min_run = max(2, int(round(0.1 * fps)))
    max_gap = max(1, int(round(0.05 * fps)))
    for k in range(contact.shape[1]):  # per foot: runs clean-up (small loops over runs only)
        c = contact[:, k]
        for s, e in contact_runs(~c):  # close short gaps inside contacts
            if e - s <= max_gap and s > 0 and e < F:
                c[s:e] = True
        for s, e in contact_runs(c):
            if e - s < min_run:
                c[s:e] = False
    return contact


def contact_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(start, end_exclusive)] of True runs in a 1-D bool mask."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def lock_weights(mask: np.ndarray, blend_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """For a 1-D contact mask -> (weight (F,), run index (F,), -1 outside any influence).

    Weight is 1 inside a run and falls with 2t^3 - 3t^2 + 1 over ``blend_frames`` frames on
    each side; where two runs' blends overlap, the nearer run wins."""
    F = len(mask)
    w = np.zeros(F)
    run = np.full(F, -1, dtype=np.int64)
    frames = np.arange(F)
    for r, (s, e) in enumerate(contact_runs(mask)):
        dist = np.where(frames < s, s - frames, np.where(frames >= e, frames - (e - 1), 0))
        if blend_frames > 0:
            t = np.clip(dist / float(blend_frames + 1), 0.0, 1.0)
            wr = 2 * t ** 3 - 3 * t ** 2 + 1
        else:
            wr = (dist == 0).astype(float)
        better = wr > w
        w = np.where(better, wr, w)
        run = np.where(better, r, run)
    return w, run
