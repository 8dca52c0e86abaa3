"""The "Scene" sub-panel: grid, obstacles, targets, overlay; motion settings below it."""
import bpy

from ..operators.navigation import scene_io
from .main import VoiceAnimPanel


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
        layout.prop(nav, "ground_object")
        layout.prop(nav, "auto_extent")
        col = layout.column(align=True)
        col.enabled = not nav.auto_extent or nav.ground_object is None
        col.prop(nav, "grid_origin")
        col.prop(nav, "grid_width", text="Grid Size X")
        col.prop(nav, "grid_height", text="Y")
        layout.prop(nav, "cell_size")
        layout.prop(nav, "show_overlay")

        layout.separator()
        layout.prop(nav, "obstacles_collection")
        obstacles = scene_io.obstacle_objects(scene)
        row = layout.row()
        row.label(text=f"{len(obstacles)} obstacle{'s' if len(obstacles) != 1 else ''}",
                  icon='MESH_CUBE')
        row.operator("voiceanim.add_obstacle", icon='ADD')

        layout.prop(nav, "targets_collection")
        targets = scene_io.target_objects(scene)
        col = layout.column(align=True)
        for obj in targets[:6]:
            col.label(text=obj.name, icon='EMPTY_SINGLE_ARROW')
        if len(targets) > 6:
            col.label(text=f"... and {len(targets) - 6} more")
        if not targets:
            col.label(text="No targets: add one at the 3D cursor", icon='INFO')
        layout.operator("voiceanim.add_target", icon='ADD')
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
        nav = context.scene.voice_anim.nav
        col = layout.column(align=True)
        col.prop(nav, "radius")
        col.prop(nav, "clearance")
        col = layout.column(align=True)
        col.prop(nav, "walk_speed")
        col.prop(nav, "run_speed")
        col.prop(nav, "turn_rate")
        layout.prop(nav, "heading_mode")
        col = layout.column(align=True)
        col.prop(nav, "max_step")
        col.prop(nav, "max_slope")
        layout.prop(nav, "obstacle_size")
        layout.prop(nav, "use_clips")
        layout.prop(nav, "time_budget_ms")


classes = (VOICEANIM_PT_navigation, VOICEANIM_PT_navigation_grid)
register, unregister = bpy.utils.register_classes_factory(classes)
