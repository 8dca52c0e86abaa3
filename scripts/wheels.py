"""Fetch the pinned runtime wheels that voice_anim bundles, and list them in the manifest.

Blender extensions cannot pip-install at run time, so the speech stack ships as wheels inside
the extension zip (``wheels = [...]`` in ``blender_manifest.toml``). Blender's
``extension build --split-platforms`` then keeps, per platform zip, only the wheels whose
platform tag matches, and at install time Blender (4.3+, later 4.2.x) extracts only the wheels
whose Python tag matches the running interpreter. So we bundle, for every platform:

* one pure ``py3-none-any`` wheel where the package publishes one (preferred: it serves every
  Blender), and otherwise
* one binary wheel per Blender Python: 3.11 (Blender 4.2 - 5.0), 3.13 (official 5.1+ builds)
  and 3.14 (distribution builds of Blender 5.x, e.g. Debian's).

Blender decides which Pythons an extension supports from its wheels alone: the set of the
``cpXY`` tags of all listed wheels (``py3`` wheels count only when no wheel names a minor
version; bl_pkg ``python_versions_from_wheels``). A Blender whose Python is not in that set
refuses the zip ("This Python version (3.14) isn't compatible with (3.13, 3.11)"), so every
platform zip carries at least one cp314 wheel (cffi). A pin whose project publishes no wheel
for a Python gets a ``python_version`` marker in ``requirements-runtime.txt``: that Blender
installs the extension without it, and the add-on says in its UI which engine is missing and
why (pocketsphinx 5.1.1 has no cp314 wheel).

The pins live in ``requirements-runtime.txt`` (pip syntax with environment markers, so
``pip install -r`` works on a real machine too). Below the pins, ``# lock:`` comment lines record
the exact wheel file names and their sha256, written by ``--lock``. A normal run only fetches
locked files that are missing from ``wheels/``, verifies every hash, deletes any file there that
is not locked, and rewrites the manifest's ``wheels`` list (sorted, ``./wheels/<file>``), so a
second run is fast, offline and changes nothing.

Wheels for a newer Python than 3.11 get a PEP 427 build tag ("...-2.1.1-0-cp313-...") so that
Blender 4.2.0, which ignores Python tags and keeps the lexically greatest of same-version wheels,
keeps the cp311 one (see ``bundled_name``). Verified downloads are also kept in a cache outside
the checkout (``$VOICE_ANIM_WHEEL_CACHE``, default ``~/.cache/voice_anim/wheels``), so a fresh
clone on the same machine fills ``wheels/`` without the network.

Packages that Blender itself ships (numpy, requests, urllib3, idna, certifi, charset-normalizer)
are never bundled: an extension's wheels are put on ``sys.path`` *before* Blender's own
site-packages, so a bundled copy would shadow Blender's for every add-on.

Usage::

    python scripts/wheels.py            # ensure wheels/ + manifest match the lock (fetch missing)
    python scripts/wheels.py --check    # verify only, never download; exit 1 on any mismatch
    python scripts/wheels.py --lock     # re-resolve the pins and rewrite the lock lines
"""
from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

try:
    from packaging.requirements import Requirement
    from packaging.utils import parse_wheel_filename
except ImportError:  # pragma: no cover - a bare interpreter: pip always vendors packaging
    from pip._vendor.packaging.requirements import Requirement
    from pip._vendor.packaging.utils import parse_wheel_filename

ROOT = Path(__file__).resolve().parent.parent
REQUIREMENTS = ROOT / "requirements-runtime.txt"
MANIFEST = ROOT / "blender_manifest.toml"
WHEELS_DIR = ROOT / "wheels"
# Verified downloads are kept outside the checkout too, so a fresh clone on the same machine
# (CI runs in one) fills wheels/ without the network.
CACHE_DIR = Path(os.environ.get("VOICE_ANIM_WHEEL_CACHE")
                 or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
                 / "voice_anim" / "wheels")

# Blender's Python per release line: 3.11 for Blender 4.2 - 5.0, 3.13 for official 5.1+ builds,
# 3.14 for distribution builds of 5.x (Debian sid's Blender 5.2). PYTHONS[0] is the oldest.
PYTHONS = ("3.11", "3.13", "3.14")


@dataclass(frozen=True)
class Target:
    """One Blender platform: the pip tags to download for, and its environment markers."""

    platform: str                   # Blender's name, as in the manifest's `platforms`
    pip_platforms: tuple[str, ...]  # passed to `pip download --platform` (pip expands macOS versions)
    markers: dict                   # PEP 508 marker environment, minus the Python version

    def environment(self, python: str) -> dict:
        return {
            "python_version": python,
            "python_full_version": python + ".0",
            "implementation_name": "cpython",
            "platform_python_implementation": "CPython",
            "extra": "",
            **self.markers,
        }


# pip expands `macosx_11_0_*` down to older macOS versions (and universal2), but not manylinux:
# list the glibc levels explicitly. Blender 4.2+ needs glibc 2.28 and macOS 11.2, so nothing newer.
_MANYLINUX = tuple(f"manylinux_2_{minor}_x86_64" for minor in (28, 27, 26, 25, 24, 17, 12, 5)) + (
    "manylinux2014_x86_64", "manylinux2010_x86_64", "manylinux1_x86_64")
TARGETS: tuple[Target, ...] = (
    Target("linux-x64", _MANYLINUX,
           {"sys_platform": "linux", "platform_system": "Linux", "platform_machine": "x86_64",
            "os_name": "posix"}),
    Target("windows-x64", ("win_amd64",),
           {"sys_platform": "win32", "platform_system": "Windows", "platform_machine": "AMD64",
            "os_name": "nt"}),
    Target("macos-arm64", ("macosx_11_0_arm64",),
           {"sys_platform": "darwin", "platform_system": "Darwin", "platform_machine": "arm64",
            "os_name": "posix"}),
    Target("macos-x64", ("macosx_11_0_x86_64",),
           {"sys_platform": "darwin", "platform_system": "Darwin", "platform_machine": "x86_64",
            "os_name": "posix"}),
)
TARGET_BY_NAME = {t.platform: t for t in TARGETS}

# Packages whose platform wheels carry something the pure wheel lacks: sounddevice's Windows and
# macOS wheels bundle the PortAudio library (Linux uses the system libportaudio2).
PREFER_PLATFORM_WHEEL = frozenset({"sounddevice"})

# Shipped inside Blender (its bundled site-packages); never bundle them, see the module docstring.
BLENDER_PROVIDES = frozenset({"numpy", "requests", "urllib3", "idna", "certifi",
                              "charset-normalizer", "zstandard", "cython"})

# Fixed timestamps for wheels we build from an sdist, so the build is byte-reproducible.
SOURCE_DATE_EPOCH = "315532800"

LOCK_RE = re.compile(r"^# lock: (?P<file>\S+) sha256=(?P<sha>[0-9a-f]{64})"
                     r"(?: from=(?P<sdist>\S+))? via=(?P<via>\S+)\s*$")


class WheelsError(RuntimeError):
    """Anything that stops the wheel set from being exactly the locked one."""


@dataclass(frozen=True)
class Pin:
    name: str          # canonical project name, e.g. "cffi"
    version: str
    requirement: Requirement

    def applies(self, target: Target, python: str) -> bool:
        marker = self.requirement.marker
        return marker is None or marker.evaluate(target.environment(python))

    @property
    def spec(self) -> str:
        return f"{self.name}=={self.version}"


@dataclass(frozen=True)
class Locked:
    """One bundled wheel: its file name, sha256 and how to fetch it again."""

    file: str
    sha256: str
    via: str            # "pure:<python>", "binary:<platform>/<python>" or "sdist"
    sdist: str = ""     # for `via=sdist`: the sdist file whose sha256 is recorded

    def line(self) -> str:
        source = f" from={self.sdist}" if self.sdist else ""
        return f"# lock: {self.file} sha256={self.sha256}{source} via={self.via}"

    @property
    def project(self) -> str:
        return str(parse_wheel_filename(self.file)[0])

    @property
    def version(self) -> str:
        return str(parse_wheel_filename(self.file)[1])

    @property
    def bundled(self) -> str:
        """The file name in wheels/ and the manifest (see :func:`bundled_name`)."""
        return bundled_name(self.file)


# Blender 4.2.0 (and early 4.2.x) installs wheels without checking their Python tag: of two
# same-version wheels of one project it keeps the lexically greatest file name, which would
# be the cp313 one, whose binary cannot load on its Python 3.11. A PEP 427 build tag ("a
# tie-breaker if two wheel file names are the same in all other respects") of "0" sorts the
# newer-Python wheels first, so such a Blender keeps the cp311 wheel. The file content is the
# unmodified upstream wheel; Blenders that check the Python tag pick by tag as before.
TIE_BREAK_BUILD_TAG = "0"


def bundled_name(upstream: str) -> str:
    """File name to bundle ``upstream`` under: a build tag on wheels for a newer Python."""
    name, version, build, _tags = parse_wheel_filename(upstream)
    pythons = wheel_pythons(upstream)
    if build or pythons in ({PYTHONS[0]}, {"3"}) or not pythons <= set(PYTHONS):
        return upstream
    head, rest = upstream.split("-", 1)
    ver, tail = rest.split("-", 1)
    return f"{head}-{ver}-{TIE_BREAK_BUILD_TAG}-{tail}"


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_requirements(path: Path = REQUIREMENTS) -> tuple[list[Pin], list[Locked]]:
    """Parse the pins (``name==version ; marker``) and the ``# lock:`` lines."""
    pins: list[Pin] = []
    locked: list[Locked] = []
    for number, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = raw.strip()
        if line.startswith("# lock:"):
            m = LOCK_RE.match(line)
            if not m:
                raise WheelsError(f"{path}:{number}: malformed lock line {line!r}; "
                                  "run scripts/wheels.py --lock to rewrite the lock")
            locked.append(Locked(m["file"], m["sha"], m["via"], m["sdist"] or ""))
            continue
        line = line.split(" #", 1)[0].strip()
        if not line or line.startswith("#"):
            continue
        req = Requirement(line)
        specs = list(req.specifier)
        if len(specs) != 1 or specs[0].operator != "==" or "*" in specs[0].version:
            raise WheelsError(f"{path}:{number}: {line!r} must pin one exact version (name==X.Y.Z)")
        name = canonical(req.name)
        if name in BLENDER_PROVIDES:
            raise WheelsError(f"{path}:{number}: {req.name} ships with Blender; do not bundle it")
        pins.append(Pin(name, specs[0].version, req))
    return pins, locked


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# --------------------------------------------------------------------------------------------
# pip

def _pip(args: list[str], quiet: bool = True) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "pip", *args, "--no-deps", "--disable-pip-version-check"]
    if quiet:
        cmd.append("-q")
    return subprocess.run(cmd, capture_output=True, text=True)


def _pip_download_pure(specs: list[str], python: str, dest: Path) -> subprocess.CompletedProcess:
    return _pip(["download", "--only-binary=:all:", "--platform", "any", "--implementation", "py",
                 "--abi", "none", "--python-version", python, "-d", str(dest), *specs])


def _pip_download_binary(specs: list[str], target: Target, python: str,
                         dest: Path) -> subprocess.CompletedProcess:
    platform_args = [a for p in target.pip_platforms for a in ("--platform", p)]
    abi = "cp" + python.replace(".", "")
    return _pip(["download", "--only-binary=:all:", *platform_args, "--implementation", "cp",
                 "--python-version", python, "--abi", abi, "--abi", "abi3", "--abi", "none",
                 "-d", str(dest), *specs])


def _build_from_sdist(spec: str, dest: Path) -> tuple[Path, Path]:
    """Download the sdist of a pure-Python package without wheels and build its wheel."""
    with tempfile.TemporaryDirectory(prefix="voice_anim_sdist_") as tmp:
        tmp_path = Path(tmp)
        r = _pip(["download", "--no-binary=:all:", "-d", str(tmp_path / "src"), spec])
        if r.returncode:
            raise WheelsError(f"pip download of the sdist {spec} failed:\n{r.stderr[-2000:]}")
        (sdist,) = list((tmp_path / "src").iterdir())
        env = {**os.environ, "SOURCE_DATE_EPOCH": SOURCE_DATE_EPOCH}
        cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "--no-cache-dir",
               "--disable-pip-version-check", "-w", str(tmp_path / "out"), str(sdist)]
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if r.returncode:
            raise WheelsError(f"building a wheel from {sdist.name} failed:\n{r.stderr[-2000:]}")
        (wheel,) = list((tmp_path / "out").glob("*.whl"))
        tags = parse_wheel_filename(wheel.name)[3]
        if any(t.platform != "any" for t in tags):
            raise WheelsError(f"{spec} has no wheel on the index and its sdist built a binary wheel "
                              f"({wheel.name}); only pure-Python packages may be built here")
        dest.mkdir(parents=True, exist_ok=True)
        sdist_copy = dest / sdist.name
        shutil.copy2(sdist, sdist_copy)
        wheel_copy = dest / wheel.name
        shutil.copy2(wheel, wheel_copy)
        return wheel_copy, sdist_copy


# --------------------------------------------------------------------------------------------
# resolving (--lock)

def resolve(pins: list[Pin], dest_dir: Path | None = None, log=print) -> list[Locked]:
    """Find the exact wheel file for every (pin, platform, Python); return the lock entries.

    With ``dest_dir``, the resolved wheels are also moved there (saves downloading them twice).
    """
    locked: dict[str, Locked] = {}
    found: dict[str, Path] = {}
    with tempfile.TemporaryDirectory(prefix="voice_anim_wheels_") as tmp:
        tmp_path = Path(tmp)
        pure_ok = _resolve_pure(pins, tmp_path, locked, found, log)
        sdist_only = _resolve_binary(pins, tmp_path, pure_ok, locked, found, log)
        for spec in sorted(sdist_only):
            wheel, sdist = _build_from_sdist(spec, tmp_path / "sdist")
            locked[wheel.name] = Locked(wheel.name, sha256_of(sdist), "sdist", sdist.name)
            found[wheel.name] = wheel
            log(f"  sdist   {wheel.name} (built from {sdist.name})")
        check_coverage(pins, list(locked.values()))
        if dest_dir is not None:
            dest_dir.mkdir(parents=True, exist_ok=True)
            for name, path in found.items():
                target = dest_dir / bundled_name(name)
                _place(path, target, move=True)  # replaces an old file of that name
                _to_cache(target, CACHE_DIR, name)
    return sorted(locked.values(), key=lambda e: e.file)


def _resolve_pure(pins, tmp_path: Path, locked: dict, found: dict, log) -> dict:
    """Pure-Python wheels, per Python; returns {(pin name, python): True} for those found."""
    pure_ok: dict[tuple[str, str], bool] = {}
    for pin in pins:
        for python in PYTHONS:
            if not any(pin.applies(t, python) for t in TARGETS):
                continue
            if pin.name in PREFER_PLATFORM_WHEEL:
                continue
            dest = tmp_path / f"pure-{python}-{pin.name}"
            r = _pip_download_pure([pin.spec], python, dest)
            if r.returncode:
                continue
            (path,) = list(dest.iterdir())
            pure_ok[pin.name, python] = True
            sha = sha256_of(path)
            if path.name in locked:
                if locked[path.name].sha256 != sha:
                    raise WheelsError(f"two different files named {path.name}")
                continue
            locked[path.name] = Locked(path.name, sha, f"pure:{python}")
            found[path.name] = path
            log(f"  pure    {path.name}")
    return pure_ok


def _resolve_binary(pins, tmp_path: Path, pure_ok: dict, locked: dict, found: dict, log) -> set:
    """Platform wheels for every (platform, Python); returns the specs that only have sdists."""
    sdist_only: set[str] = set()
    for target in TARGETS:
        for python in PYTHONS:
            specs = [p.spec for p in pins
                     if p.applies(target, python) and not pure_ok.get((p.name, python))]
            if not specs:
                continue
            dest = tmp_path / f"{target.platform}-{python}"
            for spec in specs:
                r = _pip_download_binary([spec], target, python, dest)
                if r.returncode:
                    if "No matching distribution" in r.stderr and spec.split("==")[0] \
                            not in PREFER_PLATFORM_WHEEL:
                        sdist_only.add(spec)
                        continue
                    raise WheelsError(f"no {target.platform} / Python {python} wheel for "
                                      f"{spec}:\n{r.stderr[-1500:]}")
            for path in sorted(dest.iterdir()):
                if path.name not in locked:
                    via = f"binary:{target.platform}/{python}"
                    locked[path.name] = Locked(path.name, sha256_of(path), via)
                    found[path.name] = path
                    log(f"  binary  {path.name}")
    return sdist_only


def check_coverage(pins: list[Pin], locked: list[Locked]) -> None:
    """Every pin that applies to a (platform, Python) must have exactly one wheel for it."""
    problems = []
    for target in TARGETS:
        for python in PYTHONS:
            for pin in pins:
                if not pin.applies(target, python):
                    continue
                hits = [e.file for e in locked
                        if canonical(e.project) == pin.name and wheel_serves(e.file, target, python)]
                if pin.name in PREFER_PLATFORM_WHEEL and len(hits) == 2:
                    # The platform wheel wins over the pure one at install (Blender keeps the
                    # lexically greatest file of equal version; 'any' sorts first).
                    hits = [h for h in hits if not h.endswith("-any.whl")]
                if len(hits) != 1:
                    problems.append(f"{pin.spec} for {target.platform} / Python {python}: {hits}")
                elif str(parse_wheel_filename(hits[0])[1]) != pin.version:
                    problems.append(f"{pin.spec}: locked {hits[0]} has another version")
            # Blender accepts a zip only on a Python that one of its wheels names (see the
            # module docstring): each platform zip needs a wheel tagged with every Python.
            if not any(python in wheel_pythons(e.file) and
                       {"any", target.platform} & wheel_platforms(e.file) for e in locked):
                problems.append(f"no wheel names Python {python} for {target.platform}: "
                                f"Blender on that Python would refuse the zip")
    if problems:
        raise WheelsError("the lock does not cover the pins exactly:\n  " + "\n  ".join(problems)
                          + "\nrun scripts/wheels.py --lock")


# --------------------------------------------------------------------------------------------
# which wheel serves which Blender (mirrors Blender's own checks, see bl_pkg)

def wheel_platforms(filename: str) -> set[str]:
    """The Blender platforms a wheel file is for ({"any"} for pure wheels)."""
    out = set()
    for tag in parse_wheel_filename(filename)[3]:
        p = tag.platform
        if p == "any":
            out.add("any")
        elif p.startswith(("manylinux", "musllinux", "linux")) and p.endswith("_x86_64"):
            out.add("linux-x64")
        elif p.startswith("win") and p.endswith("amd64"):
            out.add("windows-x64")
        elif p.startswith("macosx_"):
            if p.endswith(("_arm64", "_universal2")):
                out.add("macos-arm64")
            if p.endswith(("_x86_64", "_universal2", "_intel")):
                out.add("macos-x64")
        else:
            out.add(p)
    return out


def wheel_pythons(filename: str) -> set[str]:
    """CPython versions ("3.11") the wheel's interpreter tag names, or {"3"} for py3/abi3."""
    out = set()
    for tag in parse_wheel_filename(filename)[3]:
        if tag.interpreter in ("py3", "py2.py3") or tag.abi == "abi3":
            out.add("3")
        elif tag.interpreter.startswith(("cp", "py")) and len(tag.interpreter) > 3:
            digits = tag.interpreter[2:]
            out.add(f"{digits[0]}.{digits[1:]}")
        elif tag.interpreter == "py2":
            continue
        else:
            out.add(tag.interpreter)
    return out


def wheel_serves(filename: str, target: Target | str, python: str) -> bool:
    platform = target if isinstance(target, str) else target.platform
    plats = wheel_platforms(filename)
    pys = wheel_pythons(filename)
    return ("any" in plats or platform in plats) and ("3" in pys or python in pys)


def expected_wheels_for(platform: str, locked: list[Locked] | None = None) -> list[str]:
    """Locked wheel files that the ``platform`` zip must contain (pure wheels included)."""
    if locked is None:
        locked = read_requirements()[1]
    return sorted(e.bundled for e in locked
                  if {"any", platform} & wheel_platforms(e.file))


# --------------------------------------------------------------------------------------------
# syncing wheels/ and the manifest

def write_lock(locked: list[Locked], path: Path = REQUIREMENTS) -> None:
    kept = [line for line in path.read_text(encoding="utf-8").splitlines()
            if not line.startswith("# lock:")]
    while kept and kept[-1].strip() == "":
        kept.pop()
    if not any(line.startswith("# --- lock") for line in kept):
        kept += ["", "# --- lock (written by `scripts/wheels.py --lock`; do not edit by hand) ---"]
    path.write_text("\n".join(kept + [e.line() for e in locked]) + "\n", encoding="utf-8")


def manifest_wheels_block(files: list[str]) -> str:
    if not files:
        return "wheels = []"
    return "wheels = [\n" + "".join(f'  "./wheels/{f}",\n' for f in sorted(files)) + "]"


WHEELS_BLOCK_RE = re.compile(r"^wheels = \[.*?\]", re.S | re.M)


def write_manifest_wheels(files: list[str], path: Path = MANIFEST) -> bool:
    """Rewrite the manifest's ``wheels = [...]`` list; return True if the file changed."""
    text = path.read_text(encoding="utf-8")
    if not WHEELS_BLOCK_RE.search(text):
        raise WheelsError(f"{path}: no top-level 'wheels = [...]' list to rewrite")
    new = WHEELS_BLOCK_RE.sub(lambda _m: manifest_wheels_block(files), text, count=1)
    if new != text:
        path.write_text(new, encoding="utf-8")
        return True
    return False


def _place(src: Path, dst: Path, move: bool = False) -> None:
    """Put ``src`` at ``dst`` atomically (hard link, or copy/move to a dot-file + rename), so
    another build running at the same time never sees a half-written wheel."""
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.{threading.get_ident()}.part")
    try:
        if move:
            shutil.move(str(src), tmp)
        else:
            try:
                os.link(src, tmp)
            except OSError:
                shutil.copy2(src, tmp)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)


def _from_cache(entry: Locked, dest: Path, cache: Path | None) -> bool:
    cached = cache / entry.file if cache else None  # the cache keeps upstream names
    if cached is None or not cached.is_file():
        return False
    if entry.via != "sdist" and sha256_of(cached) != entry.sha256:
        return False  # corrupt or foreign: fetch again (and overwrite it)
    dest.mkdir(parents=True, exist_ok=True)
    _place(cached, dest / entry.bundled)
    return True


def _to_cache(path: Path, cache: Path | None, upstream: str) -> None:
    if cache is None:
        return
    try:  # best effort: a read-only or full cache must not fail the build
        cache.mkdir(parents=True, exist_ok=True)
        _place(path, cache / upstream)
    except OSError:
        pass


def fetch_missing(locked: list[Locked], pins: list[Pin], dest: Path, log=print,
                  cache: Path | None = CACHE_DIR) -> None:
    by_name = {(p.name, p.version): p for p in pins}
    for entry in locked:
        if (dest / entry.bundled).exists():
            continue
        if _from_cache(entry, dest, cache):
            log(f"  cached  {entry.file}")
            continue
        pin = by_name.get((canonical(entry.project), entry.version))
        if pin is None:
            raise WheelsError(f"lock line for {entry.file} has no pin in {REQUIREMENTS.name}; "
                              "run scripts/wheels.py --lock")
        log(f"  fetch   {entry.file}")
        with tempfile.TemporaryDirectory(prefix="voice_anim_fetch_") as tmp:
            tmp_path = Path(tmp)
            if entry.via == "sdist":
                wheel, sdist = _build_from_sdist(pin.spec, tmp_path)
                got, sha = wheel, sha256_of(sdist)
            else:
                kind, _, where = entry.via.partition(":")
                if kind == "pure":
                    r = _pip_download_pure([pin.spec], where, tmp_path)
                else:
                    platform, _, python = where.partition("/")
                    r = _pip_download_binary([pin.spec], TARGET_BY_NAME[platform], python, tmp_path)
                if r.returncode:
                    raise WheelsError(f"pip download of {pin.spec} ({entry.via}) failed:\n"
                                      f"{r.stderr[-1500:]}")
                got = tmp_path / entry.file
                if not got.exists():
                    found = sorted(p.name for p in tmp_path.iterdir())
                    raise WheelsError(f"pip picked {found} instead of the locked {entry.file}; "
                                      "run scripts/wheels.py --lock if the pins changed")
                sha = sha256_of(got)
            if sha != entry.sha256:
                raise WheelsError(f"{entry.file}: sha256 {sha} does not match the lock "
                                  f"{entry.sha256}")
            dest.mkdir(parents=True, exist_ok=True)
            _place(got, dest / entry.bundled, move=True)
        _to_cache(dest / entry.bundled, cache, entry.file)


def verify(locked: list[Locked], dest: Path) -> list[str]:
    """Problems with ``dest`` against the lock (hashes of downloaded wheels are checked)."""
    problems = []
    for entry in locked:
        path = dest / entry.bundled
        if not path.exists():
            problems.append(f"missing {path}")
        elif entry.via != "sdist" and sha256_of(path) != entry.sha256:
            problems.append(f"{path}: sha256 does not match the lock")
    extra = sorted(p.name for p in dest.iterdir()) if dest.exists() else []
    extra = [name for name in extra
             if name not in {e.bundled for e in locked} and not name.startswith(".")]
    problems += [f"not in the lock: {dest / name}" for name in extra]
    return problems


def ensure(dest: Path = WHEELS_DIR, manifest: Path | None = MANIFEST, log=print,
           cache: Path | None = CACHE_DIR) -> list[Path]:
    """Make ``dest`` hold exactly the locked wheels and the manifest list them; return the paths."""
    pins, locked = read_requirements()
    if not locked:
        raise WheelsError(f"{REQUIREMENTS.name} has no lock lines; run scripts/wheels.py --lock")
    check_coverage(pins, locked)
    dest.mkdir(parents=True, exist_ok=True)
    locked_names = {e.bundled for e in locked}
    for path in sorted(dest.iterdir()):
        if path.name.startswith("."):  # another build's file in flight (see _place)
            continue
        if path.name not in locked_names:  # stale pin or stray file: never ship it
            log(f"  remove  {path.name}")
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
    fetch_missing(locked, pins, dest, log=log, cache=cache)
    problems = verify(locked, dest)
    if problems:
        raise WheelsError("wheels/ does not match the lock:\n  " + "\n  ".join(problems))
    if manifest is not None and write_manifest_wheels(sorted(locked_names), manifest):
        log(f"  updated the wheels list in {manifest.name}")
    return [dest / e.bundled for e in locked]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--lock", action="store_true",
                       help="re-resolve the pins and rewrite the lock lines, then sync")
    group.add_argument("--check", action="store_true",
                       help="only verify wheels/ and the manifest against the lock")
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    args = parser.parse_args(argv)
    log = (lambda *_a: None) if args.quiet else print
    try:
        if args.lock:
            pins, _ = read_requirements()
            log(f"resolving {len(pins)} pins for {len(TARGETS)} platforms x Python {PYTHONS}")
            write_lock(resolve(pins, WHEELS_DIR, log=log))
        if args.check:
            pins, locked = read_requirements()
            check_coverage(pins, locked)
            problems = verify(locked, WHEELS_DIR)
            text = MANIFEST.read_text(encoding="utf-8")
            if manifest_wheels_block([e.bundled for e in locked]) not in text:
                problems.append(f"the wheels list in {MANIFEST.name} does not match the lock")
            if problems:
                print("\n".join(problems), file=sys.stderr)
                return 1
            log(f"ok: {len(locked)} wheels match the lock")
            return 0
        paths = ensure(log=log)
        total = sum(p.stat().st_size for p in paths)
        log(f"{len(paths)} wheels in {WHEELS_DIR.relative_to(ROOT)}/ ({total / 1e6:.1f} MB)")
        return 0
    except WheelsError as exc:
        print(f"wheels: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
