"""Mapping presets, automatic mapping by names and by topology, JSON, the crab refusal."""
import glob

import pytest

from devtools import paths
from voice_anim.errors import MappingError
from voice_anim.motion import bvh, mapping
from voice_anim.motion.rig import JOINT_NAMES

MOCAP = str(paths.MOCAP)
CMU_EXPECTED = {"Hip": "Hips", "Trunk_comp": "Spine", "Neck": "Neck1", "Head_comp": "Head",
                "Left_Shoulder": "LeftArm", "Left_Forearm": "LeftForeArm", "Left_Hand": "LeftHand",
                "Right_Shoulder": "RightArm", "Right_Forearm": "RightForeArm",
                "Right_Hand": "RightHand", "Left_Thigh": "LeftUpLeg", "Left_Shin": "LeftLeg",
                "Left_Foot": "LeftFoot", "Right_Thigh": "RightUpLeg", "Right_Shin": "RightLeg",
                "Right_Foot": "RightFoot"}


def load(rel):
    return bvh.normalize(bvh.read_bvh(f"{MOCAP}/{rel}"))


@pytest.mark.parametrize("rel, preset", [
    ("cmu/02_01.bvh", "cmu"), ("cmu_3dsmax_friendly/131_01.bvh", "3dsmax"),
    ("cmu_daz_friendly/02_01.bvh", "daz"), ("mixamo/Joe_Walk-In-Circle.bvh", "mixamo"),
    ("mixamo/Mousey_Salsa_Dancing.bvh", "mixamo"), ("bandai_namco/dataset-1_walk_normal_001.bvh", "bandai_namco"),
    ("makehuman_mocapnet/gesture_leftkick.bvh", "makehuman"),
])
def test_presets_found(rel, preset):
    m = mapping.auto_map(load(rel))
    assert m.preset == preset and not m.missing()


def test_cmu_mapping_is_the_issue_table():
    assert mapping.auto_map(load("cmu/02_01.bvh")).joints == CMU_EXPECTED


def test_every_humanoid_file_maps():
    for p in sorted(glob.glob(f"{MOCAP}/*/*.bvh")):
        if "truebones" in p:
            continue
        m = bvh.normalize(bvh.read_bvh(p))
        mapping.resolve_mapping(m, "auto")


def test_crab_is_refused_clearly():
    with pytest.raises(MappingError) as ei:
        mapping.auto_map(load("truebones_zoo/Crab-dance-long.bvh"))
    msg = str(ei.value)
    assert "humanoid" in msg and "missing" in msg and "Left_Thigh" in msg


def _renamed(motion):
    out = motion.copy()
    for k, j in enumerate(out.joints):
        j.name = f"j{k}"
    return out


@pytest.mark.parametrize("rel", ["cmu/02_01.bvh", "mixamo/Joe_Walk-In-Circle.bvh",
                                 "cmu_daz_friendly/02_01.bvh", "bandai_namco/dataset-1_walk_normal_001.bvh"])
def test_topology_when_names_say_nothing(rel):
    m = load(rel)
    named = mapping.auto_map(m)
    anon = _renamed(m)
    topo = mapping.auto_map(anon)
    assert topo.method == "topology"
    idx = {n: i for i, n in enumerate(m.names)}
    got = {t: int(s[1:]) for t, s in topo.joints.items()}
    want = {t: idx[s] for t, s in named.joints.items()}
    # limbs and sides must agree exactly; the spine joints may differ by one along the chain
    for t in JOINT_NAMES:
        if t in ("Trunk_comp", "Neck", "Head_comp"):
            continue
        assert got[t] == want[t], (t, m.names[got[t]], m.names[want[t]])


def test_json_round_trip(tmp_path):
    m = mapping.auto_map(load("cmu/02_01.bvh"))
    path = tmp_path / "map.json"
    path.write_text(m.to_json())
    back = mapping.resolve_mapping(load("cmu/02_01.bvh"), str(path))
    assert back.joints == m.joints
    with pytest.raises(MappingError):
        mapping.Mapping.from_json('{"joints": {"Knee": "x"}}')
    with pytest.raises(MappingError):
        mapping.resolve_mapping(load("cmu/02_01.bvh"), "unreal")


def test_prefix_and_case_cleaning():
    assert mapping.clean_name("mixamorig7:LeftUpLeg") == "leftupleg"
    assert mapping.clean_name("Character1_Left_Arm") == "leftarm"
    assert mapping.clean_name("CC_Base_L_Thigh") == "lthigh"
    assert mapping.clean_name("DEF-upper_arm.L") == "upperarml"
