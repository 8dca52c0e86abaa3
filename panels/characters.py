"""The "Characters" sub-panel: add, list and select characters; each one's clip and speed."""
import bpy
from bpy.types import Panel, UIList

from ..operators.motion.clip_io import active_clip
from ..operators.navigation import scene_io
from ..voice_anim.navigation.model import NavState
from .main import VoiceAnimPanel
from .text import Fit

# States shown with a warning icon: the character cannot do what it was told.
PROBLEM_STATES = {s.value for s in (NavState.UNREACHABLE, NavState.GOAL_GONE, NavState.NO_FREE_CELL,
                                     NavState.BOXED_IN)}


def _clip_label(obj) -> str:
    """What the character plays: the simulation's clip, else its active retargeted clip."""
    nav = obj.voice_anim.nav
    if nav.clip:
        return nav.clip
    clip = active_clip(obj) if obj.type == 'ARMATURE' else None
    return clip.name if clip is not None else "-"


def _character_ranks(scene) -> dict[str, int]:
    """Object name -> index in command order (character 1 is 0), for the scene's characters."""
    return {obj.name: i for i, obj in enumerate(scene_io.characters(scene))}


#: scene name -> the ranks filter_items computed for this redraw: draw_item runs once per row
#: right after it, and listing the characters again in every row made a redraw O(n^2)
_RANKS: dict[str, dict[str, int]] = {}


class VOICEANIM_UL_characters(UIList):
    """The scene's Voice Anim characters, in command order (character 1, 2, ...)"""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        rank = _RANKS.get(context.scene.name)
        if rank is None or item.name not in rank:     # drawn without filter_items first
            rank = _character_ranks(context.scene)
        number = rank.get(item.name, -1) + 1
        # name, clip, speed: each column as wide as its text; speed, then clip, give way
        Fit(context, "Characters").list_row().columns(layout, [
            (f"{number}. {item.name}", 'ARMATURE_DATA' if item.type == 'ARMATURE' else
             'EMPTY_AXIS', False),
            (_clip_label(item), 'NONE', True),
            (f"{item.voice_anim.nav.speed:.2f} m/s", 'NONE', True)])

    def filter_items(self, context, data, propname):
        objects = getattr(data, propname)
        rank = _RANKS[context.scene.name] = _character_ranks(context.scene)
        flags = [self.bitflag_filter_item if obj.name in rank else 0 for obj in objects]
        # display order = command order; non-characters (filtered out) go last
        by_rank = sorted(range(len(objects)), key=lambda i: rank.get(objects[i].name, len(rank) + i))
        order = [0] * len(objects)
        for position, i in enumerate(by_rank):
            order[i] = position
        return flags, order


class VOICEANIM_PT_characters(VoiceAnimPanel, Panel):
    bl_label = "Characters"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 1

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        layout.operator("voiceanim.add_character", icon='ADD')
        chars = scene_io.characters(scene)
        if not chars:
            Fit(context, "Characters").label(layout, "No characters yet: add one", icon='INFO')
        else:
            layout.template_list("VOICEANIM_UL_characters", "", scene, "objects",
                                 scene.voice_anim.nav, "character_index", rows=3)
        obj = context.active_object
        if obj is None or obj.type not in {'ARMATURE', 'EMPTY'}:
            return
        box = layout.box()
        fit = Fit(context, "Characters").box()
        box.prop(obj.voice_anim.nav, "is_character")
        if obj in chars:
            nav = obj.voice_anim.nav
            fit.label(box, f"{obj.name}: {_clip_label(obj)}, {nav.speed:.2f} m/s",
                      icon='ACTION')
            col = box.column()
            col.use_property_split = True
            col.use_property_decorate = False
            fit.split_prop(col, nav, "goal", text="Goal")
            if nav.status:
                fit.label(box, nav.status, icon='ERROR' if nav.state in PROBLEM_STATES
                          else 'INFO')
            if nav.previous_action:
                box.operator("voiceanim.restore_previous_action", icon='LOOP_BACK')

classes = (VOICEANIM_UL_characters, VOICEANIM_PT_characters)
register, unregister = bpy.utils.register_classes_factory(classes)
