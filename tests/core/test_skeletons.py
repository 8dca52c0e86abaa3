"""Synthetic skeletons built from the rig (tests/support/skeletons.py): every humanoid shape maps
and retargets satisfactorily, non-humanoids are refused with the reason, SMPL .npz is read."""
import numpy as np
import pytest

from tests.support import skeletons as sk
from voice_anim.errors import MappingError
from voice_anim.motion import bvh, mapping, smpl
from voice_anim.motion import retarget as rt
from voice_anim.motion import rotations as rot


@pytest.fixture(scope="module")
def clip():
    return sk.rig_clip("dance", 160)


HUMANOIDS = {
    "rigify": lambda: sk.rigify(), "rigify_legs_under_spine": lambda: sk.rigify("spine"),
    "spine1": lambda: sk.humanoid(1), "spine2": lambda: sk.humanoid(2), "spine5": lambda: sk.humanoid(5),
    "no_neck": lambda: sk.humanoid(3, neck=False), "no_neck_spine1": lambda: sk.humanoid(1, neck=False),
    "legs_under_spine": lambda: sk.humanoid(3, legs_under="spine"),
    "legs_under_pelvis_child": lambda: sk.humanoid(3, legs_under="pelvis_child"),
    "twist_and_helpers": lambda: sk.humanoid(3, twist=True, helpers=True),
    "h36m17": sk.h36m, "smpl24": lambda: sk.smpl(24), "smpl22": lambda: sk.smpl(22),
    "smpl_short_names": lambda: sk.smpl(24, True), "mediapipe": sk.mediapipe,
    "no_hands": lambda: sk.humanoid(3, hands=False),
}


@pytest.mark.parametrize("kind", sorted(HUMANOIDS))
def test_synthetic_humanoid_maps_and_retargets(kind, clip):
    res = rt.retarget(sk.load(HUMANOIDS[kind](), clip))
    assert res.metrics["satisfactory"], (kind, res.mapping.joints, res.metrics["bone_dir_worst_by_joint"])


@pytest.mark.parametrize("kind", ["rigify", "spine2", "no_neck", "twist_and_helpers", "h36m17", "smpl24", "mediapipe"])
def test_synthetic_humanoid_without_names(kind, clip):
    res = rt.retarget(sk.load(sk.renamed(HUMANOIDS[kind]()), clip))
    assert res.mapping.method == "topology"
    assert res.metrics["satisfactory"], (kind, res.mapping.joints)


@pytest.mark.parametrize("named", [True, False])
def test_mediapipe_head_is_the_landmark_centre_not_a_landmark(clip, named):
    """Face landmarks (nose, eyes, ears) hang from the head centre: the head maps to that centre
    (not to the highest landmark, an eye), and the rig's neck points from the neck to it."""
    layout = sk.mediapipe() if named else sk.renamed(sk.mediapipe())
    m = sk.load(layout, clip)
    res = rt.retarget(m)
    names = {j.name: k for k, j in enumerate(layout)}
    head = layout[names["head_center"] if named else 3].name
    assert res.mapping.joints["Head_comp"] == head, res.mapping.joints
    # no neck joint between the shoulders' centre and the head: one is derived on that segment
    neck = res.mapping.joints["Neck"]
    assert res.mapping.derived[neck][:2] == [layout[2].name, head]
    mn = bvh.normalize(m)
    wp = mn.world_positions()
    marks = [mn.index(layout[k].name) for k, j in enumerate(sk.mediapipe()) if j.name in sk.FACE_LANDMARKS]
    centre = wp[:, marks].mean(axis=1)
    want = centre - wp[:, mn.index(layout[2].name)]
    k = rt.RIG.index("Neck")
    got = res.tails[:, k] - res.world_positions[:, k]
    cos = np.sum(want * got, -1) / (np.linalg.norm(want, axis=-1) * np.linalg.norm(got, axis=-1))
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0
    assert res.metrics["satisfactory"], res.metrics["bone_dir_worst_by_joint"]


def test_units_and_z_up_files(clip):
    res = rt.retarget(sk.load(sk.smpl(24), clip, scale=100.0, up="Z"))
    assert res.metrics["satisfactory"]


def test_no_neck_is_derived_by_splitting(clip):
    res = rt.retarget(sk.load(sk.humanoid(3, neck=False), clip))
    assert res.mapping.derived and res.mapping.joints["Neck"] in res.mapping.derived
    back = mapping.Mapping.from_json(res.mapping.to_json())
    assert back.derived == res.mapping.derived


@pytest.mark.parametrize("tail", [True, False])
def test_quadruped_is_refused_with_the_reason(tail):
    m = sk.load(sk.quadruped_named(tail), sk.walking_still_clip())
    with pytest.raises(MappingError) as ei:
        rt.retarget(m)
    msg = str(ei.value)
    assert "humanoid" in msg and "spine" in msg and "four limbs" in msg
    assert ("tail" in msg) == tail


def test_quadruped_without_names_is_refused():
    with pytest.raises(MappingError, match="humanoid"):
        rt.retarget(sk.load(sk.quadruped(), sk.walking_still_clip()))


def test_a_mapping_file_still_forces_a_quadruped():
    m = sk.load(sk.quadruped_named(), sk.walking_still_clip())
    forced = mapping.synonym_map(bvh.normalize(m))
    res = rt.retarget(m, mapping.Mapping("user", forced, {}, "file"))
    assert res.n_frames == m.n_frames


def _npz(tmp_path, clip, n_values=72, framerate=60.0):
    """An AMASS-style .npz of the SMPL layout performing the clip (Y-up world)."""
    m = sk.layout_motion(sk.smpl(24), clip)
    q = m.local_rotations()
    order = [m.index(n) for n in smpl.SMPL_NAMES]
    q = rot.qcontinuous(q[:, order], axis=0)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    angle = 2 * np.arccos(np.clip(q[..., 0], -1, 1))
    s = np.sin(angle / 2)
    aa = q[..., 1:] / np.where(s < 1e-9, 1.0, s)[..., None] * angle[..., None]
    poses = np.zeros((q.shape[0], n_values))
    poses[:, :min(72, n_values)] = aa.reshape(q.shape[0], -1)[:, :min(72, n_values)]
    trans = m.local_positions()[:, 0] - smpl.SMPL_TEMPLATE[0]
    path = tmp_path / "clip_poses.npz"
    np.savez(path, poses=poses, trans=trans, betas=np.zeros(16), mocap_framerate=framerate)
    return str(path)


@pytest.mark.parametrize("n_values", [72, 156])
def test_smpl_npz_reads_and_retargets(tmp_path, clip, n_values):
    path = _npz(tmp_path, clip, n_values)
    m = smpl.read_npz(path)
    assert m.n_frames == clip[0].shape[0] and abs(m.fps - 60.0) < 1e-9
    assert len(m.joints) == (24 if n_values == 72 else 22)
    res = rt.retarget(m)
    assert res.mapping.preset == "smpl"
    assert res.metrics["satisfactory"], res.metrics["bone_dir_worst_by_joint"]


def test_smpl_npz_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, trans=np.zeros((3, 3)))
    with pytest.raises(smpl.NpzError, match="bad.npz.*poses"):
        smpl.read_npz(str(bad))


def test_cli_collects_npz(tmp_path, clip):
    from voice_anim.cli import retarget as cli
    path = _npz(tmp_path, clip)
    files, problems = cli.collect_inputs([str(tmp_path)])
    assert files == [path] and not problems
    res, _s = cli.retarget_file(path)
    assert res.metrics["satisfactory"]
