"""Navigation sub-panel: grid and motion settings, Simulate / Bake, per-character status."""
import bpy

from .main import VoiceAnimPanel


class VOICEANIM_PT_navigation(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Navigation"
    bl_parent_id = "VOICEANIM_PT_main"

    def draw(self, context):
        from ..operators import scene_io

        layout = self.layout
        scene = context.scene
        nav = scene.voice_anim.nav
        row = layout.row(align=True)
        row.scale_y = 1.3
        row.operator("voiceanim.simulate", icon='PLAY')
        row.operator("voiceanim.bake_simulation", icon='REC')
        layout.prop(nav, "show_overlay")

        chars = scene_io.characters(scene)
        box = layout.box()
        if not chars:
            box.label(text="No characters: add one, or flag an armature/empty below",
                      icon='INFO')
        for number, obj in enumerate(chars, 1):
            col = box.column(align=True)
            row = col.row()
            row.label(text=f"{number}. {obj.name}", icon='ARMATURE_DATA'
                      if obj.type == 'ARMATURE' else 'EMPTY_AXIS')
            if obj.voice_anim.nav.clip:
                row.label(text=f"{obj.voice_anim.nav.clip}  {obj.voice_anim.nav.speed:.2f} m/s")
            status = obj.voice_anim.nav.status
            if status:
                col.label(text=status, icon='ERROR' if "unreachable" in status
                          or "stuck" in status else 'INFO')
            col.prop(obj.voice_anim.nav, "goal")
        if nav.last_report:
            layout.label(text=nav.last_report[:120])

        obj = context.active_object
        if obj is not None and obj.type in {'ARMATURE', 'EMPTY'}:
            layout.prop(obj.voice_anim.nav, "is_character")
        if obj is not None and obj.type == 'EMPTY':
            layout.prop(obj.voice_anim.nav, "is_target")
        if obj is not None and obj.voice_anim.nav.previous_action:
            layout.operator("voiceanim.restore_previous_action", icon='LOOP_BACK')


class VOICEANIM_PT_navigation_grid(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Grid and Motion"
    bl_parent_id = "VOICEANIM_PT_navigation"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        nav = context.scene.voice_anim.nav
        layout.prop(nav, "ground_object")
        layout.prop(nav, "auto_extent")
        col = layout.column(align=True)
        col.enabled = not nav.auto_extent or nav.ground_object is None
        col.prop(nav, "grid_origin")
        col.prop(nav, "grid_width")
        col.prop(nav, "grid_height")
        layout.prop(nav, "cell_size")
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
