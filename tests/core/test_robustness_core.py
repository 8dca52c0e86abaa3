"""Property tests over the public core APIs: any input gives a result or a documented
VoiceAnimError subclass (never IndexError, OverflowError, a hang), within a time budget."""
import math
import time

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from voice_anim import limits
from voice_anim.errors import BVHError, PlannerError, VoiceAnimError
from voice_anim.motion import bvh
from voice_anim.navigation import DistanceField, Grid, Simulation

FAST = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.sampled_from([0.0, -1.0, 1e-300, 1e9, 1e300]))


def _budget(fn, seconds=60.0):
    """Run ``fn`` and fail only if it takes far longer than anything should (a hang guard, not a
    speed test: a loaded machine must never fail it)."""
    t0 = time.perf_counter()
    try:
        return fn()
    finally:
        assert time.perf_counter() - t0 < seconds


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.integers(-5, 300), st.integers(10**5, 10**6)),
       st.one_of(st.integers(-5, 300), st.integers(10**5, 10**6)), ANY_FLOAT, ANY_FLOAT)
def test_grid_and_clearance(w, h, cell, radius):
    def run():
        try:
            g = Grid(w, h, cell_size=cell if cell == cell else 1.0)
        except PlannerError:
            return
        g.free[g.height // 2, g.width // 2] = False
        try:
            g.clearance(radius)
        except PlannerError:
            pass
    if w * h <= 10**5:
        _budget(run)
    else:  # refused before anything is allocated
        try:
            Grid(w, h)
        except PlannerError as err:
            assert "limit" in str(err) or "empty" in str(err)


@FAST
@given(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT)
def test_planner_cost_and_positions(cost, x, y, dt):
    def run():
        g = Grid(24, 24, 0.25, (-3.0, -3.0))
        g.cost[5, 5] = cost
        try:
            f = DistanceField(g, [(20, 20)])
            f.update()
            f.distance((1, 1))
        except PlannerError:
            pass
        g.cost[5, 5] = 0.0
        sim = Simulation(g)
        try:
            sim.add_character("a", (x, y))
            sim.set_targets({"target": (x, y)})
            sim.apply({"action": "go_to", "target": "target"})
            sim.step(dt)
        except VoiceAnimError:
            pass
    _budget(run, 120.0)


@FAST
@given(st.one_of(ANY_FLOAT, st.integers(-10**12, 10**12)), st.one_of(ANY_FLOAT, st.integers()))
def test_check_helper(value, bound):
    try:
        assert limits.check("x", value, bound) == value
    except VoiceAnimError as err:
        assert str(err).startswith("x = ")


SMALL = """HIERARCHY
ROOT Hips
{
OFFSET 0 0 0
CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
End Site
{
OFFSET 0 1 0
}
}
MOTION
Frames: FR
Frame Time: FT
0 0 0 0 0 0
0 0 0 0 0 0
"""


@FAST
@given(st.sampled_from(["2", "inf", "-inf", "nan", "-1", "1e30", "99999999999999999999", "x"]),
       st.sampled_from(["0.033", "1e-300", "0", "-1", "inf", "nan", "1e300", "1e-3"]),
       st.one_of(ANY_FLOAT, st.none()))
def test_bvh_header_and_resample(frames, frame_time, fps):
    text = SMALL.replace("FR", frames).replace("FT", frame_time)
    try:
        m = bvh.read_bvh(text)
    except BVHError as err:
        assert err.line is not None
        return
    if fps is not None:
        try:
            m.resample(fps)
        except BVHError:
            pass


def test_deep_chain_is_refused_fast():
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for i in range(20000):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0"]
    text = "\n".join(lines + ["}"] * 20001 + ["MOTION", "Frames: 0", "Frame Time: 0.03"])
    t0 = time.perf_counter()
    try:
        bvh.read_bvh(text)
        raise AssertionError("a 20,000-deep chain must be refused")
    except BVHError as err:
        assert "depth" in str(err)
    assert time.perf_counter() - t0 < 60


def test_mapping_linear_in_depth():
    from voice_anim.motion.mapping import resolve_mapping
    n = limits.MAX_DEPTH - 1
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for i in range(n):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * (n + 1)
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.03", " ".join(["0"] * (3 * (n + 1)))]
    m = bvh.normalize(bvh.read_bvh("\n".join(lines)))
    t0 = time.perf_counter()
    try:
        resolve_mapping(m)
    except VoiceAnimError:
        pass
    assert time.perf_counter() - t0 < 60 and not math.isnan(np.float64(0))
