"""The CLI verbs over their argument space (hypothesis) and under a memory limit on inflated
inputs: every run ends with an exit code of 0, 1, 2 or 130 and one-line messages, never a
traceback, within a time budget."""
import resource
import shutil
import subprocess
import sys
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from devtools.paths import MOCAP, ROOT
from voice_anim.cli import retarget

BVH = MOCAP / "cmu" / "09_01.bvh"
WAV = ROOT / "demo" / "voice" / "07_run.wav"
FAST = settings(max_examples=25, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
FPS = st.sampled_from(["nan", "inf", "-1", "0", "1e6", "1e-9", "30", "x", "1e400"])


@FAST
@given(fps=st.one_of(st.none(), FPS), jobs=st.sampled_from(["0", "1", "-3", "1000"]),
       force=st.booleans(), mapping=st.sampled_from(["auto", "cmu", "nonsense", "{bad json"]),
       report=st.sampled_from([None, "dir", "r.json"]), case_twin=st.booleans())
def test_retarget_argument_space(tmp_path_factory, capsys, fps, jobs, force, mapping, report,
                                 case_twin):
    d = tmp_path_factory.mktemp("rt")
    (d / "in").mkdir()
    shutil.copy(BVH, d / "in" / "x.bvh")
    if case_twin:
        shutil.copy(BVH, d / "in" / "x.BVH")
    argv = ["--quiet", "--out", str(d / "out"), "--jobs", jobs, "--mapping", mapping]
    argv += ["--fps", fps] if fps else []
    argv += ["--force"] if force else []
    argv += ["--report", str(d if report == "dir" else d / "r.json")] if report else []
    t0 = time.perf_counter()
    try:
        code = retarget.main(argv + [str(d / "in")])
    except SystemExit as exc:  # argparse: a bad number
        code = exc.code
    err = capsys.readouterr().err
    assert code in (0, 1, 2) and "Traceback" not in err
    assert time.perf_counter() - t0 < 60
    assert not list(d.rglob("*.tmp*"))
    outs = sorted(p.name for p in (d / "out").glob("*.bvh")) if (d / "out").exists() else []
    if code == 0:
        assert len(outs) == (2 if case_twin else 1)  # nothing lost to a case-only clash


def _limited(mb: int):
    def pre():
        resource.setrlimit(resource.RLIMIT_AS, (mb << 20, mb << 20))
    return pre


def _run(args, mb=1500, timeout=120):
    p = subprocess.run([sys.executable, "-m", "voice_anim", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=timeout, preexec_fn=_limited(mb))
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    return p


def test_clis_under_memory_limit_on_inflated_inputs(tmp_path):
    text = BVH.read_text()
    head, _, rest = text.partition("MOTION")
    (tmp_path / "frames.bvh").write_text(head + "MOTION\nFrames: 999999999999\nFrame Time: 1e-300\n"
                                         + rest.split("\n", 3)[3])
    (tmp_path / "fps.bvh").write_text(text)
    data = bytearray(WAV.read_bytes())
    data[24:28] = (0).to_bytes(4, "little")               # sample rate 0
    (tmp_path / "rate0.wav").write_bytes(bytes(data))
    data = bytearray(WAV.read_bytes())
    data[40:44] = (0xFFFFFFF0).to_bytes(4, "little")       # data size inflated to 4 GB
    (tmp_path / "big.wav").write_bytes(bytes(data))
    (tmp_path / "odd.wav").write_bytes(WAV.read_bytes()[:-333])
    p = _run(["retarget", "--quiet", "--out", str(tmp_path / "o"), str(tmp_path / "frames.bvh")])
    assert p.returncode == 1 and "Frames" in p.stderr
    p = _run(["retarget", "--quiet", "--fps", "1e6", "--out", str(tmp_path / "o"),
              str(tmp_path / "fps.bvh")])
    assert p.returncode == 2 and "limit" in p.stderr
    p = _run(["recognize", str(tmp_path), str(tmp_path / "rate0.wav"), str(tmp_path / "big.wav"),
              str(tmp_path / "odd.wav"), str(WAV)])
    assert p.returncode == 1
    assert p.stdout.count("\n") >= 2  # the readable files were still recognized


def test_retarget_sigterm_stops_cleanly(tmp_path):
    (tmp_path / "in").mkdir()
    for i in range(30):
        shutil.copy(BVH, tmp_path / "in" / f"c{i:02d}.bvh")
    rep = tmp_path / "r.json"
    p = subprocess.Popen([sys.executable, "-m", "voice_anim", "retarget", "--quiet", "--out",
                          str(tmp_path / "o"), "--report", str(rep), str(tmp_path / "in")],
                         cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list((tmp_path / "o").glob("*.bvh")):
        time.sleep(0.05)
    p.terminate()
    err = p.communicate(timeout=60)[1]
    assert p.returncode in (130, 0), err
    if p.returncode == 130:
        assert "interrupted after" in err and rep.exists()
    assert "Traceback" not in err and not list(tmp_path.rglob("*.tmp*"))
