"""Packaging: the manifest, the bundled wheels and the four platform zips.

The zips are built once per session with ``scripts/build.py`` (Blender's own
``extension build --split-platforms``), and the wheels are installed for real: into a throwaway
venv with pip, and by Blender itself from the zip installed into the test profile.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import build  # scripts/build.py (tests/conftest.py puts scripts/ on sys.path)
import wheels  # scripts/wheels.py
from devtools.paths import ROOT

PY = "%d.%d" % sys.version_info[:2]  # this interpreter = the Blender Python under test
CP = "cp" + PY.replace(".", "")
# The other Blender Pythons we bundle wheels for (3.11, 3.13, 3.14; wheels.PYTHONS).
OTHER_CPS = ["cp" + p.replace(".", "") for p in wheels.PYTHONS if p != PY]
PLATFORMS = ["linux-x64", "windows-x64", "macos-arm64", "macos-x64"]
# Packages whose wheels are CPython-version specific, and the Blender Pythons they cover.
BINARY_PACKAGES = {"cffi": {"3.11", "3.13", "3.14"}, "pocketsphinx": {"3.11", "3.13"}}
# Shipped by Blender itself (its bundled site-packages); vosk imports requests.
BLENDER_PROVIDED = ["requests", "urllib3", "idna", "certifi", "charset_normalizer"]

FORBIDDEN_PREFIXES = ("tests/", "bench/", "devtools/", "scripts/", ".venv/", "dist/", ".git/", ".ci/",
                      "out/", ".cache/", ".hypothesis/", ".pytest_cache/")
FORBIDDEN_FILES = {"run", "requirements-dev.txt", "requirements-runtime.txt", ".gitignore",
                   "pytest.ini"}


@pytest.fixture(scope="session")
def manifest() -> dict:
    return build.read_manifest()


@pytest.fixture(scope="session")
def lock() -> list:
    return wheels.read_requirements()[1]


@pytest.fixture(scope="session")
def zips(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dist_all")
    paths = build.build(out)
    return dict(zip(build.read_manifest()["platforms"], paths, strict=True))


def zip_names(path: Path) -> list[str]:
    with zipfile.ZipFile(path) as z:
        return z.namelist()


def zip_wheels(path: Path) -> list[str]:
    return sorted(n.split("/", 1)[1] for n in zip_names(path) if n.startswith("wheels/"))


# ---------------------------------------------------------------------------------------------
# manifest

def test_manifest_identity(manifest):
    assert manifest["schema_version"] == "1.0.0"
    assert manifest["id"] == "voice_anim"
    assert manifest["type"] == "add-on"
    assert re.fullmatch(r"(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)"
                        r"(-[0-9A-Za-z.-]+)?(\+[0-9A-Za-z.-]+)?", manifest["version"])
    assert manifest["blender_version_min"] == "4.2.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert manifest["platforms"] == PLATFORMS
    assert [t.platform for t in wheels.TARGETS] == PLATFORMS


def test_manifest_tagline(manifest):
    tagline = manifest["tagline"]
    assert 0 < len(tagline) <= 64
    assert not re.search(r"[.!?,;:]$", tagline), tagline


def test_manifest_permissions(manifest):
    permissions = manifest["permissions"]
    assert {"microphone", "files", "network"} <= set(permissions)
    for key, reason in permissions.items():
        assert 0 < len(reason) <= 64, (key, reason)
        assert not reason.endswith("."), (key, reason)
        assert reason[:1].isupper(), (key, reason)


def test_manifest_build_excludes_keep_blender_defaults(manifest):
    patterns = manifest["build"]["paths_exclude_pattern"]
    # Blender's defaults, dropped as soon as [build] is declared.
    assert "__pycache__/" in patterns
    assert {".*", "/.*"} & set(patterns)
    assert {"*.zip", "/*.zip"} & set(patterns)
    for needed in ("/tests/", "/bench/", "/devtools/", "/scripts/", "/wheels/", "/dist/", "/.venv/"):
        assert needed in patterns, needed


def test_manifest_wheels_list_is_the_lock(manifest, lock):
    listed = manifest["wheels"]
    assert listed == sorted(listed)
    assert all(w.startswith("./wheels/") and "\\" not in w and w.endswith(".whl") for w in listed)
    assert [w[len("./wheels/"):] for w in listed] == sorted(e.bundled for e in lock)


def test_blender_validates_source_manifest():
    build.validate(ROOT)


def test_a_blender_on_path_neither_breaks_nor_changes_the_build(tmp_path, monkeypatch):
    """The build uses the bpy module's extension tool on purpose: a ``blender`` found on PATH
    (here one that always fails) is never run."""
    fake = tmp_path / "blender"
    fake.write_text("#!/bin/sh\necho 'not this blender' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ.get('PATH', '')}")
    monkeypatch.delenv("VOICE_ANIM_BLENDER", raising=False)
    assert shutil.which("blender") == str(fake)
    tool = build.blender_ext_tool()
    assert str(fake) not in tool and tool[0] == sys.executable, tool
    build.validate(ROOT)


# ---------------------------------------------------------------------------------------------
# the pinned wheel set

def test_pins_are_exact_and_skip_what_blender_ships():
    pins, lock = wheels.read_requirements()
    names = {p.name for p in pins}
    assert {"vosk", "sounddevice", "pocketsphinx", "cffi", "pycparser", "srt", "tqdm",
            "websockets", "colorama"} <= names
    assert not names & {"numpy", "requests", "urllib3", "idna", "certifi", "charset-normalizer"}
    versions = {(p.name, p.version) for p in pins}
    assert ("vosk", "0.3.45") in versions and ("vosk", "0.3.44") in versions
    # every locked file is a stable release of a pinned version (no betas picked by pip)
    for entry in lock:
        assert (wheels.canonical(entry.project), entry.version) in versions, entry.file
        assert not re.search(r"(a|b|rc|dev)\d", entry.version), entry.file
    wheels.check_coverage(pins, lock)


def test_dev_venv_tests_the_same_versions_we_ship():
    """The dev venv (requirements-dev.txt) runs the tests; it must hold the shipped versions."""
    from packaging.requirements import Requirement

    linux = wheels.TARGET_BY_NAME["linux-x64"].environment(PY)
    shipped = {p.name: p.version for p in wheels.read_requirements()[0] if p.applies(
        wheels.TARGET_BY_NAME["linux-x64"], PY)}
    for line in (ROOT / "requirements-dev.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        req = Requirement(line)
        name = wheels.canonical(req.name)
        if name in shipped and (req.marker is None or req.marker.evaluate(linux)):
            assert str(req.specifier) == f"=={shipped[name]}", (line, shipped[name])


def test_wheels_dir_matches_lock_and_second_sync_is_a_no_op(lock, zips):
    # `zips` ran the sync; a second one must neither fetch nor change anything.
    before = {p.name: p.stat().st_mtime_ns for p in wheels.WHEELS_DIR.iterdir()}
    manifest_text = wheels.MANIFEST.read_text()
    messages = []
    wheels.ensure(log=messages.append)
    assert messages == []
    assert {p.name: p.stat().st_mtime_ns for p in wheels.WHEELS_DIR.iterdir()} == before
    assert wheels.MANIFEST.read_text() == manifest_text
    assert wheels.verify(lock, wheels.WHEELS_DIR) == []


def test_stray_file_in_wheels_dir_is_removed_and_never_shipped(tmp_path, lock):
    dest = tmp_path / "wheels"
    dest.mkdir()
    for entry in lock:  # hard links: no copy of 200 MB
        os.link(wheels.WHEELS_DIR / entry.bundled, dest / entry.bundled)
    (dest / "cffi-2.0.0b1-cp311-cp311-manylinux_2_28_x86_64.whl").write_bytes(b"stale")
    messages = []
    wheels.ensure(dest, manifest=None, log=messages.append)
    assert any("remove" in m and "2.0.0b1" in m for m in messages)
    assert sorted(p.name for p in dest.iterdir()) == sorted(e.bundled for e in lock)


def test_fresh_checkout_fills_wheels_from_the_cache_without_network(tmp_path, lock):
    cache = tmp_path / "cache"
    cache.mkdir()
    for entry in lock:  # the cache keeps upstream names
        os.link(wheels.WHEELS_DIR / entry.bundled, cache / entry.file)
    messages = []
    dest = tmp_path / "wheels"
    wheels.ensure(dest, manifest=None, log=messages.append, cache=cache)
    assert len(messages) == len(lock) and all(m.startswith("  cached") for m in messages)
    assert wheels.verify(lock, dest) == []


def test_corrupt_cache_entry_is_not_used(tmp_path, lock):
    entry = next(e for e in lock if e.via != "sdist")
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / entry.file).write_bytes(b"truncated download")
    assert not wheels._from_cache(entry, tmp_path / "wheels", cache)
    os.link(wheels.WHEELS_DIR / entry.bundled, tmp_path / "good.whl")
    (cache / entry.file).unlink()
    os.link(tmp_path / "good.whl", cache / entry.file)
    assert wheels._from_cache(entry, tmp_path / "wheels", cache)


def test_newer_python_wheels_carry_the_tie_break_build_tag(lock):
    for entry in lock:
        pythons = wheels.wheel_pythons(entry.file)
        if pythons in ({"3.13"}, {"3.14"}):
            assert entry.bundled == entry.file.replace(
                f"-{entry.version}-", f"-{entry.version}-{wheels.TIE_BREAK_BUILD_TAG}-", 1)
        else:
            assert entry.bundled == entry.file, entry.file
    assert wheels.bundled_name("cffi-2.1.1-cp313-cp313-win_amd64.whl") == \
        "cffi-2.1.1-0-cp313-cp313-win_amd64.whl"
    assert wheels.wheel_pythons("cffi-2.1.1-0-cp313-cp313-win_amd64.whl") == {"3.13"}
    assert wheels.bundled_name("cffi-2.1.1-cp314-cp314-win_amd64.whl") == \
        "cffi-2.1.1-0-cp314-cp314-win_amd64.whl"


def test_wheel_tag_helpers():
    assert wheels.wheel_platforms(
        "vosk-0.3.45-py3-none-manylinux_2_12_x86_64.manylinux2010_x86_64.whl") == {"linux-x64"}
    assert wheels.wheel_platforms("vosk-0.3.44-py3-none-macosx_10_6_universal2.whl") == {
        "macos-arm64", "macos-x64"}
    assert wheels.wheel_platforms("cffi-2.1.1-cp313-cp313-win_amd64.whl") == {"windows-x64"}
    assert wheels.wheel_pythons("cffi-2.1.1-cp313-cp313-win_amd64.whl") == {"3.13"}
    assert wheels.wheel_serves("colorama-0.4.6-py2.py3-none-any.whl", "macos-x64", "3.13")
    assert not wheels.wheel_serves("cffi-2.1.1-cp311-cp311-win_amd64.whl", "windows-x64", "3.13")


# ---------------------------------------------------------------------------------------------
# the built zips

def test_build_writes_one_valid_zip_per_platform(zips, manifest):
    assert list(zips) == PLATFORMS
    for platform, path in zips.items():
        assert path.name == f"voice_anim-{manifest['version']}-{platform.replace('-', '_')}.zip"
        build.validate(path)


def test_build_ignores_zips_of_other_versions(tmp_path):
    stale = tmp_path / "voice_anim-0.0.1-linux_x64.zip"
    stale.write_bytes(b"old release")
    same = tmp_path / build.zip_name(build.read_manifest(), "linux-x64")
    same.write_bytes(b"left over from a failed build")
    (path,) = build.build(tmp_path, ["linux-x64"], fetch_wheels=False)
    assert path == same and zipfile.is_zipfile(path)
    assert stale.read_bytes() == b"old release"
    with pytest.raises(build.BuildError, match="unknown platform"):
        build.build(tmp_path, ["linux-arm64"], fetch_wheels=False)


def test_linux_zip_ships_the_addon_and_nothing_else(zips):
    names = zip_names(zips["linux-x64"])
    tracked = subprocess.run(["git", "ls-files", "__init__.py", "blender_manifest.toml",
                              "voice_anim", "operators", "panels", "grammars"],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    assert tracked, "git ls-files found nothing"
    missing = sorted(set(tracked) - set(names))
    assert not missing, f"tracked add-on files missing from the zip: {missing}"
    assert any(n.startswith("grammars/") for n in names)
    for name in names:
        assert not name.startswith(FORBIDDEN_PREFIXES), name
        assert name not in FORBIDDEN_FILES, name
        assert "__pycache__" not in name and not name.endswith((".pyc", ".zip")), name
        assert not Path(name).name.startswith("."), name


def test_each_zip_has_exactly_its_own_wheels(zips, lock):
    for platform, path in zips.items():
        shipped = zip_wheels(path)
        assert shipped == wheels.expected_wheels_for(platform, lock), platform
        for name in shipped:
            plats = wheels.wheel_platforms(name)
            assert plats == {"any"} or platform in plats, (platform, name)
        # a binary package needs one wheel per Blender Python on every platform, where the
        # project publishes one (pocketsphinx 5.1.1 has no cp314 wheel)
        for package, wanted in BINARY_PACKAGES.items():
            pythons = {py for name in shipped if name.startswith(package + "-")
                       for py in wheels.wheel_pythons(name)}
            assert pythons == wanted, (platform, package, pythons)
        vosk = [n for n in shipped if n.startswith("vosk-")]
        vosk_version = "0.3.44" if platform.startswith("macos") else "0.3.45"
        assert len(vosk) == 1 and vosk[0].startswith(f"vosk-{vosk_version}-"), (platform, vosk)
        if platform != "linux-x64":  # PortAudio comes inside the platform wheel
            assert any(n.startswith("sounddevice-") and not n.endswith("-any.whl")
                       for n in shipped), platform


def test_zip_manifest_is_generated_for_its_platform(zips):
    import tomllib

    for platform, path in zips.items():
        with zipfile.ZipFile(path) as z:
            data = tomllib.loads(z.read("blender_manifest.toml").decode())
        generated = data["build"]["generated"]
        assert generated["platforms"] == [platform]
        assert sorted(w[len("./wheels/"):] for w in generated["wheels"]) == zip_wheels(path)


# ---------------------------------------------------------------------------------------------
# the wheels install and import

def _linux_wheels_for_this_python(zip_path: Path, dest: Path) -> list[Path]:
    """Extract the wheels a Linux Blender on this Python would install from the zip."""
    chosen: dict[str, str] = {}
    for name in zip_wheels(zip_path):
        if not wheels.wheel_serves(name, "linux-x64", PY):
            continue
        project = name.split("-", 1)[0]
        # Blender keeps one wheel per project: the lexically greatest of the same version.
        chosen[project] = max(chosen.get(project, ""), name)
    with zipfile.ZipFile(zip_path) as z:
        for name in chosen.values():
            z.extract("wheels/" + name, dest)
    return [dest / "wheels" / name for name in sorted(chosen.values())]


@pytest.fixture(scope="session")
def wheel_venv(zips, tmp_path_factory) -> Path:
    """A throwaway venv holding only the linux zip's wheels (plus Blender's own requests)."""
    root = tmp_path_factory.mktemp("wheel_venv")
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(root / "venv")], check=True)
    python = root / "venv" / "bin" / "python"
    files = _linux_wheels_for_this_python(zips["linux-x64"], root)
    # by tag, not by name: the cp313 wheels carry a build tag (cffi-2.1.1-0-cp313-...)
    assert any(f.name.startswith("cffi-2.1.1-") and wheels.wheel_pythons(f.name) == {PY} for f in files), files
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-index", "--no-deps", "--disable-pip-version-check",
                    *map(str, files)], check=True)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # Stand-in for Blender's bundled site-packages: the same modules bpy itself depends on.
    import importlib

    for module in BLENDER_PROVIDED:
        src = Path(importlib.import_module(module).__file__).parent
        shutil.copytree(src, Path(site) / module)
    return python


def test_bundled_wheels_import_in_a_clean_venv(wheel_venv):
    code = (
        "import sys, vosk, sounddevice, pocketsphinx, srt, tqdm, websockets, cffi\n"
        "from importlib.metadata import version\n"
        "assert sys.prefix != sys.base_prefix\n"
        "for m in (vosk, sounddevice, pocketsphinx):\n"
        "    assert m.__file__.startswith(sys.prefix), m.__file__\n"
        "import os\n"
        "model = pocketsphinx.get_model_path()\n"
        "assert os.path.isfile(os.path.join(model, 'en-us', 'cmudict-en-us.dict')), model\n"
        "assert sounddevice.get_portaudio_version()[0] > 0\n"
        "assert hasattr(vosk, 'KaldiRecognizer') and hasattr(vosk, 'Model')\n"
        "print(version('vosk'), version('cffi'), version('pocketsphinx'), version('sounddevice'))\n"
    )
    result = subprocess.run([str(wheel_venv), "-I", "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["0.3.45", "2.1.1", "5.1.1", "0.5.6"]


def test_blender_installs_the_wheels_from_the_zip(addon):
    """After Install from Disk, Blender's extension site-packages holds this Python's set."""
    import bpy

    profile = Path(os.environ["BLENDER_USER_RESOURCES"])
    site = profile / "extensions" / ".local" / "lib" / f"python{PY}" / "site-packages"
    installed = sorted(p.name for p in site.glob("*.dist-info"))
    expected = sorted({"cffi-2.1.1", "colorama-0.4.6", "pocketsphinx-5.1.1", "pycparser-3.12",
                       "sounddevice-0.5.6", "srt-3.5.3", "tqdm-4.70.1", "vosk-0.3.45",
                       "websockets-17.4"})
    assert [n[:-len(".dist-info")] for n in installed] == expected
    assert list(site.glob(f"_cffi_backend.cpython-{CP[2:]}-*.so"))
    for other in OTHER_CPS:
        assert not list(site.glob(f"**/*cpython-{other[2:]}*")), other
    assert bpy.app.version >= (4, 2, 0)
    # Blender puts that folder on sys.path (in real Blender ahead of its own site-packages; with
    # the bpy module it is appended, so the dev venv's copies would win an import here) and
    # every bundled module is importable from it.
    import importlib.machinery

    assert str(site) in sys.path
    for module in ("vosk", "pocketsphinx", "sounddevice", "_cffi_backend", "cffi", "srt", "tqdm",
                   "websockets", "pycparser"):
        spec = importlib.machinery.PathFinder.find_spec(module, [str(site)])
        assert spec is not None and spec.origin.startswith(str(site)), (module, spec)


SYSCONFIG_PLATFORM = {"linux-x64": "linux-x86_64", "windows-x64": "win-amd64",
                      "macos-arm64": "macosx-11.0-arm64", "macos-x64": "macosx-11.0-x86_64"}


def test_blenders_own_wheel_selection_per_platform(zips, monkeypatch):
    """Run Blender's install-time filter + de-duplication on each zip's wheel list, as Blender
    on that platform with this Python would: one wheel per project, the right one."""
    import importlib
    import sysconfig

    import bpy  # noqa: F401  bl_pkg needs it

    ops = importlib.import_module("bl_pkg.bl_extension_ops")
    wheel_manager = importlib.import_module("_bpy_internal.extensions.wheel_manager")
    for platform, path in zips.items():
        monkeypatch.setattr(sysconfig, "get_platform", lambda p=platform: SYSCONFIG_PLATFORM[p])
        compatible = ops._extensions_wheel_filter_for_this_system(
            ["./wheels/" + n for n in zip_wheels(path)])
        skip = wheel_manager.wheel_list_deduplicate_as_skip_set([("voice_anim", compatible)])
        chosen = sorted(Path(w).name for w in compatible if w not in skip)
        projects = [n.split("-", 1)[0] for n in chosen]
        assert sorted(projects) == ["cffi", "colorama", "pocketsphinx", "pycparser",
                                    "sounddevice", "srt", "tqdm", "vosk", "websockets"], chosen
        for name in chosen:
            assert wheels.wheel_pythons(name) & {"3", PY}, (platform, name)
            assert {"any", platform} & wheels.wheel_platforms(name), (platform, name)
        sounddevice = next(n for n in chosen if n.startswith("sounddevice-"))
        assert sounddevice.endswith("-any.whl") == (platform == "linux-x64"), sounddevice


def test_every_blender_python_accepts_every_zip(zips, manifest):
    """Blender derives the Pythons an extension supports from its wheels' tags and refuses the
    zip on any other ("This Python version (3.14) isn't compatible with (3.13, 3.11)"): run its
    own check on each zip's manifest for Python 3.11, 3.13 and 3.14 (distribution builds)."""
    import importlib
    import tomllib

    import bpy  # noqa: F401  bl_pkg needs it

    utils = importlib.import_module("bl_pkg.bl_extension_utils")
    if not hasattr(utils, "pkg_manifest_params_compatible_or_error"):
        pytest.skip("this bpy's bl_pkg has no manifest compatibility check to call")
    assert wheels.PYTHONS == ("3.11", "3.13", "3.14")
    for platform, path in zips.items():
        with zipfile.ZipFile(path) as z:
            listed = tomllib.loads(z.read("blender_manifest.toml").decode())["wheels"]
        found = utils.python_versions_from_wheels(listed)
        assert not isinstance(found, str), found
        claimed = [".".join(map(str, v)) for v in found]
        assert {"3.11", "3.13", "3.14"} <= set(claimed), (platform, claimed)
        for python in wheels.PYTHONS:
            major, minor = map(int, python.split("."))
            error = utils.pkg_manifest_params_compatible_or_error(
                blender_version_min=manifest["blender_version_min"], blender_version_max="",
                platforms=[platform], python_versions=claimed, this_platform=platform,
                this_blender_version=(5, 2, 0), this_python_version=(major, minor, 0),
                error_fn=print)
            assert error is None, (platform, python, error)


def test_python_3_14_gets_every_wheel_but_pocketsphinx(zips):
    """pocketsphinx 5.1.1 publishes no cp314 wheel: on Python 3.14 the zip installs without it
    (cffi has its cp314 build), and the Voice panel says why (``DependencyCheck.why_missing``)."""
    for platform, path in zips.items():
        served = [n for n in zip_wheels(path) if wheels.wheel_serves(n, platform, "3.14")]
        projects = sorted({n.split("-", 1)[0] for n in served})
        assert projects == ["cffi", "colorama", "pycparser", "sounddevice", "srt", "tqdm",
                            "vosk", "websockets"], (platform, served)
        (cffi,) = [n for n in served if n.startswith("cffi-")]
        assert wheels.wheel_pythons(cffi) == {"3.14"}, cffi


def test_why_missing_names_the_python_without_a_wheel(addon, monkeypatch):
    import importlib

    listening = importlib.import_module(addon + ".operators.voice.listening")
    why = listening.DependencyCheck.why_missing
    assert why("pocketsphinx") == "pocketsphinx is not installed"   # this Python has its wheel
    assert why("vosk") == "vosk is not installed"                   # py3 wheels serve every Python
    monkeypatch.setattr(sys, "version_info", (3, 14, 0, "final", 0))
    assert why("pocketsphinx") == ("pocketsphinx is not available: it publishes no wheel for "
                                   "Python 3.14, the Python of this Blender")
    assert why("vosk") == "vosk is not installed"


def test_blender_4_2_0_keeps_the_python_3_11_wheels(zips):
    """Blender 4.2.0 filters wheels by platform only, then keeps, per project, the greatest
    version and then the lexically greatest file name (its de-duplication, unchanged since).
    The build tag on the cp313 wheels must make it keep the cp311 ones (checked by hand with
    the bpy 4.2.0 wheel too: it installs _cffi_backend.cpython-311 and imports vosk)."""
    import importlib

    import bpy  # noqa: F401

    wheel_manager = importlib.import_module("_bpy_internal.extensions.wheel_manager")
    for platform, path in zips.items():
        for_platform = [f"/ext/voice_anim/wheels/{n}" for n in zip_wheels(path)
                        if {"any", platform} & wheels.wheel_platforms(n)]
        skip = wheel_manager.wheel_list_deduplicate_as_skip_set([("voice_anim", for_platform)])
        chosen = [Path(w).name for w in for_platform if w not in skip]
        for package in BINARY_PACKAGES:
            (name,) = [n for n in chosen if n.startswith(package + "-")]
            assert wheels.wheel_pythons(name) == {"3.11"}, (platform, name)
