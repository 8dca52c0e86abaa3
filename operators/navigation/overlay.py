"""Optional 3D-viewport overlay of the navigation grid: extent, blocked cells, safety border,
character paths.

The simulation session publishes plain numpy arrays with ``publish()``; the draw callback only
reads them, so drawing never touches the planner. The draw handler is added and removed in pairs
by ``sync(enabled)`` (the scene setting ``show_overlay`` calls it, and ``unregister`` turns it
off). In background mode (the bpy module, ``blender -b``) there is no viewport: ``sync`` does
nothing there, so the bake and the tests never reach the gpu module.
"""
from __future__ import annotations

import bpy
import numpy as np


class _OverlayState:
    """The one draw handler and the geometry it draws (world-space float32 arrays)."""

    def __init__(self):
        self.handle = None
        self.border = np.zeros((0, 3), np.float32)    # line pairs: grid outline
        self.blocked = np.zeros((0, 3), np.float32)   # points: blocked cells
        self.clearance = np.zeros((0, 3), np.float32)  # points: safety border cells
        self.paths = np.zeros((0, 3), np.float32)     # line pairs: current path of each character


_state = _OverlayState()


def publish(border=None, blocked=None, clearance=None, paths=None) -> None:
    """Replace the drawn geometry; any argument left None keeps its previous value."""
    for name, value in (("border", border), ("blocked", blocked), ("clearance", clearance),
                        ("paths", paths)):
        if value is not None:
            setattr(_state, name, np.asarray(value, np.float32).reshape(-1, 3))
    if _state.handle is not None:
        for window in getattr(bpy.context.window_manager, "windows", ()):
            for area in window.screen.areas:
                if area.type == 'VIEW_3D':
                    area.tag_redraw()


def _draw():
    # Imported here: gpu needs a display, and only drawing (in a window) uses it.
    import gpu
    from gpu_extras.batch import batch_for_shader

    shader = gpu.shader.from_builtin('UNIFORM_COLOR')
    gpu.state.blend_set('ALPHA')
    gpu.state.point_size_set(4.0)
    for kind, coords, color in (('LINES', _state.border, (1.0, 1.0, 1.0, 0.6)),
                                ('POINTS', _state.clearance, (1.0, 0.8, 0.1, 0.5)),
                                ('POINTS', _state.blocked, (1.0, 0.15, 0.1, 0.8)),
                                ('LINES', _state.paths, (0.1, 0.9, 1.0, 0.9))):
        if len(coords) == 0:
            continue
        batch = batch_for_shader(shader, kind, {"pos": coords})
        shader.uniform_float("color", color)
        batch.draw(shader)
    gpu.state.point_size_set(1.0)
    gpu.state.blend_set('NONE')


def enabled() -> bool:
    return _state.handle is not None


def sync(enable: bool) -> None:
    """Add the draw handler when ``enable`` and it is missing, remove it when not."""
    if enable and _state.handle is None and not bpy.app.background:
        _state.handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_VIEW')
    elif not enable and _state.handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_state.handle, 'WINDOW')
        _state.handle = None
