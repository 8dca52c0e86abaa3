"""Retarget math on real files: fidelity, DOF/limits, continuity, foot locking, output BVH."""
import os

import numpy as np
import pytest

from devtools import paths
from tests.support import skeletons as sk
from voice_anim.motion import bvh, mapping
from voice_anim.motion import retarget as rt
from voice_anim.motion import rotations as rot
from voice_anim.motion.rig import JOINT_NAMES, RIG

MOCAP = str(paths.MOCAP)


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
        hinge_max = np.radians(RIG.joints[RIG.index(f"{side}_Shin")].limits["X"][1])
        assert knee.min() >= -1e-9 and knee.max() <= hinge_max + 1e-9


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
    long = m.subset_frames(np.tile(np.arange(m.n_frames), 3))
    r3 = rt.retarget(long, options=rt.RetargetOptions(ik_legs=False, ground=False))
    r1g = rt.retarget(m, options=rt.RetargetOptions(ik_legs=False, ground=False))
    assert np.allclose(r3.local_quaternions[: m.n_frames], r1g.local_quaternions, atol=1e-9)


def test_ccd_two_bone_reaches_and_respects_the_hinge():
    from voice_anim.motion import ik
    rng = np.random.default_rng(3)
    n = 200
    root = np.zeros((n, 3))
    w = rot.qidentity((n,))
    c = rot.qidentity(())
    theta = np.zeros(n)
    # reachable goals in the hinge's bending half-space (in front of the chain, y in (0.2, 0.8))
    goal = np.stack([np.zeros(n), rng.uniform(0.3, 0.8, n), rng.uniform(0.05, 0.4, n)], -1)
    w2, th = ik.ccd_two_bone(root, w, c, theta, 0.5, 0.4, goal, iterations=40)
    _, end = ik.two_bone_end(root, w2, c, th, 0.5, 0.4)
    assert np.median(np.linalg.norm(end - goal, axis=-1)) < 1e-3
    assert th.min() >= 0.0 and th.max() <= np.radians(155) + 1e-12


def test_contact_runs_and_smoothstep_weights():
    from voice_anim.motion import contacts
    mask = np.zeros(40, bool)
    mask[10:20] = True
    assert contacts.contact_runs(mask) == [(10, 20)]
    w, run = contacts.lock_weights(mask, 5)
    assert (w[10:20] == 1).all() and w[0] == 0 and w[39] == 0
    assert np.all(np.diff(w[4:11]) >= 0) and np.all(np.diff(w[19:26]) <= 0)
    assert (run[10:20] == 0).all()


def test_contacts_found_on_a_walk_and_not_in_flight():
    from voice_anim.motion import contacts
    F = 240
    t = np.arange(F) / 120.0
    foot = np.zeros((F, 1, 3))
    foot[:, 0, 2] = np.where(t < 1.0, 0.0, (t - 1.0) * 1.5)  # stands 1 s, then moves at 1.5 m/s
    c = contacts.detect_contacts(foot, 1 / 120.0, 1.7)
    assert c[10:110, 0].all() and not c[130:, 0].any()


def test_arm_ik_option_pulls_wrists_towards_the_source():
    m = bvh.read_bvh(f"{MOCAP}/cmu/02_05.bvh").subset_frames(slice(0, 400))
    r = rt.retarget(m, options=rt.RetargetOptions(ik_arms=True))
    k = RIG.index("Left_Forearm")
    assert r.euler[:, k, 0].min() >= -1e-9  # elbows still bend one way
    assert np.isfinite(r.world_positions).all()


def test_builtin_library_clips_are_rig_bvhs():
    from voice_anim.motion import library
    idx = library.load_index()
    assert "mocap.cs.cmu.edu" in idx["credit"]
    total = sum(os.path.getsize(os.path.join(library.LIBRARY_DIR, f)) for f in os.listdir(library.LIBRARY_DIR)
                if os.path.isfile(os.path.join(library.LIBRARY_DIR, f)))
    assert total < 2_000_000
    for kw in ("walk", "run", "idle", "turn_left", "turn_right", "jump"):
        info = library.clip_info(kw)
        m = library.load_clip(kw)
        assert m.names == list(JOINT_NAMES) and m.n_frames == info["frames"]
        assert info["source_trial"].startswith("CMU ")
    assert library.clip_info("walk")["stride_length_m"] > 0.5
    assert library.clip_info("turn_left")["turn_deg"] > 45 > -45 > library.clip_info("turn_right")["turn_deg"]


def _re_rest(m, q):
    """Same world motion, but the OFFSET rest pose rotated by q (e.g. lying along X)."""
    lq = m.local_rotations()
    roots = m.parents < 0
    new = rot.qmul(rot.qmul(q[None, None], lq), rot.qconj(q)[None, None])
    new[:, roots] = rot.qmul(lq[:, roots], rot.qconj(q)[None, None])
    offsets = rot.qrot(q[None], m.offsets)
    ends = [None if j.end_site is None else rot.qrot(q, j.end_site) for j in m.joints]
    return bvh.Motion.from_arrays(m.names, m.parents, offsets, new, m.local_positions()[:, 0],
                                  m.frame_time, end_sites=ends)


def test_rest_pose_lying_along_x_gives_the_same_motion():
    m = bvh.normalize(bvh.read_bvh(f"{MOCAP}/cmu/02_01.bvh"))
    lying = _re_rest(m, rot.qfrom_axis_angle(np.array([0.0, 0, 1]), np.radians(-90)))
    assert np.allclose(lying.world_positions(), m.world_positions(), atol=1e-6)
    a = rt.retarget(m, options=rt.RetargetOptions(rest="bind"))
    b = rt.retarget(lying, options=rt.RetargetOptions(rest="bind"))
    assert b.metrics["bone_dir_mean_deg"] < 3.0
    assert np.abs(a.world_positions - b.world_positions).max() < 0.03


def test_a_pose_rest_gives_the_same_motion():
    """Arms resting 40 degrees down (A-pose) instead of the T-pose: same result."""
    m = bvh.normalize(bvh.read_bvh(f"{MOCAP}/cmu/02_01.bvh"))
    lq = m.local_rotations()
    offsets = m.offsets.copy()
    ends = [None if j.end_site is None else j.end_site.copy() for j in m.joints]
    parents = m.parents
    for arm, sign in (("LeftArm", -1.0), ("RightArm", 1.0)):
        k = m.index(arm)
        q = rot.qfrom_axis_angle(np.array([0.0, 0, 1]), sign * np.radians(40))
        desc = [i for i in range(len(parents)) if i != k and k in _ancestors(parents, i)]
        lq[:, k] = rot.qmul(lq[:, k], rot.qconj(q)[None])
        for d in desc:
            lq[:, d] = rot.qmul(rot.qmul(q[None], lq[:, d]), rot.qconj(q)[None])
            offsets[d] = rot.qrot(q, offsets[d])
            if ends[d] is not None:
                ends[d] = rot.qrot(q, ends[d])
    apose = bvh.Motion.from_arrays(m.names, parents, offsets, lq, m.local_positions()[:, 0],
                                   m.frame_time, end_sites=ends)
    assert np.allclose(apose.world_positions(), m.world_positions(), atol=1e-6)
    a = rt.retarget(m, options=rt.RetargetOptions(rest="bind"))
    b = rt.retarget(apose, options=rt.RetargetOptions(rest="bind"))
    assert b.metrics["bone_dir_mean_deg"] < 3.0
    assert np.abs(a.world_positions - b.world_positions).max() < 0.03


def _ancestors(parents, i):
    out = []
    while parents[i] >= 0:
        i = int(parents[i])
        out.append(i)
    return out


def test_joint_limits_hold_as_blender_decomposes_them():
    """Blender's Limit Rotation constraint decomposes with the bone's order and keeps the triple
    with the smaller |angles|; every limited angle must already be inside its range."""
    r = rt.retarget(bvh.read_bvh(f"{MOCAP}/cmu/02_06.bvh"))  # bend over, scoop up: deep flexion
    for j, joint in enumerate(RIG.joints):
        if not joint.limits:
            continue
        e = rot.qto_euler(r.local_quaternions[:, j], joint.rotation_order)
        alt = np.stack([e[:, 0] + np.pi, np.pi - e[:, 1], e[:, 2] + np.pi], -1)
        alt = (alt + np.pi) % (2 * np.pi) - np.pi
        e = np.where((np.abs(alt).sum(-1) < np.abs(e).sum(-1))[:, None], alt, e)
        for k, axis in enumerate(joint.rotation_order):
            if axis in joint.limits:
                lo, hi = np.radians(joint.limits[axis])
                assert e[:, k].min() >= lo - 1e-3 and e[:, k].max() <= hi + 1e-3, (joint.name, axis)


def test_fast_rotation_paths_equal_the_array_functions():
    """The component-major helpers the solver and the IK run on give the values of the array
    functions in rotations.py element for element (the speed work must not change results)."""
    rng = np.random.default_rng(7)
    q = rot.qnormalize(rng.normal(size=(500, 4)))
    p = rot.qnormalize(rng.normal(size=(500, 4)))
    v = rng.normal(size=(500, 3))
    u = rng.normal(size=(500, 3))
    c = lambda a: rot._comps(a)  # noqa: E731
    same = lambda comps, arr: np.array_equal(np.stack(comps, axis=-1), arr)  # noqa: E731
    assert same(rot._qmul(c(q), c(p)), rot.qmul(q, p))
    assert same(rot._qrot(c(q), c(v)), rot.qrot(q, v))
    assert same(rot._qrot_y(c(q), 0.37), rot.qrot(q, np.array([0.0, 0.37, 0.0])))
    assert same(rot._qrot_x(c(q)), rot.qrot(q, np.array([1.0, 0.0, 0.0])))
    assert same(rot._qbetween(c(u), c(v)), rot.qbetween(u, v))
    assert same(rot._qnormalize(c(q * 3.0)), rot.qnormalize(q * 3.0))
    assert same(rot._qmul_axis_x(c(q), v[:, 0]), rot.qmul(q, rot.axis_quat("X", v[:, 0])))
    for order in ("XYZ", "ZXY", "YZX"):
        assert np.array_equal(np.stack(rot.qfrom_euler_components(v, order), axis=-1), rot.qfrom_euler(v, order))
        assert np.array_equal(rot.qto_euler(q, order), rot.matrix_to_euler(rot.qto_matrix(q), order))
        assert np.array_equal(rot.qfrom_euler(v, order), rot.qmul(rot.axis_quat(order[2], v[:, 2]), rot.qmul(
            rot.axis_quat(order[1], v[:, 1]), rot.axis_quat(order[0], v[:, 0]))))
    assert np.array_equal(rot.vnorm(v), np.linalg.norm(v, axis=-1))
    assert np.array_equal(rot.vdot(u, v), np.sum(u * v, axis=-1))
    # wrap_angle == (x + pi) % (2 pi) - pi, seams, signed zeros, nan/inf and far angles included
    two = 2 * np.pi
    seams = [-3 * np.pi, -np.pi, np.pi, -0.0, 0.0, two - np.pi, np.nextafter(3 * np.pi, 0), 3 * np.pi,
             np.nextafter(-two, 0) - np.pi, np.nextafter(two, 0) - np.pi, np.nan, np.inf, 1e10]
    with np.errstate(invalid="ignore"):
        for x in (np.array(seams), np.array(seams[:9]), rng.uniform(-3 * np.pi, 3 * np.pi, (300, 4)),
                  rng.uniform(0, two, 500) - rng.uniform(-np.pi, np.pi, 500), np.float64(0.3), np.array([])):
            got, want = rot.wrap_angle(x), (x + np.pi) % two - np.pi
            assert np.array_equal(got, want, equal_nan=True) and np.array_equal(np.signbit(got), np.signbit(want))
    # cos_sin == (np.cos, np.sin), rows of +-0 skipped
    rows = rng.normal(size=(6, 40))
    rows[1], rows[3], rows[4, ::2], rows[5, 7] = 0.0, -0.0, -0.0, np.nan
    for x in (rows, rows[1], rows[3], rows[0], np.zeros((3, 4, 5)), np.array(0.25), np.array([])):
        for got, want in zip(rot.cos_sin(x), (np.cos(x), np.sin(x)), strict=True):
            assert got.shape == want.shape and np.array_equal(got, want, equal_nan=True)
            assert np.array_equal(np.signbit(got), np.signbit(want))
    # unwrap: columns with and without steps of pi, -0.0, nan, one frame
    ang = rot.unwrap_frames(np.cumsum(rng.normal(scale=0.6, size=(400, 5, 3)), axis=0))
    ang = (ang + np.pi) % (2 * np.pi) - np.pi
    ang[:, 1] = -0.0
    ang[7, 2, 0] = np.nan
    for a in (ang, ang[:, 3], ang[:1], ang[:, 4, 2]):
        out = rot.unwrap_frames(a)
        assert np.array_equal(out, np.unwrap(a, axis=0), equal_nan=True)
        assert np.array_equal(np.signbit(out), np.signbit(np.unwrap(a, axis=0)))


def test_rig_fk_equals_joint_by_joint(walk):
    _, r = walk
    solver = rt._Solver(RIG)
    heads, tails = solver.fk(r.root_translation, r.world_rotations)
    ref = np.empty_like(heads)
    for j, p in enumerate(RIG.parents):
        ref[:, j] = r.root_translation if p < 0 else \
            ref[:, p] + rot.qrot(r.world_rotations[:, p], solver.local_offsets[j])
    ref_tails = ref + rot.qrot(r.world_rotations, np.array([0.0, 1.0, 0.0]) * RIG.lengths[None, :, None])
    assert np.array_equal(heads, ref) and np.array_equal(tails, ref_tails)
    assert np.allclose(heads, r.world_positions, atol=1e-9)


def test_component_ccd_equals_array_ccd(walk):
    """ccd_two_bone with the component clamp == with the array clamp (old interface), to
    rounding: the component clamp leaves a frame inside the limits as it is instead of rebuilding
    the same rotation from its angles."""
    from voice_anim.motion import ik
    _, r = walk
    solver = rt._Solver(RIG)
    kt, ks, kf = (RIG.index(n) for n in ("Left_Thigh", "Left_Shin", "Left_Foot"))
    wq, heads = r.world_rotations, r.world_positions
    parent = wq[:, RIG.parents[kt]]
    pf = solver.parent_frame(kt, parent)
    goal = heads[:, kf] + np.array([0.03, 0.05, -0.02])
    theta = r.euler[:, ks, 0]

    def clamp(w):
        e = rt._project(solver.local_from_world(kt, parent, w), RIG.joints[kt], None, True)
        return solver.world_from_local(kt, parent, rot.qfrom_euler(e, RIG.joints[kt].rotation_order))

    args = (heads[:, kt], wq[:, kt], solver.c[ks], theta, RIG.lengths[kt], RIG.lengths[ks], goal)
    w1, t1 = ik.ccd_two_bone(*args, clamp_upper=clamp)
    w2, t2 = ik.ccd_two_bone(*args, clamp_upper_components=rt._clamp_3dof_components(
        RIG.joints[kt], parent, solver.c[kt], pf))
    same = np.abs(np.sum(w1 * w2, axis=-1))  # q and -q are one rotation
    np.testing.assert_allclose(same, 1.0, atol=1e-12)
    np.testing.assert_allclose(t1, t2, rtol=0, atol=1e-12)
    clamped = rt._clamp_3dof_components(RIG.joints[kt], parent, solver.c[kt], pf)
    inside = rot._comps(wq[:, kt])
    assert all(a is b for a, b in zip(clamped(inside), inside, strict=True))  # nothing clamped: w


def _project_xz_both_solutions(P, joint, v_local):
    """The XZ branch of _project as first written: both exact solutions clamped and compared
    on every frame (the reference for the shortcut that compares them only where needed)."""
    order = joint.rotation_order
    e = rt._project(P, joint, v_local)  # the other components
    pos = {a: order.index(a) for a in order}
    v = v_local / np.maximum(rot.vnorm(v_local, keepdims=True), 1e-12)
    a1 = np.arcsin(np.clip(v[:, 2], -1, 1))
    b1 = np.arctan2(-v[:, 0], v[:, 1])
    best = None
    for a_, b_ in ((a1, b1), (rt._wrap(np.pi - a1), rt._wrap(b1 + np.pi))):
        bc = rt._limit(joint, "Z", b_)
        ac = rt._limit(joint, "X", np.where(bc != b_, rt._best_first_angle(v, "Z", bc), a_))
        err = rot.vdot(rot.qrot(rot.qmul(rot.axis_quat("Z", bc), rot.axis_quat("X", ac)), rt._Y), v)
        if best is None:
            best = (ac, bc, err)
        else:
            better = err > best[2] + 1e-9
            best = (np.where(better, ac, best[0]), np.where(better, bc, best[1]), err)
    e[:, pos["X"]], e[:, pos["Z"]] = best[0], best[1]
    return e


def test_xz_projection_compares_solutions_only_where_needed():
    """Comparing the second solution only where the first was clamped (or v is degenerate)
    gives the angles of comparing both everywhere, on random directions including ones far
    outside the limits, near the poles, and (near-)zero source bones."""
    rng = np.random.default_rng(11)
    N = 4000
    P = rot.qnormalize(rng.normal(size=(N, 4)))
    v = rng.normal(size=(N, 3))
    v[:200] *= 1e-13  # shorter than the 1e-12 the projection normalises by
    v[200:300] = 0.0
    v[300:400] = [0.0, 0.0, 1.0] + 1e-9 * rng.normal(size=(100, 3))
    for name in ("Neck", "Left_Hand", "Right_Foot"):
        joint = RIG.joints[RIG.index(name)]
        assert joint.dof == "XZ"
        # to the last bit with numpy's baseline SIMD; with AVX-512 numpy's arcsin/arctan2 may
        # differ by an ulp between runs of the very same code (SVML or libm by memory layout)
        assert np.allclose(rt._project(P, joint, v), _project_xz_both_solutions(P, joint, v),
                           rtol=0.0, atol=1e-12)


def test_in_place_component_helpers_equal_the_plain_formulas():
    """The in-place component helpers give the plain expressions' values (signs of zero too),
    for arrays, scalars and broadcasting shapes, and leave their inputs alone."""
    rng = np.random.default_rng(4)

    def plain_cross(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    def plain_qmul(a, b):
        aw, ax, ay, az = a
        bw, bx, by, bz = b
        return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)

    def plain_qrot(q, v):
        t = tuple(2.0 * c for c in plain_cross(q[1:], v))
        ut = plain_cross(q[1:], t)
        return tuple(v[k] + q[0] * t[k] + ut[k] for k in range(3))

    def plain_entry(w, x, y, z, r, c):
        v = (x, y, z)
        if r == c:
            a, b = v[(r + 1) % 3], v[(r + 2) % 3]
            return 1 - 2 * (a * a + b * b)
        k = 3 - r - c
        pair = v[r] * v[c] if r < c else v[c] * v[r]
        return 2 * (pair - w * v[k]) if (c - r) % 3 == 1 else 2 * (pair + w * v[k])

    def same(a, b):
        a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
        return all(np.shape(x) == np.shape(y) and np.array_equal(x, y) and
                   np.array_equal(np.signbit(x), np.signbit(y)) for x, y in zip(a, b, strict=False))

    def comps(shape, n):
        return tuple(np.float64(rng.normal()) if not shape else rng.normal(size=shape) for _ in range(n))

    shapes = [(), (6,), (3, 5), (3, 1)]
    for sa in shapes:
        for sb in shapes:
            try:
                np.broadcast_shapes(sa, sb)
            except ValueError:
                continue
            a, b = comps(sa, 4), comps(sb, 4)
            if sa:
                a[1][::2] = -0.0  # signs of zero must come through
            keep = [np.copy(x) for x in a + b]
            c, s = np.cos(b[0]), np.sin(b[0])
            assert same(rot._qmul(a, b), plain_qmul(a, b))
            assert same(rot._cross(a[1:], b[1:]), plain_cross(a[1:], b[1:]))
            assert same(rot._vdot(a, b), ((a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]) + a[3] * b[3])
            assert same(rot._vdot(a[1:], b[1:]), (a[1] * b[1] + a[2] * b[2]) + a[3] * b[3])
            assert same(rot._qrot(a, b[1:]), plain_qrot(a, b[1:]))
            w, x, y, z = a
            assert same(rot._qmul_axis_x(a, None, (c, s)), (w * c - x * s, x * c + w * s, y * c + z * s, z * c - y * s))
            t0, t2 = 2.0 * -(z * b[0]), 2.0 * (x * b[0])
            assert same(rot._qrot_y(a, b[0]), (w * t0 + y * t2, b[0] + (z * t0 - x * t2), w * t2 - y * t0))
            t1, t2 = 2.0 * z, 2.0 * -y
            assert same(rot._qrot_x(a), (1.0 + (y * t2 - z * t1), w * t1 - x * t2, w * t2 + x * t1))
            for r in range(3):
                for col in range(3):
                    assert same(rot._qmatrix_entry(*a, r, col), plain_entry(*a, r, col))
            assert all(same(x, k) for x, k in zip(a + b, keep, strict=False))


def _excess_steps(m, res):
    """Per frame step and rig bone: how much further the rig bone turns than the source bone
    (degrees); a frame that jumps shows as a large excess."""
    src = rt.source_skeleton(mapping.apply_derived(bvh.normalize(m), res.mapping), res.mapping,
                                   rest=res.rest_used)

    def steps(d):
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], -1), -1, 1)))

    return steps(res.tails - res.world_positions) - steps(src.directions)


@pytest.mark.parametrize("part", ["turns", "knees"])
def test_no_frame_jumps_on_a_long_mixed_take(part):
    """A long mixed take (six library clips one after another), with ``turns``: four spins about
    the vertical and a somersault (the facing through +-180 deg, the hips through +-90 deg pitch,
    both Euler singularities); with ``knees``: both knees bent 15 deg backwards
    (hyperextension, which the knee hinge stops at straight). No rig bone turns more than 15 deg
    per frame further than its source bone (the foot lock's blends add up to about 11 deg at
    the ends of short contacts; a flip shows as 40-180 deg)."""
    clip = sk.outlier_clip(turns=part == "turns", knees=part == "knees", beyond_limits=False)
    m = sk.load(sk.humanoid(3), clip)
    res = rt.retarget(m)
    excess = _excess_steps(m, res)
    assert excess.max() < 15.0, np.unravel_index(np.argmax(excess), excess.shape)
    assert res.metrics["bone_dir_p95_deg"] <= 10.0


@pytest.mark.xfail(strict=True, reason="known outlier: an upper arm twisted a full turn about its "
                   "own axis jumps ~47 deg in a frame where the Limit Rotation clamp (Blender's, "
                   "which the solve copies so Blender shows the computed pose) switches between the "
                   "two Euler triples of the shoulder; see docs/retargeting.md")
def test_no_frame_jumps_with_an_arm_twisted_beyond_its_limits():
    clip = sk.outlier_clip(turns=False, knees=False, beyond_limits=True)
    m = sk.load(sk.humanoid(3), clip)
    excess = _excess_steps(m, rt.retarget(m))
    assert excess.max() < 15.0, np.unravel_index(np.argmax(excess), excess.shape)


def test_leg_ik_keeps_the_source_leg_where_the_thigh_limits_defeat_it():
    """On this dance the right thigh's limit clamp turned the CCD's thigh far away at frame 1244
    (shin 98 deg off the source) while the foot got no closer to its goal: such frames keep the
    source's leg."""
    m = bvh.read_bvh(f"{MOCAP}/bandai_namco/dataset-1_dance-short_normal_001.bvh")
    worst = rt.retarget(m).metrics["bone_dir_worst_by_joint"]
    assert worst["Right_Shin"]["deg"] < 30.0 and worst["Right_Thigh"]["deg"] < 30.0, worst
