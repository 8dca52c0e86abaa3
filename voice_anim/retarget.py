"""Retarget a BVH Motion onto the 16-joint rig (work in progress: API fixed, math landing)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mapping import Mapping
from .rig import RIG, Rig

__all__ = ["RetargetOptions", "RetargetResult", "retarget", "result_to_motion"]


@dataclass
class RetargetOptions:
    ik_legs: bool = True
    ik_arms: bool = False
    foot_lock: bool = True
    fps: float | None = None
    rest: str = "auto"  # 'auto' | 'first_frame' | 'bind'


@dataclass
class RetargetResult:
    names: tuple[str, ...]
    frame_time: float
    local_quaternions: np.ndarray
    euler: np.ndarray
    root_translation: np.ndarray
    world_positions: np.ndarray
    foot_contacts: np.ndarray
    mapping: Mapping
    metrics: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def retarget(motion, mapping="auto", options: RetargetOptions | None = None, rig: Rig = RIG) -> RetargetResult:
    raise NotImplementedError


def result_to_motion(result: RetargetResult):
    raise NotImplementedError
