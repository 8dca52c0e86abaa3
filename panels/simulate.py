"""The "Simulate" sub-panel: Run Live, Bake Frames, Clear Baked Keys, what the last run did."""
import json

import bpy

from .main import VoiceAnimPanel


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
        row = layout.row(align=True)
        row.scale_y = 1.3
        row.operator("voiceanim.simulate", text="Run Live", icon='PLAY')
        row.operator("voiceanim.bake_simulation", text="Bake Frames", icon='REC')
        row = layout.row(align=True)
        row.prop(scene, "frame_start", text="Start")
        row.prop(scene, "frame_end", text="End")
        layout.operator("voiceanim.clear_baked", icon='TRASH')
        queued = len(scene.voice_anim.commands.items)
        if queued:
            layout.label(text=f"{queued} command(s) queued", icon='SORTTIME')
        if nav.last_report:
            box = layout.box()
            box.label(text=nav.last_report[:120], icon='INFO')
            for line in report_lines(nav):
                box.label(text=line[:120])


classes = (VOICEANIM_PT_simulate,)
register, unregister = bpy.utils.register_classes_factory(classes)
