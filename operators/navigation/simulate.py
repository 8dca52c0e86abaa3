"""Simulate Characters (live, modal) and Bake Simulation (headless): one stepping code path.

Both operators drive a :class:`session.SimulationSession` (gather the scene, step the core, key
the characters' roots, lay out the clip strips; ``restore()`` on cancel).

``VOICEANIM_OT_simulate`` drives a session from a window timer while the timeline plays
(template operator_modal_timer: ESC/right-click cancels and restores, other events pass through,
work per tick is capped by the scene's frame budget). ``VOICEANIM_OT_bake_simulation`` drives the
same session frame by frame with no window, which is how headless runs and tests use it.
``VOICEANIM_OT_bake_performance`` flattens a run into one action per character
(:mod:`.bake_performance`). Restore Action Before Run and Clear Baked Keys undo what runs and
bakes left on the characters (a baked performance first, then the run).

Nothing keyed before a run is destroyed (see :mod:`session`); the operators are REGISTER/UNDO,
so undo brings everything back too.
"""
from __future__ import annotations

import time

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty

from ...voice_anim.errors import VoiceAnimError
from . import bake_performance as performance
from . import overlay, scene_io
from .clips import CLIP_RATE_PROP, IN_PLACE_PROP, TRACK_CLIPS
from .obstacles import delete_spawned
from .session import NAVIGATION_PROP, TRACK_BEFORE, SimulationSession

#: on the clip actions a run made (built-in library clips it loaded, their in-place copies):
#: Clear Baked Keys removes them again when nothing else uses them
MADE_BY_RUN_PROP = "voice_anim_made_by_run"


def tag_run_actions(before: set[str]) -> None:
    """Tag the clip actions that appeared since ``before`` (action names) as made by a run."""
    for action in bpy.data.actions:
        if action.name not in before and (action.get(IN_PLACE_PROP)
                                           or action.get("voice_anim_library")):
            action[MADE_BY_RUN_PROP] = True


def remove_run_actions() -> int:
    """Remove the clip actions runs made that nothing uses any more (in-place copies first:
    their fake user is theirs); the number removed."""
    removed = 0
    for in_place in (True, False):
        for action in [a for a in bpy.data.actions if a.get(MADE_BY_RUN_PROP)
                       and bool(a.get(IN_PLACE_PROP)) == in_place]:
            if action.users - int(action.use_fake_user) == 0:
                bpy.data.actions.remove(action)
                removed += 1
    return removed


def _report_messages(operator, session) -> None:
    for message in session.messages[-5:]:
        operator.report({'INFO'}, message)


def unbake_all(objects) -> int:
    """Take back the baked performances of ``objects`` (the NLA playback comes back); how many."""
    return sum(performance.unbake(obj) is not None for obj in objects)


class VOICEANIM_OT_bake_simulation(bpy.types.Operator):
    """Run the navigation simulation frame by frame over the scene range and key every character's
    root (works headless; the same stepping as Simulate Characters)"""

    bl_idname = "voiceanim.bake_simulation"
    bl_label = "Bake Simulation"
    bl_options = {'REGISTER', 'UNDO'}

    use_scene_range: BoolProperty(name="Scene Range",
                                  description="Bake the scene's frame range (else Start..End)",
                                  default=True)
    frame_start: IntProperty(name="Start", description="First frame to bake", default=1)
    frame_end: IntProperty(name="End", description="Last frame to bake", default=250)

    def execute(self, context):
        scene = context.scene
        start, end = self.frame_start, self.frame_end
        if self.use_scene_range:
            start, end = scene.frame_start, scene.frame_end
        if end < start:
            self.report({'ERROR'}, f"Bake Simulation: end frame {end} is before start {start}")
            return {'CANCELLED'}
        if not scene_io.characters(scene):
            self.report({'ERROR'}, "Bake Simulation: no characters. Add one with Add Voice Anim "
                                   "Character, or tick Navigating Character on an armature/empty")
            return {'CANCELLED'}
        unbake_all(scene_io.characters(scene))   # a new run replaces what was baked from the last
        session = SimulationSession(scene, live=False)
        before = {a.name for a in bpy.data.actions}
        wm = context.window_manager
        wm.progress_begin(start, end + 1)   # the status-bar progress (a no-op headless)
        try:
            session.begin(context)
            for frame in range(start, end + 1):
                scene.frame_set(frame)
                session.step_frame(context, frame)
                wm.progress_update(frame)
            summary = session.finish()
            tag_run_actions(before)
        except VoiceAnimError as err:
            session.restore()
            self.report({'ERROR'}, f"Bake Simulation: {err}")
            return {'CANCELLED'}
        except Exception:
            session.restore()
            raise
        finally:
            wm.progress_end()
        scene.frame_set(start)
        _report_messages(self, session)
        self.report({'INFO'}, summary)
        return {'FINISHED'}


class VOICEANIM_OT_simulate(bpy.types.Operator):
    """Simulate the characters live while the timeline plays: keys every frame; Esc or right-click
    cancels and puts the scene back, Enter keeps the result"""

    bl_idname = "voiceanim.simulate"
    bl_label = "Simulate Characters"
    bl_options = {'REGISTER', 'UNDO'}

    start_playback: BoolProperty(name="Start Playback",
                                 description="Start the timeline if it is not playing",
                                 default=True)

    _timer = None
    _session = None
    _actions_before: set[str] = set()

    @classmethod
    def poll(cls, context):
        if bpy.app.background or context.window is None:
            cls.poll_message_set("Simulate runs live in a window; headless, use Bake Simulation")
            return False
        return True

    def invoke(self, context, event):
        return self.execute(context)

    def execute(self, context):
        scene = context.scene
        if not scene_io.characters(scene):
            self.report({'ERROR'}, "Simulate: no characters. Add one with Add Voice Anim "
                                   "Character, or tick Navigating Character on an armature/empty")
            return {'CANCELLED'}
        unbake_all(scene_io.characters(scene))
        self._session = SimulationSession(scene, live=True)
        self._actions_before = {a.name for a in bpy.data.actions}
        try:
            self._session.begin(context)
        except VoiceAnimError as err:
            self._session.restore()
            self.report({'ERROR'}, f"Simulate: {err}")
            return {'CANCELLED'}
        self._session.step_frame(context, scene.frame_current)
        wm = context.window_manager
        self._timer = wm.event_timer_add(1.0 / max(self._session.fps, 1.0), window=context.window)
        wm.modal_handler_add(self)
        if self.start_playback and not context.screen.is_animation_playing:
            bpy.ops.screen.animation_play()
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            self.cancel(context)
            self.report({'INFO'}, "Simulation cancelled: scene restored")
            return {'CANCELLED'}
        if event.type in {'RET', 'NUMPAD_ENTER'} and event.value == 'PRESS':
            return self._finish(context)
        if event.type == 'TIMER':
            session = self._session
            frame = context.scene.frame_current
            if session.last_frame is not None and frame < session.last_frame:
                return self._finish(context)   # playback wrapped around: the run is done
            budget = context.scene.voice_anim.nav.time_budget_ms / 1000.0
            started = time.perf_counter()
            next_frame = frame if session.last_frame is None else session.last_frame + 1
            # Catch up frame by frame, but never past the budget: the rest waits for the next tick.
            while next_frame <= frame and time.perf_counter() - started < budget:
                session.step_frame(context, next_frame)
                next_frame += 1
            for area in context.screen.areas:
                if area.type in {'VIEW_3D', 'PROPERTIES'} or area.ui_type == 'VIEW_3D':
                    area.tag_redraw()
        return {'PASS_THROUGH'}

    def _remove_timer(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None

    def _finish(self, context):
        self._remove_timer(context)
        if context.screen.is_animation_playing:
            bpy.ops.screen.animation_cancel(restore_frame=False)
        summary = self._session.finish()
        tag_run_actions(self._actions_before)
        self.report({'INFO'}, summary)
        return {'FINISHED'}

    def cancel(self, context):
        self._remove_timer(context)
        if context.screen is not None and context.screen.is_animation_playing:
            bpy.ops.screen.animation_cancel(restore_frame=False)
        if self._session is not None:
            self._session.restore()


class VOICEANIM_OT_restore_previous_action(bpy.types.Operator):
    """Give the selected characters back the action they had before the last navigation run"""

    bl_idname = "voiceanim.restore_previous_action"
    bl_label = "Restore Action Before Run"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        count = 0
        for obj in context.selected_objects:
            performance.unbake(obj)
            name = obj.voice_anim.nav.previous_action
            action = bpy.data.actions.get(name) if name else None
            if action is None or obj.animation_data is None:
                continue
            anim = obj.animation_data
            for track in list(anim.nla_tracks):
                if track.name == TRACK_BEFORE or track.name in TRACK_CLIPS:
                    anim.nla_tracks.remove(track)
            anim.action = action
            obj.voice_anim.nav.previous_action = ""
            count += 1
        self.report({'INFO'}, f"restored the previous action of {count} object(s)")
        return {'FINISHED'}


def clear_performance(obj) -> bool:
    """Take back ``obj``'s baked performance: the NLA playback of the run comes back. With the
    NLA replaced at bake time there is nothing to come back to, so the run is cleared too
    (:func:`clear_baked`). True when there was a performance."""
    taken = performance.unbake(obj)
    if taken is None:
        return False
    _, state = taken
    if not state.get("source") and not any(
            t.name in TRACK_CLIPS for t in (obj.animation_data.nla_tracks if obj.animation_data
                                            else ())):
        clear_baked(obj)
    return True


def clear_baked(obj) -> bool:
    """Remove what navigation runs keyed on ``obj``: its baked performance, its run action and
    the clip strips; give it back the action it had before the first run. True when there was
    something to clear."""
    cleared = performance.unbake(obj) is not None
    anim = obj.animation_data
    if anim is None:
        return cleared
    ours = anim.action if anim.action is not None and anim.action.get(NAVIGATION_PROP) \
        else None
    for track in list(anim.nla_tracks):
        if track.name in TRACK_CLIPS or track.name == TRACK_BEFORE:
            anim.nla_tracks.remove(track)
            cleared = True
    if ours is not None:
        anim.action = None
        if ours.users == 0:
            bpy.data.actions.remove(ours)
        cleared = True
    name = obj.voice_anim.nav.previous_action
    previous = bpy.data.actions.get(name) if name else None
    if previous is not None:
        anim.action = previous
    obj.voice_anim.nav.previous_action = ""
    if cleared:
        obj.voice_anim.nav.status = ""
        obj.voice_anim.nav.state = ""
        if CLIP_RATE_PROP in obj.keys():
            del obj[CLIP_RATE_PROP]
    return cleared


class VOICEANIM_OT_clear_baked(bpy.types.Operator):
    """Take back the last bake, one step at a time: a baked performance first (the run's NLA
    clips play again), else the keys and clip strips of the last Simulate or Bake run (the
    characters' earlier actions come back), the obstacles that commands added during the run,
    and the built-in clips the runs loaded that nothing else uses"""

    bl_idname = "voiceanim.clear_baked"
    bl_label = "Clear Baked Keys"
    bl_options = {'REGISTER', 'UNDO'}

    only_selected: BoolProperty(name="Only Selected",
                                description="Clear the selected characters only (else all "
                                            "characters of the scene)", default=False)
    remove_spawned: BoolProperty(name="Remove Added Obstacles",
                                 description="Also delete the obstacles that \"add an obstacle\" "
                                             "commands created during runs", default=True)

    def execute(self, context):
        scene = context.scene
        chars = scene_io.characters(scene)
        if self.only_selected:
            chars = [o for o in chars if o.select_get()]
        baked = [o for o in chars if performance.has_performance(o)]
        if baked:
            count = sum(clear_performance(obj) for obj in baked)
            self.report({'INFO'}, f"took back the baked performance of {count} character(s): "
                                  f"the run plays from its NLA clips again (Clear Baked Keys "
                                  f"once more clears the run)")
            return {'FINISHED'}
        count = sum(clear_baked(obj) for obj in chars)
        clips = remove_run_actions() if not self.only_selected else 0
        removed = 0
        if self.remove_spawned and not self.only_selected:
            for obj in list(scene_io.obstacle_objects(scene)):
                if obj.voice_anim.nav.spawned_by_command:
                    delete_spawned(obj)
                    removed += 1
        settings = scene_io.nav_settings(scene)
        if count and not self.only_selected:
            settings.last_report, settings.run_report = "", ""
        self.report({'INFO'}, f"cleared the baked keys of {count} character(s)"
                              + (f", removed {removed} added obstacle(s)" if removed else "")
                              + (f", removed {clips} clip action(s) the runs loaded" if clips
                                 else ""))
        return {'FINISHED'}


class VOICEANIM_OT_bake_performance(bpy.types.Operator):
    """Flatten each character's run (root motion and the stride-matched clips with their
    blends) into one action on the rig, for export. Key Every Frame off keeps only the keys that
    matter: every channel stays within Tolerance of the every-frame bake on every frame (metres
    for locations, radians for angles). Clear Baked Keys takes it back"""

    bl_idname = "voiceanim.bake_performance"
    bl_label = "Bake Performance"
    bl_options = {'REGISTER', 'UNDO'}

    only_selected: BoolProperty(name="Only Selected",
                                description="Bake the selected characters only (else all "
                                            "characters of the scene)", default=False)
    use_scene_range: BoolProperty(name="Scene Range",
                                  description="Bake the scene's frame range (else Start..End)",
                                  default=True)
    frame_start: IntProperty(name="Start", description="First frame to bake", default=1)
    frame_end: IntProperty(name="End", description="Last frame to bake", default=250)
    every_frame: BoolProperty(name="Key Every Frame",
                              description="Key every frame (else only the keys that matter, "
                                          "within Tolerance); default: the Simulate panel's "
                                          "setting", default=True)
    tolerance: FloatProperty(name="Tolerance",
                             description="Without Key Every Frame: the most any baked channel "
                                         "may differ from the every-frame bake on any frame "
                                         "(metres, radians); default: the Simulate panel's "
                                         "setting", default=performance.DEFAULT_TOLERANCE,
                             min=1e-5, max=0.5, precision=4, step=0.01)
    keep_nla: BoolProperty(name="Keep NLA Clips",
                           description="Keep the clip tracks and the run's root action (muted) "
                                       "so Clear Baked Keys brings the NLA playback back; off: "
                                       "remove them; default: the Simulate panel's setting",
                           default=True)

    def _option(self, context, name: str, scene_name: str):
        """The operator's own value when the caller set it, else the Simulate panel's."""
        if self.properties.is_property_set(name):
            return getattr(self, name)
        value = getattr(scene_io.nav_settings(context.scene), scene_name)
        setattr(self, name, value)   # the redo panel shows (and a redo reuses) what was used
        return value

    def execute(self, context):
        scene = context.scene
        start, end = (scene.frame_start, scene.frame_end) if self.use_scene_range \
            else (self.frame_start, self.frame_end)
        chars = scene_io.characters(scene)
        if self.only_selected:
            chars = [o for o in chars if o.select_get()]
        ready = [o for o in chars if performance.can_bake(o)]
        if not ready:
            self.report({'ERROR'}, "Bake Performance: no character has a run to bake; run Bake "
                                   "Frames (or Run Live) first" if chars else
                        "Bake Performance: no characters" + (" selected" if self.only_selected
                                                             else ""))
            return {'CANCELLED'}
        try:
            baked = performance.bake_performance(
                context, ready, start, end,
                every_frame=self._option(context, "every_frame", "performance_every_frame"),
                tolerance=self._option(context, "tolerance", "performance_tolerance"),
                keep_nla=self._option(context, "keep_nla", "performance_keep_nla"))
        except ValueError as err:
            self.report({'ERROR'}, str(err))
            return {'CANCELLED'}
        skipped = [o.name for o in chars if o not in ready]
        count = sum(performance.key_count(o.voice_anim.nav.performance) for o in baked)
        self.report({'INFO'}, f"baked the performance of {len(baked)} character(s), frames "
                              f"{start}-{end}, {count} keys"
                              + (f"; nothing to bake on {', '.join(skipped)}" if skipped else ""))
        return {'FINISHED'}


classes = (VOICEANIM_OT_bake_simulation, VOICEANIM_OT_simulate,
           VOICEANIM_OT_restore_previous_action, VOICEANIM_OT_clear_baked,
           VOICEANIM_OT_bake_performance)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


@bpy.app.handlers.persistent
def _sync_overlay_on_load(_dummy=None):
    """A file saved with the overlay on gets its draw handler back (and off when it was off)."""
    scene = getattr(bpy.context, "scene", None)
    overlay.sync(bool(scene is not None and scene.voice_anim.nav.show_overlay))


def register():
    _register_classes()
    bpy.app.handlers.load_post.append(_sync_overlay_on_load)


def unregister():
    if _sync_overlay_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_sync_overlay_on_load)
    _unregister_classes()
