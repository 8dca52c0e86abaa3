#!/bin/bash
# Runs INSIDE the chroot (run.sh copies it to /va/inner.sh). One step per call:
#   inner.sh install   install /va/voice_anim.zip into the isolated profile /va/profile
#   inner.sh batch     the documented `blender -b` batch retarget of /va/mocap/*.bvh
#   inner.sh window    Blender in an Xvfb window, driven by /va/drive.py (+ the ALSA microphone)
# Output: /va/out (logs, .blend files, screenshots, result.json).
set -uo pipefail

export HOME=/va/home
export BLENDER_USER_RESOURCES=/va/profile     # the isolated profile: config, extensions
export LANG=C.UTF-8
mkdir -p "$HOME" /va/out
EXT=bl_ext.user_default.voice_anim
cd /va
# Blender writes a backtrace here when it crashes: keep it with the step's output.
rm -f /tmp/blender.crash.txt
trap '[ -f /tmp/blender.crash.txt ] && cp /tmp/blender.crash.txt "/va/out/${STEP_NAME:-step}.blender.crash.txt"' EXIT
STEP_NAME="${1:-}"

case "${1:-}" in
  install)
    rm -rf /va/profile && mkdir -p /va/profile
    blender --version | head -1
    blender -b --factory-startup --command extension install-file -r user_default -e /va/voice_anim.zip \
      || exit 1
    # Preferences for the window run: the extension enabled, no splash (no first-run screen).
    blender -b --python-exit-code 1 --python-expr "
import bpy, addon_utils, sys
if '$EXT' not in bpy.context.preferences.addons:
    addon_utils.enable('$EXT', default_set=True, handle_error=None)
assert '$EXT' in bpy.context.preferences.addons, 'the extension is not enabled'
import $EXT as ext
print('VOICE_ANIM_INSTALLED', ext.__file__, sys.version.split()[0])
bpy.context.preferences.view.show_splash = False
bpy.ops.wm.save_userpref()
" ;;
  batch)
    # The route of operators/motion/batch.py's docstring and the README ("Batch retargeting"),
    # with the extension installed: import bl_ext.user_default.voice_anim... in `blender -b`.
    rc=0
    for bvh in /va/mocap/*.bvh; do
      stem="$(basename "$bvh" .bvh)"
      rm -f "/va/out/$stem.blend"
      blender -b --factory-startup --python-exit-code 1 --python-expr "
import time
t = time.perf_counter()
from $EXT.voice_anim.motion import bvh, retarget
from $EXT.operators.motion import batch
res = retarget.retarget(bvh.read_bvh('$bvh'))
batch.export_results([res], ['/va/out/$stem.blend'], 'blend')
print('VOICE_ANIM_BATCH', '$stem', round(time.perf_counter() - t, 2), 's')
" || rc=$?
      [ -s "/va/out/$stem.blend" ] || { echo "no /va/out/$stem.blend written"; rc=${rc:-1}; [ $rc -eq 0 ] && rc=1; }
    done
    exit $rc ;;
  verify-blend)
    # Open each written .blend in the real binary: one scene, a character, its action.
    for f in /va/out/*.blend; do
      blender -b --factory-startup --python-exit-code 1 "$f" --python-expr "
import bpy
arms = [o for o in bpy.data.objects if o.type == 'ARMATURE']
assert arms, 'no armature in the file'
acts = list(bpy.data.actions)
assert acts, 'no action in the file'
s = bpy.context.scene
print('VOICE_ANIM_BLEND', bpy.data.filepath, 'armatures', len(arms), 'actions', len(acts),
      'frames', s.frame_start, s.frame_end, 'fps', s.render.fps)
" || exit 1
    done ;;
  window)
    shift
    if [ -f /va/mic.raw ]; then
      # The microphone: ALSA's default capture device reads the demo recording (raw 16 kHz mono
      # s16), so PortAudio and sounddevice really read it (the file plugin's infile).
      cat > "$HOME/.asoundrc" <<'EOF'
pcm.!default {
  type file
  slave.pcm null
  file /dev/null
  infile "/va/mic.raw"
  format raw
}
EOF
    else
      rm -f "$HOME/.asoundrc"
    fi
    # Mesa's software GL; a window as large as the screen, no window manager needed.
    export LIBGL_ALWAYS_SOFTWARE=1
    timeout -k 10 "${VOICE_ANIM_WINDOW_TIMEOUT:-900}" \
      xvfb-run -a -s "-screen 0 1600x1000x24 -nolisten tcp" \
      blender --enable-event-simulate --no-window-focus --window-geometry 0 0 1600 1000 \
        --python /va/drive.py -- --out /va/out/window "$@"
    ;;
  *) echo "usage: inner.sh install|batch|verify-blend|window"; exit 2 ;;
esac
