"""Fidelity benchmark: retarget EVERY humanoid BVH in ../shared/mocap and print the metrics.

    ./run python bench/bench_retarget_fidelity.py [--quick] [--record] [--mocap DIR]

Per file: mean / p95 bone-direction error (deg), skating share of contact frames, penetration
share of frames, root path ratio, satisfactory (``metrics.TARGETS``: <= 3 deg mean, <= 10 deg p95,
<= 2 % skating, <= 1 % penetration, ratio 0.9-1.1), and the same metrics for an in-run NAIVE
baseline (local rotations copied by name into the rig joints, no rest alignment, no direction
correction, unscaled root, no IK). Also the time of parse + retarget + IK + BVH write, and the
non-humanoid refusal (the crab), and per file the worst frame of its
worst bone (``metrics``' ``bone_dir_worst_by_joint``: bone@frame degrees). First it times parse +
retarget + IK + write on a 5,000-frame CMU clip. --quick runs one file per convention and one timing repeat.
At the end: the totals per convention (folder) and, per rig bone, its worst frame over the corpus.
"""
from __future__ import annotations

import argparse
import glob
import os
import sys
import tempfile
import time

import numpy as np

from devtools import record
from devtools.paths import MOCAP
from voice_anim.errors import MappingError
from voice_anim.motion import bvh, contacts
from voice_anim.motion import rotations as rot
from voice_anim.motion.mapping import resolve_mapping
from voice_anim.motion.metrics import TARGETS, evaluate
from voice_anim.motion.retarget import RetargetResult, _Solver, result_to_motion, retarget, source_skeleton
from voice_anim.motion.rig import RIG


def naive(motion) -> tuple[RetargetResult, object, object]:
    m = bvh.normalize(motion)
    mp = resolve_mapping(m, "auto")
    lq = m.local_rotations()
    idx = {n: i for i, n in enumerate(m.names)}
    solver = _Solver(RIG)
    F = m.n_frames
    world_q = np.empty((F, 16, 4))
    local = np.empty((F, 16, 4))
    for j, joint in enumerate(RIG.joints):
        L = lq[:, idx[mp.joints[joint.name]]]
        P = rot.qmul(rot.qmul(rot.qconj(solver.rest_q[j]), L), solver.rest_q[j])
        e = rot.qto_euler(P, joint.rotation_order) * np.array([a in joint.dof for a in joint.rotation_order])
        local[:, j] = rot.qfrom_euler(e, joint.rotation_order)
        p = RIG.parents[j]
        world_q[:, j] = solver.world_from_local(j, None if p < 0 else world_q[:, p], local[:, j])
    src = source_skeleton(m, mp, RIG)
    root = src.heads[:, 0]
    heads, tails = solver.fk(root, world_q)
    feet = [RIG.index("Left_Foot"), RIG.index("Right_Foot")]
    c = contacts.detect_contacts(src.heads[:, feet], m.frame_time, src.body_height)
    res = RetargetResult(RIG.names, m.frame_time, local, np.zeros((F, 16, 3)), root, heads, c, mp,
                         {}, [], world_q, tails, motion.path, src.rest_used, 1.0)
    res.metrics = evaluate(m, res, mp, source=src)
    return res


def speed_table(mocap: str, repeats: int = 3) -> None:
    """parse + retarget + IK + write on a 5,000-frame CMU clip (02_10 played forth and back)."""
    src = bvh.read_bvh(os.path.join(mocap, "cmu", "02_10.bvh"))
    idx = np.concatenate([np.arange(src.n_frames), np.arange(src.n_frames - 2, 0, -1)])[:5000]
    tmp = tempfile.mkdtemp(prefix="bench_speed_")
    path = os.path.join(tmp, "cmu_5000.bvh")
    bvh.write_bvh(path, src.subset_frames(idx))
    size = os.path.getsize(path) / 1e6
    rows = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        m = bvh.read_bvh(path)
        t1 = time.perf_counter()
        r = retarget(m)
        t2 = time.perf_counter()
        bvh.write_bvh(os.path.join(tmp, "out.bvh"), result_to_motion(r))
        t3 = time.perf_counter()
        naive(m)
        t4 = time.perf_counter()
        rows.append((t1 - t0, t2 - t1, t3 - t2, t3 - t0, t4 - t3))
    best = np.min(np.array(rows), axis=0)
    print(f"SPEED on a {m.n_frames}-frame CMU clip ({size:.1f} MB), best of {repeats}:")
    print(f"  parse {best[0] * 1000:6.0f} ms | retarget+IK+metrics {best[1] * 1000:6.0f} ms | "
          f"write {best[2] * 1000:6.0f} ms | TOTAL {best[3] * 1000:6.0f} ms "
          f"({m.n_frames / best[3]:.0f} frames/s) | naive baseline retarget {best[4] * 1000:6.0f} ms")
    print()


def humanoid_files(root: str, quick: bool) -> list[str]:
    files = sorted(glob.glob(os.path.join(root, "*", "*.bvh")))
    if quick:
        seen, out = set(), []
        for f in files:
            conv = os.path.basename(os.path.dirname(f))
            if conv not in seen:
                seen.add(conv)
                out.append(f)
        return out
    return files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--mocap", default=str(MOCAP))
    args = ap.parse_args(argv)
    speed_table(args.mocap, 1 if args.quick else 3)
    files = humanoid_files(args.mocap, args.quick)
    hdr = (f"{'file':44} {'frames':>6} {'ms':>6} | {'mean':>5} {'p95':>5} {'skate':>6} {'pen':>6} "
           f"{'path':>5} {'twist':>5} {'ok':>3} | naive: {'mean':>5} {'p95':>5} {'skate':>6} {'pen':>6} {'path':>5} "
           f"{'twist':>5} {'ok':>3}")
    print(hdr)
    print("-" * len(hdr))
    rows, nrows, refused, named = [], [], [], []
    tmp = tempfile.mkdtemp(prefix="bench_rt_")
    for f in files:
        rel = os.path.relpath(f, args.mocap)
        t0 = time.perf_counter()
        try:
            motion = bvh.read_bvh(f)
            res = retarget(motion)
            bvh.write_bvh(os.path.join(tmp, "out.bvh"), result_to_motion(res))
        except MappingError as exc:
            refused.append((rel, str(exc)))
            print(f"{rel:44} REFUSED: {str(exc)[:150]}...")
            continue
        ms = (time.perf_counter() - t0) * 1000
        mt = res.metrics
        nv = naive(motion).metrics
        rows.append(mt)
        nrows.append(nv)
        named.append((rel, mt))

        def fmt(x):
            return (f"{x['bone_dir_mean_deg']:5.2f} {x['bone_dir_p95_deg']:5.1f} {100 * x['skate_share']:5.1f}% "
                    f"{100 * x['penetration_share']:5.1f}% {x['root_path_ratio']:5.2f} "
                    f"{x['orientation_mean_deg']:5.1f} "
                    f"{'yes' if x['satisfactory'] else 'NO':>3}")
        worst_bone, worst = max(mt["bone_dir_worst_by_joint"].items(), key=lambda kv: kv[1]["deg"])
        print(f"{rel[:44]:44} {mt['frames']:6d} {ms:6.0f} | {fmt(mt)} | naive: {fmt(nv)} | worst "
              f"{worst_bone}@{worst['frame']} {worst['deg']:.0f}")

    def totals(rs, label):
        if not rs:
            return
        frames = np.array([r["frames"] for r in rs], float)
        cf = np.array([r["contact_frames"] for r in rs], float)
        mean = np.average([r["bone_dir_mean_deg"] for r in rs], weights=frames)
        p95w = np.max([r["bone_dir_p95_deg"] for r in rs])
        skate = np.sum([r["skate_share"] * r["contact_frames"] for r in rs]) / max(cf.sum(), 1)
        pen = np.average([r["penetration_share"] for r in rs], weights=frames)
        ratios = [r["root_path_ratio"] for r in rs]
        bad = sum(not r["satisfactory"] for r in rs)
        orient = np.average([r["orientation_mean_deg"] for r in rs], weights=frames)
        print(f"{label:10} files {len(rs):3d}  frame-weighted mean {mean:5.2f} deg | worst file p95 "
              f"{p95w:5.1f} deg | skating {100 * skate:5.2f}% of {int(cf.sum())} contact frames | "
              f"penetration {100 * pen:5.2f}% | path ratio {min(ratios):.2f}-{max(ratios):.2f} | "
              f"unsatisfactory {bad} | twist (info) {orient:4.1f} deg")
    print()
    print("TOTALS (targets: mean <= %.0f deg, p95 <= %.0f deg, skate <= %.0f%%, penetration <= %.0f%%, ratio %.1f-%.1f)"
          % (TARGETS["bone_dir_mean_deg"], TARGETS["bone_dir_p95_deg"], 100 * TARGETS["skate_share"],
             100 * TARGETS["penetration_share"], *TARGETS["root_path_ratio"]))
    totals(rows, "retarget")
    totals(nrows, "naive")
    print(f"refused (non-humanoid): {len(refused)}")
    for rel, msg in refused:
        print(f"  {rel}: {msg}")
    per_convention(named, refused)
    worst_per_bone(named)
    return 0


def per_convention(named, refused) -> None:
    """Frame-weighted mean, worst-file p95, unsatisfactory and refused files per folder."""
    print()
    print(f"PER CONVENTION  {'folder':22} {'files':>5} {'mean':>6} {'worst p95':>9} {'unsat':>5} {'refused':>7}")
    folders = sorted({rel.split(os.sep)[0] for rel, _ in named} | {rel.split(os.sep)[0] for rel, _ in refused})
    for folder in folders:
        ms = [mt for rel, mt in named if rel.split(os.sep)[0] == folder]
        n_ref = sum(rel.split(os.sep)[0] == folder for rel, _ in refused)
        if ms:
            mean = np.average([m["bone_dir_mean_deg"] for m in ms], weights=[m["frames"] for m in ms])
            p95 = max(m["bone_dir_p95_deg"] for m in ms)
            bad = sum(not m["satisfactory"] for m in ms)
            print(f"{'':16}{folder:22} {len(ms):5d} {mean:6.2f} {p95:9.1f} {bad:5d} {n_ref:7d}")
        else:
            print(f"{'':16}{folder:22} {0:5d} {'-':>6} {'-':>9} {'-':>5} {n_ref:7d}")


def worst_per_bone(named) -> None:
    """Per rig bone, the worst frame over the corpus (file@frame, degrees) and its mean error."""
    print()
    print(f"WORST FRAME PER BONE  {'bone':16} {'deg':>6}  {'file@frame':50} {'mean over files':>15}")
    for bone in RIG.names:
        rel, mt = max(named, key=lambda rm: rm[1]["bone_dir_worst_by_joint"][bone]["deg"])
        w = mt["bone_dir_worst_by_joint"][bone]
        mean = np.mean([m["bone_dir_mean_by_joint"][bone] for _, m in named])
        print(f"{'':22}{bone:16} {w['deg']:6.1f}  {rel + '@' + str(w['frame']):50} {mean:15.2f}")


if __name__ == "__main__":
    sys.exit(record.run_main(main, "bench_retarget_fidelity", "./run python bench/bench_retarget_fidelity.py"))
