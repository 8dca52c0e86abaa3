"""Retarget quality metrics (numpy only).

* ``bone_dir_mean_deg`` / ``bone_dir_p95_deg``: angle between the world direction of each rig
  bone (head -> tail) and the direction of the source bone it is mapped from (mapped joint ->
  next mapped joint, or fingers/toes/End Site for the end bones), over all 16 bones and frames.
* ``bone_dir_worst_by_joint``: per rig bone, the frame with the largest direction error and
  that error (where to look for outliers).
* ``skate_share``: share of source foot-contact frames (detected on the source ankles, see
  :mod:`voice_anim.motion.contacts`) in which the rig's ankle moves horizontally faster than
  ``SKATE_SPEED`` leg lengths per second; ``skate_speed`` is the mean normalised horizontal
  ankle speed over contact frames.
* ``penetration_share``: share of frames in which a foot goes more than ``PENETRATION_TOL``
  metres below the floor (ankle below its rest height, or toe below its rest height, over y=0).
* ``root_path_ratio``: horizontal path length of the rig's hip / the source hip path scaled by
  the leg-length ratio (1.0 = the character travels exactly as far, in its own proportions).
* ``orientation_mean_deg`` / ``orientation_p95_deg`` (information, no target): geodesic angle
  between each rig bone's world frame and the rest-aligned source frame (``S(t) A``). Bone
  directions match by construction; this shows the twist the rig's locked axes and the knee/
  elbow hinge rules give up.
* ``satisfactory``: all ``TARGETS`` met (mean <= 3 deg, p95 <= 10 deg, skate <= 2 %,
  penetration <= 1 %, path ratio within 0.9-1.1).
"""
from __future__ import annotations

import numpy as np

from . import bvh
from . import rotations as rot
from .mapping import apply_derived
from .rig import RIG
from .skeleton import reference_frames, source_skeleton

__all__ = ["evaluate", "TARGETS", "SKATE_SPEED", "PENETRATION_TOL", "bone_direction_errors", "worst_frames"]

SKATE_SPEED = 0.1  # leg lengths per second (about 9.5 cm/s on the rig)
PENETRATION_TOL = 0.02  # metres
TARGETS = {"bone_dir_mean_deg": 3.0, "bone_dir_p95_deg": 10.0, "skate_share": 0.02,
           "penetration_share": 0.01, "root_path_ratio": (0.9, 1.1)}


def bone_direction_errors(src_dirs: np.ndarray, heads: np.ndarray, tails: np.ndarray) -> np.ndarray:
    """(F,16) angles in degrees."""
    d = tails - heads
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    cos = np.clip(np.sum(d * src_dirs, axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def worst_frames(err: np.ndarray, names) -> dict:
    """{rig joint: {"frame": index of its worst frame, "deg": the error there}} of (F,16)
    bone-direction errors ``err`` (empty clips give frame -1, 0 deg)."""
    if err.shape[0] == 0:
        return {n: {"frame": -1, "deg": 0.0} for n in names}
    at = np.argmax(err, axis=0)
    return {n: {"frame": int(at[k]), "deg": float(err[at[k], k])} for k, n in enumerate(names)}


def _path_length(xz: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xz, axis=0), axis=-1).sum()) if len(xz) > 1 else 0.0


def evaluate(source_motion, result, mapping, *, source=None, rig=RIG) -> dict:
    """Metrics of ``result`` against ``source_motion`` (raw or normalised) under ``mapping``."""
    if source is None:
        m = bvh.normalize(source_motion)
        if m.n_frames != result.n_frames:
            m = m.resample(1.0 / result.frame_time)
        source = source_skeleton(apply_derived(m, mapping), mapping, rig, result.rest_used or "auto")
    heads = result.world_positions
    tails = result.tails
    if tails is None:
        tails = heads + rot.qrot(result.world_rotations,
                                 np.array([0.0, 1.0, 0.0]) * rig.lengths[None, :, None])
    err = bone_direction_errors(source.directions, heads, tails)
    orient = None
    if result.world_rotations is not None:
        ref = reference_frames(source, rig)
        orient = np.degrees(rot.qangle(rot.qmul(rot.qconj(ref), result.world_rotations)))
    fps = 1.0 / result.frame_time
    feet = [rig.index("Left_Foot"), rig.index("Right_Foot")]
    ankle = heads[:, feet]  # (F,2,3)
    contacts = np.asarray(result.foot_contacts, bool)
    if len(ankle) > 1:
        v = np.gradient(ankle[..., [0, 2]], axis=0) * fps
        speed = np.linalg.norm(v, axis=-1) / rig.leg_length
    else:
        speed = np.zeros(ankle.shape[:2])
    n_contact = int(contacts.sum())
    skate_share = float((speed[contacts] > SKATE_SPEED).mean()) if n_contact else 0.0
    skate_speed = float(speed[contacts].mean()) if n_contact else 0.0
    sole = np.minimum(heads[:, feet, 1] - rig.heads[feet, 1], tails[:, feet, 1] - rig.tails[feet, 1])
    pen = float((sole.min(axis=1) < -PENETRATION_TOL).mean()) if len(sole) else 0.0
    src_path = _path_length(source.heads[:, rig.index("Hip")][:, [0, 2]]) * result.scale
    tgt_path = _path_length(result.root_translation[:, [0, 2]])
    ratio = tgt_path / src_path if src_path > 1e-6 else 1.0
    out = {
        "bone_dir_mean_deg": float(err.mean()),
        "bone_dir_p95_deg": float(np.percentile(err, 95)),
        "bone_dir_max_deg": float(err.max()),
        "bone_dir_mean_by_joint": {n: float(err[:, k].mean()) for k, n in enumerate(rig.names)},
        "bone_dir_worst_by_joint": worst_frames(err, rig.names),
        "orientation_mean_deg": None if orient is None else float(orient.mean()),
        "orientation_p95_deg": None if orient is None else float(np.percentile(orient, 95)),
        "skate_share": skate_share,
        "skate_speed": skate_speed,
        "penetration_share": pen,
        "root_path_ratio": float(ratio),
        "root_path_m": tgt_path,
        "contact_frames": n_contact,
        "frames": int(heads.shape[0]),
    }
    out["satisfactory"] = bool(
        out["bone_dir_mean_deg"] <= TARGETS["bone_dir_mean_deg"]
        and out["bone_dir_p95_deg"] <= TARGETS["bone_dir_p95_deg"]
        and out["skate_share"] <= TARGETS["skate_share"]
        and out["penetration_share"] <= TARGETS["penetration_share"]
        and TARGETS["root_path_ratio"][0] <= out["root_path_ratio"] <= TARGETS["root_path_ratio"][1])
    return out
