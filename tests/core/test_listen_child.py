"""The recognizer in its own process: ``python -m voice_anim listen`` and ChildListener.

* the child hears a WAV (espeak-ng) and writes ready / result / end JSON lines;
* ChildListener turns them into Recognitions on a queue, takes new names at run time;
* a child killed mid-utterance is reported, reaped (no zombie) and restarted;
* a child that cannot start (bad interpreter, bad arguments) gives a clear status and backs off;
* a missing vosk model folder is a fatal error event: clear message, no restart;
* closed stdin and SIGTERM end the child within a second; nothing is left after stop.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from devtools import audio
from devtools.paths import ROOT
from voice_anim.errors import SpeechError
from voice_anim.voice.child import ChildListener, child_args, child_command

PS = {"engine": "pocketsphinx", "lang": "en"}

pytestmark = pytest.mark.skipif(not audio.have_espeak(), reason="espeak-ng is not installed")


# -- helpers ---------------------------------------------------------------------------------

def speech_wav(tmp_path: Path, text: str, lead: float = 1.0, repeat: int = 1) -> Path:
    """``text`` said ``repeat`` times (espeak-ng), after ``lead`` s of room noise."""
    utt = audio.synth(text, "en-us", 165, pad=(0.3, 1.0))
    x, rate = audio.read_wav(utt.path)
    noise = np.random.default_rng(3).normal(0, 20, int(lead * rate))
    out = tmp_path / f"{text.replace(' ', '_')}_{repeat}.wav"
    audio.write_wav(out, np.concatenate([noise] + [x] * repeat))
    return out


def quiet_wav(tmp_path: Path, seconds: float = 30.0) -> Path:
    out = tmp_path / "quiet.wav"
    audio.write_wav(out, np.random.default_rng(0).normal(0, 30, int(seconds * 16000)))
    return out


def spawn(args: list[str]) -> subprocess.Popen:
    argv, env, cwd = child_command(args)
    return subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, cwd=cwd, text=True)


def read_until(proc: subprocess.Popen, kind: str, timeout: float = 30.0) -> list[dict]:
    """Events up to and including the first ``kind`` (fails on timeout)."""
    events, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        events.append(json.loads(line))
        if events[-1]["event"] == kind:
            return events
    pytest.fail(f"no {kind!r} event; got {events}; stderr {proc.stderr.read()[-500:]}")


def state(pid: int) -> str | None:
    """The /proc state letter of ``pid`` ('Z' = zombie), None when it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[0]


def my_children() -> list[tuple[int, str]]:
    """(pid, state) of every process whose parent is this one (a /proc scan, no psutil)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == os.getpid():
                out.append((int(entry.name), fields[0]))
    return out


def wait_for(predicate, timeout: float = 30.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def drain(listener: ChildListener) -> list:
    out = []
    while not listener.results.empty():
        out.append(listener.results.get())
    return out


@pytest.fixture
def stopped():
    """Listeners to stop at the end of the test, whatever happened."""
    listeners: list[ChildListener] = []
    yield listeners
    for listener in listeners:
        listener.stop()
        listener.join(5)


# -- the child -------------------------------------------------------------------------------

def test_child_hears_a_wav_and_writes_the_result_line(tmp_path):
    proc = spawn(child_args(PS, wav=speech_wav(tmp_path, "turn left")))
    try:
        events = read_until(proc, "end", timeout=60)
    finally:
        proc.stdin.close()
        code = proc.wait(10)
    kinds = [e["event"] for e in events]
    assert kinds[0] == "ready" and kinds[-1] == "end" and code == 0, events
    ready = events[0]
    assert ready["engine"] == "pocketsphinx" and ready["pid"] == proc.pid
    results = [e for e in events if e["event"] == "result"]
    assert results and results[0]["command"] == {"action": "turn", "direction": "left"}
    assert results[0]["text"] == "turn left"
    assert {"confidence", "seconds", "start", "end", "reason", "wall_time"} <= set(results[0])
    assert events[-1]["reason"] == "eof"
    assert any(e["event"] == "level" for e in events)


def test_closed_stdin_ends_the_child_promptly(tmp_path):
    # promptly = well before proc.wait's 5 s; the margin is for a loaded machine, not a speed goal
    proc = spawn(child_args(PS, wav=quiet_wav(tmp_path), realtime=True))
    read_until(proc, "ready")
    t0 = time.monotonic()
    proc.stdin.close()
    code = proc.wait(5)
    took = time.monotonic() - t0
    assert took < 3.0 and code == 0, took
    assert json.loads(proc.stdout.read().splitlines()[-1]) == {"event": "end",
                                                               "reason": "stdin closed"}


def test_sigterm_ends_the_child(tmp_path):
    proc = spawn(child_args(PS, wav=quiet_wav(tmp_path), realtime=True))
    read_until(proc, "ready")
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(5) == 0 and time.monotonic() - t0 < 3.0
    proc.stdin.close()


def test_missing_vosk_model_is_a_fatal_error_event(tmp_path, stopped):
    missing = tmp_path / "no_such_model"
    proc = spawn(child_args({"engine": "vosk", "lang": "en", "model_dir": str(missing)},
                            wav=quiet_wav(tmp_path)))
    events = read_until(proc, "error")
    proc.stdin.close()
    assert proc.wait(10) == 2
    assert events[-1]["fatal"] is True and str(missing) in events[-1]["message"]
    # the parent: a clear error, and no restart (it would fail the same way)
    listener = ChildListener(child_args({"engine": "vosk", "model_dir": str(missing)},
                                        wav=quiet_wav(tmp_path)), backoff=(0.1,))
    stopped.append(listener)
    listener.start()
    with pytest.raises(SpeechError, match="vosk model folder .*no_such_model.* does not exist"):
        listener.wait_ready(30)
    assert wait_for(lambda: not listener.listening, 5)
    assert listener.restarts == 0 and "no_such_model" in listener.error


# -- the parent side ---------------------------------------------------------------------------

def test_child_listener_queues_recognitions_and_takes_names_at_run_time(tmp_path, stopped):
    wav = speech_wav(tmp_path, "go to the crate", lead=2.0)
    listener = ChildListener(child_args(PS, wav=wav, realtime=True))
    stopped.append(listener)
    listener.start()
    listener.wait_ready(30)
    listener.set_names(["Crate"])  # a control line on the child's stdin, before the speech
    assert wait_for(lambda: not listener.listening, 30)
    results = drain(listener)
    assert [r.command for r in results if r.command] == [{"action": "go_to", "target": "Crate"}]
    assert all(r.final and r.wall_time > listener.source.start_wall for r in results)
    assert listener.error == "" and listener.restarts == 0
    assert state(listener.pids[0]) is None


def test_killed_child_is_reported_reaped_and_restarted(tmp_path, stopped, capfd):
    wav = speech_wav(tmp_path, "walk", lead=1.0, repeat=20)
    listener = ChildListener(child_args(PS, wav=wav, realtime=True))
    stopped.append(listener)
    listener.start()
    listener.wait_ready(30)
    first = listener.pid
    # mid-utterance: the level meter says speech is coming in
    assert wait_for(lambda: listener.level > 0.01, 10), listener.level
    os.kill(first, signal.SIGKILL)
    assert wait_for(lambda: "restarting" in listener.error, 5)
    assert listener.error == "recognizer stopped: killed by SIGKILL; restarting in 0.5 s"
    assert listener.listening
    # a new child, and the old one reaped: no zombie
    assert wait_for(lambda: listener.pid not in (None, first) and listener.error == "", 30)
    assert listener.restarts == 1 and len(listener.pids) == 2
    with pytest.raises(ChildProcessError):
        os.waitpid(first, os.WNOHANG)
    assert state(first) is None
    assert wait_for(lambda: any(r.command for r in drain(listener)), 30), "restarted child hears"
    listener.stop()
    listener.join(5)
    assert not listener.listening and all(state(p) is None for p in listener.pids)
    assert "Traceback" not in capfd.readouterr().err


def test_bad_interpreter_gives_a_clear_status_and_backs_off(stopped):
    listener = ChildListener(child_args(PS), python=str(Path("/nonexistent/python")),
                             backoff=(0.1, 0.2, 0.4))
    stopped.append(listener)
    listener.start()
    with pytest.raises(SpeechError, match="cannot start the recognizer process "
                                          "/nonexistent/python.*restarting in 0.1 s"):
        listener.wait_ready(10)
    assert wait_for(lambda: listener.restarts >= 3, 5)
    assert listener.error.endswith("restarting in 0.4 s") and listener.listening
    listener.stop()
    listener.join(5)
    assert not listener.listening


def test_bad_arguments_give_a_clear_status_and_back_off(stopped):
    t0 = time.monotonic()
    listener = ChildListener(child_args(PS) + ["--no-such-option"], backoff=(0.2, 0.4))
    stopped.append(listener)
    listener.start()
    with pytest.raises(SpeechError, match="unrecognized arguments: --no-such-option "
                                          r"\(exit code 2\); restarting in 0.2 s"):
        listener.wait_ready(30)
    assert wait_for(lambda: listener.restarts >= 2, 10)
    assert time.monotonic() - t0 >= 0.2 + 0.3  # it waited between attempts
    listener.stop()
    listener.join(5)
    assert [c for c in my_children() if c[0] in listener.pids] == []


def test_no_process_left_after_stop(tmp_path, stopped):
    listener = ChildListener(child_args(PS, wav=quiet_wav(tmp_path), realtime=True))
    stopped.append(listener)
    listener.start()
    listener.wait_ready(30)
    pid = listener.pid
    # the state is read twice: a busy child may be running (R) at one read, sleeping at the other
    assert state(pid) in ("R", "S") and pid in [c[0] for c in my_children()]
    t0 = time.monotonic()
    listener.stop()
    listener.join(5)
    assert time.monotonic() - t0 < 3.0
    assert not listener.listening and listener.pid is None
    assert state(pid) is None and [c for c in my_children() if c[0] == pid] == []


def test_the_child_runs_this_core(tmp_path):
    """The child imports the core next to voice_anim/voice/child.py (in Blender: the installed
    extension), whatever the current directory."""
    argv, env, cwd = child_command(["--help"])
    assert argv[:3] == [sys.executable, "-m", "voice_anim"] and Path(cwd) == ROOT
    assert env["PYTHONPATH"].split(os.pathsep)[0] == str(ROOT)
    out = subprocess.run(argv, env=env, cwd=str(tmp_path), capture_output=True, text=True)
    assert out.returncode == 0 and "--wav FILE" in out.stdout
