"""Benchmark: the Blender voice path, end of speech -> command in the scene's queue.

Run:  ./run python bench/bench_voice_blender.py           (3 voices x 8 commands per engine, ~4 min)
      ./run python bench/bench_voice_blender.py --quick   (1 voice x 4 commands)
      ./run python bench/bench_voice_blender.py --engines WHISPER   (one engine)

Each engine gets its table: the Whisper fusion engine (PocketSphinx's grammar search + Whisper
tiny.en), and PocketSphinx alone, the no-download engine, as the baseline of the same run.

What runs is what a user runs: the extension is built and installed into a temporary Blender
profile (the bpy module), Start Listening starts the recognizer child process
(``python -m voice_anim listen``), which reads a WAV file in real time (paced like a
microphone) on its listener thread, and the main-thread timer function ``drain_timer`` is
called every ``DRAIN_INTERVAL`` (50 ms), as ``bpy.app.timers`` would in Blender (the bpy
module has no event loop, so the bench plays the timer). One listening session per voice, with
every command said once, 1.5 s apart, so the first utterance of a session counts too.

Columns:
* accuracy: the right command reached the scene queue / commands said;
* wrong: a different command reached the queue (a false accept);
* latency: from the end of the speech (known from synthesis) to the command in the scene
  queue, median and p95;
* baseline latency, measured in the same run: the same end of speech to the moment the listener
  thread in the child put the Recognition on its queue (the core alone, no Blender). The
  difference is what the pipe, the reader thread and the timer path add (on average half a
  timer interval);
* in-process latency, measured in the same run on the same WAV: the core's Listener run in this
  process (as before the recognizer moved into a child), end of speech to its queue;
* drain: main-thread time per timer call, median and max (what the UI pays).
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from devtools import audio

# The isolated Blender profile must be chosen before bpy is first imported.
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="voice_anim_bench_"))

ADDON = "bl_ext.user_default.voice_anim"
COMMANDS = [
    ("walk", {"action": "walk"}),
    ("turn left", {"action": "turn", "direction": "left"}),
    ("stop", {"action": "stop"}),
    ("select character two", {"action": "select", "character": 2}),
    ("go to the target", {"action": "go_to", "target": "target"}),
    ("faster", {"action": "faster"}),
    ("jump", {"action": "play", "clip": "jump"}),
    ("turn around", {"action": "turn", "direction": "around"}),
]
VOICES = [("en-us", 165), ("en-gb", 150), ("en+m7", 140)]
GAP = 1.5


def install(bpy) -> None:
    from scripts import build

    zips = build.build(Path(tempfile.mkdtemp(prefix="voice_anim_dist_")), ["linux-x64"])
    result = bpy.ops.extensions.package_install_files(filepath=str(zips[0]), repo="user_default",
                                                     enable_on_install=True)
    assert result == {'FINISHED'} and ADDON in bpy.context.preferences.addons, result


def session_wav(voice: str, speed: int, commands) -> tuple[str, list[float]]:
    """One WAV with every command, and the end of speech of each (seconds from the start)."""
    utts = [audio.synth(text, voice, speed, pad=(0.0, 0.0)) for text, _ in commands]
    path, spans = audio.concat([u.path for u in utts], gap=GAP)
    # a second of room noise before the first command, as after pressing Start Listening
    x, rate = audio.read_wav(path)
    lead = np.random.default_rng(1).normal(0, 20, rate).astype(np.int16)
    out = Path(path).with_name(f"bench_{voice}_{speed}_{len(commands)}.wav")
    audio.write_wav(out, np.concatenate([lead, x]))
    return str(out), [1.0 + end for _, end in spans]


def run_session(bpy, voice_mod, wav: str, ends: list[float], commands, drain_interval: float):
    scene = bpy.context.scene
    scene.voice_anim.commands.items.clear()
    settings = scene.voice_anim.voice
    settings.source = 'WAV_FILE'
    settings.wav_path = wav
    settings.wav_realtime = True
    assert bpy.ops.voiceanim.start_listening() == {'FINISHED'}
    session = voice_mod.controller.session
    listener, source = session.listener, session.listener.source
    # tap the listener queue (main thread only, before drain): the core-alone baseline
    arrivals, core_times, drain_ms = [], [], []
    seen = 0
    real_get = listener.results.get_nowait

    def tapped_get():
        rec = real_get()
        if rec.command is not None:
            core_times.append((rec.wall_time, rec.command))
        return rec

    listener.results.get_nowait = tapped_get
    deadline = time.monotonic() + ends[-1] + 30
    while voice_mod.controller.listening and time.monotonic() < deadline:
        t0 = time.perf_counter()
        voice_mod.drain_timer()
        drain_ms.append((time.perf_counter() - t0) * 1000)
        items = scene.voice_anim.commands.items
        while seen < len(items):
            arrivals.append((time.monotonic(), json.loads(items[seen].payload)))
            seen += 1
        time.sleep(drain_interval)
    bpy.ops.voiceanim.stop_listening()
    start = source.start_wall
    speech_ends = [start + e for e in ends]
    return score(arrivals, core_times, speech_ends, commands) + (drain_ms,)


def in_process_session(wav: str, ends: list[float], commands, engine: str = "pocketsphinx") -> list[float]:
    """The same WAV through the core's Listener in this process: end of speech -> its queue."""
    from voice_anim.voice import speech

    source = speech.WavFileSource(wav, realtime=True)
    listener = speech.Listener(speech.make_recognizer(engine, "en"), source)
    listener.start()
    listener.join(ends[-1] + 30)
    listener.stop()
    times = []
    while not listener.results.empty():
        rec = listener.results.get()
        if rec.command is not None:
            times.append((rec.wall_time, rec.command))
    speech_ends = [source.start_wall + e for e in ends]
    return score([], times, speech_ends, commands, report=False)[3]


def score(arrivals, core_times, speech_ends, commands, report=True):
    """Match each queued command to the utterance whose speech ended last before it
    (``report``: print the wrong and missed ones; off where only ``core_times`` count)."""
    def owner(t):
        idx = [i for i, e in enumerate(speech_ends) if e <= t]
        return idx[-1] if idx else None

    right, wrong, lat, base = 0, 0, [], []
    credited = set()
    for t, cmd in arrivals:
        i = owner(t)
        if i is not None and cmd == commands[i][1] and i not in credited:
            credited.add(i)
            right += 1
            lat.append((t - speech_ends[i]) * 1000)
        else:
            wrong += 1
            said = commands[i][0] if i is not None else "(before any speech)"
            print(f"  wrong: said {said!r}, queued {cmd}")
    for i, (text, _) in enumerate(commands):
        if report and i not in credited:
            print(f"  missed: {text!r}" + (" (first utterance of the session)" if i == 0 else ""))
    for t, cmd in core_times:
        i = owner(t)
        if i is not None and cmd == commands[i][1]:
            base.append((t - speech_ends[i]) * 1000)
    return right, wrong, lat, base


def pct(values, q):
    return float(np.percentile(values, q)) if values else float("nan")


def run_engine(bpy, voice_mod, engine: str, voices, commands) -> list:
    """Every voice's session with ``engine`` ('WHISPER' / 'POCKETSPHINX'): the table rows."""
    prefs = bpy.context.preferences.addons[ADDON].preferences
    prefs.engine, prefs.language, prefs.mode = engine, 'EN', 'CONTINUOUS'
    rows, all_lat, all_base, all_drain, all_inproc = [], [], [], [], []
    total_right = total_wrong = total_said = 0
    for voice, speed in voices:
        wav, ends = session_wav(voice, speed, commands)
        print(f"{engine.lower()} {voice} {speed} wpm:")
        right, wrong, lat, base, drain = run_session(bpy, voice_mod, wav, ends, commands,
                                                     voice_mod.DRAIN_INTERVAL)
        inproc = in_process_session(wav, ends, commands, engine.lower())
        all_inproc += inproc
        rows.append((f"{voice} {speed} wpm", right, len(commands), wrong, lat, base, drain, inproc))
        total_right += right
        total_wrong += wrong
        total_said += len(commands)
        all_lat += lat
        all_base += base
        all_drain += drain
    rows.append(("all", total_right, total_said, total_wrong, all_lat, all_base, all_drain,
                 all_inproc))
    return rows


def print_table(engine: str, rows, drain_interval: float) -> None:
    print()
    print(f"Blender voice path: WAV in real time -> recognizer child ({engine.lower()}) -> pipe -> "
          f"drain_timer every {drain_interval * 1000:.0f} ms -> scene command queue")
    header = (f"{'session':<18} {'accuracy':>10} {'wrong':>6} {'latency med/p95 ms':>20} "
              f"{'baseline (listener queue) med/p95 ms':>38} {'drain med/max ms':>18} "
              f"{'in-process med/p95 ms':>22}")
    print(header)
    print("-" * len(header))
    for name, right, said, wrong, lat, base, drain, inproc in rows:
        print(f"{name:<18} {right:>4}/{said:<3} {100 * right / said:>3.0f}% {wrong:>5} "
              f"{pct(lat, 50):>9.0f} / {pct(lat, 95):<8.0f} "
              f"{pct(base, 50):>19.0f} / {pct(base, 95):<16.0f} "
              f"{statistics.median(drain) if drain else float('nan'):>7.2f} / {max(drain or [0]):<8.2f} "
              f"{pct(inproc, 50):>10.0f} / {pct(inproc, 95):<8.0f}")
    _, _, _, _, lat, base, _, inproc = rows[-1]
    print(f"goal: <= 300 ms median, <= 500 ms p95 from the end of speech to the command in the "
          f"queue (measured {pct(lat, 50):.0f} / {pct(lat, 95):.0f} ms; timer path adds "
          f"{pct(lat, 50) - pct(base, 50):.0f} ms at the median; the child path adds "
          f"{pct(lat, 50) - pct(inproc, 50):.0f} ms over the in-process core's median)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 voice x 4 commands")
    parser.add_argument("--engines", default="WHISPER,POCKETSPHINX",
                        help="comma-separated preference engines to measure (default: the Whisper "
                             "fusion engine, and PocketSphinx alone as the baseline)")
    args = parser.parse_args(argv)
    if not audio.have_espeak():
        print("espeak-ng is not installed")
        return 2
    import bpy

    install(bpy)
    voice_mod = importlib.import_module(ADDON + ".operators.voice.listening")
    voices = VOICES[:1] if args.quick else VOICES
    commands = COMMANDS[:4] if args.quick else COMMANDS
    tables = []
    for engine in [e.strip().upper() for e in args.engines.split(",") if e.strip()]:
        try:
            tables.append((engine, run_engine(bpy, voice_mod, engine, voices, commands)))
        except Exception as exc:          # an engine that is not installed: say so, measure the rest
            print(f"[bench] {engine}: skipped ({type(exc).__name__}: {exc})", file=sys.stderr)
    for engine, rows in tables:
        print_table(engine, rows, voice_mod.DRAIN_INTERVAL)
    return 0


if __name__ == "__main__":
    from voice_anim.cli import exit_process

    exit_process(main())  # bpy can hang or crash in its C++ exit handlers; see exit_process
