"""Clip choice and stride-matched playback, vectorized over characters.

Clips play in place (root motion is extracted), so the feet only stay planted if the clip
plays at ``rate = ground speed / clip root speed``: a walk clip whose root advances 1.4 m/s
played for a character moving 0.7 m/s runs at half speed. This module decides, per character
and per step, which clip is active and at what rate:

* a play keyword (``'jump'``, ``'wave'``...) while one is running, at rate 1;
* ``'turn_left'`` / ``'turn_right'`` when turning on the spot;
* ``'idle'`` when standing;
* ``'uneven'`` when the ground height under the root changes faster than a threshold
  (per metre travelled);
* otherwise ``'walk'`` or ``'run'`` by gait.
"""
from __future__ import annotations

import numpy as np

__all__ = ["LOCOMOTION_CLIPS", "choose_clips", "stride_rate", "DEFAULT_CLIP_SPEEDS"]

LOCOMOTION_CLIPS = ("idle", "walk", "run", "turn_left", "turn_right", "uneven")
DEFAULT_CLIP_SPEEDS = {"walk": 1.4, "run": 3.5, "uneven": 1.0, "turn_left": 1.0,
                       "turn_right": 1.0}
MIN_RATE, MAX_RATE = 0.2, 3.0  # outside this a different clip should be picked


def stride_rate(speed, clip_speed) -> np.ndarray:
    """Playback rate that matches the stride: ``speed / clip_speed``, clipped to a sane range
    (a clip with no root motion plays at 1)."""
    speed = np.asarray(speed, dtype=np.float64)
    clip_speed = np.asarray(clip_speed, dtype=np.float64)
    rate = np.divide(speed, clip_speed, out=np.ones(np.broadcast(speed, clip_speed).shape),
                     where=clip_speed > 1e-6)
    return np.clip(rate, MIN_RATE, MAX_RATE)


def choose_clips(speed, angular_speed, grade, running, play_clips, clip_speeds=None,
                 turn_rate: float = np.radians(270.0), uneven_threshold: float = 0.05,
                 moving_threshold: float = 0.05):
    """Pick a clip name and a playback rate per character.

    ``speed`` (n,) m/s; ``angular_speed`` (n,) rad/s, positive = turning left;
    ``grade`` (n,) |dz| per metre travelled; ``running`` (n,) bool gait; ``play_clips`` list
    of keyword or None. Returns (list[str], ndarray rates).
    """
    clip_speeds = {**DEFAULT_CLIP_SPEEDS, **(clip_speeds or {})}
    speed = np.asarray(speed, dtype=np.float64)
    ang = np.asarray(angular_speed, dtype=np.float64)
    grade = np.asarray(grade, dtype=np.float64)
    running = np.asarray(running, dtype=bool)
    n = len(speed)
    moving = speed > moving_threshold
    turning = np.abs(ang) > 0.2
    code = np.zeros(n, dtype=np.int64)  # index into LOCOMOTION_CLIPS
    code[~moving & turning & (ang > 0)] = 3
    code[~moving & turning & (ang < 0)] = 4
    code[moving] = np.where(running[moving], 2, 1)
    code[moving & (grade > uneven_threshold)] = 5
    names = np.array(LOCOMOTION_CLIPS, dtype=object)[code]
    cs = np.array([clip_speeds.get(c, 1.0) for c in LOCOMOTION_CLIPS])[code]
    rates = stride_rate(speed, cs)
    # on-the-spot turns: play the turn clip at the rate of the turn itself
    turn = (code == 3) | (code == 4)
    rates[turn] = np.clip(np.abs(ang[turn]) / max(turn_rate, 1e-6), MIN_RATE, MAX_RATE)
    rates[code == 0] = 1.0
    names = list(names)
    for i, clip in enumerate(play_clips):
        if clip:
            names[i] = clip
            rates[i] = 1.0
    return names, rates
