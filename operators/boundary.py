"""One error boundary for every operator: an error is one line in the status bar, never a lost
scene or a Python traceback dialog.

:func:`guard` wraps ``execute``, ``invoke`` and ``modal`` of the add-on's operator classes
before they are registered. An exception that escapes them is reported with
``self.report({'ERROR'}, ...)`` as one line and the operator returns ``{'CANCELLED'}``; for a
modal operator the operator's own ``cancel`` runs first, so the scene is put back as on ESC.
Our own errors (:class:`~voice_anim.errors.VoiceAnimError`) and file-system errors already say
what is wrong and what to do, so they are reported as they are. Anything else is a bug: the
line says so and the traceback goes to the system console, where a bug report can copy it.
Undo then takes back whatever the operator had changed before it failed.
"""
from __future__ import annotations

import functools
import traceback

import bpy

from ..voice_anim.errors import VoiceAnimError, one_line

_GUARDED = "_voice_anim_guarded"


def error_line(operator, err: BaseException) -> str:
    """The one line the user sees for ``err`` raised inside ``operator``."""
    label = getattr(operator, "bl_label", type(operator).__name__)
    if isinstance(err, (VoiceAnimError, OSError)):
        return f"{label}: {one_line(err)}"
    return (f"{label} failed ({one_line(err)}); this is a bug in Voice Anim, "
            f"the details are in the system console")


def _report(operator, err: BaseException) -> None:
    if not isinstance(err, (VoiceAnimError, OSError)):
        traceback.print_exc()
    line = error_line(operator, err)
    try:
        operator.report({'ERROR'}, line)
    except Exception:   # the operator is being freed: the console still has the line
        print(f"Voice Anim: {line}")


def _guard_execute(fn):
    @functools.wraps(fn)
    def execute(self, context):
        try:
            return fn(self, context)
        except Exception as err:
            _report(self, err)
            return {'CANCELLED'}
    setattr(execute, _GUARDED, True)
    return execute


def _guard_event(fn, modal: bool):
    @functools.wraps(fn)
    def handler(self, context, event):
        try:
            return fn(self, context, event)
        except Exception as err:
            if modal and hasattr(self, "cancel"):
                try:
                    self.cancel(context)   # put the scene back, as ESC does
                except Exception:
                    traceback.print_exc()
            _report(self, err)
            return {'CANCELLED'}
    setattr(handler, _GUARDED, True)
    return handler


def guard(classes) -> None:
    """Wrap ``execute``/``invoke``/``modal`` of every operator class in ``classes`` (once)."""
    for cls in classes:
        if not (isinstance(cls, type) and issubclass(cls, bpy.types.Operator)):
            continue
        for name in ("execute", "invoke", "modal"):
            fn = getattr(cls, name, None)
            if fn is None or getattr(fn, _GUARDED, False):
                continue
            wrapped = _guard_execute(fn) if name == "execute" else _guard_event(fn, name == "modal")
            setattr(cls, name, wrapped)
