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
from .text import Fit, text_field


def _is_character(obj) -> bool:
    return obj is not None and obj.type == 'ARMATURE' and obj.voice_anim.rig.is_character


def _draw_metrics(layout, obj, fit) -> None:
    """Quality of the clip that plays (stored on its Action when it was retargeted)."""
    clip = active_clip(obj)
    m = clip_metrics(clip)
    if not m:
        return
    col = layout.column(align=True)
    fit.label(col, f"{clip.name}: {'satisfactory' if m.get('satisfactory') else 'check this clip'}",
              icon='CHECKMARK' if m.get('satisfactory') else 'ERROR')
    if "bone_dir_mean_deg" in m:
        fit.label(col, f"Bone direction error {m['bone_dir_mean_deg']:.1f}\u00b0 mean, "
                       f"{m.get('bone_dir_p95_deg', 0.0):.1f}\u00b0 p95")
    if "skate_share" in m:
        fit.label(col, f"Foot skating {100 * m['skate_share']:.1f}% of contacts, "
                       f"penetration {100 * m.get('penetration_share', 0.0):.1f}% of frames")


class VOICEANIM_UL_mapping(UIList):
    """Rig joint -> source joint rows of the mapping table"""

    bl_idname = "VOICEANIM_UL_mapping"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        fit = Fit(context, "Mapping").list_row()
        # one split for every row, from the longest rig joint and source joint names (16 rows);
        # no icon: every row is a joint
        rows = data.mapping_items
        name_need = max(fit.need(row.target) for row in rows)
        source_need = max(fit.need(row.source or "none: rest pose") for row in rows)
        factor = max(0.3, min(0.6, name_need / (name_need + source_need)))
        split = layout.split(factor=factor, align=True)
        split.label(text=item.target)
        fit.part(factor, aligned=True).record("cell", item.target)
        text_field(split, fit.part(1.0 - factor, aligned=True), item, "source",
                   placeholder="none: rest pose", icon='NONE' if item.source else 'ERROR')

def is_clip(action) -> bool:
    """Clips the Motion Library lists: retargeted or built-in clips, or any Action with a keyword
    (not the in-place copies and root keys that navigation runs make)."""
    if action.get(IN_PLACE_PROP) or action.get(NAVIGATION_PROP):
        return False
    return bool(action.get(RETARGETED_PROP) or action.get("voice_anim_library")
                or clip_keyword(action))


#: scene name -> the clip list's split factor filter_items computed for this redraw
_CLIP_SPLIT: dict[str, float] = {}


def _clip_split(fit, clips) -> float:
    """The name column's share of a clip row: the longest name's against the longest keyword's."""
    if not clips:
        return 0.5
    name = max(fit.need(a.name) for a in clips)
    word = max(fit.need(a.voice_anim.keyword or "no keyword") for a in clips)
    return max(0.35, min(0.7, name / (name + word)))


class VOICEANIM_UL_clips(UIList):
    """Motion clips and the keyword that plays each (click a keyword to edit it)"""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        fit = Fit(context, "Motion Library").list_row()
        factor = _CLIP_SPLIT.get(context.scene.name) or _clip_split(fit, [item])
        split = layout.split(factor=factor, align=True)
        split.label(text=item.name)   # no icon: every row is a clip
        fit.part(factor, aligned=True).record("cell", item.name)
        # the field's placeholder says what an empty keyword means (the clip plays by no word)
        text_field(split, fit.part(1.0 - factor, aligned=True), item.voice_anim, "keyword",
                   placeholder="no keyword")
    def filter_items(self, context, data, propname):
        actions = getattr(data, propname)
        flags = [self.bitflag_filter_item if is_clip(a) else 0 for a in actions]
        # one split for every row (the keyword fields line up), from the longest name and word
        _CLIP_SPLIT[context.scene.name] = _clip_split(
            Fit(context, "Motion Library").list_row(),
            [a for a, flag in zip(actions, flags, strict=True) if flag])
        return flags, []


class VOICEANIM_PT_retarget(VoiceAnimPanel, Panel):
    bl_label = "Motion Library"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 2

    def draw(self, context):
        layout = self.layout
        settings = context.scene.voice_anim.retarget
        obj = context.active_object
        fit = Fit(context, "Motion Library")
        col = layout.column(align=True)
        fit.operator(col, "voiceanim.import_bvh", "Import and Retarget BVH...", 'IMPORT')
        fit.operator(col, "voiceanim.retarget_armature", "Retarget Selected Armature",
                     'ARMATURE_DATA')
        fit.operator(col, "voiceanim.load_library", "Load Built-in Clips", 'ASSET_MANAGER')
        fit.label(layout, "Clips and their keywords:")
        layout.template_list("VOICEANIM_UL_clips", "", bpy.data, "actions", settings,
                             "clip_index", rows=4)
        if _is_character(obj):
            _draw_character_clips(layout.box(), obj, fit.box())


def _draw_character_clips(box, obj, fit) -> None:
    """The active character's clip tracks (mute toggles), the quality of its clip, export."""
    fit.label(box, obj.name, icon='OUTLINER_OB_ARMATURE')
    ad = obj.animation_data
    tracks = list(ad.nla_tracks) if ad is not None else []
    if not tracks:
        fit.label(box, "No clips yet: import a BVH")
    for track in reversed(tracks[-8:]):
        r = box.row(align=True)
        r.prop(track, "mute", text="", emboss=False,
               icon='HIDE_ON' if track.mute else 'HIDE_OFF', invert_checkbox=False)
        fit.part_minus(1).label(r, track.name, icon='ACTION', wrap=False)
    _draw_metrics(box, obj, fit)
    row = box.row(align=True)
    fit.operator(row, "voiceanim.export_clip_bvh", "Export BVH", 'EXPORT', of=2)
    fit.operator(row, "voiceanim.export_clip_fbx", "Export FBX", 'EXPORT', of=2)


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
        fit = Fit(context, "Mapping")
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        fit.split_label(col, "Source")
        col.prop(settings, "source_file", text="Source")
        row = layout.row(align=True)
        fit.operator(row, "voiceanim.mapping_auto", "Auto Map", 'AUTO', of=2)
        # the preset in effect: Auto Map sets it to the convention it recognised
        row.prop(settings, "preset", text="")
        fit.part(0.5).record("field", settings.preset)
        row.operator("voiceanim.mapping_preset", text="", icon='CHECKMARK')
        if settings.mapping_source:
            found = settings.mapping_preset_used
            fit.label(layout, f"For {settings.mapping_source}"
                      + (f" ({found} names)" if found and found != "user" else ""), icon='INFO')
        if len(settings.mapping_items):
            layout.template_list("VOICEANIM_UL_mapping", "", settings, "mapping_items",
                                 settings, "mapping_index", rows=8)
        else:
            fit.label(layout, "Auto Map or load a mapping")
        row = layout.row(align=True)
        fit.operator(row, "voiceanim.mapping_load", "Load Mapping", 'FILE_FOLDER', of=2)
        fit.operator(row, "voiceanim.mapping_save", "Save Mapping", 'FILE_TICK', of=2)

classes = (VOICEANIM_UL_mapping, VOICEANIM_UL_clips, VOICEANIM_PT_retarget,
           VOICEANIM_PT_retarget_settings, VOICEANIM_PT_retarget_mapping)
register, unregister = bpy.utils.register_classes_factory(classes)
