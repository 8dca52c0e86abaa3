"""Registration against the installed extension: conventions, documented properties, no leaks.

The bpy-free layout checks (the core never imports bpy, relative imports only) are in
``tests/core/test_layout.py``.
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from devtools.paths import ROOT
from tests.support import ADDON_MODULE


def _our_classes(bpy) -> set[str]:
    names = set()
    for name in dir(bpy.types):
        if name.startswith(("VOICEANIM_", "VoiceAnim")):
            names.add(name)
    return names


def _our_handlers(bpy) -> list[str]:
    found = []
    for attr in dir(bpy.app.handlers):
        handlers = getattr(bpy.app.handlers, attr)
        if isinstance(handlers, list):
            for fn in handlers:
                if "voice_anim" in getattr(fn, "__module__", "") or "voice_anim" in repr(fn):
                    found.append(f"{attr}:{fn}")
    return found


def _our_draw_handlers_and_timers(bpy) -> list[str]:
    found = []
    for name, module in list(sys.modules.items()):
        if not name.startswith(ADDON_MODULE) or module is None:
            continue
        for value in vars(module).values():
            if callable(value) and getattr(value, "__module__", "") == name:
                try:
                    if bpy.app.timers.is_registered(value):
                        found.append(f"timer {name}.{value.__name__}")
                except (TypeError, ValueError):
                    pass
    return found


def _our_menu_entries(bpy) -> list[str]:
    """Draw functions of ours appended to Blender's menus, headers and panels. Reads the
    ``_draw_funcs`` list without calling ``_dyn_ui_initialize`` (which would wrap every
    class's draw for the rest of the session)."""
    found = []
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name)
        if not (isinstance(cls, type) and issubclass(cls, (bpy.types.Menu, bpy.types.Header, bpy.types.Panel))):
            continue
        draw = cls.__dict__.get("draw")
        for fn in getattr(draw, "_draw_funcs", None) or ():
            if "voice_anim" in getattr(fn, "__module__", ""):
                found.append(f"{name}:{fn.__name__}")
    return found


def test_register_unregister_register_leaks_nothing(blender):
    import addon_utils

    bpy = blender
    registered = _our_classes(bpy)
    assert "VOICEANIM_OT_add_character" in registered
    assert hasattr(bpy.types.Scene, "voice_anim") and hasattr(bpy.types.Object, "voice_anim")

    addon_utils.disable(ADDON_MODULE, default_set=True)
    assert _our_classes(bpy) == set(), "classes left registered after unregister"
    assert not hasattr(bpy.types.Scene, "voice_anim")
    assert not hasattr(bpy.types.Object, "voice_anim")
    assert _our_handlers(bpy) == []
    assert _our_draw_handlers_and_timers(bpy) == []
    assert _our_menu_entries(bpy) == [], "menu draw functions left appended"

    addon_utils.enable(ADDON_MODULE, default_set=True, handle_error=_raise)
    assert _our_classes(bpy) == registered
    assert hasattr(bpy.types.Scene, "voice_anim")
    assert any("add_menu_entry" in e for e in _our_menu_entries(bpy))
    assert bpy.ops.voiceanim.add_character() == {'FINISHED'}


def _raise(exc):
    raise exc


def test_naming_conventions(blender):
    bpy = blender
    for name in _our_classes(bpy):
        cls = getattr(bpy.types, name)
        if "_OT_" in name:
            prefix, _, op = name.partition("_OT_")
            assert prefix == "VOICEANIM"
            idname = cls.bl_rna.identifier if hasattr(cls, "bl_rna") else name
            assert idname == name
            assert hasattr(bpy.ops.voiceanim, op), f"{name} should be bpy.ops.voiceanim.{op}"
            assert cls.__doc__ and cls.__doc__.strip(), f"{name} needs a docstring (its tooltip)"
        elif "_PT_" in name:
            assert name.startswith("VOICEANIM_PT_")
            assert getattr(cls, "bl_category", "Voice Anim") == "Voice Anim"
            assert cls.bl_space_type == 'VIEW_3D' and cls.bl_region_type == 'UI'
    prefs = bpy.context.preferences.addons[ADDON_MODULE].preferences
    assert prefs is not None and type(prefs).bl_idname == ADDON_MODULE


def test_operator_properties_are_documented(blender):
    bpy = blender
    for name in _our_classes(bpy):
        if "_OT_" not in name:
            continue
        op = getattr(bpy.ops.voiceanim, name.partition("_OT_")[2])
        for prop in op.get_rna_type().properties:
            if prop.identifier == "rna_type" or prop.is_hidden:
                continue
            assert prop.name, f"{name}.{prop.identifier} has no name"
            assert prop.description, f"{name}.{prop.identifier} has no description"


def test_settings_live_in_one_group_per_datablock(blender):
    bpy = blender
    scene_props = {p.identifier for p in bpy.types.Scene.bl_rna.properties}
    object_props = {p.identifier for p in bpy.types.Object.bl_rna.properties}
    ours_scene = {p for p in scene_props if "voice" in p.lower()}
    ours_object = {p for p in object_props if "voice" in p.lower()}
    assert ours_scene == {"voice_anim"}
    assert ours_object == {"voice_anim"}
    settings = bpy.context.scene.voice_anim
    for group in ("retarget", "nav", "voice", "commands"):
        assert hasattr(settings, group)


def test_registration_survives_missing_optional_dependencies(built_zip, tmp_path):
    """No PortAudio, no vosk, no sounddevice: the add-on still registers and says why."""
    code = f"""
import sys, os
for name in ("sounddevice", "_sounddevice", "vosk", "pocketsphinx"):
    sys.modules[name] = None
import bpy, addon_utils
r = bpy.ops.extensions.package_install_files(filepath={str(built_zip)!r}, repo="user_default", enable_on_install=True)
assert r == {{'FINISHED'}}, r
assert {ADDON_MODULE!r} in bpy.context.preferences.addons
assert hasattr(bpy.types.Scene, "voice_anim")
assert bpy.ops.voiceanim.add_character() == {{'FINISHED'}}
print("registered-ok")
"""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "profile"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert "registered-ok" in out.stdout, out.stdout + out.stderr


def test_registration_errors_are_raised_and_undone():
    """A failing register() re-raises after unregistering what was already registered."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("ordering", ROOT / "operators" / "ordering.py")
    ordering = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ordering)
    log = []

    class Ok:
        def register(self):
            log.append("ok+")

        def unregister(self):
            log.append("ok-")

    class Broken:
        def register(self):
            raise RuntimeError("broken register")

        def unregister(self):
            log.append("broken-")

    with pytest.raises(RuntimeError, match="broken register"):
        ordering.register_in_order([Ok(), Broken(), Ok()])
    assert log == ["ok+", "ok-"]
