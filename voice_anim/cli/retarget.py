"""``python -m voice_anim retarget``: batch-retarget BVH files onto the Voice Anim rig.

    python -m voice_anim retarget [--out DIR] [--format bvh|blend|fbx]
        [--mapping auto|NAME|FILE.json] [--jobs N] [--report FILE.json] [--fps F] [--force]
        FILES_OR_FOLDERS...

* ``bvh`` (default) needs no bpy. Each input becomes ``DIR/<stem>.bvh`` (16 joints, exact rig
  names, Y-up, metres, the source frame time unless ``--fps``). When stems repeat, the outputs
  mirror the input folders under ``DIR`` so two inputs never write the same file. An existing
  output is kept unless ``--force``.
* ``blend`` / ``fbx`` hand the results to ``operators/batch.py: export_results(results,
  out_paths, fmt)``, which needs Blender's ``bpy``: either the pip ``bpy`` module, or run inside
  Blender: ``blender -b --python-exit-code 1 --python-expr "import sys, voice_anim.__main__ as m;
  sys.exit(m.main(['retarget', '--format', 'fbx', ...]))"`` (with the repo on ``PYTHONPATH``).
* A failing file does not stop the batch; it is reported with its reason and the exit code is 1
  at the end (2 for bad arguments).
* ``--report FILE.json``: per file the frames, seconds, mapping, metrics and warnings.
* A plain-text progress bar goes to stderr for batches of more than one file.
* Output names are decided for the whole batch first: ``x.bvh`` and ``x.BVH`` never write one
  file (the second gets ``x-2.bvh``, and a note says so), and ``--force`` only replaces files
  from earlier runs. Outputs are written through a temporary file and renamed into place.
* Ctrl-C or SIGTERM stops the batch: "interrupted after N of M", the report of what was done,
  exit code 130, no temporary files. Errors are one line; ``--debug`` adds tracebacks.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback

from ..errors import VoiceAnimError, one_line
from ..limits import MAX_FPS
from ..motion.bvh import read_bvh, write_bvh
from ..motion.retarget import RetargetOptions, result_to_motion, retarget
from ..motion.smpl import read_npz
from . import run_verb
from .addon import addon_module

__all__ = ["main", "collect_inputs", "plan_outputs", "retarget_file"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m voice_anim retarget",
                                description="Retarget BVH files onto the 16-joint Voice Anim rig.")
    p.add_argument("inputs", nargs="+", metavar="FILES_OR_FOLDERS",
                   help="BVH or AMASS/SMPL .npz files, or folders searched recursively for them")
    p.add_argument("--out", default="retargeted", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--format", default="bvh", choices=("bvh", "blend", "fbx"), help="output format")
    p.add_argument("--mapping", default="auto", metavar="auto|NAME|FILE.json",
                   help="joint mapping: auto, a preset name, or a mapping .json file")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="parallel worker processes")
    p.add_argument("--report", metavar="FILE.json", help="write a JSON report per file")
    p.add_argument("--fps", type=float, metavar="F", help="resample to this frame rate")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--no-ik", action="store_true", help="skip leg IK and foot locking")
    p.add_argument("--no-limits", action="store_true",
                   help="let 3-DOF joints leave the rig's joint limits (knees/elbows still bend one way)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    return p


def collect_inputs(items: list[str]) -> tuple[list[str], list[str]]:
    """(.bvh and .npz files in a stable order, problems) from files and folders."""
    files, problems = [], []
    for item in items:
        if os.path.isdir(item):
            found = []
            for root, dirs, names in os.walk(item):
                dirs.sort()
                found += [os.path.join(root, n) for n in sorted(names) if n.lower().endswith((".bvh", ".npz"))]
            if not found:
                problems.append(f"{item}: folder holds no .bvh or .npz files")
            files += found
        elif os.path.isfile(item):
            files.append(item)
        else:
            problems.append(f"{item}: no such file or folder")
    seen, unique = set(), []
    for f in files:
        key = os.path.realpath(f)
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique, problems


def plan_outputs(files: list[str], out_dir: str, ext: str, notes: list[str] | None = None) -> list[str]:
    """DIR/<stem>.<ext> for every input, decided for the whole batch: inputs whose stems collide
    (case-insensitively) mirror their folders under DIR; names that still collide (``x.bvh`` and
    ``x.BVH`` in one folder) or that would replace an input get a ``-2``, ``-3``... suffix.
    Each renaming is described in ``notes`` when given."""
    stems: dict[str, list[str]] = {}
    for f in files:
        stems.setdefault(os.path.splitext(os.path.basename(f))[0].lower(), []).append(f)
    colliding = {f for group in stems.values() if len(group) > 1 for f in group}
    common = ""
    if colliding:
        dirs = [os.path.dirname(os.path.abspath(f)) for f in colliding]
        common = os.path.commonpath(dirs)
    taken = {os.path.normcase(os.path.realpath(f)).lower() for f in files}
    out = []
    for f in files:
        stem = os.path.splitext(os.path.basename(f))[0]
        folder = out_dir
        if f in colliding:
            rel = os.path.relpath(os.path.dirname(os.path.abspath(f)), common)
            folder = out_dir if rel == "." else os.path.join(out_dir, rel)
        name, k = os.path.join(folder, stem + "." + ext), 1
        while os.path.normcase(os.path.realpath(name)).lower() in taken:
            k += 1
            name = os.path.join(folder, f"{stem}-{k}.{ext}")
        if k > 1 and notes is not None:
            notes.append(f"{f} and another input would both write "
                         f"{os.path.join(folder, stem + '.' + ext)} (or it is an input): "
                         f"writing {name} instead")
        taken.add(os.path.normcase(os.path.realpath(name)).lower())
        out.append(name)
    return out


def retarget_file(path: str, mapping: str = "auto", fps: float | None = None, ik: bool = True,
                  limits: bool = True):
    """Read + retarget one file -> (RetargetResult, seconds)."""
    t0 = time.perf_counter()
    motion = read_npz(path) if path.lower().endswith(".npz") else read_bvh(path)
    opts = RetargetOptions(fps=fps, ik_legs=ik, foot_lock=ik, limits=limits)
    result = retarget(motion, mapping, opts)
    return result, time.perf_counter() - t0


def _mapping_arg(spec: str):
    return spec


def _work(job) -> dict:
    """One file: retarget and (for bvh) write. Returns a report entry (picklable)."""
    path, out_path, args = job
    entry = {"input": path, "output": out_path, "status": "failed"}
    try:
        if os.path.exists(out_path) and not args["force"]:
            raise FileExistsError(f"{out_path} exists; use --force to overwrite it")
        result, seconds = retarget_file(path, args["mapping"], args["fps"], args["ik"], args["limits"])
        entry.update(frames=result.n_frames, fps=round(1.0 / result.frame_time, 4),
                     mapping={"preset": result.mapping.preset, "method": result.mapping.method,
                              "joints": result.mapping.joints},
                     metrics=result.metrics, warnings=result.warnings, rest=result.rest_used)
        if args["format"] == "bvh":
            t0 = time.perf_counter()
            _write_atomic(out_path, result_to_motion(result), args["run_id"])
            seconds += time.perf_counter() - t0
            entry["status"] = "ok"
        else:
            entry["status"] = "retargeted"
            entry["_result"] = result
        entry["seconds"] = round(seconds, 4)
    except Exception as exc:  # a failing file never stops the batch (MemoryError included)
        entry["error"] = " ".join(str(exc).split()) if _is_ours(exc) else one_line(exc)
        if args.get("debug"):
            entry["traceback"] = traceback.format_exc()
    return entry


def _is_ours(exc) -> bool:
    return isinstance(exc, (VoiceAnimError, FileExistsError))


def _tmp_name(out_path: str, run_id: str) -> str:
    folder, name = os.path.split(out_path)
    return os.path.join(folder, f".{name}.tmp-{run_id}")


def _write_atomic(out_path: str, motion, run_id: str) -> None:
    """Write into a temporary file beside ``out_path``, then rename it into place: an
    interrupted run never leaves a half-written output (nor the temporary file)."""
    os.makedirs(os.path.dirname(out_path) or ".", exist_ok=True)
    tmp = _tmp_name(out_path, run_id)
    try:
        write_bvh(tmp, motion)
        os.replace(tmp, out_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.done = total, 0
        self.enabled = enabled and total > 1
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def step(self, label: str, ok: bool):
        self.done += 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        bar = "#" * filled + "." * (width - filled)
        el = time.perf_counter() - self.t0
        msg = f"[{bar}] {self.done}/{self.total} {el:5.1f}s {'ok ' if ok else 'ERR'} {os.path.basename(label)}"
        if self.tty:
            sys.stderr.write("\r" + msg[:120].ljust(120))
            if self.done == self.total:
                sys.stderr.write("\n")
        else:
            sys.stderr.write(msg + "\n")
        sys.stderr.flush()


def _export_with_bpy(entries, fmt: str) -> None:
    try:
        import bpy  # noqa: F401
    except Exception:
        raise RuntimeError(f"--format {fmt} needs Blender's bpy module: pip install bpy==4.5.* "
                           "(Python 3.11) or run inside 'blender -b --python-exit-code 1'; "
                           "--format bvh works without it") from None
    try:
        batch = addon_module("operators.motion.batch")
    except ImportError as exc:
        raise RuntimeError(f"--format {fmt}: the Blender exporter (operators/batch.py) is not "
                           f"available ({exc})") from None
    ok = [e for e in entries if e["status"] == "retargeted"]
    if not ok:
        return
    batch.export_results([e["_result"] for e in ok], [e["output"] for e in ok], fmt)
    for e in ok:
        e["status"] = "ok"


def _check_args(args) -> str:
    """Why the arguments cannot be used ("" when they can)."""
    if not 1 <= args.jobs <= 256:
        return "--jobs must be 1 to 256"
    if args.fps is not None:
        if not math.isfinite(args.fps) or args.fps <= 0:
            return f"--fps must be a positive number of frames per second, got {args.fps}"
        if args.fps > MAX_FPS:
            return f"--fps {args.fps:g} is over the limit of {MAX_FPS:g}"
    if args.report and os.path.isdir(args.report):
        return f"--report {args.report} is a folder; give a file name such as report.json"
    return ""


def main(argv: list[str] | None = None) -> int:
    """The retarget verb; one-line errors, exit 0 (all ok), 1 (some failed), 2 (bad arguments)
    or 130 (interrupted: Ctrl-C or SIGTERM, after writing the report of what was done)."""
    return run_verb("retarget", _main, _parser().parse_args(argv))


def _main(args) -> int:
    files, problems = collect_inputs(args.inputs)
    for p in problems:
        print(f"voice_anim retarget: {p}", file=sys.stderr)
    if not files:
        print("voice_anim retarget: nothing to do (no .bvh inputs)", file=sys.stderr)
        return 1 if problems else 2
    bad = _check_args(args)
    if bad:
        print(f"voice_anim retarget: {bad}", file=sys.stderr)
        return 2
    notes: list[str] = []
    outs = plan_outputs(files, args.out, args.format, notes)
    for n in notes:
        print(f"voice_anim retarget: note: {n}", file=sys.stderr)
    shared = {"mapping": _mapping_arg(args.mapping), "fps": args.fps, "force": args.force,
              "format": args.format, "ik": not args.no_ik, "limits": not args.no_limits,
              "debug": args.debug, "run_id": f"{os.getpid()}-{int(time.time() * 1000)}"}
    jobs = [(f, o, shared) for f, o in zip(files, outs, strict=True)]
    entries, interrupted = _run_jobs(jobs, args)
    if interrupted:
        for _, o, _ in jobs:  # workers killed mid-write leave their temporary file
            tmp = _tmp_name(o, shared["run_id"])
            if os.path.exists(tmp):
                os.unlink(tmp)
    if args.format != "bvh" and not interrupted:
        try:
            _export_with_bpy(entries, args.format)
        except Exception as exc:
            for e in entries:
                if e["status"] == "retargeted":
                    e["status"] = "failed"
                    e["error"] = one_line(exc)
    return _finish(args, entries, problems, notes, len(jobs), interrupted)


def _run_jobs(jobs, args) -> tuple[list[dict], bool]:
    """The report entries of the jobs done, and whether Ctrl-C / SIGTERM stopped the batch."""
    progress = _Progress(len(jobs), not args.quiet)
    entries: list[dict] = []
    try:
        if args.jobs > 1 and len(jobs) > 1 and args.format == "bvh":
            import multiprocessing as mp
            with mp.get_context("spawn").Pool(min(args.jobs, len(jobs))) as pool:
                for e in pool.imap(_work, jobs):
                    entries.append(e)
                    progress.step(e["input"], "error" not in e)
        else:
            for job in jobs:
                e = _work(job)
                entries.append(e)
                progress.step(e["input"], "error" not in e)
    except KeyboardInterrupt:
        return entries, True
    return entries, False


def _finish(args, entries, problems, notes, total: int, interrupted: bool) -> int:
    """Print the failures and the summary, write the report; the exit code."""
    failed = [e for e in entries if e["status"] != "ok"] + [{"input": p, "error": p} for p in problems]
    for e in entries:
        e.pop("_result", None)
        if e["status"] != "ok":
            if e.get("traceback"):
                sys.stderr.write(e.pop("traceback"))
            print(f"FAILED {e['input']}: {e.get('error', 'unknown error')}", file=sys.stderr)
    n_ok = sum(1 for e in entries if e["status"] == "ok")
    if args.report:
        report = {"format": args.format, "files": entries, "ok": n_ok,
                  "failed": len(failed), "problems": problems, "notes": notes,
                  "interrupted": interrupted, "total": total}
        _write_report(args.report, report)
    if interrupted:
        print(f"voice_anim retarget: interrupted after {len(entries)} of {total} file(s); "
              f"{n_ok} written into {args.out}", file=sys.stderr)
        return 130
    print(f"retargeted {n_ok} of {len(entries)} file(s) into {args.out}"
          + (f"; {len(failed)} failed" if failed else ""), file=sys.stderr)
    return 1 if failed else 0


def _write_report(path: str, report: dict) -> None:
    """Write the JSON report through a temporary file (removed whatever happens)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = path + ".tmp"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2, default=_json_default)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _json_default(o):
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:
        pass
    return str(o)
