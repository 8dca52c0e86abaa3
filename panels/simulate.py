"""The "Simulate" sub-panel: Run Live, Bake Frames, Clear Baked Keys, what the last run did."""
import json

import bpy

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
