"""The Voice Anim character rig: 16 joints, as plain data.

Everything that describes the target skeleton lives here, so the retargeter, the BVH writer,
the metrics and the Blender "Add Voice Anim Character" operator all read one definition.

Conventions (the whole core uses them):

* World space is **Y-up, metres**, the character faces **+Z** and its left is **+X**
  (the BVH convention). The Blender side converts with ``(x, y, z) -> (x, -z, y)``, so in
  Blender the character stands on Z and faces -Y (Blender's "front").
* Every joint has a rest frame: a right-handed orthonormal basis whose **Y axis points along
  the bone** from head to tail, exactly like a Blender bone. Pose rotations are expressed in
  that frame, so the Euler angles the core computes are the values a Blender pose bone with
  the same ``rotation_mode`` shows.
* ``rotation_order`` uses Blender's ``rotation_mode`` meaning: ``'XYZ'`` rotates about X first,
  then Y, then Z (matrix ``Rz @ Ry @ Rx``). ``dof`` lists the free axes, in the order they are
  applied; the remaining axes are locked at zero.
* The foot's two DOF are flexion (X) and toe-in/out (Z, about the axis normal to the sole
  plane): with them a foot can point where the source foot points; a roll about the foot's
  own axis would not change its direction, so it is the locked one.
* Knee and elbow flexion is a positive rotation about the bone's local X axis, and both are
  limited to one side (``limits``), so they bend one way only.

DOF table (also in the README):

================  ======  =====  ============================  =====================
joint             parent  DOF    free axes (applied order)     Blender rotation_mode
================  ======  =====  ============================  =====================
Hip               -       6      translation + Z, X, Y         ZXY
Trunk_comp        Hip     3      Z, X, Y                       ZXY
Neck              Trunk   2      X, Z                          XZY
Head_comp         Neck    2      X, Y                          XYZ
Left/Right_Shoulder Trunk 3      Y, X, Z                       YXZ
Left/Right_Forearm  Sh.   2      Y, X                          YXZ
Left/Right_Hand   Forearm 2      X, Z                          XZY
Left/Right_Thigh  Hip     3      Y, Z, X                       YZX
Left/Right_Shin   Thigh   1      X                             XYZ
Left/Right_Foot   Shin    2      X, Z                          XZY
================  ======  =====  ============================  =====================
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["RigJoint", "Rig", "JOINT_NAMES", "RIG", "build_rig"]


@dataclass(frozen=True)
class RigJoint:
    """One joint of the target rig, in rest pose (world Y-up, metres)."""

    name: str
    parent: str | None
    head: tuple[float, float, float]  # joint position
    tail: tuple[float, float, float]  # end of the bone; Y axis of the rest frame points here
    x_axis: tuple[float, float, float]  # rest frame X axis (orthogonalised against the bone)
    rotation_order: str  # Blender rotation_mode, e.g. 'ZXY'
    dof: str  # free rotation axes in application order, e.g. 'X' or 'YX'
    limits: dict[str, tuple[float, float]] = field(default_factory=dict)  # axis -> (min, max) deg
    translates: bool = False  # only the root carries translation channels


_L, _R = 1.0, -1.0  # side sign: left is +X


def _arm(side: str, s: float) -> list[RigJoint]:
    # X axis chosen so that elbow flexion (forearm swinging forward, +Z) is +X on both sides.
    x_axis = (0.0, -s, 0.0)
    y = 1.42
    return [
        RigJoint(f"{side}_Shoulder", "Trunk_comp", (0.17 * s, y, 0.0), (0.45 * s, y, 0.0), x_axis,
                 "YXZ", "YXZ", {"X": (-100.0, 100.0), "Y": (-100.0, 100.0), "Z": (-150.0, 150.0)}),
        RigJoint(f"{side}_Forearm", f"{side}_Shoulder", (0.45 * s, y, 0.0), (0.71 * s, y, 0.0), x_axis,
                 "YXZ", "YX", {"Y": (-100.0, 100.0), "X": (0.0, 155.0)}),
        RigJoint(f"{side}_Hand", f"{side}_Forearm", (0.71 * s, y, 0.0), (0.89 * s, y, 0.0), x_axis,
                 "XZY", "XZ", {"X": (-90.0, 90.0), "Z": (-45.0, 45.0)}),
    ]


def _leg(side: str, s: float) -> list[RigJoint]:
    x_axis = (1.0, 0.0, 0.0)  # knee flexion (foot moving back, -Z) is +X
    x = 0.09 * s
    return [
        RigJoint(f"{side}_Thigh", "Hip", (x, 0.93, 0.0), (x, 0.50, 0.0), x_axis,
                 "YZX", "YZX", {"Y": (-90.0, 90.0), "Z": (-130.0, 130.0), "X": (-160.0, 90.0)}),
        RigJoint(f"{side}_Shin", f"{side}_Thigh", (x, 0.50, 0.0), (x, 0.08, 0.0), x_axis,
                 "XYZ", "X", {"X": (0.0, 160.0)}),
        RigJoint(f"{side}_Foot", f"{side}_Shin", (x, 0.08, 0.0), (x, 0.02, 0.17), x_axis,
                 "XZY", "XZ", {"X": (-60.0, 90.0), "Z": (-40.0, 40.0)}),
    ]


_JOINTS: list[RigJoint] = [
    RigJoint("Hip", None, (0.0, 0.95, 0.0), (0.0, 1.05, 0.0), (1.0, 0.0, 0.0), "ZXY", "ZXY",
             {}, translates=True),
    RigJoint("Trunk_comp", "Hip", (0.0, 1.05, 0.0), (0.0, 1.45, 0.0), (1.0, 0.0, 0.0), "ZXY", "ZXY",
             {"Z": (-60.0, 60.0), "X": (-60.0, 100.0), "Y": (-70.0, 70.0)}),
    RigJoint("Neck", "Trunk_comp", (0.0, 1.45, 0.0), (0.0, 1.55, 0.0), (1.0, 0.0, 0.0), "XZY", "XZ",
             {"X": (-60.0, 70.0), "Z": (-50.0, 50.0)}),
    RigJoint("Head_comp", "Neck", (0.0, 1.55, 0.0), (0.0, 1.75, 0.0), (1.0, 0.0, 0.0), "XYZ", "XY",
             {"X": (-60.0, 60.0), "Y": (-80.0, 80.0)}),
    *_arm("Left", _L),
    *_arm("Right", _R),
    *_leg("Left", _L),
    *_leg("Right", _R),
]

JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in _JOINTS)


@dataclass(frozen=True)
class Rig:
    """The rig as arrays, in joint order (parents always come before children)."""

    joints: tuple[RigJoint, ...]
    names: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for the root
    heads: np.ndarray  # (J, 3) rest joint positions, world
    tails: np.ndarray  # (J, 3)
    rest_frames: np.ndarray  # (J, 3, 3) world rest basis, columns are the X, Y, Z axes
    lengths: np.ndarray  # (J,)

    def index(self, name: str) -> int:
        """Index of the rig joint called ``name``."""
        return self.names.index(name)

    @property
    def offsets(self) -> np.ndarray:
        """Rest offset of each joint from its parent's head, world axes (BVH OFFSET)."""
        off = self.heads.copy()
        for i, p in enumerate(self.parents):
            if p >= 0:
                off[i] = self.heads[i] - self.heads[p]
        return off

    @property
    def leg_length(self) -> float:
        """Hip height above the sole, the scale for root translation and foot metrics."""
        return float(self.heads[0, 1])

    @property
    def height(self) -> float:
        """Height of the rest pose, lowest head or tail to the highest tail (metres)."""
        return float(self.tails[:, 1].max() - min(self.heads[:, 1].min(), self.tails[:, 1].min()))


def _frame(head, tail, x_hint) -> np.ndarray:
    y = np.asarray(tail, float) - np.asarray(head, float)
    y /= np.linalg.norm(y)
    x = np.asarray(x_hint, float)
    x = x - y * (x @ y)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


def build_rig(joints: list[RigJoint] | tuple[RigJoint, ...] = tuple(_JOINTS)) -> Rig:
    """A :class:`Rig` (rest heads, tails, frames, lengths, limits) from joint definitions,
    parents first."""
    joints = tuple(joints)
    names = tuple(j.name for j in joints)
    parents = np.array([names.index(j.parent) if j.parent else -1 for j in joints], dtype=np.int64)
    if any(p >= i for i, p in enumerate(parents)):
        raise ValueError("rig joints must list parents before children")
    heads = np.array([j.head for j in joints], float)
    tails = np.array([j.tail for j in joints], float)
    frames = np.stack([_frame(j.head, j.tail, j.x_axis) for j in joints])
    return Rig(joints, names, parents, heads, tails, frames, np.linalg.norm(tails - heads, axis=1))


RIG: Rig = build_rig()
