"""Corruption fuzzer: real files (BVH from the mocap corpus, the demo WAVs, the demo script, small
zips) mutated by truncation, byte flips, re-encoding and inflated counts. Every outcome is a
result or the entry point's documented error type, within a time budget."""
import io
import json
import re
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from devtools.paths import MOCAP, ROOT
from voice_anim.errors import BVHError, SpeechError
from voice_anim.motion import bvh
from voice_anim.scenario import ScriptError, parse_script
from voice_anim.voice import download, sources

BVH_SEEDS = [MOCAP / "cmu" / "09_01.bvh", MOCAP / "mixamo" / "bvhpython_test_freebvh.bvh"]
WAV_SEEDS = sorted((ROOT / "demo" / "voice").glob("*.wav"))[:3]
SCRIPT = (ROOT / "demo" / "script.json").read_bytes()
BUDGET = 60.0  # seconds per example: a hang guard, far above what any example takes
FAST = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _head(path: Path, frames: int = 40) -> bytes:
    """The file with at most ``frames`` frames (keeps each example fast)."""
    lines = path.read_bytes().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.strip().upper().startswith(b"FRAME TIME"))
    return b"".join(lines[:k + 1 + frames])


BVH_BYTES = [_head(p) for p in BVH_SEEDS if p.exists()]


@st.composite
def mutated(draw, seeds):
    """A seed file mutated: truncated, bytes flipped/inserted, re-encoded, numbers inflated."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["truncate", "flip", "insert", "encode", "inflate", "dup"]))
        if not data:
            break
        at = draw(st.integers(0, len(data) - 1))
        if kind == "truncate":
            data = data[:at]
        elif kind == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif kind == "encode":
            enc = draw(st.sampled_from(["utf-16", "utf-16-be", "utf-32", "latin-1"]))
            data = bytearray(bytes(data).decode("latin-1").encode(enc))
        elif kind == "inflate":  # the first number after `at` becomes huge, negative or odd
            m = re.compile(rb"\d+").search(bytes(data), at)
            if m:
                data[m.start():m.end()] = draw(st.sampled_from(
                    [b"999999999999", b"4294967295", b"-1", b"0", b"1e308", b"inf", b"nan"]))
        else:
            data[at:at] = data[at:at + draw(st.integers(1, 200))]
    return bytes(data)


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    assert time.perf_counter() - t0 < BUDGET


@FAST
@given(mutated(BVH_BYTES))
def test_bvh_corruption(data):
    def run():
        try:
            m = bvh.read_bvh(data, path="fuzz.bvh")
        except BVHError as err:
            assert "\n" not in str(err)
            return
        assert np.isfinite(m.channel_data).all()
    _timed(run)


@FAST
@given(mutated([p.read_bytes()[:6000] for p in WAV_SEEDS]))
def test_wav_corruption(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("wav") / "fuzz.wav"
    path.write_bytes(data)

    def run():
        try:
            x = sources.read_wav(path)
        except SpeechError:
            assert sources.wav_problem(path)
            return
        assert x.dtype == np.int16
    _timed(run)


@FAST
@given(mutated([SCRIPT]))
def test_script_corruption(data):
    def run():
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            return  # load_script refuses it with a ScriptError (tested below)
        try:
            parse_script(text, str(ROOT / "demo" / "script.json"))
        except ScriptError as err:
            assert err.path
    _timed(run)


def test_script_utf16_and_nesting(tmp_path):
    from voice_anim.scenario import load_script
    p = tmp_path / "s.json"
    p.write_bytes(SCRIPT.decode().encode("utf-16"))
    with pytest.raises(ScriptError, match="UTF-16"):
        load_script(p)
    with pytest.raises(ScriptError, match="nesting depth"):
        parse_script("[" * 1500 + "]" * 1500)
    many = {"characters": [{"name": f"c{i}", "at": [0, 0]} for i in range(200)]}
    with pytest.raises(ScriptError, match="over the limit"):
        parse_script(json.dumps(many))


def _zip_bytes(method=zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as z:
        z.writestr("model/am/final.mdl", b"x" * 2000)
        z.writestr("model/graph/HCLr.fst", b"y" * 3000)
        z.writestr("model/conf/mfcc.conf", b"--use-energy=false\n")
    return buf.getvalue()


ZIPS = [_zip_bytes(), _zip_bytes(zipfile.ZIP_STORED)]


@FAST
@given(mutated(ZIPS))
def test_zip_corruption(tmp_path_factory, data):
    d = tmp_path_factory.mktemp("zip")
    (d / "a.zip").write_bytes(data)

    def run():
        try:
            download.safe_extract(d / "a.zip", d / "out")
        except download.DownloadError:
            pass
    _timed(run)


def test_zip_unknown_method_and_encrypted(tmp_path):
    data = bytearray(ZIPS[1])
    # compression method 99 (AES, unknown to zipfile) in every header
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):
        for m in re.finditer(re.escape(sig), bytes(data)):
            off = m.start() + (8 if sig == b"PK\x03\x04" else 10)
            data[off:off + 2] = (99).to_bytes(2, "little")
    (tmp_path / "m.zip").write_bytes(bytes(data))
    with pytest.raises(download.DownloadError):
        download.safe_extract(tmp_path / "m.zip", tmp_path / "o1")
    data = bytearray(ZIPS[1])
    for sig, off in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):  # the "encrypted" flag bit
        for m in re.finditer(re.escape(sig), bytes(data)):
            data[m.start() + off] |= 1
    (tmp_path / "e.zip").write_bytes(bytes(data))
    with pytest.raises(download.DownloadError):
        download.safe_extract(tmp_path / "e.zip", tmp_path / "o2")
