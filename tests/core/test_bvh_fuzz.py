"""Fuzz the BVH reader: garbage never hangs or crashes it, it raises BVHError or parses."""
import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from devtools.paths import MOCAP
from voice_anim.errors import BVHError
from voice_anim.motion import bvh

# VOICE_ANIM_FUZZ_EXAMPLES=5000 for a long run; the default keeps the test file fast
N = int(os.environ.get("VOICE_ANIM_FUZZ_EXAMPLES", "150"))
SEED = (MOCAP / "cmu" / "09_01.bvh").read_text(encoding="utf-8")[:6000]
TOKENS = ["HIERARCHY", "ROOT", "JOINT", "End", "Site", "{", "}", "OFFSET", "CHANNELS", "6", "3",
          "0", "-1.5", ".25", "nan", "inf", "1e999", "Xrotation", "Yposition", "MOTION", "Frames:",
          "Frame", "Time:", "\n", "\r\n", "\t", " ", "99999999999", "-3", "Zrotation"]


def _check(text):
    try:
        m = bvh.read_bvh(text)
    except BVHError as e:
        assert e.line is None or e.line >= 1
        return
    assert m.channel_data.ndim == 2
    assert np.isfinite(m.channel_data).all()
    m.world_positions()


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.sampled_from(TOKENS), max_size=200).map(" ".join))
def test_token_soup(text):
    _check("HIERARCHY\n" + text)


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(0, len(SEED) - 1), st.integers(0, 400), st.text(max_size=30))
def test_mutated_real_file(pos, cut, insert):
    _check(SEED[:pos] + insert + SEED[pos + cut:])


@settings(max_examples=max(1, N // 2), deadline=None, suppress_health_check=list(HealthCheck))
@given(st.binary(max_size=2000))
def test_random_bytes(data):
    _check(data)
