"""The clip data model: :class:`Motion` (a BVH hierarchy and its channel table) and
:class:`BVHJoint` (numpy only, no bpy).

A :class:`Motion` keeps the clip in FILE units and axes. Position channels carry the *full*
local translation of their joint, so a component that has a channel replaces the OFFSET
component; components without a channel keep the OFFSET. :mod:`voice_anim.motion.bvh` reads and
normalises Motions and re-exports these names; :mod:`voice_anim.motion.bvh_writer` writes them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import BVHError
from ..limits import MAX_FPS, MAX_FRAMES, check
from . import rotations as rot

__all__ = ["BVHJoint", "Motion", "motion_from_pose_arrays"]


@dataclass
class BVHJoint:
    """One joint of a BVH hierarchy."""

    name: str
    parent: int  # index into Motion.joints, -1 for a root
    offset: np.ndarray  # (3,) rest offset from the parent joint, file units
    channels: list[str]  # e.g. ['Xposition', ..., 'Zrotation', 'Xrotation', 'Yrotation']
    end_site: np.ndarray | None = None  # (3,) End Site offset, if the joint has one


@dataclass
class Motion:
    """A parsed clip: hierarchy plus channel values, in file units and axes."""

    joints: list[BVHJoint]
    frame_time: float
    channel_data: np.ndarray  # (F, C) float, all channels of all joints in hierarchy order
    path: str | None = None
    warnings: list[str] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    # ----------------------------------------------------------------- structure
    @property
    def names(self) -> list[str]:
        """Joint names, in file order."""
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        """(J,) parent index of each joint, -1 for a root."""
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def offsets(self) -> np.ndarray:
        """(J,3) OFFSET of each joint, file units."""
        return np.array([j.offset for j in self.joints], float).reshape(-1, 3)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.channel_data.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second (1 / frame_time)."""
        return 1.0 / self.frame_time if self.frame_time > 0 else 0.0

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (ValueError if none)."""
        return self.names.index(name)

    def children(self, i: int) -> list[int]:
        """Indices of the joints whose parent is ``i``."""
        return [k for k, j in enumerate(self.joints) if j.parent == i]

    def _channel_starts(self) -> np.ndarray:
        counts = np.array([len(j.channels) for j in self.joints], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else counts

    @property
    def rotation_orders(self) -> list[str]:
        """Per joint, the applied rotation order of its channels (``'YXZ'`` for ``Zrotation
        Xrotation Yrotation``), ``''`` without rotation channels."""
        out = []
        for j in self.joints:
            axes = "".join(c[0] for c in j.channels if c.endswith("rotation"))
            out.append(rot.bvh_channel_order_to_applied(axes))
        return out

    # ----------------------------------------------------------------- local values
    def local_rotations(self) -> np.ndarray:
        """(F, J, 4) quaternions (w, x, y, z) of each joint's channels, per-joint order."""
        return np.ascontiguousarray(np.stack(self._local_rotations_components(), axis=-1).transpose(1, 0, 2))

    def _local_rotations_components(self, joints=None) -> tuple:
        """:meth:`local_rotations` as four (J, F) component arrays (w, x, y, z); with ``joints``
        (sorted indices) four (len(joints), F) arrays of those joints' rows only."""
        F, J = self.n_frames, len(self.joints)
        wanted = list(range(J)) if joints is None else [int(k) for k in joints]
        K = len(wanted)
        out = (np.ones((K, F)), np.zeros((K, F)), np.zeros((K, F)), np.zeros((K, F)))
        starts = self._channel_starts()
        groups: dict[tuple, list[tuple[int, list[int]]]] = {}
        for row, ji in enumerate(wanted):
            joint = self.joints[ji]
            cols = [int(starts[ji] + k) for k, c in enumerate(joint.channels) if c.endswith("rotation")]
            axes = tuple(c[0] for c in joint.channels if c.endswith("rotation"))
            if cols:
                groups.setdefault(axes, []).append((row, cols))
        data_t = np.ascontiguousarray(self.channel_data.T)  # (C, F): channel rows contiguous
        for axes, members in groups.items():
            idx = np.array([m[0] for m in members])
            cols = np.array([m[1] for m in members])  # (G, n)
            ang = np.radians(data_t[cols])  # (G, n, F)
            # axis_quat(axes[0]) then right products with the next axes (rotations.qmul_axis)
            half = 0.5 * ang[:, 0]
            zero = np.zeros_like(half)
            c, s = rot.cos_sin(half)  # np.cos/np.sin, skipping channels that stay at zero
            q = [c, zero, zero, zero]
            q[1 + "XYZ".index(axes[0])] = s
            for k in range(1, len(axes)):
                half = 0.5 * ang[:, k]
                c, s = rot.cos_sin(half)
                a = "XYZ".index(axes[k])
                w, v = q[0], q[1:]
                qk, q1, q2 = v[a], v[(a + 1) % 3], v[(a + 2) % 3]
                nq = [None] * 4
                t = qk * s  # the same products and sums as qmul_axis, in place
                nq[0] = w * c
                nq[0] -= t
                np.multiply(w, s, out=t)
                nq[1 + a] = qk * c
                nq[1 + a] += t
                np.multiply(q2, s, out=t)
                nq[1 + (a + 1) % 3] = q1 * c
                nq[1 + (a + 1) % 3] += t
                np.multiply(q1, s, out=t)
                nq[1 + (a + 2) % 3] = q2 * c
                nq[1 + (a + 2) % 3] -= t
                q = nq
            for dst, val in zip(out, q, strict=True):
                dst[idx] = val
        return out

    def local_positions(self) -> np.ndarray:
        """(F, J, 3) local translation: OFFSET, with channel values replacing components that
        have position channels (full local translation, see module docstring)."""
        F = self.n_frames
        pos = np.broadcast_to(self.offsets, (F, len(self.joints), 3)).copy()
        starts = self._channel_starts()
        for ji, joint in enumerate(self.joints):
            for k, c in enumerate(joint.channels):
                if c.endswith("position"):
                    pos[:, ji, "XYZ".index(c[0])] = self.channel_data[:, starts[ji] + k]
        return pos

    # ----------------------------------------------------------------- world values
    def world_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """(world_rotations (F,J,4), world_positions (F,J,3)) by forward kinematics."""
        _, wq, wp = self.world_transforms_of(None)
        return wq, wp

    def world_transforms_of(self, joints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward kinematics of ``joints`` (indices; None = all) and their ancestors only:
        (sub, world_rotations (F,K,4), world_positions (F,K,3)), column k being joint sub[k]
        (sub sorted; every joint when ``joints`` is None). Same values as world_transforms."""
        # component-major (K, F) arrays (rotations' component helpers), and one step per depth
        # level of the hierarchy (all the joints of a level at once): the same products per
        # element as joint by joint on (F, J, 4) arrays
        parents = self.parents
        J, F = len(parents), self.n_frames
        need = np.ones(J, dtype=bool)
        if joints is not None:
            need[:] = False
            for k in joints:
                k = int(k)
                while k >= 0 and not need[k]:
                    need[k] = True
                    k = int(parents[k])
        sub = np.flatnonzero(need)
        K = len(sub)
        row = np.full(J, -1, dtype=np.int64)
        row[sub] = np.arange(K)
        lq = self._local_rotations_components(None if joints is None else sub)
        lp_full = self.local_positions()
        lp = tuple(np.ascontiguousarray(lp_full[:, sub, k].T) for k in range(3))
        wq = tuple(np.empty((K, F)) for _ in range(4))
        wp = tuple(np.empty((K, F)) for _ in range(3))
        depth = np.zeros(J, dtype=np.int64)
        for i, p in enumerate(parents):  # parents come first in file order
            depth[i] = 0 if p < 0 else depth[p] + 1
        d_sub, p_sub = depth[sub], parents[sub]
        roots = np.flatnonzero(p_sub < 0)
        for dst, src in zip(wq + wp, lq + lp, strict=True):
            dst[roots] = src[roots]
        for level in range(1, int(d_sub.max(initial=0)) + 1):
            idx = np.flatnonzero(d_sub == level)
            par = row[p_sub[idx]]
            q_p = tuple(c[par] for c in wq)
            v = tuple(c[idx] for c in lp)
            for dst, val in zip(wq, rot._qmul(q_p, tuple(c[idx] for c in lq)), strict=True):
                dst[idx] = val
            # qrot(q_p, v) = v + w t + u x t, t = 2 u x v
            u = q_p[1:]
            t = tuple(2.0 * c for c in rot._cross(u, v))
            ut = rot._cross(u, t)
            for k in range(3):
                wp[k][idx] = wp[k][par] + (v[k] + q_p[0] * t[k] + ut[k])
        # (F, K, .) in one interleaving copy each
        return sub, np.stack([c.T for c in wq], axis=-1), np.stack([c.T for c in wp], axis=-1)

    def world_positions(self) -> np.ndarray:
        """(F,J,3) world joint positions."""
        return self.world_transforms()[1]

    def world_rotations(self) -> np.ndarray:
        """(F,J,4) world joint rotations."""
        return self.world_transforms()[0]

    def end_site_positions(self, world: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(F,J,3) world position of each joint's End Site, NaN where it has none (``world``:
        precomputed world_transforms)."""
        wq, wp = world if world is not None else self.world_transforms()
        out = np.full(wp.shape, np.nan)
        for i, j in enumerate(self.joints):
            if j.end_site is not None:
                out[:, i] = wp[:, i] + rot.qrot(wq[:, i], np.asarray(j.end_site, float))
        return out

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint positions of the OFFSET rest pose (all rotations zero)."""
        off = self.offsets
        pos = np.zeros_like(off)
        for i, p in enumerate(self.parents):
            pos[i] = off[i] if p < 0 else pos[p] + off[i]
        return pos

    # ----------------------------------------------------------------- editing
    def copy(self) -> "Motion":
        """An independent copy (joints, channel data, warnings and meta)."""
        joints = [BVHJoint(j.name, j.parent, np.array(j.offset, float), list(j.channels),
                           None if j.end_site is None else np.array(j.end_site, float))
                  for j in self.joints]
        return Motion(joints, self.frame_time, self.channel_data.copy(), self.path,
                      list(self.warnings), dict(self.meta))

    def subset_frames(self, index) -> "Motion":
        """A copy holding only the frames ``index``."""
        joints = [BVHJoint(j.name, j.parent, np.array(j.offset, float), list(j.channels),
                           None if j.end_site is None else np.array(j.end_site, float))
                  for j in self.joints]  # as copy(), without copying every frame first
        return Motion(joints, self.frame_time, np.ascontiguousarray(self.channel_data[index]),
                      self.path, list(self.warnings), dict(self.meta))

    def resample(self, fps: float) -> "Motion":
        """Nearest-frame resampling to ``fps`` (rotations are not interpolated)."""
        fps = check("--fps", fps, MAX_FPS, BVHError, path=self.path)
        if fps <= 0:
            raise BVHError(f"--fps must be positive, got {fps}", self.path)
        duration = self.n_frames * self.frame_time
        check("frames after resampling", round(duration * fps), MAX_FRAMES, BVHError,
              path=self.path, hint=f"a {duration:g} s clip at {fps:g} fps; use a lower --fps")
        n = max(1, int(round(duration * fps)))
        src = np.clip(np.round(np.arange(n) / fps / self.frame_time).astype(int), 0,
                      self.n_frames - 1)
        m = self.subset_frames(src)
        m.frame_time = 1.0 / fps
        return m

    @classmethod
    def from_arrays(cls, names, parents, offsets, local_quaternions, root_positions,
                    frame_time: float, *, end_sites=None, rotation_channels: str = "ZXY",
                    path: str | None = None, positions=None, meta=None) -> "Motion":
        """Build a Motion from rest offsets/parents/names, per-frame local quaternions (F,J,4)
        and root positions (F,3). Every joint gets ``rotation_channels`` (BVH listing order, e.g.
        ``'ZXY'``); roots also get ``Xposition Yposition Zposition``. ``positions`` (F,J,3), if
        given, adds full position channels to every joint (Bandai-Namco style). Euler values are
        made continuous. ``local_quaternions`` may also be a tuple of its four (F,J) components."""
        names = list(names)
        parents = np.asarray(parents, dtype=np.int64)
        offsets = np.asarray(offsets, float).reshape(len(names), 3)
        if isinstance(local_quaternions, tuple):
            F = np.shape(local_quaternions[0])[0]
        else:
            F = np.asarray(local_quaternions).reshape(-1, len(names), 4).shape[0]
        root_positions = np.asarray(root_positions, float).reshape(F, -1)
        applied = rot.bvh_channel_order_to_applied(rotation_channels)
        eul = _continuous_euler_degrees(local_quaternions, len(names), applied)[..., ::-1]  # listing order
        joints, cols = [], []
        for i, name in enumerate(names):
            root = parents[i] < 0
            chans = []
            if root or positions is not None:
                chans += ["Xposition", "Yposition", "Zposition"]
                if positions is not None:
                    cols.append(np.asarray(positions, float)[:, i])
                else:
                    cols.append(root_positions[:, :3])
            chans += [f"{a}rotation" for a in rotation_channels]
            cols.append(eul[:, i])
            es = None if end_sites is None or end_sites[i] is None else np.asarray(end_sites[i], float)
            joints.append(BVHJoint(name, int(parents[i]), offsets[i].copy(), chans, es))
        data = np.concatenate(cols, axis=1) if cols else np.zeros((F, 0))
        return cls(joints, float(frame_time), data, path, [], dict(meta or {}))


def _continuous_euler_degrees(local_quaternions, n_joints: int, applied: str) -> np.ndarray:
    """(F, J, 3) degrees in ``applied`` order of ``rot.unwrap_euler(rot.qto_euler(
    rot.qcontinuous(q), applied))``: the same operations on component-major (F, J) arrays."""
    if isinstance(local_quaternions, tuple):  # the four (F, J) components
        c = [np.ascontiguousarray(x, dtype=float).reshape(-1, n_joints) for x in local_quaternions]
    else:
        q = np.asarray(local_quaternions, float).reshape(-1, n_joints, 4)
        c = [np.ascontiguousarray(q[..., k]) for k in range(4)]
    F = c[0].shape[0]
    if F >= 2:  # qcontinuous: hemisphere flips along the frames
        dots = c[0][1:] * c[0][:-1]
        for k in range(1, 4):
            dots = dots + c[k][1:] * c[k][:-1]
        flips = np.cumsum(dots < 0, axis=0) % 2
        sign = np.concatenate([np.ones((1,) + flips.shape[1:]), 1.0 - 2.0 * flips], axis=0)
        c = [x * sign for x in c]
    # qto_euler: normalise, then the Euler decomposition
    n = c[0] * c[0]
    for k in range(1, 4):
        n = n + c[k] * c[k]
    n = np.sqrt(n)
    d = np.where(n < 1e-12, 1.0, n)
    e = list(rot.euler_from_components(*(x / d for x in c), applied))
    if F >= 2:  # unwrap_euler with alternatives
        def wrap(x):
            return (x + np.pi) % (2 * np.pi) - np.pi

        alt = [e[0] + np.pi, np.pi - e[1], e[2] + np.pi]
        d_same = np.abs(wrap(e[0][1:] - e[0][:-1])) + np.abs(wrap(e[1][1:] - e[1][:-1])) + \
            np.abs(wrap(e[2][1:] - e[2][:-1]))
        flip_wrap = rot.wrap_angle  # = wrap(), faster on these differences
        d_flip = np.abs(flip_wrap(alt[0][1:] - e[0][:-1])) + np.abs(flip_wrap(alt[1][1:] - e[1][:-1])) + \
            np.abs(flip_wrap(alt[2][1:] - e[2][:-1]))
        flipped = d_flip + 1e-6 < d_same
        state = np.concatenate([np.zeros((1,) + flipped.shape[1:], bool),
                                np.cumsum(flipped, axis=0) % 2 == 1], axis=0)
        e = [rot.unwrap_frames(np.where(state, a, x)) for a, x in zip(alt, e, strict=True)]
    return np.degrees(np.stack(e, axis=-1))


def motion_from_pose_arrays(names, parents, rest_heads, rest_rotations, pose_quaternions,
                            frame_time: float, *, locations=None, rest_tails=None,
                            path: str | None = None) -> Motion:
    """A Motion from an armature's rest pose and pose-bone channels (e.g. read from F-curves).

    ``rest_heads`` (J,3) and ``rest_rotations`` (J,3,3) are ``bone.head_local`` and
    ``bone.matrix_local.to_3x3()`` (armature space); ``pose_quaternions`` (F,J,4) are the
    pose bones' ``rotation_quaternion`` (w,x,y,z, bone-local); ``locations`` (F,J,3) the pose
    bones' ``location`` (bone-local; the root's at least, zeros elsewhere are fine);
    ``rest_tails`` (J,3) become End Sites of leaf bones. Axes stay the armature's (Blender:
    Z-up, -Y forward): :func:`normalize` detects Z-up and converts.

    A BVH local rotation is expressed in world-aligned rest axes, so ``L = R_rest P R_rest^-1``,
    and a head moves by ``R_rest * location`` in its parent's rest-aligned frame.
    """
    names = list(names)
    parents = np.asarray(parents, dtype=np.int64)
    heads = np.asarray(rest_heads, float).reshape(len(names), 3)
    rest_q = rot.qfrom_matrix(np.asarray(rest_rotations, float).reshape(len(names), 3, 3))
    pq = rot.qnormalize(np.asarray(pose_quaternions, float).reshape(-1, len(names), 4))
    F = pq.shape[0]
    lq = rot.qmul(rot.qmul(rest_q[None], pq), rot.qconj(rest_q)[None])
    offsets = heads.copy()
    for i, p in enumerate(parents):
        if p >= 0:
            offsets[i] = heads[i] - heads[p]
    loc = np.zeros((F, len(names), 3)) if locations is None else \
        np.asarray(locations, float).reshape(F, len(names), 3)
    trans = offsets[None] + rot.qrot(rest_q[None], loc)  # (F,J,3) local translation
    has_children = set(int(p) for p in parents if p >= 0)
    end_sites = None
    if rest_tails is not None:
        tails = np.asarray(rest_tails, float).reshape(len(names), 3)
        end_sites = [None if i in has_children else tails[i] - heads[i] for i in range(len(names))]
    moving = np.abs(loc[:, parents >= 0]).max(initial=0.0) > 1e-9
    roots = parents < 0
    return Motion.from_arrays(names, parents, offsets, lq, trans[:, np.flatnonzero(roots)[0]],
                              frame_time, end_sites=end_sites, path=path,
                              positions=trans if moving else None)
