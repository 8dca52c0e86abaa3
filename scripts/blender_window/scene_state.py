"""What drive.py compares a scene by (./run test-blender): the root keys of an object's action
(Blender 4.2-5.x, with or without slots) and a snapshot of the scene a cancelled run must give
back, with a short diff."""
from __future__ import annotations

import bpy


def fcurves(obj):
    """F-curves of the object's active action, Blender 4.2-5.x (with or without slots)."""
    ad = obj.animation_data
    if ad is None or ad.action is None:
        return []
    action = ad.action
    if hasattr(action, "layers") and len(getattr(action, "slots", ())) > 0:
        slot = getattr(ad, "action_slot", None) or action.slots[0]
        out = []
        for layer in action.layers:
            for strip in layer.strips:
                bag = strip.channelbag(slot)
                if bag is not None:
                    out.extend(bag.fcurves)
        return out
    return list(getattr(action, "fcurves", ()))


def root_keys(obj):
    """{(data_path, index): [(frame, value), ...]} of the object's location/rotation curves."""
    out = {}
    for fc in fcurves(obj):
        if fc.data_path in {"location", "rotation_euler", "rotation_quaternion"}:
            out[(fc.data_path, fc.array_index)] = [tuple(round(v, 5) for v in k.co)
                                                   for k in fc.keyframe_points]
    return out


def rna_values(group):
    """{name: value} of the simple properties of an RNA struct (a property group)."""
    if group is None:
        return {}
    out = {}
    for prop in group.bl_rna.properties:
        if prop.identifier == "rna_type" or prop.type not in {'BOOLEAN', 'INT', 'FLOAT',
                                                              'STRING', 'ENUM'}:
            continue
        value = getattr(group, prop.identifier)
        if prop.type == 'FLOAT':
            value = round(value, 5) if not getattr(prop, "is_array", False) else \
                tuple(round(v, 5) for v in value)
        elif getattr(prop, "is_array", False):
            value = tuple(value)
        out[prop.identifier] = value
    return out


def scene_state():
    """What a cancelled run must give back, compared with == (rounded floats)."""
    scene = bpy.context.scene
    objs = {}
    for obj in scene.objects:
        ad = obj.animation_data
        objs[obj.name] = {
            "location": tuple(round(v, 5) for v in obj.location),
            "rotation": tuple(round(v, 5) for v in obj.rotation_euler),
            "rotation_mode": obj.rotation_mode,
            "action": ad.action.name if ad and ad.action else None,
            "tracks": [(t.name, t.mute, len(t.strips)) for t in ad.nla_tracks] if ad else [],
            "keys": {f"{p}[{i}]": v for (p, i), v in root_keys(obj).items()},
            "nav": rna_values(getattr(getattr(obj, "voice_anim", None), "nav", None)),
        }
    queue = [(i.payload, i.frame, i.source) for i in scene.voice_anim.commands.items]
    return {"objects": objs, "queue": queue, "frame": scene.frame_current,
            "run_report": scene.voice_anim.nav.run_report,
            "actions": sorted(a.name for a in bpy.data.actions)}


def state_diff(a, b, path=""):
    """Short list of the differences between two scene_state() dicts."""
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a:
                out.append(f"{path}/{k}: added")
            elif k not in b:
                out.append(f"{path}/{k}: removed")
            else:
                out.extend(state_diff(a[k], b[k], f"{path}/{k}"))
    elif a != b:
        out.append(f"{path}: {str(a)[:80]} -> {str(b)[:80]}")
    return out
