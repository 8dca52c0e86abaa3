"""The label-fit check and the stitched sidebar pictures of ``drive.py`` (./run test-blender).

Blender gives Python no list of the labels it drew, so the panels draw their text through
``panels/text.py`` (``Fit``), which, while recording (``start_recording``, turned on here only),
keeps every text with the width its column has (modelled from ``context.region.width``, the UI
scale and Blender's layout margins) and its width measured with ``blf.dimensions`` in the UI
font at the UI scale. :func:`verdict` checks every record: measured <= available.

:func:`stitch` puts the tour's page screenshots of the sidebar region into one tall picture
(ImageMagick ``convert``), at the scroll offsets the tour measured.
"""
from __future__ import annotations

import subprocess


def verdict(records: list[dict]) -> dict:
    """{"checked": n, "truncated": [...], "tightest": [...]} of the recorded texts."""
    seen = {}
    for r in records:
        seen[(r["panel"], r["kind"], r["text"], r["available"])] = r
    unique = list(seen.values())
    truncated = [r for r in unique if r["text"].strip() and r["measured"] > r["available"]]
    tight = sorted((r for r in unique if r["text"].strip()),
                   key=lambda r: r["available"] - r["measured"])[:5]
    return {"checked": len(unique), "truncated": truncated,
            "tightest": [f"{r['panel']}/{r['kind']} {r['text']!r}: {r['measured']} of "
                         f"{r['available']} px" for r in tight],
            "panels": sorted({r["panel"] for r in unique})}


def describe(result: dict) -> str:
    bad = result["truncated"]
    head = (f"{result['checked']} texts in {len(result['panels'])} panels "
            f"({', '.join(result['panels'])}) measured; {len(bad)} wider than their column")
    if bad:
        return head + ": " + "; ".join(f"{r['panel']}/{r['kind']} {r['text']!r} "
                                       f"{r['measured']} > {r['available']} px" for r in bad[:12])
    return head + "; tightest: " + "; ".join(result["tightest"][:3])


def stitch(pages: list[tuple[str, float]], box: tuple[int, int, int, int], out: str) -> str:
    """One picture of the sidebar from page screenshots: ``pages`` are (file, scroll offset in
    pixels from the top), ``box`` (left, top, width, height) the region in the screenshots."""
    left, top, width, height = box
    total = int(max(off for _, off in pages)) + height
    cmd = ["convert", "-size", f"{width}x{total}", "xc:#303030"]
    for path, off in pages:
        cmd += ["(", path, "-crop", f"{width}x{height}+{left}+{top}", "+repage", ")",
                "-geometry", f"+0+{int(off)}", "-composite"]
    cmd.append(out)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    return "" if proc.returncode == 0 else proc.stderr.strip()[-300:]
