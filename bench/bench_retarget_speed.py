"""Speed of retargeting, ours vs Blender's own route, measured side by side in one run.

Routes, on a CMU clip of about 5,000 frames (the goal's size). The corpus has no CMU file that
long, so by default the bench writes a temporary BVH of ``--frames`` (5000) frames from the
largest CMU file (``cmu/02_10.bvh``, 2646 frames, 1.9 MB): its hierarchy and its own frame lines,
played forwards then backwards (ping-pong, so the motion has no jump), 3.7 MB. Both routes read
that same file. ``--frames 0`` uses the file as it is.

(a) **Blender's route** (the baseline): ``bpy.ops.import_anim.bvh``, then Copy Rotation
    constraints (world space) from every mapped source bone onto the 16-bone Voice Anim rig plus
    Copy Location on the Hip, then ``bpy.ops.nla.bake(visual_keying=True)`` over all frames.
(b1) **ours, headless**: parse + retarget + foot contacts + leg IK + write a 16-joint BVH
    (``voice_anim`` core only, no bpy involved), what a user runs to get a retargeted file
    (``RetargetOptions(compute_metrics=False)``).
(b1') the same with the fidelity metrics computed too (what the CLI does for its report).
(b2) **ours, into Blender**: parse + retarget + IK + bulk-write one Action (51 F-curves) on the
    same rig, plus its NLA track (``operators/motion/clip_io.py: add_clip``).
(c) **key writing alone**, the same retargeted clip written into an Action: bulk
    ``foreach_set`` (``operators/keys.py``) vs a ``pose_bone.keyframe_insert`` loop.

The routes run interleaved, so load on the shared machine hits them alike. Both sides build
the rig before the clock starts (the rig is common to both routes); the
baseline's rig has no Limit Rotation constraints, so its bake evaluates only the 17 copy
constraints (the conservative choice: it makes the baseline faster, never ours). Each
timing is the best of ``--repeat`` runs (the machine is shared; best-of is the least noisy).
Ratios are baseline seconds / our seconds; the goals are >= 15x for (a)/(b1) (issue 14, long
CMU takes) and >= 10x for (c).

    ./run python bench/bench_retarget_speed.py            # full run
    ./run python bench/bench_retarget_speed.py --quick    # smoke run on a short clip
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

from devtools.paths import MOCAP, ROOT

PACKAGE = "voice_anim_addon"


def load_addon():
    """Import the repository as the add-on package (by path; no install, no registration)."""
    spec = importlib.util.spec_from_file_location(PACKAGE, ROOT / "__init__.py",
                                                  submodule_search_locations=[str(ROOT)])
    pkg = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = pkg
    spec.loader.exec_module(pkg)
    return pkg


def largest_cmu(folder: Path) -> Path:
    files = sorted(folder.glob("*.bvh"), key=lambda p: p.stat().st_size)
    if not files:
        raise SystemExit(f"no CMU BVH files in {folder}")
    return files[-1]


def looped_clip(src: Path, frames: int, out: Path) -> Path:
    """Write ``out``: ``src``'s HIERARCHY and header with ``frames`` of its own frame lines,
    played forwards then backwards (ping-pong) as often as needed. Lines are copied verbatim."""
    lines = src.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip().upper().startswith("FRAME TIME"))
    head, rows = lines[:k + 1], [ln for ln in lines[k + 1:] if ln.strip()]
    order = list(range(len(rows))) + list(range(len(rows) - 2, 0, -1))
    picked = [rows[order[i % len(order)]] for i in range(frames)]
    fi = next(i for i, ln in enumerate(head) if ln.strip().upper().startswith("FRAMES"))
    head[fi] = f"Frames: {frames}"
    out.write_text("\n".join(head + picked) + "\n")
    return out


def best_of(n: int, fn, setup=None):
    best, out = float("inf"), None
    for _ in range(n):
        if setup is not None:
            setup()
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def reset_scene(bpy):
    bpy.ops.wm.read_factory_settings(use_empty=True)


def make_rig(bpy, addon, name="Target", limits=True):
    from importlib import import_module
    character = import_module(PACKAGE + ".operators.motion.character")
    return character.build_character(bpy.context, name, with_body=False, with_limits=limits)


def blender_route(bpy, addon, path: Path, mapping, limits: bool = False) -> tuple[float, int]:
    """Import + Copy Rotation/Location constraints + visual-keying bake; returns (s, frames)."""
    reset_scene(bpy)
    rig = make_rig(bpy, addon, limits=limits)  # default no Limit Rotation: the faster baseline
    ctx = bpy.context
    t0 = time.perf_counter()
    assert bpy.ops.import_anim.bvh(filepath=str(path)) == {'FINISHED'}
    src = ctx.active_object
    lo, hi = (int(round(v)) for v in src.animation_data.action.frame_range)
    for target, source in mapping.joints.items():
        pb = rig.pose.bones[target]
        con = pb.constraints.new('COPY_ROTATION')
        con.target, con.subtarget = src, source
        if target == "Hip":
            con = pb.constraints.new('COPY_LOCATION')
            con.target, con.subtarget = src, source
    for obj in ctx.selected_objects:
        obj.select_set(False)
    rig.select_set(True)
    ctx.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode='POSE')
    assert bpy.ops.nla.bake(frame_start=lo, frame_end=hi, only_selected=False, visual_keying=True,
                            clear_constraints=True, bake_types={'POSE'}) == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')
    seconds = time.perf_counter() - t0
    return seconds, hi - lo + 1


def ours_bvh(path: Path, out: Path, metrics: bool = False):
    from voice_anim_addon.voice_anim.motion import bvh, retarget
    motion = bvh.read_bvh(path)
    res = retarget.retarget(motion, options=retarget.RetargetOptions(compute_metrics=metrics))
    bvh.write_bvh(out, retarget.result_to_motion(res))
    return res


def ours_action(bpy, path: Path, rig):
    from voice_anim_addon.operators.motion.clip_io import add_clip
    from voice_anim_addon.voice_anim.motion import bvh, retarget
    motion = bvh.read_bvh(path)
    res = retarget.retarget(motion, options=retarget.RetargetOptions(compute_metrics=False))
    return add_clip(rig, res, path.stem, bpy.context.scene, str(path), update_duration=False)


def keys_bulk(bpy, rig, res):
    from voice_anim_addon.operators.motion.clip_io import write_result_action
    return write_result_action(rig, res, "bulk", 1)


def keys_insert_loop(bpy, rig, res):
    """The slow path: set each pose bone per frame and call keyframe_insert."""
    from voice_anim_addon.operators import keys
    from voice_anim_addon.operators.motion.clip_io import pose_channels
    action = keys.new_action("insert_loop", slot_name=rig.name)
    keys.assign_action(rig, action)
    channels = pose_channels(res, rig)
    targets = []
    for data_path, _n, values, group in channels:
        bone = data_path.split('"')[1]
        prop = data_path.rsplit(".", 1)[1]
        targets.append((rig.pose.bones[bone], prop, values, group))
    for f in range(res.n_frames):
        for pb, prop, values, group in targets:
            setattr(pb, prop, values[f])
            pb.keyframe_insert(prop, frame=1 + f, group=group)
    return action


def count_keys(action):
    from voice_anim_addon.operators import keys
    return sum(len(fc.keyframe_points) for fc in keys.action_fcurves(action))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short clip, one repeat (smoke run)")
    ap.add_argument("--file", type=Path, default=None, help="BVH file (default: largest CMU file)")
    ap.add_argument("--repeat", type=int, default=None, help="repeats per timing (best of)")
    ap.add_argument("--frames", type=int, default=None,
                    help="loop the clip (ping-pong) to this many frames in a temporary file "
                         "(default 5000, --quick and --file: 0 = the file as it is)")
    args = ap.parse_args(argv)
    repeat = args.repeat or (1 if args.quick else 5)
    path = args.file or (MOCAP / "cmu" / "09_03.bvh" if args.quick else largest_cmu(MOCAP / "cmu"))
    if not path.is_file():
        print(f"bench_retarget_speed: {path} not found (the shared mocap corpus)", file=sys.stderr)
        return 2
    n_frames = args.frames if args.frames is not None else (0 if (args.quick or args.file) else 5000)
    with tempfile.TemporaryDirectory() as clip_dir:
        label = path.relative_to(MOCAP) if MOCAP in path.parents else path
        if n_frames > 0:
            path = looped_clip(path, n_frames, Path(clip_dir) / f"{path.stem}_x{n_frames}.bvh")
            label = f"{label} looped (ping-pong) to {n_frames} frames"
        return run(args, repeat, path, label)


def run(args, repeat: int, path: Path, label) -> int:

    import bpy
    addon = load_addon()
    from voice_anim_addon.voice_anim.motion import bvh, retarget
    from voice_anim_addon.voice_anim.motion import mapping as mapping_mod

    motion = bvh.read_bvh(path)
    mp = mapping_mod.resolve_mapping(bvh.normalize(motion), "auto")
    print(f"file: {label}  "
          f"{motion.n_frames} frames, {len(motion.joints)} joints, {path.stat().st_size / 1e6:.2f} MB; "
          f"best of {repeat}; bpy {bpy.app.version_string}")

    # The routes run interleaved (a, a', b1, b2, a, a', ...) so a load spike on the shared
    # machine hits every route alike; each keeps its best run.
    t_blender = t_limits = t_b1 = t_b1m = t_b2 = float("inf")
    frames, res = 0, None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.bvh"
        for _ in range(repeat):
            s, frames = blender_route(bpy, addon, path, mp)
            t_blender = min(t_blender, s)
            t_limits = min(t_limits, blender_route(bpy, addon, path, mp, limits=True)[0])
            s, res = best_of(1, lambda: ours_bvh(path, out))
            t_b1 = min(t_b1, s)
            t_b1m = min(t_b1m, best_of(1, lambda: ours_bvh(path, out, metrics=True))[0])
            reset_scene(bpy)
            rig = make_rig(bpy, addon)
            s, _ = best_of(1, lambda rig=rig: ours_action(bpy, path, rig))
            t_b2 = min(t_b2, s)
    rows = [("(a) Blender: import_anim.bvh + Copy Rot/Loc + nla.bake visual", t_blender, None),
            ("(a') same onto our character (with its Limit Rotation constraints)", t_limits, "info"),
            ("(b1) ours: parse + retarget + IK + write BVH (core)", t_b1, t_blender),
            ("(b1') same + fidelity metrics (as the CLI, for its report)", t_b1m, t_blender),
            ("(b2) ours: parse + retarget + IK + bulk keys into an Action", t_b2, t_blender)]

    # (c) key writing only, same clip
    reset_scene(bpy)
    rig = make_rig(bpy, addon)
    t_bulk, bulk_action = best_of(repeat, lambda: keys_bulk(bpy, rig, res))
    n_keys = count_keys(bulk_action)
    loop_res = res
    loop_frames = res.n_frames
    t_loop, loop_action = best_of(1, lambda: keys_insert_loop(bpy, rig, loop_res))
    assert count_keys(loop_action) == n_keys, (count_keys(loop_action), n_keys)

    print()
    print(f"{'route':66s} {'seconds':>9s} {'ms/frame':>9s} {'speed-up':>9s}")
    print("-" * 96)
    for label, sec, base in rows:
        ratio = "baseline" if base is None else ("(info)" if base == "info" else f"{base / sec:8.1f}x")
        print(f"{label:66s} {sec:9.3f} {1000 * sec / frames:9.3f} {ratio:>9s}")
    print()
    print(f"{'key writing (' + str(n_keys) + ' keys, ' + str(loop_frames) + ' frames)':66s} "
          f"{'seconds':>9s} {'us/key':>9s} {'speed-up':>9s}")
    print("-" * 96)
    print(f"{'(c0) pose_bone.keyframe_insert loop':66s} {t_loop:9.3f} {1e6 * t_loop / n_keys:9.2f} {'baseline':>9s}")
    print(f"{'(c1) bulk: keyframe_points.add + foreach_set + update':66s} {t_bulk:9.3f} "
          f"{1e6 * t_bulk / n_keys:9.2f} {t_loop / t_bulk:8.1f}x")
    # where our time goes (each stage best of --repeat, same clip)
    from voice_anim_addon.operators.motion.clip_io import add_clip
    from voice_anim_addon.voice_anim.motion import bvh as bvh_mod
    opts = retarget.RetargetOptions(compute_metrics=False)
    t_parse, parsed = best_of(repeat, lambda: bvh_mod.read_bvh(path))
    t_ret, res2 = best_of(repeat, lambda: retarget.retarget(parsed, options=opts))
    t_ret_m, _ = best_of(repeat, lambda: retarget.retarget(parsed))
    with tempfile.TemporaryDirectory() as tmp:
        t_write, _ = best_of(repeat, lambda: bvh_mod.write_bvh(Path(tmp) / "o.bvh",
                                                               retarget.result_to_motion(res2)))
    t_clip, _ = best_of(repeat, lambda: add_clip(rig, res2, "stage", bpy.context.scene,
                                                  update_duration=False))
    print()
    print(f"{'stage':66s} {'seconds':>9s} {'ms/frame':>9s}")
    print("-" * 96)
    for label, sec in (("read_bvh (parse)", t_parse),
                       ("retarget (rest alignment, DOF, contacts, leg IK; no metrics)", t_ret),
                       ("retarget with the fidelity metrics", t_ret_m),
                       ("result_to_motion + write_bvh", t_write),
                       ("add_clip (bulk keys into a new Action + NLA track)", t_clip)):
        print(f"{label:66s} {sec:9.3f} {1000 * sec / frames:9.3f}")
    print()
    goal = lambda r, x=15: "met" if r >= x else "NOT met"  # noqa: E731
    print(f"goal parse+retarget+IK+BVH >= 15x Blender's route: {t_blender / t_b1:.1f}x -> {goal(t_blender / t_b1)}")
    print(f"     (with the metrics, as the CLI: {t_blender / t_b1m:.1f}x; "
          f"into a Blender Action: {t_blender / t_b2:.1f}x -> {goal(t_blender / t_b2)})")
    print(f"goal bulk keys >= 10x keyframe_insert loop:        {t_loop / t_bulk:.1f}x -> "
          f"{goal(t_loop / t_bulk, 10)}")
    if path.stat().st_size < 1_000_000:
        print("note: the speed goal is defined on a CMU file over 1 MB; this clip is smaller "
              "(smoke run), where fixed costs dominate")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # bpy can hang in its exit handlers; the table is printed, leave now
