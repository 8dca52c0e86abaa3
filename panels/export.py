"""The "Export" sub-panel: write each character's baked performance as FBX, glTF or BVH."""
import bpy

from ..operators.export.performance import performance_of
from ..operators.navigation import scene_io
from .main import VoiceAnimPanel
from .text import Fit


def baked_lines(scene) -> list[tuple[str, str]]:
    """(text, icon) per character: the frames its baked performance covers, or that it has none."""
    lines = []
    for obj in scene_io.characters(scene):
        action = performance_of(obj)
        if action is None:
            lines.append((f"{obj.name}: not baked", 'ERROR'))
        else:
            lo, hi = action.frame_range
            lines.append((f"{obj.name}: frames {int(round(lo))}-{int(round(hi))}", 'CHECKMARK'))
    return lines


class VOICEANIM_PT_export(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Export"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 6
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        fit = Fit(context, "Export")
        lines = baked_lines(context.scene)
        fit.operator(layout, "voiceanim.export_performance", "Export Performance...", 'EXPORT')
        if not lines:
            fit.label(layout, "No characters: add one in Characters", icon='INFO')
            return
        if all(icon == 'ERROR' for _, icon in lines):
            fit.label(layout, "Bake Performance (Simulate) first: export writes the baked action",
                      icon='INFO')
        box = layout.box()
        inner = fit.box()
        for text, icon in lines:
            inner.label(box, text, icon=icon)


classes = (VOICEANIM_PT_export,)
register, unregister = bpy.utils.register_classes_factory(classes)
