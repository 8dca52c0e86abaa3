"""BVH reader/writer/normalize on real corpus files and hand-written edge cases."""
import sys

import numpy as np
import pytest

from devtools import paths
from voice_anim.errors import BVHError
from voice_anim.motion import bvh, bvh_writer
from voice_anim.motion import rotations as rot

MOCAP = str(paths.MOCAP)

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: .0083333
0 90 0 90 0 0 0 10 0 0 0 0
1 90 0 0 0 0 0 10 0 0 0 0
2 90 0 0 0 0 0 10 0 .5 0 0
"""


def test_core_imports_without_bpy():
    import subprocess
    code = ("import sys; sys.modules['bpy'] = None\n"
            "import voice_anim.motion.bvh, voice_anim.motion.retarget, voice_anim.motion.mapping, "
            "voice_anim.motion.metrics, voice_anim.cli.retarget, voice_anim.motion.ik, voice_anim.motion.contacts")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=paths.ROOT)


def test_small_text_crlf_tabs_leading_dot():
    m = bvh.read_bvh(SMALL.replace("\n", "\r\n"))
    assert m.names == ["Hips", "Chest"]
    assert m.n_frames == 3 and abs(m.frame_time - 0.0083333) < 1e-12
    assert m.joints[1].end_site is not None and m.joints[1].end_site[1] == 5
    wp = m.world_positions()
    # frame 0: root rotated 90 deg about Z, chest offset (0,10,0) -> (-10, 0, 0) from root
    assert np.allclose(wp[0, 1], [-10, 90, 0], atol=1e-9)
    # position channels on a non-root joint carry the full local translation
    assert np.allclose(m.local_positions()[2, 1], [0, 10, 0])


def test_frame_count_mismatch_warns():
    text = SMALL.replace("Frames: 3", "Frames: 5")
    m = bvh.read_bvh(text)
    assert m.n_frames == 3
    assert any("declares 5 frames" in w for w in m.warnings)


def test_truncated_last_frame_is_dropped_with_warning():
    text = SMALL.rstrip("\n")[:-6] + "\n"
    m = bvh.read_bvh(text)
    assert m.n_frames == 2
    assert any("truncated" in w for w in m.warnings)


@pytest.mark.parametrize("bad, line", [
    (SMALL.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"), 8),
    (SMALL.replace("CHANNELS 6 Xposition Yposition Zposition Xrotation",
                   "CHANNELS 6 Xposition Yposition Zposition Wrotation"), 9),
    (SMALL.replace("1 90 0 0", "1 9x0 0 0"), 20),
    (SMALL.replace("\t}\n}\nMOTION", "\t}\nMOTION"), 15),
])
def test_malformed_raises_with_line(bad, line):
    with pytest.raises(BVHError) as ei:
        bvh.read_bvh(bad, path="bad.bvh")
    assert ei.value.line == line, str(ei.value)
    assert "bad.bvh" in str(ei.value)


def test_not_a_bvh():
    with pytest.raises(BVHError):
        bvh.read_bvh("hello world\n")
    with pytest.raises(BVHError):
        bvh.read_bvh("/nonexistent/file.bvh")


@pytest.mark.parametrize("rel, units, height", [
    ("cmu/02_01.bvh", "cmu", (1.2, 1.9)),
    ("cmu_3dsmax_friendly/scaled_131_01.bvh", "m", (1.1, 1.9)),
    ("mixamo/Joe_Walk-In-Circle.bvh", "cm", (1.4, 2.1)),
    ("bandai_namco/dataset-1_walk_normal_001.bvh", "cm", (1.2, 1.9)),
    ("makehuman_mocapnet/gesture_leftkick.bvh", "cm", (1.3, 2.0)),
])
def test_real_files_normalize(rel, units, height):
    m = bvh.read_bvh(f"{MOCAP}/{rel}")
    n = bvh.normalize(m)
    assert n.meta["source_units"] == units and n.meta["up"] == "Y"
    wp = n.world_positions()
    h = np.ptp(wp[n.n_frames // 2, :, 1])
    assert height[0] < h < height[1]


def test_z_up_is_converted():
    m = bvh.normalize(bvh.read_bvh(f"{MOCAP}/cmu/02_01.bvh"))
    # rotate the whole clip so it is Z-up, then normalize back
    to_z = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # y -> z
    q = rot.qfrom_matrix(to_z)
    lq = m.local_rotations()
    lq[:, 0] = rot.qmul(q, lq[:, 0])
    rootpos = m.local_positions()[:, 0] @ to_z.T
    zup = bvh.Motion.from_arrays(m.names, m.parents, m.offsets, lq, rootpos, m.frame_time)
    back = bvh.normalize(zup, units="m")
    assert back.meta["up"] == "Z"
    assert np.allclose(back.world_positions(), m.world_positions(), atol=1e-6)


def test_write_read_round_trip(tmp_path):
    m = bvh.read_bvh(f"{MOCAP}/bandai_namco/dataset-1_run_normal_001.bvh")
    out = tmp_path / "rt.bvh"
    bvh.write_bvh(out, m)
    m2 = bvh.read_bvh(str(out))
    assert m2.names == m.names
    assert np.allclose(m2.world_positions(), m.world_positions(), atol=1e-3)
    assert not list(tmp_path.glob(".tmp-*"))


def test_from_arrays_round_trip():
    m = bvh.read_bvh(f"{MOCAP}/cmu/09_01.bvh")
    lq = m.local_rotations()
    re = bvh.Motion.from_arrays(m.names, m.parents, m.offsets, lq, m.local_positions()[:, 0],
                                m.frame_time)
    assert np.allclose(re.world_positions(), m.world_positions(), atol=1e-6)


def test_motion_from_pose_arrays_matches_the_clip():
    """Feed a clip the way an armature stores it (bone rest frames + bone-local pose) and get
    the same world motion back."""
    m = bvh.read_bvh(f"{MOCAP}/cmu/09_01.bvh")
    rng = np.random.default_rng(5)
    J = len(m.names)
    rest_q = rot.qnormalize(rng.normal(size=(J, 4)))  # arbitrary bone rolls/orientations
    lq = m.local_rotations()
    pose = rot.qmul(rot.qmul(rot.qconj(rest_q)[None], lq), rest_q[None])
    heads = m.rest_positions()
    loc = np.zeros((m.n_frames, J, 3))
    loc[:, 0] = rot.qrot(rot.qconj(rest_q[0]), m.local_positions()[:, 0] - m.offsets[0])
    back = bvh.motion_from_pose_arrays(m.names, m.parents, heads, rot.qto_matrix(rest_q), pose,
                                       m.frame_time, locations=loc)
    assert np.allclose(back.world_positions(), m.world_positions(), atol=1e-6)


def test_source_fk_equals_joint_by_joint():
    """World transforms (batched by depth, component-major) == the plain per-joint FK."""
    m = bvh.read_bvh(f"{MOCAP}/cmu/05_06.bvh")
    wq, wp = m.world_transforms()
    lq, lp = m.local_rotations(), m.local_positions()
    rq, rp = np.empty_like(lq), np.empty_like(lp)
    for i, p in enumerate(m.parents):
        if p < 0:
            rq[:, i], rp[:, i] = lq[:, i], lp[:, i]
        else:
            rq[:, i] = rot.qmul(rq[:, p], lq[:, i])
            rp[:, i] = rp[:, p] + rot.qrot(rq[:, p], lp[:, i])
    assert np.array_equal(wq, rq) and np.array_equal(wp, rp)


def test_frame_parsing_fast_paths_agree_with_python_floats():
    """The C readers (np.loadtxt rows, np.fromstring block) give Python float() values, and
    anything irregular falls through to the exact path and its error messages."""
    text = open(f"{MOCAP}/cmu/09_03.bvh").read()
    m = bvh.read_bvh(text)
    rows = text[text.index("Frame Time"):].splitlines()[1:]
    exact = np.array([[float(t) for t in ln.split()] for ln in rows if ln.strip()])
    assert np.array_equal(m.channel_data, exact)
    assert np.array_equal(bvh._fast_floats("\n".join(rows)).reshape(exact.shape), exact)
    assert bvh._fast_table(["1 2 #3"], 3) is None and bvh._fast_floats("1 2 #3") is None
    assert bvh._fast_table(["1 2", "3 4 5 6"], 3) is None
    head = text[:text.index("Frame Time")] + "Frame Time: 0.0083333\n"
    n = m.channel_data.shape[1]
    with pytest.raises(bvh.BVHError, match="not a number"):
        bvh.read_bvh(head + " ".join(["0"] * (n - 1)) + " #1\n")


def test_decimal_table_gives_python_float_values_or_declines():
    """The vectorized fixed-point reader equals float() bit for bit (-0.0 included) on random
    rows of every token shape it takes, and declines (None) whatever it does not take, so the
    caller reads those with numpy's reader and the exact path."""
    import random

    rng = random.Random(7)

    def token():
        ip = "".join(rng.choice("0123456789") for _ in range(rng.randint(0, 7)))
        fp = "".join(rng.choice("0123456789") for _ in range(rng.randint(0, 7)))
        t = rng.choice(["", "", "-", "+"]) + rng.choice([ip + "." + fp, ip, "." + fp, ip + "."])
        return t if any(ch.isdigit() for ch in t) else t + "7"

    for _ in range(400):
        n_ch, rows = rng.randint(1, 9), rng.randint(1, 12)
        lines = [[token() for _ in range(n_ch)] for _ in range(rows)]
        eol = rng.choice(["\n", "\r\n"])
        text = eol.join(" ".join(r) for r in lines) + rng.choice([eol, ""])
        got = bvh._decimal_table(text.encode(), n_ch)
        want = np.array([[float(t) for t in r] for r in lines])
        assert got is not None and got.tobytes() == want.tobytes(), repr(text)
    text = open(f"{MOCAP}/cmu/09_03.bvh", "rb").read()
    data = text[text.index(b"Frame Time"):].split(b"\n", 1)[1]
    m = bvh.read_bvh(f"{MOCAP}/cmu/09_03.bvh")
    assert bvh._decimal_table(data, m.channel_data.shape[1]).tobytes() == m.channel_data.tobytes()
    for bad in (b"1 2\n3\n", b"1  2\n", b"1 2 \n3 4\n", b"1 \r\n2\n", b"1 2\n 3 4\n", b"1 2\n\n3 4\n", b"1e3 2\n",
                b"1.2.3 4\n", b"--1 2\n", b"1-2 3\n", b". 1\n", b"- 1\n", b"1 2\r3 4\n",
                b"1234567890123456 1\n"):
        assert bvh._decimal_table(bad, 2) is None, bad


def _printf_rows(data):
    """What the writer must produce: every cell through Python's ``"%.6g"`` after rounding to 6
    decimals, cells joined by spaces, one row per line (np.savetxt's text)."""
    data = np.round(np.asarray(data, float), 6) + 0.0
    data = data if data.ndim == 2 else data[:, None]  # savetxt writes a 1-D array as a column
    return "".join(" ".join("%.6g" % v for v in row) + "\n" for row in data)


def test_numpy_row_formatting_is_printf_text():
    """The numpy-built %.6g cells are byte for byte Python's, on the values that are hard to get
    right: decimal ties (rounded on the binary value, exact halves to even), carries into a new
    digit, the fixed/exponent boundaries, tiny values, nan/inf and huge values (left to Python)."""
    rng = np.random.default_rng(3)
    edge = [0.0, 1e-4, 9.99995e-5, 1e-5, 5e-7, 1e-7, 0.5, 1.5, 2.5, 1.234565, 12.34565, 123.4565,
            1234.565, 12345.65, 123456.5, 123457.5, 999999.4, 999999.5, 999999.6, 1e6, 99999.95,
            9.999995, 0.9999995, 100000.0, 0.000123, 0.00012345, 7.9999995, 0.0000995,
            np.nan, np.inf, 1e300]
    blocks = [np.array(edge + [-v for v in edge]).reshape(-1, 2),
              rng.uniform(-200, 200, (300, 51)),
              10 ** rng.uniform(-8, 8, (300, 9)) * rng.choice([-1, 1], (300, 9)),
              np.array([[0.0]]), np.array([1.5, -2.5, 3.25]),
              # no integer part of 1000 or more (the narrower cells): tiny values, nan, inf
              rng.uniform(-999, 999, (200, 9)), np.array([[np.nan, 1e-5, -6.9e-05, 7e-06, -0.5, 0.0]]),
              (rng.integers(1, 100, 400) / 1e6 * rng.choice([-1, 1], 400)).reshape(-1, 8),
              np.array([[np.inf, 0.1, -999.9994]])]
    for scale in (1e6, 1e5, 1e4, 1e3, 1e2, 10.0, 1.0):
        ties = rng.integers(-10 ** 7, 10 ** 7, 4000) * 10 + 5  # ...5 at every digit position
        blocks += [(ties / scale).reshape(-1, 8), (rng.integers(-10 ** 9, 10 ** 9, 4000) / scale).reshape(-1, 8)]
    for block in blocks:
        assert bvh_writer._format_rows(block) == _printf_rows(block)
    # another precision takes the Python path, same text as savetxt's
    assert bvh_writer._format_rows(np.array([[1.2341, -0.5]]), 3) == "1.23 -0.5\n"


def test_written_file_is_printf_text(tmp_path):
    """A retargeted-size clip written to disk: the frame lines are exactly the %.6g text."""
    m = bvh.read_bvh(f"{MOCAP}/cmu/09_01.bvh")
    out = bvh.write_bvh(tmp_path / "o.bvh", m)
    text = open(out).read()
    assert text[text.index("Frame Time"):].split("\n", 1)[1] == _printf_rows(m.channel_data)
