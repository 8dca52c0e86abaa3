#!/usr/bin/env bash
# ./run test-blender: the extension in a real Blender binary, headless and in a real X window.
#
#   scripts/blender_window/run.sh [--suite trixie|sid] [--zip FILE] [--bvh FILE] [--wav FILE]
#                                 [--frames N] [--no-voice] [--no-window] [--strip-wheels]
#
# In a Debian chroot (chroot.sh: trixie = Blender 4.3 on Python 3.13, sid = Blender 5.x on
# Python 3.14), one step after the other, each timed:
#   install   blender -b --command extension install-file -r user_default -e ZIP, into an
#             isolated profile (BLENDER_USER_RESOURCES=/va/profile inside the chroot)
#   batch     the documented `blender -b --factory-startup --python-exit-code 1 --python-expr`
#             batch retarget of a CMU file to .blend (rc 0 and the file written)
#   verify    the .blend opens in the real binary with an armature and an action
#   window    Blender under Xvfb driven by drive.py (sidebar tab, characters, typed commands,
#             Run Live ended with Enter and with ESC, obstacle mid-run, UI scale 1.5, and a
#             demo recording played as the ALSA microphone)
# Output: out/blender-window/<suite>/ in the checkout: summary.json (every step and check with
# its time), result.json of the window run, the screenshots, the logs and the .blend.
# --strip-wheels installs a copy of the zip without its bundled wheels (and without the manifest's
# `wheels` list): for Blender on Python 3.14 (sid), which refuses the cp311/cp313 wheels, so the
# rest of the workflow can still be seen there; the summary says so ("zip_modified").
# Exit status 0 when every step and check passed (expected failures, flagged in the summary,
# do not count), else 1. Needs root (debootstrap, chroot, mounts).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
SHARED="${VOICE_ANIM_SHARED:-$ROOT/../shared}"
say() { printf '[test-blender] %s\n' "$*" >&2; }
die() { printf '[test-blender] error: %s\n' "$*" >&2; exit 1; }

SUITE=trixie ZIP="" BVH="" WAV="" FRAMES=30 VOICE=1 WINDOW=1 STRIP=0
while [ $# -gt 0 ]; do
  case "$1" in
    --suite) SUITE="$2"; shift 2 ;;
    --zip) ZIP="$2"; shift 2 ;;
    --bvh) BVH="$2"; shift 2 ;;
    --wav) WAV="$2"; shift 2 ;;
    --frames) FRAMES="$2"; shift 2 ;;
    --no-voice) VOICE=0; shift ;;
    --no-window) WINDOW=0; shift ;;
    --strip-wheels) STRIP=1; shift ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) die "unknown option $1 (see --help)" ;;
  esac
done
[ "$(id -u)" -eq 0 ] || die "needs root (debootstrap, chroot and bind mounts)"

if [ -z "$ZIP" ]; then
  ZIP="$(ls -t "$ROOT"/dist/voice_anim-*-linux[_-]x64.zip 2>/dev/null | head -1 || true)"
  [ -n "$ZIP" ] || die "no dist/voice_anim-*-linux_x64.zip: run ./run build first (or --zip)"
fi
[ -f "$ZIP" ] || die "no such zip: $ZIP"
if [ -z "$BVH" ]; then
  BVH="$SHARED/mocap/cmu/02_01.bvh"
  [ -f "$BVH" ] || BVH="$(ls "$SHARED"/mocap/cmu/*.bvh 2>/dev/null | head -1 || true)"
fi
[ -f "$BVH" ] || die "no CMU file (looked in $SHARED/mocap/cmu; set VOICE_ANIM_SHARED or --bvh)"
[ -n "$WAV" ] || WAV="$ROOT/demo/voice/02_go_to_the_target.wav"

OUT="$ROOT/out/blender-window/$SUITE"
[ "$STRIP" = 1 ] && OUT="$OUT-stripped-wheels"
# Everything is written to a work folder outside the checkout and published to OUT at the end
# (./run demo replaces the whole out/ folder; a run must not lose its logs to that).
WORK="$(mktemp -d "${TMPDIR:-/tmp}/voice_anim-test-blender.XXXXXX")"
publish() {
  rm -rf "$OUT"; mkdir -p "$OUT"
  cp -r "$WORK/." "$OUT/"
  rm -rf "$WORK"
}
trap publish EXIT
STEPS="$WORK/steps.tsv"; : > "$STEPS"

t=$SECONDS
CHROOT="$("$HERE/chroot.sh" ensure "$SUITE")"
printf 'chroot\t0\t%s\t%s\n' "$((SECONDS - t))" "$CHROOT" >> "$STEPS"

# Stage everything the chroot needs in /va (the chroot sees nothing of the checkout).
VA="$CHROOT/va"
rm -rf "$VA"; mkdir -p "$VA/mocap" "$VA/out"
if [ "$STRIP" = 1 ]; then
  say "installing a copy of $(basename "$ZIP") WITHOUT its wheels (--strip-wheels)"
  python3 "$HERE/strip_wheels.py" "$ZIP" "$VA/voice_anim.zip"
else
  cp "$ZIP" "$VA/voice_anim.zip"
fi
cp "$HERE/drive.py" "$HERE/drive_export.py" "$HERE/scene_state.py" "$HERE/fit_check.py" "$HERE/inner.sh" "$VA/"
cp "$BVH" "$VA/mocap/"
if [ "$VOICE" = 1 ]; then
  command -v sox >/dev/null 2>&1 || die "sox is needed on the host for the microphone file"
  # raw 16 kHz mono s16, 1 s of silence before and 3 s after (the utterance must end)
  sox "$WAV" -t raw -r 16000 -c 1 -b 16 -e signed-integer "$VA/mic.raw" pad 1 3
fi

step() {  # step NAME CMD... : run in the chroot, log to OUT/NAME.log, record rc and seconds
  local name="$1" rc start; shift
  start=$SECONDS
  say "== $name"
  set +e
  "$HERE/chroot.sh" run "$SUITE" -- /bin/bash /va/inner.sh "$@" > "$WORK/$name.log" 2>&1
  rc=$?
  set -e
  printf '%s\t%s\t%s\t\n' "$name" "$rc" "$((SECONDS - start))" >> "$STEPS"
  say "   $name: rc $rc in $((SECONDS - start)) s (log: ${OUT#"$ROOT"/}/$name.log at the end)"
  return $rc
}

installed=0
step install install && installed=1
if [ $installed = 1 ]; then
  step batch batch && step verify verify-blend || true
  if [ "$WINDOW" = 1 ]; then
    args=(--frames "$FRAMES")
    [ "$VOICE" = 1 ] && args+=(--voice)
    step window window "${args[@]}" || true
  fi
fi

# Bring the results out of the chroot.
[ -d "$VA/out/window" ] && cp -r "$VA/out/window/." "$WORK/"
mkdir -p "$WORK/batch"; cp "$VA"/out/*.blend "$WORK/batch/" 2>/dev/null || true
cp "$VA"/out/*.blender.crash.txt "$WORK/" 2>/dev/null || true

set +e
OUT_REL="${OUT#"$ROOT"/}" python3 - "$WORK" "$SUITE" "$ZIP" "$BVH" "$WAV" "$VOICE" "$WINDOW" "$STRIP" <<'EOF'
import json, os, re, sys
out, suite, zip_, bvh, wav, voice, window, strip = sys.argv[1:]
steps = []
for line in open(os.path.join(out, "steps.tsv")):
    name, rc, secs, extra = (line.rstrip("\n").split("\t") + [""])[:4]
    steps.append({"name": name, "rc": int(rc), "seconds": int(secs), "ok": rc == "0"})
def grep(name, pat):
    try:
        return re.findall(pat, open(os.path.join(out, name + ".log"), errors="replace").read())
    except OSError:
        return []
summary = {"suite": suite, "zip": os.path.basename(zip_), "bvh": os.path.basename(bvh),
           "wav": os.path.basename(wav) if voice == "1" else None, "steps": steps}
ver = grep("install", r"Blender \d+\.\d+\.\d+")
summary["blender"] = ver[0] if ver else None
summary["zip_modified"] = "wheels stripped (--strip-wheels)" if strip == "1" else None
summary["install_errors"] = sorted(set(grep("install", r"(?m)^\w*Error: .*$")))
summary["tracebacks_in_window_log"] = len(grep("window", r"Traceback \(most recent call last\)"))
summary["crashes"] = sorted(f for f in os.listdir(out) if f.endswith(".blender.crash.txt"))
summary["batch_timings"] = grep("batch", r"VOICE_ANIM_BATCH (\S+) (\S+) s")
summary["blend_files"] = sorted(os.listdir(os.path.join(out, "batch"))) if os.path.isdir(os.path.join(out, "batch")) else []
res_path = os.path.join(out, "result.json")
window_result = json.load(open(res_path)) if os.path.exists(res_path) else None
summary["window"] = window_result
failed = [s["name"] for s in steps if not s["ok"]]
# the window step's rc is drive.py's verdict; a missing result.json is a failure too
if window == "1" and "install" not in failed and window_result is None and "window" not in failed:
    failed.append("window (no result.json)")
summary["failed"] = failed + ([f"window:{c}" for c in window_result["failed"]] if window_result else [])
summary["expected_failures"] = window_result.get("expected_failures", []) if window_result else []
summary["ok"] = not failed
json.dump(summary, open(os.path.join(out, "summary.json"), "w"), indent=2)
print(f"\n== test-blender ({suite}, {summary['blender']}):")
for s in steps:
    print(f"  {s['name']:<8} {'ok' if s['ok'] else 'FAILED (rc %d)' % s['rc']:<14} {s['seconds']:>4} s")
for c in (window_result or {}).get("checks", []):
    mark = "ok" if c["ok"] else ("XFAIL" if c.get("expected_failure") else "FAILED")
    print(f"    {c['name']:<18} {mark:<7} {c['seconds']:>6} s  {c['detail'][:150]}")
for e in summary["install_errors"]:
    print("  install log:", e[:300])
if summary["zip_modified"]:
    print("  NOTE: the installed zip was modified:", summary["zip_modified"])
print(f"  summary: {os.path.join(os.environ['OUT_REL'], 'summary.json')}; "
      f"{'PASSED' if summary['ok'] else 'FAILED: ' + ', '.join(failed)}")
sys.exit(0 if summary["ok"] else 1)
EOF
rc=$?
set -e
exit $rc
