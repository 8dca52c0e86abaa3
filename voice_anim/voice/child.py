"""The recognizer in a child process: start ``python -m voice_anim listen``, read its events.

Native speech libraries inside Blender's process can clash with the libraries Blender links
(Debian's Blender and the system libpocketsphinx: "Failed to initialize PocketSphinx"), crash
it, leak or stall the UI. :class:`ChildListener` runs the recognizer, the audio device and the
decoder in a child (:mod:`..cli.listen`, whose doc is the line protocol) and looks to its
caller like a :class:`~.listener.Listener`: ``results`` is a ``queue.Queue`` of
:class:`~.recognizer.Recognition` objects, ``level``, ``warning``, ``error`` and ``listening``
read the same, ``set_talking``, ``stop`` and ``join`` do the same.

One supervisor thread per ChildListener spawns the child, parses its stdout into the queue and,
when the child dies, restarts it after a backoff (0.5 s, 1 s, 2 s, 4 s, then every 8 s), with
``error`` saying so ("recognizer stopped: <last error>; restarting in 2 s"). A fatal error
event (a setting that cannot work) or the end of a WAV file ends it for good. Every child is
waited for (no zombie); stopping closes the child's stdin, then terminates, then kills it.
"""
from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

from ..errors import SpeechError
from .recognizer import Recognition

BACKOFF = (0.5, 1.0, 2.0, 4.0, 8.0)   # s before restart n (the last repeats)
STABLE = 10.0          # s of a ready child after which the backoff starts again from 0.5 s
STOP_GRACE = 1.0       # s a child has to exit after its stdin closed, then after SIGTERM
CORE = Path(__file__).resolve().parents[1]   # the core package (voice_anim/ in the extension)


def child_args(options: dict, names=(), clips=(), wav: str | None = None, realtime: bool = False,
               device=None, mode: str = "continuous") -> list[str]:
    """``listen`` arguments for ``make_recognizer``-style options (engine, lang, model_dir,
    threshold) and a source (``wav`` or the input ``device``, None = the default input)."""
    args = ["--lang", options.get("lang") or "en", "--mode", mode,
            "--names", json.dumps(list(names)), "--clips", json.dumps(list(clips))]
    if options.get("engine"):
        args += ["--engine", options["engine"]]
    if options.get("model_dir"):
        args += ["--model", str(options["model_dir"])]
    if options.get("attention"):
        args += ["--attention", str(options["attention"])]
    if options.get("threshold") is not None:
        args += ["--threshold", repr(float(options["threshold"]))]
    if wav is not None:
        args += ["--wav", str(wav)] + (["--realtime"] if realtime else [])
    elif device is not None:
        args += ["--device", str(device)]
    return args


def child_command(args: list[str], python: str | None = None) -> tuple[list[str], dict, str]:
    """(argv, env, cwd) that run ``<python> -m voice_anim listen <args>`` with this core.

    Inside Blender the core is ``bl_ext.<repo>.voice_anim.voice_anim``; the child imports the
    same files as the top-level package ``voice_anim``: the folder holding the core comes
    first on its path (and is its working directory), then this process's ``sys.path``
    (Blender's modules, the extension wheels' site-packages). ``python`` defaults to
    ``sys.executable``: Blender's bundled Python in Blender 4.x, the venv's with the bpy module.
    """
    root = str(CORE.parent)
    paths = [root] + [p for p in sys.path if p and p != root and os.path.isdir(p)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    env.pop("PYTHONSAFEPATH", None)
    env["PYTHONUNBUFFERED"] = "1"
    argv = [python or sys.executable, "-m", CORE.name, "listen", *args]
    return argv, env, root


def recognition(event: dict) -> Recognition:
    """A ``result`` or ``partial`` event as the Recognition the in-process Listener queues."""
    final = event.get("event") != "partial"
    return Recognition(text=str(event.get("text") or ""), command=event.get("command"),
                       confidence=float(event.get("confidence") or 0.0),
                       seconds=float(event.get("seconds") or 0.0),
                       start=float(event.get("start") or 0.0), end=float(event.get("end") or 0.0),
                       final=final, reason=str(event.get("reason") or ""),
                       wall_time=float(event.get("wall_time") or time.monotonic()))


def exit_reason(returncode: int | None) -> str:
    """'exit code 3', 'killed by SIGKILL'..., for a status line."""
    if returncode is None:
        return "still running"
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit code {returncode}"


class ChildSource:
    """What the parent knows of the child's audio source: ``start_wall``, the monotonic time of
    audio sample 0 (the clock is system-wide), as :class:`~.sources.WavFileSource` has it."""

    def __init__(self):
        self.start_wall = 0.0


class _Run:
    """One child process and what it said."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.stderr: deque[str] = deque(maxlen=20)
        self.error = ""          # message of its last error event
        self.fatal = False
        self.end = ""            # reason of its end event
        self.ready_at = 0.0
        self.stderr_thread = threading.Thread(target=self._read_stderr, daemon=True,
                                              name="voice_anim-child-stderr")
        self.stderr_thread.start()

    def _read_stderr(self) -> None:
        for raw in self.proc.stderr:
            line = raw.decode("utf-8", "replace").rstrip()
            if line:
                self.stderr.append(line)

    def last_error(self) -> str:
        """The child's own error message, else the last line it wrote to stderr, else how it
        exited."""
        if self.error:
            return self.error
        if self.stderr:
            return self.stderr[-1]
        return exit_reason(self.proc.returncode)


def reap(proc: subprocess.Popen, grace: float = STOP_GRACE) -> int:
    """Close the child's stdin, wait ``grace`` s, then SIGTERM, then SIGKILL; always waits, so
    no zombie is left. Returns the exit code."""
    try:
        proc.stdin.close()
    except OSError:
        pass
    for step in (None, proc.terminate, proc.kill):
        if step is not None:
            try:
                step()
            except OSError:
                pass
        try:
            return proc.wait(grace)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


class ChildListener:
    """A :class:`~.listener.Listener` look-alike whose recognizer runs in a child process.

    ``args``: the ``listen`` arguments (:func:`child_args`); ``python``: the interpreter
    (default ``sys.executable``). Call :meth:`start`, then drain ``results``; :meth:`stop` and
    :meth:`join` end the child and the threads. ``status`` / ``error`` describe restarts.
    """

    def __init__(self, args: list[str], python: str | None = None, backoff=BACKOFF,
                 mode: str = "continuous"):
        self.args = list(args)
        self.python = python
        self.backoff = tuple(backoff)
        self.mode = mode
        self.results: queue.Queue[Recognition] = queue.Queue()
        self.source = ChildSource()
        self.level = 0.0
        self.warning = ""
        self.error = ""              # the problem to show, "" while all is well
        self.fatal: SpeechError | None = None   # a setting that cannot work: no restart
        self.missing_words: list[str] = []
        self.restarts = 0
        self.pids: list[int] = []    # every child started, oldest first
        self.engine = ""                     # the engine the ready child runs
        self.ready = threading.Event()
        self.attempted = threading.Event()   # the first child is ready, or failed
        self._talking = False
        self._vocabulary: tuple[list[str], list[str]] | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._run: _Run | None = None
        self._thread: threading.Thread | None = None

    # -- Listener interface ------------------------------------------------------------------
    @property
    def listening(self) -> bool:
        """Whether the supervisor runs (a child is alive or will be restarted)."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def pid(self) -> int | None:
        """The running child's process id, or None."""
        run = self._run
        return run.proc.pid if run is not None and run.proc.poll() is None else None

    def start(self) -> None:
        """Start the supervisor thread, which starts the child (no-op if running)."""
        if self.listening:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._supervise, daemon=True,
                                        name="voice_anim-recognizer-child")
        self._thread.start()

    def stop(self) -> None:
        """Ask the child to end (its stdin is closed); :meth:`join` waits and escalates."""
        self._stop.set()
        with self._lock:
            run = self._run
        if run is not None:
            try:
                run.proc.stdin.close()
            except OSError:
                pass

    def join(self, timeout: float | None = None) -> None:
        """Wait for the child (SIGTERM, then SIGKILL when it does not exit) and the thread."""
        with self._lock:
            run = self._run
        if run is not None and self._stop.is_set():
            reap(run.proc)
        if self._thread is not None:
            self._thread.join(timeout)

    def set_talking(self, talking: bool) -> None:
        """Push-to-talk: press (True) or release (False); kept for a restarted child."""
        self._talking = bool(talking)
        self._send({"talking": self._talking})

    def set_names(self, names, clips=()) -> None:
        """New runtime names and clip keywords for the grammar; kept for a restarted child."""
        self._vocabulary = (list(names), list(clips))
        self._send({"vocabulary": {"names": self._vocabulary[0], "clips": self._vocabulary[1]}})

    def wait_ready(self, timeout: float | None = None) -> None:
        """Block until the first child is ready; raise SpeechError when it failed (fatal or
        not: the error, with the restart status) or did not get ready within ``timeout``."""
        if not self.attempted.wait(timeout):
            raise SpeechError(f"the recognizer process did not start within {timeout:g} s")
        if self.fatal is not None:
            raise self.fatal
        if not self.ready.is_set():
            raise SpeechError(self.error or "the recognizer process failed to start")

    # -- supervisor thread -------------------------------------------------------------------
    def _send(self, message: dict) -> None:
        run = self._run
        if run is None:
            return
        try:
            run.proc.stdin.write((json.dumps(message) + "\n").encode())
            run.proc.stdin.flush()
        except (OSError, ValueError):  # the child is gone; the supervisor restarts it
            pass

    def _supervise(self) -> None:
        failures = 0
        while not self._stop.is_set():
            outcome, message, stable = self._run_once()
            if outcome != "crashed" or self._stop.is_set():
                self.attempted.set()
                return
            failures = 0 if stable else failures
            delay = self.backoff[min(failures, len(self.backoff) - 1)]
            failures += 1
            self.restarts += 1
            self.level = 0.0
            self.error = f"recognizer stopped: {message}; restarting in {delay:g} s"
            self.attempted.set()  # after the error: wait_ready() reports it
            if self._stop.wait(delay):
                return

    def _spawn(self) -> _Run | str:
        argv, env, cwd = child_command(self.args, self.python)
        if self._talking:
            argv.append("--talking")
        if self._vocabulary is not None:
            argv += ["--names", json.dumps(self._vocabulary[0]),
                     "--clips", json.dumps(self._vocabulary[1])]
        try:
            proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, env=env, cwd=cwd, close_fds=True)
        except OSError as err:
            return f"cannot start the recognizer process {argv[0]}: {err}"
        self.pids.append(proc.pid)
        return _Run(proc)

    def _run_once(self) -> tuple[str, str, bool]:
        """Run one child to its end -> (outcome, message, whether it ran stably): outcome
        'done' (end of file), 'fatal', 'stopped' or 'crashed'."""
        run = self._spawn()
        if isinstance(run, str):
            return "crashed", run, False
        with self._lock:
            self._run = run
            stopping = self._stop.is_set()
        if stopping:
            run.proc.stdin.close()
        for raw in run.proc.stdout:
            self._handle(run, raw)
        code = reap(run.proc) if self._stop.is_set() else run.proc.wait()
        run.stderr_thread.join(STOP_GRACE)
        with self._lock:
            self._run = None
        stable = bool(run.ready_at) and time.monotonic() - run.ready_at >= STABLE
        if self._stop.is_set():
            return "stopped", "", stable
        if run.fatal:
            self.fatal = SpeechError(run.error)
            self.error = run.error
            return "fatal", run.error, stable
        if run.end == "eof" and code == 0:
            return "done", "", stable
        if run.error or run.stderr:
            return "crashed", f"{run.last_error()} ({exit_reason(code)})", stable
        return "crashed", exit_reason(code), stable

    def _handle(self, run: _Run, raw: bytes) -> None:
        try:
            event = json.loads(raw)
            kind = event["event"]
        except (ValueError, KeyError, TypeError):
            run.stderr.append(raw.decode("utf-8", "replace").rstrip())  # stray output
            return
        if kind == "level":
            self.level = float(event.get("level") or 0.0)
            self.warning = str(event.get("warning") or "")
        elif kind in ("result", "partial"):
            self.results.put(recognition(event))
        elif kind == "ready":
            run.ready_at = time.monotonic()
            self.source.start_wall = float(event.get("start_wall") or run.ready_at)
            self.missing_words = list(event.get("missing_words") or [])
            self.engine = str(event.get("engine") or "")
            self.error = ""
            self.ready.set()
            self.attempted.set()
        elif kind == "error":
            run.error = str(event.get("message") or "unknown error")
            run.fatal = bool(event.get("fatal"))
        elif kind == "end":
            run.end = str(event.get("reason") or "")
