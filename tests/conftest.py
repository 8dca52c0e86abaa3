"""Shared fixtures.

Blender tests run against the real ``bpy`` module from PyPI, with the extension built by
``scripts/build.py`` and installed from its zip into an isolated user profile, the way a user
installs it ("Install from Disk"). Core tests (``tests/core/``) need none of this and never
import bpy; Blender tests are in ``tests/blender/``, shared helpers in ``tests/support/``.

* ``addon`` (session): build, install, enable; returns the module name
  (``bl_ext.user_default.voice_anim``).
* ``blender`` (function): factory settings (preferences included), the add-on enabled again,
  and yields ``bpy``. Every test that touches bpy data uses it.
* ``mocap`` (function): the shared mocap corpus (``../shared/mocap``), or skip.
* ``server`` (function): a model server on 127.0.0.1 (``tests/support/model_server.py``).
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# The one sys.path edit of the suite: from the project root, `voice_anim` (the bpy-free core),
# `devtools` and `tests.support` import; from scripts/, `build` and `wheels`.
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]

from devtools.paths import MOCAP  # noqa: E402
from tests.support import ADDON_MODULE  # noqa: E402
from tests.support.model_server import ModelServer  # noqa: E402

# The isolated Blender profile must be chosen before bpy is first imported anywhere.
_PROFILE = tempfile.mkdtemp(prefix="voice_anim_profile_")
os.environ["BLENDER_USER_RESOURCES"] = _PROFILE


_EXIT_STATUS = [0]


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS[0] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Leave a process that imported bpy the way the CLI does (``voice_anim.cli.exit_process``):
    after pytest's report, the atexit handlers (Blender's own shutdown) and ``os._exit`` with
    pytest's exit status. bpy's C++ static destructors can deadlock at exit (bpy 4.5: the
    delayed-file-close thread's condition variable destroyed while that thread waits on it),
    and bpy 4.2 can segfault there; both come after every result is written."""
    if "bpy" in sys.modules:
        from voice_anim.cli import exit_process

        exit_process(_EXIT_STATUS[0])


def pytest_report_header(config):
    from importlib.metadata import PackageNotFoundError, version

    try:
        bpy_version = version("bpy")
    except PackageNotFoundError:
        bpy_version = "not installed"
    return [f"voice_anim: bpy {bpy_version} (Python {sys.version.split()[0]}, {sys.prefix})",
            f"voice_anim: Blender profile {_PROFILE}",
            f"voice_anim: extension zip {os.environ.get('VOICE_ANIM_TEST_ZIP') or 'built here'}"]


@pytest.fixture(scope="session")
def built_zip(tmp_path_factory) -> Path:
    """The linux-x64 zip: ``$VOICE_ANIM_TEST_ZIP`` when set (``./run test`` builds it once and
    every bpy version installs that same file, as users install one zip in any Blender), else
    built here."""
    shared = os.environ.get("VOICE_ANIM_TEST_ZIP")
    if shared:
        assert Path(shared).is_file(), f"VOICE_ANIM_TEST_ZIP={shared} is not a file"
        return Path(shared)
    import build  # scripts/build.py

    out = tmp_path_factory.mktemp("dist")
    zips = build.build(out, ["linux-x64"])
    assert len(zips) == 1, zips
    return zips[0]


@pytest.fixture(scope="session")
def addon(built_zip) -> str:
    import bpy

    result = bpy.ops.extensions.package_install_files(
        filepath=str(built_zip), repo="user_default", enable_on_install=True)
    assert result == {'FINISHED'}, result
    assert ADDON_MODULE in bpy.context.preferences.addons, "the extension did not enable"
    return ADDON_MODULE


def _reset(bpy) -> None:
    import addon_utils

    bpy.ops.wm.read_factory_settings(use_empty=False)
    addon_utils.enable(ADDON_MODULE, default_set=True, handle_error=_raise)
    assert ADDON_MODULE in bpy.context.preferences.addons


def _raise(exc):
    raise exc


@pytest.fixture
def blender(addon):
    """Factory settings with the add-on enabled; yields the real ``bpy`` module."""
    import bpy

    _reset(bpy)
    yield bpy


@pytest.fixture
def mocap() -> Path:
    if not MOCAP.is_dir():
        pytest.skip(f"shared mocap corpus not found at {MOCAP}")
    return MOCAP


@pytest.fixture
def server():
    s = ModelServer()
    yield s
    s.close()
