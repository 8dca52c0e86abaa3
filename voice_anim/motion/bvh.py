"""BVH reading, writing and normalisation (numpy only, no bpy).

:func:`read_bvh` parses any hierarchy (several roots too), any channel order per joint, position
channels on any joint, End Sites, tabs, CRLF, numbers such as ``.0083333`` and a declared frame
count that differs from the data (accepted with a warning in ``Motion.warnings``). Malformed input
raises :class:`~voice_anim.errors.BVHError` with the line number; the parser is iterative (no
recursion), reads each token once, and so never hangs on garbage (fuzzed in
``tests/test_bvh_fuzz.py``).

A :class:`Motion` keeps the clip in FILE units and axes. Position channels carry the *full* local
translation of their joint (what Blender's exporter and the Bandai-Namco files write), so a
component that has a channel replaces the OFFSET component; components without a channel keep the
OFFSET. :func:`normalize` returns a copy in Y-up metres (it detects CMU units of about 5.6 cm,
centimetres, inches, metres and millimetres, and Z-up files) and records what it did in
``Motion.meta`` (``unit_scale`` metres per file unit, ``up``).

Additions beyond the shared API:

* ``Motion.meta``: a dict of facts gathered on the way (``unit_scale``, ``up``, ``source_units``).
* ``Motion.end_site_positions()``: (F, J, 3) world position of each joint's End Site (NaN where
  the joint has none).
* ``Motion.from_arrays(names, parents, offsets, local_quaternions, root_positions, frame_time,
  ...)``: builds a Motion with ZXY rotation channels (root also XYZ position channels).
* ``Motion.rotation_orders``: per joint, the applied rotation order (``'YXZ'`` for channels
  ``Zrotation Xrotation Yrotation``), ``''`` for a joint without rotation channels.
* ``Motion.subset_frames(index)`` and ``Motion.resample(fps)``.
* :func:`motion_from_pose_arrays`: a Motion from an armature's rest pose + pose-bone
  quaternions/locations (the "Retarget Selected Armature" route), armature axes.
* ``Motion.from_arrays`` takes BVH-style local quaternions: each joint's rotation relative to
  its parent, in world-aligned rest (OFFSET) axes.
"""
from __future__ import annotations

import io
import os
import re
import tempfile
import warnings as _warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import rotations as rot
from ..errors import BVHError

__all__ = ["BVHJoint", "Motion", "read_bvh", "write_bvh", "normalize", "BVHError", "motion_from_pose_arrays",
           "CMU_UNIT_METRES"]

CMU_UNIT_METRES = 0.056444  # cgspeed CMU files: (1/0.45) inch, about 5.6 cm

_CHANNEL_NAMES = {c.lower(): c for c in
                  ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")}
_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_MAX_CHANNELS = 6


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
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def offsets(self) -> np.ndarray:
        return np.array([j.offset for j in self.joints], float).reshape(-1, 3)

    @property
    def n_frames(self) -> int:
        return int(self.channel_data.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time if self.frame_time > 0 else 0.0

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, i: int) -> list[int]:
        return [k for k, j in enumerate(self.joints) if j.parent == i]

    def _channel_starts(self) -> np.ndarray:
        counts = np.array([len(j.channels) for j in self.joints], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else counts

    @property
    def rotation_orders(self) -> list[str]:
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
            for dst, val in zip(out, q):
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
        for dst, src in zip(wq + wp, lq + lp):
            dst[roots] = src[roots]
        for level in range(1, int(d_sub.max(initial=0)) + 1):
            idx = np.flatnonzero(d_sub == level)
            par = row[p_sub[idx]]
            q_p = tuple(c[par] for c in wq)
            v = tuple(c[idx] for c in lp)
            for dst, val in zip(wq, rot._qmul(q_p, tuple(c[idx] for c in lq))):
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
        return self.world_transforms()[1]

    def world_rotations(self) -> np.ndarray:
        return self.world_transforms()[0]

    def end_site_positions(self, world: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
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
        joints = [BVHJoint(j.name, j.parent, np.array(j.offset, float), list(j.channels),
                           None if j.end_site is None else np.array(j.end_site, float))
                  for j in self.joints]
        return Motion(joints, self.frame_time, self.channel_data.copy(), self.path,
                      list(self.warnings), dict(self.meta))

    def subset_frames(self, index) -> "Motion":
        joints = [BVHJoint(j.name, j.parent, np.array(j.offset, float), list(j.channels),
                           None if j.end_site is None else np.array(j.end_site, float))
                  for j in self.joints]  # as copy(), without copying every frame first
        return Motion(joints, self.frame_time, np.ascontiguousarray(self.channel_data[index]),
                      self.path, list(self.warnings), dict(self.meta))

    def resample(self, fps: float) -> "Motion":
        """Nearest-frame resampling to ``fps`` (rotations are not interpolated)."""
        if fps <= 0:
            raise BVHError(f"--fps must be positive, got {fps}", self.path)
        duration = self.n_frames * self.frame_time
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
        e = [rot.unwrap_frames(np.where(state, a, x)) for a, x in zip(alt, e)]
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


# --------------------------------------------------------------------------- reading
def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def read_bvh(path_or_text, *, path: str | None = None) -> Motion:
    """Parse a BVH file (path) or BVH text. Raises BVHError(message, path, line)."""
    if isinstance(path_or_text, (bytes, bytearray)):
        text = _decode(bytes(path_or_text))
    elif isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and "\n" not in path_or_text
                                            and not path_or_text.lstrip().upper().startswith("HIERARCHY")):
        path = str(path_or_text)
        try:
            with open(path, "rb") as fh:
                text = _decode(fh.read())
        except OSError as exc:
            raise BVHError(f"cannot read the file ({exc.strerror or exc}); check the path", path) from None
    else:
        text = str(path_or_text)
    return _parse(text, path)


def _parse(text: str, path: str | None) -> Motion:
    lines = text.splitlines()
    warnings: list[str] = []
    # ---- hierarchy: tokens with their 1-based line numbers, up to the MOTION keyword
    tokens: list[tuple[str, int]] = []
    motion_line = None
    for ln, line in enumerate(lines, 1):
        toks = _TOKEN.findall(line)
        if toks and toks[0].upper() == "MOTION":
            motion_line = ln
            break
        tokens.extend((t, ln) for t in toks)
    pos = 0
    n_tok = len(tokens)

    def err(msg, ln=None):
        if ln is None:
            ln = tokens[min(pos, n_tok - 1)][1] if n_tok else 1
        return BVHError(msg, path, ln)

    def take(what: str) -> tuple[str, int]:
        nonlocal pos
        if pos >= n_tok:
            last = tokens[-1][1] if n_tok else 1
            raise BVHError(f"file ends inside the HIERARCHY while expecting {what}; "
                           "the file is truncated or not a BVH file", path,
                           motion_line or last)
        t = tokens[pos]
        pos += 1
        return t

    def number(what: str) -> float:
        t, ln = take(what)
        try:
            v = float(t)
        except ValueError:
            raise BVHError(f"expected a number for {what}, found {t!r}", path, ln) from None
        if not np.isfinite(v):
            raise BVHError(f"{what} is not a finite number ({t!r})", path, ln)
        return v

    if not n_tok or tokens[0][0].upper() != "HIERARCHY":
        found = tokens[0][0] if n_tok else ("MOTION" if motion_line else "nothing")
        raise BVHError(f"a BVH file starts with HIERARCHY, found {found!r}; is this a BVH file?",
                       path, tokens[0][1] if n_tok else 1)
    pos = 1
    joints: list[BVHJoint] = []
    stack: list[int | None] = []  # open braces: joint index, or None for an End Site
    seen_names: set[str] = set()
    while pos < n_tok:
        t, ln = take("ROOT, JOINT, End Site or '}'")
        kw = t.upper()
        if kw in ("ROOT", "JOINT"):
            if kw == "JOINT" and (not stack or stack[-1] is None):
                raise BVHError("JOINT outside of a ROOT block", path, ln)
            if kw == "ROOT" and stack:
                raise BVHError("ROOT inside another joint; a ROOT starts a new hierarchy", path, ln)
            name_parts = []
            while pos < n_tok and tokens[pos][0] != "{" and tokens[pos][1] == ln:
                name_parts.append(tokens[pos][0])
                pos += 1
            if not name_parts:
                raise BVHError(f"{kw} without a joint name", path, ln)
            name = " ".join(name_parts)
            if name in seen_names:
                base, k = name, 2
                while f"{base}.{k}" in seen_names:
                    k += 1
                name = f"{base}.{k}"
                warnings.append(f"line {ln}: duplicate joint name {base!r} renamed to {name!r}")
            seen_names.add(name)
            b, bln = take("'{'")
            if b != "{":
                raise BVHError(f"expected '{{' after {kw} {name}, found {b!r}", path, bln)
            o, oln = take("OFFSET")
            if o.upper() != "OFFSET":
                raise BVHError(f"expected OFFSET in joint {name}, found {o!r}", path, oln)
            off = np.array([number(f"the OFFSET of {name}") for _ in range(3)])
            channels: list[str] = []
            if pos < n_tok and tokens[pos][0].upper() == "CHANNELS":
                _, cln = take("CHANNELS")
                cnt_t, cnt_ln = take("the channel count")
                try:
                    cnt = int(cnt_t)
                except ValueError:
                    raise BVHError(f"channel count of {name} must be an integer, found {cnt_t!r}",
                                   path, cnt_ln) from None
                if not 0 <= cnt <= _MAX_CHANNELS:
                    raise BVHError(f"joint {name} declares {cnt} channels; a BVH joint has 0 to 6",
                                   path, cnt_ln)
                for _ in range(cnt):
                    c, chln = take(f"a channel name of {name}")
                    canon = _CHANNEL_NAMES.get(c.lower())
                    if canon is None:
                        raise BVHError(f"unknown channel {c!r} in joint {name}; expected one of "
                                       "Xposition Yposition Zposition Xrotation Yrotation Zrotation "
                                       f"(declared count {cnt})", path, chln)
                    if canon in channels:
                        raise BVHError(f"channel {canon} repeated in joint {name}", path, chln)
                    channels.append(canon)
            parent = stack[-1] if stack else -1
            joints.append(BVHJoint(name, -1 if parent is None else parent, off, channels))
            stack.append(len(joints) - 1)
        elif kw == "END":
            s, sln = take("Site")
            if s.upper() != "SITE":
                raise BVHError(f"expected 'End Site', found 'End {s}'", path, sln)
            if not stack or stack[-1] is None:
                raise BVHError("End Site outside of a joint", path, ln)
            b, bln = take("'{'")
            if b != "{":
                raise BVHError(f"expected '{{' after End Site, found {b!r}", path, bln)
            o, oln = take("OFFSET")
            if o.upper() != "OFFSET":
                raise BVHError(f"expected OFFSET in End Site, found {o!r}", path, oln)
            es = np.array([number("the End Site OFFSET") for _ in range(3)])
            owner = joints[stack[-1]]
            if owner.end_site is None:
                owner.end_site = es
            stack.append(None)
        elif t == "}":
            if not stack:
                raise BVHError("unmatched '}'", path, ln)
            stack.pop()
        else:
            raise BVHError(f"unexpected {t!r} in HIERARCHY; expected ROOT, JOINT, End Site or '}}'",
                           path, ln)
    if stack:
        raise BVHError(f"{len(stack)} unclosed '{{' at the end of HIERARCHY", path,
                       motion_line or (tokens[-1][1] if n_tok else 1))
    if not joints:
        raise BVHError("HIERARCHY has no ROOT joint", path, tokens[0][1] if n_tok else 1)
    if motion_line is None:
        raise BVHError("no MOTION section; the file is truncated", path, len(lines))

    # ---- motion header
    li = motion_line  # index of the next line (0-based == motion_line)

    def header(label: str) -> tuple[str, int]:
        nonlocal li
        while li < len(lines) and not lines[li].strip():
            li += 1
        if li >= len(lines):
            raise BVHError(f"MOTION section ends before '{label}'", path, len(lines))
        line = lines[li].strip()
        li += 1
        key, sep, value = line.partition(":")
        if not sep or " ".join(key.split()).lower() != label.lower():
            raise BVHError(f"expected '{label}: ...', found {line[:60]!r}", path, li)
        return value.strip(), li

    v, vln = header("Frames")
    try:
        declared = int(float(v))
    except ValueError:
        raise BVHError(f"frame count must be a number, found {v!r}", path, vln) from None
    v, vln = header("Frame Time")
    try:
        frame_time = float(v)
    except ValueError:
        raise BVHError(f"frame time must be a number, found {v!r}", path, vln) from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise BVHError(f"frame time must be a positive number of seconds, found {v!r}", path, vln)

    n_ch = sum(len(j.channels) for j in joints)
    data_lines = lines[li:]
    data = _parse_frames(data_lines, li + 1, n_ch, path, warnings)
    if declared != data.shape[0]:
        warnings.append(f"header declares {declared} frames but the file has {data.shape[0]}; "
                        f"using {data.shape[0]}")
    if data.shape[0] == 0:
        warnings.append("the file has no frames")
    return Motion(joints, frame_time, data, path, warnings, {})


def _parse_frames(data_lines: list[str], first_line: int, n_ch: int, path, warnings) -> np.ndarray:
    """Frame rows -> (F, C) array. Fast path: one C-level parse of the whole block
    (``np.fromstring``), taken only when the block holds plain decimal numbers and nothing else;
    otherwise one split + one float conversion, then the line-by-line path for errors."""
    if n_ch == 0:
        return np.zeros((sum(1 for ln in data_lines if ln.strip()), 0))
    table = _fast_table(data_lines, n_ch)
    if table is not None:
        return table
    blob = "\n".join(data_lines)
    values = _fast_floats(blob)
    if values is None:
        try:
            values = np.array(blob.split(), dtype=float)
        except ValueError:
            values = None
    if values is not None and len(values) % n_ch == 0 and np.isfinite(values).all():
        rows = [ln for ln in data_lines if ln.strip()]
        if len(rows) * n_ch != len(values):
            warnings.append(f"frame rows are not one per line; read {len(values) // n_ch} frames "
                            f"of {n_ch} values")
        return values.reshape(-1, n_ch)
    # Slow path: locate the bad line, accept a truncated last frame with a warning.
    frames = []
    nonblank = [(k, ln) for k, ln in enumerate(data_lines) if ln.strip()]
    for idx, (k, ln) in enumerate(nonblank):
        parts = ln.split()
        lineno = first_line + k
        try:
            row = np.array(parts, dtype=float)
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise BVHError(f"frame {idx + 1}: {bad[:30]!r} is not a number", path, lineno) from None
        if not np.isfinite(row).all():
            raise BVHError(f"frame {idx + 1} holds a non-finite value (nan/inf)", path, lineno)
        if len(row) != n_ch:
            if idx == len(nonblank) - 1 and len(row) < n_ch:
                warnings.append(f"line {lineno}: last frame has {len(row)} of {n_ch} values "
                                "(truncated file); dropped it")
                break
            raise BVHError(f"frame {idx + 1} has {len(row)} values but the HIERARCHY declares "
                           f"{n_ch} channels", path, lineno)
        frames.append(row)
    return np.array(frames, float).reshape(-1, n_ch)


def _fast_table(data_lines: list[str], n_ch: int) -> np.ndarray | None:
    """(F, n_ch) from numpy's C text reader when every non-blank line holds exactly ``n_ch``
    finite numbers (no comment character, no other separator); None otherwise, and the caller
    takes the general path (which also reports errors and irregular rows)."""
    try:
        with _warnings.catch_warnings():
            _warnings.simplefilter("error")  # e.g. "input contained no data": not the fast path
            table = np.loadtxt(data_lines, dtype=float, comments=None, delimiter=None, ndmin=2)
    except Exception:  # noqa: BLE001 - any refusal means: use the general path
        return None
    if table.ndim != 2 or table.shape[1] != n_ch or table.shape[0] == 0 or \
            not np.isfinite(table).all():
        return None
    return table


_NUMBER_BYTES = b"0123456789.+-eE \t\n\r\f\v"


def _fast_floats(blob: str) -> np.ndarray | None:
    """All numbers of ``blob`` parsed in C, or None when the block holds anything but decimal
    numbers and whitespace (letters, nan/inf, separators...) or does not parse to its end; the
    caller then takes the exact Python ``float`` path, which also locates errors."""
    try:
        raw = blob.encode("ascii")
    except UnicodeEncodeError:
        return None
    if raw.translate(None, _NUMBER_BYTES):
        return None
    with _warnings.catch_warnings():
        _warnings.simplefilter("error")  # a partial parse warns (DeprecationWarning): refuse it
        try:
            return np.fromstring(raw, dtype=float, sep=" ")
        except (ValueError, DeprecationWarning):
            return None


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- writing
def _format_rows(data: np.ndarray, decimals: int = 6) -> str:
    """The frame rows as ``np.savetxt(fmt="%.{d}g", delimiter=" ")`` writes them, after rounding
    to ``decimals`` decimals. For ``decimals == 6`` the text is built in numpy
    (:func:`_format_g6`), byte for byte the text of ``%``-formatting."""
    if not data.size:
        return ""
    data = np.asarray(data, dtype=float)
    if data.ndim == 1:  # savetxt writes a 1-D array as one column
        data = data[:, None]
    data = np.round(data, decimals) + 0.0
    if decimals == 6:
        return _format_g6(data)
    return _format_rows_python(data, decimals)


def _format_rows_python(data: np.ndarray, decimals: int) -> str:
    # ``row_fmt % tuple(row)`` as savetxt does, from one whole-block format string; a column of
    # one value throughout (a locked DOF: zeros) goes into the format as its text
    n_rows, n_cols = data.shape
    cell = f"%.{decimals}g"
    const = (data == data[:1]).all(axis=0)
    row_fmt = " ".join([(cell % data[0, k]).replace("%", "%%") if const[k] else cell
                        for k in range(n_cols)]) + "\n"
    return (row_fmt * n_rows) % tuple(data[:, ~const].ravel().tolist())


def _g6_tables() -> tuple[np.ndarray, ...]:
    """Four-byte pieces of a ``%.6g`` cell (NUL = nothing), as uint32 lookup tables indexed by a
    3-digit group plus 1000 x a flag (see :func:`_format_g6`)."""
    def table(pieces):
        raw = b"".join(p.encode("ascii").ljust(4, b"\0")[:4] if isinstance(p, str) else p
                       for p in pieces)
        return np.frombuffer(raw, dtype="<u4").copy()

    def strip0(k):  # 3 fraction digits without their trailing zeros
        return f"{k:03d}".rstrip("0")

    nul = b"\0" * 4
    sign_hi = table([b"\0" + (f"{k}".encode() if k else b"").rjust(3, b"\0") for k in range(1000)] +
                    [b"-" + (f"{k}".encode() if k else b"").rjust(3, b"\0") for k in range(1000)] +
                    [b"\x01\0\0\0"])  # [2000]: the marker of a cell left to Python
    # [2001 + k] / [2000 + k]: the two halves of the exponent notation of k 1e-6, 0 < k < 100
    tiny = ["%.6g" % (k / 1e6) for k in range(1, 100)]
    lo = table([f"{k}" for k in range(1000)] + [f"{k:03d}" for k in range(1000)] + [nul] +
               [t[:4] for t in tiny])
    frac1 = table([nul] + ["." + strip0(k) for k in range(1, 1000)] +
                  ["." + f"{k:03d}" for k in range(1000)] + [t[4:] for t in tiny])
    frac2 = table([strip0(k) if k else nul for k in range(1000)] + [f"{k:03d}" for k in range(1000)])
    frac3 = table([strip0(k).ljust(3, "\0") + " " for k in range(1000)] +
                  [strip0(k).ljust(3, "\0") + "\n" for k in range(1000)])
    # the four-word cells of a block without integer parts of 1000 or more: sign and units in
    # one word ([2001 + k] / [2100 + k] and frac1_4[1999 + k]: tiny values split 3 + 4)
    sign_lo = table([b"\0" + f"{k}".encode().rjust(3, b"\0") for k in range(1000)] +
                    [b"-" + f"{k}".encode().rjust(3, b"\0") for k in range(1000)] + [b"\x01\0\0\0"] +
                    [b"\0" + t[:3].encode() for t in tiny] + [b"-" + t[:3].encode() for t in tiny])
    frac1_4 = frac1.copy()
    frac1_4[2000:] = table([t[3:] for t in tiny])
    return sign_hi, lo, frac1, frac2, frac3, sign_lo, frac1_4


_G6 = _g6_tables()
_POW10 = 10 ** np.arange(19, dtype=np.int64)


def _format_g6(data: np.ndarray) -> str:
    """``"%.6g"`` text of the rows of ``data`` (2-D, rounded to 6 decimals, no -0.0): cells
    joined by spaces, rows ended by newlines, the same bytes as ``%``-formatting.

    Why it is exact: when ``K = rint(|v| 1e6)`` gives back ``|v| == K / 1e6`` (and |v| < 1e6),
    the binary value of ``v`` lies within half an ulp (< 1.2e-10) of the decimal ``K 10^-6``.
    With at most 6 digits in K that decimal is itself the 6-significant-digit rounding; with
    n > 6 digits, dropping n - 6 of them rounds up or down as the dropped digits say, unless they
    are exactly half: then the sign of ``|v| - K 10^-6`` decides, computed exactly (Dekker's
    product; an exact half rounds to even, as printf does). %g prints exponents -4..5 in fixed
    notation without trailing zeros; the exponents -6 and -5 of the rounded values are the 99
    values ``k 1e-6`` (a table of Python's text). The rest (exponents >= 6, non-finite values)
    is formatted by Python."""
    sign_hi, lo_t, frac1, frac2, frac3, sign_lo, frac1_4 = _G6
    n_rows, n_cols = data.shape
    x = data.ravel()
    with np.errstate(invalid="ignore"):
        absx = np.abs(x)
        ok = absx < 999999.0  # False for nan/inf too
        # below 1000 (what most frames hold), K < 1e9: the digit arithmetic fits uint32 (faster)
        dt = np.uint32 if bool((absx < 999.9995).all()) else np.int64
    pow10 = _POW10.astype(dt)[:10] if dt is np.uint32 else _POW10
    absx = np.where(ok, absx, 0.0)
    K = np.rint(absx * 1e6).astype(dt)
    ok &= (K / 1e6) == absx
    tiny = ok & (K > 0) & (K < 100)
    n = np.searchsorted(pow10, K, side="right")  # digits of K (0 for K == 0)
    r = np.maximum(n - 6, 0)  # digits to drop
    p10 = pow10[r]
    q, rem = np.divmod(K, p10)
    half = p10 // dt(2)  # 0 when nothing is dropped
    up = rem > half
    tie = (r > 0) & (rem == half)
    if tie.any():
        t = np.flatnonzero(tie)
        a = absx[t]
        prod = a * 1e6
        c = 134217729.0 * a  # Veltkamp split; 1e6 needs 14 bits, so it splits into itself
        a_hi = c - (c - a)
        a_lo = a - a_hi
        err = (a_hi * 1e6 - prod) + a_lo * 1e6  # prod + err == a * 1e6 exactly
        d = (prod - K[t].astype(float)) + err  # the sign of a * 1e6 - K, exactly
        up[t] = (d > 0) | ((d == 0) & (q[t] % dt(2) == 1))
    q += up.astype(dt)
    carry = q == dt(1_000_000)
    q = np.where(carry, dt(100_000), q)
    r = r + carry
    ok &= (r <= 6) & ((K == 0) | (K >= 100))
    # the printed value q 10^(r - 6): integer part and 9 fraction digits (0 where not ok)
    r6 = np.minimum(r, 6)
    ip, frac = np.divmod(q, pow10[6 - r6])
    fp = frac * pow10[r6 + 3]
    ip = np.where(ok, ip, 0).astype(np.uint32)
    fp = np.where(ok, fp, 0).astype(np.uint32)
    hi, lo = np.divmod(ip, np.uint32(1000))
    f1, f23 = np.divmod(fp, np.uint32(1_000_000))
    f2, f3 = np.divmod(f23, np.uint32(1000))
    neg = np.where(x < 0, 1000, 0)
    i2 = f1 + np.where(f23 > 0, 1000, 0)
    any_tiny = tiny.any()
    if any_tiny:
        i2[tiny] = 1999 + K[tiny]
    fallback = ~(ok | tiny)
    any_fallback = fallback.any()
    last = np.zeros((n_rows, n_cols), np.int64)
    last[:, -1] = 1000
    wide = bool(hi.any())  # an integer part of 1000 or more: a word for its thousands
    cells = np.empty((x.shape[0], 5 if wide else 4), np.uint32)
    if wide:
        i0 = hi + neg
        i1 = lo + np.where(hi > 0, 1000, 0)
        if any_tiny:
            i1[tiny] = 2000 + K[tiny]
        if any_fallback:
            i0[fallback] = 2000
            i1[fallback] = 2000
        cells[:, 0] = sign_hi[i0]
        cells[:, 1] = lo_t[i1]
        cells[:, 2] = frac1[i2]
    else:
        i0 = lo + neg
        if any_tiny:
            i0[tiny] = 2000 + K[tiny] + neg[tiny] // 1000 * 99
        if any_fallback:
            i0[fallback] = 2000
        cells[:, 0] = sign_lo[i0]
        cells[:, 1] = frac1_4[i2]
    cells[:, -2] = frac2[f2 + np.where(f3 > 0, 1000, 0)]
    cells[:, -1] = frac3[f3 + last.ravel()]
    text = cells.astype("<u4", copy=False).tobytes().translate(None, b"\0").decode("ascii")
    if not any_fallback:
        return text
    # each cell left to Python holds one \x01: put Python's text of its value there, in order
    parts = text.split("\x01")
    out = [parts[0]]
    for v, rest in zip(x[fallback].tolist(), parts[1:]):
        out.append("%.6g" % v)
        out.append(rest)
    return "".join(out)


def motion_to_text(motion: Motion, decimals: int = 6) -> str:
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {}
    for i, j in enumerate(motion.joints):
        children.setdefault(j.parent, []).append(i)
    fmt = lambda v: " ".join(f"{float(x):.6f}" for x in v)  # noqa: E731

    # iterative DFS that emits open/close lines
    stack: list[tuple[int, int]] = [(r, 0) for r in reversed(children.get(-1, []))]
    events: list = []
    while stack:
        i, depth = stack.pop()
        if i < 0:  # close marker
            events.append(("close", -i - 1, depth))
            continue
        events.append(("open", i, depth))
        stack.append((-i - 1, depth))
        for c in reversed(children.get(i, [])):
            stack.append((c, depth + 1))
    for kind, i, depth in events:
        j = motion.joints[i]
        ind = "\t" * depth
        if kind == "open":
            out.append(f"{ind}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET {fmt(j.offset)}")
            if j.channels:
                out.append(f"{ind}\tCHANNELS {len(j.channels)} {' '.join(j.channels)}")
        else:
            if j.end_site is not None:
                out += [f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {fmt(j.end_site)}",
                        f"{ind}\t}}"]
            out.append(f"{ind}}}")
    out += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {motion.frame_time:.7f}"]
    return "\n".join(out) + "\n" + _format_rows(motion.channel_data, decimals)


def write_bvh(path, motion: Motion, *, decimals: int = 6) -> str:
    """Write ``motion`` to ``path`` atomically (temp file in the same folder + os.replace).
    Returns the path written."""
    path = os.fspath(path)
    text = motion_to_text(motion, decimals)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".bvh", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="\n") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


# --------------------------------------------------------------------------- normalisation
_UP_TO_Y = {  # rotation matrix taking the detected up axis onto +Y (right-handed)
    "Y": np.eye(3),
    "-Y": np.diag([1.0, -1.0, -1.0]),
    "Z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),  # (x, y, z) -> (x, z, -y)
    "-Z": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "X": np.array([[0, 1.0, 0], [-1.0, 0, 0], [0, 0, 1.0]]),
    "-X": np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]]),
}
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "in": 0.0254, "cmu": CMU_UNIT_METRES,
          "dm": 0.1}


def _sample_world(motion: Motion, n: int = 60) -> np.ndarray:
    F = motion.n_frames
    if F == 0:
        return motion.rest_positions()[None]
    idx = np.unique(np.linspace(0, F - 1, min(F, n)).astype(int))
    return motion.subset_frames(idx).world_positions()


def detect_up(motion: Motion) -> str:
    """Up axis of the file ('Y', 'Z', '-Y', ...): head above feet over the clip when names say
    which joints those are, else the axis of the largest extent of the posed skeleton."""
    names = [n.lower() for n in motion.names]
    head = [i for i, n in enumerate(names) if "head" in n and "end" not in n]
    feet = [i for i, n in enumerate(names) if any(k in n for k in ("foot", "ankle", "toe"))]
    world = _sample_world(motion)
    if head and feet:
        v = np.median(world[:, head].mean(1) - world[:, feet].mean(1), axis=0)
    else:
        ext = world.max(axis=(0, 1)) - world.min(axis=(0, 1))
        axis = int(np.argmax(ext))
        v = np.zeros(3)
        root = world[:, 0].mean(0)[axis]
        v[axis] = 1.0 if world[..., axis].max() - root >= root - world[..., axis].min() else -1.0
    axis = int(np.argmax(np.abs(v)))
    name = "XYZ"[axis]
    return name if v[axis] >= 0 else "-" + name


def detect_unit_scale(motion: Motion, up: str = "Y") -> tuple[float, str]:
    """(metres per file unit, unit name) from the skeleton height along ``up``."""
    names = motion.names
    if {"Hips", "LowerBack", "LHipJoint", "RHipJoint"} <= set(names):
        return CMU_UNIT_METRES, "cmu"
    ax = "XYZ".index(up[-1])
    rest = motion.rest_positions()
    ends = [rest[i] + j.end_site for i, j in enumerate(motion.joints) if j.end_site is not None]
    pts = np.concatenate([rest, np.array(ends).reshape(-1, 3)], axis=0)
    h_rest = float(np.ptp(pts[:, ax]))
    h_pose = float(np.ptp(_sample_world(motion, 20)[..., ax], axis=1).max())
    h = max(h_rest, h_pose)
    if h <= 0:
        return 1.0, "m"
    if h < 3.5:
        return 1.0, "m"
    if h < 9:
        return 0.25, "dm"  # unusual; rare
    if h < 45:
        return CMU_UNIT_METRES, "cmu"
    if h < 90:
        return 0.0254, "inch"
    if h < 400:
        return 0.01, "cm"
    return 0.001, "mm"


def normalize(motion: Motion, *, units: str | float = "auto", up: str = "auto") -> Motion:
    """Copy of ``motion`` in Y-up metres. ``units``: 'auto', a name (m, cm, mm, inch, cmu) or
    metres per file unit; ``up``: 'auto' or 'Y', 'Z', '-Z', ..."""
    if motion.meta.get("normalized"):
        return motion
    up_axis = detect_up(motion) if up == "auto" else up.upper()
    if up_axis not in _UP_TO_Y:
        raise BVHError(f"unknown up axis {up!r}; use auto, Y, Z, -Y, -Z, X or -X", motion.path)
    if units == "auto":
        scale, unit_name = detect_unit_scale(motion, up_axis)
    elif isinstance(units, str):
        if units.lower() not in _UNITS:
            raise BVHError(f"unknown units {units!r}; use auto, m, cm, mm, inch or cmu", motion.path)
        scale, unit_name = _UNITS[units.lower()], units.lower()
    else:
        scale, unit_name = float(units), "custom"
    out = motion.copy()
    if up_axis == "Y":
        for j in out.joints:
            j.offset = j.offset * scale
            if j.end_site is not None:
                j.end_site = j.end_site * scale
        starts = out._channel_starts()
        for ji, j in enumerate(out.joints):
            for k, c in enumerate(j.channels):
                if c.endswith("position"):
                    out.channel_data[:, starts[ji] + k] *= scale
    else:
        m = _UP_TO_Y[up_axis]
        qm = rot.qfrom_matrix(m)
        lq = motion.local_rotations()
        lq = rot.qmul(rot.qmul(qm, lq), rot.qconj(qm))
        lp = motion.local_positions() * scale @ m.T
        has_pos = [any(c.endswith("position") for c in j.channels) for j in motion.joints]
        joints, cols = [], []
        for i, j in enumerate(motion.joints):
            chans = []
            if has_pos[i]:
                chans += ["Xposition", "Yposition", "Zposition"]
                cols.append(lp[:, i])
            if any(c.endswith("rotation") for c in j.channels) or i == 0:
                chans += ["Zrotation", "Xrotation", "Yrotation"]
                e = rot.qto_euler(lq[:, i], "YXZ")
                cols.append(np.degrees(rot.unwrap_euler(e, "YXZ"))[:, ::-1])
            es = None if j.end_site is None else m @ j.end_site * scale
            joints.append(BVHJoint(j.name, j.parent, m @ j.offset * scale, chans, es))
        out = Motion(joints, motion.frame_time,
                     np.concatenate(cols, axis=1) if cols else np.zeros((motion.n_frames, 0)),
                     motion.path, list(motion.warnings), dict(motion.meta))
    out.meta.update(normalized=True, unit_scale=scale, source_units=unit_name, up=up_axis)
    return out
