"""The "Simulate" sub-panel: Run Live, Bake Frames, Clear Baked Keys, Bake Performance (with its
options), what the last run did."""
import json

import bpy

from ..operators.navigation import scene_io
from .main import VoiceAnimPanel
from .text import Fit


def report_lines(nav) -> list[str]:
    """Short per-character lines of the last run (``NavSceneSettings.run_report``)."""
    try:
        reports = json.loads(nav.run_report) if nav.run_report else []
    except ValueError:
        return []
    lines = []
    for r in reports:
        arrived = ", ".join(f"{where} @{frame}" for frame, where in r.get("arrivals", []))
        lines.append(f"{r.get('name')}: {r.get('path_length') or 0:.1f} m"
                     + (f", arrived {arrived}" if arrived else "")
                     + f", {len(r.get('commands', []))} command(s)")
    return lines


def draw_bake_performance(layout, fit, scene) -> None:
    """Bake Performance and its options (the scene's settings, which the button uses), and
    which characters have a baked performance."""
    nav = scene.voice_anim.nav
    box = layout.box()
    inner = fit.box()
    col = box.column()
    col.use_property_split = True
    col.use_property_decorate = False
    inner.split_prop(col, nav, "performance_every_frame", text="Every Frame")
    row = col.row()
    row.enabled = not nav.performance_every_frame
    inner.split_prop(row, nav, "performance_tolerance")
    inner.split_prop(col, nav, "performance_keep_nla")
    inner.operator(box, "voiceanim.bake_performance", "Bake Performance", 'ACTION')
    baked = [o.name for o in scene_io.characters(scene) if o.voice_anim.nav.performance]
    if baked:
        inner.label(box, f"Baked: {', '.join(baked)}", icon='CHECKMARK')


class VOICEANIM_PT_simulate(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Simulate"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 5

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        nav = scene.voice_anim.nav
        fit = Fit(context, "Simulate")
        row = layout.row(align=True)
        row.scale_y = 1.3
        fit.operator(row, "voiceanim.simulate", "Run Live", 'PLAY', of=2)
        fit.operator(row, "voiceanim.bake_simulation", "Bake Frames", 'REC', of=2)
        row = layout.row(align=True)
        row.prop(scene, "frame_start", text="Start")
        row.prop(scene, "frame_end", text="End")
        fit.operator(layout, "voiceanim.clear_baked", "Clear Baked Keys", 'TRASH')
        draw_bake_performance(layout, fit, scene)
        queued = len(scene.voice_anim.commands.items)
        if queued:
            fit.label(layout, f"{queued} command(s) queued", icon='SORTTIME')
        if nav.last_report:
            box = layout.box()
            inner = fit.box()
            inner.label(box, nav.last_report, icon='INFO')
            for line in report_lines(nav):
                inner.label(box, line)

classes = (VOICEANIM_PT_simulate,)
register, unregister = bpy.utils.register_classes_factory(classes)
