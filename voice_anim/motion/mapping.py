"""Joint mapping: which source joint drives each of the 16 rig joints.

A :class:`Mapping` maps target (rig) joint names to source joint names. It saves to and loads
from JSON so users can keep and edit mappings. :data:`PRESETS` holds the conventions users meet
(CMU cgspeed, CMU 3ds Max, Mixamo with any ``prefix:``, Daz/Poser, Rigify/metarig, HumanIK,
Character Creator, Unreal mannequin, Bandai-Namco, MakeHuman). :func:`auto_map` first tries the
presets on cleaned-up names (prefixes such as ``mixamorig7:``, ``Character1_``, ``CC_Base_``,
``DEF-`` removed, case and separators ignored), then synonyms, then, when names say nothing,
topology and geometry: the hips are the joint with two limbs going down and a spine going up,
the chest is where two limbs leave the spine sideways, the thigh/shin (upper arm/forearm) pair is
the two longest consecutive segments of a limb, left is +X when the toes point forward. A
skeleton that is not a humanoid (the crab) raises :class:`~voice_anim.errors.MappingError`
saying what was missing. Topology ignores one-bone helpers (IK targets, poles, pelvis bones) and
roll joints (straight, never bending) when it counts limbs, takes the head and the sides from an
upright OFFSET pose, and derives a missing neck by splitting the chest -> head segment
(``Mapping.derived``, made real by :func:`apply_derived`). Every automatic mapping is then
checked against the structure of an animal (:func:`_humanoid_or_refuse`: a tail, a horizontal
spine, four limbs of similar length reaching the floor); a mapping file is never checked.

Additions beyond the shared API: ``Mapping.tails`` optionally names, for the end joints
(Head_comp, hands, feet), the source joints whose mean position is the bone's tail (``"Name@end"``
means that joint's End Site); without it the retargeter derives the tail itself
(:func:`end_tail_spec`). ``Mapping.method`` says how the mapping was found ('preset', 'names',
'topology', 'file', 'user').
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field

import numpy as np

from ..errors import MappingError
from . import rotations as rot
from .rig import JOINT_NAMES

__all__ = ["Mapping", "PRESETS", "auto_map", "resolve_mapping", "MappingError", "clean_name",
           "end_tail_spec", "apply_derived"]

END_JOINTS = ("Head_comp", "Left_Hand", "Right_Hand", "Left_Foot", "Right_Foot")


@dataclass
class Mapping:
    """Which source joint drives each rig joint, how it was found, and optional end-bone tails."""
    preset: str
    joints: dict[str, str]  # target joint name -> source joint name
    tails: dict[str, list[str]] = field(default_factory=dict)  # optional, end joints only
    method: str = "preset"
    # joints the source lacks, made by splitting a segment: name -> [parent, child, fraction]
    # (see apply_derived)
    derived: dict[str, list] = field(default_factory=dict)

    def to_json(self) -> str:
        """The mapping as JSON text (the format :meth:`from_json` and ``.json`` mapping files
        read)."""
        return json.dumps({"format": "voice_anim.motion.mapping", "version": 1, "preset": self.preset,
                           "method": self.method,
                           "joints": {k: self.joints[k] for k in JOINT_NAMES if k in self.joints},
                           "tails": self.tails, "derived": self.derived}, indent=2)

    @classmethod
    def from_json(cls, text_or_path) -> "Mapping":
        """A Mapping from JSON text or a ``.json`` file path; MappingError when malformed."""
        src = str(text_or_path)
        where = "mapping JSON"
        if not src.lstrip().startswith("{"):
            where = src
            try:
                with open(src, encoding="utf-8") as fh:
                    src = fh.read()
            except OSError as exc:
                raise MappingError(f"{where}: cannot read the mapping file ({exc.strerror or exc})") from None
        try:
            data = json.loads(src)
        except json.JSONDecodeError as exc:
            raise MappingError(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
            raise MappingError(f"{where}: a mapping file is an object with a \"joints\" object "
                               "(rig joint name -> source joint name)")
        joints = {str(k): str(v) for k, v in data["joints"].items()}
        unknown = sorted(set(joints) - set(JOINT_NAMES))
        if unknown:
            raise MappingError(f"{where}: unknown rig joint(s) {', '.join(unknown)}; rig joints are "
                               f"{', '.join(JOINT_NAMES)}")
        tails = {str(k): [str(x) for x in (v if isinstance(v, list) else [v])]
                 for k, v in (data.get("tails") or {}).items()}
        derived = {str(k): [str(v[0]), str(v[1]), float(v[2])] for k, v in (data.get("derived") or {}).items()
                   if isinstance(v, list) and len(v) == 3}
        return cls(str(data.get("preset", "custom")), joints, tails, str(data.get("method", "file")),
                   derived)

    def missing(self) -> list[str]:
        """Rig joints without a source joint."""
        return [n for n in JOINT_NAMES if n not in self.joints]

    def validate(self, motion) -> None:
        """Raise MappingError unless every rig joint maps to a joint of ``motion``."""
        names = set(motion.names) | set(self.derived)
        bad = [f"{k} ({p} -> {c})" for k, (p, c, _t) in self.derived.items()
               if p not in motion.names or c not in motion.names or motion.joints[motion.index(c)].parent
               != motion.index(p)]
        if bad:
            raise MappingError(f"mapping '{self.preset}': derived joint(s) {', '.join(bad)} do not split a "
                               f"parent -> child segment of {os.path.basename(motion.path or 'the clip')}")
        missing = self.missing()
        if missing:
            raise MappingError(f"mapping '{self.preset}' leaves rig joint(s) unmapped: "
                               f"{', '.join(missing)}; map every rig joint to a source joint")
        absent = [f"{t} -> {s}" for t, s in self.joints.items() if s not in names]
        if absent:
            raise MappingError(f"mapping '{self.preset}' names source joint(s) that "
                               f"{os.path.basename(motion.path or 'the clip')} does not have: "
                               f"{', '.join(absent)}")
        used = [s for s in self.joints.values()]
        dup = sorted({s for s in used if used.count(s) > 1})
        if dup:
            raise MappingError(f"mapping '{self.preset}' uses source joint(s) twice: {', '.join(dup)}")


# --------------------------------------------------------------------------- name cleaning
_PREFIXES = [re.compile(p, re.I) for p in (
    r"^.*[:|]",                 # mixamorig:, mixamorig7:, any namespace
    r"^character\d*_",          # HumanIK Character1_
    r"^cc_base_",               # Character Creator
    r"^(def|org|mch|drv)[-_.]",  # Rigify layers
    r"^bip\d*[_ ]",             # 3ds Max Biped
    r"^joint_",
)]


def clean_name(name: str) -> str:
    """Lower-case name without namespace/known prefixes and without separators."""
    n = name.strip()
    for rx in _PREFIXES:
        n = rx.sub("", n)
    return re.sub(r"[\s_\-.]", "", n).lower()


def _p(**pairs: str) -> dict[str, tuple[str, ...]]:
    return {k: tuple(clean_name(x) for x in v.split(",")) for k, v in pairs.items()}


def _sided(hip, trunk, neck, head, arm, fore, hand, thigh, shin, foot, L="Left", R="Right"):
    """Build a preset table where '{s}' in a pattern is the side token."""
    table = {"Hip": hip, "Trunk_comp": trunk, "Neck": neck, "Head_comp": head}
    for side, tok in (("Left", L), ("Right", R)):
        table[f"{side}_Shoulder"] = arm.format(s=tok)
        table[f"{side}_Forearm"] = fore.format(s=tok)
        table[f"{side}_Hand"] = hand.format(s=tok)
        table[f"{side}_Thigh"] = thigh.format(s=tok)
        table[f"{side}_Shin"] = shin.format(s=tok)
        table[f"{side}_Foot"] = foot.format(s=tok)
    return _p(**table)


# Each preset: target -> candidate cleaned names, first match wins.
_PRESET_TABLES: dict[str, dict[str, tuple[str, ...]]] = {
    "cmu": _sided("Hips", "Spine", "Neck1", "Head", "{s}Arm", "{s}ForeArm", "{s}Hand",
                  "{s}UpLeg", "{s}Leg", "{s}Foot"),
    "3dsmax": _sided("Hips", "Chest", "Neck", "Head", "{s}Shoulder", "{s}Elbow", "{s}Wrist",
                     "{s}Hip", "{s}Knee", "{s}Ankle"),
    "mixamo": _sided("Hips", "Spine", "Neck", "Head", "{s}Arm", "{s}ForeArm", "{s}Hand",
                     "{s}UpLeg", "{s}Leg", "{s}Foot"),
    "humanik": _sided("Hips", "Spine", "Neck,Neck1", "Head", "{s}Arm", "{s}ForeArm", "{s}Hand",
                      "{s}UpLeg", "{s}Leg", "{s}Foot"),
    "daz": _sided("hip", "abdomen,abdomenLower", "neck,neckLower", "head", "{s}Shldr,{s}ShldrBend",
                  "{s}ForeArm,{s}ForearmBend", "{s}Hand", "{s}Thigh,{s}ThighBend", "{s}Shin",
                  "{s}Foot", L="l", R="r"),
    "makehuman": _sided("hip", "abdomen", "neck1,neck", "head", "{s}shoulder", "{s}elbow", "{s}hand",
                        "{s}hip", "{s}knee", "{s}foot", L="l", R="r"),
    "rigify": _sided("spine,hips", "spine.001", "spine.004,neck", "spine.006,head",
                     "upper_arm.{s}", "forearm.{s}", "hand.{s}", "thigh.{s}", "shin.{s}",
                     "foot.{s}", L="L", R="R"),
    "cc": _sided("Hip", "Waist", "NeckTwist01,NeckTwist02", "Head", "{s}_Upperarm", "{s}_Forearm",
                 "{s}_Hand", "{s}_Thigh", "{s}_Calf", "{s}_Foot", L="L", R="R"),
    "unreal": _sided("pelvis", "spine_01", "neck_01", "head", "upperarm_{s}", "lowerarm_{s}",
                     "hand_{s}", "thigh_{s}", "calf_{s}", "foot_{s}", L="l", R="r"),
    "bandai_namco": _sided("Hips", "Spine", "Neck", "Head", "UpperArm_{s}", "LowerArm_{s}",
                           "Hand_{s}", "UpperLeg_{s}", "LowerLeg_{s}", "Foot_{s}", L="L", R="R"),
    # SMPL's 'shoulder' is the upper arm ('collar' the clavicle), 'foot' the toes, 'hand' the fingers
    "smpl": _sided("pelvis", "spine1", "neck", "head", "{s}_shoulder", "{s}_elbow", "{s}_wrist",
                   "{s}_hip", "{s}_knee", "{s}_ankle", L="left", R="right"),
    "smpl_short": _sided("pelvis", "spine1", "neck", "head", "{s}_shoulder", "{s}_elbow", "{s}_wrist",
                         "{s}_hip", "{s}_knee", "{s}_ankle", L="L", R="R"),
}
PRESET_DESCRIPTIONS = {
    "cmu": "CMU cgspeed MotionBuilder-friendly (Hips, Spine, Neck1, LeftArm, LeftUpLeg...)",
    "3dsmax": "CMU cgspeed 3ds Max-friendly (LeftShoulder = upper arm, LeftHip, LeftKnee...)",
    "mixamo": "Mixamo, any 'prefix:' (mixamorig:Hips, mixamorig7:LeftArm...)",
    "humanik": "Autodesk HumanIK (Character1_Hips, Character1_LeftArm...)",
    "daz": "Daz/Poser (hip, abdomen, lShldr, lForeArm, lThigh, lShin...)",
    "makehuman": "MakeHuman (hip, abdomen, lshoulder, lelbow, lhip, lknee...)",
    "rigify": "Rigify metarig / DEF- bones (spine, upper_arm.L, thigh.L...)",
    "cc": "Reallusion Character Creator (CC_Base_Hip, CC_Base_L_Upperarm...)",
    "unreal": "Unreal mannequin (pelvis, spine_01, upperarm_l, thigh_l, calf_l...)",
    "bandai_namco": "Bandai-Namco research dataset (Hips, UpperArm_L, UpperLeg_L...)",
    "smpl": "SMPL / AMASS / HumanML3D (pelvis, left_hip, left_knee, left_ankle, spine1...)",
    "smpl_short": "SMPL short names (Pelvis, L_Hip, L_Knee, L_Ankle, Spine1...)",
}
PRESETS = _PRESET_TABLES  # name -> {target joint: candidate cleaned source names}


def _match_preset(names: list[str], table) -> dict[str, str]:
    cleaned: dict[str, str] = {}
    for n in names:
        cleaned.setdefault(clean_name(n), n)
    # Rigify's "spine.001" cleans to "spine001"; keep a raw lower-case lookup too
    raw = {n.lower(): n for n in names}
    out = {}
    for target, cands in table.items():
        for c in cands:
            hit = cleaned.get(c) or raw.get(c)
            if hit is not None and hit not in out.values():
                out[target] = hit
                break
    return out


def preset_mapping(motion, preset: str) -> Mapping:
    """The mapping of the named preset for ``motion``; MappingError for an unknown preset or
    missing joints."""
    if preset not in _PRESET_TABLES:
        raise MappingError(f"unknown mapping preset {preset!r}; presets are "
                           f"{', '.join(_PRESET_TABLES)} (or 'auto', or a .json file)")
    joints = _match_preset(motion.names, _PRESET_TABLES[preset])
    m = Mapping(preset, joints, {}, "preset")
    missing = m.missing()
    if missing:
        raise MappingError(f"preset '{preset}' does not fit {os.path.basename(motion.path or 'the clip')}: "
                           f"no source joint for {', '.join(missing)}; try --mapping auto")
    return m


# --------------------------------------------------------------------------- topology
def _pose_positions(motion) -> np.ndarray:
    """Rest positions (Y-up assumed after normalize)."""
    return motion.rest_positions()


def _subtree_leaves(children, i):
    out, stack = [], [i]
    while stack:
        k = stack.pop()
        ch = children[k]
        if not ch:
            out.append(k)
        stack.extend(ch)
    return out


def _path(parents, a, b) -> list[int]:
    """Joints from a (ancestor) down to b, inclusive."""
    chain = [b]
    while chain[-1] != a and chain[-1] >= 0:
        chain.append(int(parents[chain[-1]]))
    if chain[-1] != a:
        return []
    return chain[::-1]


def _limb_pair(chain: list[int], pos, samples=None) -> tuple[int, int, int] | None:
    """(upper, lower, end) joints of a limb chain (elbow/knee in the middle): joints on the same
    point are collapsed, and so are roll/twist joints (straight in the pose and never bending
    over the clip); then the middle joint is the one that bends the most over the clip between
    two segments over half the longest one (without motion: the two longest segments)."""
    keep = [chain[0]]
    for k in chain[1:]:
        if np.linalg.norm(pos[k] - pos[keep[-1]]) > 1e-6:
            keep.append(k)
    if len(keep) < 3:
        return None
    spread = None
    if samples is not None and samples.shape[0] >= 3:
        spread = _bend_spread(samples[:, keep])
    # a roll joint keeps its (straight) angle exactly: a walking elbow still varies by degrees
    straight = _bend_angles(pos[keep][None])[0] < 10.0
    straight &= spread < 0.5 if spread is not None else False
    if np.any(straight) and len(keep) - int(straight.sum()) >= 3:
        inner = [k for k, s in zip(keep[1:-1], straight, strict=True) if not s]
        keep = [keep[0], *inner, keep[-1]]
        spread = None if spread is None else _bend_spread(samples[:, keep])
    seg = np.linalg.norm(np.diff(pos[keep], axis=0), axis=1)
    if spread is not None:
        # the joint that bends the most, between two segments of limb size (not toes/fingers)
        long_enough = (seg[:-1] > 0.5 * seg.max()) & (seg[1:] > 0.5 * seg.max())
        if np.any(long_enough) and spread[long_enough].max() > 5.0:
            k = int(np.argmax(np.where(long_enough, spread, -1.0)))
            return keep[k], keep[k + 1], keep[k + 2]
    k = int(np.argmax(seg[:-1] + seg[1:]))
    return keep[k], keep[k + 1], keep[k + 2]


def _bend_angles(pts: np.ndarray) -> np.ndarray:
    """(S, n-2) angles (deg) between consecutive segments of the (S, n, 3) point chains."""
    a = pts[:, 1:-1] - pts[:, :-2]
    b = pts[:, 2:] - pts[:, 1:-1]
    cos = np.sum(a * b, -1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def _bend_spread(pts: np.ndarray) -> np.ndarray:
    """(n-2,) standard deviation over samples of each interior joint's bend angle (deg)."""
    return _bend_angles(pts).std(axis=0)


def topology_map(motion) -> Mapping:
    """Map by hierarchy and geometry only (names ignored): the hips are the first joint with two
    limbs going down and one going up, the chest the first joint above them with two sideways
    limbs; left is +X when the character faces +Z (facing from the toes). Raises MappingError
    (why, in words) for anything that does not look like a humanoid."""
    names = motion.names
    parents = motion.parents
    pos, ends, samples = _topology_pose(motion)
    children = [[] for _ in range(len(names))]
    for i, p in enumerate(parents):
        if p >= 0:
            children[p].append(i)
    height = float(np.ptp(np.concatenate([pos, ends])[:, 1])) or 1.0
    fname = os.path.basename(motion.path or "the clip")
    hips, down, up = _find_hips(names, children, pos, ends, height, fname)
    # legs: the two lowest-reaching downward subtrees
    down = sorted(down, key=lambda s: s[2][:, 1].min())[:2]
    legs = []
    for c, leaves, d, _far in down:
        lowest = leaves[int(np.argmin(d[:, 1]))]
        chain = _path(parents, hips, lowest)[1:]
        pair = _limb_pair(chain, pos, samples)
        if pair is None:
            raise MappingError(f"{fname}: the leg from {names[c]!r} has fewer than two segments")
        legs.append(pair)
    _c, leaves, d, _far = max(up, key=lambda s: s[2][:, 1].max())
    top = leaves[int(np.argmax(d[:, 1]))]
    rest = motion.rest_positions()
    upright = bool(np.ptp(rest[:, 1]) >= 0.8 * np.ptp(rest, axis=0).max())
    if upright:
        # an upright OFFSET pose tells the head from raised arms better than frame 0
        top = leaves[int(np.argmax(rest[leaves, 1]))]
    top = _landmark_head(top, parents, children, pos, height)
    head_path = _path(parents, hips, top)[1:]
    chest, arms = _chest_and_arms(motion, hips, head_path, children, pos, ends, samples, height, fname)
    has_tip = motion.joints[top].end_site is not None and \
        float(np.linalg.norm(motion.joints[top].end_site)) > 1e-9
    trunk, neck, head = _trunk_neck_head(motion, head_path, chest, hips, ends[top], pos, height, fname,
                                         has_tip)
    derived = {}
    if neck < 0:  # no neck joint: split the chest -> head segment in two
        neck_name = _free_name(names, f"{names[head]}_neck")
        derived[neck_name] = [names[chest], names[head], 0.5]
    side_pos, side_ends = pos, ends
    if upright:  # an upright OFFSET pose says where the toes point better than frame 0 (a dance)
        side_pos = rest
        side_ends = rest + np.array([np.zeros(3) if j.end_site is None else j.end_site for j in motion.joints])
    left_dir = _left_direction(legs, children, side_pos, side_ends)
    # the side of a limb is where its upper joint sits (legs may cross in frame 0; hips never)
    legs.sort(key=lambda pr: -float(side_pos[pr[0]] @ left_dir))
    arms.sort(key=lambda pr: -float(side_pos[pr[0]] @ left_dir))
    j = {"Hip": hips, "Trunk_comp": trunk, "Neck": neck, "Head_comp": head}
    all_names = list(names) + list(derived)
    if neck < 0:
        j["Neck"] = len(names)
    for side, leg, arm in zip(("Left", "Right"), legs, arms, strict=True):
        j[f"{side}_Thigh"], j[f"{side}_Shin"], j[f"{side}_Foot"] = leg
        j[f"{side}_Shoulder"], j[f"{side}_Forearm"], j[f"{side}_Hand"] = arm
    used = list(j.values())
    if len(set(used)) != len(used):
        raise MappingError(f"{fname}: topology mapping is ambiguous (a source joint would drive two "
                           "rig joints); give a .json mapping")
    return Mapping("topology", {k: all_names[v] for k, v in j.items()}, {}, "topology", derived)


def _free_name(names, base: str) -> str:
    """``base``, or ``base`` with a number, not among ``names``."""
    out, k = base, 1
    while out in names:
        k += 1
        out = f"{base}{k}"
    return out


def _topology_pose(motion) -> tuple:
    """(joint positions (J,3), End Site or joint positions (J,3), sampled world positions or
    None) of the pose topology_map measures: frame 0 when there is one."""
    pos = _pose_positions(motion)
    wq0 = None
    if motion.n_frames:
        # the first frame is more telling than the OFFSET pose (some files keep everything in
        # position channels, or rest lying down)
        wq0, wp0 = motion.subset_frames([0]).world_transforms()
        wq0, pos = wq0[0], wp0[0]
    samples = None
    if motion.n_frames >= 3:
        sel = np.unique(np.linspace(0, motion.n_frames - 1, min(motion.n_frames, 120)).astype(int))
        samples = motion.subset_frames(sel).world_positions()
    ends = pos.copy()
    for i, j in enumerate(motion.joints):
        if j.end_site is not None:
            ends[i] = pos[i] + (j.end_site if wq0 is None else rot.qrot(wq0[i], j.end_site))
    return pos, ends, samples


def _subtree_reach(children, ends, c) -> tuple:
    """(leaf joints under ``c``, their end points)."""
    leaves = _subtree_leaves(children, c)
    return leaves, ends[leaves]


def _segments(children, pos, ends, c) -> int:
    """Number of non-zero segments on the longest joint chain of the subtree at ``c`` (its End
    Sites count as one segment)."""
    best, stack = 0, [(c, 0)]
    scale = float(np.ptp(pos, axis=0).max()) or 1.0
    while stack:
        k, n = stack.pop()
        if not children[k]:
            best = max(best, n + (np.linalg.norm(ends[k] - pos[k]) > 1e-6 * scale))
        for ch in children[k]:
            stack.append((ch, n + (np.linalg.norm(pos[ch] - pos[k]) > 1e-6 * scale)))
    return best


def _segments_all(children, pos, ends) -> list[int]:
    """:func:`_segments` of every joint, in one pass over the skeleton (children first)."""
    n = len(children)
    scale = float(np.ptp(pos, axis=0).max()) or 1.0
    is_child = [False] * n
    for ch in children:
        for c in ch:
            is_child[c] = True
    order, stack = [], [k for k in range(n) if not is_child[k]]
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(children[k])
    seg = [0] * n
    for k in reversed(order):
        if not children[k]:
            seg[k] = int(np.linalg.norm(ends[k] - pos[k]) > 1e-6 * scale)
        else:
            seg[k] = max(int(np.linalg.norm(pos[c] - pos[k]) > 1e-6 * scale) + seg[c]
                         for c in children[k])
    return seg


def _find_hips(names, children, pos, ends, height: float, fname: str) -> tuple:
    """(hips, downward limbs, upward limbs): the first joint with three or four limbs, two of
    them going down and one up; each limb is (child, leaves, leaf offsets, farthest leaf).
    Linear in the joints for chains: only joints with three or more children are looked at,
    and the chain lengths come from one pass (:func:`_segments_all`)."""
    sig = 0.1 * height
    reasons = []
    seg = _segments_all(children, pos, ends)
    for h in range(len(names)):
        subs = []
        if len(children[h]) < 3:
            continue  # fewer than three limbs: not the hips
        for c in children[h]:
            leaves, pts = _subtree_reach(children, ends, c)
            d = pts - pos[h]
            reach = np.linalg.norm(d, axis=1)
            if reach.max() < sig or seg[c] < 2:
                continue  # too short, or one bone (a helper: IK target, pole, pelvis bone)
            far = leaves[int(np.argmax(reach))]
            subs.append((c, leaves, d, far))
        if len(subs) < 3:
            continue
        down = [s for s in subs if s[2][:, 1].min() < -0.3 * height]
        up = [s for s in subs if s[2][:, 1].max() > 0.3 * height]
        if len(subs) > 4:
            reasons.append(f"joint {names[h]!r} has {len(subs)} limbs")
            continue
        if len(down) >= 2 and len(up) >= 1:
            return h, down, up
        reasons.append(f"joint {names[h]!r} has {len(down)} limb(s) going down and {len(up)} going up")
    why = "; ".join(reasons[:3]) or "no joint has three or more limbs"
    raise MappingError(f"{fname} does not look like a humanoid: found no hips (a joint with two "
                       f"legs going down and a spine going up) — {why}. A humanoid needs a spine, "
                       "two legs and two arms; map it by hand with a .json mapping if it is one")


def _chest_and_arms(motion, hips, head_path, children, pos, ends, samples, height: float,
                    fname: str) -> tuple:
    """(chest, [two arm joint pairs]): the first joint on the head path with two sideways limbs
    reaching over 0.2 of the height, the two longest taken as arms."""
    names, parents = motion.names, motion.parents
    rest_ends = motion.rest_positions()
    for i, j in enumerate(motion.joints):
        if j.end_site is not None and not children[i]:
            rest_ends[i] = rest_ends[i] + j.end_site
    for k in head_path:
        side = []
        for ch in children[k]:
            if ch in head_path:
                continue
            lv, pts = _subtree_reach(children, ends, ch)
            # the farther of frame 0 and the OFFSET pose (frame 0 may fold an arm on the chest)
            reach = np.maximum(np.linalg.norm(pts - pos[k], axis=1),
                               np.linalg.norm(rest_ends[lv] - rest_ends[k], axis=1))
            if reach.max() > 0.2 * height and _segments(children, pos, ends, ch) >= 2:
                far_leaf = lv[int(np.argmax(reach))]
                side.append((ch, far_leaf, float(reach.max())))
        if len(side) >= 2:
            arms = []
            side = sorted(side, key=lambda s: -abs(s[2]))[:2]
            for ch, leaf, _ in side:
                chain = _path(parents, k, leaf)[1:]
                pair = _limb_pair(chain, pos, samples)
                if pair is None:
                    raise MappingError(f"{fname}: the arm from {names[ch]!r} has fewer than two segments")
                arms.append(pair)
            return k, arms
    raise MappingError(f"{fname} does not look like a humanoid: the spine above "
                       f"{names[hips]!r} has no joint with two arms leaving sideways")


LANDMARK_SPREAD = 0.15  # of the height: leaf joints this close together are one head's landmarks


def _landmark_head(top, parents, children, pos, height: float) -> int:
    """The joint that carries the face landmarks when the highest leaf ``top`` is one of them
    (MediaPipe / FreeMoCap-derived BVH: nose, eyes and ears are leaf joints of a head centre):
    a parent whose children are all leaves, three or more, within a head's size of it. Else
    ``top`` itself. A landmark is no head joint: the head is the joint it hangs from."""
    p = int(parents[top])
    if p < 0 or len(children[p]) < 3 or any(children[c] for c in children[p]):
        return top
    pts = pos[[p] + list(children[p])]
    return p if float(np.ptp(pts, axis=0).max()) <= LANDMARK_SPREAD * height else top


def _trunk_neck_head(motion, head_path, chest, hips, top_pt, pos, height: float, fname: str,
                     has_tip: bool = True) -> tuple:
    """(trunk, neck, head) on the head path: the trunk is the first joint above the hips with a
    non-zero offset, the head the last joint at least 0.06 of the height below the top point
    ``top_pt`` (the top joint itself when it has no End Site, ``has_tip`` False, and sits that
    far from its parent), the neck its parent; -1 for the neck when the head sits straight on
    the chest (the caller derives one)."""
    names, parents = motion.names, motion.parents
    i_chest = head_path.index(chest)
    trunk = next((k for k in head_path[:i_chest + 1] if np.linalg.norm(pos[k] - pos[hips]) > 1e-6 * height),
                 head_path[0])
    above = head_path[i_chest + 1:]
    if not above:
        raise MappingError(f"{fname}: nothing above the chest {names[chest]!r} for the neck and head")
    cand = [k for k in above if np.linalg.norm(top_pt - pos[k]) >= 0.06 * height]
    head = cand[-1] if cand else above[-1]
    top = above[-1]
    if not has_tip and head != top and np.linalg.norm(pos[top] - pos[int(parents[top])]) >= 0.06 * height:
        head = top  # a head joint without End Site or children (Human3.6M): its own point is the top
    neck = int(parents[head]) if parents[head] != chest and parents[head] >= 0 else -1
    if neck == -1 and head == chest:
        raise MappingError(f"{fname}: cannot tell the neck from the head above {names[chest]!r}")
    if trunk == neck:
        raise MappingError(f"{fname}: the spine is too short to map")
    return trunk, neck, head  # neck -1: none, derived by splitting chest -> head


def _left_direction(legs, children, pos, ends) -> np.ndarray:
    """The character's left: up x forward, forward from the ankles to the toes (+Z when the feet
    say nothing)."""
    fwd = np.zeros(3)
    for _thigh, _shin, ft in legs:
        toe_leaves = _subtree_leaves(children, ft)
        fwd += (ends[toe_leaves].mean(0) - pos[ft])
    fwd[1] = 0
    if np.linalg.norm(fwd) < 1e-9:
        fwd = np.array([0.0, 0.0, 1.0])
    return np.cross([0.0, 1.0, 0.0], fwd)


# --------------------------------------------------------------------------- synonyms
_SYN = {
    "Hip": ["hips", "hip", "pelvis", "root"],
    "Trunk_comp": ["spine", "spine1", "abdomen", "waist", "torso", "chest", "spine01", "back", "lowerback"],
    "Neck": ["neck1", "neck", "neck01", "neckupper"],
    "Head_comp": ["head"],
}
_SIDE_SYN = {
    "Shoulder": ["arm", "upperarm", "shldr", "shoulder", "uparm", "humerus"],
    "Forearm": ["forearm", "lowerarm", "elbow", "lowarm"],
    "Hand": ["hand", "wrist"],
    "Thigh": ["upleg", "upperleg", "thigh", "hip", "femur"],
    "Shin": ["leg", "lowerleg", "shin", "calf", "knee", "lowleg"],
    "Foot": ["foot", "ankle"],
}


def _side_variants(side: str, word: str) -> list[str]:
    s, l1 = ("left", "l") if side == "Left" else ("right", "r")
    return [s + word, word + s, l1 + word, word + l1]


def synonym_map(motion) -> dict[str, str]:
    """{rig joint: source joint} for the rig joints whose cleaned source names match a synonym
    (may be partial)."""
    cleaned = {}
    for n in motion.names:
        cleaned.setdefault(clean_name(n), n)
    out = {}
    for t, words in _SYN.items():
        for w in words:
            if w in cleaned and cleaned[w] not in out.values():
                out[t] = cleaned[w]
                break
    for side in ("Left", "Right"):
        for part, words in _SIDE_SYN.items():
            for w in words:
                hit = next((cleaned[v] for v in _side_variants(side, w) if v in cleaned), None)
                if hit is not None and hit not in out.values():
                    out[f"{side}_{part}"] = hit
                    break
    return out


# --------------------------------------------------------------------------- entry points
def auto_map(motion) -> Mapping:
    """Find a mapping for ``motion``: presets, then synonyms, then topology/geometry."""
    best_partial: dict[str, str] = {}
    for name, table in _PRESET_TABLES.items():
        joints = _match_preset(motion.names, table)
        if len(joints) == len(JOINT_NAMES):
            return _humanoid_or_refuse(motion, Mapping(name, joints, {}, "preset"))
        if len(joints) > len(best_partial):
            best_partial = joints
    syn = synonym_map(motion)
    if len(syn) == len(JOINT_NAMES):
        return _humanoid_or_refuse(motion, Mapping("auto", syn, {}, "names"))
    try:
        return _humanoid_or_refuse(motion, topology_map(motion))
    except MappingError as exc:
        partial = syn if len(syn) > len(best_partial) else best_partial
        missing = [n for n in JOINT_NAMES if n not in partial]
        raise MappingError(f"{exc} (names matched {len(partial)} of {len(JOINT_NAMES)} rig joints; "
                           f"missing: {', '.join(missing)})") from None


# --------------------------------------------------------------------------- non-humanoids
SPINE_MAX_TILT_DEG = 55.0  # hips -> neck this far from vertical: a horizontal (animal) spine
FLOOR_SHARE = 0.15  # of the height: a hand this near the floor "reaches the floor"
LIMB_RATIO = (0.6, 1.6)  # arm length / leg length of "four limbs of similar length"
TAIL_SHARE = 0.25  # of the height: an unmapped chain at the hips at least this long is a tail


def _humanoid_or_refuse(motion, mp: Mapping) -> Mapping:
    """``mp``, or MappingError saying why the structure is not a humanoid's: a tail, or (in
    both the OFFSET pose and frame 0) a horizontal spine or four limbs of similar length that
    all reach the floor. A mapping given explicitly (``--mapping`` file) never comes here."""
    fname = os.path.basename(motion.path or "the clip")
    idx = {n: i for i, n in enumerate(motion.names)}
    if any(v not in idx for v in mp.joints.values()):
        return mp  # a derived joint: checked on its neighbours below
    J = {t: idx[s] for t, s in mp.joints.items()}
    poses = [motion.rest_positions()]
    if motion.n_frames:
        poses.append(motion.subset_frames([0]).world_positions()[0])
    reasons = [_pose_reasons(p, J, motion.names) for p in poses]
    common = [r for r in reasons[0] if any(r.split(":")[0] == o.split(":")[0] for o in reasons[-1])]
    tail = _tail_reason(motion, J, poses[0])
    if tail:
        common.append(tail)
    if common:
        raise MappingError(f"{fname} does not look like a humanoid: {'; '.join(common)}. Map it by hand "
                           "with a .json mapping (--mapping) if it is one")
    return mp


def _pose_reasons(pos: np.ndarray, J: dict, names) -> list[str]:
    """Reasons (``'key: words'``) a pose is an animal's: horizontal spine, four limbs to the floor."""
    out = []
    height = float(np.ptp(pos[:, 1])) or 1.0
    spine = pos[J["Neck"]] - pos[J["Hip"]]
    tilt = np.degrees(np.arccos(np.clip(spine[1] / max(np.linalg.norm(spine), 1e-12), -1, 1)))
    if tilt > SPINE_MAX_TILT_DEG:
        out.append(f"spine: the spine from {names[J['Hip']]!r} to {names[J['Neck']]!r} is {tilt:.0f} deg from vertical "
                   f"(horizontal, over {SPINE_MAX_TILT_DEG:.0f})")
    floor = float(pos[:, 1].min())
    limbs = {}
    for side in ("Left", "Right"):
        for a, b, c in (("Shoulder", "Forearm", "Hand"), ("Thigh", "Shin", "Foot")):
            ks = [J[f"{side}_{x}"] for x in (a, b, c)]
            limbs[f"{side}_{a}"] = (float(np.linalg.norm(pos[ks[1]] - pos[ks[0]]) +
                                          np.linalg.norm(pos[ks[2]] - pos[ks[1]])),
                                    float(pos[ks[2], 1] - floor))
    arm = np.mean([limbs[f"{s}_Shoulder"][0] for s in ("Left", "Right")])
    leg = np.mean([limbs[f"{s}_Thigh"][0] for s in ("Left", "Right")]) or 1e-9
    low = all(v[1] < FLOOR_SHARE * height for v in limbs.values())
    if low and LIMB_RATIO[0] <= arm / leg <= LIMB_RATIO[1]:
        out.append(f"limbs: four limbs of similar length (arm/leg {arm / leg:.2f}) all reach the floor")
    return out


def _tail_reason(motion, J: dict, pos: np.ndarray) -> str:
    """Words for a tail (a chain of two or more segments at least TAIL_SHARE of the height long
    leaving the hips, with no mapped joint in it), or ''."""
    names = motion.names
    children = [[] for _ in names]
    for i, p in enumerate(motion.parents):
        if p >= 0:
            children[p].append(i)
    mapped = set(J.values())
    height = float(np.ptp(pos[:, 1])) or 1.0
    ends = pos.copy()
    for i, j in enumerate(motion.joints):
        if j.end_site is not None:
            ends[i] = pos[i] + j.end_site
    for c in children[J["Hip"]]:
        sub = [c, *[k for k in range(len(names)) if c in _ancestors(motion.parents, k)]]
        if mapped & set(sub):
            continue
        reach = float(np.linalg.norm(ends[sub] - pos[J["Hip"]], axis=1).max())
        if reach >= TAIL_SHARE * height and _segments(children, pos, ends, c) >= 2:
            return f"a tail ({names[c]!r}, {reach / height:.2f} of the height) leaves the hips {names[J['Hip']]!r}"
    return ""


def _ancestors(parents, k) -> set:
    out = set()
    while parents[k] >= 0:
        k = int(parents[k])
        out.add(k)
    return out


def resolve_mapping(motion, spec="auto") -> Mapping:
    """``spec``: 'auto', a preset name, a path to a .json mapping, JSON text, or a Mapping."""
    if isinstance(spec, Mapping):
        m = spec
    elif spec is None or spec == "auto":
        m = auto_map(motion)
    elif isinstance(spec, dict):
        m = Mapping("user", dict(spec), {}, "user")
    elif isinstance(spec, str) and (spec.endswith(".json") or os.path.sep in spec or spec.lstrip().startswith("{")):
        m = Mapping.from_json(spec)
    elif isinstance(spec, str):
        m = preset_mapping(motion, spec)
    else:
        raise MappingError(f"mapping must be 'auto', a preset name, a .json path or a Mapping, not {spec!r}")
    m.validate(motion)
    return m


def apply_derived(motion, mp: Mapping):
    """``motion`` with the joints ``mp.derived`` names inserted (``motion`` itself when there are
    none): each splits its parent -> child segment at ``fraction``, has no channels (it turns
    with its parent) and becomes the child's parent, so every existing joint keeps its motion."""
    if not mp.derived:
        return motion
    out = motion.copy()
    for name, (parent, child, t) in mp.derived.items():
        if name in out.names:
            continue
        c = out.index(child)
        p = out.index(parent)
        joints = list(out.joints)
        cj = joints[c]
        starts = out._channel_starts()
        data = out.channel_data.copy()
        for k, ch in enumerate(cj.channels):  # a child's position channels are its full offset
            if ch.endswith("position"):
                data[:, starts[c] + k] -= t * cj.offset["XYZ".index(ch[0])]
        new = type(cj)(name, p, cj.offset * t, [], None)
        cj.offset = cj.offset * (1.0 - t)
        for j in joints:
            if j.parent >= c:
                j.parent += 1
        cj.parent = c
        joints.insert(c, new)
        out = type(out)(joints, out.frame_time, data, out.path, list(out.warnings), dict(out.meta))
    return out


def end_tail_spec(motion, source_joint: str, target_joint: str) -> list[str]:
    """Source points whose mean is the tail of an end bone: End Site ('X@end'), a top/end child,
    the children (fingers/toes, thumbs excluded), or [] (extend the joint's own offset)."""
    i = motion.index(source_joint)
    kids = motion.children(i)
    names = motion.names
    if target_joint == "Head_comp":
        tops = [k for k in kids if re.search(r"top|end", names[k], re.I)]
        if tops:
            return [names[tops[0]]]
        # face landmarks (MediaPipe / FreeMoCap): the tail is their centre
        marks = [k for k in kids if re.search(r"nose|eye|ear|mouth", names[k], re.I)]
        if any(re.search(r"nose|ear", names[k], re.I) for k in marks):
            return [names[k] for k in marks]
        if motion.joints[i].end_site is not None:
            return [f"{source_joint}@end"]
        return []
    good = [k for k in kids if not re.search(r"thumb|eye|jaw|twist|roll|ik|pole", names[k], re.I)
            and np.linalg.norm(motion.joints[k].offset) > 1e-9]
    if good:
        return [names[k] for k in good]
    if motion.joints[i].end_site is not None and np.linalg.norm(motion.joints[i].end_site) > 1e-9:
        return [f"{source_joint}@end"]
    return []
