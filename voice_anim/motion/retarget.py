"""Retarget a BVH :class:`~voice_anim.motion.bvh.Motion` onto the 16-joint rig (numpy, no bpy).

Method (after the MakeWalk / Rokoko / Auto-Rig Pro common core, plus a closed-form bone-direction
correction, step 5; steps 2-4 are :mod:`voice_anim.motion.skeleton`):

1. **Normalise** the clip to Y-up metres (:func:`voice_anim.motion.bvh.normalize`), resolve the mapping.
2. **Source FK** over all frames at once: world rotations ``S`` and positions of every joint.
   The *bone direction* of a rig joint is the source direction from its mapped joint to the
   joint mapped on the rig joint's tail (the next mapped joint, or fingers/toes/End Site).
3. **Rest-pose alignment in world space**: the source rest is the OFFSET pose or frame 0
   (``rest='auto'`` picks the one whose bone directions are closer to the rig's T-pose, so the
   cgspeed files, whose frame 0 is a T-pose and OFFSET pose is not, use frame 0). A global
   rotation ``G`` turns the rig's facing onto the source's; per bone, ``A = S_rest^-1 *
   Q(G d_rig -> d_src) * G * R_rest`` (``Q`` the shortest arc between the rest bone directions)
   so the reference frame ``S(t) * A`` twists like the source while it is T-pose-aligned.
4. **Desired world frames**: the reference swung onto the exact source bone direction. The twist
   of the hips and the trunk comes from the source's hip and shoulder lines, the twist of the
   thigh and the upper arm from the plane of the knee/elbow (so the 1-DOF knee and the 1-DOF
   elbow flexion can reach the source's bend), blended back to the reference when the limb is
   straight.
5. **Local frames, DOF projection and direction correction**, joint by joint from the root down,
   against the *actual* (projected) parent: ``P = R_rest^-1 R_parent_rest W_parent^-1 W``, Euler
   decomposition in the joint's rotation order, locked axes zeroed, then the bone direction is
   corrected: for the 2-DOF joints (X then Z, or X then Y) the two angles are solved in closed
   form so the bone points exactly along the source bone (equivalent to rotating it about
   ``I3 = I1 x I2`` by the angle between source bone ``I1`` and target bone ``I2``, but staying
   inside the DOF); hinges take the in-plane angle, clamped to their limits.
6. **Root translation** = source hip path scaled by the leg-length ratio (thigh + shin), then
   **ground alignment** so the feet stand on y = 0 during contacts.
7. **Foot contacts** (SAN style, :mod:`voice_anim.motion.contacts`) on the source ankles, foot locking
   at the mean contact position with 2t^3 - 3t^2 + 1 blends, and **CCD IK** (:mod:`voice_anim.motion.ik`)
   on the legs (optionally the arms towards the scaled source wrists); floor penetration is
   lifted by the same IK. The feet keep their world orientation.
8. Quaternion hemisphere continuity and Euler unwrapping per joint.

Joint limits: knees and elbows always bend one way; with ``RetargetOptions.limits`` (default)
every limited joint, 3-DOF ones included, stays inside ``rig.limits`` exactly as Blender's Limit
Rotation constraint (bone order, smaller-|angles| triple) would clamp it, so the pose Blender
shows is the pose computed and measured here; the leg CCD respects the thigh limits too.

Additions beyond the shared API: ``RetargetOptions`` also has ``ground``, ``blend_seconds``,
``units``, ``up``, ``limits`` and ``compute_metrics``; ``RetargetResult`` also carries ``world_rotations``
(F,16,4 bone frames in world), ``tails`` (F,16,3), ``source_path``, ``rest_used`` ('bind' or
'first_frame') and ``scale`` (rig leg length / source leg length). ``source_skeleton()`` exposes
the per-rig-joint source heads/tails/directions used by the solve and the metrics.
``ik_arms`` pulls the wrists onto the source wrists scaled by arm length, which trades some
bone-direction fidelity on the arm bones for hand placement; it is off by default.

Every step is vectorized over frames; Python loops run over joints, CCD iterations and contact
runs only. The metrics (:mod:`voice_anim.motion.metrics`) are computed into ``RetargetResult.metrics``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from . import bvh as bvh_mod
from . import contacts as contacts_mod
from . import ik as ik_mod
from . import rotations as rot
from .mapping import Mapping, apply_derived, resolve_mapping
from .metrics import evaluate
from .rig import RIG, Rig
from .skeleton import SourceSkeleton, desired_frames, source_joints_read, source_skeleton

__all__ = ["RetargetOptions", "RetargetResult", "retarget", "result_to_motion", "SourceSkeleton",
           "source_skeleton"]

_Y = np.array([0.0, 1.0, 0.0])


@dataclass
class RetargetOptions:
    """Options of :func:`retarget`; the defaults are what the add-on uses."""
    ik_legs: bool = True  # CCD IK on the legs (foot locking and floor)
    ik_arms: bool = False  # CCD IK pulling the wrists onto the scaled source wrists
    foot_lock: bool = True  # lock feet during detected contacts
    fps: float | None = None  # resample the source to this frame rate first
    rest: str = "auto"  # 'auto' | 'first_frame' | 'bind' (the OFFSET pose)
    ground: bool = True  # shift the root so the feet stand on y = 0
    blend_seconds: float = 5.0 / 30.0  # foot-lock blend in/out (~5 frames at 30 fps)
    units: str = "auto"  # passed to bvh.normalize
    up: str = "auto"
    compute_metrics: bool = True
    limits: bool = True  # keep 3-DOF joints inside rig.limits too (as the Blender rig's constraints do)


@dataclass
class RetargetResult:
    """The retargeted clip on the rig: rotations, root path, contacts, the mapping used and the
    metrics."""
    names: tuple[str, ...]  # == rig.JOINT_NAMES
    frame_time: float
    local_quaternions: np.ndarray  # (F,16,4) pose rotation of each joint in its rest frame
    euler: np.ndarray  # (F,16,3) radians, X/Y/Z components, joint rotation_order, continuous
    root_translation: np.ndarray  # (F,3) Hip head, world Y-up metres
    world_positions: np.ndarray  # (F,16,3) joint heads after everything
    foot_contacts: np.ndarray  # (F,2) bool, left/right (detected on the source)
    mapping: Mapping
    metrics: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    world_rotations: np.ndarray | None = None  # (F,16,4) bone frames in world
    tails: np.ndarray | None = None  # (F,16,3) bone tails in world
    source_path: str | None = None
    rest_used: str = ""
    scale: float = 1.0  # rig leg length / source leg length

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.local_quaternions.shape[0])


# --------------------------------------------------------------------------- solving
_TWIST_SLACK_DEG = 45.0  # how far the direction correction may move a 2-DOF joint's twist


def _wrap(x):
    return rot.wrap_angle(x)  # (x + pi) % (2 pi) - pi


def _limit(joint, axis: str, x: np.ndarray) -> np.ndarray:
    lo, hi = joint.limits.get(axis, (-180.0, 180.0))
    return np.clip(x, np.radians(lo), np.radians(hi))


def _limit_excess(joint, axis: str, x: np.ndarray) -> np.ndarray:
    lo, hi = joint.limits.get(axis, (-180.0, 180.0))
    return np.maximum(np.radians(lo) - x, 0.0) + np.maximum(x - np.radians(hi), 0.0)


def _best_first_angle(v: np.ndarray, second_axis: str, beta: np.ndarray) -> np.ndarray:
    """For R = R_second(beta) Rx(alpha), the alpha that brings R*y closest to ``v``."""
    w = rot.qrot(rot.axis_quat(second_axis, -beta), v)
    return np.arctan2(w[:, 2], w[:, 1])


def _project(P, joint, v_local: np.ndarray, limits_3dof: bool = True) -> np.ndarray:
    """Euler angles (N,3) in the joint's applied order, restricted to its DOF and limits, with
    the bone direction corrected towards ``v_local`` (source direction in the rest frame).
    ``P``: the (N,4) local rotations, or their four component arrays.

    * 3 DOF: exact, or clamped to the joint limits the way Blender's Limit Rotation constraint
      does (``limits_3dof``).
    * 'XZ' (X then Z, e.g. neck, hand): both angles set in closed form so the bone points along
      the source bone, then clamped to the limits (X re-solved after a Z clamp).
    * 'XY' (X then a twist Y about the rest bone axis, e.g. head, foot): Y is the projected twist
      (clamped), X the flexion that best matches the direction for that twist.
    * hinges ('X', or twist 'Y' then flex 'X'): the in-plane flexion angle, clamped, so a knee
      or an elbow never bends backwards.
    """
    order = joint.rotation_order
    if isinstance(P, tuple):  # its four components: qto_euler's operations on them
        qn = rot._qnormalize(P)
        e = np.empty((len(qn[0]), 3))
        e[:, 0], e[:, 1], e[:, 2] = rot.euler_from_components(*qn, order)
    else:
        e = rot.qto_euler(P, order)
    if len(joint.dof) == 3:
        if not joint.limits or not limits_3dof:
            return e
        return _project_3dof(e, joint)
    free = np.array([a in joint.dof for a in order])
    # of the two equivalent Euler triples keep the one whose locked axes are nearest zero
    alt = np.stack([e[:, 0] + np.pi, np.pi - e[:, 1], e[:, 2] + np.pi], axis=-1)
    cost = rot.rowsum(np.abs(_wrap(e[:, ~free])))
    cost_alt = rot.rowsum(np.abs(_wrap(alt[:, ~free])))
    e = _wrap(np.where((cost_alt < cost)[:, None], alt, e)) * free
    pos = {a: order.index(a) for a in order}
    v_len = rot.vnorm(v_local, keepdims=True)
    v = v_local / np.maximum(v_len, 1e-12)
    if joint.dof == "XZ" and pos["X"] < pos["Z"]:
        _project_xz(e, joint, pos, v, v_len)
    elif joint.dof == "XY" and pos["X"] < pos["Y"]:
        _project_xy(e, joint, pos, v)
    elif "X" in joint.dof and (joint.dof == "X" or joint.dof == "YX"):
        _project_hinge(e, joint, pos, v)
    else:
        for a in joint.dof:
            e[:, pos[a]] = _limit(joint, a, e[:, pos[a]])
    return e


def _project_3dof(e: np.ndarray, joint) -> np.ndarray:
    """A 3-DOF joint's Euler triple clamped as Blender's Limit Rotation does it: decomposed in
    the bone's order, the equivalent triple with the smaller sum of |angles| kept, then clamped,
    so the pose Blender shows is the pose computed here."""
    alt = _wrap(np.stack([e[:, 0] + np.pi, np.pi - e[:, 1], e[:, 2] + np.pi], axis=-1))
    e = np.where((rot.rowsum(np.abs(alt)) < rot.rowsum(np.abs(e)))[:, None], alt, e)
    for k, a in enumerate(joint.rotation_order):
        if a in joint.limits:
            e[:, k] = _limit(joint, a, e[:, k])
    return e


def _project_xz(e: np.ndarray, joint, pos: dict, v: np.ndarray, v_len: np.ndarray) -> None:
    """'XZ' joints (X then Z), in place on ``e``: both angles in closed form so the bone points
    along ``v`` (unit; ``v_len`` its length before normalising), clamped to the limits."""
    a1 = np.arcsin(np.clip(v[:, 2], -1, 1))
    b1 = np.arctan2(-v[:, 0], v[:, 1])

    def clamped(a_, b_, v_):  # a solution clamped to the limits, and whether it was exact
        bc = _limit(joint, "Z", b_)
        ac = a_.copy()
        moved = np.flatnonzero(bc != b_)
        if len(moved):
            ac[moved] = _best_first_angle(v_[moved], "Z", bc[moved])
        ac = _limit(joint, "X", ac)
        return ac, bc, (bc == b_) & (ac == a_)

    # the two exact solutions (a, b) and (pi - a, b + pi), clamped; the second is kept where
    # it points the bone closer to v by more than 1e-9. Where the first was not clamped and
    # v is a unit vector, the first points along v to rounding (error 1 - O(1e-16), the most
    # any direction reaches) and stays: the second is needed on the other frames only
    ax, az, exact1 = clamped(a1, b1, v)
    h = np.flatnonzero(~(exact1 & (v_len[:, 0] >= 1e-12)))
    if len(h):
        vh = v[h]
        ac2, bc2, _ = clamped(_wrap(np.pi - a1[h]), _wrap(b1[h] + np.pi), vh)
        ac1, bc1 = ax[h], az[h]
        err1, err2 = (rot.vdot(rot.qrot(rot.qmul(rot.axis_quat("Z", bc), rot.axis_quat("X", ac)), _Y), vh)
                      for ac, bc in ((ac1, bc1), (ac2, bc2)))
        better = err2 > err1 + 1e-9
        ax[h] = np.where(better, ac2, ac1)
        az[h] = np.where(better, bc2, bc1)
    e[:, pos["X"]] = ax
    e[:, pos["Z"]] = az


def _project_xy(e: np.ndarray, joint, pos: dict, v: np.ndarray) -> None:
    """'XY' joints (X then a twist Y about the rest bone axis), in place on ``e``: the twist
    moved towards the exact direction by at most ``_TWIST_SLACK_DEG``, then the best flexion."""
    # exact direction needs beta = azimuth of v about the rest axis (either sign of alpha);
    # take the branch nearest the projected twist and move at most TWIST_SLACK from it, so
    # the bone direction is corrected without spinning the joint
    beta_p = e[:, pos["Y"]]
    az = np.arctan2(v[:, 0], v[:, 2])
    cand = np.stack([az, az + np.pi], -1)
    dev = _wrap(cand - beta_p[:, None])
    pick = np.take_along_axis(dev, np.argmin(np.abs(dev), -1)[:, None], -1)[:, 0]
    tilt = np.sqrt(v[:, 0] ** 2 + v[:, 2] ** 2)
    slack = np.radians(_TWIST_SLACK_DEG)
    # full correction up to the slack, fading to none at 90 deg (where the nearest branch
    # switches sides), so the result stays continuous
    fade = np.clip((np.pi / 2 - np.abs(pick)) / (np.pi / 2 - slack), 0.0, 1.0)
    corr = np.where(np.abs(pick) <= slack, pick, pick * fade)
    # near the rest axis the azimuth is ill-defined and the error small: ramp in from 5 to 25 deg
    lo_t, hi_t = np.sin(np.radians(5.0)), np.sin(np.radians(25.0))
    corr *= np.clip((tilt - lo_t) / (hi_t - lo_t), 0.0, 1.0)
    beta = _limit(joint, "Y", beta_p + corr)
    e[:, pos["Y"]] = beta
    e[:, pos["X"]] = _limit(joint, "X", _best_first_angle(v, "Y", beta))


def _project_hinge(e: np.ndarray, joint, pos: dict, v: np.ndarray) -> None:
    """Hinges ('X', or twist 'Y' then flex 'X'), in place on ``e``: the in-plane flexion
    towards ``v``, clamped, so a knee or an elbow never bends backwards."""
    ix = pos["X"]
    flex = np.arctan2(v[:, 2], v[:, 1])
    lo, hi = joint.limits.get("X", (-180.0, 180.0))
    if lo >= 0.0 and hi > 90.0:
        # one-way hinge: past straight maps to straight, a wrap near -180 (fully folded)
        # to the upper limit
        flex = np.where(flex < -np.pi / 2, np.radians(hi), flex)
    e[:, ix] = np.clip(flex, np.radians(lo), np.radians(hi))
    if "Y" in joint.dof:
        e[:, pos["Y"]] = _limit(joint, "Y", e[:, pos["Y"]])


def _to_xyz(e: np.ndarray, order: str) -> np.ndarray:
    """Applied-order triple -> (x, y, z) components (Blender rotation_euler layout)."""
    out = np.empty_like(e)
    for k, a in enumerate(order):
        out[..., "XYZ".index(a)] = e[..., k]
    return out


class _Solver:
    """Top-down DOF-constrained solve of world frames onto the rig (vectorized over frames)."""

    def __init__(self, rig: Rig):
        self.rig = rig
        self.rest_q = rot.qfrom_matrix(rig.rest_frames)  # (16,4)
        J = len(rig.names)
        # C_j = R_parent_rest^-1 R_rest (constant part of the parent->child chain)
        self.c = np.array([rot.qmul(rot.qconj(self.rest_q[p]), self.rest_q[j]) if p >= 0
                           else self.rest_q[j] for j, p in enumerate(rig.parents)])
        self.local_offsets = np.zeros((J, 3))  # head offset in the parent's bone frame
        for j, p in enumerate(rig.parents):
            if p >= 0:
                self.local_offsets[j] = rot.qrot(rot.qconj(self.rest_q[p]), rig.heads[j] - rig.heads[p])

    def parent_frame(self, j: int, w_parent: np.ndarray | None) -> np.ndarray:
        """World frame of joint j at zero pose rotation: ``W_parent C_j`` (or its rest frame)."""
        if w_parent is None:
            return self.rest_q[j]
        return rot.qmul(w_parent, self.c[j])

    def local_from_world(self, j: int, w_parent: np.ndarray | None, w: np.ndarray) -> np.ndarray:
        if w_parent is None:
            return rot.qmul(rot.qconj(self.rest_q[j]), w)
        return rot.qmul(rot.qconj(self.c[j]), rot.qmul(rot.qconj(w_parent), w))

    def world_from_local(self, j: int, w_parent: np.ndarray | None, p: np.ndarray) -> np.ndarray:
        if w_parent is None:
            return rot.qmul(self.rest_q[j], p)
        return rot.qmul(rot.qmul(w_parent, self.c[j]), p)

    def solve_joint(self, j: int, w_parent, w_des: np.ndarray, d_des: np.ndarray,
                    limits_3dof: bool = True):
        """-> (euler (N,3) applied order, local quat, world quat) for joint j."""
        joint = self.rig.joints[j]
        pf = self.parent_frame(j, w_parent)
        pf_inv = rot.qconj(pf)
        P = self.local_from_world(j, w_parent, w_des)
        v_local = rot.qrot(pf_inv, d_des)
        e = _project(P, joint, v_local, limits_3dof)
        q = rot.qfrom_euler(e, joint.rotation_order)
        return e, q, rot.qmul(pf, q)

    def solve_joint_components(self, j: int, w_parent_c, w_des: np.ndarray, d_des: np.ndarray,
                               limits_3dof: bool = True):
        """:meth:`solve_joint` with the quaternion products on component tuples (the parent's
        world frame comes and the joint's goes as a tuple too); same values.
        -> (euler, local quat, world quat (N,4), world quat components)."""
        joint = self.rig.joints[j]
        if w_parent_c is None:
            pf = tuple(self.rest_q[j][k] for k in range(4))
        else:
            pf = rot._qmul(w_parent_c, tuple(self.c[j][k] for k in range(4)))
        pf_inv = (pf[0], -pf[1], -pf[2], -pf[3])
        # P = local_from_world(j, w_parent, w_des), in its association
        if w_parent_c is None:
            r = self.rest_q[j]
            P = rot._qmul((r[0], -r[1], -r[2], -r[3]), rot._comps(w_des))
        else:
            c = self.c[j]
            wp = w_parent_c
            P = rot._qmul((c[0], -c[1], -c[2], -c[3]),
                          rot._qmul((wp[0], -wp[1], -wp[2], -wp[3]), rot._comps(w_des)))
        # qrot(pf_inv, d) = d + w t + u x t, t = 2 u x d
        d = rot._comps(d_des)
        u = pf_inv[1:]
        t = tuple(2.0 * c for c in rot._cross(u, d))
        ut = rot._cross(u, t)
        v_local = np.stack([d[k] + pf_inv[0] * t[k] + ut[k] for k in range(3)], axis=-1)
        e = _project(P, joint, v_local, limits_3dof)
        q_c = rot.qfrom_euler_components(e, joint.rotation_order)  # = _comps(qfrom_euler(e))
        w_c = rot._qmul(pf, q_c)
        return e, np.stack(q_c, axis=-1), np.stack(w_c, axis=-1), w_c

    def fk(self, root_pos: np.ndarray, world_q: np.ndarray, parts=None) -> tuple[np.ndarray, np.ndarray]:
        """Heads and tails (F,16,3) from root positions and world bone frames. ``parts``: the
        :meth:`fk_parts` of these ``world_q``, when the caller has them (a root-only change)."""
        offs, rotated = parts if parts is not None else self.fk_parts(world_q)
        parents = self.rig.parents
        root_c = np.asarray(root_pos, float)
        heads = np.empty((3, len(parents), rotated[0].shape[1]))
        k = 0
        for j, p in enumerate(parents):
            if p < 0:
                heads[:, j] = root_c.T
            else:
                for a in range(3):
                    heads[a, j] = heads[a, p] + offs[a][k]
                k += 1
        # (F, J, 3) in one interleaving copy each
        tails = np.stack([(heads[a] + rotated[a]).T for a in range(3)], axis=-1)
        return np.stack([heads[a].T for a in range(3)], axis=-1), tails

    def _chain_down(self, j) -> list[int]:
        """The non-root joints from the root down to ``j`` (``j`` last)."""
        parents, chain, k = self.rig.parents, [], int(j)
        while parents[k] >= 0:
            chain.append(k)
            k = int(parents[k])
        return chain[::-1]

    def fk_heights(self, root_pos: np.ndarray, parts, joints) -> tuple[np.ndarray, np.ndarray]:
        """The Y components of :meth:`fk`'s heads and tails of ``joints`` only, (F, n) each: the
        same sums in the same order (the root, then each ancestor's offset down the chain)."""
        offs, rotated = parts
        parents = self.rig.parents
        row = np.cumsum(parents >= 0) - 1  # joint -> its row in offs (children only)
        root_y = np.asarray(root_pos, float)[:, 1]
        hy, ty = [], []
        for j in joints:
            h = root_y
            for c in self._chain_down(j):
                h = h + offs[1][row[c]]
            hy.append(h)
            ty.append(h + rotated[1][int(j)])
        return np.stack(hy, axis=-1), np.stack(ty, axis=-1)

    def fk_points(self, root_pos: np.ndarray, parts, joints) -> tuple[dict, dict]:
        """:meth:`fk`'s heads and tails of ``joints`` only, as {joint: (F, 3)}: the same sums in
        the same order as fk (the root, then each ancestor's offset down the chain)."""
        offs, rotated = parts
        parents = self.rig.parents
        row = np.cumsum(parents >= 0) - 1  # joint -> its row in offs (children only)
        root_c = np.asarray(root_pos, float)
        heads, tails = {}, {}
        for j in joints:
            h = [root_c[:, a] for a in range(3)]
            for c in self._chain_down(j):
                h = [h[a] + offs[a][row[c]] for a in range(3)]
            heads[int(j)] = np.stack(h, axis=-1)
            tails[int(j)] = np.stack([h[a] + rotated[a][int(j)] for a in range(3)], axis=-1)
        return heads, tails

    def fk_parts(self, world_q: np.ndarray, components=None):
        """The root-independent part of :meth:`fk`: parent-rotated head offsets and rotated bone
        vectors, component-major (the same products as qrot on (F, J, 4), element for element).
        ``components``: the same frames as (4, J, F), when the caller has them that way."""
        parents = self.rig.parents
        child = np.flatnonzero(parents >= 0)
        q = components if components is not None else \
            np.ascontiguousarray(np.asarray(world_q, float).transpose(2, 1, 0))  # (4, J, F)
        off = self.local_offsets[child]
        offs = rot._qrot(tuple(q[k][parents[child]] for k in range(4)),
                         tuple(off[:, k:k + 1] for k in range(3)))  # 3 x (C, F)
        rotated = rot._qrot_y(tuple(q[k] for k in range(4)), self.rig.lengths[:, None])  # (0, L, 0)
        return offs, rotated

    def fk_parts_update(self, parts, world_q: np.ndarray, changed):
        """:meth:`fk_parts` of ``world_q`` from the parts of frames that differ only at the
        ``changed`` joints: recomputes just their rows (the same products, element for element)."""
        offs, rotated = parts
        parents = self.rig.parents
        child = np.flatnonzero(parents >= 0)
        changed = np.array(sorted(set(int(j) for j in changed)))
        rows = np.flatnonzero(np.isin(parents[child], changed))  # offsets rotated by a changed joint
        q = np.asarray(world_q, float)
        offs = tuple(a.copy() for a in offs)
        rotated = tuple(a.copy() for a in rotated)
        if len(rows):
            qp = np.ascontiguousarray(q[:, parents[child[rows]]].transpose(2, 1, 0))  # (4, n, F)
            off = self.local_offsets[child[rows]]
            new = rot._qrot(tuple(qp[k] for k in range(4)), tuple(off[:, k:k + 1] for k in range(3)))
            for a in range(3):
                offs[a][rows] = new[a]
        qc = np.ascontiguousarray(q[:, changed].transpose(2, 1, 0))
        new = rot._qrot_y(tuple(qc[k] for k in range(4)), self.rig.lengths[changed][:, None])
        for a in range(3):
            rotated[a][changed] = new[a]
        return offs, rotated


def retarget(motion, mapping="auto", options: RetargetOptions | None = None,
             rig: Rig = RIG) -> RetargetResult:
    """Retarget ``motion`` (a parsed :class:`~voice_anim.motion.bvh.Motion`) onto ``rig``."""
    opts = options or RetargetOptions()
    warnings: list[str] = list(motion.warnings)
    m = bvh_mod.normalize(motion, units=opts.units, up=opts.up)
    if opts.fps:
        m = m.resample(opts.fps)
    if m.n_frames == 0:
        raise bvh_mod.BVHError("the clip has no frames to retarget", motion.path)
    mp = resolve_mapping(m, mapping)
    m = apply_derived(m, mp)
    world = m.world_transforms_of(source_joints_read(m, mp, rig))
    src = source_skeleton(m, mp, rig, opts.rest, world)
    solver = _Solver(rig)
    F, J = src.heads.shape[0], len(rig.names)
    scale = (rig.lengths[rig.index("Left_Thigh")] + rig.lengths[rig.index("Left_Shin")]) / max(src.leg_length, 1e-9)

    # the top-down solve on joint-major (J, F, .) arrays: each joint's frames are contiguous
    w_des_jm = desired_frames(src, rig)
    d_src = src.directions
    d_src_jm = np.ascontiguousarray(d_src.transpose(1, 0, 2))
    euler_jm = np.zeros((J, F, 3))
    local_jm = np.empty((J, F, 4))
    world_jm = np.empty((J, F, 4))
    world_c: dict[int, tuple] = {}
    for j, p in enumerate(rig.parents):
        e, q, w, world_c[j] = solver.solve_joint_components(
            j, None if p < 0 else world_c[int(p)], w_des_jm[j], d_src_jm[j], opts.limits)
        euler_jm[j], local_jm[j], world_jm[j] = e, q, w
    euler_app = np.ascontiguousarray(euler_jm.transpose(1, 0, 2))
    local_q = np.ascontiguousarray(local_jm.transpose(1, 0, 2))
    world_q = np.ascontiguousarray(world_jm.transpose(1, 0, 2))

    # root translation, scaled; ground alignment after contacts are known
    hip_src = src.heads[:, rig.index("Hip")]
    root = hip_src * scale
    world_cm = np.empty((4, J, F))  # the solve's world frames, component-major
    for j, w_c in world_c.items():
        for k in range(4):
            world_cm[k, j] = w_c[k]
    fk_parts = solver.fk_parts(world_q, world_cm)

    # contacts on the source ankles
    feet = [rig.index("Left_Foot"), rig.index("Right_Foot")]
    contacts = contacts_mod.detect_contacts(src.heads[:, feet], m.frame_time, src.body_height)
    ankle_rest = rig.heads[feet, 1]  # rest ankle heights
    toe_rest = rig.tails[feet, 1]
    if opts.ground:
        feet_y, toes_y = solver.fk_heights(root, fk_parts, feet)  # = fk's heads/tails [:, feet, 1]
        sole = np.minimum(feet_y - ankle_rest, toes_y - toe_rest)  # (F,2)
        if contacts.any():
            offset = -float(np.percentile(sole[contacts], 20))
        else:
            offset = -float(np.percentile(sole.min(axis=1), 5))
        root = root + np.array([0.0, offset, 0.0])
    if opts.ik_legs:  # the leg IK reads the thigh and foot heads and the foot tails only
        ik_joints = [rig.index(f"{s}_{n}") for s in ("Left", "Right") for n in ("Thigh", "Foot")]
        world_q, euler_app, local_q = _leg_ik(solver, rig, root, world_q, euler_app, local_q,
                                              *solver.fk_points(root, fk_parts, ik_joints),
                                              contacts, m.frame_time, opts)
        legs = [rig.index(f"{s}_{n}") for s in ("Left", "Right") for n in ("Thigh", "Shin", "Foot")]
        fk_parts = solver.fk_parts_update(fk_parts, world_q, legs)
        if opts.ground:  # the hip lift needs only the feet: their heights, then one full FK
            root = _lift_root(solver, rig, root, fk_parts, m.frame_time)
    heads, tails = solver.fk(root, world_q, fk_parts)
    if opts.ik_arms:
        world_q, euler_app, local_q = _arm_ik(solver, rig, root, world_q, euler_app, local_q, heads,
                                              src, scale)
        heads, tails = solver.fk(root, world_q)

    # continuity
    local_q = rot.qcontinuous(local_q, axis=0)
    euler_xyz = np.empty_like(euler_app)
    groups: dict[tuple, list[int]] = {}  # joints alike for unwrap_euler: one call per group
    for j, joint in enumerate(rig.joints):
        groups.setdefault((joint.rotation_order, len(joint.dof) == 3), []).append(j)
    for (order, alternatives), idx in groups.items():
        e = rot.unwrap_euler(euler_app[:, idx], order, alternatives=alternatives)
        euler_xyz[:, idx] = _to_xyz(e, order)

    res = RetargetResult(tuple(rig.names), float(m.frame_time), local_q, euler_xyz, root, heads,
                         contacts, mp, {}, warnings, world_q, tails, motion.path, src.rest_used,
                         float(scale))
    if opts.compute_metrics:
        res.metrics = evaluate(m, res, mp, source=src)
    return res


def _lift_root(solver, rig, root, fk_parts, frame_time):
    """Raise the hips where a foot still goes below the floor after IK (a straight leg cannot
    lift its own foot). The lift is a running max then a moving average over ~0.2 s, which never
    falls below the needed lift, so the hips rise smoothly. Returns the new root positions
    (``root`` itself when no lift is needed); ``fk_parts``: the solver's fk_parts of the frames."""
    feet = [rig.index("Left_Foot"), rig.index("Right_Foot")]
    feet_y, toes_y = solver.fk_heights(root, fk_parts, feet)
    sole = np.minimum(feet_y - rig.heads[feet, 1], toes_y - rig.tails[feet, 1])
    need = np.maximum(0.0, -sole.min(axis=1))
    if not np.any(need > 1e-4):
        return root
    w = max(1, int(round(0.1 / frame_time)))
    padded = np.pad(need, w, mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1)
    mx = win.max(axis=1)
    padded = np.pad(mx, w, mode="edge")
    lift = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1).mean(axis=1)
    root = root.copy()
    root[:, 1] += lift
    return root


def _leg_ik(solver, rig, root, world_q, euler_app, local_q, heads, tails, contacts, frame_time, opts):
    """CCD on both legs; ``heads``/``tails``: {joint: (F, 3)} of the thighs and feet at least."""
    F = world_q.shape[0]
    fps = 1.0 / frame_time
    blend = max(1, int(round(opts.blend_seconds * fps)))
    for side_i, side in enumerate(("Left", "Right")):
        kt, ks, kf = (rig.index(f"{side}_{n}") for n in ("Thigh", "Shin", "Foot"))
        ankle = heads[kf].copy()
        goal = ankle.copy()
        if opts.foot_lock:
            w, run = contacts_mod.lock_weights(contacts[:, side_i], blend)
            runs = contacts_mod.contact_runs(contacts[:, side_i])
            if runs:
                locks = np.array([ankle[s:e].mean(axis=0) for s, e in runs])
                locks[:, 1] = np.maximum(locks[:, 1], rig.heads[kf, 1])  # stand on the floor
                target = locks[np.maximum(run, 0)]
                goal = np.where((run >= 0)[:, None], ankle + w[:, None] * (target - ankle), ankle)
        # floor: ankle and toe never below their rest heights over y = 0
        toe = tails[kf]
        lift = np.maximum.reduce([np.zeros(F), rig.heads[kf, 1] - goal[:, 1],
                                  rig.tails[kf, 1] - (toe[:, 1] + goal[:, 1] - ankle[:, 1])])
        # a foot in the air keeps the source's leg shape (bending the knee to clear the floor
        # was the worst frame of whole takes, e.g. a T-pose frame 0): _lift_root raises the
        # hips there instead; near contacts (the lock blend) the IK lifts the foot
        near = contacts_mod.lock_weights(contacts[:, side_i], blend)[0] > 0 if opts.foot_lock else \
            contacts[:, side_i]
        goal[:, 1] += np.where(near, lift, 0.0)
        active = rot.vnorm(goal - ankle) > 1e-6
        if not np.any(active):
            continue
        n_active = int(active.sum())
        if n_active == F:  # every frame: plain slices instead of boolean gathers (same values)
            active = slice(None)
        wt = world_q[active, kt]
        theta = euler_app[active, ks, rig.joints[ks].rotation_order.index("X")]
        lo, hi = rig.joints[ks].limits.get("X", (0.0, 155.0))
        # the hip frame is fixed during the leg IK: W_hip C_thigh once, for every clamp step
        pf = solver.parent_frame(kt, world_q[active, rig.parents[kt]])
        pf_inv = rot.qconj(pf)

        def clamp(w, _j=kt, _pf=pf, _pf_inv=pf_inv):  # this side's frames, bound now
            e = _project(rot.qmul(_pf_inv, w), rig.joints[_j], None, True)
            return rot.qmul(_pf, rot.qfrom_euler(e, rig.joints[_j].rotation_order))

        clamp_c = _clamp_3dof_components(rig.joints[kt], world_q[active, rig.parents[kt]],
                                         solver.c[kt], pf) if opts.limits else None

        w_new, th_new = ik_mod.ccd_two_bone(heads[kt][active], wt, solver.c[ks], theta,
                                            rig.lengths[kt], rig.lengths[ks], goal[active],
                                            limits=(np.radians(lo), np.radians(hi)),
                                            clamp_upper=clamp if opts.limits and clamp_c is None else None,
                                            clamp_upper_components=clamp_c)
        # where the thigh's limits defeated the CCD (no closer to the goal), the source's leg stays
        w_new, th_new = ik_mod.keep_if_not_closer(heads[kt][active], wt, theta, w_new, th_new, solver.c[ks],
                                                  rig.lengths[kt], rig.lengths[ks], goal[active])
        foot_world = np.ascontiguousarray(world_q[active, kf])  # keep the foot's world orientation
        # thigh (3 DOF): exact
        P = solver.local_from_world(kt, world_q[active, rig.parents[kt]], w_new)
        e = _project(P, rig.joints[kt], None, opts.limits)  # 3 DOF: limits only
        euler_app[active, kt] = e
        q_t = rot.qfrom_euler(e, rig.joints[kt].rotation_order)
        w_t = rot.qmul(pf, q_t)
        local_q[active, kt] = q_t
        world_q[active, kt] = w_t
        # shin: hinge only
        es = np.zeros((n_active, 3))
        es[:, rig.joints[ks].rotation_order.index("X")] = th_new
        euler_app[active, ks] = es
        q_s = rot.qfrom_euler(es, rig.joints[ks].rotation_order)
        w_s = solver.world_from_local(ks, w_t, q_s)
        local_q[active, ks] = q_s
        world_q[active, ks] = w_s
        # foot: re-solve to the old world frame
        d = rot.qrot(foot_world, _Y)
        e, q, wq, _ = solver.solve_joint_components(kf, rot._comps(w_s), foot_world, d)  # = solve_joint
        euler_app[active, kf], local_q[active, kf], world_q[active, kf] = e, q, wq
    return world_q, euler_app, local_q


def _clamp_3dof_components(joint, w_parent: np.ndarray, c: np.ndarray, pf: np.ndarray):
    """The leg IK's thigh clamp ``W -> pf * Q(limited euler(pf^-1 W))`` on component tuples (see
    ik.ccd_two_bone), the same operations as ``_project(..., limits_3dof=True)`` for a 3-DOF
    joint with limits; None for any other joint (the caller then uses the array version)."""
    if len(joint.dof) != 3 or not joint.limits:
        return None
    order = joint.rotation_order
    pf_c = rot._comps(pf)  # pf = W_parent C, as world_from_local computes it
    wp_inv_c = rot._comps(rot.qconj(w_parent))
    c_inv = tuple(rot.qconj(c)[k] for k in range(4))
    bounds = [(k, np.radians(joint.limits[a][0]), np.radians(joint.limits[a][1]))
              for k, a in enumerate(order) if a in joint.limits]
    lim = {k: (lo, hi) for k, lo, hi in bounds}

    def clamp(w):
        # local_from_world: C^-1 (W_parent^-1 W), in that association
        P = rot._qnormalize(rot._qmul(c_inv, rot._qmul(wp_inv_c, w)))
        e = list(rot.euler_from_components(*P, order))
        alt = [_wrap(e[0] + np.pi), _wrap(np.pi - e[1]), _wrap(e[2] + np.pi)]
        pick = _abs_sum(alt) < _abs_sum(e)  # (|a0| + |a1|) + |a2|, the same sums
        e = [np.where(pick, a_, e_) for a_, e_ in zip(alt, e, strict=True)]
        outside = np.zeros(len(e[0]), dtype=bool)
        for k, lo, hi in bounds:
            outside |= (e[k] < lo) | (e[k] > hi)
        # a frame inside the limits keeps w: rebuilding it from its angles gives the same
        # rotation to rounding (1e-16), so only the clamped frames are rebuilt
        out = np.flatnonzero(outside)
        if not len(out):
            return w
        e = [np.clip(e[k][out], *lim[k]) if k in lim else e[k][out] for k in range(3)]
        # qfrom_euler: the first axis quaternion, then the others multiplied on the left
        half = 0.5 * e[0]
        q = [np.zeros_like(half)] * 4
        q[0] = np.cos(half)
        q[1 + "XYZ".index(order[0])] = np.sin(half)
        for i in range(1, 3):
            q = list(_qmul_axis_left(q, order[i], e[i]))
        rebuilt = rot._qmul(tuple(c[out] for c in pf_c), tuple(q))
        w = tuple(np.array(c, float) for c in w)
        for c, r in zip(w, rebuilt, strict=True):
            c[out] = r
        return w

    return clamp


def _abs_sum(v):
    """``(|v0| + |v1|) + |v2|`` (in place on fresh arrays)."""
    out = np.abs(v[0])
    t = np.abs(v[1])
    out += t
    np.abs(v[2], out=t)
    out += t
    return out


def _qmul_axis_left(q, axis: str, angle):
    """``axis_quat(axis, angle) * q`` on components (rotations.qmul_axis(left=True))."""
    half = 0.5 * np.asarray(angle, float)
    c, s = np.cos(half), np.sin(half)
    k = "XYZ".index(axis)
    w = q[0]
    v = q[1:]
    qk, q1, q2 = v[k], v[(k + 1) % 3], v[(k + 2) % 3]
    out = [None] * 4
    r0, t = w * c, qk * s
    if rot._same_arrays(r0, t):
        try:  # the same products and sums, in place
            r0 -= t
            out[0] = r0
            r = qk * c
            np.multiply(w, s, out=t)
            r += t
            out[1 + k] = r
            r = q1 * c
            np.multiply(q2, s, out=t)
            r -= t
            out[1 + (k + 1) % 3] = r
            r = q2 * c
            np.multiply(q1, s, out=t)
            r += t
            out[1 + (k + 2) % 3] = r
            return tuple(out)
        except ValueError:
            pass
    out[0] = w * c - qk * s
    out[1 + k] = qk * c + w * s
    out[1 + (k + 1) % 3] = q1 * c - q2 * s
    out[1 + (k + 2) % 3] = q2 * c + q1 * s
    return tuple(out)


def _arm_ik(solver, rig, root, world_q, euler_app, local_q, heads, src, scale):
    """Pull each wrist onto the source wrist, relative to the shoulder and scaled."""
    for side in ("Left", "Right"):
        ku, kf, kh = (rig.index(f"{side}_{n}") for n in ("Shoulder", "Forearm", "Hand"))
        arm_src = src.heads[:, kh] - src.heads[:, ku]
        src_len = np.linalg.norm(src.rest_heads[kf] - src.rest_heads[ku]) + \
            np.linalg.norm(src.rest_heads[kh] - src.rest_heads[kf])
        tgt_len = rig.lengths[ku] + rig.lengths[kf]
        goal = heads[:, ku] + arm_src * (tgt_len / max(src_len, 1e-9))
        order = rig.joints[kf].rotation_order
        theta = euler_app[:, kf, order.index("X")]
        twist = euler_app[:, kf, order.index("Y")]
        # IK on the hinge with the forearm twist kept: C includes nothing of the twist since
        # Rx(theta) Ry(twist) leaves the bone direction to theta alone
        lo, hi = rig.joints[kf].limits.get("X", (0.0, 155.0))
        w_new, th_new = ik_mod.ccd_two_bone(heads[:, ku], world_q[:, ku], solver.c[kf], theta,
                                            rig.lengths[ku], rig.lengths[kf], goal,
                                            limits=(np.radians(lo), np.radians(hi)))
        hand_world = world_q[:, kh]
        p = world_q[:, rig.parents[ku]]
        P = solver.local_from_world(ku, p, w_new)
        e = rot.qto_euler(P, rig.joints[ku].rotation_order)
        euler_app[:, ku] = e
        local_q[:, ku] = rot.qfrom_euler(e, rig.joints[ku].rotation_order)
        world_q[:, ku] = solver.world_from_local(ku, p, local_q[:, ku])
        ef = np.zeros_like(euler_app[:, kf])
        ef[:, order.index("X")] = th_new
        ef[:, order.index("Y")] = twist
        euler_app[:, kf] = ef
        local_q[:, kf] = rot.qfrom_euler(ef, order)
        world_q[:, kf] = solver.world_from_local(kf, world_q[:, ku], local_q[:, kf])
        d = rot.qrot(hand_world, _Y)
        e, q, wq = solver.solve_joint(kh, world_q[:, kf], hand_world, d)
        euler_app[:, kh], local_q[:, kh], world_q[:, kh] = e, q, wq
    return world_q, euler_app, local_q


# --------------------------------------------------------------------------- output
def result_to_motion(result: RetargetResult, rig: Rig = RIG, *, rotation_channels: str = "ZXY") -> "bvh_mod.Motion":
    """The 16-joint rig Motion (Y-up, metres, exact joint names) for :func:`bvh.write_bvh`.

    A BVH local rotation is expressed in world-aligned rest axes, so each joint's BVH rotation
    is the pose rotation conjugated by its rest frame: ``L = R_rest P R_rest^-1``."""
    # conjugation by a unit quaternion keeps w and rotates the vector part: (P_w, R_rest P_v)
    m = rot.qto_matrix(rot.qfrom_matrix(rig.rest_frames))  # (16,3,3)
    pq = np.asarray(result.local_quaternions, float)
    pw, px, py, pz = (np.ascontiguousarray(pq[..., k]) for k in range(4))  # (F, 16) each
    lq = [pw]
    for a in range(3):
        v = m[:, a, 0] * px
        v += m[:, a, 1] * py
        v += m[:, a, 2] * pz
        lq.append(v)
    lq = tuple(lq)  # the components of the BVH local quaternions (from_arrays takes them so)
    end_sites = []
    has_child = set(int(p) for p in rig.parents if p >= 0)
    for j in range(len(rig.names)):
        end_sites.append(None if j in has_child else rig.tails[j] - rig.heads[j])
    path = None
    if result.source_path:
        path = os.path.splitext(os.path.basename(result.source_path))[0] + ".bvh"
    return bvh_mod.Motion.from_arrays(rig.names, rig.parents, rig.offsets, lq,
                                      result.root_translation, result.frame_time,
                                      end_sites=end_sites, rotation_channels=rotation_channels,
                                      path=path, meta={"normalized": True, "unit_scale": 1.0,
                                                       "up": "Y", "source_units": "m"})
