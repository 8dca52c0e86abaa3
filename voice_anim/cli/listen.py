"""``python -m voice_anim listen``: the recognizer in its own process, one JSON event per line.

Blender starts this (``voice_anim.voice.child``) so that the native speech libraries, the audio
device and the decoder live outside Blender's process. It reuses the in-process pieces as they
are: :func:`~..voice.speech.make_recognizer`, a :class:`~..voice.listener.Listener` thread, and
a :class:`~..voice.sources.MicrophoneSource` or, with ``--wav``, a
:class:`~..voice.sources.WavFileSource`.

stdout, one JSON object per line (ASCII, flushed at once), each with an ``event`` key:

* ``{"event": "ready", "pid", "engine", "lang", "mode", "missing_words", "start_wall"}``: the
  recognizer is built and the source runs (``start_wall``: ``time.monotonic()`` of audio sample
  0; the monotonic clock is system-wide, so the parent can compare it with its own);
* ``{"event": "level", "level", "warning"}``: input level (RMS, 0..1), at most every 50 ms and
  only when it changed;
* ``{"event": "partial", "text"}``: a partial hypothesis (when the engine gives one);
* ``{"event": "result", "text", "command", "confidence", "seconds", "start", "end", "reason",
  "wall_time"}``: one finished utterance (``command`` null when rejected; ``wall_time``: the
  monotonic time the listener queued it);
* ``{"event": "error", "message", "fatal"}``: ``fatal`` true for a setting that cannot work
  (engine, model folder, WAV file, device: restarting will not help), false for a failure at run
  time;
* ``{"event": "end", "reason"}``: ``eof`` (the WAV file ended), ``stdin closed``, ``stop`` or
  ``sigterm``; the process exits right after.

stdin, JSON control lines: ``{"talking": true|false}`` (push-to-talk press / release),
``{"vocabulary": {"names": [...], "clips": [...]}}`` (runtime names; applied between
utterances), ``{"stop": true}``. When stdin closes (the parent closed the pipe or died) the
child stops within a second, as it does on SIGTERM: no orphan outlives Blender.

Exit codes: 0 after ``end``, 1 after a run-time error, 2 for a bad setting (``fatal``).
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import sys
import threading
import time

from ..errors import VoiceAnimError, one_line
from ..voice import speech
from ..voice.grammar import load_grammar

LEVEL_INTERVAL = 0.05   # s between level events (at most)
POLL = 0.02             # s the main loop waits for a result before looking at the rest
EXIT_GRACE = 0.8        # s after a stop request before the process exits regardless


def build_parser() -> argparse.ArgumentParser:
    """The options of ``python -m voice_anim listen``."""
    p = argparse.ArgumentParser(prog="python -m voice_anim listen",
                                description="Listen for voice commands; JSON events on stdout, "
                                            "JSON control lines on stdin (see the module doc).")
    p.add_argument("--engine", choices=speech.ENGINES, default=None,
                   help="speech engine (default: whisper for en when installed, else pocketsphinx; "
                        "pocketsphinx for ko without --model)")
    p.add_argument("--lang", default="en", help="grammar language: en or ko (default en)")
    p.add_argument("--model", default=None, metavar="DIR", help="model folder (vosk)")
    p.add_argument("--threshold", type=float, default=None, help="confidence threshold")
    p.add_argument("--attention", default="", metavar="WORD", help="continuous mode: every "
                   "command must start with this word (\"blender walk\"); default none")
    p.add_argument("--device", default=None, help="input device index or name (default: the "
                   "system's default input)")
    p.add_argument("--wav", default=None, metavar="FILE", help="read this WAV file instead of "
                   "the microphone; the child ends at its end")
    p.add_argument("--realtime", action="store_true", help="with --wav: feed the file at its "
                   "real speed, like a microphone")
    p.add_argument("--mode", choices=("continuous", "push_to_talk"), default="continuous")
    p.add_argument("--talking", action="store_true", help="push-to-talk: start pressed")
    p.add_argument("--names", default="[]", help="JSON list of scene object names")
    p.add_argument("--clips", default="[]", help="JSON list of clip keywords")
    return p


class Output:
    """Writes JSON events to stdout, one per line, from any thread; remembers a broken pipe."""

    def __init__(self, stream):
        self.stream = stream
        self.broken = False
        self._lock = threading.Lock()

    def emit(self, event: str, **fields) -> None:
        """Write ``{"event": event, **fields}`` as one flushed line (no-op once the pipe broke)."""
        line = json.dumps({"event": event, **fields}) + "\n"
        with self._lock:
            if self.broken:
                return
            try:
                self.stream.write(line)
                self.stream.flush()
            except (BrokenPipeError, OSError, ValueError):  # the parent went away
                self.broken = True


class Control:
    """State the stdin thread sets and the main loop applies: talking, vocabulary, stop."""

    def __init__(self, talking: bool = False):
        self.stop = threading.Event()
        self.reason = ""
        self.talking = talking
        self.vocabulary: tuple[list[str], list[str]] | None = None

    def request_stop(self, reason: str) -> None:
        """Ask the main loop to end; the process exits after EXIT_GRACE s whatever happens."""
        if not self.stop.is_set():
            self.reason = reason
            self.stop.set()
            timer = threading.Timer(EXIT_GRACE, os._exit, (0,))
            timer.daemon = True
            timer.start()

    def handle(self, line: str, out: Output) -> None:
        """Apply one control line (bad lines are reported as non-fatal errors)."""
        try:
            msg = json.loads(line)
            if not isinstance(msg, dict):
                raise ValueError("not a JSON object")
        except ValueError as err:
            out.emit("error", message=f"stdin: bad control line {line.strip()[:80]!r}: {err}",
                     fatal=False)
            return
        if "talking" in msg:
            self.talking = bool(msg["talking"])
        vocab = msg.get("vocabulary")
        if isinstance(vocab, dict):
            self.vocabulary = ([str(n) for n in vocab.get("names", [])],
                               [str(c) for c in vocab.get("clips", [])])
        if msg.get("stop"):
            self.request_stop("stop")


def _read_stdin(stdin, control: Control, out: Output) -> None:
    for line in stdin:
        if line.strip():
            control.handle(line, out)
    control.request_stop("stdin closed")


def _json_list(text: str, option: str) -> list[str]:
    try:
        value = json.loads(text)
    except ValueError as err:
        raise VoiceAnimError(f"{option}: not a JSON list ({err})") from err
    if not isinstance(value, list):
        raise VoiceAnimError(f"{option}: not a JSON list")
    return [str(v) for v in value]


def build_listener(args) -> speech.Listener:
    """The recognizer, the source and a started Listener for these options (raises
    VoiceAnimError / OSError for a setting that cannot work)."""
    names, clips = _json_list(args.names, "--names"), _json_list(args.clips, "--clips")
    grammar = load_grammar(args.lang)
    recognizer = speech.make_recognizer(args.engine, args.lang, args.model, grammar=grammar,
                                        threshold=args.threshold,
                                        attention=args.attention if args.mode == "continuous" else "")
    recognizer.set_names(names, clips)
    if args.wav is not None:
        source = speech.WavFileSource(args.wav, realtime=args.realtime)
    else:
        source = speech.MicrophoneSource(device=args.device)
    listener = speech.Listener(recognizer, source, mode=args.mode)
    listener.start()
    return listener


def _emit_result(out: Output, rec) -> None:
    if not rec.final:
        out.emit("partial", text=rec.text)
        return
    out.emit("result", text=rec.text, command=rec.command,
             confidence=round(float(rec.confidence), 4), seconds=round(float(rec.seconds), 4),
             start=round(float(rec.start), 3), end=round(float(rec.end), 3), reason=rec.reason,
             wall_time=rec.wall_time)


def pump(listener, control: Control, out: Output) -> int:
    """The main loop: results and levels out, control in; returns the exit code."""
    talking, shown_level, shown_warning, level_due = None, -1.0, "", 0.0
    while not control.stop.is_set() and not out.broken:
        if control.vocabulary is not None:
            vocab, control.vocabulary = control.vocabulary, None
            listener.set_names(*vocab)
        if control.talking != talking:
            talking = control.talking
            listener.set_talking(talking)
        ended = not listener.listening  # read first: an ended listener has queued everything
        try:
            _emit_result(out, listener.results.get(timeout=POLL))
            continue
        except queue.Empty:
            pass
        now = time.monotonic()
        if now >= level_due:
            level, warning = round(listener.level, 5), listener.warning
            if level != shown_level or warning != shown_warning:
                out.emit("level", level=level, warning=warning)
                shown_level, shown_warning = level, warning
            level_due = now + LEVEL_INTERVAL
        if ended:
            if listener.error:
                out.emit("error", message=listener.error, fatal=False)
                return 1
            out.emit("end", reason="eof")
            return 0
    listener.stop()
    listener.join(EXIT_GRACE / 2)
    out.emit("end", reason=control.reason or "stdout closed")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the child: build the listener, report ``ready``, pump events until the end."""
    args = build_parser().parse_args(argv)
    out = Output(sys.stdout)
    control = Control(talking=args.talking)
    threading.Thread(target=_read_stdin, args=(sys.stdin, control, out), daemon=True,
                     name="voice_anim-listen-stdin").start()
    try:
        listener = build_listener(args)
    except (VoiceAnimError, OSError) as err:
        out.emit("error", message=str(err), fatal=True)
        return 2
    except KeyboardInterrupt:
        out.emit("end", reason="interrupted")
        return 0
    except Exception as err:  # noqa: BLE001 - the boundary: one event, never a traceback
        out.emit("error", message=one_line(err), fatal=True)
        return 2
    if control.stop.is_set():  # stdin closed while the model loaded
        listener.stop()
        out.emit("end", reason=control.reason)
        return 0
    signal.signal(signal.SIGTERM, lambda *_: control.request_stop("sigterm"))
    out.emit("ready", pid=os.getpid(), engine=listener.recognizer.engine.engine, lang=args.lang,
             mode=args.mode, missing_words=listener.recognizer.missing_words,
             start_wall=getattr(listener.source, "start_wall", 0.0) or time.monotonic())
    try:
        return pump(listener, control, out)
    except KeyboardInterrupt:
        listener.stop()
        out.emit("end", reason="interrupted")
        return 0
    except Exception as err:  # noqa: BLE001 - the boundary: one event, never a traceback
        listener.stop()
        out.emit("error", message=one_line(err), fatal=False)
        return 1
