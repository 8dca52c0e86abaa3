"""CCD inverse kinematics for a two-bone limb with a hinge (thigh + knee, upper arm + elbow).

Cyclic Coordinate Descent (Wang & Chen 1991; Kenwright 2012 for a survey): each iteration
rotates the hinge about its own axis so the end points at the goal (clamped to the hinge
limits, so a knee never bends backwards), then rotates the upper bone (3 DOF) by the shortest
arc that brings the end onto the goal line. Everything is vectorized over frames; the loop is
over a fixed, small number of iterations.

Chain model (matches ``rig.py``): the upper bone's world frame ``W_u`` (quaternion of its bone
frame, Y along the bone), upper length ``L_u``; the lower bone's world frame is
``W_u * C * Rx(theta) * T`` where ``C = R_upper_rest^-1 R_lower_rest`` is constant and ``T`` a
twist about the lower bone's own Y axis that IK leaves alone; lower length ``L_l``.
"""
from __future__ import annotations

import numpy as np

from . import rotations as rot

# the component-major operations of rotations (tuples of contiguous arrays, the same values as
# its array functions): the IK loop runs on them
from .rotations import (
    _comps,
    _cross,
    _qbetween,
    _qmul,
    _qmul_axis_x,
    _qnormalize,
    _qrot_x,
    _qrot_y,
    _unit,
    _vadd,
    _vdot,
    _vnorm,
    _vsub,
)

__all__ = ["ccd_two_bone", "two_bone_end", "keep_if_not_closer"]

_Y = np.array([0.0, 1.0, 0.0])
_X = np.array([1.0, 0.0, 0.0])
_HINGE_LIMITS = (0.0, np.radians(155.0))  # radians; rig.py's knee/elbow flexion range


def two_bone_end(root, w_upper, c_quat, theta, len_upper, len_lower):
    """(knee, end) world positions of the chain."""
    knee = root + rot.qrot(w_upper, _Y * len_upper)
    w_lower = rot.qmul_axis(rot.qmul(w_upper, c_quat), "X", theta)
    end = knee + rot.qrot(w_lower, _Y * len_lower)
    return knee, end


def ccd_two_bone(root, w_upper, c_quat, theta, len_upper, len_lower, goal,
                 limits=_HINGE_LIMITS, iterations: int = 10, tol: float = 1e-4,
                 clamp_upper=None, clamp_upper_components=None):
    """Solve for (w_upper (N,4), theta (N,)) so the chain end reaches ``goal`` (N,3).

    ``clamp_upper(w_upper) -> w_upper``, if given, puts the upper bone back inside its joint
    limits after every step, so the solution respects them (the hinge then does more work).
    ``clamp_upper_components`` is the same on a tuple of the four component arrays (w, x, y, z)
    (what the solver runs on, see below); give one of the two.

    The iterations run on component-major data (a tuple of contiguous 1-D arrays per quaternion
    or vector): the same products as :mod:`voice_anim.motion.rotations` element for element, without
    the strided component access of (N, 4) arrays."""
    W = _comps(np.array(w_upper, float))
    theta = np.array(theta, float)
    C = tuple(np.asarray(c_quat, float)[..., k] for k in range(4))
    R = _comps(np.asarray(root, float))
    G = _comps(np.asarray(goal, float))
    lo, hi = limits
    goal_root = _vsub(G, R)
    goal_dir = _unit(goal_root)  # what qbetween makes of it, every iteration alike
    y_up = float(len_upper)  # the bone vectors (0, L, 0), as two_bone_end has them
    y_low = float(len_lower)

    def half_cos_sin(t):
        half = 0.5 * t
        return np.cos(half), np.sin(half)

    cs = half_cos_sin(theta)
    for _ in range(iterations):
        # the knee and the hinge frame depend on the upper bone only: once per iteration
        w_uc = _qmul(W, C)
        knee = _vadd(R, _qrot_y(W, y_up))
        end = _vadd(knee, _qrot_y(_qmul_axis_x(w_uc, theta, cs), y_low))
        if np.max(_vnorm(_vsub(end, G)), initial=0.0) < tol:
            break
        # 1) hinge about its axis
        axis = _qrot_x(w_uc)
        u = _vsub(end, knee)
        g = _vsub(G, knee)
        du, dg = _vdot(u, axis), _vdot(g, axis)
        # u - axis (u . axis), g likewise (in place: the same products and differences)
        u_p, g_p = [], []
        for uk, gk, ak in zip(u, g, axis, strict=True):
            r = ak * du
            u_p.append(np.subtract(uk, r, out=r))
            r = ak * dg
            g_p.append(np.subtract(gk, r, out=r))
        phi = np.arctan2(_vdot(axis, _cross(u_p, g_p)), _vdot(u_p, g_p))
        phi += theta  # theta + phi
        theta = np.clip(phi, lo, hi, out=phi)
        cs = half_cos_sin(theta)  # also the next iteration's (theta only changes here)
        # 2) upper bone: shortest arc from the current end direction to the goal direction
        end = _vadd(knee, _qrot_y(_qmul_axis_x(w_uc, theta, cs), y_low))
        q = _qbetween(_vsub(end, R), goal_root, goal_dir)
        W = _qnormalize(_qmul(q, W))
        if clamp_upper_components is not None:
            W = clamp_upper_components(W)
        elif clamp_upper is not None:
            W = _comps(clamp_upper(np.stack(W, axis=-1)))
    return np.stack(W, axis=-1), theta


def keep_if_not_closer(root, w_old, th_old, w_new, th_new, c_quat, len_upper, len_lower, goal):
    """``(w_new, th_new)``, except on the frames where the chain end is no closer to ``goal`` than
    with ``(w_old, th_old)``: those keep the old pose. A clamp of the upper bone's limits can turn
    the CCD's upper bone far away without bringing the end closer (90-98 deg on a thigh of a
    Bandai-Namco dance); the pose the IK started from is then the better one."""
    _, end_old = two_bone_end(root, w_old, c_quat, th_old, len_upper, len_lower)
    _, end_new = two_bone_end(root, w_new, c_quat, th_new, len_upper, len_lower)
    worse = rot.vnorm(end_new - goal) > rot.vnorm(end_old - goal)
    if not np.any(worse):
        return w_new, th_new
    return np.where(worse[:, None], w_old, w_new), np.where(worse, th_old, th_new)
