"""The "Scene" sub-panel: grid, obstacles, targets, overlay; motion settings below it."""
import bpy

from ..operators.navigation import scene_io
from ..operators.navigation.props import OBSTACLES_COLLECTION, TARGETS_COLLECTION
from .main import VoiceAnimPanel
from .text import Fit


def _collection_in_effect(layout, fit, nav, name: str, coll, default: str) -> None:
    """The collection field, and when it is empty the collection used instead."""
    fit.split_prop(layout, nav, name)
    if getattr(nav, name) is None:
        fit.label(layout, f"Using \u201c{coll.name if coll else default}\u201d"
                  + ("" if coll else " (made when needed)"), icon='INFO')


class VOICEANIM_PT_navigation(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Scene"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 3

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        nav = scene.voice_anim.nav
        layout.use_property_split = True
        layout.use_property_decorate = False
        fit = Fit(context, "Scene")
        fit.split_prop(layout, nav, "ground_object")
        fit.split_prop(layout, nav, "auto_extent")
        col = layout.column(align=True)
        col.enabled = not nav.auto_extent or nav.ground_object is None
        fit.split_prop(col, nav, "grid_origin")
        fit.split_prop(col, nav, "grid_width", text="Grid Size X")
        fit.split_prop(col, nav, "grid_height", text="Y")
        fit.split_prop(layout, nav, "cell_size")
        fit.split_prop(layout, nav, "show_overlay", text="Grid Overlay")

        layout.separator()
        _collection_in_effect(layout, fit, nav, "obstacles_collection",
                              scene_io.obstacles_collection(scene), OBSTACLES_COLLECTION)
        obstacles = scene_io.obstacle_objects(scene)
        row = layout.row()
        half = fit.part(0.5)
        half.label(row, f"{len(obstacles)} obstacle{'s' if len(obstacles) != 1 else ''}",
                   icon='MESH_CUBE', wrap=False)
        half.operator(row, "voiceanim.add_obstacle", "Add Obstacle", 'ADD')

        _collection_in_effect(layout, fit, nav, "targets_collection",
                              scene_io.targets_collection(scene), TARGETS_COLLECTION)
        targets = scene_io.target_objects(scene)
        col = layout.column(align=True)
        for obj in targets[:6]:
            fit.label(col, obj.name, icon='EMPTY_SINGLE_ARROW')
        if len(targets) > 6:
            fit.label(col, f"... and {len(targets) - 6} more")
        if not targets:
            fit.label(col, "No targets: add one at the 3D cursor", icon='INFO')
        fit.operator(layout, "voiceanim.add_target", "Add Target", 'ADD')
        obj = context.active_object
        if obj is not None and obj.type == 'EMPTY':
            layout.prop(obj.voice_anim.nav, "is_target")

class VOICEANIM_PT_navigation_grid(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Motion"
    bl_parent_id = "VOICEANIM_PT_navigation"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        nav = context.scene.voice_anim.nav
        fit = Fit(context, "Motion")
        # short labels; the full names and what they do are in the tooltips
        for group in (("radius", "Radius"), ("clearance", "Clearance")), \
                     (("walk_speed", None), ("run_speed", None), ("turn_rate", None)), \
                     (("heading_mode", None),), (("max_step", None), ("max_slope", None)), \
                     (("obstacle_size", "Cube Size"),), (("use_clips", None),), \
                     (("time_budget_ms", "Budget"),):
            col = layout.column(align=True)
            for name, text in group:
                fit.split_prop(col, nav, name, text=text)

classes = (VOICEANIM_PT_navigation, VOICEANIM_PT_navigation_grid)
register, unregister = bpy.utils.register_classes_factory(classes)
