"""Retarget math on real files: fidelity, DOF/limits, continuity, foot locking, output BVH."""
import numpy as np
import pytest

from voice_anim import bvh, retarget as rt, rotations as rot
from voice_anim.rig import JOINT_NAMES, RIG

MOCAP = "/work/shared/mocap"


@pytest.fixture(scope="module")
def walk():
    m = bvh.read_bvh(f"{MOCAP}/cmu/02_01.bvh")
    return m, rt.retarget(m)


def test_rotation_math_round_trips():
    rng = np.random.default_rng(1)
    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        a = rng.uniform(-1.4, 1.4, (200, 3))
        assert np.allclose(rot.qto_euler(rot.qfrom_euler(a, order), order), a, atol=1e-7)
    q = rot.qnormalize(rng.normal(size=(100, 4)))
    assert np.allclose(np.abs(np.sum(rot.qfrom_matrix(rot.qto_matrix(q)) * q, -1)), 1, atol=1e-9)


def test_shapes_and_names(walk):
    m, r = walk
    F = m.n_frames
    assert r.names == JOINT_NAMES
    assert r.local_quaternions.shape == (F, 16, 4) and r.euler.shape == (F, 16, 3)
    assert r.root_translation.shape == (F, 3) and r.foot_contacts.shape == (F, 2)
    assert r.frame_time == pytest.approx(m.frame_time)


def test_fidelity_on_cmu_walk(walk):
    _, r = walk
    mt = r.metrics
    assert mt["bone_dir_mean_deg"] <= 3.0 and mt["bone_dir_p95_deg"] <= 10.0
    assert mt["skate_share"] <= 0.02 and mt["penetration_share"] <= 0.01
    assert 0.9 <= mt["root_path_ratio"] <= 1.1 and mt["satisfactory"]
    assert mt["contact_frames"] > 50


def test_locked_axes_zero_and_knees_bend_one_way(walk):
    _, r = walk
    for j, joint in enumerate(RIG.joints):
        for k, axis in enumerate("XYZ"):
            if axis not in joint.dof:
                assert np.allclose(r.euler[:, j, k], 0.0, atol=1e-9), (joint.name, axis)
    for side in ("Left", "Right"):
        knee = r.euler[:, RIG.index(f"{side}_Shin"), 0]
        assert knee.min() >= -1e-9 and knee.max() <= np.radians(155) + 1e-9


def test_euler_matches_quaternions_and_is_continuous(walk):
    _, r = walk
    for j, joint in enumerate(RIG.joints):
        order = joint.rotation_order
        app = np.stack([r.euler[:, j, "XYZ".index(a)] for a in order], -1)
        q = rot.qfrom_euler(app, order)
        assert np.allclose(np.abs(np.sum(q * r.local_quaternions[:, j], -1)), 1, atol=1e-9)
    dots = np.sum(r.local_quaternions[1:] * r.local_quaternions[:-1], -1)
    assert (dots > 0).all()  # hemisphere continuity


def test_feet_locked_during_contacts(walk):
    _, r = walk
    fps = 1 / r.frame_time
    for side_i, name in enumerate(("Left_Foot", "Right_Foot")):
        a = r.world_positions[:, RIG.index(name)]
        c = r.foot_contacts[:, side_i]
        v = np.linalg.norm(np.diff(a[:, [0, 2]], axis=0), axis=-1) * fps
        both = c[1:] & c[:-1]
        assert both.sum() > 20
        assert np.median(v[both]) < 0.01


def test_result_bvh_matches_result(tmp_path, walk):
    _, r = walk
    out = bvh.write_bvh(tmp_path / "o.bvh", rt.result_to_motion(r))
    back = bvh.read_bvh(out)
    assert back.names == list(JOINT_NAMES)
    assert back.frame_time == pytest.approx(r.frame_time, rel=1e-5)
    assert np.allclose(back.world_positions(), r.world_positions, atol=1e-4)


@pytest.mark.parametrize("rel", ["mixamo/Joe_Walk-In-Circle.bvh", "bandai_namco/dataset-1_walk_normal_001.bvh",
                                 "cmu_3dsmax_friendly/131_01.bvh", "unitychan_humanik/WALK00.bvh"])
def test_other_conventions_are_faithful(rel):
    r = rt.retarget(bvh.read_bvh(f"{MOCAP}/{rel}"))
    assert r.metrics["bone_dir_mean_deg"] < 3.0
    assert r.metrics["skate_share"] <= 0.02


def test_first_frame_rest_detected_for_cgspeed(walk):
    _, r = walk
    assert r.rest_used == "first_frame"


def test_fps_option_resamples():
    r = rt.retarget(bvh.read_bvh(f"{MOCAP}/cmu/09_01.bvh"), options=rt.RetargetOptions(fps=30))
    assert r.frame_time == pytest.approx(1 / 30)
    assert abs(r.n_frames - round(149 / 4)) <= 1


def test_no_per_frame_loop_scaling():
    """Vectorization sanity (not timing): a 10x longer clip gives the same per-frame result."""
    m = bvh.read_bvh(f"{MOCAP}/cmu/09_01.bvh")
    r1 = rt.retarget(m, options=rt.RetargetOptions(ik_legs=False))
    long = m.subset_frames(np.tile(np.arange(m.n_frames), 3))
    r3 = rt.retarget(long, options=rt.RetargetOptions(ik_legs=False, ground=False))
    r1g = rt.retarget(m, options=rt.RetargetOptions(ik_legs=False, ground=False))
    assert np.allclose(r3.local_quaternions[: m.n_frames], r1g.local_quaternions, atol=1e-9)
