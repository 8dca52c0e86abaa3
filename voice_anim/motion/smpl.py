"""AMASS / SMPL ``.npz`` motion reader (numpy only, no body model file).

An AMASS-style ``.npz`` holds ``poses`` (F, 72 or 156: axis-angle per joint, SMPL's 24 joints or
SMPL-H's 52), ``trans`` (F, 3), ``betas`` and ``mocap_framerate`` (``mocap_frame_rate`` or
``fps`` are accepted too). :func:`read_npz` builds the same :class:`~voice_anim.motion.clip.Motion`
as :func:`~voice_anim.motion.bvh.read_bvh`: the 22 body joints of the SMPL tree (plus the two
hand joints of a 72-value SMPL pose) with the mean-shape joint template below as OFFSETs, each
joint's axis-angle as its local rotation (SMPL's rest is a T-pose in world axes, as BVH's) and
the pelvis at ``template[0] + trans``. ``betas`` are ignored (a mean shape; proportions do not
change bone directions, which is what the retargeter follows). AMASS is Z-up:
:func:`~voice_anim.motion.bvh.normalize` detects it from the head and feet.
"""
from __future__ import annotations

import os

import numpy as np

from . import rotations as rot
from .bvh import BVHError
from .clip import Motion

__all__ = ["read_npz", "SMPL_NAMES", "SMPL_PARENTS", "SMPL_TEMPLATE", "NpzError"]

SMPL_NAMES = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
              "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
              "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
              "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand")
SMPL_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)
# joint positions of the SMPL neutral mean shape (metres, Y-up, facing +Z, left = +X)
SMPL_TEMPLATE = np.array([
    [-0.0018, -0.2233, 0.0282], [0.0695, -0.3141, 0.0239], [-0.0677, -0.3143, 0.0212],
    [-0.0025, -0.1090, 0.0009], [0.1040, -0.6998, 0.0364], [-0.1055, -0.7056, 0.0289],
    [0.0057, 0.0274, 0.0296], [0.0885, -1.1207, -0.0118], [-0.0897, -1.1222, -0.0162],
    [0.0046, 0.0860, 0.0013], [0.1186, -1.1768, 0.1039], [-0.1192, -1.1782, 0.1081],
    [-0.0088, 0.2971, -0.0157], [0.0770, 0.2099, -0.0055], [-0.0805, 0.2095, -0.0119],
    [0.0102, 0.3596, 0.0442], [0.1709, 0.2354, -0.0175], [-0.1721, 0.2306, -0.0117],
    [0.4268, 0.2197, -0.0323], [-0.4289, 0.2187, -0.0365], [0.6863, 0.2220, -0.0363],
    [-0.6896, 0.2231, -0.0370], [0.7728, 0.2139, -0.0488], [-0.7749, 0.2138, -0.0515]])
_HEAD_TOP = np.array([0.0, 0.18, 0.0])  # End Site of the head (metres above the head joint)
_TOE_TIP = np.array([0.0, -0.02, 0.06])


class NpzError(BVHError):
    """A malformed SMPL ``.npz`` (the message names the file and the array)."""


def _axis_angle_quats(aa: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions of (..., 3) axis-angle vectors."""
    angle = np.linalg.norm(aa, axis=-1)
    axis = aa / np.where(angle < 1e-12, 1.0, angle)[..., None]
    half = 0.5 * angle
    return np.concatenate([np.cos(half)[..., None], np.sin(half)[..., None] * axis], axis=-1)


def read_npz(path: str) -> Motion:
    """The Motion of an AMASS/SMPL ``.npz`` file (see the module docstring); NpzError when an
    array is missing or has the wrong shape."""
    name = os.path.basename(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError) as exc:
        raise NpzError(f"cannot read the .npz ({exc})", path) from None
    if "poses" not in arrays:
        raise NpzError(f"{name}: no 'poses' array (an AMASS/SMPL .npz has poses, trans, betas)", path)
    poses = np.asarray(arrays["poses"], float)
    if poses.ndim != 2 or poses.shape[1] < 66 or poses.shape[1] % 3:
        raise NpzError(f"{name}: 'poses' has shape {poses.shape}; expected (frames, 72 or 156)", path)
    F = poses.shape[0]
    trans = np.asarray(arrays.get("trans", np.zeros((F, 3))), float)
    if trans.shape != (F, 3):
        raise NpzError(f"{name}: 'trans' has shape {trans.shape}; expected ({F}, 3)", path)
    fps = next((float(np.asarray(arrays[k]).reshape(-1)[0]) for k in ("mocap_framerate", "mocap_frame_rate", "fps")
                if k in arrays), None)
    warnings = []
    if not fps or fps <= 0:
        fps = 30.0
        warnings.append(f"{name}: no frame rate in the file; 30 fps assumed")
    n = 24 if poses.shape[1] == 72 else 22
    aa = poses[:, :3 * n].reshape(F, n, 3)
    order = _dfs(n)
    names = [SMPL_NAMES[k] for k in order]
    parents = [-1 if SMPL_PARENTS[k] < 0 else order.index(SMPL_PARENTS[k]) for k in order]
    offsets = np.array([SMPL_TEMPLATE[k] - (SMPL_TEMPLATE[SMPL_PARENTS[k]] if SMPL_PARENTS[k] >= 0 else 0)
                        for k in order])
    lq = _axis_angle_quats(aa[:, order])
    kids = {p for p in parents if p >= 0}
    ends = []
    for i, k in enumerate(order):
        if i in kids:
            ends.append(None)
        elif SMPL_NAMES[k] == "head":
            ends.append(_HEAD_TOP)
        elif SMPL_NAMES[k].endswith("foot"):
            ends.append(_TOE_TIP)
        else:  # a wrist or hand: continue the forearm/hand direction
            p = SMPL_PARENTS[k]
            d = SMPL_TEMPLATE[k] - SMPL_TEMPLATE[p]
            ends.append(d / max(np.linalg.norm(d), 1e-9) * 0.08)
    root = SMPL_TEMPLATE[0] + trans
    m = Motion.from_arrays(names, parents, offsets, rot.qnormalize(lq), root, 1.0 / fps, end_sites=ends,
                           path=path)
    m.warnings.extend(warnings)
    m.meta["source_format"] = "smpl_npz"
    return m


def _dfs(n: int) -> list[int]:
    """SMPL joint indices below ``n`` depth first (BVH order: children follow their parent)."""
    out, stack = [], [0]
    while stack:
        k = stack.pop()
        out.append(k)
        stack.extend([c for c in range(n - 1, -1, -1) if SMPL_PARENTS[c] == k])
    return out
