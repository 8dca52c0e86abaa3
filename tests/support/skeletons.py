"""Synthetic source skeletons for the mapping and retarget tests (numpy only, no bpy).

A *layout* is a list of :class:`SJ` joints: name, parent name, rest position (world, Y-up
metres, the rig's T-pose), the rig bone whose motion drives it, and an optional End Site. The
motion is the rig's own motion (a built-in library clip, a rig BVH): each source joint's world
rotation is the driving rig bone's world delta rotation (BVH rotations are world-aligned, so the
rig clip's world rotations are those deltas), and its local rotation follows from its parent's.
A joint placed on its parent's driving bone moves exactly with the rig, so a layout made of rig
points is a new skeleton that performs the rig's motion.

:func:`bvh_text` writes a layout as BVH text (``scale``: file units per metre; ``up='Z'``: a
Z-up file); the builders return layouts for the shapes the mapping has to understand (Rigify /
metarig, 1-5 spine joints, no neck, no hands, twist and helper joints, Human3.6M 17, SMPL 22/24,
MediaPipe/FreeMoCap) and a quadruped that it has to refuse.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from voice_anim.motion import bvh
from voice_anim.motion import rotations as rot
from voice_anim.motion.bvh_writer import motion_to_text
from voice_anim.motion.clip import Motion
from voice_anim.motion.rig import RIG

LIBRARY = os.path.join(os.path.dirname(bvh.__file__), "library")


@dataclass
class SJ:
    """One source joint of a layout."""
    name: str
    parent: str | None
    pos: tuple  # rest position, world Y-up metres
    driver: str | None  # rig bone whose motion it follows (None: the parent's driver)
    end: tuple | None = None  # End Site offset, metres


def H(name, t=0.0, dx=0.0, dy=0.0, dz=0.0):
    """The point ``t`` of the way from rig bone ``name``'s head to its tail, shifted."""
    k = RIG.index(name)
    p = RIG.heads[k] + t * (RIG.tails[k] - RIG.heads[k])
    return (float(p[0] + dx), float(p[1] + dy), float(p[2] + dz))


def rig_clip(name: str = "dance", frames: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(world delta rotations (F,16,4), heads (F,16,3), frame time) of a library clip."""
    m = bvh.normalize(bvh.read_bvh(os.path.join(LIBRARY, name + ".bvh")))
    if frames is not None:
        m = m.subset_frames(np.arange(min(frames, m.n_frames)))
    wq, wp = m.world_transforms()
    order = [m.index(n) for n in RIG.names]
    return wq[:, order], wp[:, order], m.frame_time


def layout_motion(layout: list[SJ], clip=None, *, spin_deg: float = 0.0) -> Motion:
    """The layout performing the rig clip (``clip`` from :func:`rig_clip`; default dance),
    optionally spun about the vertical by ``spin_deg``."""
    layout = dfs_order(layout)  # BVH text lists joints depth first
    wq, wp, ft = clip if clip is not None else rig_clip()
    if spin_deg:
        g = rot.axis_quat("Y", np.radians(spin_deg))
        wq = rot.qmul(g, wq)
        wp = rot.qrot(g, wp)
    names = [j.name for j in layout]
    parents = np.array([-1 if j.parent is None else names.index(j.parent) for j in layout])
    pos = np.array([j.pos for j in layout], float)
    drivers = []
    for i, j in enumerate(layout):
        drivers.append(j.driver if j.driver is not None else drivers[parents[i]])
    D = np.stack([wq[:, RIG.index(d)] for d in drivers], axis=1)  # (F,J,4) world rotations
    local = D.copy()
    for i, p in enumerate(parents):
        if p >= 0:
            local[:, i] = rot.qmul(rot.qconj(D[:, p]), D[:, i])
    offsets = pos.copy()
    offsets[parents >= 0] = pos[parents >= 0] - pos[parents[parents >= 0]]
    k0 = RIG.index(drivers[0])
    root = wp[:, k0] + rot.qrot(wq[:, k0], pos[0] - RIG.heads[k0])
    ends = [None if j.end is None else np.array(j.end, float) for j in layout]
    return Motion.from_arrays(names, parents, offsets, local, root, ft, end_sites=ends)


def dfs_order(layout: list[SJ]) -> list[SJ]:
    """The layout's joints depth first (children in their listed order), as BVH lists them."""
    out, stack = [], [j for j in layout if j.parent is None][::-1]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend([c for c in layout if c.parent == j.name][::-1])
    return out


def bvh_text(layout: list[SJ], clip=None, *, scale: float = 1.0, up: str = "Y",
             spin_deg: float = 0.0) -> str:
    """BVH text of the layout performing the clip, in file units of 1/scale metres."""
    m = layout_motion(layout, clip, spin_deg=spin_deg)
    q = m.local_rotations()
    off = m.offsets * scale
    root = m.local_positions()[:, 0] * scale
    ends = [None if j.end_site is None else j.end_site * scale for j in m.joints]
    if up == "Z":  # (x, y, z) Y-up -> (x, -z, y) Z-up
        mat = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
        qm = rot.qfrom_matrix(mat)
        q = rot.qmul(rot.qmul(qm, q), rot.qconj(qm))
        off, root = off @ mat.T, root @ mat.T
        ends = [None if e is None else mat @ e for e in ends]
    out = Motion.from_arrays(m.names, m.parents, off, q, root, m.frame_time, end_sites=ends)
    return motion_to_text(out)


def load(layout: list[SJ], clip=None, **kw) -> Motion:
    """The parsed BVH of :func:`bvh_text` (what a user's file gives)."""
    return bvh.read_bvh(bvh_text(layout, clip, **kw))


# --------------------------------------------------------------------------- humanoid parts
def _arm(side: str, parent: str, names: dict, hands=True, twist=False, clavicle=True) -> list[SJ]:
    s = side[0]
    n = {k: v.format(side=side, s=s, sl=s.lower(), side_l=side.lower()) for k, v in names.items()}
    out = []
    up = parent
    if clavicle:
        out.append(SJ(n["clav"], parent, H(f"{side}_Shoulder", 0.0, dx=-0.12 if s == "L" else 0.12,
                                             dy=-0.02), "Trunk_comp"))
        up = n["clav"]
    out.append(SJ(n["arm"], up, H(f"{side}_Shoulder"), f"{side}_Shoulder"))
    if twist:  # a leaf roll bone half way down the upper arm (Unreal style)
        out.append(SJ(n["arm"] + "_twist", n["arm"], H(f"{side}_Shoulder", 0.5), None, (0.05, 0, 0)))
    out.append(SJ(n["fore"], n["arm"], H(f"{side}_Forearm"), f"{side}_Forearm"))
    if hands:
        tip = RIG.tails[RIG.index(f"{side}_Hand")] - RIG.heads[RIG.index(f"{side}_Hand")]
        out.append(SJ(n["hand"], n["fore"], H(f"{side}_Hand"), f"{side}_Hand", tuple(tip)))
    else:
        out.append(SJ(n["hand"], n["fore"], H(f"{side}_Hand"), f"{side}_Forearm"))
    return out


def _leg(side: str, parent: str, names: dict, twist=False, toes=True) -> list[SJ]:
    s = side[0]
    n = {k: v.format(side=side, s=s, sl=s.lower(), side_l=side.lower()) for k, v in names.items()}
    out = [SJ(n["thigh"], parent, H(f"{side}_Thigh"), f"{side}_Thigh")]
    up = n["thigh"]
    if twist:  # a roll bone in the chain, half way down the thigh
        out.append(SJ(n["thigh"] + "_roll", up, H(f"{side}_Thigh", 0.5), None))
        up = n["thigh"] + "_roll"
    out.append(SJ(n["shin"], up, H(f"{side}_Shin"), f"{side}_Shin"))
    toe = RIG.tails[RIG.index(f"{side}_Foot")]
    if toes:
        out.append(SJ(n["foot"], n["shin"], H(f"{side}_Foot"), f"{side}_Foot"))
        out.append(SJ(n["toe"], n["foot"], tuple(toe), None, (0.0, 0.0, 0.05)))
    else:
        out.append(SJ(n["foot"], n["shin"], H(f"{side}_Foot"), f"{side}_Foot",
                      tuple(toe - RIG.heads[RIG.index(f"{side}_Foot")])))
    return out


GENERIC = {"clav": "{side}Clavicle", "arm": "{side}UpperArm", "fore": "{side}LowerArm",
           "hand": "{side}Wrist", "thigh": "{side}Femur", "shin": "{side}Tibia",
           "foot": "{side}Ankle", "toe": "{side}Toes"}
RIGIFY = {"clav": "shoulder.{s}", "arm": "upper_arm.{s}", "fore": "forearm.{s}", "hand": "hand.{s}",
          "thigh": "thigh.{s}", "shin": "shin.{s}", "foot": "foot.{s}", "toe": "toe.{s}"}


def humanoid(n_spine: int = 3, *, neck: bool = True, hands: bool = True, legs_under: str = "root",
             twist: bool = False, helpers: bool = False, names: dict = GENERIC,
             spine_names=None, root_name: str = "Pelvis") -> list[SJ]:
    """A humanoid layout: root at the rig's hips, ``n_spine`` spine joints along the trunk (the
    last carries the arms), an optional neck, the head; ``legs_under``: 'root', 'spine' (the
    first spine joint) or 'pelvis_child' (a short pelvis bone per side); ``twist``: roll bones;
    ``helpers``: IK targets and poles under the root and ``*_end`` leaves."""
    spine_names = spine_names or [f"Spine{k}" for k in range(1, n_spine + 1)]
    out = [SJ(root_name, None, H("Hip"), "Hip")]
    up = root_name
    for k in range(n_spine):
        out.append(SJ(spine_names[k], up, H("Trunk_comp", k / n_spine), "Trunk_comp"))
        up = spine_names[k]
    chest = up
    if neck:
        out.append(SJ("NeckBone", chest, H("Neck"), "Neck"))
        up = "NeckBone"
    head_tip = tuple(RIG.tails[RIG.index("Head_comp")] - RIG.heads[RIG.index("Head_comp")])
    out.append(SJ("HeadBone", up, H("Head_comp") if neck else H("Neck"), "Head_comp",
                  None if helpers else head_tip))
    if helpers:
        out.append(SJ("HeadBone_end", "HeadBone", H("Head_comp", 1.0), None))
    for side in ("Left", "Right"):
        out += _arm(side, chest, names, hands=hands, twist=twist)
    for side in ("Left", "Right"):
        parent = {"root": root_name, "spine": spine_names[0]}.get(legs_under)
        if legs_under == "pelvis_child":
            parent = f"pelvis.{side[0]}"
            out.append(SJ(parent, root_name, H(f"{side}_Thigh", 0.0, dx=-0.05 if side == "Left" else 0.05,
                                                 dy=0.05), "Hip"))
        out += _leg(side, parent, names, twist=twist)
    if helpers:
        for side in ("Left", "Right"):
            out.append(SJ(f"ik_foot_{side}", root_name, H(f"{side}_Foot"), f"{side}_Foot"))
            out.append(SJ(f"knee_pole_{side}", root_name, H(f"{side}_Shin", dz=0.4), f"{side}_Shin"))
    return out


def rigify(legs_under: str = "root") -> list[SJ]:
    """A Blender metarig / Rigify export: ``pelvis``, ``spine.001``-``spine.003``, ``neck``,
    ``head``, the thighs under the root (or the first spine joint), pelvis.L/R helpers."""
    out = humanoid(3, names=RIGIFY, legs_under=legs_under, root_name="pelvis",
                   spine_names=["spine.001", "spine.002", "spine.003"])
    for j in out:
        j.name = {"NeckBone": "neck", "HeadBone": "head"}.get(j.name, j.name)
        j.parent = {"NeckBone": "neck", "HeadBone": "head"}.get(j.parent, j.parent)
    for s, dx in (("L", 0.1), ("R", -0.1)):  # metarig's pelvis.L/R: one bone each
        out.insert(1, SJ(f"pelvis_bone.{s}", "pelvis", H("Hip", 0.0, dx=dx * 0.3), "Hip", (dx, -0.05, 0.1)))
    return out


def h36m() -> list[SJ]:
    """Human3.6M / VideoPose3D 17 joints (no End Sites, no neck bone: 'Neck' is the nose)."""
    out = [SJ("Hip", None, H("Hip"), "Hip")]
    for side, s in (("Right", "R"), ("Left", "L")):
        out += [SJ(f"{s}Hip", "Hip", H(f"{side}_Thigh"), f"{side}_Thigh"),
                SJ(f"{s}Knee", f"{s}Hip", H(f"{side}_Shin"), f"{side}_Shin"),
                SJ(f"{s}Foot", f"{s}Knee", H(f"{side}_Foot"), f"{side}_Foot")]
    out += [SJ("Spine", "Hip", H("Trunk_comp", 0.4), "Trunk_comp"),
            SJ("Thorax", "Spine", H("Trunk_comp", 0.95), "Trunk_comp"),
            SJ("Neck", "Thorax", H("Head_comp", 0.2, dz=0.08), "Head_comp"),
            SJ("Head", "Neck", H("Head_comp", 0.75), "Head_comp")]
    for side, s in (("Left", "L"), ("Right", "R")):
        out += [SJ(f"{s}Shoulder", "Thorax", H(f"{side}_Shoulder"), f"{side}_Shoulder"),
                SJ(f"{s}Elbow", f"{s}Shoulder", H(f"{side}_Forearm"), f"{side}_Forearm"),
                SJ(f"{s}Wrist", f"{s}Elbow", H(f"{side}_Hand"), f"{side}_Forearm")]
    return out


SMPL_NAMES = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
              "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
              "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
              "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand")
SMPL_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)


def smpl(n_joints: int = 24, short_names: bool = False) -> list[SJ]:
    """SMPL 22 or 24 joints (AMASS / HumanML3D names; ``short_names``: 'L_Hip', 'Spine1'...)."""
    pts = {"pelvis": (H("Hip"), "Hip"), "spine1": (H("Trunk_comp", 0.1), "Trunk_comp"),
           "spine2": (H("Trunk_comp", 0.4), "Trunk_comp"), "spine3": (H("Trunk_comp", 0.6), "Trunk_comp"),
           "neck": (H("Neck"), "Neck"), "head": (H("Head_comp", 0.3), "Head_comp")}
    for side in ("Left", "Right"):
        sl, dx = side.lower(), (-0.1 if side == "Left" else 0.1)
        pts.update({f"{sl}_hip": (H(f"{side}_Thigh"), f"{side}_Thigh"),
                    f"{sl}_knee": (H(f"{side}_Shin"), f"{side}_Shin"),
                    f"{sl}_ankle": (H(f"{side}_Foot"), f"{side}_Foot"),
                    f"{sl}_foot": (H(f"{side}_Foot", 1.0), f"{side}_Foot"),
                    f"{sl}_collar": (H(f"{side}_Shoulder", dx=dx, dy=-0.02), "Trunk_comp"),
                    f"{sl}_shoulder": (H(f"{side}_Shoulder"), f"{side}_Shoulder"),
                    f"{sl}_elbow": (H(f"{side}_Forearm"), f"{side}_Forearm"),
                    f"{sl}_wrist": (H(f"{side}_Hand"), f"{side}_Hand"),
                    f"{sl}_hand": (H(f"{side}_Hand", 0.6), f"{side}_Hand")})

    def nm(n):
        if not short_names:
            return n
        if n.startswith(("left_", "right_")):
            a, b = n.split("_", 1)
            return f"{a[0].upper()}_{b.capitalize()}"
        return n.capitalize()
    out = []
    for i in range(n_joints):
        n = SMPL_NAMES[i]
        p = SMPL_PARENTS[i]
        pos, drv = pts[n]
        out.append(SJ(nm(n), None if p < 0 else nm(SMPL_NAMES[p]), pos, drv))
    return out


FACE_LANDMARKS = {"nose": (0.4, 0.0, 0.1), "left_eye": (0.55, 0.03, 0.08), "right_eye": (0.55, -0.03, 0.08),
                  "left_ear": (0.45, 0.075, -0.01), "right_ear": (0.45, -0.075, -0.01)}  # Head_comp t, dx, dz


def mediapipe() -> list[SJ]:
    """A MediaPipe / FreeMoCap-derived BVH: hips and trunk centres, shoulders straight on the
    neck centre, landmark leaves (heel, foot index, nose, eyes, ears, fingers). The head centre
    sits at the centre of the face landmarks (``FACE_LANDMARKS``), which hang from it."""
    marks = [SJ(n, "head_center", H("Head_comp", t, dx=dx, dz=dz), None) for n, (t, dx, dz) in FACE_LANDMARKS.items()]
    centre = tuple(float(v) for v in np.mean([m.pos for m in marks], axis=0))
    out = [SJ("hips_center", None, H("Hip"), "Hip"),
           SJ("trunk_center", "hips_center", H("Trunk_comp", 0.45), "Trunk_comp"),
           SJ("neck_center", "trunk_center", H("Trunk_comp", 0.97), "Trunk_comp"),
           SJ("head_center", "neck_center", centre, "Head_comp")] + marks
    for side in ("left", "right"):
        S = side.capitalize()
        out += [SJ(f"{side}_shoulder", "neck_center", H(f"{S}_Shoulder"), f"{S}_Shoulder"),
                SJ(f"{side}_elbow", f"{side}_shoulder", H(f"{S}_Forearm"), f"{S}_Forearm"),
                SJ(f"{side}_wrist", f"{side}_elbow", H(f"{S}_Hand"), f"{S}_Hand")]
        for f, t in (("index", 0.9), ("pinky", 0.8)):
            out.append(SJ(f"{side}_{f}", f"{side}_wrist", H(f"{S}_Hand", t, dz=0.02 if f == "index" else -0.02), None))
    for side in ("left", "right"):
        S = side.capitalize()
        out += [SJ(f"{side}_hip", "hips_center", H(f"{S}_Thigh"), f"{S}_Thigh"),
                SJ(f"{side}_knee", f"{side}_hip", H(f"{S}_Shin"), f"{S}_Shin"),
                SJ(f"{side}_ankle", f"{side}_knee", H(f"{S}_Foot"), f"{S}_Foot"),
                SJ(f"{side}_heel", f"{side}_ankle", H(f"{S}_Foot", 0.0, dy=-0.05, dz=-0.05), None),
                SJ(f"{side}_foot_index", f"{side}_ankle", H(f"{S}_Foot", 1.0), None)]
    return out


def renamed(layout: list[SJ]) -> list[SJ]:
    """The layout with names that say nothing (j0, j1, ...)."""
    new = {j.name: f"j{k}" for k, j in enumerate(layout)}
    return [SJ(new[j.name], None if j.parent is None else new[j.parent], j.pos, j.driver, j.end)
            for j in layout]


def quadruped(tail: bool = True, head_up: float = 0.0) -> list[SJ]:
    """An elephant-like layout: four legs to the floor, a horizontal spine along +Z, a neck and
    head in front, a tail behind. Driven by the rig's hips and legs (arms copy the legs)."""
    hy = 1.6  # hip height
    out = [SJ("Pelvis", None, (0.0, hy, -0.8), "Hip"),
           SJ("Spine1", "Pelvis", (0.0, hy + 0.05, -0.3), "Trunk_comp"),
           SJ("Spine2", "Spine1", (0.0, hy + 0.1, 0.3), "Trunk_comp"),
           SJ("Neck", "Spine2", (0.0, hy + 0.15, 0.9), "Neck"),
           SJ("Head", "Neck", (0.0, hy + 0.2 + head_up, 1.3), "Head_comp", (0.0, -0.6, 0.5))]
    for side, x in (("Left", 0.45), ("Right", -0.45)):
        for part, z, par in (("Back", -0.8, "Pelvis"), ("Front", 0.3, "Spine2")):
            leg = "Thigh" if part == "Back" else "Shoulder"
            shin = "Shin" if part == "Back" else "Forearm"
            foot = "Foot" if part == "Back" else "Hand"
            pre = f"{side}{part}"
            out += [SJ(f"{pre}Leg", par, (x, hy - 0.05, z), f"{side}_{leg}"),
                    SJ(f"{pre}Knee", f"{pre}Leg", (x, hy * 0.5, z + 0.05), f"{side}_{shin}"),
                    SJ(f"{pre}Foot", f"{pre}Knee", (x, 0.12, z), f"{side}_{foot}", (0.0, -0.1, 0.15))]
    if tail:
        out += [SJ("Tail1", "Pelvis", (0.0, hy - 0.05, -1.0), "Hip"),
                SJ("Tail2", "Tail1", (0.0, hy - 0.4, -1.15), None),
                SJ("Tail3", "Tail2", (0.0, hy - 0.8, -1.2), None, (0.0, -0.3, 0.0))]
    return out


def quadruped_named(tail: bool = True) -> list[SJ]:
    """:func:`quadruped` with Biped-style names that the name synonyms map (the Truebones zoo
    style), so only the structure can refuse it."""
    ren = {"LeftBackLeg": "L_Thigh", "LeftBackKnee": "L_Calf", "LeftBackFoot": "L_Foot",
           "RightBackLeg": "R_Thigh", "RightBackKnee": "R_Calf", "RightBackFoot": "R_Foot",
           "LeftFrontLeg": "L_UpperArm", "LeftFrontKnee": "L_Forearm", "LeftFrontFoot": "L_Hand",
           "RightFrontLeg": "R_UpperArm", "RightFrontKnee": "R_Forearm", "RightFrontFoot": "R_Hand",
           "Spine1": "Spine", "Spine2": "Chest"}
    return [SJ(ren.get(j.name, j.name), ren.get(j.parent, j.parent), j.pos, j.driver, j.end)
            for j in quadruped(tail)]


def rigid(layout: list[SJ]) -> list[SJ]:
    """The layout moving rigidly with the rig's hips (its frame 0 keeps the rest's shape)."""
    return [SJ(j.name, j.parent, j.pos, "Hip" if j.parent is None else None, j.end) for j in layout]


def walking_still_clip(frames: int = 60, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray, float]:
    """A clip in :func:`rig_clip`'s form whose rig keeps its rest pose and walks along +Z."""
    wq = np.zeros((frames, len(RIG.names), 4))
    wq[..., 0] = 1.0
    t = np.arange(frames) / 30.0
    wp = RIG.heads[None] + np.stack([0 * t, 0 * t, speed * t], axis=-1)[:, None]
    return wq, wp, 1.0 / 30.0


def outlier_clip(frames_per_clip: int = 300, *, turns: bool = True, knees: bool = True,
                 beyond_limits: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
    """A long mixed take in :func:`rig_clip`'s form, made to find outlier frames: library clips
    one after another (walk, run, dance, jump, kick, bend), the whole body spinning about the
    vertical (facing through +-180 deg many times) and a somersault (the hips through +-90 deg
    pitch), a knee bent 15 deg backwards (hyperextension), the head twisted to 120 deg and an
    upper arm twisted a full turn (beyond the rig's limits). ``turns``, ``knees`` and
    ``beyond_limits`` switch those parts."""
    parts = [rig_clip(n, frames_per_clip) for n in ("walk", "run", "dance", "jump", "kick", "bend")]
    ft = parts[0][2]
    wq = np.concatenate([p[0] for p in parts])
    flat = np.array([1.0, 0.0, 1.0])
    wps, at = [], np.zeros(3)
    for p in parts:  # each clip starts where the last one ended (no jump of the root)
        wps.append(p[1] - p[1][:1, :1] * flat + at)
        at = wps[-1][-1, 0] * flat
    wp = np.concatenate(wps)
    F = wq.shape[0]
    t = np.arange(F) / (F - 1)
    k = {n: RIG.index(n) for n in RIG.names}

    def ramp(a, b):  # 0 -> 1 -> 0 over the share a..b of the take
        x = np.clip((t - a) / (b - a), 0.0, 1.0)
        return np.sin(np.pi * x) ** 2

    def local_turn(j, axis, deg):  # a turn about the bone's own axis (after its world frame)
        wq[:, j] = rot.qmul(wq[:, j], rot.axis_quat(axis, np.radians(deg)))

    for s in ("Left", "Right") if knees else ():  # knee hyperextension: 15 deg the wrong way
        w = ramp(0.1, 0.2)[:, None]
        shin = wq[:, k[f"{s}_Shin"]]
        bad = rot.qmul(wq[:, k[f"{s}_Thigh"]], rot.axis_quat("X", np.full(F, np.radians(-15.0))))
        bad = bad * np.where(np.sum(bad * shin, -1, keepdims=True) < 0, -1.0, 1.0)
        q = (1 - w) * shin + w * bad
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        foot = k[f"{s}_Foot"]  # the foot stays on the shin
        wq[:, foot] = rot.qmul(q, rot.qmul(rot.qconj(shin), wq[:, foot]))
        wq[:, k[f"{s}_Shin"]] = q
    if beyond_limits:
        local_turn(k["Head_comp"], "Y", 120.0 * ramp(0.3, 0.45))
        local_turn(k["Left_Shoulder"], "Y", 360.0 * np.clip((t - 0.5) / 0.2, 0.0, 1.0))
    if not turns:
        return wq, wp, ft
    spin = rot.axis_quat("Y", np.radians(1440.0) * t)  # four turns
    pitch = rot.axis_quat("X", 2 * np.pi * np.clip((t - 0.75) / 0.1, 0.0, 1.0))  # a somersault
    g = rot.qmul(spin, pitch)
    hip = wp[:, k["Hip"]].copy()
    wq = rot.qmul(g[:, None], wq)
    wp = hip[:, None] + rot.qrot(g[:, None], wp - hip[:, None])
    return wq, wp, ft
