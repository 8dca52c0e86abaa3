"""The source skeleton: a normalised BVH reduced to what the 16-joint rig needs (numpy, no bpy).

Both the solve (:mod:`voice_anim.motion.retarget`) and the metrics
(:mod:`voice_anim.motion.metrics`) read it, so it lives apart from both.

* :func:`source_skeleton`: per rig joint, the source head/tail world positions over frames and
  the world rotation of the mapped joint. The *bone direction* of a rig joint is the source
  direction from its mapped joint to the joint mapped on the rig joint's tail (the next mapped
  joint, or fingers/toes/End Site). The rest is the OFFSET pose or frame 0 (``rest='auto'``
  picks the one whose bone directions are closer to the rig's T-pose, so the cgspeed files,
  whose frame 0 is a T-pose and OFFSET pose is not, use frame 0).
* :func:`reference_frames`: the rest-aligned source frames ``S(t) * A``. A global rotation
  ``G`` turns the rig's facing onto the source's; per bone, ``A = S_rest^-1 * Q(G d_rig ->
  d_src) * G * R_rest`` (``Q`` the shortest arc between the rest bone directions), so the
  reference twists like the source while it is T-pose-aligned.
* :func:`desired_frames`: the reference swung onto the exact source bone direction. The twist
  of the hips and the trunk comes from the source's hip and shoulder lines, the twist of the
  thigh and the upper arm from the plane of the knee/elbow (so the 1-DOF knee and the 1-DOF
  elbow flexion can reach the source's bend), blended back to the reference when the limb is
  straight.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import rotations as rot
from .mapping import END_JOINTS, Mapping, end_tail_spec
from .rig import RIG, Rig

__all__ = ["SourceSkeleton", "source_skeleton", "source_joints_read", "reference_frames", "desired_frames"]

_X = np.array([1.0, 0.0, 0.0])
_HINGE_PARENT = {"Left_Thigh": "Left_Shin", "Right_Thigh": "Right_Shin",
                 "Left_Shoulder": "Left_Forearm", "Right_Shoulder": "Right_Forearm"}


@dataclass
class SourceSkeleton:
    """The normalised source reduced to what the rig needs: per rig joint, head/tail world
    positions over frames, world rotation of the mapped joint, and the chosen rest."""

    heads: np.ndarray  # (F,16,3)
    tails: np.ndarray  # (F,16,3)
    rotations: np.ndarray  # (F,16,4) world rotation of each mapped source joint
    rest_heads: np.ndarray  # (16,3)
    rest_tails: np.ndarray  # (16,3)
    rest_rotations: np.ndarray  # (16,4)
    rest_used: str
    body_height: float
    leg_length: float  # mean thigh + shin length, metres
    # reference_frames() of this skeleton, kept by the first call (per rig): the solve and the
    # metrics both need it
    _ref_cache: tuple | None = field(default=None, repr=False, compare=False)
    _dir_cache: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def directions(self) -> np.ndarray:
        """(F,16,3) unit bone directions (computed once; read-only)."""
        if self._dir_cache is None:
            d = self.tails - self.heads
            d = d / np.maximum(rot.vnorm(d, keepdims=True), 1e-12)
            d.flags.writeable = False
            self._dir_cache = d
        return self._dir_cache


def _tail_points(motion, mapping: Mapping, rig: Rig, wq, wp, col=None) -> np.ndarray:
    """(F,16,3) source tail point of every rig bone. ``col``: column of each source joint in
    ``wq``/``wp`` (None: the joint's own index)."""
    names = motion.names
    idx = {n: i for i, n in enumerate(names)}
    def c_of(k):
        if col is None:
            return k
        if col[k] < 0:  # source_joints_read and this function disagree: a bug, not bad input
            raise AssertionError(f"source joint {names[k]!r} has no world transform column")
        return int(col[k])

    child_of = _chain_children(rig)
    F = wp.shape[0]
    tails = np.empty((F, len(rig.names), 3))
    for j, tname in enumerate(rig.names):
        src_j = idx[mapping.joints[tname]]
        src = c_of(src_j)
        c = child_of.get(tname)
        if c is not None:
            tails[:, j] = wp[:, c_of(idx[mapping.joints[c]])]
            continue
        spec = mapping.tails.get(tname) or end_tail_spec(motion, mapping.joints[tname], tname)
        pts = []
        for s in spec:
            if s.endswith("@end"):
                k = idx.get(s[:-4])
                if k is not None and motion.joints[k].end_site is not None:
                    pts.append(wp[:, c_of(k)] + rot.qrot(wq[:, c_of(k)], motion.joints[k].end_site))
            elif s in idx:
                pts.append(wp[:, c_of(idx[s])])
        if pts:
            tails[:, j] = np.mean(pts, axis=0)
        else:  # extend the joint's own offset, rotated by the joint
            off = motion.joints[src_j].offset
            if np.linalg.norm(off) < 1e-9:
                off = np.array([0.0, 0.1, 0.0])
            tails[:, j] = wp[:, src] + rot.qrot(wq[:, src], off)
        # guard against zero-length end bones
        bad = rot.vnorm(tails[:, j] - wp[:, src]) < 1e-9
        if np.any(bad):
            tails[bad, j] = wp[bad, src] + rot.qrot(wq[bad, src], np.array([0.0, 0.1, 0.0]))
    return tails


def source_joints_read(motion, mapping: Mapping, rig: Rig) -> list[int]:
    """Indices of the source joints whose world transforms :func:`source_skeleton` reads (the
    mapped joints and the tail points of _tail_points); the FK needs only them and their
    ancestors (fingers, thumbs, toes... are never read)."""
    idx = {n: i for i, n in enumerate(motion.names)}
    child_of = _chain_children(rig)
    out = set()
    for tname in rig.names:
        out.add(idx[mapping.joints[tname]])
        if child_of.get(tname) is not None:
            continue  # the child's mapped joint, already in
        spec = mapping.tails.get(tname) or end_tail_spec(motion, mapping.joints[tname], tname)
        for s in spec:
            k = idx.get(s[:-4] if s.endswith("@end") else s)
            if k is not None:
                out.add(k)
    return sorted(out)


def _chain_children(rig: Rig) -> dict[str, str]:
    out = {}
    for j, name in enumerate(rig.names):
        for k, other in enumerate(rig.names):
            if rig.parents[k] == j and np.linalg.norm(rig.heads[k] - rig.tails[j]) < 1e-6:
                out[name] = other
                break
    return out


def _rest_score(dirs: np.ndarray, rig: Rig, heads: np.ndarray) -> float:
    """Mean angle (deg) between rest bone directions and the rig's, after facing alignment."""
    g = _facing_rotation(heads, rig)
    tgt = rig.tails - rig.heads
    tgt = tgt / rot.vnorm(tgt, keepdims=True)
    tgt = rot.qrot(g, tgt)
    cos = np.clip(rot.vdot(dirs, tgt), -1, 1)
    return float(np.degrees(np.arccos(cos)).mean())


def _facing_rotation(heads: np.ndarray, rig: Rig) -> np.ndarray:
    """Quaternion G taking the rig's rest body frame (left=+X, up=+Y) onto the source's."""
    n = rig.names
    i = {k: n.index(k) for k in n}
    lat = (heads[i["Left_Thigh"]] - heads[i["Right_Thigh"]]) + \
          (heads[i["Left_Shoulder"]] - heads[i["Right_Shoulder"]])
    up = heads[i["Neck"]] - heads[i["Hip"]]
    return _frame_quat(up, lat)


def _frame_quat(y_dir: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """Quaternion of the frame with Y along ``y_dir`` and X as close as possible to ``x_hint``."""
    y = y_dir / np.maximum(rot.vnorm(y_dir, keepdims=True), 1e-12)
    x = x_hint - y * rot.vdot(x_hint, y, keepdims=True)
    nx = rot.vnorm(x, keepdims=True)
    # fall back to any perpendicular when the hint is parallel to y
    alt = rot.cross(y, np.where(np.abs(y[..., :1]) < 0.9, _X, np.array([0.0, 0.0, 1.0])))
    x = np.where(nx < 1e-9, alt, x)
    x = x / np.maximum(rot.vnorm(x, keepdims=True), 1e-12)
    z = rot.cross(x, y)
    return rot.qfrom_matrix(np.stack([x, y, z], axis=-1))


def source_skeleton(motion, mapping: Mapping, rig: Rig = RIG, rest: str = "auto",
                    world=None) -> SourceSkeleton:
    # world: (wq, wp) of every joint, or (sub, wq, wp) of the joints sub (world_transforms_of)
    """The :class:`SourceSkeleton` of normalised ``motion`` under ``mapping``; ``rest``: 'auto',
    'bind' or 'first_frame'; ``world``: precomputed world transforms, ``(wq, wp)`` of every
    joint or ``(sub, wq, wp)`` of joints ``sub``."""
    if world is None:
        world = motion.world_transforms()
    col = None
    if len(world) == 3:
        sub, wq, wp = world
        col = np.full(len(motion.joints), -1, dtype=np.int64)
        col[sub] = np.arange(len(sub))
    else:
        wq, wp = world
    idx = {n: i for i, n in enumerate(motion.names)}
    src_m = np.array([idx[mapping.joints[t]] for t in rig.names])
    src = src_m if col is None else col[src_m]
    heads = wp[:, src]
    tails = _tail_points(motion, mapping, rig, wq, wp, col)
    rotations = wq[:, src]
    # rest candidates: OFFSET pose (rotations identity) and frame 0
    bq, bp = _bind_world(motion)
    b_tails = _tail_points(motion, mapping, rig, bq[None], bp[None])[0]
    cand = {"bind": (bp[src_m], b_tails, bq[src_m])}
    if heads.shape[0]:
        cand["first_frame"] = (heads[0], tails[0], rotations[0])
    if rest == "auto":
        scores = {}
        for k, (h, t, _) in cand.items():
            d = t - h
            d = d / np.maximum(rot.vnorm(d, keepdims=True), 1e-12)
            scores[k] = _rest_score(d, rig, h)
        rest_used = min(scores, key=scores.get)
    else:
        if rest not in cand:
            raise ValueError(f"rest must be 'auto', 'first_frame' or 'bind', not {rest!r}")
        rest_used = rest
    rh, rt, rq = cand[rest_used]
    # End bones (head, hands, feet) have arbitrary tails (End Sites, toes, fingers): their
    # direction is taken rest-aligned, i.e. the rig's rest relation to the parent bone, carried
    # by the source joint's rotation from its rest: d(t) = S(t) S_rest^-1 e*, with
    # e* = Q(G p_rig -> p_src) G e_rig.
    rt = rt.copy()
    g = _facing_rotation(rh, rig)
    ri = {n: k for k, n in enumerate(rig.names)}
    for name in END_JOINTS:
        j = ri[name]
        p = int(rig.parents[j])
        p_src = rt[p] - rh[p]
        p_rig = rig.tails[p] - rig.heads[p]
        e_rig = rig.tails[j] - rig.heads[j]
        e_star = rot.qrot(rot.qbetween(rot.qrot(g, p_rig), p_src), rot.qrot(g, e_rig))
        length = max(np.linalg.norm(rt[j] - rh[j]), 1e-6)
        e_star = e_star / np.linalg.norm(e_star) * length
        rt[j] = rh[j] + e_star
        delta = rot.qmul(rotations[:, j], rot.qconj(rq[j]))
        tails[:, j] = heads[:, j] + rot.qrot(delta, e_star)
    i = {k: rig.names.index(k) for k in rig.names}
    leg = []
    for s in ("Left", "Right"):
        leg.append(np.linalg.norm(rh[i[f"{s}_Shin"]] - rh[i[f"{s}_Thigh"]]) +
                   np.linalg.norm(rh[i[f"{s}_Foot"]] - rh[i[f"{s}_Shin"]]))
    allpts = np.concatenate([rh, rt])
    height = float(np.ptp(allpts[:, 1]))
    if height < 1e-6:
        height = float(np.linalg.norm(np.ptp(allpts, axis=0)))
    return SourceSkeleton(heads, tails, rotations, rh, rt, rq, rest_used, max(height, 1e-6),
                          float(np.mean(leg)))


def _bind_world(motion):
    """World rotations/positions of the OFFSET pose (identity rotations, OFFSET translations)."""
    J = len(motion.joints)
    pos = motion.rest_positions()
    return rot.qidentity((J,)), pos


# --------------------------------------------------------------------------- frames asked of the rig
def _bend_weight(a: np.ndarray, b: np.ndarray, full_deg: float = 15.0) -> np.ndarray:
    s = rot.vnorm(rot.cross(a, b))
    return np.clip(s / np.sin(np.radians(full_deg)), 0.0, 1.0)


def _plane_normal(a: np.ndarray, b: np.ndarray, fallback: np.ndarray, one_way: bool = False) -> np.ndarray:
    """Unit ``a x b`` (hinge axis of a bend from a towards b), blended into ``fallback`` (made
    perpendicular to a) when a and b are nearly parallel."""
    n = rot.cross(a, b)
    n_hat = n / np.maximum(rot.vnorm(n, keepdims=True), 1e-12)
    fb = fallback - a * rot.vdot(fallback, a, keepdims=True)
    fb = fb / np.maximum(rot.vnorm(fb, keepdims=True), 1e-12)
    if one_way:
        n_hat = np.where(rot.vdot(n_hat, fb, keepdims=True) < 0, -n_hat, n_hat)
    w = _bend_weight(a, b)[:, None]
    x = w * n_hat + (1 - w) * fb
    bad = rot.vnorm(x) < 1e-6
    x[bad] = fb[bad]
    return x / np.maximum(rot.vnorm(x, keepdims=True), 1e-12)


def reference_frames(src: SourceSkeleton, rig: Rig = RIG) -> np.ndarray:
    """(F,16,4) rest-aligned source frames ``S(t) * A`` (see step 3 of the module docstring):
    what each rig bone's world frame would be if the rig had every DOF of the source."""
    ref_c = _reference_components(src, rig)
    if src._ref_cache[1] is None:  # the stacked array, built when first asked for (metrics)
        ref = np.stack(ref_c, axis=-1)
        ref.flags.writeable = False  # shared by every caller
        src._ref_cache = (rig, ref, ref_c)
    return src._ref_cache[1]


def _reference_components(src: SourceSkeleton, rig: Rig) -> tuple:
    """:func:`reference_frames` as its four (F,16) components (what the solve reads), cached on
    ``src`` per rig."""
    cached = src._ref_cache
    if cached is not None and cached[0] is rig:
        return cached[2]
    g = _facing_rotation(src.rest_heads, rig)
    rest_q = rot.qfrom_matrix(rig.rest_frames)
    tgt_dir = rig.tails - rig.heads
    rest_dir = src.rest_tails - src.rest_heads
    q_align = rot.qbetween(rot.qrot(g, tgt_dir), rest_dir)  # (16,4)
    A = rot.qmul(rot.qconj(src.rest_rotations), rot.qmul(q_align, rot.qmul(g, rest_q)))
    # component-major product (rotations._qmul: the same values as rot.qmul(src.rotations, A))
    ref_c = rot._qmul(rot._comps(src.rotations), tuple(A[:, k] for k in range(4)))
    src._ref_cache = (rig, None, ref_c)
    return ref_c


def desired_frames(src: SourceSkeleton, rig: Rig) -> np.ndarray:
    """(16,F,4) desired world bone frames, joint-major: the reference frames swung onto the exact
    source bone directions, with the twist rules of the module docstring (hip and shoulder lines
    for the hips and the trunk, knee/elbow planes for thighs and upper arms)."""
    names = rig.names
    i = {n: k for k, n in enumerate(names)}
    d_src = src.directions  # (F,16,3)
    w_ref_c = _reference_components(src, rig)  # reference_frames(), as components
    # swing the reference onto the exact direction (component-major, same values as
    # qmul(qbetween(qrot(w_ref, Y), d_src), w_ref))
    y_ref = rot._qrot_y(w_ref_c, 1.0)
    w_des = np.stack([c.T for c in rot._qmul(rot._qbetween(y_ref, rot._comps(d_src)), w_ref_c)], axis=-1)
    # twist rules
    h = src.heads
    hip_lat = h[:, i["Left_Thigh"]] - h[:, i["Right_Thigh"]]
    sh_lat = h[:, i["Left_Shoulder"]] - h[:, i["Right_Shoulder"]]
    for name, lat in (("Hip", hip_lat), ("Trunk_comp", sh_lat)):
        k = i[name]
        x_rest = rig.rest_frames[k][:, 0]  # (1,0,0) for both
        # lateral hint expressed so that the rig's rest X maps onto it
        w_des[k] = _frame_quat(d_src[:, k], lat * np.sign(x_rest[0] or 1.0))
    for upper, lower in _HINGE_PARENT.items():
        ku, kl = i[upper], i[lower]
        u, f = d_src[:, ku], d_src[:, kl]
        x_ref = rot.qrot(w_des[ku], _X)
        hint = _plane_normal(u, f, x_ref, one_way=upper.endswith("Thigh"))
        if upper.endswith("Thigh"):
            # a straight leg takes its twist from the plane of shin and foot (toe direction)
            foot = d_src[:, i[lower.replace("Shin", "Foot")]]
            foot_n = _plane_normal(foot, f, x_ref)
            w_knee = _bend_weight(u, f)
            hint = w_knee[:, None] * hint + (1 - w_knee[:, None]) * foot_n
        w_des[ku] = _frame_quat(u, hint)
    return w_des
