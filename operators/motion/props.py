"""Retarget settings: ``Object.voice_anim.rig`` (per character) and ``Scene.voice_anim.retarget``.

The object group marks an armature as a Voice Anim character (made by "Add Voice Anim
Character") and remembers its body mesh and last imported clip. The scene group holds the
joint mapping table that the sidebar's UIList edits (target rig joint -> source joint), the
source the table was made for, and the defaults the import and "Retarget Selected Armature"
operators start from.
"""
import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, IntProperty, PointerProperty, StringProperty
from bpy.types import PropertyGroup

MAPPING_MODES = (
    ('AUTO', "Automatic", "Map joints from their names, then from topology and geometry"),
    ('PRESET', "Preset", "Use a built-in naming convention (CMU, Mixamo, Daz...)"),
    ('TABLE', "Mapping Table", "Use the mapping table shown in the Voice Anim sidebar"),
    ('JSON', "JSON File", "Load the mapping from a JSON file saved earlier"),
)

TIMING_MODES = (
    ('SCENE', "Scene Frame Rate", "Resample the clip to the scene frame rate, so it plays at real speed"),
    ('SOURCE', "Source Frames", "One key per source frame (a 120 fps clip plays slower at 24 fps)"),
    ('SET_SCENE', "Set Scene Frame Rate", "Keep every source frame and set the scene frame rate to the clip's"),
)


def preset_items(self, context):
    """Enum items of the mapping presets the core ships (read lazily from voice_anim.motion.mapping)."""
    try:
        from ...voice_anim.motion import mapping
        names = sorted(mapping.PRESETS)
    except Exception:  # the core is missing or broken: offer CMU so the UI still draws
        names = ["cmu"]
    items = [(name, name, f"Joint names of the {name} convention") for name in names]
    preset_items.cache = items  # Blender needs the list kept alive while the enum is shown
    return items


class VoiceAnimMappingEntry(PropertyGroup):
    """One row of the mapping table: a rig joint and the source joint that drives it."""

    target: StringProperty(name="Rig Joint", description="Joint of the Voice Anim rig (fixed)")
    source: StringProperty(name="Source Joint",
                           description="Joint or bone of the source skeleton driving this rig joint; "
                                       "empty leaves the rig joint in its rest pose")


class RigObjectSettings(PropertyGroup):
    is_character: BoolProperty(
        name="Voice Anim Character",
        description="This armature is a Voice Anim character (16-bone rig); imports retarget onto it",
        default=False)
    body: PointerProperty(type=bpy.types.Object, name="Body",
                          description="The body mesh skinned to this character")
    last_clip: StringProperty(name="Last Clip",
                              description="Name of the Action of the clip imported last")
    source_path: StringProperty(name="Source File", subtype='FILE_PATH',
                                description="Motion file the last clip was retargeted from")


class RetargetDefaults:
    """The retarget options the scene keeps as defaults and the import operators offer (one
    declaration for both: ``RetargetSceneSettings`` and ``operators/retarget.py``'s mixin)."""

    mapping_mode: EnumProperty(name="Mapping", description="How source joints are matched to the rig",
                               items=MAPPING_MODES, default='AUTO')
    preset: EnumProperty(name="Preset", description="Naming convention of the source skeleton",
                         items=preset_items)
    mapping_file: StringProperty(name="Mapping File", subtype='FILE_PATH',
                                 description="JSON mapping file (for the JSON File mode)")
    ik_legs: BoolProperty(name="Leg IK", description="Fix feet with CCD IK on the legs", default=True)
    ik_arms: BoolProperty(name="Arm IK", description="Also run IK on the arms (hands follow the source)",
                          default=False)
    foot_lock: BoolProperty(name="Foot Lock",
                            description="Detect foot contacts and pin the feet while they touch the ground",
                            default=True)
    timing: EnumProperty(name="Timing", description="How source frames become scene frames",
                         items=TIMING_MODES, default='SCENE')

    DEFAULT_NAMES = ("mapping_mode", "preset", "mapping_file", "ik_legs", "ik_arms", "foot_lock",
                     "timing")

    def draw_defaults(self, layout) -> None:
        """Draw these options (the sidebar's Retarget Settings, the import operators' popup)."""
        layout.prop(self, "mapping_mode")
        if self.mapping_mode == 'PRESET':
            layout.prop(self, "preset")
        elif self.mapping_mode == 'JSON':
            layout.prop(self, "mapping_file")
        layout.prop(self, "timing")
        row = layout.row(align=True)
        row.prop(self, "ik_legs", toggle=True)
        row.prop(self, "foot_lock", toggle=True)
        row.prop(self, "ik_arms", toggle=True)


class RetargetSceneSettings(RetargetDefaults, PropertyGroup):
    mapping_items: CollectionProperty(type=VoiceAnimMappingEntry, name="Mapping",
                                      description="Rig joint -> source joint table")
    mapping_index: IntProperty(name="Active Row", description="Selected row of the mapping table",
                               default=0)
    clip_index: IntProperty(name="Active Clip", description="Selected row of the Motion Library's "
                                                             "clip list", default=0)
    mapping_source: StringProperty(
        name="Mapping Source",
        description="BVH file or armature the table was made for (auto-map reads it)")
    mapping_preset_used: StringProperty(
        name="Mapping Preset", description="Preset the automatic mapping recognised, if any")
    source_file: StringProperty(name="Source BVH", subtype='FILE_PATH',
                                description="BVH file whose skeleton Auto Map reads when no source "
                                            "armature is selected")


def _keyword_update(self, context):
    """Keywords are spoken words: lower case, single spaces (what the grammar matches)."""
    clean = " ".join(self.keyword.replace("_", " ").lower().split()).replace(" ", "_")
    if clean != self.keyword:
        self.keyword = clean


class ClipActionSettings(PropertyGroup):
    """``Action.voice_anim``: what the motion library knows about a clip."""

    keyword: StringProperty(
        name="Keyword",
        description="The word that plays this clip: say or type it (\"dance\", \"play dance\"). "
                    "idle, walk, run, turn_left and turn_right also drive locomotion",
        default="", update=_keyword_update)


classes = (VoiceAnimMappingEntry, RigObjectSettings, RetargetSceneSettings, ClipActionSettings)
register, unregister = bpy.utils.register_classes_factory(classes)
