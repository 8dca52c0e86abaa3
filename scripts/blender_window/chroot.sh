#!/usr/bin/env bash
# A Debian chroot with a real Blender binary, Xvfb and ImageMagick, for ./run test-blender.
#
#   chroot.sh ensure [trixie|sid]         create (or reuse) the chroot; prints its path
#   chroot.sh run [trixie|sid] -- CMD...  run CMD inside it with proc/sys/dev bind-mounted;
#                                         the mounts are always removed afterwards
#   chroot.sh path [trixie|sid]           print the chroot's path (no side effects)
#
# Where: ${VOICE_ANIM_CHROOT_DIR:-$HOME/.cache/voice_anim}/chroot-<suite>, or the exact
# directory in VOICE_ANIM_CHROOT (trixie) / VOICE_ANIM_CHROOT_SID (sid). Outside the checkout on
# purpose: the chroot is large (~1.5 GB) and shared by every checkout on the machine.
# Idempotent: a stamp file records a finished chroot with the package list it was built with;
# a half-built chroot (interrupted debootstrap or apt) is resumed, not reused.
# Needs root (debootstrap, chroot, mount). Debian trixie has Blender 4.3 on Python 3.13, sid
# Blender 5.x on Python 3.14.
set -euo pipefail

say() { printf '[chroot] %s\n' "$*" >&2; }
die() { printf '[chroot] error: %s\n' "$*" >&2; exit 1; }

PACKAGES=(blender xvfb xauth imagemagick libportaudio2 alsa-utils libasound2-plugins
  python3-numpy ca-certificates procps)

suite_dir() {
  local base="${VOICE_ANIM_CHROOT_DIR:-$HOME/.cache/voice_anim}"
  case "$1" in
    trixie) echo "${VOICE_ANIM_CHROOT:-$base/chroot-trixie}" ;;
    sid) echo "${VOICE_ANIM_CHROOT_SID:-$base/chroot-sid}" ;;
    *) die "unknown suite '$1' (trixie or sid)" ;;
  esac
}

mirror() {
  # The first Debian URI of the host's apt configuration (deb822 or one-line format).
  local m=""
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    m="$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources)"
  fi
  if [ -z "$m" ] && [ -f /etc/apt/sources.list ]; then
    m="$(awk '$1 == "deb" && $2 !~ /security/ {print $2; exit}' /etc/apt/sources.list)"
  fi
  echo "${VOICE_ANIM_DEBIAN_MIRROR:-${m:-http://deb.debian.org/debian}}"
}

# sid's blender 5.2 imports cattrs and requests at startup (the remote asset library's downloader) but does
# not depend on python3-cattr (module cattrs) or python3-requests.
packages_for() {
  case "$1" in
    sid) PACKAGES+=(python3-cattr python3-requests) ;;
  esac
}

stamp_text() { printf 'suite=%s\npackages=%s\n' "$1" "${PACKAGES[*]}"; }

MOUNTED=()
unmount_all() {
  local i
  for ((i = ${#MOUNTED[@]} - 1; i >= 0; i--)); do
    umount -R "${MOUNTED[$i]}" 2>/dev/null || umount -l "${MOUNTED[$i]}" 2>/dev/null || true
  done
  MOUNTED=()
}

mount_binds() {
  local dir="$1" d
  for d in proc sys dev; do
    mkdir -p "$dir/$d"
    # Never stack mounts (a second run while one is active, or leftovers of a killed run).
    if mountpoint -q "$dir/$d"; then continue; fi
    case "$d" in
      proc) mount -t proc proc "$dir/proc" ;;
      sys) mount --rbind /sys "$dir/sys"; mount --make-rslave "$dir/sys" ;;
      dev) mount --rbind /dev "$dir/dev"; mount --make-rslave "$dir/dev" ;;
    esac
    MOUNTED+=("$dir/$d")
  done
}

in_chroot() {
  local dir="$1"; shift
  cp -L /etc/resolv.conf "$dir/etc/resolv.conf" 2>/dev/null || true
  env -i HOME=/root TERM="${TERM:-dumb}" LANG=C.UTF-8 \
    PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    DEBIAN_FRONTEND=noninteractive ${EXTRA_ENV:-} chroot "$dir" "$@"
}

ensure() {
  local suite="$1" dir
  dir="$(suite_dir "$suite")"
  if [ -f "$dir/.voice_anim-chroot" ] && [ "$(cat "$dir/.voice_anim-chroot")" = "$(stamp_text "$suite")" ]; then
    echo "$dir"; return 0
  fi
  [ "$(id -u)" -eq 0 ] || die "building the chroot needs root (debootstrap, mount)"
  if ! command -v debootstrap >/dev/null 2>&1; then
    say "installing debootstrap on the host"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap >/dev/null
  fi
  mkdir -p "$dir"
  if [ ! -x "$dir/usr/bin/apt-get" ] || [ -d "$dir/debootstrap" ]; then
    local m; m="$(mirror)"
    say "debootstrap --variant=minbase $suite $dir $m (large download, first run only)"
    debootstrap --variant=minbase "$suite" "$dir" "$m" >&2 \
      || die "debootstrap failed (log: $dir/debootstrap/debootstrap.log)"
  fi
  local aptopt=(-o Dpkg::Use-Pty=0)
  # sid's Release files are often past Valid-Until on snapshot mirrors.
  [ "$suite" = sid ] && aptopt+=(-o Acquire::Check-Valid-Until=false)
  # No services start inside the chroot.
  printf '#!/bin/sh\nexit 101\n' > "$dir/usr/sbin/policy-rc.d"; chmod +x "$dir/usr/sbin/policy-rc.d"
  trap unmount_all EXIT
  mount_binds "$dir"
  say "apt-get install ${PACKAGES[*]} (inside the $suite chroot)"
  in_chroot "$dir" apt-get "${aptopt[@]}" update -q >&2
  in_chroot "$dir" apt-get "${aptopt[@]}" install -y -q --no-install-recommends "${PACKAGES[@]}" >&2
  in_chroot "$dir" apt-get clean
  unmount_all
  trap - EXIT
  stamp_text "$suite" > "$dir/.voice_anim-chroot"
  say "chroot ready: $dir ($(in_chroot "$dir" blender --version 2>/dev/null | head -1))"
  echo "$dir"
}

run() {
  local suite="$1"; shift
  [ "${1:-}" = "--" ] && shift
  local dir; dir="$(suite_dir "$suite")"
  [ -f "$dir/.voice_anim-chroot" ] || die "no $suite chroot at $dir: run '$0 ensure $suite' first"
  # One run per chroot at a time: the bind mounts are shared state.
  exec 9>"$dir.lock"
  flock 9
  trap unmount_all EXIT INT TERM
  mount_binds "$dir"
  # Blender (and df) read the mount table from /etc/mtab.
  [ -e "$dir/etc/mtab" ] || [ -L "$dir/etc/mtab" ] || ln -s /proc/self/mounts "$dir/etc/mtab"
  set +e
  in_chroot "$dir" "$@"
  local rc=$?
  set -e
  unmount_all
  trap - EXIT INT TERM
  return $rc
}

cmd="${1:-}"; [ $# -gt 0 ] && shift
suite="trixie"
case "${1:-}" in trixie|sid) suite="$1"; shift ;; esac
packages_for "$suite"
case "$cmd" in
  ensure) ensure "$suite" ;;
  run) run "$suite" "$@" ;;
  path) suite_dir "$suite" ;;
  *) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 2 ;;
esac
