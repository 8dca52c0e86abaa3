"""Sidebar "Motion Library" sub-panel (+ "Retarget Settings" and "Mapping"): import and retarget
BVH files, the clips with their keywords, the mapping table, export.

Only draws; every action is an operator of ``operators/retarget.py``. The mapping table is
``Scene.voice_anim.retarget.mapping_items`` shown in a UIList (rig joint -> editable source
joint).
"""
import bpy
from bpy.types import Panel, UIList

from ..operators.motion.clip_io import RETARGETED_PROP, active_clip, clip_metrics
from ..operators.navigation.clips import IN_PLACE_PROP, clip_keyword
from ..operators.navigation.session import NAVIGATION_PROP
from .main import VoiceAnimPanel


def _is_character(obj) -> bool:
    return obj is not None and obj.type == 'ARMATURE' and obj.voice_anim.rig.is_character


def _draw_metrics(layout, obj) -> None:
    """Quality of the clip that plays (stored on its Action when it was retargeted)."""
    clip = active_clip(obj)
    m = clip_metrics(clip)
    if not m:
        return
    col = layout.column(align=True)
    col.label(text=f"{clip.name}: {'satisfactory' if m.get('satisfactory') else 'check this clip'}",
              icon='CHECKMARK' if m.get('satisfactory') else 'ERROR')
    if "bone_dir_mean_deg" in m:
        col.label(text=f"Bone direction error {m['bone_dir_mean_deg']:.1f}\u00b0 mean, "
                       f"{m.get('bone_dir_p95_deg', 0.0):.1f}\u00b0 p95")
    if "skate_share" in m:
        col.label(text=f"Foot skating {100 * m['skate_share']:.1f}% of contacts, "
                       f"penetration {100 * m.get('penetration_share', 0.0):.1f}% of frames")


class VOICEANIM_UL_mapping(UIList):
    """Rig joint -> source joint rows of the mapping table"""

    bl_idname = "VOICEANIM_UL_mapping"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        split = row.split(factor=0.42)
        split.label(text=item.target, icon='BONE_DATA')
        split.prop(item, "source", text="", emboss=True,
                   icon='NONE' if item.source else 'ERROR')


def is_clip(action) -> bool:
    """Clips the Motion Library lists: retargeted or built-in clips, or any Action with a keyword
    (not the in-place copies and root keys that navigation runs make)."""
    if action.get(IN_PLACE_PROP) or action.get(NAVIGATION_PROP):
        return False
    return bool(action.get(RETARGETED_PROP) or action.get("voice_anim_library")
                or clip_keyword(action))


class VOICEANIM_UL_clips(UIList):
    """Motion clips and the keyword that plays each (click a keyword to edit it)"""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        split = row.split(factor=0.5)
        split.label(text=item.name, icon='ACTION')
        split.prop(item.voice_anim, "keyword", text="", emboss=True,
                   icon='NONE' if item.voice_anim.keyword else 'QUESTION')

    def filter_items(self, context, data, propname):
        actions = getattr(data, propname)
        flags = [self.bitflag_filter_item if is_clip(a) else 0 for a in actions]
        return flags, []


class VOICEANIM_PT_retarget(VoiceAnimPanel, Panel):
    bl_label = "Motion Library"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 2

    def draw(self, context):
        layout = self.layout
        settings = context.scene.voice_anim.retarget
        obj = context.active_object
        col = layout.column(align=True)
        col.operator("voiceanim.import_bvh", text="Import and Retarget BVH...", icon='IMPORT')
        col.operator("voiceanim.retarget_armature", icon='ARMATURE_DATA')
        col.operator("voiceanim.load_library", icon='ASSET_MANAGER')
        layout.label(text="Clips and their keywords:")
        layout.template_list("VOICEANIM_UL_clips", "", bpy.data, "actions", settings,
                             "clip_index", rows=4)
        if _is_character(obj):
            box = layout.box()
            box.label(text=obj.name, icon='OUTLINER_OB_ARMATURE')
            ad = obj.animation_data
            tracks = list(ad.nla_tracks) if ad is not None else []
            if not tracks:
                box.label(text="No clips yet: import a BVH")
            for track in reversed(tracks[-8:]):
                r = box.row(align=True)
                r.prop(track, "mute", text="", emboss=False,
                       icon='HIDE_ON' if track.mute else 'HIDE_OFF', invert_checkbox=False)
                r.label(text=track.name, icon='ACTION')
            _draw_metrics(box, obj)
            row = box.row(align=True)
            row.operator("voiceanim.export_clip_bvh", text="Export BVH", icon='EXPORT')
            row.operator("voiceanim.export_clip_fbx", text="Export FBX", icon='EXPORT')


class VOICEANIM_PT_retarget_settings(VoiceAnimPanel, Panel):
    bl_label = "Retarget Settings"
    bl_parent_id = "VOICEANIM_PT_retarget"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        context.scene.voice_anim.retarget.draw_defaults(self.layout)


class VOICEANIM_PT_retarget_mapping(VoiceAnimPanel, Panel):
    bl_label = "Mapping"
    bl_parent_id = "VOICEANIM_PT_retarget"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.voice_anim.retarget
        layout.prop(settings, "source_file")
        row = layout.row(align=True)
        row.operator("voiceanim.mapping_auto", icon='AUTO')
        row.prop(settings, "preset", text="")
        row.operator("voiceanim.mapping_preset", text="", icon='CHECKMARK')
        if settings.mapping_source:
            layout.label(text=f"For: {settings.mapping_source}", icon='INFO')
        if len(settings.mapping_items):
            layout.template_list("VOICEANIM_UL_mapping", "", settings, "mapping_items",
                                 settings, "mapping_index", rows=8)
        else:
            layout.label(text="Auto Map or load a mapping to fill the table")
        row = layout.row(align=True)
        row.operator("voiceanim.mapping_load", icon='FILE_FOLDER')
        row.operator("voiceanim.mapping_save", icon='FILE_TICK')


classes = (VOICEANIM_UL_mapping, VOICEANIM_UL_clips, VOICEANIM_PT_retarget,
           VOICEANIM_PT_retarget_settings, VOICEANIM_PT_retarget_mapping)
register, unregister = bpy.utils.register_classes_factory(classes)
