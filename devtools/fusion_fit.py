"""Fit the fusion engine's logistic weights on the tuning split, and only on it.

    ./run python devtools/fusion_fit.py [--every N] [--features FILE] [--negative-weight W]
                                        [--window FRAMES]

Every tuning item of the English corpus (``devtools/speech_corpus.py``; ``--every N``: every
N-th) goes through the Whisper fusion engine as a file would (``recognize_utterance``); the
evidence it measured for each candidate phrase (``fusion.candidate_features``) is kept, with
whether that phrase is what was said. A logistic model over those features is then fitted
(Newton's method, an L2 penalty of 1 on the weights), negatives counting ``--negative-weight``
times (a false accept costs more than a miss). Items whose transcript parses as a command are
left out: the engine takes those without the model.

It prints the weights, ready for ``voice_anim/voice/fusion.py``, and a 4-fold cross-validation
by speaker (each fold's speakers decided with weights fitted on the others) beside the
committed weights, per table row. ``--features FILE``: keep the measured evidence in FILE
(JSON) and, when it exists, read it instead of decoding again; ``--window N``: measure with
another Whisper encoder window (docs/tuning.md, WINDOW). The report split is never read.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from devtools import speech_corpus
from voice_anim.voice import fusion, speech

FEATURES = tuple(fusion.WEIGHTS)


def measure(every: int, window: int | None = None) -> list[dict]:
    """Per tuning item: its row, speaker, expected command, whether the transcript parsed, and
    per candidate phrase its features and command. ``window``: Whisper's encoder window in
    frames (default: the engine's WINDOW)."""
    rec = speech.make_recognizer("whisper", "en")
    if window:
        rec.engine.whisper.window = window
    rec.engine.lazy_verify = False        # every feature of every candidate
    grammar, rows = rec.grammar, []
    items = speech_corpus.items("en", "tuning")[::every]
    for i, it in enumerate(items):
        assert it.split == "tuning"
        rec.engine.last = fusion.Evidence()
        r = speech.recognize_utterance(rec, it.samples)
        ev = rec.engine.last
        rows.append({"row": it.row, "speaker": it.speaker, "kind": it.kind, "source": it.source,
                     "expected": it.expected, "direct": ev.route == "transcript",
                     "command": r.command,
                     "candidates": {p: {"features": f, "command": grammar.parse(p)}
                                    for p, f in ev.candidates.items()}})
        if (i + 1) % 100 == 0:
            print(f"[fit] {i + 1}/{len(items)} items", file=sys.stderr)
    return rows


def design(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Feature matrix (a column of ones last) and labels over every candidate of every item
    the model decides."""
    x, y = [], []
    for r in rows:
        if r["direct"]:
            continue
        for c in r["candidates"].values():
            x.append([c["features"][k] for k in FEATURES] + [1.0])
            y.append(float(r["expected"] is not None and c["command"] == r["expected"]))
    return np.array(x, float).reshape(-1, len(FEATURES) + 1), np.array(y, float)


def fit(x: np.ndarray, y: np.ndarray, negative_weight: float, l2: float = 1.0) -> np.ndarray:
    """Weighted, L2-penalised logistic regression (the bias is not penalised)."""
    w = np.where(y > 0, 1.0, negative_weight)
    penalty = np.r_[np.full(x.shape[1] - 1, l2), 1e-6]
    beta = np.zeros(x.shape[1])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-x @ beta))
        grad = x.T @ (w * (p - y)) + penalty * beta
        hess = (x * (w * p * (1 - p))[:, None]).T @ x + np.diag(penalty)
        step = np.linalg.solve(hess, grad)
        beta -= step
        if np.abs(step).max() < 1e-9:
            break
    return beta


def decide(r: dict, beta: np.ndarray, threshold: float = 0.5):
    """The engine's decision for a measured item, under weights ``beta``."""
    if r["direct"]:
        return r["command"]
    weights = dict(zip(FEATURES, beta[:-1], strict=True))
    best = max(r["candidates"].values(), default=None,
               key=lambda c: fusion.probability(c["features"], weights, beta[-1]))
    if best is None or fusion.probability(best["features"], weights, beta[-1]) < threshold:
        return None
    return best["command"]


def fold_of(speaker: str, k: int = 4) -> int:
    return int(hashlib.sha1(speaker.encode()).hexdigest(), 16) % k


def cross_validate(rows: list[dict], negative_weight: float, k: int = 4) -> list:
    decided = [None] * len(rows)
    for f in range(k):
        beta = fit(*design([r for r in rows if fold_of(r["speaker"], k) != f]), negative_weight)
        for i, r in enumerate(rows):
            if fold_of(r["speaker"], k) == f:
                decided[i] = decide(r, beta)
    return decided


def table(rows: list[dict], columns: dict[str, list]) -> str:
    """Per row (and the totals): accuracy for command rows, false accepts for the others."""
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(rows):
        metric = "acc" if r["expected"] is not None else "FA"
        groups.setdefault(f"{r['row']} {metric}", []).append(i)
        if r["expected"] is None:
            total = "ALL near-miss" if r["kind"] == "near-miss" else (
                "ALL real negatives" if r["source"] not in ("espeak", "flite", "festival", "noise")
                else "ALL synthetic and noise negatives")
            groups.setdefault(f"{total} FA", []).append(i)
        else:
            groups.setdefault("ALL commands acc", []).append(i)
    lines = [f"{'row':<36}{'n':>5}" + "".join(f"{name:>16}" for name in columns)]
    for name in sorted(groups):
        idx = groups[name]
        cells = []
        for decided in columns.values():
            if name.endswith("acc"):
                good = sum(decided[i] == rows[i]["expected"] for i in idx)
            else:
                good = sum(decided[i] is not None for i in idx)
            cells.append(f"{100.0 * good / len(idx):9.1f}% {good:>4}")
        lines.append(f"{name:<36}{len(idx):>5}" + "".join(f"{c:>16}" for c in cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--every", type=int, default=1, help="every N-th tuning item")
    ap.add_argument("--features", type=Path, help="JSON file of measured evidence (read if it exists)")
    ap.add_argument("--negative-weight", type=float, default=4.0)
    ap.add_argument("--window", type=int, help="Whisper encoder window (frames) to measure with")
    args = ap.parse_args(argv)
    if args.features and args.features.exists():
        rows = json.loads(args.features.read_text())
    else:
        rows = measure(args.every, args.window)
        if args.features:
            args.features.write_text(json.dumps(rows))
    beta = fit(*design(rows), args.negative_weight)
    committed = np.array([fusion.WEIGHTS[k] for k in FEATURES] + [fusion.BIAS])
    print(f"{len(rows)} tuning items; fitted weights (fusion.WEIGHTS, fusion.BIAS):")
    print("WEIGHTS = {" + ", ".join(f'"{k}": {b:.3f}' for k, b in zip(FEATURES, beta, strict=False)) + "}")
    print(f"BIAS = {beta[-1]:.3f}")
    print(table(rows, {"committed weights": [decide(r, committed) for r in rows],
                       "fitted (in-fit)": [decide(r, beta) for r in rows],
                       "4-fold CV": cross_validate(rows, args.negative_weight)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
