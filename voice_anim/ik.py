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

__all__ = ["ccd_two_bone", "two_bone_end"]

_Y = np.array([0.0, 1.0, 0.0])
_X = np.array([1.0, 0.0, 0.0])


def two_bone_end(root, w_upper, c_quat, theta, len_upper, len_lower):
    """(knee, end) world positions of the chain."""
    knee = root + len_upper * rot.qaxis(w_upper, 1)
    w_lower = rot.qmul_axis(rot.qmul(w_upper, c_quat), "X", theta)
    end = knee + len_lower * rot.qaxis(w_lower, 1)
    return knee, end


def ccd_two_bone(root, w_upper, c_quat, theta, len_upper, len_lower, goal,
                 limits=(0.0, np.radians(155.0)), iterations: int = 10, tol: float = 1e-4,
                 clamp_upper=None):
    """Solve for (w_upper (N,4), theta (N,)) so the chain end reaches ``goal`` (N,3).

    ``clamp_upper(w_upper) -> w_upper``, if given, puts the upper bone back inside its joint
    limits after every step, so the solution respects them (the hinge then does more work)."""
    w_upper = np.array(w_upper, float)
    theta = np.array(theta, float)
    c_quat = np.asarray(c_quat, float)
    lo, hi = limits
    goal_root = goal - root
    for _ in range(iterations):
        # the knee and the hinge frame depend on the upper bone only: once per iteration
        w_uc = rot.qmul(w_upper, c_quat)
        knee = root + len_upper * rot.qaxis(w_upper, 1)
        end = knee + len_lower * rot.qaxis(rot.qmul_axis(w_uc, "X", theta), 1)
        if np.max(rot.vnorm(end - goal), initial=0.0) < tol:
            break
        # 1) hinge about its axis
        axis = rot.qaxis(w_uc, 0)
        u = end - knee
        g = goal - knee
        u_p = u - axis * rot.vdot(u, axis, keepdims=True)
        g_p = g - axis * rot.vdot(g, axis, keepdims=True)
        phi = np.arctan2(rot.vdot(axis, rot.cross(u_p, g_p)), rot.vdot(u_p, g_p))
        theta = np.clip(theta + phi, lo, hi)
        # 2) upper bone: shortest arc from the current end direction to the goal direction
        end = knee + len_lower * rot.qaxis(rot.qmul_axis(w_uc, "X", theta), 1)
        q = rot.qbetween(end - root, goal_root)
        w_upper = rot.qnormalize(rot.qmul(q, w_upper))
        if clamp_upper is not None:
            w_upper = clamp_upper(w_upper)
    return w_upper, theta
