"""Find the extension's Blender side (``operators``) from a CLI verb that needs bpy.

Inside Blender, or with the extension installed and enabled, the core is loaded as
``bl_ext.<repo>.voice_anim.voice_anim`` and its parent package is the add-on. Run from a
checkout (``python -m voice_anim``), the checkout's root is imported by path under
:data:`SOURCE_MODULE`, so the add-on's relative imports work without installing it.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]   # the extension root (holds __init__.py)
SOURCE_MODULE = "voice_anim_addon"
CORE_PACKAGE = __package__.rpartition(".")[0]   # "voice_anim", or "bl_ext.<repo>.voice_anim.voice_anim"


def enclosing_addon() -> str | None:
    """The add-on package this core was loaded from, or None when it runs from a checkout."""
    return CORE_PACKAGE.rpartition(".")[0] or None


def source_addon() -> str:
    """Import the checkout's root (the extension's package) as :data:`SOURCE_MODULE`."""
    if SOURCE_MODULE in sys.modules:
        return SOURCE_MODULE
    init = ROOT / "__init__.py"
    if not init.exists():
        raise ImportError(f"no add-on package at {ROOT}")
    spec = importlib.util.spec_from_file_location(SOURCE_MODULE, init,
                                                  submodule_search_locations=[str(ROOT)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[SOURCE_MODULE] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[SOURCE_MODULE]
        raise
    return SOURCE_MODULE


def addon_module(submodule: str):
    """``<add-on>.<submodule>``: the enclosing add-on's, else the checkout's."""
    return importlib.import_module(f"{enclosing_addon() or source_addon()}.{submodule}")
